//! Seeded random perturbations: the reference's training and test generators.

use crate::{GeomError, Se3, Twist};
use nalgebra::Vector3;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal, UnitSphere};

/// The reference training generator: a twist with direction uniform on S⁵ and magnitude
/// uniform in `[0, max_magnitude]` (the reference uses 0.8). Returns the twist; `igt =
/// Se3::exp(&twist)` maps the template onto the source.
pub fn training_twist<R: Rng + ?Sized>(max_magnitude: f64, rng: &mut R) -> Twist {
    let mut u = Twist::from_fn(|_, _| StandardNormal.sample(rng));
    let n = u.norm();
    if n > 0.0 {
        u /= n;
    }
    let a = rng.random::<f64>() * max_magnitude;
    u * a
}

/// A perturbation of the reference's test protocol: a rotation of exactly `angle_deg` about an
/// axis uniform on S², and a translation uniform in `[0, max_translation]` on each axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestPerturbation {
    /// The rotation vector `ω` (radians), `|ω|` = the angle.
    pub rotation_vector: Vector3<f64>,
    /// The translation `t`.
    pub translation: Vector3<f64>,
}

impl TestPerturbation {
    /// Draws one.
    pub fn sample<R: Rng + ?Sized>(
        angle_deg: f64,
        max_translation: f64,
        rng: &mut R,
    ) -> Result<Self, GeomError> {
        if !angle_deg.is_finite() || !(0.0..=180.0).contains(&angle_deg) {
            return Err(GeomError::InvalidParameter(format!(
                "rotation angle {angle_deg}° is outside [0, 180]"
            )));
        }
        if !max_translation.is_finite() || max_translation < 0.0 {
            return Err(GeomError::InvalidParameter(format!(
                "maximum translation {max_translation} must be a finite number ≥ 0"
            )));
        }
        let axis: [f64; 3] = UnitSphere.sample(rng);
        let w = Vector3::from(axis) * angle_deg.to_radians();
        let t = Vector3::from_fn(|_, _| rng.random::<f64>() * max_translation);
        Ok(Self {
            rotation_vector: w,
            translation: t,
        })
    }

    /// The transform `(R = exp(ω), t)` (the "wt" convention), mapping template onto source.
    pub fn transform(&self) -> Se3 {
        Se3::from_rotation_vector_translation(&self.rotation_vector, &self.translation)
    }

    /// The row `(ω1, ω2, ω3, t1, t2, t3)` as the reference's perturbation files hold it.
    pub fn row(&self) -> [f64; 6] {
        let (w, t) = (self.rotation_vector, self.translation);
        [w.x, w.y, w.z, t.x, t.y, t.z]
    }
}
