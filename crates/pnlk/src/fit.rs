//! How well a transform lays the source on the template, judged by geometry alone: the
//! confidence of a registration, and the check that keeps the start when a registration
//! would end worse than it began.
//!
//! Distances are measured against the template's own sampling: the inlier distance τ is
//! [`SPACING_FACTOR`] times the median distance between neighbouring template points, so the
//! score means the same for a unit-size CAD sample and a 50 m LiDAR scan. Of (up to
//! [`FIT_POINTS`]) source points moved by the transform, the *inlier fraction* is the share
//! whose nearest template point is within τ, the *trimmed distance* the mean distance of
//! those inliers, and
//!
//! `confidence = inlier fraction × (1 − trimmed distance / τ)`,
//!
//! in [0, 1]: 0 when no point lands on the template, near 1 when all land close to it. A
//! partial overlap caps the inlier fraction at the overlap.
//!
//! A whole-shape pair counts as *solved* ([`Fit::solved`]) from an inlier fraction of
//! [`SOLVED_INLIER_FRACTION`]. An independent sample of the same surface at the truth scores
//! about what the template's own points score against each other, and a template sampled
//! thinly in places (a chair's legs: 3% of its points have no other within τ) never reaches
//! that fraction; there a pair also counts as solved within [`SOLVED_MARGIN`] of the
//! template's own share and [`SOLVED_DISTANCE_MARGIN`] of its own mean distance.

use pnlk_geom::knn::NearestNeighbors;
use pnlk_geom::{GeomError, PointCloud, Se3, rng};
use rand::seq::index::sample;

/// The inlier distance in units of the template's median neighbour spacing.
pub const SPACING_FACTOR: f64 = 3.0;

/// The most source points scored (a seeded subsample of larger clouds).
pub const FIT_POINTS: usize = 1000;

/// The inlier fraction from which a whole-shape pair counts as solved ([`Fit::solved`]):
/// whole shapes that the loop aligned scored 0.986–1 in a side run on ModelNet and procedural
/// pairs; a partial overlap never reaches it.
pub const SOLVED_INLIER_FRACTION: f64 = 0.98;

/// Below [`SOLVED_INLIER_FRACTION`], a pair still counts as solved where its inlier fraction
/// is at most this much below the template's own share of points within τ of another point
/// and its inliers' mean distance at most [`SOLVED_DISTANCE_MARGIN`] × τ above theirs.
/// ModelNet's chair (own share 0.97, mean 0.36 τ): solved pairs 0.959–0.971 and 0.37–0.39 τ.
pub const SOLVED_MARGIN: f64 = 0.02;

/// See [`SOLVED_MARGIN`]. A bathtub turned over scored 0.979–0.988 within τ at 0.42 τ, its
/// own points 0.35 τ.
pub const SOLVED_DISTANCE_MARGIN: f64 = 0.04;

/// A scan's points lie within τ of a whole model in wrong poses too (a half shell laid on
/// another part of the surface): scan-to-model registration also searches where the inliers'
/// mean distance is more than this many τ above that of the model's own points (ModelNet,
/// the partial-view protocol: 0.31–0.38 τ at the answers, a mesh turned 89° away at 0.57 τ
/// with 98% of its points within τ).
pub const SCAN_DISTANCE_MARGIN: f64 = 0.1;

pub use pnlk_geom::knn::median_spacing;

/// The geometric score of one transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// `inlier_fraction × (1 − trimmed_distance / inlier_distance)`, in [0, 1].
    pub confidence: f64,
    /// The share of scored source points within `inlier_distance` of the template.
    pub inlier_fraction: f64,
    /// The inliers' mean distance to the template (the clouds' units).
    pub trimmed_distance: f64,
    /// τ: [`SPACING_FACTOR`] × the template's median neighbour spacing (the clouds' units).
    pub inlier_distance: f64,
    solved: bool,
}

impl Fit {
    /// Whether the source lies on the template as a whole-shape registration that found its
    /// answer does: at least [`SOLVED_INLIER_FRACTION`] of its points within τ, or, on a
    /// template sampled thinly in places, about as many and as near as the template's own
    /// points score against each other (the module's doc).
    pub fn solved(&self) -> bool {
        self.solved
    }
}

/// Scores transforms of one source against one template (the template's tree and spacing
/// computed once).
pub struct FitScorer {
    tree: NearestNeighbors,
    source: Vec<[f32; 3]>,
    tau: f64,
    /// The template's points scored against the others: the share within τ, and those
    /// inliers' mean distance over τ.
    own: (f64, f64),
}

