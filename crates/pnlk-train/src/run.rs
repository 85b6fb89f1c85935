//! A training run's folder and files, its atomic writes, and the error type of training.

use std::path::{Path, PathBuf};

/// A training failure.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Reading or writing one of the run's files.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Settings that cannot be run.
    #[error("{0}")]
    Settings(String),
    /// A model that cannot be used (wrong widths, NaN, missing BatchNorm).
    #[error(transparent)]
    Model(#[from] pnlk::model::InvalidModel),
    /// A sample of the data set could not be made or read.
    #[error(transparent)]
    Data(#[from] pnlk_data::DataError),
    /// A geometric operation failed (a degenerate sample, a bad perturbation).
    #[error(transparent)]
    Geom(#[from] pnlk_geom::GeomError),
}

impl TrainError {
    /// Maps any error about `path` to [`TrainError::Io`].
    pub fn io<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> TrainError + '_ {
        move |e| TrainError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}

/// Paths of a run folder.
pub struct RunFiles {
    dir: PathBuf,
}

impl RunFiles {
    pub(crate) fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
        }
    }
    /// The run's settings, as used.
    pub fn settings(&self) -> PathBuf {
        self.dir.join("config.json")
    }
    /// The best model (pnlk format, for `pnlk register --model`).
    pub fn best(&self) -> PathBuf {
        self.dir.join("best.safetensors")
    }
    /// The last model (pnlk format).
    pub fn last(&self) -> PathBuf {
        self.dir.join("last.safetensors")
    }
    pub(crate) fn module(&self) -> PathBuf {
        self.dir.join("last.module.bpk")
    }
    pub(crate) fn optimizer(&self) -> PathBuf {
        self.dir.join("last.optimizer.bpk")
    }
    pub(crate) fn adam(&self) -> PathBuf {
        self.dir.join("last.adam.safetensors")
    }
    pub(crate) fn state(&self) -> PathBuf {
        self.dir.join("state.json")
    }
    /// The per-epoch log as CSV.
    pub fn log_csv(&self) -> PathBuf {
        self.dir.join("log.csv")
    }
}

/// Writes `path` atomically through `write`, which writes the file it is given (a temporary
/// beside `path`, renamed over it once complete; see [`pnlk_io::write_atomic_with`]).
pub(crate) fn atomic<E: std::fmt::Display>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), TrainError> {
    pnlk_io::write_atomic_with(path, write).map_err(TrainError::io(path))
}

/// Writes a run's per-epoch log to `path` as CSV, atomically.
pub(crate) fn write_log<T: serde::Serialize>(path: &Path, rows: &[T]) -> Result<(), TrainError> {
    let csv = pnlk_io::csv_bytes(rows).map_err(TrainError::io(path))?;
    pnlk_io::write_atomic(path, &csv).map_err(TrainError::io(path))
}
