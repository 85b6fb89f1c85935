//! Local surface shape by principal component analysis over nearest neighbours: normals (the
//! direction of least spread) and the regularised plane covariances of generalized ICP.

use crate::{GeomError, NearestNeighbors};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// The normal at every point: the direction of least spread of its `k` nearest neighbours
/// (itself included). Orientation is arbitrary. Points whose neighbourhood is degenerate get the
/// best direction available (never NaN).
pub fn estimate_normals(points: &[[f32; 3]], k: usize) -> Result<Vec<[f32; 3]>, GeomError> {
    let tree = NearestNeighbors::new(points)?;
    Ok(estimate_normals_with(&tree, points, k))
}

/// [`estimate_normals`] with a kd-tree already built over `points`.
pub fn estimate_normals_with(
    tree: &NearestNeighbors,
    points: &[[f32; 3]],
    k: usize,
) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| {
            let eig = neighbourhood(tree, points, p, k);
            let n = eig.eigenvectors.column(order(&eig)[0]);
            let len = n.norm();
            if len > 0.0 && len.is_finite() {
                [
                    (n[0] / len) as f32,
                    (n[1] / len) as f32,
                    (n[2] / len) as f32,
                ]
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect()
}

/// The spread along the normal of a plane covariance, against 1 along the surface (Segal,
/// Haehnel and Thrun's ε). Their 1e-3 (small_gicp's default too) trusts planes that sparse
/// samples estimate poorly: on 1000-point bunny scans 1e-2 converged on more pairs (100% of
/// the five well-overlapping pairs from up to 45°, against 88–100%) and changes nothing on
/// dense clouds.
pub const PLANE_EPSILON: f64 = 1e-2;

/// Generalized ICP's covariance at every point (Segal, Haehnel, Thrun, RSS 2009): the PCA
/// frame of its `k` nearest neighbours with the spreads replaced by (ε, 1, 1), a thin disc
/// in the local tangent plane, whatever the sampling density. Always finite and positive
/// definite.
pub fn plane_covariances_with(
    tree: &NearestNeighbors,
    points: &[[f32; 3]],
    k: usize,
) -> Vec<Matrix3<f64>> {
    points
        .iter()
        .map(|p| {
            let eig = neighbourhood(tree, points, p, k);
            let u = eig.eigenvectors;
            if !u.iter().all(|x| x.is_finite()) {
                return Matrix3::identity();
            }
            let [a, b, c] = order(&eig);
            let d = |i: usize, s: f64| {
                let e = u.column(i);
                e * e.transpose() * (s / e.norm_squared().max(f64::MIN_POSITIVE))
            };
            d(a, PLANE_EPSILON) + d(b, 1.0) + d(c, 1.0)
        })
        .collect()
}

/// The eigen-decomposition of the scatter of the `k` (at least 3) nearest neighbours of `p`.
fn neighbourhood(
    tree: &NearestNeighbors,
    points: &[[f32; 3]],
    p: &[f32; 3],
    k: usize,
) -> SymmetricEigen<f64, nalgebra::U3> {
    let nb = tree.k_nearest(p, k.max(3));
    let v = |i: usize| {
        let q = points[i];
        Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64)
    };
    let mean = nb.iter().map(|&(i, _)| v(i)).sum::<Vector3<f64>>() / nb.len().max(1) as f64;
    let cov: Matrix3<f64> = nb
        .iter()
        .map(|&(i, _)| (v(i) - mean) * (v(i) - mean).transpose())
        .sum();
    cov.symmetric_eigen()
}

/// The eigenvector indices by increasing eigenvalue.
fn order(eig: &SymmetricEigen<f64, nalgebra::U3>) -> [usize; 3] {
    let mut i = [0, 1, 2];
    i.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    i
}
