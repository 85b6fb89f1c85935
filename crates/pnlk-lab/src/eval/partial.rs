//! Partial views, the paper's Section 4.3: a scan — the part of an independent sample of a
//! shape that a sensor sees (the paper's mean-depth model, from a random direction at
//! distance 2√3) — moved by the initial angle about a random axis plus a translation in
//! U[0, 0.3]³, registered onto the whole shape. Methods register it as two clouds, or
//! scan-to-model with visibility passes ([`pnlk::scan`]), told where the sensor was.

use super::output::{EvalReport, Grid, success_tables_by_group};
use super::symmetry::symmetric_shapes;
use super::{Protocol, RunInfo, Trial, object_add_s};
use crate::LabError;
use crate::eval::angle::Group;
use crate::eval::methods::centroid_alignment;
use pnlk::icp::{IcpConfig, IcpMethod, icp};
use pnlk::lk::LkConfig;
use pnlk::model::FeatureExtractor;
use pnlk::register::{RegisterOptions, register};
use pnlk::scan::{ScanOptions, Visibility, icp_scan, register_scan};
use pnlk::search::SearchMode;
use pnlk_geom::partial::{random_sensor, seen_from};
use pnlk_geom::perturb::TestPerturbation;
use pnlk_geom::{PointCloud, Se3, rng};
use std::time::{Duration, Instant};

/// Settings of the partial-view experiment.
#[derive(Debug, Clone)]
pub struct PartialConfig {
    /// Initial angles, degrees.
    pub angles: Vec<f64>,
    /// Trials per group and angle (cycling through the group's shapes).
    pub trials: usize,
    /// Points of the whole-shape template and of the sample the scan is cut from.
    pub points: usize,
    /// Each translation component is uniform in `[0, this]`.
    pub max_translation: f64,
    /// Visibility passes of the scan-to-model methods.
    pub passes: usize,
    /// The seed of every random choice.
    pub seed: u64,
    /// Also write each pair (`pairs/`: the scan, the model, the sensor and the truth), so
    /// that other tools can register the same pairs (`scripts/compare_partial.py`).
    pub save_pairs: bool,
}

impl Default for PartialConfig {
    fn default() -> Self {
        Self {
            angles: vec![0.0, 30.0, 60.0, 90.0],
            trials: 10,
            points: 1000,
            max_translation: 0.3,
            passes: 30,
            seed: 1,
            save_pairs: false,
        }
    }
}

/// A method of the partial-view experiment.
#[derive(Clone, Copy)]
pub enum PartialMethod<'a> {
    /// Point-to-plane ICP from the centroid alignment, the two clouds as they are.
    Icp,
    /// Trimmed point-to-plane ICP with visibility passes, from the start alone or (`auto`)
    /// with turned starts where that fails ([`ScanOptions::search`]).
    ScanIcp(SearchMode),
    /// PointNetLK on the two clouds as they are (`register`, both ways).
    Lk(&'a dyn FeatureExtractor, LkConfig),
    /// PointNetLK with visibility passes (turned starts where the start fails), then (when
    /// `true`) `--refine icp`: trimmed ICP passes from its result and, with turned starts,
    /// from the start, the best kept ([`pnlk::scan::refine_scan`]).
    ScanLk(&'a dyn FeatureExtractor, LkConfig, bool),
}

impl<'a> PartialMethod<'a> {
    /// The scan-to-model ICP rows, named: alone, and searched.
    pub fn scan_icp_rows() -> Vec<(String, PartialMethod<'a>)> {
        vec![
            ("ICP scan-to-model".into(), Self::ScanIcp(SearchMode::Off)),
            (
                "ICP scan-to-model, searched".into(),
                Self::ScanIcp(SearchMode::Auto),
            ),
        ]
    }

    /// The scan-to-model PointNetLK rows of the model `name`, named: alone, and with
    /// `--refine icp`.
    pub fn scan_lk_rows(
        name: &str,
        net: &'a dyn FeatureExtractor,
        lk: LkConfig,
    ) -> Vec<(String, PartialMethod<'a>)> {
        vec![
            (
                format!("PointNetLK ({name}) scan-to-model"),
                Self::ScanLk(net, lk, false),
            ),
            (
                format!("PointNetLK ({name}) scan-to-model + ICP"),
                Self::ScanLk(net, lk, true),
            ),
        ]
    }
}

/// ICP's settings in this experiment: point-to-plane, trimmed for the partial overlap.
fn icp_config(max_iterations: usize) -> IcpConfig {
    IcpConfig {
        method: IcpMethod::PointToPlane,
        max_iterations,
        trim: 0.2,
        ..IcpConfig::default()
    }
}

impl PartialMethod<'_> {
    /// The estimate, and the time of an earlier run it reused (zero if none): a refined
    /// scan-to-model row starts from the result of the unrefined row of the same model and
    /// loop on this pair where that ran (`coarse` holds them), as `register --scan --refine
    /// icp` would, so PointNetLK runs once for both and its time counts in both.
    /// `opts` are the scan-to-model settings (the sensor among them); the two-cloud methods
    /// ignore them.
    pub(crate) fn run(
        &self,
        (scan, model): (&PointCloud, &PointCloud),
        opts: &ScanOptions,
        coarse: &mut Vec<Coarse>,
    ) -> Result<(Se3, Duration), LabError> {
        let none = Duration::ZERO;
        Ok(match *self {
            PartialMethod::Icp => {
                let init = centroid_alignment(scan, model)?;
                (icp(scan, model, &init, &icp_config(50))?.transform, none)
            }
            PartialMethod::ScanIcp(search) => {
                let r = icp_scan(
                    scan,
                    model,
                    &icp_config(3),
                    &ScanOptions { search, ..*opts },
                )?;
                (r.transform, none)
            }
            PartialMethod::Lk(net, lk) => {
                let o = RegisterOptions {
                    lk: LkConfig {
                        max_iterations: 10,
                        ..lk
                    },
                    points: 0,
                    // PointNetLK alone, as the paper's row (not the overlap stage).
                    overlap: pnlk::overlap::OverlapMode::Off,
                    search: pnlk::search::SearchConfig {
                        mode: pnlk::search::SearchMode::Off,
                        ..Default::default()
                    },
                    ..RegisterOptions::default()
                };
                (register(net, scan, model, &o)?.transform, none)
            }
            PartialMethod::ScanLk(net, lk, refine) => {
                let key = std::ptr::from_ref(net).cast::<()>() as usize;
                let earlier = coarse.iter().find(|c| c.net == key && c.lk == lk);
                let (result, reused) = match earlier {
                    Some(c) => (c.result.clone(), c.took),
                    None => {
                        let start = Instant::now();
                        let result = register_scan(net, scan, model, (&lk, 1), opts)?;
                        let took = start.elapsed();
                        coarse.push(Coarse {
                            net: key,
                            lk,
                            result: result.clone(),
                            took,
                        });
                        (result, none)
                    }
                };
                if refine {
                    let refined =
                        pnlk::scan::refine_scan(scan, model, &result, &icp_config(3), opts)?;
                    (refined.transform, reused)
                } else {
                    (result.transform, reused)
                }
            }
        })
    }
}

