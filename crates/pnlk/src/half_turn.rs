//! Shapes that are nearly symmetric under a half turn (a bathtub spun end for end, an airplane
//! upside down): the refinement's check that the result is not the turned-over pose.
//!
//! A shape that lays 98% of its points within τ of the template in both poses counts as
//! solved in either, so neither the search nor the loop tells them apart; the geometry does,
//! at a finer scale than the loop's (a ModelNet bathtub: confidence 0.57 turned, 0.65 at the
//! truth after ICP). [`half_turns`] turns the refined result by 180° about each of the cube's
//! [`AXES`] rotation axes laid on the template's principal frame (the axis of a half-turn
//! symmetry is a principal axis, but where two spreads are close their axes lie anywhere in
//! their plane, as the bathtub's did, 29° away); [`best_half_turn`] runs
//! [`SCREEN_ITERATIONS`] ICP iterations from each (on [`SCREEN_POINTS`] source points) and
//! continues the one that scores highest; [`turned_back_if_better`] takes it where it scores
//! [`MARGIN`] above the result.

use crate::fit::{Fit, FitScorer};
use crate::icp::{IcpConfig, IcpMethod, IcpProblem, IcpResult};
use crate::search::{about, principal_axes};
use nalgebra::{Matrix3, Vector3};
use pnlk_geom::{GeomError, PointCloud, Se3};

/// The seed of the screening's subsample.
const SCREEN_SEED: u64 = 0x4a1f;

/// The axes turned about: the cube's 3 face, 6 edge and 4 vertex axes, in the template's
/// principal frame. No axis is more than 27.6° from one of them, so the turn about the
/// nearest one leaves at most 55° for ICP, and at most 31° for an axis in a principal plane.
pub const AXES: usize = 13;

/// ICP iterations of each turned start before the best goes on.
pub const SCREEN_ITERATIONS: usize = 10;

/// Source points of those iterations at most (a seeded subsample): on 1000-point ModelNet
/// pairs the 13 screens on every point cost about 50 ms, four times the rest of the ICP stage.
pub const SCREEN_POINTS: usize = 250;

/// Source points of those iterations at most where the result lies loosely ([`LOOSE_MARGIN`]):
/// on 250 points ICP from the turns may settle short of the truth (a ModelNet bathtub spun end
/// for end: the best turn 0.564 on 250 or 500 points against 0.658 on its 1000, the result
/// 0.571), and a loose result is rare enough to pay for every point.
pub const LOOSE_SCREEN_POINTS: usize = 1000;

/// How much higher than the result's the turned pose's confidence must be to replace it.
pub const MARGIN: f64 = 0.05;

fn cube_axes() -> Vec<Vector3<f64>> {
    let mut axes = vec![Vector3::x(), Vector3::y(), Vector3::z()];
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        for sign in [1.0, -1.0] {
            let mut a = Vector3::zeros();
            a[i] = 1.0;
            a[j] = sign;
            axes.push(a.normalize());
        }
    }
    for (sy, sz) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        axes.push(Vector3::new(1.0, sy, sz).normalize());
    }
    axes
}

/// `g` followed by a half turn about each of the [`AXES`] axes (in `template`'s principal
/// frame) through the moved source's centroid (`source_centroid` before `g`).
pub fn half_turns(g: &Se3, source_centroid: &Vector3<f64>, template: &[[f32; 3]]) -> Vec<Se3> {
    let frame = principal_axes(template);
    let pivot = g.apply(source_centroid);
    cube_axes()
        .into_iter()
        .map(|a| {
            let a = frame * a;
            let r = 2.0 * a * a.transpose() - Matrix3::identity();
            about(&pivot, &r) * *g
        })
        .collect()
}

