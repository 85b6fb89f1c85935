//! One module per subcommand.

pub mod bench;
pub mod convert;
pub mod demo;
pub mod eval;
pub mod goicp;
pub mod icp;
pub mod info;
pub mod model_args;
pub mod perturb;
pub mod register;
pub mod render;
pub mod sample;
pub mod train;

use pnlk::lk::{Directions, FeatureWeights, JacobianKind, LkConfig, StepRule};
use pnlk_io::{LoadOptions, Loaded};
use std::path::Path;

/// Loading flags shared by the commands that read clouds.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct LoadArgs {
    /// Drop points with NaN or infinite coordinates instead of failing (organised scans mark
    /// missing returns that way).
    #[arg(long)]
    pub skip_invalid: bool,
}

impl LoadArgs {
    /// Loads a file with these flags.
    pub fn load(&self, path: &Path) -> anyhow::Result<Loaded> {
        Ok(pnlk_io::load_with(
            path,
            &LoadOptions {
                skip_invalid: self.skip_invalid,
            },
        )?)
    }
}

/// The flags where pnlk's LK loop departs from the references', shared by `register`, `demo`
/// and `eval`.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct LoopArgs {
    /// The Jacobian: `analytic` (PointNetLK Revisited: each max-pooled channel differentiated
    /// at its arg-max point, about a third of the cost), `fd` (finite differences, the
    /// original), or `auto`: analytic where the model has max pooling, else fd.
    #[arg(long, default_value = "auto", value_parser = spelled::<JacobianKind>())]
    pub jacobian: JacobianKind,
    /// PointNetLK's step length: `search` tries 1, 2 and 4 times the Gauss–Newton step and
    /// keeps the smallest feature residual (three forwards per update), and once the updates
    /// are small takes the step only if it lowers the residual (the loop stops, `settled`, when
    /// it does not); `plain` takes it as it is (the references).
    #[arg(long, default_value = "search", value_parser = spelled::<StepRule>())]
    pub lk_steps: StepRule,
    /// PointNetLK's channel weights, once the updates are small: `noise` weighs each feature
    /// channel by the inverse of its variance over random halves of the template; `robust`
    /// also scales each channel's weight, per pair, by Cauchy's weight of its residual, so a
    /// channel whose value jumped in this pair's sampling weighs little; `equal` weighs all
    /// alike (the references).
    #[arg(long, default_value = "robust", value_parser = spelled::<FeatureWeights>())]
    pub lk_weights: FeatureWeights,
    /// PointNetLK's directions: `both` also registers the template onto the source, from the
    /// start, and takes the midpoint of the two estimates where they agree within 5°,
    /// otherwise the one with the smaller feature residual (twice the cost); `auto` does the
    /// same but starts the second way from the first's result where that lays 98% of the
    /// source on the template (it then settles in a few updates), and where the search
    /// follows runs it from the start only if the search fails too; `one` registers the
    /// source onto the template only (the references).
    #[arg(long, default_value = "auto", value_parser = spelled::<Directions>())]
    pub lk_directions: Directions,
    /// PointNetLK's frames: where the result lays the source on the template, the pair is
    /// turned into this many frames in all (its own and up to 5 turned ones), solved again
    /// from the result in each, and the corrections averaged (with `--lk-directions auto` in
    /// place of the second way from the result); the network sees the sampling noise
    /// differently in each frame, so the average lies nearer the truth. The default, 4,
    /// costs about 1.5× one; 1: its own frame only (the references).
    #[arg(long, default_value_t = pnlk::lk::DEFAULT_FRAMES as u64, value_parser = clap::value_parser!(u64).range(1..=pnlk::register::MAX_FRAMES as u64))]
    pub lk_frames: u64,
}

impl LoopArgs {
    /// The loop these flags ask for (the other settings at their defaults).
    pub fn lk(&self) -> LkConfig {
        LkConfig {
            jacobian: self.jacobian,
            steps: self.lk_steps,
            weights: self.lk_weights,
            directions: self.lk_directions,
            frames: self.lk_frames as usize,
            ..LkConfig::default()
        }
    }
}

/// Scan-to-model flags, shared by `register` and `icp`.
#[derive(clap::Args, Debug, Clone)]
pub struct ScanArgs {
    /// SOURCE is a scan (what a sensor saw of an object, in the sensor's frame) and TEMPLATE a
    /// model of the whole object (a mesh is sampled densely): each pass takes the model's
    /// points the sensor sees from where the estimate puts it (--visibility), moves the scan
    /// one step toward them, and takes visibility again. ICP (`icp --scan`, `--refine icp`)
    /// ends with generalized ICP onto the whole model.
    #[arg(long)]
    pub scan: bool,
    /// With --scan: the sensor's position in the scan's frame (a depth camera's: the origin).
    #[arg(
        long,
        value_name = "X,Y,Z",
        value_delimiter = ',',
        default_value = "0,0,0",
        allow_hyphen_values = true
    )]
    pub sensor: Vec<f64>,
    /// With --scan: the most visibility passes.
    #[arg(long, default_value_t = 30)]
    pub passes: usize,
    /// With --scan: which model points the sensor sees: `surface` (the surface facing it,
    /// hidden parts left out: what a real scan holds) or `mean-depth` (the paper's model: the
    /// points nearer than their mean distance, for scans cut that way).
    #[arg(long, default_value = "surface", value_parser = spelled::<pnlk::scan::Visibility>())]
    pub visibility: pnlk::scan::Visibility,
}

