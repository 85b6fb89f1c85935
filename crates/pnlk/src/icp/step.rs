//! One ICP step for each error model, from matched pairs.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use pnlk_geom::Se3;

fn v(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// The rigid transform minimising `Σ |R·a + t − b|²` (Kabsch, with the reflection fix).
pub fn best_fit(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Option<Se3> {
    if a.len() != b.len() || a.is_empty() {
        return None;
    }
    let n = a.len() as f64;
    let ca = a.iter().sum::<Vector3<f64>>() / n;
    let cb = b.iter().sum::<Vector3<f64>>() / n;
    let h: Matrix3<f64> = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p - ca) * (q - cb).transpose())
        .sum();
    kabsch(&h, &ca, &cb)
}

fn kabsch(h: &Matrix3<f64>, ca: &Vector3<f64>, cb: &Vector3<f64>) -> Option<Se3> {
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    let g = Se3::new(r, cb - r * ca);
    g.to_matrix().iter().all(|x| x.is_finite()).then_some(g)
}

/// The point-to-point step for `pairs` of (moved source, template) indices.
pub fn point_to_point(
    moved: &[[f32; 3]],
    template: &[[f32; 3]],
    pairs: &[(usize, usize, f64)],
) -> Option<Se3> {
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let ca = pairs
        .iter()
        .map(|&(i, _, _)| v(&moved[i]))
        .sum::<Vector3<f64>>()
        / n;
    let cb = pairs
        .iter()
        .map(|&(_, j, _)| v(&template[j]))
        .sum::<Vector3<f64>>()
        / n;
    let h: Matrix3<f64> = pairs
        .iter()
        .map(|&(i, j, _)| (v(&moved[i]) - ca) * (v(&template[j]) - cb).transpose())
        .sum();
    kabsch(&h, &ca, &cb)
}

/// The linearised point-to-plane step: minimises `Σ ((p + ω×p + t − q)·n)²` over (ω, t) and
/// returns `(exp(ω), t)`. `None` when the system is singular (e.g. all normals parallel).
pub fn point_to_plane(
    moved: &[[f32; 3]],
    template: &[[f32; 3]],
    normals: &[[f32; 3]],
    pairs: &[(usize, usize, f64)],
) -> Option<Se3> {
    if pairs.len() < 6 || normals.len() != template.len() {
        return None;
    }
    let mut ata = Matrix6::<f64>::zeros();
    let mut atb = Vector6::<f64>::zeros();
    for &(i, j, _) in pairs {
        let p = v(&moved[i]);
        let q = v(&template[j]);
        let n = v(&normals[j]);
        let c = p.cross(&n);
        let a = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
        let b = -(p - q).dot(&n);
        ata += a * a.transpose();
        atb += a * b;
    }
    let x = ata.cholesky()?.solve(&atb);
    if x.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(Se3::new(
        pnlk_geom::so3::exp(&Vector3::new(x[0], x[1], x[2])),
        Vector3::new(x[3], x[4], x[5]),
    ))
}

/// The generalized-ICP (plane-to-plane) Gauss–Newton step: minimises
/// `Σ rᵀ (C_q + R C_p Rᵀ)⁻¹ r` with `r = q − (p + ω×p + t)` over (ω, t), the covariances held
/// at the current rotation. `moved_cov` holds the source covariances already rotated by it.
/// `None` when the system is singular.
pub fn plane_to_plane(
    moved: &[[f32; 3]],
    moved_cov: &[Matrix3<f64>],
    template: &[[f32; 3]],
    template_cov: &[Matrix3<f64>],
    pairs: &[(usize, usize, f64)],
) -> Option<Se3> {
    if pairs.len() < 6 || moved_cov.len() != moved.len() || template_cov.len() != template.len() {
        return None;
    }
    let (h, g) = pairs
        .iter()
        .map(|&(i, j, _)| {
            let p = v(&moved[i]);
            let r = v(&template[j]) - p;
            let w = (template_cov[j] + moved_cov[i])
                .try_inverse()
                .unwrap_or_else(Matrix3::zeros);
            // r(ω, t) ≈ r + [p]× ω − t: the Jacobian is [ [p]× | −I ].
            let mut jac = nalgebra::Matrix3x6::<f64>::zeros();
            jac.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&pnlk_geom::so3::hat(&p));
            jac.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-Matrix3::identity()));
            let jtw = jac.transpose() * w;
            (jtw * jac, jtw * r)
        })
        .fold((Matrix6::zeros(), Vector6::zeros()), |a, b| {
            (a.0 + b.0, a.1 + b.1)
        });
    let x = h.cholesky()?.solve(&(-g));
    if x.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(Se3::new(
        pnlk_geom::so3::exp(&Vector3::new(x[0], x[1], x[2])),
        Vector3::new(x[3], x[4], x[5]),
    ))
}
