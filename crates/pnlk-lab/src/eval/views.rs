//! Two scans of one shape from two sensor positions, no model: the scan-to-scan protocol on
//! any mesh. Each trial cuts what a sensor sees (the paper's mean-depth model, at distance
//! 2√3 from the shape's centre) out of two independent samples of the shape, from two random
//! directions whose views overlap by 40–90% (the share of the second view within 3 point
//! spacings of the first), keeps `points` of each, and turns the second view by the initial
//! error about its centroid (a random axis). Every method registers it onto the first.

use super::methods::{Budget, Method};
use super::output::{EvalReport, Grid, success_tables_by_group};
use super::{Protocol, RunInfo, Trial, relative_add_s};
use crate::LabError;
use crate::eval::angle::Group;
use nalgebra::Vector3;
use pnlk::fit::FitScorer;
use pnlk_geom::partial::{random_sensor, seen_from};
use pnlk_geom::perturb::TestPerturbation;
use pnlk_geom::{PointCloud, Se3, rng};

/// Settings of the two-view experiment.
#[derive(Debug, Clone)]
pub struct ViewsConfig {
    /// Initial rotation errors, degrees.
    pub errors_deg: Vec<f64>,
    /// Trials per group and error (cycling through the group's shapes).
    pub trials: usize,
    /// Points per view.
    pub points: usize,
    /// The overlaps accepted, as (least, most) shares of the second view.
    pub overlap: (f64, f64),
    /// The iteration budget.
    pub budget: Budget,
    /// The seed of every random choice.
    pub seed: u64,
}

impl Default for ViewsConfig {
    fn default() -> Self {
        Self {
            errors_deg: vec![0.0, 15.0, 30.0, 45.0],
            trials: 10,
            points: 1000,
            overlap: (0.4, 0.9),
            budget: Budget {
                icp_from_centroids: false,
                icp_trim: 0.3,
                ..Budget::default()
            },
            seed: 1,
        }
    }
}

/// Sensor draws tried for a pair of views in the overlap range before giving up.
const DRAWS: usize = 200;

/// Two views of `dense` (template, source) in its frame, with their overlap.
pub fn two_views(
    dense: &PointCloud,
    cfg: &ViewsConfig,
    seed: u64,
) -> Result<(PointCloud, PointCloud, f64), LabError> {
    let centre = dense.centroid()?;
    // Twice the points, so that each view (about half of its sample) keeps `points`.
    let a = dense.resample(2 * cfg.points, &mut rng(seed))?;
    let b = dense.resample(2 * cfg.points, &mut rng(seed.wrapping_add(1)))?;
    let mut draw = rng(seed.wrapping_add(2));
    for _ in 0..DRAWS {
        let view = |sample: &PointCloud, sensor, seed| -> Result<PointCloud, LabError> {
            let seen = PointCloud::new(seen_from(sample.points(), sensor)?);
            Ok(if seen.len() > cfg.points {
                seen.resample(cfg.points, &mut rng(seed))?
            } else {
                seen
            })
        };
        let (sa, sb) = (
            random_sensor(centre, &mut draw),
            random_sensor(centre, &mut draw),
        );
        let (va, vb) = (view(&a, sa, seed ^ 3)?, view(&b, sb, seed ^ 4)?);
        if va.len() < 40 || vb.len() < 40 {
            continue;
        }
        let overlap = FitScorer::new(&vb, &va, seed)?
            .fit(&Se3::identity())
            .inlier_fraction;
        if (cfg.overlap.0..=cfg.overlap.1).contains(&overlap) {
            return Ok((va, vb, overlap));
        }
    }
    Err(LabError::Settings(format!(
        "no two views of a shape overlapped by {:.0}–{:.0}% in {DRAWS} sensor draws",
        100.0 * cfg.overlap.0,
        100.0 * cfg.overlap.1
    )))
}

