//! Choosing a model on the command line.

use anyhow::Context;
use pnlk::checkpoint::{LoadedModel, load_model};
use pnlk::model::{PointNetConfig, Pooling};
use std::path::PathBuf;

/// The model flags shared by `register`, `convert` and `bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// The model: a pnlk model file, or a PointNetLK checkpoint (learning3d / original /
    /// Revisited; safetensors, or a PyTorch .pth/.t7, zip or legacy, read without executing
    /// anything).
    /// Default: the built-in model, trained by `pnlk train lk` on pnlk's procedural shapes.
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// Pooling of a reference checkpoint, which does not record it (pnlk models carry theirs).
    #[arg(long, default_value = "max", value_parser = super::spelled::<Pooling>())]
    pub pooling: Pooling,
}

impl ModelArgs {
    /// The name to report: the file, or "built-in".
    pub fn name(&self) -> String {
        self.model
            .as_ref()
            .map_or_else(|| "built-in".to_string(), |p| p.display().to_string())
    }

    /// Loads the model given, or the built-in one.
    pub fn load(&self) -> anyhow::Result<LoadedModel> {
        let Some(path) = self.model.as_ref() else {
            return pnlk::builtin::model().context("the built-in model does not load");
        };
        let base = PointNetConfig {
            pooling: self.pooling,
            ..PointNetConfig::default()
        };
        load_model(path, &base).with_context(|| format!("cannot load the model {}", path.display()))
    }
}
