//! Registration of two clouds in their own units: one call for the common case.
//!
//! Both clouds are divided by ONE scale (the template's largest bounding-box extent, so the
//! problem stays rigid and the model sees objects of about unit size), subsampled for the
//! features, registered by the LK loop, and the result is scaled back: the transform applies
//! to the full clouds in their own units.

use crate::fit::{Fit, FitScorer};
use crate::half_turn::{turned_back_if_better, turned_over};
use crate::lk::{
    AGREE_DEG, Directions, LkConfig, LkResult, LkStatus, Template, prepare_template, register_batch,
};
use crate::model::FeatureExtractor;
use crate::overlap::{
    OVERLAP_MARGIN, OverlapAlignment, OverlapMode, WHOLE_INLIER_FRACTION, align_overlap,
    turned_starts,
};
use crate::search::{SearchConfig, SearchMode, SearchOutcome, screen};
use pnlk_geom::{GeomError, PointCloud, Se3, Spread, rng};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// The fewest points a cloud may have: below this neither the features nor the local planes
/// of the overlap stage mean anything.
pub const MIN_POINTS: usize = 20;

/// Settings of [`register`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisterOptions {
    /// The LK loop.
    pub lk: LkConfig,
    /// Points per cloud used for the features (0: all of them). The default, 2048, halves the
    /// translation error of 1000 points (sampling noise in the features) at twice the cost.
    pub points: usize,
    /// The seed of the subsampling.
    pub seed: u64,
    /// Keep the start (the identity) when it lays the source on the template better than the
    /// result does ([`crate::fit`]): a registration then never ends worse than it began.
    pub keep_start: bool,
    /// When to align the pair as a partial overlap after the loop ([`crate::overlap`]).
    pub overlap: OverlapMode,
    /// When and how to search over orientations for a start beyond the loop's basin
    /// ([`crate::search`]).
    pub search: SearchConfig,
}

impl Default for RegisterOptions {
    fn default() -> Self {
        Self {
            lk: LkConfig::default(),
            points: 2048,
            seed: 0,
            keep_start: true,
            overlap: OverlapMode::Auto,
            search: SearchConfig::default(),
        }
    }
}

/// The result of [`register`], in the clouds' own units.
#[derive(Debug, Clone)]
pub struct Registration {
    /// Maps the source onto the template: the loop's result, or the start where
    /// [`RegisterOptions::keep_start`] kept it.
    pub transform: Se3,
    /// How well `transform` lays the source on the template.
    pub fit: Fit,
    /// Whether the start was kept because it scored better than the loop's result (which
    /// `lk.transform` still holds) and the overlap stage's.
    pub kept_start: bool,
    /// The orientation search, where it ran ([`RegisterOptions::search`]): where it won, `lk`
    /// is the loop run from its start.
    pub search: Option<Search>,
    /// The partial-overlap stage, where it ran ([`RegisterOptions::overlap`]): `transform`
    /// is then its result (or the start's).
    pub overlap: Option<OverlapAlignment>,
    /// The loop's own figures (its residual is in feature units; its trajectory is scaled
    /// back to the clouds' units).
    pub lk: LkResult,
    /// The scale both clouds were divided by.
    pub scale: f64,
    /// Wall time of the registration (subsampling, template preparation and loop).
    pub elapsed: Duration,
}

impl Registration {
    /// `"kept-start"`, or why the loop stopped.
    pub fn status(&self) -> &'static str {
        crate::fit::status(self.kept_start, self.lk.status.name())
    }

    /// Where the overlap stage's winning run started: `"identity"`, `"pointnetlk"` (the
    /// loop's result) or `"turned"` (the identity turned, [`turned_starts`]); `None` where the
    /// stage did not run.
    pub fn overlap_start(&self) -> Option<&'static str> {
        self.overlap.map(|o| match o.start {
            0 => "identity",
            1 => "pointnetlk",
            _ => "turned",
        })
    }
}