/// A scan-to-model PointNetLK result on the current pair, for the refined row to start from.
pub(crate) struct Coarse {
    /// The network's address: the same model.
    net: usize,
    lk: LkConfig,
    result: pnlk::scan::ScanRegistration,
    took: Duration,
}

/// One row of `pairs/pairs.csv`: a pair's files, where the sensor was (the scan's frame) and
/// the true transform scan → model (rows of its 3×4 matrix).
#[derive(serde::Serialize)]
struct PairRow {
    pair: usize,
    group: String,
    angle_deg: f64,
    trial: usize,
    scan: String,
    model: String,
    sensor_x: f64,
    sensor_y: f64,
    sensor_z: f64,
    r00: f64,
    r01: f64,
    r02: f64,
    t0: f64,
    r10: f64,
    r11: f64,
    r12: f64,
    t1: f64,
    r20: f64,
    r21: f64,
    r22: f64,
    t2: f64,
    symmetric: u8,
}

impl PairRow {
    fn new(
        pair: usize,
        (group, angle_deg, trial): (&str, f64, usize),
        sensor: [f64; 3],
        truth: &Se3,
        symmetric: bool,
    ) -> Self {
        let (r, t) = (truth.rotation, truth.translation);
        Self {
            pair,
            group: group.into(),
            angle_deg,
            trial,
            scan: format!("{pair:04}-scan.ply"),
            model: format!("{pair:04}-model.ply"),
            sensor_x: sensor[0],
            sensor_y: sensor[1],
            sensor_z: sensor[2],
            r00: r[(0, 0)],
            r01: r[(0, 1)],
            r02: r[(0, 2)],
            t0: t[0],
            r10: r[(1, 0)],
            r11: r[(1, 1)],
            r12: r[(1, 2)],
            t1: t[1],
            r20: r[(2, 0)],
            r21: r[(2, 1)],
            r22: r[(2, 2)],
            t2: t[2],
            symmetric: u8::from(symmetric),
        }
    }
}

