//! `pnlk demo`.

use pnlk::demo::{DemoConfig, builtin_set, run_set, shared_set};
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
    println!(
        "pnlk demo: registration from initial angles 0°–90°, {} points per cloud.",
        cfg.points
    );
    println!(
        "Method: point-to-point ICP (kd-tree, 50 iterations). The PointNetLK model is not in this"
    );
    println!("build yet; when it lands, this table gains its rows.\n");
    let mut sets = vec![builtin_set()?];
    let data = a
        .data
        .clone()
        .unwrap_or_else(|| PathBuf::from("../shared/data"));
    if data.is_dir() {
        match shared_set(&data) {
            Some(s) => sets.push(s),
            None => eprintln!("note: no usable shapes in {}", data.display()),
        }
    }
    let mut rows = Vec::new();
    for set in &sets {
        let total = cfg.angles.len() * set.clouds.len() * cfg.trials;
        let mut done = 0;
        let tty = std::io::stderr().is_terminal();
        for r in run_set(set, &cfg, || {
            done += 1;
            if tty {
                eprint!("\r{}: {done}/{total} pairs", set.name);
                let _ = std::io::stderr().flush();
            }
        })? {
            let s = r.summary;
            rows.push(vec![
                r.set,
                format!("{:.0}°", r.angle_deg),
                s.count.to_string(),
                format!("{:.0}%", 100.0 * s.success_rate),
                format!("{:.3}°", s.median_rotation_deg),
                format!("{:.4}", s.median_translation),
            ]);
        }
        if tty {
            eprintln!();
        }
    }
    print!(
        "{}",
        table(
            &[
                "data",
                "angle",
                "pairs",
                "ICP success",
                "median rot err",
                "median trans err"
            ],
            &rows
        )
    );
    Ok(())
}