/// What the orientation search of one pair found.
#[derive(Debug, Clone, Copy)]
pub struct Search {
    /// The screening's winner.
    pub outcome: SearchOutcome,
    /// Whether the loop from its start laid the source better than the plain loop (and, where
    /// the second way from the start ran after it, than that), and replaced it.
    pub won: bool,
}

fn scaled_subsample(
    c: &PointCloud,
    scale: f64,
    n: usize,
    seed: u64,
) -> Result<Vec<[f32; 3]>, GeomError> {
    c.validate()?;
    let pts = if n > 0 && c.len() > n {
        c.resample(n, &mut rng(seed))?
    } else {
        c.clone()
    };
    Ok(pts
        .points()
        .iter()
        .map(|p| p.map(|v| (v as f64 / scale) as f32))
        .collect())
}

fn unscale(g: &Se3, scale: f64) -> Se3 {
    Se3::new(g.rotation, g.translation * scale)
}

/// A loop's result, run on clouds divided by `scale`, in the clouds' own units.
fn unscaled(r: LkResult, scale: f64) -> LkResult {
    LkResult {
        transform: unscale(&r.transform, scale),
        trajectory: r.trajectory.iter().map(|g| unscale(g, scale)).collect(),
        ..r
    }
}

fn rescale(g: &Se3, scale: f64) -> Se3 {
    Se3::new(g.rotation, g.translation / scale)
}

/// One pair's prepared loop (points divided by the scale), to run again from a start.
struct LoopInputs<'a> {
    template: &'a Template,
    /// The source's own template, for the second way (absent with [`Directions::One`]).
    reversed: Option<&'a Template>,
    source: &'a [[f32; 3]],
    template_points: &'a [[f32; 3]],
}

impl LoopInputs<'_> {
    /// The loop (both ways where `reversed` is given) with the source first moved by
    /// `start`; the result maps the unmoved source onto the template. `solved` tells
    /// [`Directions::Auto`] whether the first way's result (scaled units) is solved.
    fn run_from<F: FeatureExtractor + ?Sized>(
        &self,
        net: &F,
        start: &Se3,
        cfg: &LkConfig,
        solved: impl FnOnce(&Se3) -> bool,
    ) -> Result<LkResult, GeomError> {
        let moved: Vec<[f32; 3]> = self.source.iter().map(|p| start.apply_f32(*p)).collect();
        let mut forward = register_batch(net, &[(self.template, &moved)], cfg)?.remove(0);
        forward.transform = forward.transform * *start;
        forward.trajectory = forward.trajectory.iter().map(|g| *g * *start).collect();
        let (Some(reversed), Some(back)) = (
            self.reversed,
            second_way_start(cfg.directions, &forward.transform, start, solved),
        ) else {
            return Ok(forward);
        };
        let moved: Vec<[f32; 3]> = self
            .template_points
            .iter()
            .map(|p| back.apply_f32(*p))
            .collect();
        let mut r = register_batch(net, &[(reversed, &moved)], cfg)?.remove(0);
        r.transform = r.transform * back;
        r.trajectory = r.trajectory.iter().map(|g| *g * back).collect();
        Ok(combine(forward, r))
    }
}

/// Where the second way (the template onto the source) starts: the template moved back by
/// the first way's `start`, or ([`Directions::Auto`], where `solved(forward)`) by the first
/// way's result `forward`; `None` for [`Directions::One`].
fn second_way_start(
    directions: Directions,
    forward: &Se3,
    start: &Se3,
    solved: impl FnOnce(&Se3) -> bool,
) -> Option<Se3> {
    match directions {
        Directions::One => None,
        Directions::Auto if solved(forward) => Some(forward.inverse()),
        Directions::Auto | Directions::Both => Some(start.inverse()),
    }
}

