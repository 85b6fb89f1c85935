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
