//! Surface normals by principal component analysis over nearest neighbours.

use crate::{GeomError, NearestNeighbors};
use nalgebra::{Matrix3, Vector3};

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
    let k = k.max(3);
    points
        .iter()
        .map(|p| {
            let nb = tree.k_nearest(p, k);
            let v = |i: usize| {
                let q = points[i];
                Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64)
            };
            let mean = nb.iter().map(|&(i, _)| v(i)).sum::<Vector3<f64>>() / nb.len().max(1) as f64;
            let cov: Matrix3<f64> = nb
                .iter()
                .map(|&(i, _)| (v(i) - mean) * (v(i) - mean).transpose())
                .sum();
            let eig = cov.symmetric_eigen();
            let j = (0..3)
                .min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))
                .unwrap_or(0);
            let n = eig.eigenvectors.column(j);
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
