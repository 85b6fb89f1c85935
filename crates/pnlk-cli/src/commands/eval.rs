//! `pnlk eval`: the paper's experiments, each writing CSV, JSON, plots and a report.
//! Parses the flags, calls the experiment's report in pnlk-lab, writes it and prints its
//! results.

use super::model_args::ModelArgs;
use super::{LoopArgs, spelled};
use crate::progress;
use pnlk::model::FusedPointNet;
use pnlk_lab::eval::angle::{AngleConfig, DataSpec};
use pnlk_lab::eval::methods::{Budget, MethodSpec, methods};
use pnlk_lab::eval::output::EvalReport;
use pnlk_lab::eval::{Protocol, RunInfo, angle, cost, scans, time};
use std::path::PathBuf;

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
    /// Real scans with ground-truth poses onto a whole model (`register --scan`): each scan
    /// from its scanner frame and from the truth turned by an initial error.
    ScanToModel(ScanToModelArgs),
    /// Partial views (the paper's Section 4.3): the part of a shape a sensor sees, moved by the
    /// initial angle, onto the whole shape; ICP and PointNetLK as two clouds and scan-to-model
    /// with visibility passes, for one or more models.
    Partial(PartialArgs),
    /// Two partial views of one shape from two sensor positions (overlap 40–90%), the second
    /// turned by the initial error: scan-to-scan registration on any mesh.
    Views(ViewsArgs),
}

#[derive(clap::Args)]
pub struct ViewsArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    model: ModelArgs,
    /// Methods, comma-separated.
    #[arg(long, default_value = "lk,lk+overlap,gicp,icp-pl", value_delimiter = ',', value_parser = spelled::<MethodSpec>())]
    methods: Vec<MethodSpec>,
    /// Initial rotation errors, degrees.
    #[arg(long, value_delimiter = ',', default_value = "0,15,30,45")]
    errors: Vec<f64>,
    /// Trials per group and error.
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// ICP's trimming (the fraction of the worst correspondences dropped each step).
    #[arg(long, default_value_t = 0.3)]
    trim: f64,
}

#[derive(clap::Args)]
pub struct PartialArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    models: ModelList,
    /// Initial angles, degrees.
    #[arg(long, value_delimiter = ',', default_value = "0,30,60,90")]
    angles: Vec<f64>,
    /// Trials per group and angle.
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// Visibility passes of the scan-to-model methods.
    #[arg(long, default_value_t = 30)]
    passes: usize,
    /// Also write every pair to OUT/pairs/ (scan and model as PLY, pairs.csv with the sensor
    /// and the true transform), for other tools to register the same pairs
    /// (scripts/compare_partial.py runs Open3D and small_gicp on them).
    #[arg(long)]
    save_pairs: bool,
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
    /// What the report states: the thresholds, the model named `model`, the loop.
    fn info(&self, model: String) -> RunInfo {
        RunInfo {
            thresholds: (self.max_rotation_deg, self.max_translation),
            model,
            lk: self.lk.lk(),
        }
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
    data: Vec<DataSpec>,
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
    /// Methods, comma-separated.
    #[arg(long, default_value = "lk,icp,icp-pl,lk+icp", value_delimiter = ',', value_parser = spelled::<MethodSpec>())]
    methods: Vec<MethodSpec>,
    /// Trials per group, angle and protocol.
    #[arg(long, default_value_t = 20)]
    trials: usize,
    /// The largest initial angle, degrees (up to 180).
    #[arg(long, default_value_t = 90.0)]
    max_angle: f64,
    /// The angle step, degrees.
    #[arg(long, default_value_t = 10.0)]
    step: f64,
    /// Protocols, comma-separated.
    #[arg(long, default_value = "resample,exact", value_delimiter = ',', value_parser = spelled::<Protocol>())]
    protocols: Vec<Protocol>,
}

#[derive(clap::Args)]
pub struct NoiseArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    models: ModelList,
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
    /// Methods, comma-separated.
    #[arg(long, default_value = "lk,icp,lk+icp", value_delimiter = ',', value_parser = spelled::<MethodSpec>())]
    methods: Vec<MethodSpec>,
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

