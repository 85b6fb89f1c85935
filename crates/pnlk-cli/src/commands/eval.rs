//! `pnlk eval`: the paper's experiments, each writing CSV, JSON, plots and a report.

use super::LoopArgs;
use super::model_args::ModelArgs;
use crate::progress;
use anyhow::Context;
use pnlk::icp::IcpMethod;
use pnlk::lk::LkConfig;
use pnlk::model::{FeatureExtractor, FusedPointNet};
use pnlk_lab::eval::angle::{AngleConfig, Group, modelnet_groups, procedural_groups};
use pnlk_lab::eval::methods::{Budget, Kind, Method, parse_methods};
use pnlk_lab::eval::output::{
    charts_by_group, distinct, markdown_table, summary_csv, trials_csv, twist_csv, write,
    write_chart,
};
use pnlk_lab::eval::{CellSummary, Protocol, Trial, summarise};
use pnlk_lab::plot::{Chart, Series};
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand)]
pub enum Experiment {
    /// Success rate and errors against the initial angle, per data group and method, for both
    /// protocols (the references' exact copy of the template and an independent resample).
    Angle(AngleArgs),
    /// The same against Gaussian noise on the source (angles uniform up to --max-angle), for
    /// one or more models (say a max-pool and an average-pool one).
    Noise(NoiseArgs),
    /// Registration time against the number of points, log-log, with fitted slopes.
    Time(TimeArgs),
    /// PointNetLK's feature residual and ICP's cost against a rotation about z of one shape
    /// against another of the same family.
    Cost(CostArgs),
    /// Real scans with ground-truth poses: every overlapping pair, from the truth plus an
    /// initial error.
    Scans(ScansArgs),
}

#[derive(clap::Args)]
pub struct Common {
    /// The output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Success threshold on the rotation error, degrees.
    #[arg(long, default_value_t = 5.0)]
    max_rotation_deg: f64,
    /// Success threshold on the translation error (unit box).
    #[arg(long, default_value_t = 0.01)]
    max_translation: f64,
    /// PointNetLK updates.
    #[arg(long, default_value_t = 10)]
    lk_iterations: usize,
    #[command(flatten)]
    lk: LoopArgs,
    /// ICP iterations at most.
    #[arg(long, default_value_t = 10)]
    icp_iterations: usize,
}

impl Common {
    fn thresholds(&self) -> (f64, f64) {
        (self.max_rotation_deg, self.max_translation)
    }
    fn lk(&self) -> LkConfig {
        self.lk.lk()
    }
    fn budget(&self) -> Budget {
        Budget {
            lk_iterations: self.lk_iterations,
            icp_iterations: self.icp_iterations,
            icp_from_centroids: true,
            icp_trim: 0.0,
        }
    }
}

#[derive(clap::Args)]
pub struct DataArgs {
    /// The data: `procedural` (pnlk's shapes; seen and unseen families), `modelnet40=DIR`
    /// (the paper's two halves of the categories), or mesh/cloud files (one group each).
    #[arg(long, default_value = "procedural", num_args = 1.., value_name = "SPEC")]
    data: Vec<String>,
    /// Shapes per procedural family, or meshes per ModelNet category.
    #[arg(long, default_value_t = 4)]
    shapes: usize,
    /// Points per cloud.
    #[arg(long, default_value_t = 1000)]
    points: usize,
}

#[derive(clap::Args)]
pub struct AngleArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    model: ModelArgs,
    /// Methods: lk, icp, icp-pl, lk+icp, lk+icp-pl.
    #[arg(long, default_value = "lk,icp,icp-pl,lk+icp")]
    methods: String,
    /// Trials per group, angle and protocol.
    #[arg(long, default_value_t = 20)]
    trials: usize,
    /// The largest initial angle, degrees (up to 180).
    #[arg(long, default_value_t = 90.0)]
    max_angle: f64,
    /// The angle step, degrees.
    #[arg(long, default_value_t = 10.0)]
    step: f64,
    /// Protocols: resample, exact.
    #[arg(long, default_value = "resample,exact")]
    protocols: String,
}

