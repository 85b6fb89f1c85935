//! Real scans with ground-truth poses (the Stanford bunny's `bun.conf`, or any files with a
//! poses file in that convention): every overlapping pair, registered from the ground truth
//! plus an initial rotation error, by every method.

use super::methods::{Budget, Method};
use super::output::{EvalReport, Grid, markdown_table, success_cell};
use super::{Protocol, RunInfo, Trial, relative_add_s, summarise};
use crate::LabError;
use nalgebra::Vector3;
use pnlk_geom::knn::{NearestNeighbors, nearest_distances};
use pnlk_geom::perturb::TestPerturbation;
use pnlk_geom::{PointCloud, Se3, rng};
use std::path::Path;

/// Settings of the scans experiment.
#[derive(Debug, Clone)]
pub struct ScansConfig {
    /// Initial rotation errors, degrees.
    pub errors_deg: Vec<f64>,
    /// Trials per pair and error (random axes).
    pub trials: usize,
    /// Points per cloud (each scan resampled independently for every trial).
    pub points: usize,
    /// A pair overlaps when this fraction of one scan lies within `overlap_distance` of the
    /// other once aligned.
    pub min_overlap: f64,
    /// As a fraction of the first scan's largest extent.
    pub overlap_distance: f64,
    /// The iteration budget.
    pub budget: Budget,
    /// The seed.
    pub seed: u64,
}

impl Default for ScansConfig {
    fn default() -> Self {
        Self {
            errors_deg: vec![0.0, 15.0, 30.0, 45.0],
            trials: 5,
            points: 1000,
            min_overlap: 0.5,
            overlap_distance: 0.013,
            budget: Budget::default(),
            seed: 1,
        }
    }
}

/// A scan in its own frame with its pose in the common frame.
pub struct Scan {
    /// The file's name.
    pub name: String,
    /// The points, in the scan's frame.
    pub cloud: PointCloud,
    /// Scan → world.
    pub pose: Se3,
}

/// Reads the scans a Stanford `.conf` file lists (paths relative to it).
pub fn read_conf_scans(conf: &Path) -> Result<Vec<Scan>, pnlk_io::Error> {
    let dir = conf.parent().unwrap_or(Path::new("."));
    pnlk_io::poses::read_stanford_conf(conf)?
        .into_iter()
        .map(|p| {
            let cloud = pnlk_io::load_cloud(dir.join(&p.file))?;
            Ok(Scan {
                name: p.file.clone(),
                cloud,
                pose: p.scan_to_world,
            })
        })
        .collect()
}

/// The ordered pairs (template, source) whose overlap after alignment reaches the minimum,
/// with that overlap.
pub fn overlapping_pairs(scans: &[Scan], cfg: &ScansConfig) -> Vec<(usize, usize, f64)> {
    let world: Vec<PointCloud> = scans
        .iter()
        .map(|s| {
            let c = s
                .cloud
                .resample(5000.min(s.cloud.len()), &mut rng(cfg.seed))
                .unwrap_or_else(|_| s.cloud.clone());
            c.transformed(&s.pose)
        })
        .collect();
    let scale = scans
        .first()
        .and_then(|s| s.cloud.bounding_box())
        .map_or(1.0, |b| b.max_extent() as f64);
    let d = cfg.overlap_distance * scale;
    let mut out = Vec::new();
    for i in 0..scans.len() {
        let Ok(tree) = NearestNeighbors::new(world[i].points()) else {
            continue;
        };
        for j in 0..scans.len() {
            if i == j {
                continue;
            }
            let near = nearest_distances(&tree, world[j].points());
            let overlap =
                near.iter().filter(|&&v| (v as f64) < d).count() as f64 / near.len().max(1) as f64;
            if overlap >= cfg.min_overlap {
                out.push((i, j, overlap));
            }
        }
    }
    out
}

fn scaled(g: &Se3, s: f64) -> Se3 {
    Se3::new(g.rotation, g.translation / s)
}

