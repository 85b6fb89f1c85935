//! A global start for the LK loop: rotation hypotheses over all of SO(3), screened in batched
//! forwards, for pairs whose initial orientation is beyond the loop's basin (about 90°).
//!
//! **Hypotheses.** The source is turned about its centroid by each rotation of a uniform grid
//! on SO(3) ([`grid`]: a super-Fibonacci spiral, Alexa 2022) and by the four alignments of
//! its principal axes with the template's ([`principal_alignments`]).
//!
//! **Screening.** On [`SearchConfig::points`] points per cloud and half the feature channels
//! ([`SCREEN_CHANNEL_SHARE`]), the hypotheses get [`SearchConfig::updates`] plain LK updates
//! in one batch, and after each only those with the smallest feature residuals stay
//! (successive halving, [`SearchConfig::pruning`]), down to [`SearchConfig::keep`], which go
//! on to convergence in the same batch. A low feature residual in a wrong
//! basin is not enough to win: of those, the one that lays the source on the template best
//! by geometry ([`crate::fit`]) is the search's answer, from which
//! [`crate::register::register`] runs its full loop once more.
//!
//! **When** ([`SearchMode`]): `auto` searches only where the plain loop's result (or the start)
//! leaves fewer than [`SOLVED_INLIER_FRACTION`] of the source points on the template, so
//! pairs that the loop solves cost nothing more; `full` always searches and keeps the better
//! of the two; `off` never does.

#[cfg(doc)]
use crate::fit::SOLVED_INLIER_FRACTION;
use crate::fit::{Fit, FitScorer};
use crate::lk::{
    Directions, FeatureWeights, LkConfig, StepRule, prepare_template, register_batch_pruned,
};
use crate::model::FeatureExtractor;
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use pnlk_geom::{GeomError, Se3, rng};
use rand::seq::index::sample;
use std::time::Duration;
use strum::{Display, EnumString, VariantNames};

/// Whether `register` searches over orientations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "kebab-case")]
pub enum SearchMode {
    /// Only when the plain loop's best fit has fewer inliers than [`SOLVED_INLIER_FRACTION`].
    #[default]
    Auto,
    /// Always; the better of the search's and the plain loop's results is kept.
    Full,
    /// Never (the plain loop alone).
    Off,
}

impl SearchMode {
    /// Whether a pair whose best fit so far is `fit` is searched.
    pub fn applies(self, fit: &Fit) -> bool {
        match self {
            Self::Auto => !fit.solved(),
            Self::Full => true,
            Self::Off => false,
        }
    }
}

/// The most rotations [`grid`] makes.
pub const MAX_GRID: usize = 4096;

/// Settings of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchConfig {
    /// When to search.
    pub mode: SearchMode,
    /// Rotations of the uniform grid (the four principal-axis alignments come on top).
    pub grid: usize,
    /// Points per cloud in the screening.
    pub points: usize,
    /// Plain LK updates of the screening; after each, fewer hypotheses stay.
    pub updates: usize,
    /// Hypotheses, the smallest feature residuals, left after the screening's updates; they
    /// go on to convergence.
    pub keep: usize,
    /// Updates at most of those that go on.
    pub continued: usize,
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            mode: SearchMode::Auto,
            grid: 24,
            points: 256,
            updates: 3,
            keep: 4,
            continued: 10,
        }
    }
}

impl SearchConfig {
    /// Checks the settings: a clear error for a grid or a screening out of range.
    pub fn validate(&self) -> Result<(), GeomError> {
        if self.grid == 0 || self.grid > MAX_GRID {
            return Err(GeomError::InvalidParameter(format!(
                "the search grid has {} rotations; it needs 1 to {MAX_GRID}",
                self.grid
            )));
        }
        if self.points < 16 {
            return Err(GeomError::InvalidParameter(format!(
                "the search screens on {} points per cloud; it needs at least 16",
                self.points
            )));
        }
        if self.keep == 0 {
            return Err(GeomError::InvalidParameter(
                "the search must keep at least one hypothesis".into(),
            ));
        }
        Ok(())
    }

    /// The hypotheses screened per pair.
    pub fn hypotheses(&self) -> usize {
        self.grid + 4
    }

    /// How many hypotheses stay after each screening update: from all of them down to
    /// [`Self::keep`] after the last, by the same factor each time (successive halving: with
    /// the defaults 28 → 15 → 8 → 4), so most forwards go to the likelier starts.
    pub fn pruning(&self) -> Vec<usize> {
        let n = self.hypotheses() as f64;
        let keep = self.keep.min(self.hypotheses());
        let updates = self.updates.max(1);
        let ratio = keep as f64 / n;
        (1..=updates)
            .map(|u| ((n * ratio.powf(u as f64 / updates as f64)).round() as usize).max(keep))
            .collect()
    }
}