/// Every trial of the experiment (`tick(done, total)` after each pair), and each pair's
/// overlap.
pub fn run(
    groups: &[Group],
    methods: &[Method],
    cfg: &ViewsConfig,
    mut tick: impl FnMut(usize, usize),
) -> Result<(Vec<Trial>, Vec<f64>), LabError> {
    if cfg.trials == 0 || cfg.points < 40 {
        return Err(LabError::Settings(format!(
            "the views experiment needs at least 1 trial and 40 points (got {} and {})",
            cfg.trials, cfg.points
        )));
    }
    let shaped: Vec<&Group> = groups.iter().filter(|g| !g.clouds.is_empty()).collect();
    let total = shaped.len() * cfg.errors_deg.len() * cfg.trials;
    let (mut done, mut trials, mut overlaps) = (0, Vec::new(), Vec::new());
    for (gi, g) in shaped.iter().enumerate() {
        for (ei, &err) in cfg.errors_deg.iter().enumerate() {
            for t in 0..cfg.trials {
                let seed = cfg.seed ^ ((gi as u64) << 40) ^ ((ei as u64) << 20) ^ t as u64;
                let (template, seen, overlap) =
                    two_views(&g.clouds[t % g.clouds.len()], cfg, seed)?;
                overlaps.push(overlap);
                let c = seen.centroid()?;
                let c = Vector3::new(c[0], c[1], c[2]);
                let r = TestPerturbation::sample(err, 0.0, &mut rng(seed.wrapping_add(5)))?
                    .transform()
                    .rotation;
                // Turn about the centroid: x ↦ R(x − c) + c.
                let turn = Se3::new(r, c - r * c);
                let source = seen.transformed(&turn);
                let estimates = Method::run_all(methods, &source, &template, &cfg.budget)?;
                for (m, e) in methods.iter().zip(estimates) {
                    let add_s =
                        relative_add_s((&source, None), &template, &e.transform, &turn.inverse())?;
                    trials.push(Trial {
                        group: g.name.clone(),
                        method: m.name.clone(),
                        protocol: Protocol::Resample,
                        angle_deg: err,
                        noise: 0.0,
                        index: t,
                        estimate: e.transform,
                        truth: turn.inverse(),
                        seconds: e.seconds,
                        confidence: Some(e.confidence),
                        add_s: Some(add_s),
                        symmetric: None,
                    });
                }
                done += 1;
                tick(done, total);
            }
        }
    }
    Ok((trials, overlaps))
}

/// The report: success and median rotation error per group, initial error and method, and
/// the mean overlap of the pairs. `tick(done, total)` after each pair.
pub fn report(
    groups: &[Group],
    methods: &[Method],
    cfg: &ViewsConfig,
    info: &RunInfo,
    tick: impl FnMut(usize, usize),
) -> Result<EvalReport, LabError> {
    let (trials, overlaps) = run(groups, methods, cfg, tick)?;
    let grid = Grid::new(trials, info, "initial rotation error (degrees)", |c| {
        c.angle_deg
    });
    let tables = success_tables_by_group(&grid.cells, "initial error");
    let mean_overlap = overlaps.iter().sum::<f64>() / overlaps.len().max(1) as f64;
    let text = format!(
        "Two views: for each trial, what two sensors (random directions at distance 2√3 from the shape's centre, the paper's \
mean-depth model) see of two independent samples of one shape, {} points each, overlapping by {:.0}–{:.0}% (the share of the \
second view within 3 point spacings of the first; {:.0}% on average). The second view is turned by the initial error about its \
centroid (a random axis) and registered onto the first. ICP starts from there and trims the worst {:.0}% of its correspondences \
each step. Model: {}.",
        cfg.points,
        100.0 * cfg.overlap.0,
        100.0 * cfg.overlap.1,
        100.0 * mean_overlap,
        100.0 * cfg.budget.icp_trim,
        info.model
    );
    grid.report("views", &text, tables, (info.thresholds, cfg.seed))
}