/// Registers `source` onto `template` with the built-in model and the default settings: the
/// one call for the common case. The transform maps the source onto the template, in the
/// clouds' own units.
///
/// ```no_run
/// # fn demo(source: &pnlk::geom::PointCloud, template: &pnlk::geom::PointCloud) -> Result<(), pnlk::Error> {
/// let r = pnlk::align(source, template)?;
/// println!("{:?}, residual {}", r.transform.to_rows(), r.lk.residual);
/// # Ok(()) }
/// ```
pub fn align(source: &PointCloud, template: &PointCloud) -> Result<Registration, crate::Error> {
    let net = crate::builtin::network()?;
    Ok(register(
        net,
        source,
        template,
        &RegisterOptions::default(),
    )?)
}

/// Registers `source` onto `template` with the feature network `net`.
///
/// ```no_run
/// # fn demo(net: &pnlk::model::FusedPointNet, s: &pnlk::geom::PointCloud, t: &pnlk::geom::PointCloud) {
/// let r = pnlk::register::register(net, s, t, &Default::default()).unwrap();
/// println!("{:?} after {} iterations", r.transform.to_rows(), r.lk.iterations);
/// # }
/// ```
pub fn register<F: FeatureExtractor + ?Sized>(
    net: &F,
    source: &PointCloud,
    template: &PointCloud,
    opts: &RegisterOptions,
) -> Result<Registration, GeomError> {
    let mut r = register_many(net, &[(source, template)], opts)?;
    Ok(r.remove(0))
}