/// The best of ICP from each of `starts` ([`half_turns`] of the result): each gets
/// [`SCREEN_ITERATIONS`] iterations on at most `points` source points, and the
/// highest-scoring goes on to the problem's own limits on every point where it scores above
/// `above` (the result's confidence: a bathtub's turned-back pose scored 0.65–0.66 there
/// against 0.57, the turns of right results 0.56–0.57 against 0.65). `None` where none goes
/// on; else the run and its fit.
pub fn best_half_turn(
    problem: &IcpProblem,
    starts: &[Se3],
    scorer: &FitScorer,
    above: f64,
    points: usize,
) -> Result<Option<(IcpResult, Fit)>, GeomError> {
    let max_distance = problem.config().max_distance;
    let fewer = problem.source().at_most(points, SCREEN_SEED)?;
    let screening = if fewer.len() < problem.source().len() {
        Some(IcpProblem::new(
            &fewer,
            problem.template(),
            problem.config(),
        )?)
    } else {
        None
    };
    let screening = screening.as_ref().unwrap_or(problem);
    let mut best: Option<(IcpResult, f64)> = None;
    for g in starts {
        let r = screening.run_for(g, &[max_distance], SCREEN_ITERATIONS)?;
        let confidence = scorer.fit(&r.transform).confidence;
        if best.as_ref().is_none_or(|b| confidence > b.1) {
            best = Some((r, confidence));
        }
    }
    let Some((screened, _)) = best.filter(|b| b.1 > above) else {
        return Ok(None);
    };
    let mut r = problem.run(&screened.transform, &[max_distance])?;
    r.iterations += screened.iterations;
    let fit = scorer.fit(&r.transform);
    Ok(Some((r, fit)))
}

/// The best of `result`'s [`half_turns`] (a run of `problem`, source → template) where it
/// scores [`MARGIN`] higher under `scorer`; screened on [`SCREEN_POINTS`] source points, or
/// [`LOOSE_SCREEN_POINTS`] where the result lies loosely.
fn better_half_turn(
    problem: &IcpProblem,
    result: &IcpResult,
    scorer: &FitScorer,
) -> Result<Option<IcpResult>, GeomError> {
    let turns = half_turns(
        &result.transform,
        &problem.source().centroid()?.into(),
        problem.template().points(),
    );
    let fit = scorer.fit(&result.transform);
    let points = if scorer.lies_close(&fit, LOOSE_MARGIN) {
        SCREEN_POINTS
    } else {
        LOOSE_SCREEN_POINTS
    };
    let own = fit.confidence;
    Ok(best_half_turn(problem, &turns, scorer, own, points)?
        .and_then(|(turned, fit)| (fit.confidence > own + MARGIN).then_some(turned)))
}

/// `result` (a run of `problem`, source → template), or where the best of its
/// [`half_turns`] scores [`MARGIN`] higher under `scorer`, that run.
pub fn turned_back_if_better(
    problem: &IcpProblem,
    result: IcpResult,
    scorer: &FitScorer,
) -> Result<IcpResult, GeomError> {
    Ok(better_half_turn(problem, &result, scorer)?.unwrap_or(result))
}

/// Points per cloud at most of [`turned_over`] (seeded subsamples of denser clouds).
pub const CHECK_POINTS: usize = 2_000;

/// How much farther than the template's own points from each other (× τ) the inliers of a
/// result must lie for the half-turn check to screen on [`LOOSE_SCREEN_POINTS`]: solved
/// ModelNet chairs lay theirs 0.01–0.03 τ farther, a bathtub spun end for end 0.07 τ.
/// (`register` checks from a smaller margin, `crate::register::TURNED_OVER_MARGIN`.)
pub const LOOSE_MARGIN: f64 = 0.05;

/// For `register`'s search: point-to-plane ICP from `g` (source → template), and where the
/// best of its [`half_turns`] scores [`MARGIN`] higher under `scorer`, that pose.
pub fn turned_over(
    source: &PointCloud,
    template: &PointCloud,
    g: &Se3,
    scorer: &FitScorer,
    seed: u64,
) -> Result<Option<Se3>, GeomError> {
    let s = source.at_most(CHECK_POINTS, seed ^ 0x51)?;
    let t = template.at_most(CHECK_POINTS, seed ^ 0x52)?;
    let cfg = IcpConfig {
        method: IcpMethod::PointToPlane,
        ..IcpConfig::default()
    };
    let problem = IcpProblem::new(&s, &t, &cfg)?;
    let r = problem.run(g, &[cfg.max_distance])?;
    Ok(better_half_turn(&problem, &r, scorer)?.map(|turned| turned.transform))
}
