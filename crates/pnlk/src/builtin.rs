//! The model shipped inside the binary: trained by `pnlk train lk` on the procedural shapes
//! (the command, the settings and the training log are in `crates/pnlk/models/`).

use crate::checkpoint::{CheckpointError, LoadedModel, parse_model};
use crate::model::{FusedPointNet, PointNetConfig};
use std::sync::OnceLock;

/// The built-in model file (pnlk's safetensors format, about 0.6 MB).
pub const MODEL_BYTES: &[u8] = include_bytes!("../models/default.safetensors");

/// The built-in model, parsed (the test suite checks that it parses and registers).
pub fn model() -> Result<LoadedModel, CheckpointError> {
    parse_model(MODEL_BYTES, &PointNetConfig::default())
}

/// The built-in model as a ready feature network, parsed once per process.
pub fn network() -> Result<&'static FusedPointNet, crate::Error> {
    static NET: OnceLock<FusedPointNet> = OnceLock::new();
    if let Some(net) = NET.get() {
        return Ok(net);
    }
    let net = FusedPointNet::new(&model()?.weights)?;
    Ok(NET.get_or_init(|| net))
}
