//! `pnlk demo`: parse, run the library's demo, print its table.

use super::LoopArgs;
use super::model_args::ModelArgs;
use crate::progress;
use pnlk::model::FeatureExtractor;
use pnlk_lab::demo::{self, DemoConfig};
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(
    after_help = "Each pair: a template of --points points sampled from a shape in the unit box, and a \
source resampled independently from the same surface, rotated by the initial angle about a random axis and \
translated by up to 0.3 per axis. Methods: point-to-point ICP from the centroid alignment, PointNetLK with the model \
(the built-in one unless --model), PointNetLK followed by ICP, and the learning3d checkpoint when \
../shared/fixtures has it. Success: rotation error < 5° and translation error < 0.01 (the paper's thresholds).\n\n\
By default a quick run (0°, 30°, 60°, 90°; two pairs per shape; about a minute on two cores); --full gives \
the README's large table (0°–90° in steps of 10°, --trials 5 --shapes 4; about 15 minutes)."
)]
pub struct Args {
    /// The large table: every 10° from 0° to 90°, 5 pairs per shape, 4 shapes per family.
    #[arg(long)]
    full: bool,
    /// Pairs per shape and angle [default: 2, or 5 with --full].
    #[arg(long)]
    trials: Option<usize>,
    /// Shapes per unseen procedural family [default: 1, or 4 with --full].
    #[arg(long)]
    shapes: Option<usize>,
    /// Points per cloud (2048, as in ModelNet40's HDF5 clouds; the same for every method).
    #[arg(long, default_value_t = DemoConfig::default().points)]
    points: usize,
    /// PointNetLK updates.
    #[arg(long, default_value_t = 10)]
    iterations: usize,
    /// The default model's loop (the learning3d checkpoint always runs the references').
    #[command(flatten)]
    lk: LoopArgs,
    /// ICP iterations at most (alone, and after PointNetLK).
    #[arg(long, default_value_t = 50)]
    icp_iterations: usize,
    /// The seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A shared data folder to add real shapes from (default: ../shared/data when it exists).
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
    #[command(flatten)]
    model: ModelArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let base = if a.full {
        DemoConfig::full()
    } else {
        DemoConfig::default()
    };
    let cfg = DemoConfig {
        trials: a.trials.unwrap_or(base.trials),
        shapes_per_family: a.shapes.unwrap_or(base.shapes_per_family),
        points: a.points,
        seed: a.seed,
        lk_iterations: a.iterations,
        icp_iterations: a.icp_iterations,
        ..base
    };
    if cfg.points < 10 || cfg.trials == 0 || cfg.lk_iterations == 0 || cfg.shapes_per_family == 0 {
        anyhow::bail!(
            "--points must be at least 10, and --trials, --iterations and --shapes at least 1"
        );
    }
    let shared = PathBuf::from("../shared");
    let model = a.model.load()?;
    let net = a.model.net(&model.weights)?;
    let reference_path = shared.join("fixtures/learning3d_exp_pnlk_best_model.t7");
    let reference = if reference_path.is_file() {
        let m = pnlk::checkpoint::load_model(&reference_path, &Default::default())?;
        Some(a.model.net(&m.weights)?)
    } else {
        None
    };
    let methods = demo::methods(
        &net,
        a.lk.lk(),
        reference.as_ref().map(|r| r as &dyn FeatureExtractor),
    );
    let data = a.data.clone().unwrap_or_else(|| shared.join("data"));
    let (sets, skipped) = demo::sets(&cfg, data.is_dir().then_some(data.as_path()))?;

    let angles: Vec<String> = cfg.angles.iter().map(|a| format!("{a:.0}°")).collect();
    println!(
        "pnlk demo: registration from initial angles {}, {} points per cloud; PointNetLK {} updates \
         ({}), point-to-point ICP up to {} iterations from the centroid alignment.",
        angles.join(", "),
        cfg.points,
        cfg.lk_iterations,
        a.lk.lk().describe(),
        cfg.icp_iterations
    );
    println!("PointNetLK model: {}.", a.model.name());
    match &reference {
        Some(_) => println!("learning3d: {} (for comparison).", reference_path.display()),
        None => println!(
            "learning3d: {} is absent, so the table has no learning3d column.",
            reference_path.display()
        ),
    }
    if !data.is_dir() {
        println!(
            "({} is absent: no real data, only shapes pnlk makes; pass --data DIR to add some)",
            data.display()
        );
    }
    for s in &skipped {
        eprintln!("note: skipped {}: {}", s.path.display(), s.reason);
    }
    println!();
    let (bar, tick) = progress::counter("pairs");
    let cells = demo::run(&sets, &cfg, &methods, tick)?;
    bar.finish_and_clear();
    print!("{}", demo::table(&methods, &cells));
    println!(
        "\nEach method: success rate (rotation error < 5° and translation error < 0.01 in the unit box) and the median rotation error.{}",
        if a.full {
            ""
        } else {
            " A quick run; --full for every 10° and more pairs."
        }
    );
    Ok(())
}
