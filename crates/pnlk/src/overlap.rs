//! Pairs that overlap only in part (two scans from different viewpoints): how `register`
//! detects them and the robust stage that aligns them.
//!
//! **Detection.** PointNetLK's features see whole clouds, so on a partial overlap its
//! estimate is rough. After the loop, the better of its result and the start is scored
//! ([`crate::fit`]); a pair whose best inlier fraction is below [`WHOLE_INLIER_FRACTION`] is
//! treated as a partial overlap ([`OverlapMode::Auto`]). Whole shapes that the loop aligned
//! score 0.95–1 and are left as they are.
//!
//! **Alignment.** Generalized ICP ([`crate::icp::IcpMethod::Gicp`]) in two stages from each
//! start given (the loop's result and the identity): first with pairs up to
//! [`CAPTURE_EXTENT`] of the template's extent apart (the basin), then up to
//! [`TIGHT_SPACINGS`] template point spacings (only the overlap counts, so the parts that
//! the other scan never saw do not drag the estimate). The start whose result scores the
//! highest confidence wins.

use crate::fit::{Fit, FitScorer};
use crate::icp::{IcpConfig, IcpMethod, IcpResult, icp};
use pnlk_geom::{GeomError, PointCloud, Se3, rng};
use std::time::{Duration, Instant};
use strum::{Display, EnumString, VariantNames};

/// Whether `register` runs the partial-overlap stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "kebab-case")]
pub enum OverlapMode {
    /// When the loop's best fit has fewer inliers than [`WHOLE_INLIER_FRACTION`].
    #[default]
    Auto,
    /// Always.
    On,
    /// Never (PointNetLK alone).
    Off,
}

impl OverlapMode {
    /// Whether a pair whose best fit so far is `fit` goes through the stage.
    pub fn applies(self, fit: &Fit) -> bool {
        match self {
            Self::Auto => fit.inlier_fraction < WHOLE_INLIER_FRACTION,
            Self::On => true,
            Self::Off => false,
        }
    }
}

/// Below this inlier fraction a pair counts as a partial overlap.
pub const WHOLE_INLIER_FRACTION: f64 = 0.9;

/// The first stage's maximum correspondence distance, × the template's largest extent.
pub const CAPTURE_EXTENT: f64 = 0.1;

/// The second stage's, × the template's median point spacing.
pub const TIGHT_SPACINGS: f64 = 2.0;

/// Iterations of each stage at most.
pub const STAGE_ITERATIONS: usize = 50;

/// The points per cloud the stage uses at most (a seeded subsample of denser clouds).
pub const OVERLAP_POINTS: usize = 20_000;

/// The outcome of [`align_overlap`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OverlapAlignment {
    /// Source → template.
    pub transform: Se3,
    /// Its score.
    pub fit: Fit,
    /// The index of the start it came from.
    pub start: usize,
    /// The second stage's figures from that start.
    pub icp: IcpResult,
    /// Wall time of the whole stage (every start).
    pub elapsed: Duration,
}

/// Aligns the overlap of `source` and `template` from each of `starts` (at least one) and
/// keeps the result with the highest confidence under `scorer` (built for these clouds).
pub fn align_overlap(
    source: &PointCloud,
    template: &PointCloud,
    starts: &[Se3],
    scorer: &FitScorer,
    seed: u64,
) -> Result<OverlapAlignment, GeomError> {
    let begin = Instant::now();
    if starts.is_empty() {
        return Err(GeomError::InvalidParameter(
            "the overlap stage needs at least one start".into(),
        ));
    }
    let limit = |c: &PointCloud, seed: u64| -> Result<PointCloud, GeomError> {
        if c.len() > OVERLAP_POINTS {
            c.resample(OVERLAP_POINTS, &mut rng(seed))
        } else {
            Ok(c.clone())
        }
    };
    let s = limit(source, seed.wrapping_add(201))?;
    let t = limit(template, seed.wrapping_add(202))?;
    let extent = t.bounding_box().map_or(0.0, |b| b.max_extent() as f64);
    let spacing = scorer.inlier_distance() / crate::fit::SPACING_FACTOR;
    let stage = |max_distance: f64| IcpConfig {
        method: IcpMethod::Gicp,
        max_iterations: STAGE_ITERATIONS,
        max_distance: Some(max_distance),
        ..IcpConfig::default()
    };
    let (capture, tight) = (
        stage(CAPTURE_EXTENT * extent),
        stage(TIGHT_SPACINGS * spacing),
    );
    let mut best: Option<OverlapAlignment> = None;
    for (i, g) in starts.iter().enumerate() {
        let first = icp(&s, &t, g, &capture)?;
        let second = icp(&s, &t, &first.transform, &tight)?;
        let fit = scorer.fit(&second.transform);
        if best.is_none_or(|b| fit.confidence > b.fit.confidence) {
            best = Some(OverlapAlignment {
                transform: second.transform,
                fit,
                start: i,
                icp: second,
                elapsed: Duration::ZERO,
            });
        }
    }
    let best = best.expect("at least one start");
    Ok(OverlapAlignment {
        elapsed: begin.elapsed(),
        ..best
    })
}
