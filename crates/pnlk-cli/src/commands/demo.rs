//! `pnlk demo`.

use super::LoopArgs;
use super::model_args::ModelArgs;
use pnlk::icp::IcpMethod;
use pnlk::lk::LkConfig;
use pnlk::model::{FeatureExtractor, FusedPointNet};
use pnlk_lab::demo::{DemoConfig, builtin_set, run_set, shared_sets, unseen_set};
use pnlk_lab::eval::methods::{Kind, Method};
use pnlk_lab::report::table;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(
    after_help = "Each pair: a template of --points points sampled from a shape in the unit box, and a \
source resampled independently from the same surface, rotated by the initial angle about a random axis and \
translated by up to 0.3 per axis. Methods: point-to-point ICP from the centroid alignment, PointNetLK with the model \
(the built-in one unless --model), PointNetLK followed by ICP, and the learning3d checkpoint when \
../shared/fixtures has it. Success: rotation error < 5° and translation error < 0.01 (the paper's thresholds)."
)]
pub struct Args {
    /// Pairs per shape and angle.
    #[arg(long, default_value_t = 4)]
    trials: usize,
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
    /// Shapes per unseen procedural family.
    #[arg(long, default_value_t = 2)]
    shapes: usize,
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
    if a.points < 10 || a.trials == 0 || a.iterations == 0 || a.shapes == 0 {
        anyhow::bail!(
            "--points must be at least 10, and --trials, --iterations and --shapes at least 1"
        );
    }
    let cfg = DemoConfig {
        trials: a.trials,
        points: a.points,
        seed: a.seed,
        lk_iterations: a.iterations,
        icp_iterations: a.icp_iterations,
        ..DemoConfig::default()
    };
    let shared = PathBuf::from("../shared");
    let model = a.model.load()?;
    let net = FusedPointNet::new(&model.weights).map_err(anyhow::Error::msg)?;
    let reference_path = shared.join("fixtures/learning3d_exp_pnlk_best_model.t7");
    let reference = if reference_path.is_file() {
        let m = pnlk::checkpoint::load_model(&reference_path, &Default::default())?;
        Some(FusedPointNet::new(&m.weights).map_err(anyhow::Error::msg)?)
    } else {
        None
    };
    println!(
        "pnlk demo: registration from initial angles 0°–90°, {} points per cloud; PointNetLK {} updates \
         ({}), point-to-point ICP up to {} iterations from the centroid alignment.",
        cfg.points,
        cfg.lk_iterations,
        a.lk.describe(),
        cfg.icp_iterations
    );
    println!("PointNetLK model: {}.", a.model.name());
    let p2p = IcpMethod::PointToPoint;
    let lk = a.lk.lk();
    let mut methods = vec![
        ("ICP", Kind::Icp(p2p)),
        ("LK", Kind::Lk(&net as &dyn FeatureExtractor, lk)),
        (
            "LK+ICP",
            Kind::LkIcp(&net as &dyn FeatureExtractor, lk, p2p),
        ),
    ];
    if let Some(r) = &reference {
        println!("learning3d: {} (for comparison).", reference_path.display());
        methods.push((
            "learning3d",
            Kind::Lk(r as &dyn FeatureExtractor, LkConfig::reference()),
        ));
    } else {
        println!(
            "learning3d: {} is absent, so the table has no learning3d column.",
            reference_path.display()
        );
    }
    println!();
    let mut sets = vec![unseen_set(a.shapes, a.seed)?, builtin_set()?];
    let data = a.data.clone().unwrap_or_else(|| shared.join("data"));
    if data.is_dir() {
        let found = shared_sets(&data);
        if found.is_empty() {
            eprintln!("note: no usable shapes in {}", data.display());
        }
        sets.extend(found);
    } else {
        println!(
            "({} is absent: no real data, only shapes pnlk makes; pass --data DIR to add some)",
            data.display()
        );
    }
    let tty = std::io::stderr().is_terminal();
    let kinds: Vec<Method> = methods
        .iter()
        .map(|m| Method {
            name: m.0.to_string(),
            kind: m.1,
        })
        .collect();
    let mut rows = Vec::new();
    for set in &sets {
        let total = cfg.angles.len() * set.clouds.len() * cfg.trials;
        let mut done = 0;
        for r in run_set(set, &cfg, &kinds, || {
            done += 1;
            if tty {
                eprint!("\r{}: {done}/{total} pairs", set.name);
                let _ = std::io::stderr().flush();
            }
        })? {
            let mut row = vec![
                r.set,
                format!("{:.0}°", r.angle_deg),
                r.results.first().map_or(0, |s| s.count).to_string(),
            ];
            for s in &r.results {
                row.push(format!(
                    "{:>4.0}% {:>6.2}°",
                    100.0 * s.success_rate,
                    s.median_rotation_deg
                ));
            }
            rows.push(row);
        }
        if tty {
            eprintln!();
        }
    }
    let mut header = vec!["data", "angle", "pairs"];
    header.extend(methods.iter().map(|m| m.0));
    print!("{}", table(&header, &rows));
    println!(
        "\nEach method: success rate (rotation error < 5° and translation error < 0.01 in the unit box) and the median rotation error."
    );
    Ok(())
}
