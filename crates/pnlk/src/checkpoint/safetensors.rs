//! A small, checked reader and writer of the safetensors format: an 8-byte little-endian header
//! length, a JSON header (`name → {dtype, shape, data_offsets}`, optional `__metadata__`), then
//! the raw little-endian data.

use super::{CheckpointError, Tensor};
use std::collections::BTreeMap;

/// The tensors of a safetensors file, and its string metadata.
pub type Contents = (BTreeMap<String, Tensor>, BTreeMap<String, String>);

/// Whether bytes look like a safetensors file.
pub fn is_safetensors(bytes: &[u8]) -> bool {
    bytes.len() >= 9 && {
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap_or([0; 8]));
        n as u128 + 8 <= bytes.len() as u128 && bytes[8] == b'{'
    }
}

/// Parses a safetensors file.
pub fn read(bytes: &[u8]) -> Result<Contents, CheckpointError> {
    let bad = |m: String| CheckpointError::Format(format!("safetensors: {m}"));
    if bytes.len() < 8 {
        return Err(bad(
            "the file is shorter than its 8-byte header length".into()
        ));
    }
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap_or([0; 8]));
    if n > (bytes.len() - 8) as u64 {
        return Err(bad(format!(
            "the header claims {n} bytes, the file has {}",
            bytes.len() - 8
        )));
    }
    let header = &bytes[8..8 + n as usize];
    let data = &bytes[8 + n as usize..];
    let v: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| bad(format!("invalid JSON header: {e}")))?;
    let obj = v
        .as_object()
        .ok_or_else(|| bad("the header is not a JSON object".into()))?;
    let mut tensors = BTreeMap::new();
    let mut meta = BTreeMap::new();
    for (name, t) in obj {
        if name == "__metadata__" {
            if let Some(m) = t.as_object() {
                for (k, v) in m {
                    meta.insert(k.clone(), v.as_str().unwrap_or_default().to_string());
                }
            }
            continue;
        }
        let dtype = t["dtype"]
            .as_str()
            .ok_or_else(|| bad(format!("tensor {name:?} has no dtype")))?;
        let shape: Vec<usize> = t["shape"]
            .as_array()
            .ok_or_else(|| bad(format!("tensor {name:?} has no shape")))?
            .iter()
            .map(|d| d.as_u64().map(|d| d as usize))
            .collect::<Option<_>>()
            .ok_or_else(|| bad(format!("tensor {name:?} has a bad shape")))?;
        let off = t["data_offsets"].as_array().filter(|o| o.len() == 2);
        let (a, b) = match off.map(|o| (o[0].as_u64(), o[1].as_u64())) {
            Some((Some(a), Some(b))) if a <= b && b <= data.len() as u64 => {
                (a as usize, b as usize)
            }
            _ => {
                return Err(bad(format!(
                    "tensor {name:?} has data offsets outside the file"
                )));
            }
        };
        let tensor = Tensor::from_le_bytes(dtype, shape, &data[a..b])
            .map_err(|m| bad(format!("tensor {name:?}: {m}")))?;
        tensors.insert(name.clone(), tensor);
    }
    Ok((tensors, meta))
}

/// Serialises f32 tensors and metadata.
pub fn write(tensors: &BTreeMap<String, Tensor>, meta: &BTreeMap<String, String>) -> Vec<u8> {
    let mut header = serde_json::Map::new();
    if !meta.is_empty() {
        header.insert(
            "__metadata__".into(),
            serde_json::to_value(meta).unwrap_or_default(),
        );
    }
    let mut data = Vec::new();
    for (name, t) in tensors {
        let start = data.len();
        for v in &t.data {
            data.extend_from_slice(&v.to_le_bytes());
        }
        header.insert(
            name.clone(),
            serde_json::json!({ "dtype": "F32", "shape": t.shape, "data_offsets": [start, data.len()] }),
        );
    }
    let mut h = serde_json::to_vec(&header).unwrap_or_default();
    while !h.len().is_multiple_of(8) {
        h.push(b' ');
    }
    let mut out = (h.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&h);
    out.extend_from_slice(&data);
    out
}