/// Registers every pair of `pairs` ([`overlapping_pairs`]; `tick(done, total)` after each trial): the source is scan `j` brought into scan `i`'s frame by
/// the ground truth, then turned by the initial error about its centroid. Translations in the
/// trials are divided by the template's largest extent, so errors read in unit-box units.
pub fn run(
    scans: &[Scan],
    pairs: &[(usize, usize, f64)],
    methods: &[Method],
    cfg: &ScansConfig,
    mut tick: impl FnMut(usize, usize),
) -> Result<Vec<Trial>, pnlk_geom::GeomError> {
    let (total, mut done) = (pairs.len() * cfg.errors_deg.len() * cfg.trials, 0);
    let mut trials = Vec::new();
    for (pi, &(i, j, _)) in pairs.iter().enumerate() {
        let (a, b) = (&scans[i], &scans[j]);
        let b_to_a = a.pose.inverse().compose(&b.pose);
        let scale = a
            .cloud
            .bounding_box()
            .map_or(1.0, |bb| bb.max_extent() as f64);
        for (ei, &err) in cfg.errors_deg.iter().enumerate() {
            for t in 0..cfg.trials {
                let seed = cfg.seed ^ ((pi as u64) << 32) ^ ((ei as u64) << 16) ^ t as u64;
                let template = a.cloud.resample(cfg.points, &mut rng(seed))?;
                let in_a = b
                    .cloud
                    .resample(cfg.points, &mut rng(seed.wrapping_add(1)))?
                    .transformed(&b_to_a);
                let c = in_a.centroid()?;
                let c = Vector3::new(c[0], c[1], c[2]);
                let p = TestPerturbation::sample(err, 0.0, &mut rng(seed.wrapping_add(2)))?;
                // Turn about the centroid: x ↦ R(x − c) + c.
                let r = p.transform();
                let turn = Se3::new(r.rotation, c - r.rotation * c);
                let source = in_a.transformed(&turn);
                let truth = turn.inverse();
                let estimates = Method::run_all(methods, &source, &template, &cfg.budget)?;
                for (m, estimate) in methods.iter().zip(estimates) {
                    let add_s =
                        relative_add_s((&source, None), &template, &estimate.transform, &truth)?;
                    trials.push(Trial {
                        group: format!("{} → {}", b.name, a.name),
                        method: m.name.clone(),
                        protocol: Protocol::Resample,
                        angle_deg: err,
                        noise: 0.0,
                        index: t,
                        estimate: scaled(&estimate.transform, scale),
                        truth: scaled(&truth, scale),
                        seconds: estimate.seconds,
                        confidence: Some(estimate.confidence),
                        add_s: Some(add_s),
                        symmetric: None,
                    });
                }
                done += 1;
                tick(done, total);
            }
        }
    }
    Ok(trials)
}

/// The scans experiment's report on the scans a `.conf` file lists: success and median error
/// over all overlapping pairs and per pair, against the initial error.
pub fn report(
    conf: &Path,
    methods: &[Method],
    cfg: &ScansConfig,
    info: &RunInfo,
    tick: impl FnMut(usize, usize),
) -> Result<EvalReport, LabError> {
    let scans = read_conf_scans(conf)?;
    let overlapping = overlapping_pairs(&scans, cfg);
    let trials = run(&scans, &overlapping, methods, cfg, tick)?;
    let pairs = overlapping.len();
    let mut all = trials.clone();
    for t in &mut all {
        t.group = "all pairs".into();
    }
    let per_pair = summarise(&trials, info.thresholds);
    // Charts over all pairs; the files hold every trial and both summaries.
    let mut grid = Grid::new(all, info, "initial rotation error (degrees)", |c| {
        c.angle_deg
    });
    let cells = grid.cells.clone();
    let tables = format!(
        "## All {pairs} overlapping pairs: success rate (median rotation error)\n\n{}\n\
## Per pair: success rate (median rotation error)\n\n{}\n",
        markdown_table(
            &cells,
            "initial error",
            |x| format!("{:.0}°", x.angle_deg),
            success_cell
        ),
        markdown_table(
            &per_pair,
            "pair, initial error",
            |x| format!("{}, {:.0}°", x.group, x.angle_deg),
            success_cell
        )
    );
    let text = format!(
        "Scans: {} ({} scans, {pairs} overlapping ordered pairs: ≥ {:.0}% of the source within {:.1}% of the template's size once aligned). \
Each trial resamples both scans to {} points, brings the source into the template's frame by the ground truth, and turns it by the \
initial error about its centroid (a random axis). Translation errors are in units of the template's largest extent. ICP starts from there (not from the centroids) and \
trims the worst {:.0}% of its correspondences each step. Model: {}.",
        conf.display(),
        scans.len(),
        100.0 * cfg.min_overlap,
        100.0 * cfg.overlap_distance,
        cfg.points,
        100.0 * cfg.budget.icp_trim,
        info.model
    );
    grid.trials = trials;
    grid.cells.extend(per_pair);
    grid.report("scans", &text, tables, (info.thresholds, cfg.seed))
}
