//! Partial visibility (2.5-D data): what a sensor at a point sees of a cloud.
//!
//! Two models:
//! - [`depth_mask`], the paper's: a point is visible when its distance to the sensor is below
//!   the mean distance of the cloud's points, so about half the points survive, those on the
//!   side facing the sensor. The paper puts the sensor at the origin and shifts the object by
//!   [`SENSOR_SHIFT`] = 2·[1, 1, 1] (its formula; its text says "a shift of length 2"; we follow
//!   the formula, which puts the object at a distance of 2√3 ≈ 3.46): [`visibility_mask`].
//! - [`hidden_point_removal`] (Katz, Tal, Basri, SIGGRAPH 2007): the surface a sensor really
//!   sees, without normals or a mesh. Each point is flipped about a large sphere centred on the
//!   sensor (`p ↦ p + 2(R − |p|)·p/|p|`); the points whose images lie on the convex hull of the
//!   images and the sensor are visible. The hull is chull's (a quickhull in Rust).
//!
//! Masks keep the cloud's coordinates: the sensor position only decides which points count.

use crate::{GeomError, PointCloud};
use std::collections::HashSet;

/// How far the paper moves the cloud away from the sensor (at the origin) before depths are
/// taken: the sensor sits at `−SENSOR_SHIFT` in the cloud's frame.
pub const SENSOR_SHIFT: [f64; 3] = [2.0, 2.0, 2.0];

/// [`hidden_point_removal`]'s sphere radius, as a multiple of the farthest point's distance
/// from the sensor. Larger keeps more points near the silhouette (Katz et al. take it large;
/// Open3D's examples use 100 times the cloud's diameter).
pub const HPR_RADIUS_FACTOR: f64 = 100.0;

/// The paper's visibility mask: the sensor at `−SENSOR_SHIFT` in the cloud's frame, visible =
/// nearer than the mean depth (`true` for a visible point).
pub fn visibility_mask(points: &[[f32; 3]]) -> Result<Vec<bool>, GeomError> {
    depth_mask(points, SENSOR_SHIFT.map(|v| -v))
}

/// What a sensor at `sensor` sees under the paper's model: the points nearer to it than the
/// mean distance.
pub fn depth_mask(points: &[[f32; 3]], sensor: [f64; 3]) -> Result<Vec<bool>, GeomError> {
    let depth = distances(points, sensor)?;
    let mean = depth.iter().sum::<f64>() / depth.len() as f64;
    Ok(depth.iter().map(|&d| d < mean).collect())
}

/// The points a sensor at `sensor` sees of the surface the cloud samples (hidden-point
/// removal), the sphere's radius [`HPR_RADIUS_FACTOR`] times the farthest point's distance.
/// The sensor must be outside the cloud's bounding box, and the cloud must span three
/// dimensions seen from it (four points or more, not all on one plane through the sensor).
pub fn hidden_point_removal(points: &[[f32; 3]], sensor: [f64; 3]) -> Result<Vec<bool>, GeomError> {
    hidden_point_removal_with(points, sensor, HPR_RADIUS_FACTOR)
}

