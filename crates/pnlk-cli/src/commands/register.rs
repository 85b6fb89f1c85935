//! `pnlk register`.

use super::model_args::ModelArgs;
use super::{LoadArgs, LoopArgs, ScanArgs, print_json, print_scan, scan_json};
use pnlk::icp::{IcpConfig, IcpMethod};
use pnlk::lk::LkConfig;
use pnlk::overlap::OverlapMode;
use pnlk::register::{RegisterOptions, register, register_refined};
use pnlk::search::{SearchConfig, SearchMode};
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
    /// Stop when the update's norm |Δξ| falls below this (negative: never; `--lk-steps search`
    /// also stops, `settled`, once no small step lowers the residual).
    #[arg(long, default_value_t = 1e-7)]
    xtol: f64,
    /// The finite-difference step of the Jacobian (twist units; with `--jacobian fd`, or `auto`
    /// on an average-pooling model).
    #[arg(long, default_value_t = 0.01)]
    delta: f64,
    #[command(flatten)]
    lk: LoopArgs,
    /// Points per cloud for the features (0: all). More points, less sampling noise in the
    /// features: 2048 halves the translation error of 1000, at twice the time.
    #[arg(long, default_value_t = pnlk::register::RegisterOptions::default().points, value_name = "N")]
    points: usize,
    /// The seed of the subsampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Return the result even where the start (the identity) lays SOURCE on TEMPLATE better
    /// by the confidence score; by default the start is kept then ("status": "kept-start").
    #[arg(long)]
    no_keep_start: bool,
    /// Align as a partial overlap (two scans from different viewpoints): generalized ICP,
    /// coarse to fine, from the PointNetLK result, from the identity and from the best of
    /// the identity turned 30° six ways, the best kept. `auto`
    /// (default) does it when, after PointNetLK, fewer than 95% of the source points land on
    /// the template and the pair does not count as solved (docs/registration.md); `on`
    /// always; `off` never (JSON: "overlap").
    #[arg(long, default_value = "auto", value_parser = super::spelled::<OverlapMode>())]
    overlap: OverlapMode,
    /// Search over orientations for a start beyond the loop's basin (about 90°): the source
    /// turned by each rotation of a uniform grid on SO(3) and by the principal-axis
    /// alignments, a few LK updates each in one batch, the best few to convergence, the one
    /// that lays the source best on the template by geometry then run as the full loop.
    /// `auto` (default) searches only when fewer than 98% of the source points land on the
    /// template after the plain loop (on a template sampled thinly in places: fewer, or
    /// farther, than its own points lie from each other); `full` always, keeping the better;
    /// `off` never
    /// (JSON: "search"). With --scan: the 24 grid rotations as starts of the visibility
    /// passes where the passes from the start fail (JSON: "searched"; --search-grid does not
    /// apply).
    #[arg(long, default_value = "auto", value_parser = super::spelled::<SearchMode>())]
    search: SearchMode,
    /// Rotations of the search's grid (1 to 4096; the four principal-axis alignments come on
    /// top). More rotations cost more and miss fewer basins.
    #[arg(long, default_value_t = SearchConfig::default().grid, value_name = "N")]
    search_grid: usize,
    /// Write the source, moved onto the template, here (.ply, .xyz or .csv).
    #[arg(long, value_name = "ALIGNED")]
    out: Option<PathBuf>,
    /// Draw the clouds before and after, from three viewpoints, into this PNG.
    #[arg(long, value_name = "PNG")]
    render: Option<PathBuf>,
    /// Write an interactive 3-D view of before and after (a self-contained HTML page).
    #[arg(long, value_name = "HTML")]
    html: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
    /// Include the transform after every update (JSON: "trajectory").
    #[arg(long)]
    trajectory: bool,
    /// Refine the PointNetLK result: `icp` runs ICP from it (on a whole shape, also from its
    /// half turns, in case a nearly symmetric shape ended turned over; with --scan, also
    /// `icp --scan` from the start, with its turned starts as --search asks), keeping the
    /// one that lays the source best; "transform" is then the refined one and the JSON gives
    /// each stage under "stages".
    #[arg(long, value_name = "icp")]
    refine: Option<Refine>,
    /// The refinement's ICP error.
    #[arg(long, default_value = "point-to-plane", value_parser = super::spelled::<IcpMethod>())]
    refine_method: IcpMethod,
    /// The refinement's most ICP iterations.
    #[arg(long, default_value_t = 50)]
    refine_max_iter: usize,
    /// The refinement's maximum correspondence distance (the files' units).
    #[arg(long, value_name = "D")]
    refine_max_distance: Option<f64>,
    /// Points per cloud for the refinement (0: all).
    #[arg(long, default_value_t = pnlk::register::REFINE_POINTS, value_name = "N")]
    refine_points: usize,
    #[command(flatten)]
    scan: ScanArgs,
    #[command(flatten)]
    load: LoadArgs,
}

