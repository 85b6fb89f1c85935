//! `pnlk register`.

use super::model_args::ModelArgs;
use super::{LoadArgs, print_json};
use pnlk::lk::{JacobianKind, LkConfig};
use pnlk::model::FusedPointNet;
use pnlk::register::{RegisterOptions, register};
use pnlk_io::transform::to_json_rows;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(
    after_help = "Prints the 4×4 transform that maps SOURCE onto TEMPLATE. Both clouds are divided by one \
scale (the template's largest bounding-box extent) and subsampled to --points for the features; the result is in \
the files' own units and applies to the full clouds. With --json: {\"transform\", \"iterations\", \"converged\", \
\"residual\", \"elapsed_ms\", ...}, which `--init` of other commands reads back."
)]
pub struct Args {
    /// The cloud to move.
    source: PathBuf,
    /// The cloud to align it to.
    template: PathBuf,
    #[command(flatten)]
    model: ModelArgs,
    /// The most LK updates.
    #[arg(long, default_value_t = 20)]
    max_iter: usize,
    /// Stop when the update's norm |Δξ| falls below this.
    #[arg(long, default_value_t = 1e-7)]
    xtol: f64,
    /// The finite-difference step of the Jacobian (twist units).
    #[arg(long, default_value_t = 0.01)]
    delta: f64,
    /// The Jacobian: finite differences (the original) or analytic (Revisited; max pooling).
    #[arg(long, default_value = "fd", value_name = "fd|analytic")]
    jacobian: JacobianKind,
    /// Points per cloud for the features (0: all).
    #[arg(long, default_value_t = 1000, value_name = "N")]
    points: usize,
    /// The seed of the subsampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the source, moved onto the template, here (.ply, .xyz or .csv).
    #[arg(long, value_name = "ALIGNED")]
    out: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
    /// Include the transform after every update (JSON: "trajectory").
    #[arg(long)]
    trajectory: bool,
    #[command(flatten)]
    load: LoadArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let source = a.load.load(&a.source)?.cloud;
    let template = a.load.load(&a.template)?.cloud;
    let model = a.model.load()?;
    let net = FusedPointNet::new(&model.weights).map_err(anyhow::Error::msg)?;
    let opts = RegisterOptions {
        lk: LkConfig {
            max_iterations: a.max_iter,
            xtol: a.xtol,
            delta: a.delta,
            jacobian: a.jacobian,
            record_trajectory: a.trajectory,
        },
        points: a.points,
        seed: a.seed,
    };
    let r = register(&net, &source, &template, &opts).map_err(|e| {
        anyhow::anyhow!(
            "cannot register {} onto {}: {e}",
            a.source.display(),
            a.template.display()
        )
    })?;
    if let Some(out) = &a.out {
        pnlk_io::save(out, &source.transformed(&r.transform))?;
    }
    let elapsed_ms = r.elapsed.as_secs_f64() * 1e3;
    if a.json {
        let mut v = json!({
            "transform": to_json_rows(&r.transform),
            "iterations": r.lk.iterations,
            "converged": r.lk.converged,
            "status": r.lk.status.name(),
            "residual": r.lk.residual,
            "elapsed_ms": elapsed_ms,
            "scale": r.scale,
            "points": a.points,
            "model": model.layout.name(),
            "pooling": model.weights.config.pooling,
        });
        if a.trajectory {
            v["trajectory"] = r.lk.trajectory.iter().map(to_json_rows).collect();
        }
        print_json(&v);
    } else {
        println!("transform (source → template):");
        for row in r.transform.to_rows() {
            println!(
                "  {:>12.6} {:>12.6} {:>12.6} {:>12.6}",
                row[0], row[1], row[2], row[3]
            );
        }
        println!("rotation:   {:.3}°", r.transform.angle_deg());
        println!("translation: {:.6}", r.transform.translation.norm());
        println!("iterations: {} ({})", r.lk.iterations, r.lk.status.name());
        println!("residual:   {:.6}", r.lk.residual);
        println!("time:       {elapsed_ms:.1} ms");
    }
    Ok(())
}
