//! Choosing a model on the command line.

use anyhow::Context;
use pnlk::checkpoint::{LoadedModel, load_model};
use pnlk::model::{PointNetConfig, Pooling};
use std::path::PathBuf;

/// The model flags shared by `register`, `convert` and `bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// The model: a pnlk model file, or a PointNetLK checkpoint (learning3d / original /
    /// Revisited; safetensors or a legacy PyTorch .t7/.pth, read without executing anything).
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// Pooling of a reference checkpoint, which does not record it (pnlk models carry theirs).
    #[arg(long, default_value = "max", value_name = "max|avg")]
    pub pooling: Pooling,
}

impl ModelArgs {
    /// Loads the model, or says how to get one.
    pub fn load(&self) -> anyhow::Result<LoadedModel> {
        let path = self.model.as_ref().ok_or_else(|| {
            anyhow::anyhow!(
                "no model given: pass --model PATH (a pnlk model, or a PointNetLK checkpoint such as learning3d's best_model.t7); \
                 a built-in model ships once training lands"
            )
        })?;
        let base = PointNetConfig {
            pooling: self.pooling,
            ..PointNetConfig::default()
        };
        load_model(path, &base).with_context(|| format!("cannot load the model {}", path.display()))
    }
}
