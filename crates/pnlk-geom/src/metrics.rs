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