#[derive(clap::Args)]
pub struct ScanToModelArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    models: ModelList,
    /// A Stanford `.conf` poses file; its scans are read from beside it (default: the bunny
    /// in ../shared/data).
    #[arg(long, value_name = "FILE")]
    conf: Option<PathBuf>,
    /// The whole model, in the poses file's common frame: a mesh (its surface sampled at
    /// 10 000 points) or a cloud (default with the bunny: its reconstruction
    /// bun_zipper_res2.ply).
    #[arg(long, value_name = "FILE")]
    onto: Option<PathBuf>,
    /// Where the sensor was in each scan's frame (default with the bunny: 0,0,1, the
    /// Cyberware scanner looking along z; its distance is a guess).
    #[arg(
        long,
        value_name = "X,Y,Z",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    sensor: Option<Vec<f64>>,
    /// Which model points the sensor sees: `surface` (real scans) or `mean-depth` (the
    /// paper's cut).
    #[arg(long, default_value = "surface", value_parser = spelled::<pnlk::scan::Visibility>())]
    visibility: pnlk::scan::Visibility,
    /// Initial rotation errors from the truth, degrees (besides the starts from the scanner
    /// frames).
    #[arg(long, value_delimiter = ',', default_value = "0,30,60,90")]
    errors: Vec<f64>,
    /// Trials per scan and error.
    #[arg(long, default_value_t = 1)]
    trials: usize,
    /// The most visibility passes.
    #[arg(long, default_value_t = 30)]
    passes: usize,
    /// Points of the scan and of the model's visible part per pass.
    #[arg(long, default_value_t = 1000)]
    points: usize,
}

pub fn run(e: Experiment) -> anyhow::Result<()> {
    let out = match &e {
        Experiment::Angle(a) => &a.common.out,
        Experiment::Noise(a) => &a.common.out,
        Experiment::Time(a) => &a.common.out,
        Experiment::Cost(a) => &a.common.out,
        Experiment::Scans(a) => &a.common.out,
        Experiment::ScanToModel(a) => &a.common.out,
        Experiment::Partial(a) => &a.common.out,
        Experiment::Views(a) => &a.common.out,
    }
    .clone();
    // The folder first, so a long run does not end on a folder it cannot write.
    std::fs::create_dir_all(&out)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", out.display()))?;
    let report = match e {
        Experiment::Angle(a) => angle(a)?,
        Experiment::Noise(a) => noise(a)?,
        Experiment::Time(a) => time(a)?,
        Experiment::Cost(a) => cost(a)?,
        Experiment::Scans(a) => scans(a)?,
        Experiment::ScanToModel(a) => scan_to_model(a)?,
        Experiment::Partial(a) => partial(a)?,
        Experiment::Views(a) => views(a)?,
    };
    let written = report.write(&out)?;
    println!("{}", report.results);
    println!("wrote {} ({} files)", out.display(), written.len());
    Ok(())
}

fn angle(a: AngleArgs) -> anyhow::Result<EvalReport> {
    let c = &a.common;
    if a.step.is_nan() || a.step <= 0.0 || !(0.0..=180.0).contains(&a.max_angle) || a.trials == 0 {
        anyhow::bail!("--step must be > 0, --max-angle in [0, 180] and --trials ≥ 1");
    }
    let model = a.model.load()?;
    let net = a.model.net(&model.weights)?;
    let methods = methods(&a.methods, &net, &a.model.name(), c.lk.lk());
    let groups = angle::groups(&a.data.data, a.data.shapes, c.seed)?;
    let cfg = AngleConfig {
        angles: (0..)
            .map(|i| i as f64 * a.step)
            .take_while(|v| *v <= a.max_angle + 1e-9)
            .collect(),
        protocols: a.protocols.clone(),
        trials: a.trials,
        points: a.data.points,
        budget: c.budget(),
        seed: c.seed,
        ..AngleConfig::default()
    };
    let (bar, tick) = progress::counter("angle");
    let report = angle::report(
        &groups,
        &methods,
        (&cfg, angle::Axis::Angle),
        &c.info(precise(a.model.name(), &net)),
        tick,
    )?;
    bar.finish_and_clear();
    Ok(report)
}