/// Registers many pairs at once (their features are computed together, and each pair stops
/// on its own). Each pair is subsampled with `opts.seed`, so its result is the one
/// [`register`] gives it alone.
pub fn register_many<F: FeatureExtractor + ?Sized>(
    net: &F,
    pairs: &[(&PointCloud, &PointCloud)],
    opts: &RegisterOptions,
) -> Result<Vec<Registration>, GeomError> {
    let start = Instant::now();
    let mut scales = Vec::with_capacity(pairs.len());
    if !(1..=MAX_FRAMES).contains(&opts.lk.frames) {
        return Err(GeomError::InvalidParameter(format!(
            "{} frames: the loop takes 1 to {MAX_FRAMES}",
            opts.lk.frames
        )));
    }
    let mut templates = Vec::with_capacity(pairs.len());
    let mut templates_points = Vec::with_capacity(pairs.len());
    let mut sources = Vec::with_capacity(pairs.len());
    for (s, t) in pairs {
        t.validate()?;
        for (what, c) in [("source", s), ("template", t)] {
            if c.len() < MIN_POINTS {
                return Err(GeomError::TooFewPoints {
                    what,
                    points: c.len(),
                    needed: MIN_POINTS,
                });
            }
        }
        let scale = t
            .bounding_box()
            .map(|b| b.max_extent() as f64)
            .unwrap_or(0.0);
        if !(scale > 0.0 && scale.is_finite()) {
            return Err(GeomError::ZeroExtent);
        }
        for (what, c) in [("source", s), ("template", t)] {
            Spread::require(c.points(), what, Spread::Planar)?;
        }
        let tp = scaled_subsample(t, scale, opts.points, opts.seed)?;
        templates.push(prepare_template(net, &tp, &opts.lk)?);
        templates_points.push(tp);
        sources.push(scaled_subsample(
            s,
            scale,
            opts.points,
            opts.seed.wrapping_add(1),
        )?);
        scales.push(scale);
    }
    let scorers = pairs
        .iter()
        .map(|(s, t)| FitScorer::new(s, t, opts.seed))
        .collect::<Result<Vec<_>, _>>()?;
    let batch: Vec<(&_, &[[f32; 3]])> = templates
        .iter()
        .zip(&sources)
        .map(|(t, s)| (t, s.as_slice()))
        .collect();
    let mut results = register_batch(net, &batch, &opts.lk)?;
    // The template onto the source, its template prepared on the source's points. With
    // [`Directions::Auto`] it starts from the first way's result where that is solved, and
    // settles in a few updates; elsewhere from the start, unless the orientation search
    // follows: that costs about half a second way from the start and finds more, and the
    // second way from the start runs after it only where it fails too.
    let reversed_ways: Vec<(usize, Se3)> = (0..pairs.len())
        .filter_map(|i| {
            let solved = scorers[i]
                .fit(&unscale(&results[i].transform, scales[i]))
                .solved();
            if !solved
                && opts.lk.directions == Directions::Auto
                && opts.search.mode != SearchMode::Off
            {
                return None;
            }
            if solved && opts.lk.directions == Directions::Auto && opts.lk.frames > 1 {
                // The turned frames average the sampling noise out instead.
                return None;
            }
            second_way_start(
                opts.lk.directions,
                &results[i].transform,
                &Se3::identity(),
                |_| solved,
            )
            .map(|back| (i, back))
        })
        .collect();
    let prepared = reversed_ways
        .iter()
        .map(|&(i, _)| prepare_template(net, &sources[i], &opts.lk))
        .collect::<Result<Vec<_>, _>>()?;
    let moved: Vec<Vec<[f32; 3]>> = reversed_ways
        .iter()
        .map(|(i, start)| {
            templates_points[*i]
                .iter()
                .map(|p| start.apply_f32(*p))
                .collect()
        })
        .collect();
    let batch: Vec<(&_, &[[f32; 3]])> = prepared
        .iter()
        .zip(&moved)
        .map(|(t, m)| (t, m.as_slice()))
        .collect();
    let mut reversed_templates: Vec<Option<Template>> = vec![None; pairs.len()];
    for ((mut reversed, template), &(i, start)) in register_batch(net, &batch, &opts.lk)?
        .into_iter()
        .zip(prepared)
        .zip(&reversed_ways)
    {
        reversed.transform = reversed.transform * start;
        reversed.trajectory = reversed.trajectory.iter().map(|g| *g * start).collect();
        results[i] = combine(results[i].clone(), reversed);
        reversed_templates[i] = Some(template);
    }
    let registrations = results
        .into_iter()
        .enumerate()
        .map(|(i, first_way)| {
            let ((s, t), scale) = (pairs[i], scales[i]);
            let mut lk = unscaled(first_way.clone(), scale);
            let scorer = &scorers[i];
            let start = opts.keep_start.then_some(Se3::identity());
            let mut checked = scorer.check(&lk.transform, start.as_ref());
            // The turned frames ([`in_frames`]) on a placed result, before the search and the
            // half-turn check judge how it lies, and again on a result of theirs that wins.
            let frames = |lk: &mut LkResult| -> Result<(), GeomError> {
                let g = in_frames(
                    net,
                    &templates_points[i],
                    &sources[i],
                    &rescale(&lk.transform, scale),
                    &opts.lk,
                )?;
                lk.transform = unscale(&g, scale);
                Ok(())
            };
            if opts.lk.frames > 1 && checked.fit.solved() && !checked.kept_start {
                frames(&mut lk)?;
                checked = scorer.check(&lk.transform, start.as_ref());
            }
            let mut search = None;
            if opts.search.mode.applies(&checked.fit) {
                let outcome = screen(
                    net,
                    &sources[i],
                    &templates_points[i],
                    scale,
                    scorer,
                    &opts.search,
                    opts.seed,
                )?;
                // The second way, skipped above for the search: its template now, for the
                // loop from the search's winner and, where that fails too, from the start.
                let skipped =
                    reversed_templates[i].is_none() && opts.lk.directions == Directions::Auto;
                let prepared_now = if skipped {
                    Some(prepare_template(net, &sources[i], &opts.lk)?)
                } else {
                    None
                };
                let reversed = reversed_templates[i].as_ref().or(prepared_now.as_ref());
                let loop_from_start = LoopInputs {
                    template: &templates[i],
                    reversed,
                    source: &sources[i],
                    template_points: &templates_points[i],
                }
                .run_from(net, &rescale(&outcome.start, scale), &opts.lk, |g| {
                    scorer.fit(&unscale(g, scale)).solved()
                })?;
                let mut found = unscaled(loop_from_start, scale);
                if opts.lk.frames > 1 && scorer.fit(&found.transform).solved() {
                    frames(&mut found)?;
                }
                // The searched loop replaces the plain one only where it lays the source better
                // (`check` keeps its second transform only where that scores higher).
                let mut won = scorer
                    .check(&lk.transform, Some(&found.transform))
                    .kept_start;
                if won {
                    lk = found.clone();
                    checked = scorer.check(&lk.transform, start.as_ref());
                }
                if let (Some(reversed), false) = (prepared_now.as_ref(), checked.fit.solved()) {
                    // Both fail: the plain loop's two ways after all, and, as where they run
                    // first, the searched loop replaces them only where it scores higher.
                    let back = register_batch(net, &[(reversed, &templates_points[i])], &opts.lk)?
                        .remove(0);
                    let both = unscaled(combine(first_way, back), scale);
                    won = scorer
                        .check(&both.transform, Some(&found.transform))
                        .kept_start;
                    lk = if won { found } else { both };
                    checked = scorer.check(&lk.transform, start.as_ref());
                }
                search = Some(Search { outcome, won });
            }
            // A whole shape, but loosely, or a result the search left unsolved: perhaps a
            // nearly symmetric shape turned over ([`crate::half_turn`]); the loop from the
            // turned pose where ICP finds one.
            let loose_whole = checked.fit.inlier_fraction >= WHOLE_INLIER_FRACTION
                && !scorer.lies_close(&checked.fit, TURNED_OVER_MARGIN);
            let searched_in_vain = search.is_some() && !checked.fit.solved();
            if opts.search.mode != SearchMode::Off
                && (loose_whole || searched_in_vain)
                && let Some(g) = turned_over(s, t, &checked.transform, scorer, opts.seed)?
            {
                let inputs = LoopInputs {
                    template: &templates[i],
                    reversed: None,
                    source: &sources[i],
                    template_points: &templates_points[i],
                };
                let found = inputs.run_from(net, &rescale(&g, scale), &opts.lk, |_| true)?;
                let mut found = unscaled(found, scale);
                if opts.lk.frames > 1 && scorer.fit(&found.transform).solved() {
                    frames(&mut found)?;
                }
                if scorer
                    .check(&lk.transform, Some(&found.transform))
                    .kept_start
                {
                    lk = found;
                    checked = scorer.check(&lk.transform, start.as_ref());
                }
            }
            let mut overlap = None;
            if opts.overlap.applies(&checked.fit) {
                // The identity first: the loop's result must score a margin higher to win.
                let starts = [Se3::identity(), lk.transform];
                let turned = turned_starts(&Se3::identity(), &s.centroid()?.into());
                let a = align_overlap(s, t, &starts, &turned, scorer, opts.seed)?;
                checked = scorer.check_with_margin(&a.transform, start.as_ref(), OVERLAP_MARGIN);
                overlap = Some(a);
            }
            Ok(Registration {
                transform: checked.transform,
                fit: checked.fit,
                kept_start: checked.kept_start,
                search,
                overlap,
                lk,
                scale,
                elapsed: Duration::ZERO,
            })
        })
        .collect::<Result<Vec<_>, GeomError>>()?;
    let elapsed = start.elapsed();
    Ok(registrations
        .into_iter()
        .map(|r| Registration { elapsed, ..r })
        .collect())
}

