//! Choosing a model on the command line.

use anyhow::Context;
use pnlk::builtin::{DEFAULT_NAME, PARTIAL_NAME};
use pnlk::checkpoint::{LoadedModel, load_model};
use pnlk::model::{
    Bf16Unsupported, FusedPointNet, PointNetConfig, PointNetWeights, Pooling, Precision,
    PrecisionSetting,
};
use std::path::PathBuf;

/// The model flags shared by `register`, `convert` and `bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// The model: a pnlk model file, or a PointNetLK checkpoint (learning3d / original /
    /// Revisited; safetensors, or a PyTorch .pth/.t7, zip or legacy, read without executing
    /// anything), or a built-in one by name: `built-in` (trained by `pnlk train lk` on pnlk's
    /// procedural shapes) or `partial` (that one fine-tuned on partial views, for --scan).
    /// Default: `built-in`, and `partial` with --scan.
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// Pooling of a reference checkpoint, which does not record it (pnlk models carry theirs).
    #[arg(long, default_value = "max", value_parser = super::spelled::<Pooling>())]
    pub pooling: Pooling,
    #[command(flatten)]
    pub precision: PrecisionArg,
}

/// `--precision`, shared by every command that runs a PointNet.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
pub struct PrecisionArg {
    /// The arithmetic of the network's last layer (89% of a forward): `bf16` rounds its
    /// inputs and weights to bfloat16 and sums in f32, about twice as fast, where the CPU has
    /// AVX512-BF16; `f32` is the reference's arithmetic; `auto` takes bf16 where the CPU has
    /// it, else f32, but f32 with --scan (see docs/registration.md for what it changes).
    #[arg(long, default_value = "auto", value_parser = super::spelled::<PrecisionSetting>())]
    pub precision: PrecisionSetting,
}

impl PrecisionArg {
    /// The network of `weights` in the precision asked for; an error where bf16 is asked
    /// for on a CPU without AVX512-BF16.
    pub fn net(&self, weights: &PointNetWeights) -> anyhow::Result<FusedPointNet> {
        let precision = self.resolved(PrecisionSetting::resolve)?;
        Ok(FusedPointNet::new(weights)?.with_precision(precision))
    }

    /// The network for scan-to-model registration: `auto` there means f32.
    pub fn net_for_scans(&self, weights: &PointNetWeights) -> anyhow::Result<FusedPointNet> {
        Ok(FusedPointNet::new(weights)?.with_precision(self.for_scans()?))
    }

    /// The precision scan-to-model registration runs in ([`pnlk::scan::precision`]).
    pub fn for_scans(&self) -> anyhow::Result<Precision> {
        self.resolved(pnlk::scan::precision)
    }

    fn resolved(
        &self,
        resolve: fn(PrecisionSetting) -> Result<Precision, Bf16Unsupported>,
    ) -> anyhow::Result<Precision> {
        resolve(self.precision).context("--precision bf16 (use --precision auto or f32)")
    }
}

impl ModelArgs {
    /// The name to report: the file, or the built-in model's name.
    pub fn name(&self) -> String {
        self.model
            .as_ref()
            .map_or_else(|| DEFAULT_NAME.to_string(), |p| p.display().to_string())
    }

    /// The network of a model this loaded, in the precision asked for.
    pub fn net(&self, weights: &PointNetWeights) -> anyhow::Result<FusedPointNet> {
        self.precision.net(weights)
    }

    /// The same for scan-to-model registration (`auto` is f32 there).
    pub fn net_for_scans(&self, weights: &PointNetWeights) -> anyhow::Result<FusedPointNet> {
        self.precision.net_for_scans(weights)
    }

    /// Loads the model given, or the built-in one.
    pub fn load(&self) -> anyhow::Result<LoadedModel> {
        load_named(
            self.model.as_deref().unwrap_or(DEFAULT_NAME.as_ref()),
            self.pooling,
        )
    }

    /// Loads the model given, or the built-in partial-view one (with --scan).
    pub fn load_for_scans(&self) -> anyhow::Result<LoadedModel> {
        load_named(
            self.model.as_deref().unwrap_or(PARTIAL_NAME.as_ref()),
            self.pooling,
        )
    }
}

/// A built-in model by name ([`pnlk::builtin::by_name`]), else the file.
fn load_named(path: &std::path::Path, pooling: Pooling) -> anyhow::Result<LoadedModel> {
    if let Some(name) = path.to_str()
        && let Some(loaded) = pnlk::builtin::by_name(name)
    {
        return loaded.with_context(|| format!("the built-in model {name} does not load"));
    }
    let base = PointNetConfig {
        pooling,
        ..PointNetConfig::default()
    };
    load_model(path, &base).with_context(|| format!("cannot load the model {}", path.display()))
}