/// A model's name with the arithmetic its network runs in, for the report: "built-in (bf16)".
fn precise(name: String, net: &FusedPointNet) -> String {
    format!("{name} ({})", net.precision().name())
}

/// Several models, each a set of rows.
#[derive(clap::Args)]
pub struct ModelList {
    /// Models (pnlk files, reference checkpoints, or `built-in` / `partial`), each a set of
    /// PointNetLK rows; default: the built-in one (`eval partial`: both built-in ones; `eval
    /// scan-to-model`: `partial`).
    #[arg(long = "model", value_name = "PATH")]
    models: Vec<PathBuf>,
    #[command(flatten)]
    precision: super::model_args::PrecisionArg,
}

/// The models named (the built-in one when none is): each one's name, pooling and network.
fn load_models(
    list: &ModelList,
) -> anyhow::Result<Vec<(String, pnlk::model::Pooling, FusedPointNet)>> {
    load_models_or(list, &[pnlk::builtin::DEFAULT_NAME])
}

/// [`load_models`] with `defaults` (built-in names) when none is named.
fn load_models_or(
    list: &ModelList,
    defaults: &[&str],
) -> anyhow::Result<Vec<(String, pnlk::model::Pooling, FusedPointNet)>> {
    let paths: Vec<Option<PathBuf>> = if list.models.is_empty() {
        defaults.iter().map(|d| Some(PathBuf::from(d))).collect()
    } else {
        list.models.iter().cloned().map(Some).collect()
    };
    paths
        .into_iter()
        .map(|p| {
            let args = ModelArgs {
                model: p,
                pooling: Default::default(),
                precision: list.precision,
            };
            let m = args.load()?;
            let pooling = m.weights.config.pooling;
            Ok((args.name(), pooling, args.net(&m.weights)?))
        })
        .collect()
}

fn noise(a: NoiseArgs) -> anyhow::Result<EvalReport> {
    let c = &a.common;
    let nets: Vec<(String, FusedPointNet)> = load_models(&a.models)?
        .into_iter()
        .map(|(name, pooling, net)| (format!("{name} ({pooling} pool)"), net))
        .collect();
    let methods = angle::noise_methods(&nets, c.lk.lk());
    let groups = angle::groups(&a.data.data, a.data.shapes, c.seed)?;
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
    let names: Vec<String> = nets.iter().map(|n| precise(n.0.clone(), &n.1)).collect();
    let info = c.info(names.join(", "));
    let (bar, tick) = progress::counter("noise");
    let report = angle::report(&groups, &methods, (&cfg, angle::Axis::Noise), &info, tick)?;
    bar.finish_and_clear();
    Ok(report)
}

fn time(a: TimeArgs) -> anyhow::Result<EvalReport> {
    let model = a.model.load()?;
    let net = a.model.net(&model.weights)?;
    let cfg = time::TimeConfig {
        sizes: a.sizes.clone(),
        max_brute_force: a.max_brute_force,
        repeats: a.repeats,
    };
    let bar = progress::bar(cfg.measurement_count(), "timings");
    let report = time::report(&net, &cfg, |_, _, _| bar.inc(1))?;
    bar.finish_and_clear();
    Ok(report)
}

fn cost(a: CostArgs) -> anyhow::Result<EvalReport> {
    let c = &a.common;
    let model = a.model.load()?;
    let net = a.model.net(&model.weights)?;
    let rotated = cost::shape(a.rotated.as_deref(), a.points, c.seed, 1)?;
    let fixed = cost::shape(a.fixed.as_deref(), a.points, c.seed, 2)?;
    let name = |p: &Option<PathBuf>, default: &str| {
        p.as_ref()
            .map_or(default.to_string(), |p| p.display().to_string())
    };
    Ok(cost::report(
        &net,
        (&rotated, &fixed),
        (
            &name(&a.rotated, "a procedural chair"),
            &name(&a.fixed, "another procedural chair"),
        ),
        a.steps,
        (&a.model.name(), c.seed),
    )?)
}

