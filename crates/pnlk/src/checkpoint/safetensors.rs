//! The safetensors format through the `safetensors` crate (Hugging Face's, fuzzed upstream):
//! an 8-byte little-endian header length, a JSON header (`name → {dtype, shape,
//! data_offsets}`, optional `__metadata__`), then the raw little-endian data. Tensors are
//! converted to `f32` on reading; pnlk writes `F32`.

use super::{CheckpointError, Tensor};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::{BTreeMap, HashMap};

/// The tensors of a safetensors file, and its string metadata.
pub type Contents = (BTreeMap<String, Tensor>, BTreeMap<String, String>);

/// Whether bytes look like a safetensors file.
pub fn is_safetensors(bytes: &[u8]) -> bool {
    bytes.len() >= 9 && {
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap_or([0; 8]));
        n as u128 + 8 <= bytes.len() as u128 && bytes[8] == b'{'
    }
}

/// The name [`Tensor::from_le_bytes`] knows a dtype by (`None`: not a number pnlk converts).
fn dtype_name(d: Dtype) -> Option<&'static str> {
    Some(match d {
        Dtype::F32 => "F32",
        Dtype::F64 => "F64",
        Dtype::F16 => "F16",
        Dtype::BF16 => "BF16",
        Dtype::I32 => "I32",
        Dtype::I64 => "I64",
        _ => return None,
    })
}

/// Parses a safetensors file.
pub fn read(bytes: &[u8]) -> Result<Contents, CheckpointError> {
    let bad = |m: String| CheckpointError::Format(format!("safetensors: {m}"));
    let file = SafeTensors::deserialize(bytes).map_err(|e| bad(e.to_string()))?;
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| bad(e.to_string()))?;
    let meta = header
        .metadata()
        .iter()
        .flatten()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let mut tensors = BTreeMap::new();
    for (name, view) in file.tensors() {
        let dtype = dtype_name(view.dtype()).ok_or_else(|| {
            bad(format!(
                "tensor {name:?}: unsupported dtype {:?}",
                view.dtype()
            ))
        })?;
        let tensor = Tensor::from_le_bytes(dtype, view.shape().to_vec(), view.data())
            .map_err(|e| bad(format!("tensor {name:?}: {e}")))?;
        tensors.insert(name, tensor);
    }
    Ok((tensors, meta))
}

/// Serialises f32 tensors and metadata.
pub fn write(
    tensors: &BTreeMap<String, Tensor>,
    meta: &BTreeMap<String, String>,
) -> Result<Vec<u8>, CheckpointError> {
    let bad =
        |e: safetensors::SafeTensorError| CheckpointError::Format(format!("safetensors: {e}"));
    let bytes: Vec<(&String, Vec<u8>)> = tensors
        .iter()
        .map(|(name, t)| (name, t.data.iter().flat_map(|v| v.to_le_bytes()).collect()))
        .collect();
    let views = bytes
        .iter()
        .map(|(name, data)| {
            let t = &tensors[*name];
            TensorView::new(Dtype::F32, t.shape.clone(), data).map(|v| (name.as_str(), v))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(bad)?;
    let info: Option<HashMap<String, String>> =
        (!meta.is_empty()).then(|| meta.iter().map(|(k, v)| (k.clone(), v.clone())).collect());
    safetensors::serialize(views, info).map_err(bad)
}
