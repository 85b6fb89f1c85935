//! The PointNet feature extractor φ: its description, its weights, and the fused CPU path that
//! evaluates it.

mod config;
mod fused;
pub mod kernels;
mod weights;

pub use config::{PointNetConfig, Pooling};
pub use fused::FusedPointNet;
pub use weights::{BatchNorm, Layer, PointNetWeights, transpose};

/// Weights or a config that do not describe a usable PointNet (wrong sizes, NaN, bad widths).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct InvalidModel(pub String);

/// Anything that maps point clouds to global feature vectors: the fused CPU path, or a burn
/// model on any backend. The LK loop is generic over it.
pub trait FeatureExtractor: Sync {
    /// The length K of a feature vector.
    fn dim(&self) -> usize;

    /// The features of each cloud, `clouds.len() × dim()` values, row by row.
    ///
    /// # Panics
    /// May panic on an empty cloud; callers check.
    fn features(&self, clouds: &[&[[f32; 3]]]) -> Vec<f32>;

    /// f0 = φ(points) and the analytic Jacobian `K × 6` (row-major) of `φ(exp(ξ)·points)` at
    /// ξ = 0, where the model supports it (max pooling).
    fn analytic_jacobian(&self, points: &[[f32; 3]]) -> Option<(Vec<f32>, Vec<f64>)> {
        let _ = points;
        None
    }
}