impl ScanArgs {
    /// The library settings, `points` per cloud and pass, from `init` when given, with turned
    /// starts per `search`.
    pub fn options(
        &self,
        points: usize,
        seed: u64,
        init: Option<pnlk_geom::Se3>,
        search: pnlk::search::SearchMode,
    ) -> anyhow::Result<pnlk::scan::ScanOptions> {
        let [x, y, z] = self.sensor[..] else {
            anyhow::bail!(
                "--sensor takes three numbers X,Y,Z (got {})",
                self.sensor.len()
            );
        };
        Ok(pnlk::scan::ScanOptions {
            sensor: [x, y, z],
            passes: self.passes,
            points,
            seed,
            init,
            search,
            visibility: self.visibility,
            ..Default::default()
        })
    }

    /// The model: a mesh's surface sampled densely, or the cloud as it is.
    pub fn model(loaded: &Loaded, seed: u64) -> anyhow::Result<pnlk_geom::PointCloud> {
        Ok(pnlk::scan::model_cloud(loaded, seed)?)
    }
}

/// A scan registration's JSON fields (`transform`, `passes`, `converged`, `visible`,
/// `residual`, `elapsed_ms`, `searched`, the fit).
pub fn scan_json(r: &pnlk::scan::ScanRegistration) -> serde_json::Value {
    serde_json::json!({
        "transform": pnlk_io::transform::to_json_rows(&r.transform),
        "passes": r.passes,
        "converged": r.converged,
        "visible": r.visible,
        "residual": r.residual,
        "elapsed_ms": r.elapsed.as_secs_f64() * 1e3,
        "status": r.status(),
        "confidence": r.fit.confidence,
        "inlier_fraction": r.fit.inlier_fraction,
        "trimmed_distance": r.fit.trimmed_distance,
        "searched": r.searched,
    })
}

/// Prints a transform as four rows under `transform (label):`.
pub fn print_transform(label: &str, g: &pnlk_geom::Se3) {
    println!("transform ({label}):");
    for row in g.to_rows() {
        println!(
            "  {:>12.6} {:>12.6} {:>12.6} {:>12.6}",
            row[0], row[1], row[2], row[3]
        );
    }
}

/// Prints a scan registration's transform and figures.
pub fn print_scan(what: &str, r: &pnlk::scan::ScanRegistration) {
    print_transform(&format!("scan → model, {what}"), &r.transform);
    println!(
        "{} visibility passes ({}), {} model points seen, residual {:.6}, confidence {:.3}{}, {:.1} ms",
        r.passes,
        if r.converged {
            "converged"
        } else {
            "not converged"
        },
        r.visible,
        r.residual,
        r.fit.confidence,
        if r.kept_start {
            " (the start scored better and was kept)"
        } else {
            ""
        },
        r.elapsed.as_secs_f64() * 1e3
    );
}

/// The parser of a core setting's spellings (strum's): they are listed in `--help`, and a
/// wrong value's error names them.
pub fn spelled<T>() -> impl clap::builder::TypedValueParser<Value = T>
where
    T: std::str::FromStr + strum::VariantNames + Clone + Send + Sync + 'static,
    T::Err: std::error::Error + Send + Sync + 'static,
{
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(T::VARIANTS).try_map(|s| s.parse::<T>())
}

/// Prints a JSON value on one line.
/// What `pnlk icp --json` (and `pnlk goicp --json`) prints of a result.
pub struct IcpJson<'a> {
    pub transform: &'a pnlk_geom::Se3,
    pub iterations: usize,
    pub converged: bool,
    pub status: &'a str,
    pub rmse: f64,
    pub fitness: f64,
    pub elapsed_ms: f64,
    pub fit: &'a pnlk::fit::Fit,
    pub method: &'a str,
}

impl IcpJson<'_> {
    /// The JSON object.
    pub fn value(&self) -> serde_json::Value {
        serde_json::json!({
            "transform": pnlk_io::transform::to_json_rows(self.transform),
            "iterations": self.iterations,
            "converged": self.converged,
            "status": self.status,
            "residual": self.rmse,
            "elapsed_ms": self.elapsed_ms,
            "confidence": self.fit.confidence,
            "inlier_fraction": self.fit.inlier_fraction,
            "trimmed_distance": self.fit.trimmed_distance,
            "rmse": self.rmse,
            "fitness": self.fitness,
            "method": self.method,
        })
    }
}

pub fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string(v).unwrap_or_default());
}
