//! The models shipped inside the binary, trained by `pnlk train lk` (the commands, the
//! settings and the training logs are in `crates/pnlk/models/`): the default one on whole
//! procedural shapes, and a fine-tune of it on partial views for scan-to-model registration
//! (`--model partial`, the default with `--scan`).

use crate::checkpoint::{CheckpointError, LoadedModel, parse_model};
use crate::model::{FusedPointNet, PointNetConfig};
use std::sync::OnceLock;

/// The built-in model file (pnlk's safetensors format, about 0.6 MB).
pub const MODEL_BYTES: &[u8] = include_bytes!("../models/default.safetensors");

/// The built-in partial-view model file (`crates/pnlk/models/partial.toml`).
pub const PARTIAL_MODEL_BYTES: &[u8] = include_bytes!("../models/partial.safetensors");

/// The built-in model, parsed (the test suite checks that it parses and registers).
pub fn model() -> Result<LoadedModel, CheckpointError> {
    parse_model(MODEL_BYTES, &PointNetConfig::default())
}

/// The built-in partial-view model, parsed.
pub fn partial_model() -> Result<LoadedModel, CheckpointError> {
    parse_model(PARTIAL_MODEL_BYTES, &PointNetConfig::default())
}

/// The default built-in model's name (`--model built-in`, Python's `Model.builtin()`).
pub const DEFAULT_NAME: &str = "built-in";

/// The partial-view model's name (`--model partial`, the default with `--scan`).
pub const PARTIAL_NAME: &str = "partial";

/// A built-in model by its name ([`DEFAULT_NAME`] or [`PARTIAL_NAME`]); `None` for another
/// name.
pub fn by_name(name: &str) -> Option<Result<LoadedModel, CheckpointError>> {
    match name {
        DEFAULT_NAME => Some(model()),
        PARTIAL_NAME => Some(partial_model()),
        _ => None,
    }
}

/// The built-in model as a ready feature network, parsed once per process.
pub fn network() -> Result<&'static FusedPointNet, crate::Error> {
    static NET: OnceLock<FusedPointNet> = OnceLock::new();
    once(&NET, model)
}

/// The built-in partial-view model as a ready feature network, parsed once per process.
pub fn partial_network() -> Result<&'static FusedPointNet, crate::Error> {
    static NET: OnceLock<FusedPointNet> = OnceLock::new();
    once(&NET, partial_model)
}

fn once(
    cell: &'static OnceLock<FusedPointNet>,
    load: fn() -> Result<LoadedModel, CheckpointError>,
) -> Result<&'static FusedPointNet, crate::Error> {
    if let Some(net) = cell.get() {
        return Ok(net);
    }
    let net = FusedPointNet::new(&load()?.weights)?;
    Ok(cell.get_or_init(|| net))
}