/// Refinement stages after PointNetLK.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Refine {
    /// ICP from the PointNetLK result.
    Icp,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.scan.scan {
        return scan(a);
    }
    let source = a.load.load(&a.source)?.cloud;
    let template = a.load.load(&a.template)?.cloud;
    let model = a.model.load()?;
    let net = a.model.net(&model.weights)?;
    let opts = RegisterOptions {
        lk: LkConfig {
            max_iterations: a.max_iter,
            xtol: a.xtol,
            delta: a.delta,
            record_trajectory: a.trajectory,
            ..a.lk.lk()
        },
        points: a.points,
        seed: a.seed,
        keep_start: !a.no_keep_start,
        overlap: a.overlap,
        search: SearchConfig {
            mode: a.search,
            grid: a.search_grid,
            ..SearchConfig::default()
        },
    };
    opts.search.validate()?;
    let fail = |e: pnlk_geom::GeomError| {
        anyhow::anyhow!(
            "cannot register {} onto {}: {e}",
            a.source.display(),
            a.template.display()
        )
    };
    let refined = match a.refine {
        Some(Refine::Icp) => {
            let cfg = IcpConfig {
                method: a.refine_method,
                max_iterations: a.refine_max_iter,
                max_distance: a.refine_max_distance,
                ..IcpConfig::default()
            };
            Some(
                register_refined(&net, &source, &template, &opts, &cfg, a.refine_points)
                    .map_err(fail)?,
            )
        }
        None => None,
    };
    let r = match &refined {
        Some(f) => f.coarse.clone(),
        None => register(&net, &source, &template, &opts).map_err(fail)?,
    };
    let final_transform = refined.as_ref().map_or(r.transform, |f| f.transform);
    let (fit, kept_start) = refined
        .as_ref()
        .map_or((r.fit, r.kept_start), |f| (f.fit, f.kept_start));
    let status = pnlk::fit::status(kept_start, r.lk.status.name());
    if let Some(out) = &a.out {
        pnlk_io::save(out, &source.transformed(&final_transform))?;
    }
    super::render::write_views(
        &source,
        &template,
        &final_transform,
        a.render.as_deref(),
        a.html.as_deref(),
        &format!("{} onto {}", a.source.display(), a.template.display()),
    )?;
    let lk_ms = r.elapsed.as_secs_f64() * 1e3;
    let icp_ms = refined
        .as_ref()
        .map_or(0.0, |f| f.refinement_elapsed.as_secs_f64() * 1e3);
    let elapsed_ms = lk_ms + icp_ms;
    if a.json {
        let mut v = json!({
            "transform": to_json_rows(&final_transform),
            "iterations": r.lk.iterations,
            "converged": r.lk.converged,
            "status": status,
            "residual": r.lk.residual,
            "elapsed_ms": elapsed_ms,
            "confidence": fit.confidence,
            "inlier_fraction": fit.inlier_fraction,
            "trimmed_distance": fit.trimmed_distance,
            "scale": r.scale,
            "points": a.points,
            "model": model.layout.name(),
            "pooling": model.weights.config.pooling,
            "precision": net.precision().name(),
        });
        v["overlap"] = r.overlap.as_ref().map_or(serde_json::Value::Null, |o| {
            json!({
                "from": r.overlap_start(),
                "confidence": o.fit.confidence,
                "iterations": o.icp.iterations,
                "converged": o.icp.converged,
                "elapsed_ms": o.elapsed.as_secs_f64() * 1e3,
            })
        });
        v["search"] = r.search.as_ref().map_or(serde_json::Value::Null, |s| {
            json!({
                "won": s.won,
                "hypotheses": s.outcome.hypotheses,
                "hypothesis": s.outcome.hypothesis,
                "confidence": s.outcome.fit.confidence,
                "elapsed_ms": s.outcome.elapsed.as_secs_f64() * 1e3,
            })
        });
        if a.trajectory {
            v["trajectory"] = r.lk.trajectory.iter().map(to_json_rows).collect();
        }
        if let Some(f) = &refined {
            let i = &f.refinement;
            v["stages"] = json!({
                "lk": {
                    "transform": to_json_rows(&r.transform),
                    "iterations": r.lk.iterations,
                    "converged": r.lk.converged,
                    "status": r.status(),
                    "confidence": r.fit.confidence,
                    "residual": r.lk.residual,
                    "elapsed_ms": lk_ms,
                },
                "icp": {
                    "transform": to_json_rows(&i.transform),
                    "iterations": i.iterations,
                    "converged": i.converged,
                    "rmse": i.rmse,
                    "fitness": i.fitness,
                    "method": a.refine_method.to_string(),
                    "kept_coarse": f.kept_coarse,
                    "elapsed_ms": icp_ms,
                },
            });
        }
        print_json(&v);
    } else {
        let label = if refined.is_some() {
            "source → template, refined by ICP"
        } else {
            "source → template"
        };
        super::print_transform(label, &final_transform);
        println!("rotation:    {:.3}°", final_transform.angle_deg());
        println!("translation: {:.6}", final_transform.translation.norm());
        println!(
            "confidence:  {:.3} ({:.1}% of the source within {:.4} of the template, {:.4} apart){}",
            fit.confidence,
            100.0 * fit.inlier_fraction,
            fit.inlier_distance,
            fit.trimmed_distance,
            if kept_start {
                "; the start scored better than the result and was kept"
            } else {
                ""
            }
        );
        println!(
            "PointNetLK:  {} iterations ({}), residual {:.6}, {lk_ms:.1} ms",
            r.lk.iterations,
            r.lk.status.name(),
            r.lk.residual
        );
        if let Some(s) = &r.search {
            println!(
                "Search:      {} orientations screened in {:.1} ms; the loop from the best {}",
                s.outcome.hypotheses,
                s.outcome.elapsed.as_secs_f64() * 1e3,
                if s.won {
                    "replaced the plain loop's result"
                } else {
                    "did no better than the plain loop"
                }
            );
        }
        if let Some(o) = &r.overlap {
            println!(
                "Overlap:     partial; generalized ICP from {}, {} iterations, confidence {:.3}, {:.1} ms",
                if o.start == 0 {
                    "the identity"
                } else {
                    "the PointNetLK result"
                },
                o.icp.iterations,
                o.fit.confidence,
                o.elapsed.as_secs_f64() * 1e3
            );
        }
        if let Some(f) = &refined {
            let i = &f.refinement;
            println!(
                "ICP:         {} iterations ({}), rmse {:.6}, fitness {:.4}, {icp_ms:.1} ms",
                i.iterations,
                if i.converged {
                    "converged"
                } else {
                    "not converged"
                },
                i.rmse,
                i.fitness
            );
        }
    }
    Ok(())
}

