//! Clouds from Python: `float32` bytes (N×3, little-endian, as `numpy.ndarray.tobytes()`
//! gives them) or a file path read by pnlk's readers, exactly as the CLI reads it.

use crate::errors;
use pnlk_geom::PointCloud;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::path::{Path, PathBuf};

/// A cloud as Python passes it.
#[derive(FromPyObject)]
pub enum CloudArg<'py> {
    /// N×3 `float32` values, row by row.
    Points(Bound<'py, PyBytes>),
    /// A file pnlk reads (PLY, PCD, OFF, OBJ, STL, XYZ/CSV/TXT, NPY).
    Path(PathBuf),
}

fn load(path: &Path, skip_invalid: bool) -> PyResult<pnlk_io::Loaded> {
    pnlk_io::load_with(path, &pnlk_io::LoadOptions { skip_invalid }).map_err(errors::io)
}

/// The points of N×3 `float32` bytes; non-finite rows dropped with `skip_invalid`, otherwise
/// an error naming the cloud (`what`) and the row.
fn points(what: &str, bytes: &[u8], skip_invalid: bool) -> PyResult<PointCloud> {
    if !bytes.len().is_multiple_of(12) {
        return Err(errors::setting(
            what,
            format!("{} bytes are not N×3 float32 values", bytes.len()),
        ));
    }
    let mut pts: Vec<[f32; 3]> = bytes
        .chunks_exact(12)
        .map(|c| {
            let v = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            [v(0), v(4), v(8)]
        })
        .collect();
    if skip_invalid {
        pts.retain(|p| p.iter().all(|v| v.is_finite()));
    }
    let cloud = PointCloud::new(pts);
    cloud
        .validate()
        .map_err(|e| errors::setting(what, format!("{e} (an array of shape (N, 3))")))?;
    Ok(cloud)
}

impl CloudArg<'_> {
    /// The cloud: the array's points, or the file's (a mesh's vertices, as `pnlk register`
    /// takes them).
    pub fn cloud(&self, what: &str, skip_invalid: bool) -> PyResult<PointCloud> {
        match self {
            CloudArg::Points(b) => points(what, b.as_bytes(), skip_invalid),
            CloudArg::Path(p) => Ok(load(p, skip_invalid)?.cloud),
        }
    }

    /// The model of scan-to-model registration: a mesh file's surface sampled densely, or the
    /// points as they are (`pnlk register --scan`'s rule).
    pub fn model_cloud(&self, skip_invalid: bool, seed: u64) -> PyResult<PointCloud> {
        match self {
            CloudArg::Points(b) => points("model", b.as_bytes(), skip_invalid),
            CloudArg::Path(p) => {
                pnlk::scan::model_cloud(&load(p, skip_invalid)?, seed).map_err(errors::geom)
            }
        }
    }
}

fn f32_bytes<'py>(py: Python<'py>, rows: &[[f32; 3]]) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = rows
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    PyBytes::new(py, &bytes)
}

/// A file's content: points (and normals) as `float32` bytes, triangles as `uint32` bytes.
pub fn read<'py>(py: Python<'py>, path: &Path, skip_invalid: bool) -> PyResult<Bound<'py, PyDict>> {
    let loaded = load(path, skip_invalid)?;
    let d = PyDict::new(py);
    d.set_item("points", f32_bytes(py, loaded.cloud.points()))?;
    d.set_item("normals", loaded.cloud.normals().map(|n| f32_bytes(py, n)))?;
    let faces = (!loaded.triangles.is_empty()).then(|| {
        let bytes: Vec<u8> = loaded
            .triangles
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        PyBytes::new(py, &bytes)
    });
    d.set_item("faces", faces)?;
    d.set_item("format", loaded.format.name())?;
    d.set_item("encoding", loaded.encoding)?;
    d.set_item("skipped", loaded.skipped)?;
    Ok(d)
}
