//! Registration error measures.

use crate::Se3;
use crate::so3;

/// The geodesic angle between two rotations, in degrees: the angle of `R_aᵀ·R_b`.
pub fn rotation_error_deg(a: &Se3, b: &Se3) -> f64 {
    so3::angle(&(a.rotation.transpose() * b.rotation)).to_degrees()
}

/// The Euclidean distance between two translations.
pub fn translation_error(a: &Se3, b: &Se3) -> f64 {
    (a.translation - b.translation).norm()
}

/// Rotation (degrees) and translation errors of an estimate against the ground truth, both
/// mapping source onto template.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseError {
    /// Geodesic rotation error in degrees.
    pub rotation_deg: f64,
    /// Translation error, in the clouds' units.
    pub translation: f64,
}

impl PoseError {
    /// Compares an estimate with the ground truth.
    pub fn between(estimate: &Se3, truth: &Se3) -> Self {
        Self {
            rotation_deg: rotation_error_deg(estimate, truth),
            translation: translation_error(estimate, truth),
        }
    }

    /// Success at the given thresholds (the paper uses 5° and 0.01 in the unit box).
    pub fn within(&self, max_rotation_deg: f64, max_translation: f64) -> bool {
        self.rotation_deg < max_rotation_deg && self.translation < max_translation
    }
}

/// ADD-S, the symmetry-aware alignment error (Hinterstoisser et al. 2012; PoseCNN): the mean
/// distance from each source point moved by `estimate` to the nearest source point moved by
/// `truth`. A shape's symmetries cost nothing: a cylinder turned about its axis scores the
/// sampling gap, where the rotation error would say tens of degrees. In the clouds' units.
pub fn add_s(source: &[[f32; 3]], estimate: &Se3, truth: &Se3) -> Result<f64, crate::GeomError> {
    add_s_to(source, source, estimate, truth)
}

/// ADD-S against a denser `reference` sample of the source's surface (in the source's
/// frame): the nearest point is then sought among the reference's points moved by `truth`,
/// so that a symmetric solution scores the reference's sampling gap, not the source's.
pub fn add_s_to(
    source: &[[f32; 3]],
    reference: &[[f32; 3]],
    estimate: &Se3,
    truth: &Se3,
) -> Result<f64, crate::GeomError> {
    if source.is_empty() {
        return Err(crate::GeomError::EmptyCloud);
    }
    let truth_moved: Vec<[f32; 3]> = reference.iter().map(|p| truth.apply_f32(*p)).collect();
    let tree = crate::knn::NearestNeighbors::new(&truth_moved)?;
    let sum: f64 = source
        .iter()
        .map(|p| (tree.nearest(&estimate.apply_f32(*p)).1 as f64).sqrt())
        .sum();
    Ok(sum / source.len() as f64)
}

/// The ADD-S below which a registration counts as solved, as a share of the template's
/// largest extent (0.02 of the unit box): above the gap between neighbouring points of a
/// 10 000-point reference sample of a unit-size shape (0.005–0.01), where symmetric
/// solutions land, and near the ADD-S of a 5° / 0.01 error on an asymmetric shape.
pub const ADD_S_SUCCESS: f64 = 0.02;

/// The paper's success thresholds: rotation error below 5°, translation error below 0.01 (unit box).
pub const PAPER_THRESHOLDS: (f64, f64) = (5.0, 0.01);

/// A summary of registration errors for one setting (one angle, one method).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Number of registrations.
    pub count: usize,
    /// The fraction within the thresholds.
    pub success_rate: f64,
    /// Median rotation error, degrees.
    pub median_rotation_deg: f64,
    /// Median translation error.
    pub median_translation: f64,
    /// Mean rotation error, degrees.
    pub mean_rotation_deg: f64,
    /// Mean translation error.
    pub mean_translation: f64,
}

/// The median of `values` (the mean of the middle two for an even count; NaN when empty).
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

impl Summary {
    /// Summarises errors at the given thresholds (rotation degrees, translation).
    pub fn of(errors: &[PoseError], thresholds: (f64, f64)) -> Self {
        let n = errors.len();
        let ok = errors
            .iter()
            .filter(|e| e.within(thresholds.0, thresholds.1))
            .count();
        Summary {
            count: n,
            success_rate: if n == 0 {
                f64::NAN
            } else {
                ok as f64 / n as f64
            },
            median_rotation_deg: median(&errors.iter().map(|e| e.rotation_deg).collect::<Vec<_>>()),
            median_translation: median(&errors.iter().map(|e| e.translation).collect::<Vec<_>>()),
            mean_rotation_deg: errors.iter().map(|e| e.rotation_deg).sum::<f64>() / n.max(1) as f64,
            mean_translation: errors.iter().map(|e| e.translation).sum::<f64>() / n.max(1) as f64,
        }
    }
}
