//! The core's one error type: what went wrong in a registration, with its source.

/// An error from a registration or from loading a model.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A cloud cannot be registered (empty, NaN/Inf, degenerate, a singular Jacobian).
    #[error(transparent)]
    Geom(#[from] pnlk_geom::GeomError),
    /// A model file could not be read or written.
    #[error(transparent)]
    Checkpoint(#[from] crate::checkpoint::CheckpointError),
    /// Weights that do not describe a usable PointNet.
    #[error(transparent)]
    InvalidModel(#[from] crate::model::InvalidModel),
}