/// `n` rotations spread uniformly over SO(3): the super-Fibonacci spiral (Alexa, "Super-
/// Fibonacci Spirals: Fast, Low-Discrepancy Sampling of SO(3)", CVPR 2022).
pub fn grid(n: usize) -> Vec<Matrix3<f64>> {
    let phi = std::f64::consts::SQRT_2;
    let psi = 1.533_751_168_755_204_3;
    (0..n)
        .map(|i| {
            let s = i as f64 + 0.5;
            let (r, big_r) = ((s / n as f64).sqrt(), (1.0 - s / n as f64).sqrt());
            let (a, b) = (
                std::f64::consts::TAU * s / phi,
                std::f64::consts::TAU * s / psi,
            );
            let q = Quaternion::new(big_r * b.cos(), r * a.sin(), r * a.cos(), big_r * b.sin());
            *UnitQuaternion::from_quaternion(q)
                .to_rotation_matrix()
                .matrix()
        })
        .collect()
}

/// The principal axes of the points, largest variance first, as the columns of a rotation.
pub(crate) fn principal_axes(points: &[[f32; 3]]) -> Matrix3<f64> {
    let n = points.len().max(1) as f64;
    let m = points.iter().fold(Vector3::zeros(), |m, p| {
        m + Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
    }) / n;
    let mut c = Matrix3::zeros();
    for p in points {
        let d = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - m;
        c += d * d.transpose();
    }
    let eig = (c / n).symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let mut u = Matrix3::from_columns(&order.map(|i| eig.eigenvectors.column(i).into_owned()));
    if u.determinant() < 0.0 {
        u.set_column(2, &-u.column(2));
    }
    u
}

/// The four rotations that lay the source's principal axes (largest variance first) on the
/// template's, one for each choice of signs that keeps a rotation.
pub fn principal_alignments(source: &[[f32; 3]], template: &[[f32; 3]]) -> Vec<Matrix3<f64>> {
    let (us, ut) = (principal_axes(source), principal_axes(template));
    [
        [1.0, 1.0, 1.0],
        [-1.0, -1.0, 1.0],
        [-1.0, 1.0, -1.0],
        [1.0, -1.0, -1.0],
    ]
    .iter()
    .map(|d| ut * Matrix3::from_diagonal(&Vector3::from(*d)) * us.transpose())
    .collect()
}

/// The search's answer for one pair.
#[derive(Debug, Clone, Copy)]
pub struct SearchOutcome {
    /// The winning hypothesis after screening (source → template, the clouds' own units):
    /// where the full loop starts.
    pub start: Se3,
    /// Its geometric score.
    pub fit: Fit,
    /// Which hypothesis won: an index into the grid, or `grid + k` for the k-th principal
    /// alignment.
    pub hypothesis: usize,
    /// Hypotheses screened.
    pub hypotheses: usize,
    /// Wall time of the screening.
    pub elapsed: Duration,
}

/// Up to `n` of `points`, drawn with `seed` (all of them when there are no more).
pub(crate) fn seeded_subset(points: &[[f32; 3]], n: usize, seed: u64) -> Vec<[f32; 3]> {
    if points.len() <= n {
        return points.to_vec();
    }
    sample(&mut rng(seed), points.len(), n)
        .into_iter()
        .map(|i| points[i])
        .collect()
}

/// The rotation `r` about `centre`.
pub(crate) fn about(centre: &Vector3<f64>, r: &Matrix3<f64>) -> Se3 {
    Se3::new(*r, centre - r * centre)
}

/// The share of the feature channels the screening uses, where the model can drop the rest
/// ([`FeatureExtractor::narrowed`]): those whose analytic Jacobian rows on the screening
/// template are largest (every other channel on a model without one). The last layer is most
/// of a forward, so the screening costs about half as much; on the ModelNet and procedural
/// pairs of `pnlk eval angle` to 180° it chose the same winners but one (docs/registration.md).
pub const SCREEN_CHANNEL_SHARE: f64 = 0.5;

/// The channels of `net` that the screening keeps ([`SCREEN_CHANNEL_SHARE`]), in order.
fn screening_channels<F: FeatureExtractor + ?Sized>(net: &F, template: &[[f32; 3]]) -> Vec<usize> {
    let k = net.dim();
    let kept = ((k as f64 * SCREEN_CHANNEL_SHARE).round() as usize).clamp(1, k);
    let Some((_, j)) = net.analytic_jacobian(template) else {
        return (0..k).step_by(k.div_ceil(kept)).collect();
    };
    let norm = |c: usize| j[c * 6..c * 6 + 6].iter().map(|v| v * v).sum::<f64>();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| norm(b).total_cmp(&norm(a)));
    order.truncate(kept);
    order.sort_unstable();
    order
}

/// Screens the hypotheses for `source` onto `template` (both already divided by `scale`) and
/// returns the winner, scored on the raw clouds by `scorer`.
pub fn screen<F: FeatureExtractor + ?Sized>(
    net: &F,
    source: &[[f32; 3]],
    template: &[[f32; 3]],
    scale: f64,
    scorer: &FitScorer,
    cfg: &SearchConfig,
    seed: u64,
) -> Result<SearchOutcome, GeomError> {
    cfg.validate()?;
    let started = std::time::Instant::now();
    let s = seeded_subset(source, cfg.points, seed ^ 0x5EA2C);
    let t = seeded_subset(template, cfg.points, seed ^ 0x7E3A1);
    let outcome = match net.narrowed(&screening_channels(net, &t)) {
        Some(narrow) => screen_subsets(&*narrow, &s, &t, scale, scorer, cfg)?,
        None => screen_subsets(net, &s, &t, scale, scorer, cfg)?,
    };
    Ok(SearchOutcome {
        elapsed: started.elapsed(),
        ..outcome
    })
}

