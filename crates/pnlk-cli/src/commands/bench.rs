//! `pnlk bench`: parse, time (pnlk-lab's workloads, pnlk-train's step), print as text or JSON.

use super::model_args::ModelArgs;
use super::print_json;
use crate::progress;
use pnlk_lab::bench::{BenchConfig, TrainStepTime, median_ms, peak_rss_mb};
use pnlk_train::settings::EngineKind;

#[derive(clap::Args)]
#[command(
    after_help = "Timings are medians over --repeats runs, each measurement after at least 0.2 s of \
untimed warm-up runs, on this machine as it is (other load counts). The first registration of the process \
is reported apart, with its page faults: what a one-shot `pnlk register` pays on top. `register (the default \
loop)`: `pnlk register`'s loop, options and feature points on a 1000-point pair 30° apart, and on one \
150° apart, which it searches over orientations (`--search auto`), in the network's precision \
(--precision; where that is bf16, the same two rows and the forward in f32 follow). `register (the \
reference loop)`: template preparation (6-forward Jacobian) plus 10 updates with early stop off, 17 forwards \
in all, N points per cloud, always in f32, and its time over its FLOP floor at the measured fp32 FMA peak \
(independent FMA chains in AVX-512 or AVX2 registers on every thread). Without --model the built-in model \
is timed."
)]
pub struct Args {
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Repeats per measurement.
    #[arg(long, default_value_t = 7, value_parser = clap::value_parser!(u64).range(1..))]
    repeats: u64,
    /// Only N = 1000 (a quick check).
    #[arg(long)]
    quick: bool,
    /// Leave out the ICP rows.
    #[arg(long)]
    no_icp: bool,
    /// Also time a training step (B = 32, N = 1024, 10 unrolled iterations, J not detached,
    /// Adam) of the fused engine.
    #[arg(long)]
    train: bool,
    /// With --train, also the burn engine's step (slow: tens of seconds).
    #[arg(long)]
    train_burn: bool,
    #[command(flatten)]
    model: ModelArgs,
}

/// Times `repeats` training steps of `engine` (after a warm-up one).
fn train_step(engine: EngineKind, repeats: usize) -> anyhow::Result<TrainStepTime> {
    let (mut e, batch) = pnlk_train::engine::bench_engine(engine)?;
    let mut failed = None;
    let ms = median_ms(repeats, || {
        if let Err(x) = e.step(&batch, 1e-4) {
            failed = Some(x);
        }
    });
    if let Some(x) = failed {
        return Err(x.into());
    }
    Ok(TrainStepTime {
        engine: engine.to_string(),
        ms,
        peak_rss_mb: peak_rss_mb(),
    })
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let net = a.model.net(&a.model.load()?.weights)?;
    let name = a
        .model
        .model
        .as_ref()
        .map_or("built-in".to_string(), |p| p.display().to_string());
    let cfg = BenchConfig {
        repeats: a.repeats as usize,
        sizes: if a.quick {
            vec![1000]
        } else {
            BenchConfig::default().sizes
        },
        icp: !a.no_icp,
    };
    let bar = progress::bar(cfg.row_count(), "measurements");
    let mut result = pnlk_lab::bench::run(&net, &cfg, &name, || bar.inc(1));
    bar.finish_and_clear();
    if a.train {
        result
            .train
            .push(train_step(EngineKind::Fused, cfg.repeats.min(3))?);
        if a.train_burn {
            result.train.push(train_step(EngineKind::Burn, 1)?);
        }
    }
    if a.json {
        print_json(&result.json());
    } else {
        print!("{}", result.text());
    }
    Ok(())
}
