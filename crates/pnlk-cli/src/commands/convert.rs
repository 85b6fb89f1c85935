//! `pnlk convert`.

use super::model_args::ModelArgs;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The checkpoint to import (pnlk, learning3d, original PointNetLK or Revisited; safetensors
    /// or a PyTorch checkpoint, zip (≥ 1.6) or legacy).
    input: PathBuf,
    /// Where to write the pnlk model (safetensors with the config in its metadata).
    output: PathBuf,
    /// Pooling to record for a reference checkpoint, which does not store it.
    #[arg(long, default_value = "max", value_name = "max|avg")]
    pooling: pnlk::model::Pooling,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let m = ModelArgs {
        model: Some(a.input.clone()),
        pooling: a.pooling,
        precision: Default::default(),
    }
    .load()?;
    pnlk::checkpoint::save_model(&a.output, &m.weights)?;
    eprintln!(
        "converted {} ({} layout, {}) → {}: widths {:?}, {:?} pooling",
        a.input.display(),
        m.layout.name(),
        m.container,
        a.output.display(),
        m.weights.config.widths,
        m.weights.config.pooling
    );
    Ok(())
}
