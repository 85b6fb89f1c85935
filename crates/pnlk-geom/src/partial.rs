//! Partial visibility (2.5-D data): what a sensor at a point sees of a cloud.
//!
//! Two models:
//! - [`depth_mask`], the paper's: a point is visible when its distance to the sensor is below
//!   the mean distance of the cloud's points, so about half the points survive, those on the
//!   side facing the sensor. The paper puts the sensor at the origin and shifts the object by
//!   [`SENSOR_SHIFT`] = 2·[1, 1, 1] (its formula; its text says "a shift of length 2"; we follow
//!   the formula, which puts the object at a distance of 2√3 ≈ 3.46): [`visibility_mask`].
//!   [`seen_within`] cuts another sample of the object where such a cut ended.
//! - [`hidden_point_removal`] (Katz, Tal, Basri, SIGGRAPH 2007): the surface a sensor really
//!   sees, without normals or a mesh. Each point is flipped about a large sphere centred on the
//!   sensor (`p ↦ p + 2(R − |p|)·p/|p|`); the points whose images lie on the convex hull of the
//!   images and the sensor are visible. The hull is chull's (a quickhull in Rust).
//! - [`depth_buffer`]: the same surface at a fraction of the cost (what scan-to-model
//!   registration re-takes every pass): the points are binned by their direction from the
//!   sensor, cells a few neighbour spacings wide, and a point is seen where it lies within a
//!   few spacings of the nearest point of its cell. Written here rather than taken from a
//!   renderer: it needs no mesh, and a pass costs a few hundred microseconds where the hull's
//!   costs about a hundred milliseconds on 4000 points.
//! - [`shared_part`]: what two samples of one surface cut at different edges both hold.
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
    outside(points, sensor)?;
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

/// An error where `sensor` is inside the bounding box of `points`: a sensor sees a surface
/// from outside.
fn outside(points: &[[f32; 3]], sensor: [f64; 3]) -> Result<(), GeomError> {
    let b = crate::BoundingBox::of(points).ok_or(GeomError::EmptyCloud)?;
    if (0..3).all(|i| sensor[i] > b.min[i] as f64 && sensor[i] < b.max[i] as f64) {
        return Err(GeomError::InvalidParameter(format!(
            "the sensor {sensor:?} is inside the cloud's bounding box (from {:?} to {:?}): \
             a sensor sees a surface from outside",
            b.min, b.max
        )));
    }
    Ok(())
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

/// Two unit vectors `(u, v)` across the unit vector `w`: `w`, `u`, `v` are orthonormal
/// (`v = w × u`). Any vector off `w` spans the plane across it with `w`.
fn across(w: &nalgebra::Vector3<f64>) -> (nalgebra::Vector3<f64>, nalgebra::Vector3<f64>) {
    use nalgebra::Vector3;
    let off = if w.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = w.cross(&off).normalize();
    (u, w.cross(&u))
}

/// `n` views of one object: `sensor`, then `sensor` turned about `centre` by `turn_deg` about
/// each of two axes across its line of sight and their opposites (+u, +v, −u, −v), then by
/// twice the turn, and so on; each lies as far from `centre`, and with `n = 1 + 4k` the views
/// are spread evenly about the first. An error where `sensor` is `centre` or not finite.
pub fn views_around(
    sensor: [f64; 3],
    centre: [f64; 3],
    n: usize,
    turn_deg: f64,
) -> Result<Vec<[f64; 3]>, GeomError> {
    use nalgebra::{Rotation3, Unit, Vector3};
    let (s, c) = (Vector3::from(sensor), Vector3::from(centre));
    let d = s - c;
    if !d.iter().all(|v| v.is_finite()) || d.norm() < 1e-12 || !turn_deg.is_finite() {
        return Err(GeomError::InvalidParameter(format!(
            "views around a sensor at {sensor:?} looking at {centre:?}: the two must be finite and apart"
        )));
    }
    let (u, v) = across(&d.normalize());
    let axes = [u, v, -u, -v];
    Ok((0..n.max(1))
        .map(|k| {
            if k == 0 {
                return sensor;
            }
            let ring = (1 + (k - 1) / 4) as f64;
            let axis = Unit::new_normalize(axes[(k - 1) % 4]);
            let turned = c + Rotation3::from_axis_angle(&axis, ring * turn_deg.to_radians()) * d;
            [turned.x, turned.y, turned.z]
        })
        .collect())
}

/// The points of `points` a sensor at `sensor` sees under the paper's model
/// ([`depth_mask`]).
pub fn seen_from(points: &[[f32; 3]], sensor: [f64; 3]) -> Result<Vec<[f32; 3]>, GeomError> {
    Ok(masked(points, &depth_mask(points, sensor)?))
}

/// The points whose mask entry is true.
pub fn masked(points: &[[f32; 3]], mask: &[bool]) -> Vec<[f32; 3]> {
    points
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(p, _)| *p)
        .collect()
}

/// How far a cloud reaches in depth seen from `sensor`: its farthest point's distance from
/// the sensor less its nearest's (what [`seen_within`] matches).
pub fn depth_span(points: &[[f32; 3]], sensor: [f64; 3]) -> Result<f64, GeomError> {
    let depth = distances(points, sensor)?;
    let (near, far) = depth
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(n, f), &d| (n.min(d), f.max(d)));
    Ok(far - near)
}

