//! Point-to-point ICP (Besl–McKay): nearest neighbours by kd-tree, closed-form step by SVD.
//!
//! The classical baseline of the paper and the reference for what PointNetLK must beat.

use nalgebra::{Matrix3, Vector3};
use pnlk_geom::{GeomError, NearestNeighbors, PointCloud, Se3};
use rayon::prelude::*;

/// ICP settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpConfig {
    /// The most iterations to run.
    pub max_iterations: usize,
    /// Stop when an update rotates by less than this (radians) and moves by less than this.
    pub tolerance: f64,
    /// Ignore pairs farther apart than this (`None`: use every pair).
    pub max_distance: Option<f64>,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            tolerance: 1e-6,
            max_distance: None,
        }
    }
}

/// The outcome of a registration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpResult {
    /// Maps the source onto the template.
    pub transform: Se3,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the update fell below the tolerance.
    pub converged: bool,
    /// Root mean square distance of the inlier pairs at the end.
    pub rmse: f64,
    /// The fraction of source points with an inlier pair at the end.
    pub fitness: f64,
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
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    Some(Se3::new(r, cb - r * ca))
}

fn v64(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// Registers `source` onto `template` from `init`.
pub fn icp(
    source: &PointCloud,
    template: &PointCloud,
    init: &Se3,
    cfg: &IcpConfig,
) -> Result<IcpResult, GeomError> {
    source.validate()?;
    let tree = NearestNeighbors::new(template.points())?;
    let max_d2 = cfg.max_distance.map_or(f64::INFINITY, |d| d * d);
    let mut g = *init;
    let mut converged = false;
    let mut iterations = 0;
    let pairs = |g: &Se3| -> Vec<(Vector3<f64>, Vector3<f64>, f64)> {
        source
            .points()
            .par_iter()
            .filter_map(|p| {
                let a = g.apply(&v64(p));
                let q = [a.x as f32, a.y as f32, a.z as f32];
                let (i, _) = tree.nearest(&q);
                let b = v64(&template.points()[i]);
                let d2 = (a - b).norm_squared();
                (d2 <= max_d2).then_some((a, b, d2))
            })
            .collect()
    };
    for _ in 0..cfg.max_iterations {
        let pr = pairs(&g);
        let (a, b): (Vec<_>, Vec<_>) = pr.iter().map(|(a, b, _)| (*a, *b)).unzip();
        let Some(step) = best_fit(&a, &b) else { break };
        iterations += 1;
        g = step.compose(&g);
        if pnlk_geom::so3::angle(&step.rotation) < cfg.tolerance
            && step.translation.norm() < cfg.tolerance
        {
            converged = true;
            break;
        }
    }
    let pr = pairs(&g);
    let rmse = if pr.is_empty() {
        f64::INFINITY
    } else {
        (pr.iter().map(|p| p.2).sum::<f64>() / pr.len() as f64).sqrt()
    };
    Ok(IcpResult {
        transform: g,
        iterations,
        converged,
        rmse,
        fitness: pr.len() as f64 / source.len() as f64,
    })
}
