//! `pnlk icp`.

use super::{IcpJson, LoadArgs, ScanArgs, print_json, print_scan, scan_json};
use pnlk::icp::{IcpConfig, IcpMethod, icp};
use pnlk_geom::Se3;
use pnlk_io::transform::read_transform;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// ICP settings on the command line (shared with `register --refine icp`).
#[derive(clap::Args, Debug, Clone)]
pub struct IcpArgs {
    /// The error minimised: point-to-point (Besl–McKay), point-to-plane (template normals;
    /// estimated by PCA over 20 neighbours when the file has none) or gicp (generalized ICP:
    /// plane-to-plane over both clouds' local covariances; best on partial scans).
    #[arg(long, default_value = "point-to-point", value_parser = super::spelled::<IcpMethod>())]
    pub method: IcpMethod,
    /// Ignore pairs farther apart than D (the clouds' units); default: use every pair.
    #[arg(long, value_name = "D")]
    pub max_distance: Option<f64>,
    /// Drop this fraction of the worst pairs in every iteration (0–0.9), against outliers.
    #[arg(long, default_value_t = 0.0, value_name = "F")]
    pub trim: f64,
    /// Find neighbours by scanning every point (O(n²), the paper's timing baseline) instead of
    /// a kd-tree.
    #[arg(long)]
    pub brute_force: bool,
    /// Stop when an update rotates by less than this (radians) and moves by less than this.
    #[arg(long, default_value_t = 1e-6)]
    pub tolerance: f64,
}

impl IcpArgs {
    /// The library settings.
    pub fn config(&self, max_iterations: usize) -> IcpConfig {
        IcpConfig {
            method: self.method,
            max_iterations,
            tolerance: self.tolerance,
            max_distance: self.max_distance,
            trim: self.trim,
            brute_force: self.brute_force,
            ..IcpConfig::default()
        }
    }
}

#[derive(clap::Args)]
#[command(
    after_help = "Prints the 4×4 transform that maps SOURCE onto TEMPLATE. With --json: {\"transform\", \
\"iterations\", \"converged\", \"residual\", \"elapsed_ms\", \"rmse\", \"fitness\", ...}; fitness is the fraction \
of source points with a partner within --max-distance (all of them without it), rmse their RMS distance."
)]
pub struct Args {
    /// The cloud to move.
    source: PathBuf,
    /// The cloud to align it to.
    template: PathBuf,
    #[command(flatten)]
    icp: IcpArgs,
    /// The most iterations.
    #[arg(long, default_value_t = 50)]
    max_iter: usize,
    /// Start from this transform (JSON as `pnlk register --json` prints, or 4 rows of text).
    #[arg(long, value_name = "T.json")]
    init: Option<PathBuf>,
    /// Return ICP's result even where the start (`--init`, or the identity) lays SOURCE on
    /// TEMPLATE better by the confidence score; by default the start is kept then ("status":
    /// "kept-start").
    #[arg(long)]
    no_keep_start: bool,
    /// Write the source, moved onto the template, here.
    #[arg(long, value_name = "ALIGNED")]
    out: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
    /// With --scan: turned starts where the visibility passes from the start leave the scan
    /// off the model (`auto`), always as well (`full`), or never (`off`, the default: ICP as the
    /// local method the paper compares with). The starts are the 48 rotations of a grid on
    /// SO(3) about the scan's centroid, five passes each on 256 points, the best three by
    /// geometry on to the full passes. On `pnlk eval partial`'s 240 test pairs, run as it runs
    /// them (--method point-to-plane --trim 0.2 --max-iter 3), `auto` placed 218, `off` 152
    /// (JSON: "searched").
    #[arg(long, default_value = "off", value_parser = super::spelled::<pnlk::search::SearchMode>())]
    search: pnlk::search::SearchMode,
    /// With --scan: points of the scan and of the model's visible part per pass (0: all).
    #[arg(long, default_value_t = 1000, value_name = "N")]
    points: usize,
    #[command(flatten)]
    scan: ScanArgs,
    #[command(flatten)]
    load: LoadArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let source = a.load.load(&a.source)?.cloud;
    let init = match &a.init {
        Some(p) => Some(read_transform(p)?),
        None => None,
    };
    if !a.scan.scan && a.search != pnlk::search::SearchMode::Off {
        anyhow::bail!(
            "--search {} applies to scan-to-model ICP only: add --scan (and --sensor), or use \
             `pnlk register --search` for two whole clouds",
            a.search
        );
    }
    if a.scan.scan {
        // --max-iter counts ICP iterations per visibility pass here; partial overlap wants
        // --trim (0.2 works on the tests' scans).
        let model = ScanArgs::model(&a.load.load(&a.template)?, 0)?;
        let opts = pnlk::scan::ScanOptions {
            keep_start: !a.no_keep_start,
            ..a.scan.options(a.points, 0, init, a.search)?
        };
        let cfg = a
            .icp
            .config(a.max_iter.min(pnlk::scan::MAX_ICP_ITERATIONS_PER_PASS));
        let r = pnlk::scan::icp_scan(&source, &model, &cfg, &opts).map_err(|e| {
            anyhow::anyhow!(
                "cannot register the scan {} onto the model {}: {e}",
                a.source.display(),
                a.template.display()
            )
        })?;
        if let Some(out) = &a.out {
            pnlk_io::save(out, &source.transformed(&r.transform))?;
        }
        if a.json {
            let mut v = scan_json(&r);
            v["mode"] = json!("scan");
            v["method"] = json!(a.icp.method.to_string());
            print_json(&v);
        } else {
            print_scan("ICP", &r);
        }
        return Ok(());
    }
    let template = a.load.load(&a.template)?.cloud;
    let init = init.unwrap_or_else(Se3::identity);
    let start = Instant::now();
    let r = icp(&source, &template, &init, &a.icp.config(a.max_iter)).map_err(|e| {
        anyhow::anyhow!(
            "cannot register {} onto {}: {e}",
            a.source.display(),
            a.template.display()
        )
    })?;
    let checked = pnlk::fit::FitScorer::new(&source, &template, 0)?
        .check(&r.transform, (!a.no_keep_start).then_some(&init));
    let elapsed_ms = start.elapsed().as_secs_f64() * 1e3;
    if let Some(out) = &a.out {
        pnlk_io::save(out, &source.transformed(&checked.transform))?;
    }
    let status = r.status(checked.kept_start);
    if a.json {
        print_json(
            &IcpJson {
                transform: &checked.transform,
                iterations: r.iterations,
                converged: r.converged,
                status,
                rmse: r.rmse,
                fitness: r.fitness,
                elapsed_ms,
                fit: &checked.fit,
                method: &a.icp.method.to_string(),
            }
            .value(),
        );
    } else {
        super::print_transform("source → template", &checked.transform);
        if checked.kept_start {
            println!("kept the start: it scored better than ICP's result");
        }
        println!(
            "iterations: {} ({})",
            r.iterations,
            if r.converged {
                "converged"
            } else {
                "not converged"
            }
        );
        println!("rmse:       {:.6}", r.rmse);
        println!("fitness:    {:.4}", r.fitness);
        println!("confidence: {:.3}", checked.fit.confidence);
        println!("time:       {elapsed_ms:.1} ms");
    }
    Ok(())
}
