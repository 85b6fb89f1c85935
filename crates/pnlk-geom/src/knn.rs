//! Nearest-neighbour search over a point cloud through a kd-tree (kiddo).

use crate::GeomError;
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use std::num::NonZero;

/// A kd-tree over a fixed set of points, answering nearest-neighbour queries.
pub struct NearestNeighbors {
    tree: ImmutableKdTree<f32, u32, 3, 32>,
    len: usize,
}

impl NearestNeighbors {
    /// Builds the tree. Fails on an empty set or a non-finite coordinate.
    pub fn new(points: &[[f32; 3]]) -> Result<Self, GeomError> {
        if points.is_empty() {
            return Err(GeomError::EmptyCloud);
        }
        if let Some(index) = points.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
            return Err(GeomError::NonFinite {
                index,
                value: points[index],
            });
        }
        if points.len() > u32::MAX as usize {
            return Err(GeomError::InvalidParameter("more than 2³² points".into()));
        }
        Ok(Self {
            tree: ImmutableKdTree::new_from_slice(points),
            len: points.len(),
        })
    }

    /// The number of points in the tree.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a tree has at least one point.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The index of the nearest point and its squared distance.
    pub fn nearest(&self, query: &[f32; 3]) -> (usize, f32) {
        let n = self.tree.nearest_one::<SquaredEuclidean>(query);
        (n.item as usize, n.distance)
    }

    /// The `k` nearest points (index, squared distance), nearest first.
    pub fn k_nearest(&self, query: &[f32; 3], k: usize) -> Vec<(usize, f32)> {
        let Some(k) = NonZero::new(k.min(self.len)) else {
            return Vec::new();
        };
        self.tree
            .nearest_n::<SquaredEuclidean>(query, k)
            .into_iter()
            .map(|n| (n.item as usize, n.distance))
            .collect()
    }
}

/// The distance from each query point to its nearest neighbour in `tree`.
pub fn nearest_distances(tree: &NearestNeighbors, queries: &[[f32; 3]]) -> Vec<f32> {
    queries.iter().map(|q| tree.nearest(q).1.sqrt()).collect()
}

/// The median of a list of values (NaN-free), `None` when empty.
pub fn median(values: &[f32]) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    Some(*m)
}

/// Template points whose neighbour spacing is measured.
pub const SPACING_SAMPLES: usize = 500;

/// The distance from each of (up to [`SPACING_SAMPLES`] of) `points`, drawn by `r`, to its
/// nearest other one; `tree` holds `points`.
pub fn neighbour_spacings(
    tree: &NearestNeighbors,
    points: &[[f32; 3]],
    r: &mut crate::SeededRng,
) -> Vec<f32> {
    let probes: Vec<usize> = if points.len() > SPACING_SAMPLES {
        rand::seq::index::sample(r, points.len(), SPACING_SAMPLES).into_vec()
    } else {
        (0..points.len()).collect()
    };
    // The nearest *other* point: the second of the two nearest (the first is itself).
    probes
        .iter()
        .filter_map(|&i| tree.k_nearest(&points[i], 2).get(1).map(|n| n.1.sqrt()))
        .collect()
}

/// The median of [`neighbour_spacings`]: the cloud's sampling distance. 0 for coincident
/// points.
pub fn median_spacing(
    tree: &NearestNeighbors,
    points: &[[f32; 3]],
    r: &mut crate::SeededRng,
) -> f64 {
    median(&neighbour_spacings(tree, points, r)).unwrap_or(0.0) as f64
}
