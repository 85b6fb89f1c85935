//! Pairs that overlap only in part (two scans from different viewpoints): how `register`
//! detects them and the robust stage that aligns them.
//!
//! **Detection.** PointNetLK's features see whole clouds, so on a partial overlap its
//! estimate is rough. After the loop, the better of its result and the start is scored
//! ([`crate::fit`]); a pair that is not solved ([`Fit::solved`]) and whose best inlier
//! fraction is below [`WHOLE_INLIER_FRACTION`] is treated as a partial overlap
//! ([`OverlapMode::Auto`]). Whole shapes that the loop aligned are solved (the thinly sampled
//! ones at 0.96–0.97) and are left as they are.
//!
//! **Alignment.** Generalized ICP ([`crate::icp::IcpMethod::Gicp`]) in stages from each start
//! given (the identity and the loop's result, and the best of the identity's
//! [`turned_starts`] after the first stage), each stage from the last one's result: the
//! maximum correspondence distance starts at [`CAPTURE_EXTENT`] of the template's extent (the
//! basin) and halves down to [`TIGHT_SPACINGS`] template point spacings, so that in the end
//! only the overlap counts and what the other scan never saw does not drag the estimate.
//! (Two stages, capture then tight, left the LiDAR pair of the shared data 0.20 m off where
//! the halving ends 0.04 m off; on the bunny scans the two did equally well.) The
//! identity's result wins unless the loop's scores [`OVERLAP_MARGIN`] higher (on two views of
//! unseen shapes the loop's start, preferred on equal terms, lost 20–30% of the pairs at
//! 15°), and the winner replaces the start only where it scores that margin higher still.

use crate::fit::{Fit, FitScorer};
use crate::icp::{IcpConfig, IcpMethod, IcpProblem, IcpResult};
use nalgebra::Vector3;
use pnlk_geom::{GeomError, PointCloud, Se3};
use std::time::{Duration, Instant};
use strum::{Display, EnumString, VariantNames};

/// Whether `register` runs the partial-overlap stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "kebab-case")]
pub enum OverlapMode {
    /// When the loop's best fit is not solved and has fewer inliers than
    /// [`WHOLE_INLIER_FRACTION`].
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
            Self::Auto => fit.inlier_fraction < WHOLE_INLIER_FRACTION && !fit.solved(),
            Self::On => true,
            Self::Off => false,
        }
    }
}

/// Below this inlier fraction a pair that is not solved ([`Fit::solved`]) counts as a partial
/// overlap. Two bunny scans 45° apart overlap by about 93%: PointNetLK's result 5–7° off
/// still scored 0.90–0.94 and, with 0.9 here, was left as it was (8 of 30 pairs at 45°).
pub const WHOLE_INLIER_FRACTION: f64 = 0.95;

/// The first stage's maximum correspondence distance, × the template's largest extent.
pub const CAPTURE_EXTENT: f64 = 0.1;

/// The last stage's, × the template's median point spacing.
pub const TIGHT_SPACINGS: f64 = 2.0;

/// How much higher than the start's the stage's confidence must be to replace the start
/// (with `keep_start`): searched from two starts over shrinking distances, the stage can
/// nearly always slide to a few more inliers, which is no evidence of a better pose. (On
/// the 3DMatch pair of the shared data the stage scored 0.100 against the start's 0.054 and
/// ended 1.3 m off, against the start's 0.5 m.)
pub const OVERLAP_MARGIN: f64 = 0.05;

/// Iterations of each stage at most.
pub const STAGE_ITERATIONS: usize = 50;

/// The turn of [`turned_starts`], degrees.
pub const TURN_DEG: f64 = 30.0;

/// `start` followed by a turn of [`TURN_DEG`] about each of ±x, ±y and ±z through the moved
/// source's centroid (`source_centroid` before `start`): six more starts for the stage, whose
/// basin from one start is narrower than the initial errors of 45° that users hand it.
pub fn turned_starts(start: &Se3, source_centroid: &Vector3<f64>) -> Vec<Se3> {
    let pivot = start.apply(source_centroid);
    let angle = TURN_DEG.to_radians();
    [1.0, -1.0]
        .into_iter()
        .flat_map(|sign| (0..3).map(move |axis| Vector3::ith(axis, sign * angle)))
        .map(|w| crate::search::about(&pivot, &pnlk_geom::so3::exp(&w)) * *start)
        .collect()
}

/// Two starts whose first stage ends within this angle (and one inlier distance) of each
/// other are taken to end alike: the later one stops there.
pub const SAME_POSE_DEG: f64 = 1.0;

/// The points per cloud the stage uses at most (a seeded subsample of denser clouds): on the
/// 70 000-point LiDAR pair of the shared data 8000 cost a third of 20 000's time, and the
/// result moved by 2 mm.
pub const OVERLAP_POINTS: usize = 8_000;

