//! `pnlk demo`.

use super::model_args::ModelArgs;
use pnlk::demo::{DemoConfig, builtin_set, run_set, shared_set};
use pnlk::model::{FeatureExtractor, FusedPointNet};
use pnlk::report::table;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(
    after_help = "Each pair: a template of --points points sampled from a shape in the unit box, and a \
source resampled independently from the same surface, rotated by the initial angle about a random axis and \
translated by up to 0.3 per axis. Success: rotation error < 5° and translation error < 0.01 (the paper's \
thresholds)."
)]
pub struct Args {
    /// Pairs per shape and angle.
    #[arg(long, default_value_t = 4)]
    trials: usize,
    /// Points per cloud.
    #[arg(long, default_value_t = 1000)]
    points: usize,
    /// The seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A shared data folder to add real shapes from (default: ../shared/data when it exists).
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
    /// Also register with PointNetLK (default model: the learning3d checkpoint in
    /// ../shared/fixtures when it exists).
    #[command(flatten)]
    model: ModelArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.points < 10 || a.trials == 0 {
        anyhow::bail!("--points must be at least 10 and --trials at least 1");
    }
    let cfg = DemoConfig {
        trials: a.trials,
        points: a.points,
        seed: a.seed,
        ..DemoConfig::default()
    };
    let shared = PathBuf::from("../shared");
    let mut model_args = a.model.clone();
    let fallback = shared.join("fixtures/learning3d_exp_pnlk_best_model.t7");
    if model_args.model.is_none() && fallback.is_file() {
        model_args.model = Some(fallback);
    }
    let net = match &model_args.model {
        Some(p) => {
            let m = model_args.load()?;
            println!(
                "PointNetLK model: {} ({} layout)",
                p.display(),
                m.layout.name()
            );
            Some(FusedPointNet::new(&m.weights).map_err(anyhow::Error::msg)?)
        }
        None => None,
    };
    println!(
        "pnlk demo: registration from initial angles 0°–90°, {} points per cloud.",
        cfg.points
    );
    println!("ICP: point-to-point, kd-tree, 50 iterations. PointNetLK: 20 iterations, all points.");
    if net.is_none() {
        println!("No PointNetLK model here: the built-in model ships with the training work. Pass");
        println!(
            "--model PATH (e.g. learning3d's best_model.t7) to add PointNetLK; this table is ICP only."
        );
    }
    println!();
    let mut sets = vec![builtin_set()?];
    let data = a.data.clone().unwrap_or_else(|| shared.join("data"));
    if data.is_dir() {
        match shared_set(&data) {
            Some(s) => sets.push(s),
            None => eprintln!("note: no usable shapes in {}", data.display()),
        }
    } else {
        println!(
            "({} is absent: no real data, only shapes pnlk makes; pass --data DIR to add some)",
            data.display()
        );
    }
    let tty = std::io::stderr().is_terminal();
    let model = net.as_ref().map(|n| n as &dyn FeatureExtractor);
    let mut rows = Vec::new();
    for set in &sets {
        let total = cfg.angles.len() * set.clouds.len() * cfg.trials;
        let mut done = 0;
        for r in run_set(set, &cfg, model, || {
            done += 1;
            if tty {
                eprint!("\r{}: {done}/{total} pairs", set.name);
                let _ = std::io::stderr().flush();
            }
        })? {
            let s = r.icp;
            let mut row = vec![
                r.set,
                format!("{:.0}°", r.angle_deg),
                s.count.to_string(),
                format!("{:.0}%", 100.0 * s.success_rate),
                format!("{:.3}°", s.median_rotation_deg),
                format!("{:.4}", s.median_translation),
            ];
            if let Some(l) = r.lk {
                row.extend([
                    format!("{:.0}%", 100.0 * l.success_rate),
                    format!("{:.3}°", l.median_rotation_deg),
                    format!("{:.4}", l.median_translation),
                ]);
            }
            rows.push(row);
        }
        if tty {
            eprintln!();
        }
    }
    let mut header = vec![
        "data",
        "angle",
        "pairs",
        "ICP success",
        "ICP rot err",
        "ICP trans err",
    ];
    if net.is_some() {
        header.extend(["LK success", "LK rot err", "LK trans err"]);
    }
    print!("{}", table(&header, &rows));
    println!(
        "\nSuccess: rotation error < 5° and translation error < 0.01 (unit box); errors are medians."
    );
    Ok(())
}
