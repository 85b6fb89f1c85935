//! Real scans onto a whole model (scan-to-model, as `register --scan` and `icp --scan` run
//! it): each scan that a poses file lists, registered onto a model in the file's common frame,
//! from the scanner's own frame (the start is then the scan's recorded pose: 0°–180° on the
//! Stanford bunny) and from the truth turned by initial rotation errors about the scan's
//! centroid. The methods are `eval partial`'s scan-to-model rows.

use super::output::{EvalReport, Grid, success_tables_by_group};
use super::partial::PartialMethod;
use super::scans::Scan;
use super::{Protocol, RunInfo, Trial};
use crate::LabError;
use crate::plot::{Chart, Series};
use nalgebra::Vector3;
use pnlk::scan::{ScanOptions, Visibility};
use pnlk_geom::metrics::{PoseError, rotation_error_deg};
use pnlk_geom::perturb::TestPerturbation;
use pnlk_geom::{PointCloud, Se3, rng};
use std::fmt::Write;
use std::time::Instant;

/// Settings of the scan-to-model experiment.
#[derive(Debug, Clone)]
pub struct ScanToModelConfig {
    /// Initial rotation errors from the truth, degrees (the starts from the scanner frames
    /// come besides).
    pub errors_deg: Vec<f64>,
    /// Trials per scan and error (random axes).
    pub trials: usize,
    /// Where the sensor was, in every scan's own frame.
    pub sensor: [f64; 3],
    /// Which of the model's points the sensor sees.
    pub visibility: Visibility,
    /// The most visibility passes.
    pub passes: usize,
    /// Points of the scan and of the model's visible part per pass.
    pub points: usize,
    /// The seed of the subsampling and of the error axes.
    pub seed: u64,
}

impl Default for ScanToModelConfig {
    fn default() -> Self {
        Self {
            errors_deg: vec![0.0, 30.0, 60.0, 90.0],
            trials: 1,
            sensor: [0.0; 3],
            visibility: Visibility::Surface,
            passes: 30,
            points: 1000,
            seed: 0,
        }
    }
}

/// The group of every trial from the truth turned by an error.
pub const FROM_TRUTH: &str = "All scans, from the truth turned by the error";

/// Where a registration starts: the scan as the method gets it, where the sensor is in that
/// frame, the truth (that frame → the model's) and the trial's place in the grid.
struct Start {
    source: PointCloud,
    sensor: [f64; 3],
    truth: Se3,
    group: String,
    angle_deg: f64,
    index: usize,
}

/// The starts of scan `si`: from its scanner frame (group: the scan's name), then from the
/// truth turned by each error about the scan's centroid (group [`FROM_TRUTH`]).
fn starts(si: usize, scan: &Scan, cfg: &ScanToModelConfig) -> Result<Vec<Start>, LabError> {
    let mut out = vec![Start {
        source: scan.cloud.clone(),
        sensor: cfg.sensor,
        truth: scan.pose,
        group: scan.name.clone(),
        angle_deg: rotation_error_deg(&Se3::identity(), &scan.pose),
        index: 0,
    }];
    let in_model = scan.cloud.transformed(&scan.pose);
    let c = Vector3::from(in_model.centroid()?);
    for (ei, &err) in cfg.errors_deg.iter().enumerate() {
        for t in 0..cfg.trials {
            let seed = cfg.seed ^ ((si as u64) << 32) ^ ((ei as u64) << 16) ^ t as u64;
            let r = TestPerturbation::sample(err, 0.0, &mut rng(seed))?
                .transform()
                .rotation;
            // Placed by its pose, then turned about the centroid: x ↦ R(x − c) + c; the
            // sensor with it.
            let about = Se3::new(r, c - r * c);
            let turn = about.compose(&scan.pose);
            let at = turn.apply(&Vector3::from(cfg.sensor));
            out.push(Start {
                source: scan.cloud.transformed(&turn),
                sensor: [at[0], at[1], at[2]],
                truth: about.inverse(),
                group: FROM_TRUTH.into(),
                angle_deg: err,
                index: t,
            });
        }
    }
    Ok(out)
}

