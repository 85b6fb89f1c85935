//! `pnlk.Model`: a feature network ready to register with, from the built-in model or a file.
//! It pickles as pnlk's own model file (safetensors bytes), so Ray and multiprocessing can
//! ship it to workers once.

use crate::errors;
use pnlk::checkpoint::{LoadedModel, model_bytes, parse_model};
use pnlk::model::{FusedPointNet, PointNetConfig, Pooling, Precision, PrecisionSetting};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};
use std::path::PathBuf;

/// A PointNet feature network for registration: `Model.builtin()` (the one pnlk ships) or
/// `Model.load(path)` (a pnlk model file, or a PointNetLK checkpoint: learning3d or the
/// original, safetensors or PyTorch .pth/.t7, read without executing anything).
#[pyclass(frozen, module = "pnlk._pnlk", name = "Model")]
pub struct Model {
    net: FusedPointNet,
    /// The network for scans where it differs from `net` ([`pnlk::scan::precision`]).
    scan_net: Option<FusedPointNet>,
    loaded: LoadedModel,
    name: String,
}

impl Model {
    fn new(loaded: LoadedModel, name: String, precision: &str) -> PyResult<Self> {
        let setting = precision.parse::<PrecisionSetting>().map_err(|_| {
            errors::setting(
                "precision",
                format!("{precision:?} is not \"auto\", \"f32\" or \"bf16\""),
            )
        })?;
        let asked = setting
            .resolve()
            .map_err(|e| errors::setting("precision", e))?;
        let net = FusedPointNet::new(&loaded.weights)
            .map_err(errors::model)?
            .with_precision(asked);
        let for_scans =
            pnlk::scan::precision(setting).map_err(|e| errors::setting("precision", e))?;
        let scan_net =
            (for_scans != net.precision()).then(|| net.clone().with_precision(for_scans));
        Ok(Self {
            net,
            scan_net,
            loaded,
            name,
        })
    }

    /// The network.
    pub fn net(&self) -> &FusedPointNet {
        &self.net
    }

    /// The network for scan-to-model registration (`"auto"` is f32 there).
    pub fn net_for_scans(&self) -> &FusedPointNet {
        self.scan_net.as_ref().unwrap_or(&self.net)
    }
}

#[pymethods]
impl Model {
    /// A model built into pnlk: `"built-in"` (trained by `pnlk train lk` on procedural
    /// shapes) or `"partial"` (that one fine-tuned on partial views, for `scan=True`).
    /// `precision`: "auto" (bf16 where the CPU has AVX512-BF16, else f32), "f32" or "bf16",
    /// the arithmetic of the network's last layer (the CLI's `--precision`).
    #[staticmethod]
    #[pyo3(signature = (name = "built-in", precision = "auto"))]
    fn builtin(name: &str, precision: &str) -> PyResult<Self> {
        let loaded = pnlk::builtin::by_name(name)
            .ok_or_else(|| {
                errors::setting(
                    "name",
                    format!(
                        "{name:?} is not a built-in model ({:?} or {:?})",
                        pnlk::builtin::DEFAULT_NAME,
                        pnlk::builtin::PARTIAL_NAME
                    ),
                )
            })?
            .map_err(errors::checkpoint)?;
        Self::new(loaded, name.into(), precision)
    }

    /// Reads a model file. `pooling` applies to reference checkpoints, which do not record
    /// it ("max" or "avg"); pnlk's own files carry theirs.
    #[staticmethod]
    #[pyo3(signature = (path, pooling = "max", precision = "auto"))]
    fn load(path: PathBuf, pooling: &str, precision: &str) -> PyResult<Self> {
        let pooling: Pooling = pooling
            .parse()
            .map_err(|_| errors::setting("pooling", format!("{pooling:?} is not max or avg")))?;
        let base = PointNetConfig {
            pooling,
            ..PointNetConfig::default()
        };
        let loaded = pnlk::checkpoint::load_model(&path, &base).map_err(errors::checkpoint)?;
        Self::new(loaded, path.display().to_string(), precision)
    }

    /// A model from the bytes of a pnlk model file (what `to_bytes` and pickling give).
    #[staticmethod]
    #[pyo3(signature = (data, name = "bytes".to_string(), precision = "auto"))]
    fn from_bytes(data: &[u8], name: String, precision: &str) -> PyResult<Self> {
        let loaded = parse_model(data, &PointNetConfig::default()).map_err(errors::checkpoint)?;
        Self::new(loaded, name, precision)
    }

    /// The model as the bytes of a pnlk model file (safetensors).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = model_bytes(&self.loaded.weights).map_err(errors::checkpoint)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// Where the model came from: "built-in" or the file.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// "max" or "avg".
    #[getter]
    fn pooling(&self) -> String {
        self.loaded.weights.config.pooling.to_string()
    }

    /// The arithmetic of the network's last layer: "bf16" where the CPU has AVX512-BF16
    /// (about twice as fast), else "f32".
    #[getter]
    fn precision(&self) -> &'static str {
        self.net.precision().name()
    }

    /// The layout the file's tensors were in (pnlk, learning3d, original…).
    #[getter]
    fn layout(&self) -> &'static str {
        self.loaded.layout.name()
    }

    fn __repr__(&self) -> String {
        format!(
            "Model({:?}, pooling={:?}, layout={:?})",
            self.name,
            self.pooling(),
            self.layout()
        )
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let make = py.get_type::<Model>().getattr("from_bytes")?;
        // An f32 model stays f32; a bf16 one is "auto" (bf16 again where the worker's CPU
        // has it).
        let precision = match slf.get().net.precision() {
            Precision::F32 => "f32",
            Precision::Bf16 => "auto",
        };
        let args = (slf.get().to_bytes(py)?, slf.get().name.clone(), precision);
        (make, args).into_pyobject(py)
    }
}