fn scans(a: ScansArgs) -> anyhow::Result<EvalReport> {
    let c = &a.common;
    let conf = conf_or_bunny(a.conf.as_ref())?;
    let model = a.model.load()?;
    let net = a.model.net(&model.weights)?;
    let methods = methods(&a.methods, &net, &a.model.name(), c.lk.lk());
    let cfg = scans::ScansConfig {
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
    let (bar, tick) = progress::counter("pairs");
    let report = scans::report(
        &conf,
        &methods,
        &cfg,
        &c.info(precise(a.model.name(), &net)),
        tick,
    )?;
    bar.finish_and_clear();
    Ok(report)
}

/// The Stanford bunny's poses file in ../shared/data, the default of `eval scans` and
/// `eval scan-to-model`.
const BUNNY_CONF: &str = "../shared/data/stanford_bunny/data/bun.conf";

/// The bunny's reconstruction beside [`BUNNY_CONF`], the default model of `eval
/// scan-to-model`.
const BUNNY_MODEL: &str = "../shared/data/stanford_bunny/reconstruction/bun_zipper_res2.ply";

/// The poses file `given`, else [`BUNNY_CONF`]; an error that says which is absent.
fn conf_or_bunny(given: Option<&PathBuf>) -> anyhow::Result<PathBuf> {
    let conf = given.cloned().unwrap_or_else(|| PathBuf::from(BUNNY_CONF));
    if !conf.is_file() {
        let why = if given.is_none() {
            "the default, the bunny in ../shared/data, is absent here"
        } else {
            "no such file"
        };
        anyhow::bail!(
            "{}: {why}; pass --conf FILE, a Stanford .conf with its scans beside it",
            conf.display()
        );
    }
    Ok(conf)
}

fn scan_to_model(a: ScanToModelArgs) -> anyhow::Result<EvalReport> {
    use pnlk_lab::eval::partial::PartialMethod;
    use pnlk_lab::eval::scan_to_model::{ScanToModelConfig, report};
    let c = &a.common;
    let conf = conf_or_bunny(a.conf.as_ref())?;
    let bunny = a.conf.is_none();
    let onto = match (&a.onto, bunny) {
        (Some(p), _) => p.clone(),
        (None, true) => PathBuf::from(BUNNY_MODEL),
        (None, false) => anyhow::bail!(
            "--onto FILE is needed with --conf: the whole model (a mesh or a cloud) in the \
             poses file's common frame"
        ),
    };
    let sensor = match (&a.sensor, bunny) {
        (Some(v), _) => v.clone(),
        (None, true) => vec![0.0, 0.0, 1.0],
        (None, false) => anyhow::bail!(
            "--sensor X,Y,Z is needed with --conf: where the scanner was in each scan's frame \
             (a depth camera's: 0,0,0)"
        ),
    };
    let [x, y, z] = sensor[..] else {
        anyhow::bail!("--sensor takes three numbers X,Y,Z (got {})", sensor.len());
    };
    let loaded = pnlk_io::load(&onto).map_err(|e| anyhow::anyhow!("the model: {e}"))?;
    let model = pnlk::scan::model_cloud(&loaded, c.seed)
        .map_err(|e| anyhow::anyhow!("the model {}: {e}", onto.display()))?;
    let scans = pnlk_lab::eval::scans::read_conf_scans(&conf)?;
    let for_scans = a.models.precision.for_scans()?;
    let nets: Vec<(String, FusedPointNet)> =
        load_models_or(&a.models, &[pnlk::builtin::PARTIAL_NAME])?
            .into_iter()
            .map(|(name, _, net)| (name, net.with_precision(for_scans)))
            .collect();
    let lk = c.lk.lk();
    let mut methods = PartialMethod::scan_icp_rows();
    for (name, net) in &nets {
        methods.extend(PartialMethod::scan_lk_rows(name, net, lk));
    }
    let cfg = ScanToModelConfig {
        errors_deg: a.errors.clone(),
        trials: a.trials,
        sensor: [x, y, z],
        visibility: a.visibility,
        passes: a.passes,
        points: pnlk::scan::points_per_pass(a.points),
        seed: c.seed,
    };
    let names: Vec<String> = nets
        .iter()
        .map(|(n, net)| precise(n.clone(), net))
        .collect();
    let (bar, tick) = progress::counter("scans");
    let report = report(
        (&scans, &conf.display().to_string()),
        (&model, &onto.display().to_string()),
        &methods,
        &cfg,
        &c.info(names.join(", ")),
        tick,
    )?;
    bar.finish_and_clear();
    Ok(report)
}

fn views(a: ViewsArgs) -> anyhow::Result<EvalReport> {
    use pnlk_lab::eval::views::{ViewsConfig, report};
    let c = &a.common;
    let model = a.model.load()?;
    let net = a.model.net(&model.weights)?;
    let methods = methods(&a.methods, &net, &a.model.name(), c.lk.lk());
    let groups = angle::groups(&a.data.data, a.data.shapes, c.seed)?;
    let defaults = ViewsConfig::default();
    let cfg = ViewsConfig {
        errors_deg: a.errors.clone(),
        trials: a.trials,
        points: a.data.points,
        // Two views start from the (turned) truth: ICP from there, not from the centroids.
        budget: Budget {
            icp_from_centroids: false,
            icp_trim: a.trim,
            ..c.budget()
        },
        seed: c.seed,
        ..defaults
    };
    let (bar, tick) = progress::counter("pairs");
    let report = report(
        &groups,
        &methods,
        &cfg,
        &c.info(precise(a.model.name(), &net)),
        tick,
    )?;
    bar.finish_and_clear();
    Ok(report)
}

fn partial(a: PartialArgs) -> anyhow::Result<EvalReport> {
    use pnlk_lab::eval::partial::{PartialConfig, PartialMethod};
    let c = &a.common;
    let defaults = [pnlk::builtin::DEFAULT_NAME, pnlk::builtin::PARTIAL_NAME];
    // The scan-to-model rows in the arithmetic `register --scan` takes (`auto`: f32).
    let for_scans = a.models.precision.for_scans()?;
    let nets: Vec<(String, FusedPointNet, FusedPointNet)> = load_models_or(&a.models, &defaults)?
        .into_iter()
        .map(|(name, _, net)| {
            let scans = net.clone().with_precision(for_scans);
            (name, net, scans)
        })
        .collect();
    let lk = c.lk.lk();
    let mut methods = vec![("ICP point-to-plane".to_string(), PartialMethod::Icp)];
    methods.extend(PartialMethod::scan_icp_rows());
    for (name, net, scans) in &nets {
        methods.push((format!("PointNetLK ({name})"), PartialMethod::Lk(net, lk)));
        methods.extend(PartialMethod::scan_lk_rows(name, scans, lk));
    }
    let groups = angle::groups(&a.data.data, a.data.shapes, c.seed)?;
    let cfg = PartialConfig {
        angles: a.angles.clone(),
        trials: a.trials,
        points: a.data.points,
        passes: a.passes,
        seed: c.seed,
        save_pairs: a.save_pairs,
        ..PartialConfig::default()
    };
    let names: Vec<String> = nets
        .iter()
        .map(|(name, net, scans)| {
            let two_clouds = precise(name.clone(), net);
            if scans.precision() == net.precision() {
                two_clouds
            } else {
                format!("{two_clouds}, scan-to-model {}", scans.precision().name())
            }
        })
        .collect();
    let (bar, tick) = progress::counter("pairs");
    let report =
        pnlk_lab::eval::partial::report(&groups, &methods, &cfg, &c.info(names.join(", ")), tick)?;
    bar.finish_and_clear();
    Ok(report)
}