/// The turns (rotation vectors, radians) of the frames beyond the pair's own in which
/// [`LkConfig::frames`] re-solves a registered pair: 80°–160° about axes off every symmetry
/// plane of the coordinate axes. Turns of the cube group instead (the axes cycled, half
/// turns) keep box-like shapes axis-aligned, and their frames' errors follow the pair's own.
pub const FRAME_TURNS: [[f64; 3]; 5] = [
    [0.4665, 0.9329, 1.3994],
    [-2.1328, 1.0664, 0.5332],
    [0.1857, -0.6189, 1.2378],
    [2.239, 0.7463, -1.4927],
    [-1.2236, -1.4683, 0.8565],
];

/// The most frames [`LkConfig::frames`] may ask for: the pair's own and each of
/// [`FRAME_TURNS`].
pub const MAX_FRAMES: usize = FRAME_TURNS.len() + 1;

/// How much farther than the template's own points from each other (× τ) the inliers of a
/// whole-shape result may lie before `register` checks it for a turned-over pose
/// ([`turned_over`]; also run where the search left the result unsolved). A ModelNet mesh
/// spun end for end lay 0.03 τ farther than its own spacing, solved pairs mostly within 0.02
/// (`pnlk eval angle`, 24 pairs a cell: 1 of 672 turned over with 0.05, none with this).
pub const TURNED_OVER_MARGIN: f64 = 0.02;