#[derive(clap::Args)]
pub struct NoiseArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    data: DataArgs,
    /// Models (pnlk files or reference checkpoints); default: the built-in one.
    #[arg(long = "model", value_name = "PATH")]
    models: Vec<PathBuf>,
    /// Noise standard deviations.
    #[arg(long, default_value = "0,0.01,0.02,0.03,0.04", value_delimiter = ',')]
    noise: Vec<f64>,
    /// Trial angles are uniform in [0, this] degrees.
    #[arg(long, default_value_t = 45.0)]
    max_angle: f64,
    /// Trials per group and noise level.
    #[arg(long, default_value_t = 20)]
    trials: usize,
}

#[derive(clap::Args)]
pub struct TimeArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    model: ModelArgs,
    /// Point counts.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "500,1000,2000,5000,10000,20000,50000,100000,200000,500000,1000000"
    )]
    sizes: Vec<usize>,
    /// Brute-force ICP up to this many points.
    #[arg(long, default_value_t = 20000)]
    max_brute_force: usize,
    /// Timings per size (the median is kept; one above 200 000 points).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
}

#[derive(clap::Args)]
pub struct CostArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    model: ModelArgs,
    /// The rotated shape (default: a procedural chair).
    #[arg(long, value_name = "FILE")]
    rotated: Option<PathBuf>,
    /// The fixed shape (default: another procedural chair).
    #[arg(long, value_name = "FILE")]
    fixed: Option<PathBuf>,
    /// Angles over 360°.
    #[arg(long, default_value_t = 72)]
    steps: usize,
    /// Points per cloud.
    #[arg(long, default_value_t = 1000)]
    points: usize,
}

#[derive(clap::Args)]
pub struct ScansArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    model: ModelArgs,
    /// A Stanford `.conf` poses file; its scans are read from beside it (default: the bunny
    /// in ../shared/data).
    #[arg(long, value_name = "FILE")]
    conf: Option<PathBuf>,
    /// Methods: lk, icp, icp-pl, lk+icp, lk+icp-pl.
    #[arg(long, default_value = "lk,icp,lk+icp")]
    methods: String,
    /// Initial rotation errors, degrees.
    #[arg(long, value_delimiter = ',', default_value = "0,15,30,45")]
    errors: Vec<f64>,
    /// Trials per pair and error.
    #[arg(long, default_value_t = 5)]
    trials: usize,
    /// Points per cloud.
    #[arg(long, default_value_t = 1000)]
    points: usize,
    /// ICP's trimming (the fraction of the worst correspondences dropped each step; the
    /// scans overlap partially).
    #[arg(long, default_value_t = 0.3)]
    trim: f64,
}

pub fn run(e: Experiment) -> anyhow::Result<()> {
    match e {
        Experiment::Angle(a) => angle(a),
        Experiment::Noise(a) => noise(a),
        Experiment::Time(a) => time(a),
        Experiment::Cost(a) => cost(a),
        Experiment::Scans(a) => scans(a),
    }
}

fn groups(d: &DataArgs, seed: u64) -> anyhow::Result<Vec<Group>> {
    let mut out = Vec::new();
    for spec in &d.data {
        if spec == "procedural" {
            out.extend(procedural_groups(d.shapes, seed)?);
        } else if let Some(dir) = spec.strip_prefix("modelnet40=") {
            out.extend(modelnet_groups(Path::new(dir), d.shapes, seed)?);
        } else {
            let p = Path::new(spec);
            let loaded = pnlk_io::load(p)?;
            let mut dense = match loaded.mesh() {
                Some(m) => m
                    .sample_surface(10_000, &mut pnlk_geom::rng(seed))?
                    .without_normals(),
                None => loaded.cloud.without_normals(),
            };
            dense.normalize_unit_box()?;
            out.push(Group {
                name: p
                    .file_name()
                    .map_or(spec.clone(), |f| f.to_string_lossy().into_owned()),
                clouds: vec![dense],
            });
        }
    }
    if out.is_empty() {
        anyhow::bail!("no data: pass --data procedural, modelnet40=DIR or files");
    }
    Ok(out)
}