/// [`screen`] on the subsets `s` and `t` with the network it chose.
fn screen_subsets<F: FeatureExtractor + ?Sized>(
    net: &F,
    s: &[[f32; 3]],
    t: &[[f32; 3]],
    scale: f64,
    scorer: &FitScorer,
    cfg: &SearchConfig,
) -> Result<SearchOutcome, GeomError> {
    let lk = LkConfig {
        max_iterations: cfg.updates,
        steps: StepRule::Plain,
        weights: FeatureWeights::Equal,
        directions: Directions::One,
        ..LkConfig::default()
    };
    let prepared = prepare_template(net, t, &lk)?;
    let centre = pnlk_geom::centroid(s).map(Vector3::from)?;
    let mut rotations = grid(cfg.grid);
    rotations.extend(principal_alignments(s, t));
    let starts: Vec<Se3> = rotations.iter().map(|r| about(&centre, r)).collect();
    let moved: Vec<Vec<[f32; 3]>> = starts
        .iter()
        .map(|g| s.iter().map(|p| g.apply_f32(*p)).collect())
        .collect();
    let batch: Vec<_> = moved.iter().map(|m| (&prepared, m.as_slice())).collect();
    let lk = LkConfig {
        max_iterations: cfg.updates + cfg.continued,
        ..lk
    };
    let survivors = register_batch_pruned(net, &batch, &lk, &cfg.pruning())?;
    if survivors.iter().flatten().all(|r| !r.residual.is_finite()) {
        return Err(GeomError::InvalidParameter(
            "every search hypothesis gave non-finite features".into(),
        ));
    }
    let unscale = |g: &Se3| Se3::new(g.rotation, g.translation * scale);
    let (hypothesis, start, fit) = survivors
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.as_ref().map(|r| (i, r)))
        .filter(|(_, r)| r.residual.is_finite())
        .map(|(i, r)| {
            let g = unscale(&(r.transform * starts[i]));
            (i, g, scorer.fit(&g))
        })
        .max_by(|a, b| a.2.confidence.total_cmp(&b.2.confidence))
        .expect("at least one hypothesis kept");
    Ok(SearchOutcome {
        start,
        fit,
        hypothesis,
        hypotheses: rotations.len(),
        elapsed: Duration::ZERO,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_made_of_rotations_that_cover_so3() {
        let g = grid(64);
        assert_eq!(g.len(), 64);
        for r in &g {
            assert!((r.determinant() - 1.0).abs() < 1e-9);
            assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-9);
        }
        // Every rotation of a finer grid lies within 75° of one of the 64.
        for q in grid(500) {
            let nearest = g
                .iter()
                .map(|r| pnlk_geom::so3::angle(&(r.transpose() * q)).to_degrees())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 75.0, "{nearest}°");
        }
    }

    #[test]
    fn a_principal_alignment_undoes_a_rotation_of_an_elongated_cloud() {
        let pts: Vec<[f32; 3]> = (0..200)
            .map(|i| {
                let t = i as f32 / 200.0;
                [3.0 * (t - 0.5), (7.0 * t).sin(), 0.3 * (13.0 * t).cos()]
            })
            .collect();
        let r = *UnitQuaternion::from_euler_angles(2.0, -1.0, 0.5)
            .to_rotation_matrix()
            .matrix();
        let moved: Vec<[f32; 3]> = pts
            .iter()
            .map(|p| {
                let v = r * Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                [v.x as f32, v.y as f32, v.z as f32]
            })
            .collect();
        // The alignments map `moved` back onto `pts`: one of them is r⁻¹.
        let best = principal_alignments(&moved, &pts)
            .iter()
            .map(|a| pnlk_geom::so3::angle(&(a * r)).to_degrees())
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1.0, "{best}°");
    }

    #[test]
    fn the_screening_halves_the_hypotheses_down_to_those_kept() {
        assert_eq!(SearchConfig::default().pruning(), vec![15, 8, 4]);
        let one = SearchConfig {
            updates: 1,
            ..Default::default()
        };
        assert_eq!(one.pruning(), vec![4]);
        let all = SearchConfig {
            grid: 2,
            keep: 10,
            ..Default::default()
        };
        assert_eq!(all.pruning(), vec![6, 6, 6]);
    }

    #[test]
    fn settings_out_of_range_are_refused() {
        for cfg in [
            SearchConfig {
                grid: 0,
                ..Default::default()
            },
            SearchConfig {
                grid: MAX_GRID + 1,
                ..Default::default()
            },
            SearchConfig {
                points: 3,
                ..Default::default()
            },
        ] {
            assert!(cfg.validate().is_err());
        }
    }
}
