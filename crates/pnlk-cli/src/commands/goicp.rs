//! `pnlk goicp`.

use super::{IcpJson, LoadArgs, print_json};
use pnlk::goicp::{GoIcpConfig, goicp};
use pnlk_geom::Se3;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(
    after_help = "Prints the 4×4 transform that maps SOURCE onto TEMPLATE, found by Go-ICP (Yang et al., TPAMI \
2016): branch and bound over every rotation and translation (half the template's extent each way), with ICP \
inside, so that no start is needed. Seconds to minutes, where ICP takes milliseconds. With --json: the keys of \
`pnlk icp --json` (\"iterations\" counts the rotation cubes expanded), plus \"icp_runs\"."
)]
pub struct Args {
    /// The cloud to move.
    source: PathBuf,
    /// The cloud to align it to.
    template: PathBuf,
    /// The share of source points left out as outliers (0–0.9): set it near the share of
    /// SOURCE that TEMPLATE does not cover.
    #[arg(long, default_value_t = GoIcpConfig::default().trim, value_name = "F")]
    trim: f64,
    /// Stop once the best mean squared distance is within this of the lower bound (units of
    /// the template's largest extent, squared). Larger: faster, less sure.
    #[arg(long, default_value_t = GoIcpConfig::default().mse_threshold)]
    mse_threshold: f64,
    /// Source points used (a seeded subsample; the template is used whole).
    #[arg(long, default_value_t = GoIcpConfig::default().points, value_name = "N")]
    points: usize,
    /// Cells per axis of the distance transform over the template (8–512).
    #[arg(long, default_value_t = GoIcpConfig::default().grid)]
    grid: usize,
    /// Rotation cubes to expand at most ("converged": false when they run out).
    #[arg(long, default_value_t = GoIcpConfig::default().max_nodes)]
    max_nodes: usize,
    /// The seed of the subsample.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the source, moved onto the template, here.
    #[arg(long, value_name = "ALIGNED")]
    out: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    load: LoadArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let source = a.load.load(&a.source)?.cloud;
    let template = a.load.load(&a.template)?.cloud;
    let cfg = GoIcpConfig {
        trim: a.trim,
        mse_threshold: a.mse_threshold,
        points: a.points,
        grid: a.grid,
        max_nodes: a.max_nodes,
        seed: a.seed,
    };
    let r = goicp(&source, &template, &cfg).map_err(|e| {
        anyhow::anyhow!(
            "cannot register {} onto {}: {e}",
            a.source.display(),
            a.template.display()
        )
    })?;
    // The same score as every other command's (Go-ICP is global: there is no start to keep).
    let checked =
        pnlk::fit::FitScorer::new(&source, &template, 0)?.check(&r.transform, None::<&Se3>);
    if let Some(out) = &a.out {
        pnlk_io::save(out, &source.transformed(&r.transform))?;
    }
    let elapsed_ms = r.elapsed.as_secs_f64() * 1e3;
    let status = if r.converged {
        "converged"
    } else {
        "max-nodes"
    };
    if a.json {
        let mut v = IcpJson {
            transform: &r.transform,
            iterations: r.rotation_nodes,
            converged: r.converged,
            status,
            rmse: r.rmse,
            fitness: 1.0 - cfg.trim,
            elapsed_ms,
            fit: &checked.fit,
            method: "go-icp",
        }
        .value();
        v["icp_runs"] = json!(r.icp_runs);
        print_json(&v);
    } else {
        super::print_transform("source → template", &r.transform);
        println!("rotation:    {:.3}°", r.transform.angle_deg());
        println!(
            "Go-ICP:      {} rotation cubes, {} ICP runs ({status}), rmse {:.6}, {elapsed_ms:.0} ms",
            r.rotation_nodes, r.icp_runs, r.rmse
        );
        println!("confidence:  {:.3}", checked.fit.confidence);
    }
    Ok(())
}
