//! Model selection on fresh shapes of the training families, leaving out those with a
//! rotational symmetry (cylinder, cone, torus, ellipsoid), whose rotation about the axis no
//! method can recover: the demo's protocol (independently resampled clouds of 1000 points,
//! 10 updates, success at 5° / 0.01) from 0° to 90°, per model.
//!
//! ```sh
//! cargo run --release -p pnlk-lab --example validate -- [--seed N] MODEL...
//! ```
//!
//! `--seed` draws the shapes (default 78; training draws its shapes with seed 1).
//!
//! `builtin` names the built-in model. This is how the built-in model was chosen among
//! candidates (`crates/pnlk/models/README.md`); the unseen families, the ModelNet meshes and
//! the scans stay for testing.

use pnlk::lk::LkConfig;
use pnlk::model::{FeatureExtractor, FusedPointNet};
use pnlk_data::Dataset;
use pnlk_data::procedural::{Family, ProceduralSet};
use pnlk_lab::demo::{DemoConfig, run};
use pnlk_lab::eval::angle::Group;
use pnlk_lab::eval::methods::{Kind, Method};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut seed = 78;
    if let Some(i) = args.iter().position(|a| a == "--seed") {
        seed = args.get(i + 1).ok_or("--seed needs a value")?.parse()?;
        args.drain(i..i + 2);
    }
    if args.is_empty() {
        return Err("usage: validate [--seed N] MODEL... (a model file, or builtin)".into());
    }
    let shapes = ProceduralSet {
        families: vec![Family::Box, Family::Extrusion, Family::Table, Family::Lamp],
        per_family: 5,
        points: 10_000,
        seed,
    };
    let set = Group {
        name: "seen families without a symmetry axis".into(),
        clouds: (0..shapes.len())
            .map(|i| shapes.get(i).map(|s| s.cloud))
            .collect::<Result<_, _>>()?,
    };
    // The pairs are drawn as the demo's (its seed); the shapes are fresh.
    let cfg = DemoConfig {
        trials: 5,
        points: 1000,
        ..DemoConfig::default()
    };
    println!(
        "{} ({} shapes, seed {seed}), LK success per angle 0°–90°:",
        set.name,
        set.clouds.len()
    );
    for name in &args {
        let model = if name == "builtin" {
            pnlk::builtin::model()?
        } else {
            pnlk::checkpoint::load_model(std::path::Path::new(name), &Default::default())?
        };
        let net = FusedPointNet::new(&model.weights)?;
        let methods = [Method {
            name: "LK".into(),
            kind: Kind::Lk(&net as &dyn FeatureExtractor, LkConfig::default()),
        }];
        let cells = run(std::slice::from_ref(&set), &cfg, &methods, |_, _| {})?;
        let rates: Vec<String> = cells
            .iter()
            .map(|c| format!("{:.0}", 100.0 * c.success_rate))
            .collect();
        let mean = cells.iter().map(|c| c.success_rate).sum::<f64>() / cells.len().max(1) as f64;
        println!(
            "{name}: {} % (mean {:.1}%)",
            rates.join(" / "),
            100.0 * mean
        );
    }
    Ok(())
}