/// `g` as a map from the source's centroid-centred frame, its translation divided by
/// `scale`: the translation error then reads as how far the scan's centroid lands from where
/// the truth puts it, in units of the model's size (not the lever arm of a rotation about a
/// scanner origin a metre away).
fn about_centroid(g: &Se3, c: &Vector3<f64>, scale: f64) -> Se3 {
    Se3::new(g.rotation, (g.rotation * c + g.translation) / scale)
}

/// Registers every scan onto `model` from every start by every method; `tick(done, total)`
/// after each start.
pub fn run(
    scans: &[Scan],
    model: &PointCloud,
    methods: &[(String, PartialMethod)],
    cfg: &ScanToModelConfig,
    mut tick: impl FnMut(usize, usize),
) -> Result<Vec<Trial>, LabError> {
    if scans.is_empty() {
        return Err(LabError::Settings("the poses file lists no scan".into()));
    }
    let scale = model
        .bounding_box()
        .map(|b| b.max_extent() as f64)
        .filter(|e| e.is_finite() && *e > 0.0)
        .ok_or(pnlk_geom::GeomError::ZeroExtent)?;
    let total = scans.len() * (1 + cfg.errors_deg.len() * cfg.trials);
    let (mut done, mut trials) = (0, Vec::new());
    for (si, scan) in scans.iter().enumerate() {
        for s in starts(si, scan, cfg)? {
            let opts = ScanOptions {
                sensor: s.sensor,
                passes: cfg.passes,
                points: cfg.points,
                seed: cfg.seed,
                visibility: cfg.visibility,
                ..ScanOptions::default()
            };
            let c = Vector3::from(s.source.centroid()?);
            let scorer = pnlk::fit::FitScorer::new(&s.source, model, cfg.seed)?;
            let mut coarse = Vec::new();
            for (name, m) in methods {
                let started = Instant::now();
                let (estimate, reused) = m
                    .run((&s.source, model), &opts, &mut coarse)
                    .map_err(|e| LabError::Settings(format!("{}, {name}: {e}", scan.name)))?;
                trials.push(Trial {
                    group: s.group.clone(),
                    method: name.clone(),
                    protocol: Protocol::Resample,
                    angle_deg: s.angle_deg,
                    noise: 0.0,
                    index: s.index,
                    estimate: about_centroid(&estimate, &c, scale),
                    truth: about_centroid(&s.truth, &c, scale),
                    seconds: (started.elapsed() + reused).as_secs_f64(),
                    confidence: Some(scorer.fit(&estimate).confidence),
                    add_s: None,
                    symmetric: None,
                });
            }
            done += 1;
            tick(done, total);
        }
    }
    Ok(trials)
}

/// The table of the starts from the scanner frames (`trials` holds only those): per scan its
/// start and each method's errors, then how many each method placed and its worst and median
/// rotation error.
fn scanner_table(trials: &[Trial], scans: &[Scan], thresholds: (f64, f64)) -> String {
    let methods = super::output::distinct(trials.iter().map(|t| t.method.clone()));
    let error = |scan: &Scan, m: &str| {
        trials
            .iter()
            .find(|t| t.group == scan.name && t.method == m)
            .map(Trial::error)
    };
    let placed = |e: &PoseError| e.within(thresholds.0, thresholds.1);
    let mut s = format!("| scan (start) | {} |\n|---|", methods.join(" | "));
    s.push_str(&"---|".repeat(methods.len()));
    s.push('\n');
    for scan in scans {
        let cells: Vec<String> = methods
            .iter()
            .map(|m| {
                error(scan, m).map_or("–".into(), |e| {
                    let mark = if placed(&e) { "" } else { " ✗" };
                    format!("{:.2}° / {:.4}{mark}", e.rotation_deg, e.translation)
                })
            })
            .collect();
        let start = rotation_error_deg(&Se3::identity(), &scan.pose);
        let _ = writeln!(s, "| {} ({start:.0}°) | {} |", scan.name, cells.join(" | "));
    }
    let summary: Vec<String> = methods
        .iter()
        .map(|m| {
            let errors: Vec<PoseError> = scans.iter().filter_map(|scan| error(scan, m)).collect();
            let rot: Vec<f64> = errors.iter().map(|e| e.rotation_deg).collect();
            format!(
                "{} of {}; worst {:.2}°, median {:.2}°",
                errors.iter().filter(|e| placed(e)).count(),
                errors.len(),
                rot.iter().copied().fold(f64::NAN, f64::max),
                pnlk_geom::metrics::median(&rot)
            )
        })
        .collect();
    let _ = writeln!(s, "| placed | {} |", summary.join(" | "));
    s
}

