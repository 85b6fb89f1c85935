//! The experiments' one error type: what went wrong, with its source.

/// An error from an experiment, the demo or a benchmark.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] pnlk_io::Error),
    /// A data set could not be opened or a sample made.
    #[error(transparent)]
    Data(#[from] pnlk_data::DataError),
    /// A cloud is degenerate or a parameter out of range.
    #[error(transparent)]
    Geom(#[from] pnlk_geom::GeomError),
    /// A registration or a model failed.
    #[error(transparent)]
    Core(#[from] pnlk::Error),
    /// A result could not be formatted as CSV or JSON.
    #[error("cannot format {what}: {message}")]
    Format {
        /// The file being made.
        what: String,
        /// Why.
        message: String,
    },
    /// Settings that cannot be run.
    #[error("{0}")]
    Settings(String),
}

impl LabError {
    /// Maps a formatting error of `what` (a file name) to [`LabError::Format`].
    pub fn format<E: std::fmt::Display>(what: &str) -> impl Fn(E) -> LabError + '_ {
        move |e| LabError::Format {
            what: what.to_string(),
            message: e.to_string(),
        }
    }
}