/// The report: success and median rotation error per group, angle and method.
/// `tick(done, total)` after each pair.
pub fn report(
    groups: &[Group],
    methods: &[(String, PartialMethod)],
    cfg: &PartialConfig,
    info: &RunInfo,
    mut tick: impl FnMut(usize, usize),
) -> Result<EvalReport, LabError> {
    if cfg.trials == 0 || cfg.points < 40 {
        return Err(LabError::Settings(format!(
            "the partial experiment needs at least 1 trial and 40 points (got {} and {})",
            cfg.trials, cfg.points
        )));
    }
    let shaped: Vec<&Group> = groups.iter().filter(|g| !g.clouds.is_empty()).collect();
    let total = shaped.len() * cfg.angles.len() * cfg.trials;
    let (mut done, mut trials) = (0, Vec::new());
    let (mut pair_rows, mut pair_files) = (Vec::new(), Vec::new());
    for (gi, g) in shaped.iter().enumerate() {
        let symmetric = symmetric_shapes(&g.clouds, cfg.seed)?;
        for (ai, &angle) in cfg.angles.iter().enumerate() {
            for t in 0..cfg.trials {
                let seed = cfg.seed ^ ((gi as u64) << 40) ^ ((ai as u64) << 20) ^ t as u64;
                let dense = &g.clouds[t % g.clouds.len()];
                let model = dense.resample(cfg.points, &mut rng(seed.wrapping_add(17)))?;
                let other = dense.resample(cfg.points, &mut rng(seed.wrapping_add(18)))?;
                let c = other.centroid()?;
                let sensor = random_sensor(
                    [c[0] as f64, c[1] as f64, c[2] as f64],
                    &mut rng(seed.wrapping_add(19)),
                );
                let seen = PointCloud::new(seen_from(other.points(), sensor)?);
                let p = TestPerturbation::sample(
                    angle,
                    cfg.max_translation,
                    &mut rng(seed.wrapping_add(20)),
                )?;
                let igt = p.transform();
                let scan = seen.transformed(&igt);
                let at = igt.apply(&nalgebra::Vector3::from(sensor));
                let sensor_seen = [at[0], at[1], at[2]];
                if cfg.save_pairs {
                    let row = PairRow::new(
                        pair_rows.len(),
                        (&g.name, angle, t),
                        sensor_seen,
                        &igt.inverse(),
                        symmetric[t % g.clouds.len()],
                    );
                    let ply =
                        |c: &PointCloud| pnlk_io::ply_bytes(c, &[], pnlk_io::PlyEncoding::Binary);
                    pair_files.push((format!("pairs/{}", row.scan), ply(&scan)));
                    pair_files.push((format!("pairs/{}", row.model), ply(&model)));
                    pair_rows.push(row);
                }
                let opts = ScanOptions {
                    sensor: sensor_seen,
                    passes: cfg.passes,
                    points: cfg.points,
                    // The scans are cut by the paper's model: the loop is told so.
                    visibility: Visibility::MeanDepth,
                    ..ScanOptions::default()
                };
                let scorer = pnlk::fit::FitScorer::new(&scan, &model, 0)?;
                let mut coarse = Vec::new();
                for (name, m) in methods {
                    let start = Instant::now();
                    let (estimate, reused) = m.run((&scan, &model), &opts, &mut coarse)?;
                    let seconds = (start.elapsed() + reused).as_secs_f64();
                    let add_s = object_add_s(&model, dense, &estimate, &igt.inverse())?;
                    trials.push(Trial {
                        group: g.name.clone(),
                        method: name.clone(),
                        protocol: Protocol::Resample,
                        angle_deg: angle,
                        noise: 0.0,
                        index: t,
                        estimate,
                        truth: igt.inverse(),
                        seconds,
                        confidence: Some(scorer.fit(&estimate).confidence),
                        add_s: Some(add_s),
                        symmetric: Some(symmetric[t % g.clouds.len()]),
                    });
                }
                done += 1;
                tick(done, total);
            }
        }
    }
    let grid = Grid::new(trials, info, "initial rotation angle (degrees)", |c| {
        c.angle_deg
    });
    let tables = success_tables_by_group(&grid.cells, "angle");
    let text = format!(
        "Each trial: a template of {} points sampled from a shape in the unit box (the whole shape), and a scan: the part \
of an independent {}-point sample that a sensor sees (visible = nearer than the mean depth; the sensor at distance 2√3 from \
the sample's centre in a random direction), rotated by the angle about a random axis and translated by U[0, {}]³. \
{} trials per cell. Methods: point-to-plane ICP (50 iterations) from the centroid alignment; the same with visibility passes \
(3 trimmed iterations a pass, 20% trimmed); PointNetLK on the two clouds (10 updates, both ways); PointNetLK with visibility \
passes (one update a pass, at most {} passes, then the whole loop on the part of the scan and of the model's visible part \
that both hold), alone and followed by the ICP passes (from its result, and searched from the start as the ICP row; the \
one that lays the scan on the model best is kept). Scan-to-model methods are told where \
the sensor was. PointNetLK's loop: {}. ADD-S here is that of the object's pose: the whole template (the model) placed in the \
scan's frame by the inverse of the estimate, against the shape's dense 10 000-point sample placed by the truth (a scan's own \
points would count a half-bottle turned about its axis as a miss).",
        cfg.points,
        cfg.points,
        cfg.max_translation,
        cfg.trials,
        cfg.passes,
        info.lk.describe()
    );
    let text = if cfg.save_pairs {
        format!(
            "{text}\n\n`pairs/`: each pair as registered, the scan and the model (binary PLY) and \
`pairs.csv` (per pair its files, where the sensor was in the scan's frame, the true transform scan → model as the \
rows of its 3×4 matrix, and whether the shape is symmetric), for other tools to register the same pairs \
(`scripts/compare_partial.py`)."
        )
    } else {
        text
    };
    let mut report = grid.report("partial", &text, tables, (info.thresholds, cfg.seed))?;
    if cfg.save_pairs {
        report.files.push((
            "pairs/pairs.csv".into(),
            super::output::csv("pairs.csv", &pair_rows)?,
        ));
        report.files.extend(pair_files);
    }
    Ok(report)
}
