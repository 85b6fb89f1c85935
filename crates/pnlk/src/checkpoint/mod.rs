//! Model files: pnlk's own format (safetensors weights with the config in the metadata, saved
//! atomically) and imports of the reference checkpoints (learning3d, the original PointNetLK,
//! PointNetLK Revisited), from safetensors or from PyTorch checkpoints themselves (the zip
//! archive of PyTorch ≥ 1.6 and the legacy file), read without executing anything.

mod layout;
pub mod safetensors;
mod torch;

pub use layout::Layout;

use crate::model::{PointNetConfig, PointNetWeights};
use std::collections::BTreeMap;
use std::path::Path;

/// The metadata key holding a pnlk model's config (JSON).
const CONFIG_KEY: &str = "pnlk.config";
/// The metadata key naming the format.
const FORMAT_KEY: &str = "pnlk.format";
const FORMAT: &str = "pnlk-pointnet-1";

/// An error reading or writing a model file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file could not be read or written.
    #[error("{0}")]
    Io(#[from] pnlk_io::Error),
    /// The content is not a model pnlk can read.
    #[error("{0}")]
    Format(String),
}

/// A tensor as read from a checkpoint, converted to `f32`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its values, row-major.
    pub data: Vec<f32>,
}

impl Tensor {
    /// An `f32` tensor.
    pub fn f32(shape: Vec<usize>, data: Vec<f32>) -> Self {
        Self { shape, data }
    }

    /// Decodes little-endian data of a safetensors/PyTorch dtype (`F32`, `F64`, `F16`,
    /// `BF16`, `I32`, `I64`).
    pub fn from_le_bytes(
        dtype: &str,
        shape: Vec<usize>,
        bytes: &[u8],
    ) -> Result<Self, TensorError> {
        let count = shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .ok_or(TensorError::ShapeOverflow)?;
        let size = match dtype {
            "F32" | "I32" => 4,
            "F64" | "I64" => 8,
            "F16" | "BF16" => 2,
            other => return Err(TensorError::Dtype(other.to_string())),
        };
        if count.checked_mul(size) != Some(bytes.len()) {
            return Err(TensorError::Size {
                bytes: bytes.len(),
                shape,
                dtype: dtype.to_string(),
            });
        }
        let data = bytes
            .chunks_exact(size)
            .map(|c| match dtype {
                "F32" => f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                "I32" => i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32,
                "F64" => f64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32,
                "I64" => i64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32,
                "BF16" => half::bf16::from_le_bytes([c[0], c[1]]).to_f32(),
                _ => half::f16::from_le_bytes([c[0], c[1]]).to_f32(),
            })
            .collect();
        Ok(Self { shape, data })
    }
}

/// Tensor data that cannot be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TensorError {
    /// The element count does not fit in memory's address space.
    #[error("the shape overflows")]
    ShapeOverflow,
    /// A dtype pnlk does not convert.
    #[error("unsupported dtype {0}")]
    Dtype(String),
    /// The data's length does not match the shape.
    #[error("{bytes} bytes for shape {shape:?} of {dtype}")]
    Size {
        /// The data's length.
        bytes: usize,
        /// The shape.
        shape: Vec<usize>,
        /// The dtype.
        dtype: String,
    },
}

/// A model read from a file, and what it was.
#[derive(Debug, Clone)]
pub struct LoadedModel {
    /// The weights and their config.
    pub weights: PointNetWeights,
    /// The layout the tensors were in.
    pub layout: Layout,
    /// `safetensors`, `torch-zip` or `torch-legacy`.
    pub container: &'static str,
}

/// Reads a model: pnlk's own file, or a reference checkpoint (safetensors, or a PyTorch
/// checkpoint, zip or legacy, read without executing anything). `base` supplies what reference files do
/// not store (pooling, BN epsilon).
pub fn load_model(path: &Path, base: &PointNetConfig) -> Result<LoadedModel, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|e| pnlk_io::Error::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    parse_model(&bytes, base).map_err(|e| match e {
        CheckpointError::Format(m) => CheckpointError::Format(format!("{}: {m}", path.display())),
        other => other,
    })
}

/// [`load_model`] on bytes in memory.
pub fn parse_model(bytes: &[u8], base: &PointNetConfig) -> Result<LoadedModel, CheckpointError> {
    let (tensors, meta, container) = if safetensors::is_safetensors(bytes) {
        let (t, m) = safetensors::read(bytes)?;
        (t, m, "safetensors")
    } else if torch::is_legacy(bytes) {
        (torch::read(bytes)?, BTreeMap::new(), "torch-legacy")
    } else if torch::is_zip(bytes) {
        (torch::read_zip(bytes)?, BTreeMap::new(), "torch-zip")
    } else {
        return Err(CheckpointError::Format(
            "not a model file (expected safetensors or a PyTorch checkpoint)".into(),
        ));
    };
    let config = match meta.get(CONFIG_KEY) {
        Some(c) => Some(
            serde_json::from_str::<PointNetConfig>(c)
                .map_err(|e| CheckpointError::Format(format!("bad config in the metadata: {e}")))?,
        ),
        None => None,
    };
    let (weights, layout) = layout::weights_from_tensors(&tensors, config, base)?;
    Ok(LoadedModel {
        weights,
        layout,
        container,
    })
}

/// The bytes of pnlk's own model file.
pub fn model_bytes(w: &PointNetWeights) -> Result<Vec<u8>, CheckpointError> {
    let mut meta = BTreeMap::new();
    meta.insert(FORMAT_KEY.to_string(), FORMAT.to_string());
    meta.insert(
        CONFIG_KEY.to_string(),
        serde_json::to_string(&w.config).unwrap_or_default(),
    );
    safetensors::write(&layout::tensors_from_weights(w), &meta)
}

/// Saves a model in pnlk's format, atomically.
pub fn save_model(path: &Path, w: &PointNetWeights) -> Result<(), CheckpointError> {
    w.validate().map_err(|e| CheckpointError::Format(e.0))?;
    Ok(pnlk_io::write_atomic(path, &model_bytes(w)?)?)
}