/// [`hidden_point_removal`] with another radius factor (> 1).
pub fn hidden_point_removal_with(
    points: &[[f32; 3]],
    sensor: [f64; 3],
    radius_factor: f64,
) -> Result<Vec<bool>, GeomError> {
    if !(radius_factor > 1.0 && radius_factor.is_finite()) {
        return Err(GeomError::InvalidParameter(format!(
            "the hidden-point-removal radius factor must be finite and above 1 (got {radius_factor})"
        )));
    }
    let depth = distances(points, sensor)?;
    if points.len() < 4 {
        return Err(GeomError::InvalidParameter(format!(
            "hidden-point removal needs at least 4 points (got {})",
            points.len()
        )));
    }
    let cloud = PointCloud::new(points.to_vec());
    if let Some(b) = cloud.bounding_box() {
        let inside = (0..3).all(|i| sensor[i] > b.min[i] as f64 && sensor[i] < b.max[i] as f64);
        if inside {
            return Err(GeomError::InvalidParameter(format!(
                "the sensor {sensor:?} is inside the cloud's bounding box (from {:?} to {:?}): \
                 a sensor sees a surface from outside",
                b.min, b.max
            )));
        }
    }
    let radius = radius_factor * depth.iter().cloned().fold(0.0, f64::max);
    // Flipped images, relative to the sensor; the sensor itself (the origin) joins the hull.
    let mut images: Vec<Vec<f64>> = points
        .iter()
        .zip(&depth)
        .map(|(p, &d)| {
            let rel: [f64; 3] = std::array::from_fn(|i| p[i] as f64 - sensor[i]);
            // A point at the sensor has no direction: it is where the sensor is, and seen.
            let k = if d > 0.0 { 2.0 * (radius - d) / d } else { 0.0 };
            rel.iter().map(|v| v + k * v).collect()
        })
        .collect();
    images.push(vec![0.0; 3]);
    let hull = chull::ConvexHullWrapper::try_new(&images, None).map_err(|e| {
        GeomError::InvalidParameter(format!(
            "the cloud seen from {sensor:?} spans no volume (a line or a plane through the \
             sensor?): {e:?}"
        ))
    })?;
    let (vertices, _) = hull.vertices_indices();
    // The hull's vertices are copies of some images: find them by their bits.
    let key = |v: &[f64]| [v[0].to_bits(), v[1].to_bits(), v[2].to_bits()];
    let on_hull: HashSet<[u64; 3]> = vertices.iter().map(|v| key(v)).collect();
    Ok(images[..points.len()]
        .iter()
        .map(|v| on_hull.contains(&key(v)))
        .collect())
}

/// Each point's distance to `sensor`; an error for an empty cloud, a non-finite point or a
/// non-finite sensor.
fn distances(points: &[[f32; 3]], sensor: [f64; 3]) -> Result<Vec<f64>, GeomError> {
    if points.is_empty() {
        return Err(GeomError::EmptyCloud);
    }
    if sensor.iter().any(|v| !v.is_finite()) {
        return Err(GeomError::InvalidParameter(format!(
            "the sensor position {sensor:?} is not finite"
        )));
    }
    points
        .iter()
        .enumerate()
        .map(|(index, p)| {
            let d: [f64; 3] = std::array::from_fn(|i| p[i] as f64 - sensor[i]);
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if r.is_finite() {
                Ok(r)
            } else {
                Err(GeomError::NonFinite { index, value: *p })
            }
        })
        .collect()
}

/// The paper's sensor distance from the object: |SENSOR_SHIFT| = 2√3.
pub const SENSOR_DISTANCE: f64 = 3.464_101_615_137_754_6;

/// A sensor position at the paper's distance from `centre`, in a direction uniform on the
/// sphere drawn from `rng`: a random viewpoint for a partial view.
pub fn random_sensor<R: rand::Rng + ?Sized>(centre: [f64; 3], rng: &mut R) -> [f64; 3] {
    use rand_distr::{Distribution, StandardNormal};
    loop {
        let d: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(rng));
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if n > 1e-9 {
            return std::array::from_fn(|i| centre[i] + SENSOR_DISTANCE * d[i] / n);
        }
    }
}

/// The points of `points` a sensor at `sensor` sees under the paper's model
/// ([`depth_mask`]).
pub fn seen_from(points: &[[f32; 3]], sensor: [f64; 3]) -> Result<Vec<[f32; 3]>, GeomError> {
    let mask = depth_mask(points, sensor)?;
    Ok(points
        .iter()
        .zip(&mask)
        .filter(|(_, m)| **m)
        .map(|(p, _)| *p)
        .collect())
}

/// The visible part of a cloud under the paper's sensor model.
pub fn visible_part(cloud: &PointCloud) -> Result<PointCloud, GeomError> {
    Ok(cloud.filter(&visibility_mask(cloud.points())?))
}
