//! The paper's cost curve: two different shapes centred at the same point, one rotated about
//! z through 360°; PointNetLK's feature residual ‖φ(R·A) − φ(B)‖ and ICP's cost (the mean
//! squared nearest-neighbour distance) against the angle. The ground-truth orientation is 0°.

use nalgebra::Vector3;
use pnlk::model::FeatureExtractor;
use pnlk_geom::knn::{NearestNeighbors, nearest_distances};
use pnlk_geom::{GeomError, PointCloud, Se3};
use serde::Serialize;

/// One angle's costs.
#[derive(Debug, Clone, Serialize)]
pub struct CostPoint {
    /// The rotation about z, degrees.
    pub angle_deg: f64,
    /// ‖φ(R·A) − φ(B)‖.
    pub feature_residual: f64,
    /// Mean squared distance from each rotated point of A to its nearest point of B.
    pub icp_cost: f64,
}

/// Costs at `steps` angles over [0°, 360°); both clouds are centred on their centroids first.
pub fn run(
    net: &dyn FeatureExtractor,
    a: &PointCloud,
    b: &PointCloud,
    steps: usize,
) -> Result<Vec<CostPoint>, GeomError> {
    let (mut a, mut b) = (a.clone(), b.clone());
    a.centre()?;
    b.centre()?;
    let fb = net.features(&[b.points()]);
    let tree = NearestNeighbors::new(b.points())?;
    (0..steps.max(1))
        .map(|i| {
            let deg = 360.0 * i as f64 / steps.max(1) as f64;
            let r = Se3::from_rotation_vector_translation(
                &Vector3::new(0.0, 0.0, deg.to_radians()),
                &Vector3::zeros(),
            );
            let moved = a.transformed(&r);
            let fa = net.features(&[moved.points()]);
            let residual = fa
                .iter()
                .zip(&fb)
                .map(|(x, y)| ((x - y) as f64).powi(2))
                .sum::<f64>()
                .sqrt();
            let d = nearest_distances(&tree, moved.points());
            let cost =
                d.iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>() / d.len().max(1) as f64;
            Ok(CostPoint {
                angle_deg: deg,
                feature_residual: residual,
                icp_cost: cost,
            })
        })
        .collect()
}
