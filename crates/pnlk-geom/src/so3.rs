//! SO(3): hat/vee, exponential and logarithm, with the reference's Taylor thresholds.

use nalgebra::{Matrix3, Vector3};

/// Below this angle (radians) `exp` uses Taylor series for its coefficients, as the reference.
pub const TAYLOR_THRESHOLD: f64 = 0.01;

/// The skew-symmetric matrix `[ω]×` with `[ω]× v = ω × v`.
pub fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The inverse of [`hat`]: the vector of the antisymmetric part of `m`.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// `sin θ / θ`, with its Taylor series below [`TAYLOR_THRESHOLD`].
pub fn sinc1(t: f64) -> f64 {
    if t < TAYLOR_THRESHOLD {
        let t2 = t * t;
        1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0))
    } else {
        t.sin() / t
    }
}

/// `(1 − cos θ) / θ²`, with its Taylor series below [`TAYLOR_THRESHOLD`].
pub fn sinc2(t: f64) -> f64 {
    if t < TAYLOR_THRESHOLD {
        let t2 = t * t;
        0.5 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)))
    } else {
        (1.0 - t.cos()) / (t * t)
    }
}

/// `(θ − sin θ) / θ³`, with its Taylor series below [`TAYLOR_THRESHOLD`].
pub fn sinc3(t: f64) -> f64 {
    if t < TAYLOR_THRESHOLD {
        let t2 = t * t;
        (1.0 / 6.0) * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)))
    } else {
        (t - t.sin()) / (t * t * t)
    }
}

/// The rotation `exp([ω]×) = I + s1·W + s2·W²`.
pub fn exp(w: &Vector3<f64>) -> Matrix3<f64> {
    let t = w.norm();
    let wh = hat(w);
    Matrix3::identity() + wh * sinc1(t) + wh * wh * sinc2(t)
}

/// The rotation angle of `r` in radians, in `[0, π]`.
///
/// Computed with `atan2` of the antisymmetric and symmetric parts, so it is accurate near 0 and
/// near π and never NaN for a finite input.
pub fn angle(r: &Matrix3<f64>) -> f64 {
    let s = vee(r).norm();
    let c = 0.5 * (r.trace() - 1.0);
    s.atan2(c)
}

/// The rotation vector `ω` with `exp(ω) = r`, `|ω| ∈ [0, π]`.
///
/// Correct near θ = 0 (series) and near θ = π (axis from the symmetric part, sign from the
/// antisymmetric part); the cosine is clamped, so round-off never gives NaN or a silent zero.
pub fn log(r: &Matrix3<f64>) -> Vector3<f64> {
    let a = vee(r); // = sin θ · n
    let s = a.norm();
    let c = (0.5 * (r.trace() - 1.0)).clamp(-1.0, 1.0);
    let theta = s.atan2(c);
    if c > -0.9 {
        // Away from π: ω = θ / sin θ · a, with the series for θ / sin θ near 0.
        a / sinc1(theta)
    } else {
        // Near π the antisymmetric part vanishes: n nᵀ = (B − cos θ I) / (1 − cos θ) with B
        // the symmetric part. Take the best-conditioned column.
        let b = (r + r.transpose()) * 0.5;
        let m = (b - Matrix3::identity() * c) / (1.0 - c);
        let k = (0..3)
            .max_by(|&i, &j| m[(i, i)].total_cmp(&m[(j, j)]))
            .unwrap_or(0);
        let col = m.column(k).into_owned();
        let mut n = col / m[(k, k)].max(f64::MIN_POSITIVE).sqrt();
        n /= n.norm().max(f64::MIN_POSITIVE);
        if n.dot(&a) < 0.0 {
            n = -n;
        }
        n * theta
    }
}

/// The closest rotation to `m` in the Frobenius norm (polar decomposition by SVD), with
/// determinant +1. Used to clean up matrices read from files.
pub fn orthonormalize(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => (u, vt),
        _ => return Matrix3::identity(),
    };
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    u * d * vt
}
