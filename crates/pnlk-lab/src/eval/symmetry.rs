//! Which shapes have a rotational symmetry, so that `pnlk eval` can judge each pair as the
//! issue on global registration asks: asymmetric shapes by rotation and translation (5° /
//! 0.01), symmetric ones by ADD-S ([`super::Trial::symmetry_aware_success`]).
//!
//! A shape counts as symmetric when a rotation at least [`MIN_SYMMETRY_DEG`] from the
//! identity lays a sample of it on a disjoint sample of it as closely (ADD-S, within
//! [`SYMMETRY_MARGIN`]) as the identity does: a bottle about its axis, a box turned end for
//! end; not the procedural vehicle turned end for end, which ADD-S < 0.02 may still forgive.
//! Found by point-to-plane ICP from the turned starts of an SO(3) grid, the best fit kept.

use pnlk::icp::{IcpConfig, IcpMethod, icp};
use pnlk_geom::knn::{NearestNeighbors, nearest_distances};
use pnlk_geom::metrics::ADD_S_SUCCESS;
use pnlk_geom::{GeomError, PointCloud, Se3, rng};
use rayon::prelude::*;

/// The least angle of a self-map that counts as a symmetry, degrees: beyond the 5° of the
/// success threshold, so that ICP settling near the identity is not one.
pub const MIN_SYMMETRY_DEG: f64 = 10.0;

/// How far above the floor (the sample's ADD-S against the disjoint reference at the
/// identity, 0.005–0.015 by the shape's area) a self-map's ADD-S may lie, as a share of the
/// shape's extent: exact symmetries (boxes, cylinders, tori, bottles) lie within 0.0005 of
/// it, near ones (a vehicle, some ModelNet meshes turned end for end) 0.004–0.014 above.
pub const SYMMETRY_MARGIN: f64 = 0.002;

/// Starts of the self-registration: a grid this dense leaves no rotation more than about
/// 35° from a start, within ICP's basin on a shape onto itself.
const STARTS: usize = 72;

/// Points of the sample laid on the dense shape.
const POINTS: usize = 500;

/// The dense shape is cut to this many points for the nearest-neighbour searches.
const REFERENCE_POINTS: usize = 5000;

/// A rotation (about the shape's centroid) that lays a shape on itself.
#[derive(Debug, Clone, Copy)]
pub struct SelfSymmetry {
    /// Its angle, degrees.
    pub angle_deg: f64,
    /// ADD-S of the shape laid on itself by it, as a share of the shape's largest extent.
    pub add_s: f64,
}

/// The best-fitting rotation at least [`MIN_SYMMETRY_DEG`] from the identity that lays
/// `dense` (a dense surface sample) on itself, where its ADD-S lies within
/// [`SYMMETRY_MARGIN`] of the identity's (and below [`ADD_S_SUCCESS`]): `None` for an
/// asymmetric shape.
pub fn self_symmetry(dense: &PointCloud, seed: u64) -> Result<Option<SelfSymmetry>, GeomError> {
    dense.validate()?;
    let extent = dense.bounding_box().map_or(0.0, |b| b.max_extent() as f64);
    if !(extent > 0.0 && extent.is_finite()) {
        return Err(GeomError::ZeroExtent);
    }
    // Disjoint: the sample's distance to the reference at the identity is then the floor
    // that a perfect self-map also meets.
    let mut order: Vec<usize> = (0..dense.len()).collect();
    rand::seq::SliceRandom::shuffle(order.as_mut_slice(), &mut rng(seed));
    let n = (dense.len() / 2).min(POINTS);
    let sample = dense.select(&order[..n]).without_normals();
    let rest = &order[n..];
    let reference = dense
        .select(&rest[..rest.len().min(REFERENCE_POINTS)])
        .without_normals();
    // Normals once, not in each of the starts' ICP.
    let normals = pnlk_geom::normals::estimate_normals(reference.points(), 20)?;
    let reference = PointCloud::with_normals(reference.points().to_vec(), normals)?;
    // ADD-S of the sample moved by `g` against the reference (the truth: the identity), on one
    // tree for every start.
    let tree = NearestNeighbors::new(reference.points())?;
    let add_s = |g: &Se3| {
        let moved: Vec<[f32; 3]> = sample.points().iter().map(|p| g.apply_f32(*p)).collect();
        let d = nearest_distances(&tree, &moved);
        d.iter().map(|&v| v as f64).sum::<f64>() / d.len().max(1) as f64 / extent
    };
    let floor = add_s(&Se3::identity());
    let c = nalgebra::Vector3::from(dense.centroid()?);
    let about_centroid =
        |r: nalgebra::Matrix3<f64>| Se3::new(nalgebra::Matrix3::identity(), c) * Se3::new(r, -c);
    let cfg = IcpConfig {
        method: IcpMethod::PointToPlane,
        max_iterations: 20,
        ..IcpConfig::default()
    };
    let fits: Vec<SelfSymmetry> = pnlk::search::grid(STARTS)
        .into_par_iter()
        .filter_map(|r| {
            let g = icp(&sample, &reference, &about_centroid(r), &cfg)
                .ok()?
                .transform;
            let angle_deg = g.angle_deg();
            if angle_deg < MIN_SYMMETRY_DEG {
                return None;
            }
            Some(SelfSymmetry {
                angle_deg,
                add_s: add_s(&g),
            })
        })
        .collect();
    Ok(fits
        .into_iter()
        .filter(|f| f.add_s < (floor + SYMMETRY_MARGIN).min(ADD_S_SUCCESS))
        .min_by(|a, b| a.add_s.total_cmp(&b.add_s)))
}

/// Whether each shape is symmetric ([`self_symmetry`]), shape `i` with seed `seed + i`.
pub fn symmetric_shapes(shapes: &[PointCloud], seed: u64) -> Result<Vec<bool>, GeomError> {
    shapes
        .iter()
        .enumerate()
        .map(|(i, s)| Ok(self_symmetry(s, seed.wrapping_add(i as u64))?.is_some()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use pnlk_geom::shapes;

    fn sampled(m: &pnlk_geom::mesh::TriangleMesh) -> PointCloud {
        let mut c = m
            .sample_surface(6000, &mut rng(3))
            .unwrap()
            .without_normals();
        c.normalize_unit_box().unwrap();
        c
    }

    #[test]
    fn a_cylinder_and_a_box_are_symmetric_an_asymmetric_assembly_is_not() {
        let cyl = sampled(&shapes::cylinder(0.3, 1.0, 48));
        let s = self_symmetry(&cyl, 1)
            .unwrap()
            .expect("a cylinder turns about its axis");
        assert!(
            s.angle_deg >= MIN_SYMMETRY_DEG && s.add_s < ADD_S_SUCCESS,
            "{s:?}"
        );
        // A box with three different sides: half turns about each axis.
        let b = sampled(&shapes::cuboid([1.0, 0.6, 0.3]));
        let s = self_symmetry(&b, 1).unwrap().expect("a box has half turns");
        assert!((s.angle_deg - 180.0).abs() < 5.0, "{s:?}");
        let odd = sampled(&shapes::asymmetric_assembly());
        assert!(self_symmetry(&odd, 1).unwrap().is_none());
    }
}