fn protocols(s: &str) -> anyhow::Result<Vec<Protocol>> {
    s.split(',')
        .map(|p| match p.trim() {
            "resample" => Ok(Protocol::Resample),
            "exact" => Ok(Protocol::Exact),
            o => anyhow::bail!("unknown protocol {o:?} (expected resample or exact)"),
        })
        .collect()
}

fn prepare_out(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

/// Writes trials, summaries and the report; `charts` are (file stem, chart).
fn finish(
    c: &Common,
    name: &str,
    protocol_text: &str,
    trials: &[Trial],
    cells: &[CellSummary],
    charts: Vec<(String, Chart)>,
    tables: &str,
) -> anyhow::Result<()> {
    let out = &c.out;
    write(
        out,
        "trials.csv",
        trials_csv(trials, c.thresholds()).as_bytes(),
    )?;
    write(out, "trials_twist.csv", twist_csv(trials).as_bytes())?;
    write(out, "summary.csv", summary_csv(cells).as_bytes())?;
    write(
        out,
        "summary.json",
        serde_json::to_string_pretty(cells)?.as_bytes(),
    )?;
    let mut images = Vec::new();
    for (stem, chart) in &charts {
        images.push(write_chart(out, stem, chart)?);
    }
    let mut md = format!(
        "# pnlk eval {name}\n\n{protocol_text}\n\nSuccess: rotation error < {}° and translation error < {} (unit box). \
Seed {}. pnlk {}.\n\nFiles: `trials.csv` (one row per registration), `trials_twist.csv` (the reference test's 12 \
columns: log of the estimate, then log of igt), `summary.csv` / `summary.json` (per cell: success, mean and median \
errors, Euler-angle RMSE and MAE as in PointNetLK Revisited, time).\n\n{tables}\n",
        c.max_rotation_deg,
        c.max_translation,
        c.seed,
        env!("CARGO_PKG_VERSION")
    );
    for i in &images {
        md.push_str(&format!("![{i}]({i})\n\n"));
    }
    write(out, "report.md", md.as_bytes())?;
    println!("{tables}");
    println!(
        "wrote {} (report.md, CSV, JSON, {} plots)",
        out.display(),
        images.len()
    );
    Ok(())
}

/// Success-rate charts, one per group and protocol; the title states the thresholds.
fn success_charts(
    cells: &[CellSummary],
    (max_rotation_deg, max_translation): (f64, f64),
    x_label: &str,
    x: impl Fn(&CellSummary) -> f64 + Copy,
) -> Vec<(String, Chart)> {
    let title =
        format!("Success (rotation < {max_rotation_deg}°, translation < {max_translation})");
    charts_by_group(cells, &title, x_label, "success rate (%)", x, |c| {
        100.0 * c.success_rate
    })
    .into_iter()
    .map(|(s, mut ch)| {
        ch.y_range = Some((0.0, 100.0));
        (format!("success-{s}"), ch)
    })
    .collect()
}

/// An angle or noise grid's trials, their summary per cell and its success charts.
type Grid = (Vec<Trial>, Vec<CellSummary>, Vec<(String, Chart)>);

/// Runs an angle or noise grid with a progress bar over its `total` trials.
fn run_grid(
    (what, total): (&str, usize),
    (groups, methods, cfg): (&[Group], &[Method], &AngleConfig),
    c: &Common,
    x_label: &str,
    x: impl Fn(&CellSummary) -> f64 + Copy,
) -> anyhow::Result<Grid> {
    let p = progress::bar(total, what);
    let trials = pnlk_lab::eval::angle::run(groups, methods, cfg, || p.inc(1))?;
    p.finish_and_clear();
    let cells = summarise(&trials, c.thresholds());
    let charts = success_charts(&cells, c.thresholds(), x_label, x);
    Ok((trials, cells, charts))
}

/// A table cell: the success rate and the median rotation error.
fn success_cell(x: &CellSummary) -> String {
    format!(
        "{:.0}% ({:.2}°)",
        100.0 * x.success_rate,
        x.median_rotation_deg
    )
}

fn angle(a: AngleArgs) -> anyhow::Result<()> {
    let c = &a.common;
    if a.step.is_nan() || a.step <= 0.0 || !(0.0..=180.0).contains(&a.max_angle) || a.trials == 0 {
        anyhow::bail!("--step must be > 0, --max-angle in [0, 180] and --trials ≥ 1");
    }
    prepare_out(&c.out)?;
    let model = a.model.load()?;
    let net = FusedPointNet::new(&model.weights).map_err(anyhow::Error::msg)?;
    let methods =
        parse_methods(&a.methods, &net, &a.model.name(), c.lk()).map_err(anyhow::Error::msg)?;
    let groups = groups(&a.data, c.seed)?;
    let cfg = AngleConfig {
        angles: (0..)
            .map(|i| i as f64 * a.step)
            .take_while(|v| *v <= a.max_angle + 1e-9)
            .collect(),
        protocols: protocols(&a.protocols)?,
        trials: a.trials,
        points: a.data.points,
        budget: c.budget(),
        seed: c.seed,
        ..AngleConfig::default()
    };
    let total = groups.len() * cfg.angles.len() * cfg.trials * cfg.protocols.len();
    let (trials, cells, charts) = run_grid(
        ("angle", total),
        (&groups, &methods, &cfg),
        c,
        "initial rotation angle (degrees)",
        |c| c.angle_deg,
    )?;
    let mut tables = String::new();
    for (g, pr) in distinct(cells.iter().map(|x| (x.group.clone(), x.protocol))) {
        let sub: Vec<CellSummary> = cells
            .iter()
            .filter(|x| x.group == g && x.protocol == pr)
            .cloned()
            .collect();
        tables.push_str(&format!(
            "## {g}, {} protocol: success rate (median rotation error)\n\n{}\n",
            pr.name(),
            markdown_table(
                &sub,
                "angle",
                |x| format!("{:.0}°", x.angle_deg),
                success_cell
            )
        ));
    }
    let text = format!(
        "Each trial: a template of {} points drawn from a shape in the unit box and a source rotated by the angle about a \
uniform random axis and translated by U[0, 0.3]³; protocols: `resample` (the source is an independent sample of \
the surface) and `exact` (the source is the template's own points, as in the references). {} trials per cell; PointNetLK {} \
updates ({}), ICP at most {} iterations from the centroid alignment. Model: {}.",
        a.data.points,
        a.trials,
        c.lk_iterations,
        c.lk.describe(),
        c.icp_iterations,
        a.model.name()
    );
    finish(c, "angle", &text, &trials, &cells, charts, &tables)
}

fn noise(a: NoiseArgs) -> anyhow::Result<()> {
    let c = &a.common;
    prepare_out(&c.out)?;
    let paths: Vec<Option<PathBuf>> = if a.models.is_empty() {
        vec![None]
    } else {
        a.models.iter().cloned().map(Some).collect()
    };
    let mut nets = Vec::new();
    for p in &paths {
        let args = ModelArgs {
            model: p.clone(),
            pooling: Default::default(),
        };
        let m = args.load()?;
        let pooling = m.weights.config.pooling;
        nets.push((
            format!("{} ({:?} pool)", args.name(), pooling).to_lowercase(),
            FusedPointNet::new(&m.weights).map_err(anyhow::Error::msg)?,
        ));
    }
    let mut methods: Vec<Method> = nets
        .iter()
        .map(|(n, net)| Method {
            name: format!("PointNetLK {n}"),
            kind: Kind::Lk(net as &dyn FeatureExtractor, c.lk()),
        })
        .collect();
    methods.push(Method {
        name: "ICP point-to-point".into(),
        kind: Kind::Icp(IcpMethod::PointToPoint),
    });
    let groups = groups(&a.data, c.seed)?;
    let cfg = AngleConfig {
        angles: vec![a.max_angle],
        uniform_angles: true,
        noise: a.noise.clone(),
        protocols: vec![Protocol::Resample],
        trials: a.trials,
        points: a.data.points,
        budget: c.budget(),
        seed: c.seed,
        ..AngleConfig::default()
    };
    let total = groups.len() * cfg.noise.len() * cfg.trials;
    let (trials, cells, charts) = run_grid(
        ("noise", total),
        (&groups, &methods, &cfg),
        c,
        "noise standard deviation (unit box)",
        |c| c.noise,
    )?;
    let mut tables = String::new();
    for g in distinct(cells.iter().map(|x| x.group.clone())) {
        let sub: Vec<CellSummary> = cells.iter().filter(|x| x.group == g).cloned().collect();
        tables.push_str(&format!(
            "## {g}: success rate (median rotation error)\n\n{}\n",
            markdown_table(&sub, "noise", |x| format!("{}", x.noise), success_cell)
        ));
    }
    let text = format!(
        "Each trial: a template of {} points, a source resampled independently, rotated by an angle uniform in [0°, {}°] \
about a random axis, translated by U[0, 0.3]³, with Gaussian noise of the given standard deviation on every source point.",
        a.data.points, a.max_angle
    );
    finish(c, "noise", &text, &trials, &cells, charts, &tables)
}

fn time(a: TimeArgs) -> anyhow::Result<()> {
    let c = &a.common;
    prepare_out(&c.out)?;
    let model = a.model.load()?;
    let net = FusedPointNet::new(&model.weights).map_err(anyhow::Error::msg)?;
    let cfg = pnlk_lab::eval::time::TimeConfig {
        sizes: a.sizes.clone(),
        max_brute_force: a.max_brute_force,
        repeats: a.repeats,
    };
    let total = cfg.sizes.len() * 2
        + cfg
            .sizes
            .iter()
            .filter(|&&n| n <= cfg.max_brute_force)
            .count();
    let p = progress::bar(total, "timings");
    let curves = pnlk_lab::eval::time::run(&net, &cfg, |_, _, _| p.inc(1))?;
    p.finish_and_clear();
    let mut csv = String::from("method,points,milliseconds\n");
    for cv in &curves {
        for (n, ms) in &cv.points {
            csv.push_str(&format!("\"{}\",{n},{ms:.4}\n", cv.method));
        }
    }
    write(&c.out, "times.csv", csv.as_bytes())?;
    write(
        &c.out,
        "times.json",
        serde_json::to_string_pretty(&curves)?.as_bytes(),
    )?;
    let chart = Chart {
        title: "Registration time (10 iterations)".into(),
        x_label: "points per cloud".into(),
        y_label: "time (ms)".into(),
        series: curves
            .iter()
            .map(|cv| Series {
                name: format!(
                    "{} (slope {})",
                    cv.method,
                    cv.slope.map_or("–".into(), |s| format!("{s:.2}"))
                ),
                points: cv.points.iter().map(|&(n, ms)| (n as f64, ms)).collect(),
                dashed: cv.method.contains("ICP"),
            })
            .collect(),
        log_x: true,
        log_y: true,
        ..Default::default()
    };
    let img = write_chart(&c.out, "time", &chart)?;
    let mut table = String::from(
        "| method | slope (log-log, upper half of sizes) | time at each size (ms) |\n|---|---|---|\n",
    );
    for cv in &curves {
        table.push_str(&format!(
            "| {} | {} | {} |\n",
            cv.method,
            cv.slope.map_or("–".into(), |s| format!("{s:.2}")),
            cv.points
                .iter()
                .map(|(n, ms)| format!("{n}: {ms:.1}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let md = format!(
        "# pnlk eval time\n\nOne pair per size (an asymmetric shape and a copy moved by 30°); PointNetLK: the Jacobian plus 10 plain updates \
(the reference's loop), no early stop; ICP point-to-point: 10 iterations, no early stop, kd-tree or brute-force correspondences. Medians of {} runs \
(one above 200 000 points), {} threads. pnlk {}.\n\n{table}\n![{img}]({img})\n",
        a.repeats,
        rayon::current_num_threads(),
        env!("CARGO_PKG_VERSION")
    );
    write(&c.out, "report.md", md.as_bytes())?;
    println!("{table}");
    println!("wrote {}", c.out.display());
    Ok(())
}

fn cost(a: CostArgs) -> anyhow::Result<()> {
    let c = &a.common;
    prepare_out(&c.out)?;
    let model = a.model.load()?;
    let net = FusedPointNet::new(&model.weights).map_err(anyhow::Error::msg)?;
    let load = |p: &Option<PathBuf>, instance: u64| -> anyhow::Result<pnlk_geom::PointCloud> {
        let mut cloud = match p {
            Some(p) => {
                let l = pnlk_io::load(p)?;
                match l.mesh() {
                    Some(m) => m
                        .sample_surface(a.points, &mut pnlk_geom::rng(c.seed))?
                        .without_normals(),
                    None => l.cloud.resample(a.points, &mut pnlk_geom::rng(c.seed))?,
                }
            }
            None => pnlk_data::procedural::Family::Chair
                .make(&mut pnlk_geom::rng(c.seed.wrapping_add(instance)))
                .sample_surface(
                    a.points,
                    &mut pnlk_geom::rng(c.seed.wrapping_add(10 + instance)),
                )?
                .without_normals(),
        };
        cloud.normalize_unit_box()?;
        Ok(cloud)
    };
    let (ra, fb) = (load(&a.rotated, 1)?, load(&a.fixed, 2)?);
    let pts = pnlk_lab::eval::cost::run(&net, &ra, &fb, a.steps)?;
    let mut csv = String::from("angle_deg,feature_residual,icp_cost\n");
    for p in &pts {
        csv.push_str(&format!(
            "{},{:.6},{:.8}\n",
            p.angle_deg, p.feature_residual, p.icp_cost
        ));
    }
    write(&c.out, "cost.csv", csv.as_bytes())?;
    write(
        &c.out,
        "cost.json",
        serde_json::to_string_pretty(&pts)?.as_bytes(),
    )?;
    let norm = |v: Vec<f64>| -> Vec<f64> {
        let m = v.iter().cloned().fold(f64::MIN, f64::max).max(1e-300);
        v.into_iter().map(|x| x / m).collect()
    };
    let fr = norm(pts.iter().map(|p| p.feature_residual).collect());
    let ic = norm(pts.iter().map(|p| p.icp_cost).collect());
    let chart = Chart {
        title: "Cost against a rotation about z (different shapes, same family)".into(),
        x_label: "rotation about z (degrees)".into(),
        y_label: "cost / its maximum".into(),
        series: vec![
            Series {
                name: "PointNetLK feature residual".into(),
                points: pts
                    .iter()
                    .zip(&fr)
                    .map(|(p, v)| (p.angle_deg, *v))
                    .collect(),
                dashed: false,
            },
            Series {
                name: "ICP cost (mean squared NN distance)".into(),
                points: pts
                    .iter()
                    .zip(&ic)
                    .map(|(p, v)| (p.angle_deg, *v))
                    .collect(),
                dashed: true,
            },
        ],
        v_line: Some((0.0, "ground truth 0°".into())),
        y_range: Some((0.0, 1.05)),
        ..Default::default()
    };
    let img = write_chart(&c.out, "cost", &chart)?;
    let argmin = |v: &[f64]| {
        pts[v
            .iter()
            .enumerate()
            .fold(0, |b, (i, x)| if *x < v[b] { i } else { b })]
        .angle_deg
    };
    let text = format!(
        "minimum of the feature residual at {:.0}°, of the ICP cost at {:.0}° (ground truth 0°)",
        argmin(&fr),
        argmin(&ic)
    );
    let md = format!(
        "# pnlk eval cost\n\nShapes: {} rotated about z through 360° in {} steps against {}, both centred, {} points each. \
Model: {}. Seed {}. pnlk {}.\n\n{text}.\n\n![{img}]({img})\n",
        a.rotated
            .as_ref()
            .map_or("a procedural chair".into(), |p| p.display().to_string()),
        a.steps,
        a.fixed
            .as_ref()
            .map_or("another procedural chair".into(), |p| p
                .display()
                .to_string()),
        a.points,
        a.model.name(),
        c.seed,
        env!("CARGO_PKG_VERSION")
    );
    write(&c.out, "report.md", md.as_bytes())?;
    println!("{text}\nwrote {}", c.out.display());
    Ok(())
}

fn scans(a: ScansArgs) -> anyhow::Result<()> {
    let c = &a.common;
    prepare_out(&c.out)?;
    let conf = match &a.conf {
        Some(p) => p.clone(),
        None => PathBuf::from("../shared/data/stanford_bunny/data/bun.conf"),
    };
    if !conf.is_file() {
        let why = if a.conf.is_none() {
            "the default, the bunny in ../shared/data, is absent here"
        } else {
            "no such file"
        };
        anyhow::bail!(
            "{}: {why}; pass --conf FILE, a Stanford .conf with its scans beside it",
            conf.display()
        );
    }
    let model = a.model.load()?;
    let net = FusedPointNet::new(&model.weights).map_err(anyhow::Error::msg)?;
    let methods =
        parse_methods(&a.methods, &net, &a.model.name(), c.lk()).map_err(anyhow::Error::msg)?;
    let scans = pnlk_lab::eval::scans::read_conf_scans(&conf)?;
    let cfg = pnlk_lab::eval::scans::ScansConfig {
        errors_deg: a.errors.clone(),
        trials: a.trials,
        points: a.points,
        // The scans start from the ground truth plus the error: ICP from there, not from
        // the centroids of two partial views.
        budget: Budget {
            icp_from_centroids: false,
            icp_trim: a.trim,
            ..c.budget()
        },
        seed: c.seed,
        ..Default::default()
    };
    let pairs = pnlk_lab::eval::scans::overlapping_pairs(&scans, &cfg);
    let p = progress::bar(pairs.len() * cfg.errors_deg.len() * cfg.trials, "pairs");
    let trials = pnlk_lab::eval::scans::run(&scans, &methods, &cfg, || p.inc(1))?;
    p.finish_and_clear();
    // Per pair and error, and over all pairs per error.
    let mut all: Vec<Trial> = trials.clone();
    for t in &mut all {
        t.group = "all pairs".into();
    }
    let cells = summarise(&trials, c.thresholds());
    let total = summarise(&all, c.thresholds());
    let charts = success_charts(
        &total,
        c.thresholds(),
        "initial rotation error (degrees)",
        |c| c.angle_deg,
    );
    let mut tables = format!(
        "## All {} overlapping pairs: success rate (median rotation error)\n\n{}\n",
        pairs.len(),
        markdown_table(
            &total,
            "initial error",
            |x| format!("{:.0}°", x.angle_deg),
            success_cell
        )
    );
    tables.push_str(&format!(
        "## Per pair: success rate (median rotation error)\n\n{}\n",
        markdown_table(
            &cells,
            "pair, initial error",
            |x| format!("{}, {:.0}°", x.group, x.angle_deg),
            success_cell
        )
    ));
    let text = format!(
        "Scans: {} ({} scans, {} overlapping ordered pairs: ≥ {:.0}% of the source within {:.1}% of the template's size once aligned). \
Each trial resamples both scans to {} points, brings the source into the template's frame by the ground truth, and turns it by the \
initial error about its centroid (a random axis). Translation errors are in units of the template's largest extent. ICP starts from there (not from the centroids) and \
trims the worst {:.0}% of its correspondences each step.",
        conf.display(),
        scans.len(),
        pairs.len(),
        100.0 * cfg.min_overlap,
        100.0 * cfg.overlap_distance,
        cfg.points,
        100.0 * a.trim
    );
    let mut cells_all = total.clone();
    cells_all.extend(cells);
    finish(c, "scans", &text, &trials, &cells_all, charts, &tables)
}