/// The pair re-solved in turned frames ([`LkConfig::frames`]), from `g` (scaled units): both
/// clouds turned by each of [`FRAME_TURNS`], the loop run one way from the estimate, each
/// correction turned back, and the corrections averaged with the estimate's own (zero). The
/// network is not rotation-invariant, so the sampling noise of the two clouds moves each
/// frame's answer differently, and the average lies nearer the truth. A frame whose
/// correction exceeds [`AGREE_DEG`] (a loop that left the basin) is left out.
fn in_frames<F: FeatureExtractor + ?Sized>(
    net: &F,
    template: &[[f32; 3]],
    source: &[[f32; 3]],
    g: &Se3,
    cfg: &LkConfig,
) -> Result<Se3, GeomError> {
    let turns: Vec<Se3> = FRAME_TURNS
        .iter()
        .take(cfg.frames.saturating_sub(1))
        .map(|w| Se3::from_rotation_vector_translation(&(*w).into(), &nalgebra::Vector3::zeros()))
        .collect();
    let one_way = LkConfig {
        directions: Directions::One,
        frames: 1,
        record_trajectory: false,
        ..*cfg
    };
    let turned = |points: &[[f32; 3]], r: &Se3| -> Vec<[f32; 3]> {
        points.iter().map(|p| r.apply_f32(*p)).collect()
    };
    let moved = turned(source, g);
    // The frames' templates prepared side by side.
    let templates = turns
        .par_iter()
        .map(|r| prepare_template(net, &turned(template, r), &one_way))
        .collect::<Result<Vec<_>, _>>()?;
    let sources: Vec<Vec<[f32; 3]>> = turns.iter().map(|r| turned(&moved, r)).collect();
    let batch: Vec<(&Template, &[[f32; 3]])> = templates
        .iter()
        .zip(&sources)
        .map(|(t, s)| (t, s.as_slice()))
        .collect();
    let results = register_batch(net, &batch, &one_way)?;
    let mut sum = pnlk_geom::Twist::zeros();
    let mut n = 1.0;
    for (r, result) in turns.iter().zip(results) {
        let correction = r.inverse() * result.transform * *r;
        let usable = !matches!(
            result.status,
            LkStatus::SingularJacobian | LkStatus::NonFinite
        );
        if usable && correction.angle_deg() < AGREE_DEG {
            sum += correction.log();
            n += 1.0;
        }
    }
    Ok(Se3::exp(&(sum / n)) * *g)
}

