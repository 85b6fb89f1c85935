//! SE(3): rigid transforms `p' = R·p + t`, their exponential and logarithm.

use crate::GeomError;
use crate::so3;
use nalgebra::{Matrix3, Matrix4, Vector3, Vector6};

/// A twist `ξ = (ω1, ω2, ω3, v1, v2, v3)`: rotation first, as in the reference.
pub type Twist = Vector6<f64>;

/// A rigid transform `p' = R·p + t` in `f64`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3 {
    /// The rotation `R` (orthonormal, det +1).
    pub rotation: Matrix3<f64>,
    /// The translation `t`.
    pub translation: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Se3 {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// A transform from its parts; `rotation` is trusted to be a rotation.
    pub fn new(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// A pure translation.
    pub fn from_translation(t: Vector3<f64>) -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: t,
        }
    }

    /// `(R = exp(ω), t)`: the reference's "wt" row format (rotation vector, translation).
    pub fn from_rotation_vector_translation(w: &Vector3<f64>, t: &Vector3<f64>) -> Self {
        Self {
            rotation: so3::exp(w),
            translation: *t,
        }
    }

    /// The exponential of a twist: `R = exp(ω)`, `t = V·v`,
    /// `V = I + s2·W + s3·W²` (Taylor coefficients below θ = 0.01).
    pub fn exp(xi: &Twist) -> Self {
        let w = Vector3::new(xi[0], xi[1], xi[2]);
        let v = Vector3::new(xi[3], xi[4], xi[5]);
        let t = w.norm();
        let wh = so3::hat(&w);
        let wh2 = wh * wh;
        let r = Matrix3::identity() + wh * so3::sinc1(t) + wh2 * so3::sinc2(t);
        let vm = Matrix3::identity() + wh * so3::sinc2(t) + wh2 * so3::sinc3(t);
        Self {
            rotation: r,
            translation: vm * v,
        }
    }

    /// The twist `ξ` with `exp(ξ) = self`, `|ω| ∈ [0, π]`.
    pub fn log(&self) -> Twist {
        let w = so3::log(&self.rotation);
        let t = w.norm();
        let wh = so3::hat(&w);
        // V⁻¹ = I − ½W + c·W², c = (1 − θ sin θ / (2(1 − cos θ))) / θ².
        let c = if t < 1e-2 {
            let t2 = t * t;
            1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
        } else {
            (1.0 - t * t.sin() / (2.0 * (1.0 - t.cos()))) / (t * t)
        };
        let vinv = Matrix3::identity() - wh * 0.5 + wh * wh * c;
        let v = vinv * self.translation;
        Twist::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Se3) -> Se3 {
        Se3 {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The inverse transform `(Rᵀ, −Rᵀ·t)`.
    pub fn inverse(&self) -> Se3 {
        let rt = self.rotation.transpose();
        Se3 {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    /// Applies the transform to one point in `f64`.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// Applies the transform to an `f32` point, computing in `f64`.
    pub fn apply_f32(&self, p: [f32; 3]) -> [f32; 3] {
        let q = self.apply(&Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        [q.x as f32, q.y as f32, q.z as f32]
    }

    /// Rotates an `f32` direction (a normal), computing in `f64`.
    pub fn rotate_f32(&self, n: [f32; 3]) -> [f32; 3] {
        let q = self.rotation * Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        [q.x as f32, q.y as f32, q.z as f32]
    }

    /// The homogeneous 4×4 matrix.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rotation);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// The 4×4 matrix as rows, as written to JSON and text files.
    pub fn to_rows(&self) -> [[f64; 4]; 4] {
        let m = self.to_matrix();
        std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
    }

    /// A transform from a homogeneous 4×4 matrix.
    ///
    /// The last row must be `0 0 0 1` and the rotation block orthonormal with determinant +1
    /// to within `1e-4` (files keep a handful of digits); it is then re-orthonormalised.
    pub fn from_matrix(m: &Matrix4<f64>) -> Result<Se3, GeomError> {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(GeomError::NotRigid("it has a NaN or infinite entry".into()));
        }
        let last = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
        if last[..3].iter().any(|v| v.abs() > 1e-6) || (last[3] - 1.0).abs() > 1e-6 {
            return Err(GeomError::NotRigid(format!(
                "the last row is {last:?}, expected [0, 0, 0, 1]"
            )));
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > 1e-4 {
            return Err(GeomError::NotRigid(format!(
                "the rotation block is not orthonormal (|RᵀR − I| = {err:.2e})"
            )));
        }
        if r.determinant() < 0.0 {
            return Err(GeomError::NotRigid(
                "the rotation block is a reflection (det < 0)".into(),
            ));
        }
        Ok(Se3 {
            rotation: so3::orthonormalize(&r),
            translation: m.fixed_view::<3, 1>(0, 3).into_owned(),
        })
    }

    /// The rotation angle in degrees, in `[0, 180]`.
    pub fn angle_deg(&self) -> f64 {
        so3::angle(&self.rotation).to_degrees()
    }
}

impl std::ops::Mul for Se3 {
    type Output = Se3;
    fn mul(self, rhs: Se3) -> Se3 {
        self.compose(&rhs)
    }
}