impl FitScorer {
    /// Prepares the scoring of `source` onto `template` (`seed`: the subsamples).
    pub fn new(source: &PointCloud, template: &PointCloud, seed: u64) -> Result<Self, GeomError> {
        source.validate()?;
        template.validate()?;
        let t = template.points();
        let tree = NearestNeighbors::new(t)?;
        let mut r = rng(seed ^ 0xF17);
        let spacings = pnlk_geom::knn::neighbour_spacings(&tree, t, &mut r);
        let spacing = pnlk_geom::knn::median(&spacings).unwrap_or(0.0) as f64;
        let extent = template
            .bounding_box()
            .map_or(0.0, |b| b.max_extent() as f64);
        // A template of coincident points has no spacing; fall back on a share of its size
        // (and a zero-size template cannot be registered at all).
        let tau = if spacing > 0.0 {
            SPACING_FACTOR * spacing
        } else {
            0.01 * extent
        };
        if !(tau > 0.0 && tau.is_finite()) {
            return Err(GeomError::ZeroExtent);
        }
        let (near, sum) = spacings
            .iter()
            .map(|&d| d as f64)
            .filter(|&d| d < tau)
            .fold((0usize, 0.0), |(n, sum), d| (n + 1, sum + d));
        let own = (
            near as f64 / spacings.len().max(1) as f64,
            sum / near.max(1) as f64 / tau,
        );
        let s = source.points();
        let source = if s.len() > FIT_POINTS {
            sample(&mut r, s.len(), FIT_POINTS)
                .into_iter()
                .map(|i| s[i])
                .collect()
        } else {
            s.to_vec()
        };
        Ok(Self {
            tree,
            source,
            tau,
            own,
        })
    }

    /// τ, the inlier distance ([`Fit::inlier_distance`]).
    pub fn inlier_distance(&self) -> f64 {
        self.tau
    }

    /// Whether `fit`'s inliers lie within `margin` τ of the mean distance of the template's
    /// own points to each other.
    pub fn lies_close(&self, fit: &Fit, margin: f64) -> bool {
        fit.trimmed_distance / self.tau <= self.own.1 + margin
    }

    /// The score of `g` (source → template).
    pub fn fit(&self, g: &Se3) -> Fit {
        let mut inliers = 0usize;
        let mut sum = 0.0f64;
        for p in &self.source {
            let q = g.apply_f32(*p);
            let d = (self.tree.nearest(&q).1 as f64).sqrt();
            if d < self.tau {
                inliers += 1;
                sum += d;
            }
        }
        let inlier_fraction = inliers as f64 / self.source.len() as f64;
        let trimmed_distance = if inliers > 0 {
            sum / inliers as f64
        } else {
            self.tau
        };
        Fit {
            confidence: (inlier_fraction * (1.0 - trimmed_distance / self.tau)).clamp(0.0, 1.0),
            inlier_fraction,
            trimmed_distance,
            inlier_distance: self.tau,
            solved: inlier_fraction >= SOLVED_INLIER_FRACTION
                || (inlier_fraction >= self.own.0 - SOLVED_MARGIN
                    && trimmed_distance / self.tau <= self.own.1 + SOLVED_DISTANCE_MARGIN),
        }
    }
}

/// The score of `g` laying `source` on `template`.
pub fn fit(
    source: &PointCloud,
    template: &PointCloud,
    g: &Se3,
    seed: u64,
) -> Result<Fit, GeomError> {
    Ok(FitScorer::new(source, template, seed)?.fit(g))
}

/// The status word that a result kept or replaced by its start reports: `"kept-start"`
/// where the start was kept, else `otherwise` (why the method stopped).
pub fn status(kept_start: bool, otherwise: &'static str) -> &'static str {
    if kept_start { "kept-start" } else { otherwise }
}

/// A result checked against its start: the better of the two by [`Fit::confidence`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checked {
    /// The result's transform, or the start's where that scores higher.
    pub transform: Se3,
    /// The score of `transform`.
    pub fit: Fit,
    /// Whether the start was kept (it scored higher than the result).
    pub kept_start: bool,
}

impl FitScorer {
    /// `result` scored, and replaced by `start` where that scores higher (a tie keeps the
    /// result; `start: None` keeps it always): a registration never ends worse, by this
    /// score, than where it began.
    pub fn check(&self, result: &Se3, start: Option<&Se3>) -> Checked {
        self.check_with_margin(result, start, 0.0)
    }

    /// [`FitScorer::check`] where `result` must score at least `margin` above the start to
    /// replace it: for searches that can always find a slightly better score near any start.
    pub fn check_with_margin(&self, result: &Se3, start: Option<&Se3>, margin: f64) -> Checked {
        let r = self.fit(result);
        let s = start.map(|g| (g, self.fit(g)));
        if let Some((start, s)) = s.filter(|(_, s)| s.confidence > r.confidence - margin) {
            Checked {
                transform: *start,
                fit: s,
                kept_start: true,
            }
        } else {
            Checked {
                transform: *result,
                fit: r,
                kept_start: false,
            }
        }
    }
}