/// `--scan`: scan-to-model registration with a PointNetLK update per visibility pass (and,
/// with `--refine icp`, ICP passes from its result).
fn scan(a: Args) -> anyhow::Result<()> {
    let scan = a.load.load(&a.source)?.cloud;
    let model_cloud = ScanArgs::model(&a.load.load(&a.template)?, a.seed)?;
    let model = a.model.load_for_scans()?;
    let net = a.model.net_for_scans(&model.weights)?;
    let lk = LkConfig {
        xtol: a.xtol,
        delta: a.delta,
        ..a.lk.lk()
    };
    let fail = |e: pnlk_geom::GeomError| {
        anyhow::anyhow!(
            "cannot register the scan {} onto the model {}: {e}",
            a.source.display(),
            a.template.display()
        )
    };
    let points = pnlk::scan::points_per_pass(a.points);
    let opts = a.scan.options(points, a.seed, None, a.search)?;
    let coarse =
        pnlk::scan::register_scan(&net, &scan, &model_cloud, (&lk, 1), &opts).map_err(fail)?;
    let refined = match a.refine {
        Some(Refine::Icp) => {
            let cfg = pnlk::scan::refine_config(a.refine_method, a.refine_max_distance);
            Some(pnlk::scan::refine_scan(&scan, &model_cloud, &coarse, &cfg, &opts).map_err(fail)?)
        }
        None => None,
    };
    let last = refined.as_ref().unwrap_or(&coarse);
    if let Some(out) = &a.out {
        pnlk_io::save(out, &scan.transformed(&last.transform))?;
    }
    super::render::write_views(
        &scan,
        &model_cloud,
        &last.transform,
        a.render.as_deref(),
        a.html.as_deref(),
        &format!("{} onto {}", a.source.display(), a.template.display()),
    )?;
    if a.json {
        let mut v = scan_json(last);
        v["mode"] = json!("scan");
        v["model"] = json!(model.layout.name());
        v["precision"] = json!(net.precision().name());
        if let Some(r) = &refined {
            v["stages"] = json!({ "lk": scan_json(&coarse), "icp": scan_json(r) });
        }
        print_json(&v);
    } else {
        print_scan("PointNetLK", &coarse);
        if let Some(r) = &refined {
            print_scan("then trimmed ICP", r);
        }
    }
    Ok(())
}