/// One pair's two ways ([`Directions::Both`]): their midpoint where they agree within
/// [`AGREE_DEG`], otherwise the one with the smaller residual (the reversed one inverted).
fn combine(forward: LkResult, reversed: LkResult) -> LkResult {
    let back = reversed.transform.inverse();
    let between = forward.transform.inverse() * back;
    if between.angle_deg() < AGREE_DEG {
        let transform = forward.transform * Se3::exp(&(between.log() * 0.5));
        LkResult {
            transform,
            ..forward
        }
    } else if forward.residual <= reversed.residual || !reversed.residual.is_finite() {
        forward
    } else {
        LkResult {
            transform: back,
            trajectory: reversed.trajectory.iter().map(Se3::inverse).collect(),
            ..reversed
        }
    }
}

/// Points per cloud that the ICP refinement uses by default (a seeded subsample of larger
/// clouds): enough for ICP's accuracy, bounded in cost on dense scans.
pub const REFINE_POINTS: usize = 20_000;

/// PointNetLK followed by ICP from its result: the coarse stage's own figures and the
/// refinement's.
#[derive(Debug, Clone)]
pub struct Refined {
    /// The final transform: the ICP stage's, or the coarse stage's or the start's where that
    /// scores better.
    pub transform: Se3,
    /// How well `transform` lays the source on the template.
    pub fit: Fit,
    /// Whether the final transform is the start (the identity).
    pub kept_start: bool,
    /// Whether ICP's result, after the overlap stage ran, scored worse than that stage's
    /// transform, which was kept.
    pub kept_coarse: bool,
    /// The PointNetLK stage.
    pub coarse: Registration,
    /// The ICP stage.
    pub refinement: crate::icp::IcpResult,
    /// Wall time of the ICP stage.
    pub refinement_elapsed: Duration,
}

/// Registers with PointNetLK, then refines with ICP (`icp_cfg`, usually point-to-plane) from
/// the PointNetLK transform. ICP uses at most `icp_points` points of each cloud (seeded
/// subsample; 0: all).
pub fn register_refined<F: FeatureExtractor + ?Sized>(
    net: &F,
    source: &PointCloud,
    template: &PointCloud,
    opts: &RegisterOptions,
    icp_cfg: &crate::icp::IcpConfig,
    icp_points: usize,
) -> Result<Refined, GeomError> {
    let coarse = register(net, source, template, opts)?;
    refine(coarse, source, template, opts, icp_cfg, icp_points)
}

/// The ICP stage of [`register_refined`] from a registration already made (`coarse`, of
/// `source` onto `template` with `opts`): what [`register_refined`] returns.
pub fn refine(
    coarse: Registration,
    source: &PointCloud,
    template: &PointCloud,
    opts: &RegisterOptions,
    icp_cfg: &crate::icp::IcpConfig,
    icp_points: usize,
) -> Result<Refined, GeomError> {
    let start = Instant::now();
    let s = source.at_most(icp_points, opts.seed.wrapping_add(101))?;
    let t = template.at_most(icp_points, opts.seed.wrapping_add(102))?;
    let problem = crate::icp::IcpProblem::new(&s, &t, icp_cfg)?;
    let mut refinement = problem.run(&coarse.transform, &[icp_cfg.max_distance])?;
    let scorer = FitScorer::new(source, template, opts.seed)?;
    if coarse.overlap.is_none() {
        // A whole shape: the result turned over may lie better ([`crate::half_turn`]).
        refinement = turned_back_if_better(&problem, refinement, &scorer)?;
    }
    // After the overlap stage, ICP (often run without a distance limit) can pull the overlap
    // apart: its result must then score better than the stage's to replace it.
    let guard = coarse.overlap.is_some().then_some(&coarse.transform);
    let from_coarse = scorer.check(&refinement.transform, guard);
    let checked = scorer.check(
        &from_coarse.transform,
        opts.keep_start.then_some(&Se3::identity()),
    );
    Ok(Refined {
        transform: checked.transform,
        fit: checked.fit,
        kept_start: checked.kept_start || (from_coarse.kept_start && coarse.kept_start),
        kept_coarse: from_coarse.kept_start,
        coarse,
        refinement,
        refinement_elapsed: start.elapsed(),
    })
}
