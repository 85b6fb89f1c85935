//! pnlk's errors as Python exceptions: a bad cloud or setting is a `ValueError`, anything about
//! a file an `OSError` (`FileNotFoundError`, `PermissionError` where those fit), always with
//! pnlk's message, which names the file or the cloud and what is wrong.

use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyPermissionError, PyValueError};

/// A cloud that cannot be registered (empty, NaN/Inf, degenerate, a singular Jacobian).
pub fn geom(e: pnlk_geom::GeomError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A file that cannot be read: missing, unreadable, malformed or of an unknown format.
pub fn io(e: pnlk_io::Error) -> PyErr {
    let message = e.to_string();
    match &e {
        pnlk_io::Error::Io { source, .. } => match source.kind() {
            std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
            std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(message),
            _ => PyOSError::new_err(message),
        },
        _ => PyOSError::new_err(message),
    }
}

/// A model file that cannot be read.
pub fn checkpoint(e: pnlk::checkpoint::CheckpointError) -> PyErr {
    match e {
        pnlk::checkpoint::CheckpointError::Io(e) => io(e),
        other => PyOSError::new_err(other.to_string()),
    }
}

/// Weights that do not make a usable network.
pub fn model(e: pnlk::model::InvalidModel) -> PyErr {
    PyValueError::new_err(format!("not a usable PointNet: {e}"))
}

/// A setting with a value it cannot take.
pub fn setting(name: &str, message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{name}: {message}"))
}
