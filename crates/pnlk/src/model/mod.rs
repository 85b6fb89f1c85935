//! The PointNet feature extractor φ: its description, its weights, and the fused CPU path that
//! evaluates it.

pub mod bf16;
mod config;
mod fused;
pub mod kernels;
mod weights;

pub use config::{PointNetConfig, Pooling};
pub use fused::{Bf16Unsupported, FusedPointNet, Precision, PrecisionSetting};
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

    /// How each channel is pooled over the points: the feature of a union of clouds is the
    /// max (or the size-weighted mean) of theirs.
    fn pooling(&self) -> Pooling;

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

    /// The same features restricted to `channels` (indices below [`Self::dim`]), computed
    /// for less where the model can skip the others; `None` where it cannot.
    fn narrowed(&self, channels: &[usize]) -> Option<Box<dyn FeatureExtractor>> {
        let _ = channels;
        None
    }
}

/// The features of clouds seen through visibility masks (`true`: visible, one per point): each
/// cloud pooled over its visible points only, as a mask before pooling does (the burn model
/// takes the same masks as a tensor; the parity tests hold the two together). Clouds and
/// their visible parts may differ in size. An error names a mask of the wrong length or one
/// that leaves no point visible.
pub fn masked_features(
    net: &dyn FeatureExtractor,
    clouds: &[&[[f32; 3]]],
    masks: &[&[bool]],
) -> Result<Vec<f32>, pnlk_geom::GeomError> {
    use pnlk_geom::GeomError::InvalidParameter;
    if clouds.len() != masks.len() {
        return Err(InvalidParameter(format!(
            "{} masks for {} clouds",
            masks.len(),
            clouds.len()
        )));
    }
    let visible = clouds
        .iter()
        .zip(masks)
        .enumerate()
        .map(|(i, (c, m))| {
            if c.len() != m.len() {
                return Err(InvalidParameter(format!(
                    "cloud {i}: a mask of {} values for {} points",
                    m.len(),
                    c.len()
                )));
            }
            let v: Vec<[f32; 3]> = c
                .iter()
                .zip(*m)
                .filter(|(_, s)| **s)
                .map(|(p, _)| *p)
                .collect();
            if v.is_empty() {
                return Err(InvalidParameter(format!(
                    "cloud {i}: the visibility mask leaves no point visible"
                )));
            }
            Ok(v)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&[[f32; 3]]> = visible.iter().map(|v| v.as_slice()).collect();
    Ok(net.features(&refs))
}