/// Each method's rotation error from the scanner frames against the scan's start, log scale
/// (errors under 0.01° drawn at 0.01°), with the success threshold.
fn scanner_chart(trials: &[Trial], threshold_deg: f64) -> Chart {
    let methods = super::output::distinct(trials.iter().map(|t| t.method.clone()));
    let series = methods
        .iter()
        .map(|m| {
            let mut points: Vec<(f64, f64)> = trials
                .iter()
                .filter(|t| &t.method == m)
                .map(|t| (t.angle_deg, t.error().rotation_deg.max(0.01)))
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series {
                name: m.clone(),
                points,
                dashed: !m.contains("PointNetLK"),
            }
        })
        .collect();
    Chart {
        title: "From the scanner frames: each scan's rotation error".into(),
        x_label: "the scan's start: its recorded rotation (degrees)".into(),
        y_label: "rotation error (degrees)".into(),
        series,
        log_y: true,
        h_line: Some((threshold_deg, format!("{threshold_deg}°"))),
        ..Default::default()
    }
}

/// The report: the starts from the scanner frames scan by scan, and success against the
/// initial error from the truth over all scans (charted).
pub fn report(
    (scans, source): (&[Scan], &str),
    (model, model_name): (&PointCloud, &str),
    methods: &[(String, PartialMethod)],
    cfg: &ScanToModelConfig,
    info: &RunInfo,
    tick: impl FnMut(usize, usize),
) -> Result<EvalReport, LabError> {
    let trials = run(scans, model, methods, cfg, tick)?;
    let (turned, scanner): (Vec<Trial>, Vec<Trial>) =
        trials.into_iter().partition(|t| t.group == FROM_TRUTH);
    let mut grid = Grid::new(turned, info, "initial rotation error (degrees)", |c| {
        c.angle_deg
    });
    let tables = format!(
        "## From the scanner frames: rotation error / translation error (✗: missed)\n\n{}\n{}",
        scanner_table(&scanner, scans, info.thresholds),
        success_tables_by_group(&grid.cells, "initial error")
    );
    let text = format!(
        "Scans: {source} ({} scans), each registered onto the model {model_name} ({} points, in the poses file's \
common frame). From the scanner frames: each scan as recorded, so the start is its recorded pose (the angle in brackets). \
From the truth: the scan placed by its pose, then turned by the error about its centroid (a random axis, {} trial(s) per \
scan and error). The sensor at {:?} in each scan's frame; visibility `{}`; at most {} passes of {} points. Errors: the \
rotation's, and how far the scan's centroid lands from where the truth puts it, in units of the model's largest \
extent. Methods: trimmed point-to-plane ICP with visibility passes (3 iterations a pass, 20% trimmed), alone and with turned \
starts where the passes fail (`pnlk icp --scan --search auto`); PointNetLK scan-to-model (`pnlk register --scan`) and \
with `--refine icp`. PointNetLK's loop: {}.",
        scans.len(),
        model.len(),
        cfg.trials,
        cfg.sensor,
        cfg.visibility,
        cfg.passes,
        cfg.points,
        info.lk.describe()
    );
    grid.charts.push((
        "rotation-error-from-the-scanner-frames".into(),
        scanner_chart(&scanner, info.thresholds.0),
    ));
    grid.cells
        .extend(super::summarise(&scanner, info.thresholds));
    grid.trials.extend(scanner);
    grid.report("scan-to-model", &text, tables, (info.thresholds, cfg.seed))
}
