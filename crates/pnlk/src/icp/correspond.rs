//! Correspondences: for each moved source point, its nearest template point.

use pnlk_geom::NearestNeighbors;
use rayon::prelude::*;

/// Finds nearest template points by kd-tree or by scanning all of them.
pub struct Matcher<'a> {
    template: &'a [[f32; 3]],
    tree: Option<&'a NearestNeighbors>,
}

impl<'a> Matcher<'a> {
    /// A kd-tree matcher when `tree` is given, brute force otherwise.
    pub fn new(template: &'a [[f32; 3]], tree: Option<&'a NearestNeighbors>) -> Self {
        Self { template, tree }
    }

    /// The nearest template point of `q` and the squared distance.
    pub fn nearest(&self, q: &[f32; 3]) -> (usize, f64) {
        match self.tree {
            Some(t) => {
                let (i, _) = t.nearest(q);
                (i, dist2(q, &self.template[i]))
            }
            None => {
                let mut best = (0, f64::INFINITY);
                for (i, p) in self.template.iter().enumerate() {
                    let d = dist2(q, p);
                    if d < best.1 {
                        best = (i, d);
                    }
                }
                best
            }
        }
    }

    /// `(source index, template index, squared distance)` for every source point with a
    /// template point within `max_d2`, in source order.
    pub fn pairs(&self, moved: &[[f32; 3]], max_d2: f64) -> Vec<(usize, usize, f64)> {
        moved
            .par_iter()
            .enumerate()
            .filter_map(|(i, q)| {
                let (j, d) = self.nearest(q);
                (d <= max_d2).then_some((i, j, d))
            })
            .collect()
    }
}

fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f64 {
    (0..3).map(|k| (a[k] as f64 - b[k] as f64).powi(2)).sum()
}
