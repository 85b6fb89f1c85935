//! The paper's partial-visibility (2.5-D) sensor model.
//!
//! A sensor sits at the origin. The cloud is moved away from it by
//! [`SENSOR_SHIFT`] = 2·[1, 1, 1] (the paper's formula; its text says "a shift of length 2",
//! we follow the formula, which puts the object at a distance of 2√3 ≈ 3.46). A point's depth
//! is its Euclidean distance to the sensor; a point is visible when its depth is below the mean
//! depth of its cloud, so about half the points survive, those on the side facing the sensor.
//! The shift is only used to measure depth: the returned cloud keeps the original coordinates.

use crate::{GeomError, PointCloud};

/// How far the cloud is moved away from the sensor before depths are taken.
pub const SENSOR_SHIFT: [f64; 3] = [2.0, 2.0, 2.0];

/// The visibility mask of the sensor model: `true` for a visible point.
pub fn visibility_mask(points: &[[f32; 3]]) -> Result<Vec<bool>, GeomError> {
    visibility_mask_with_shift(points, SENSOR_SHIFT)
}

/// [`visibility_mask`] with another shift (the direction and distance of the object from the
/// sensor).
pub fn visibility_mask_with_shift(
    points: &[[f32; 3]],
    shift: [f64; 3],
) -> Result<Vec<bool>, GeomError> {
    if points.is_empty() {
        return Err(GeomError::EmptyCloud);
    }
    let depth: Vec<f64> = points
        .iter()
        .map(|p| {
            let d: [f64; 3] = std::array::from_fn(|i| p[i] as f64 + shift[i]);
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .collect();
    let mean = depth.iter().sum::<f64>() / depth.len() as f64;
    if !mean.is_finite() {
        return Err(GeomError::InvalidParameter("non-finite depth".into()));
    }
    Ok(depth.iter().map(|&d| d < mean).collect())
}

/// The visible part of a cloud under the sensor model.
pub fn visible_part(cloud: &PointCloud) -> Result<PointCloud, GeomError> {
    Ok(cloud.filter(&visibility_mask(cloud.points())?))
}