/// The paper's model matched to a cut already made: the points of `points` no farther from
/// `sensor` than `span` beyond the nearest of them. A scan cut at its own sample's mean
/// depth ends at an edge that another sample's mean would put elsewhere; cutting the model
/// at the scan's [`depth_span`] from its nearest point puts the two edges together whatever
/// the two samples' means; a sensor moved along its line of sight moves every distance
/// nearly alike and leaves the cut nearly in place.
pub fn seen_within(
    points: &[[f32; 3]],
    sensor: [f64; 3],
    span: f64,
) -> Result<Vec<[f32; 3]>, GeomError> {
    if !(span >= 0.0 && span.is_finite()) {
        return Err(GeomError::InvalidParameter(format!(
            "a depth span must be finite and not negative (got {span})"
        )));
    }
    let depth = distances(points, sensor)?;
    let near = depth.iter().cloned().fold(f64::INFINITY, f64::min);
    Ok(points
        .iter()
        .zip(&depth)
        .filter(|(_, d)| **d - near <= span)
        .map(|(p, _)| *p)
        .collect())
}

/// Where two samples of a surface overlap: for each point of `a` and of `b`, whether the
/// other cloud has a point within `factor` × the gap between them, the larger of the two
/// median distances from a point of one to the nearest point of the other. Two views of an
/// object cut at different edges (a scan and the model's part a sensor sees at an estimate)
/// then keep what both hold; the gap follows the clouds' spacing and noise, and where they
/// lie apart it widens, so a rough estimate keeps nearly all.
pub fn shared_part(
    a: &[[f32; 3]],
    b: &[[f32; 3]],
    factor: f64,
) -> Result<(Vec<bool>, Vec<bool>), GeomError> {
    use crate::knn::{NearestNeighbors, median, nearest_distances};
    if !(factor > 0.0 && factor.is_finite()) {
        return Err(GeomError::InvalidParameter(format!(
            "the shared part's factor must be positive and finite (got {factor})"
        )));
    }
    let (ta, tb) = (NearestNeighbors::new(a)?, NearestNeighbors::new(b)?);
    let (da, db) = (nearest_distances(&tb, a), nearest_distances(&ta, b));
    let gap = median(&da).unwrap_or(0.0).max(median(&db).unwrap_or(0.0)) as f64;
    let keep = |d: &[f32]| d.iter().map(|&d| d as f64 <= factor * gap).collect();
    Ok((keep(&da), keep(&db)))
}

/// [`depth_buffer`]'s cell width, in neighbour spacings at the cloud's mean depth: wide
/// enough that each cell of a surface facing the sensor holds a point. With these two
/// settings scan-to-model PointNetLK placed all ten Stanford bunny scans within 8.3° of their
/// poses; with cells of 2 or 3 spacings (tolerance 3), or the nearest of 3 × 3 cells of 2, 5–7
/// of 10 within 8°.
pub const DEPTH_BUFFER_CELL: f64 = 4.0;

/// How far behind the nearest point of its cell a point may lie and still be seen, in
/// neighbour spacings: a surface slanted to the sensor spans some depth within a cell (a cube's
/// faces seen along its diagonal need 6 to keep 95% of their points), while the surfaces it
/// hides lie further back.
pub const DEPTH_BUFFER_TOLERANCE: f64 = 6.0;

/// What a sensor at `sensor` sees of the surface the cloud samples, by a depth buffer over the
/// directions from the sensor (module docs); `spacing` is the cloud's typical distance between
/// neighbouring points. The sensor must be outside the cloud's bounding box.
pub fn depth_buffer(
    points: &[[f32; 3]],
    sensor: [f64; 3],
    spacing: f64,
) -> Result<Vec<bool>, GeomError> {
    use nalgebra::Vector3;
    if !(spacing > 0.0 && spacing.is_finite()) {
        return Err(GeomError::InvalidParameter(format!(
            "the depth buffer needs a positive neighbour spacing (got {spacing})"
        )));
    }
    let depth = distances(points, sensor)?;
    outside(points, sensor)?;
    let s = Vector3::from(sensor);
    let c: Vector3<f64> = crate::centroid(points)?.into();
    let w = (c - s).normalize();
    let (u, v) = across(&w);
    let mean_depth = depth.iter().sum::<f64>() / depth.len() as f64;
    let cell = DEPTH_BUFFER_CELL * spacing / mean_depth;
    let tolerance = DEPTH_BUFFER_TOLERANCE * spacing;
    // Each point's cell (None: at or behind the sensor's plane, unseen) and depth along the axis.
    let binned: Vec<Option<((i64, i64), f64)>> = points
        .iter()
        .map(|p| {
            let r = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - s;
            let z = r.dot(&w);
            (z > 0.0).then(|| {
                let key = (
                    (r.dot(&u) / z / cell).floor() as i64,
                    (r.dot(&v) / z / cell).floor() as i64,
                );
                (key, z)
            })
        })
        .collect();
    let mut nearest: std::collections::HashMap<(i64, i64), f64> = Default::default();
    for (key, z) in binned.iter().flatten() {
        let e = nearest.entry(*key).or_insert(f64::INFINITY);
        *e = e.min(*z);
    }
    // Where no point of the front fell in a cell, what lies behind shows through it; cells
    // of a few spacings make that rare (the nearest of 3 × 3 cells instead, or cells sized at
    // the nearest depth, did worse on the bunny scans).
    Ok(binned
        .iter()
        .map(|b| b.is_some_and(|(key, z)| z <= nearest[&key] + tolerance))
        .collect())
}

/// The visible part of a cloud under the paper's sensor model.
pub fn visible_part(cloud: &PointCloud) -> Result<PointCloud, GeomError> {
    Ok(cloud.filter(&visibility_mask(cloud.points())?))
}