/// The points per cloud of the screened starts' first stage at most: on the 3DMatch pair of
/// the shared data six first stages on 8000 points doubled the registration's time.
pub const SCREEN_POINTS: usize = 2_000;

/// The maximum correspondence distances of the stages: from `capture` halving down to
/// `tight` (the last), or `capture` alone when it is already tighter.
fn schedule(capture: f64, tight: f64) -> Vec<Option<f64>> {
    let mut d = vec![capture];
    while d[d.len() - 1] * 0.5 > tight && d.len() < 30 {
        d.push(d[d.len() - 1] * 0.5);
    }
    if tight < capture {
        d.push(tight);
    }
    d.into_iter().map(Some).collect()
}

/// The outcome of [`align_overlap`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OverlapAlignment {
    /// Source → template.
    pub transform: Se3,
    /// Its score.
    pub fit: Fit,
    /// The index of the start it came from.
    pub start: usize,
    /// The GICP figures from that start (`iterations` over all stages, the rest the last
    /// stage's).
    pub icp: IcpResult,
    /// Wall time of the whole stage (every start).
    pub elapsed: Duration,
}

/// Aligns the overlap of `source` and `template` from each of `starts` (at least one) and
/// from the best of `screened` (more starts that first get the first stage only; the one
/// that scores highest there goes on), and keeps the result with the highest confidence under
/// `scorer` (built for these clouds): the first start's, unless a later one's scores
/// [`OVERLAP_MARGIN`] higher.
pub fn align_overlap(
    source: &PointCloud,
    template: &PointCloud,
    starts: &[Se3],
    screened: &[Se3],
    scorer: &FitScorer,
    seed: u64,
) -> Result<OverlapAlignment, GeomError> {
    let begin = Instant::now();
    if starts.is_empty() {
        return Err(GeomError::InvalidParameter(
            "the overlap stage needs at least one start".into(),
        ));
    }
    let s = source.at_most(OVERLAP_POINTS, seed.wrapping_add(201))?;
    let t = template.at_most(OVERLAP_POINTS, seed.wrapping_add(202))?;
    let extent = t.bounding_box().map_or(0.0, |b| b.max_extent() as f64);
    let spacing = scorer.inlier_distance() / crate::fit::SPACING_FACTOR;
    let cfg = IcpConfig {
        method: IcpMethod::Gicp,
        max_iterations: STAGE_ITERATIONS,
        ..IcpConfig::default()
    };
    let distances = schedule(CAPTURE_EXTENT * extent, TIGHT_SPACINGS * spacing);
    let problem = IcpProblem::new(&s, &t, &cfg)?;
    // The screened starts' own, smaller problem, where there are any and the clouds are larger.
    let fewer = if !screened.is_empty() && (s.len() > SCREEN_POINTS || t.len() > SCREEN_POINTS) {
        Some((
            s.at_most(SCREEN_POINTS, seed.wrapping_add(203))?,
            t.at_most(SCREEN_POINTS, seed.wrapping_add(204))?,
        ))
    } else {
        None
    };
    let screening = match &fewer {
        Some((s, t)) => Some(IcpProblem::new(s, t, &cfg)?),
        None => None,
    };
    let screening = screening.as_ref().unwrap_or(&problem);
    let mut captured: Vec<Se3> = Vec::with_capacity(starts.len() + screened.len());
    // The first stage from `g`, or `None` where it ends where an earlier start's did (it
    // would end alike, and could not win against it).
    let mut capture = |g: &Se3, p: &IcpProblem| -> Result<Option<IcpResult>, GeomError> {
        let c = p.run(g, &distances[..1])?;
        let repeats = captured.iter().any(|e| {
            let d = e.inverse() * c.transform;
            d.angle_deg() < SAME_POSE_DEG && d.translation.norm() < scorer.inlier_distance()
        });
        captured.push(c.transform);
        Ok((!repeats).then_some(c))
    };
    let mut runs: Vec<(usize, IcpResult)> = Vec::new();
    for (i, g) in starts.iter().enumerate() {
        if let Some(c) = capture(g, &problem)? {
            runs.push((i, c));
        }
    }
    let mut top: Option<(usize, IcpResult, f64)> = None;
    for (i, g) in screened.iter().enumerate() {
        if let Some(c) = capture(g, screening)? {
            let confidence = scorer.fit(&c.transform).confidence;
            if top.as_ref().is_none_or(|t| confidence > t.2) {
                top = Some((starts.len() + i, c, confidence));
            }
        }
    }
    runs.extend(top.map(|(i, c, _)| (i, c)));
    let mut best: Option<OverlapAlignment> = None;
    for (i, capture) in runs {
        let second = if distances.len() > 1 {
            let mut rest = problem.run(&capture.transform, &distances[1..])?;
            rest.iterations += capture.iterations;
            rest
        } else {
            capture
        };
        let fit = scorer.fit(&second.transform);
        if best.is_none_or(|b| fit.confidence > b.fit.confidence + OVERLAP_MARGIN) {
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
