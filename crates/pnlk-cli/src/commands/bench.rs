//! `pnlk bench`.

use super::model_args::ModelArgs;
use super::print_json;
use pnlk::icp::IcpMethod;
use pnlk::model::{FusedPointNet, PointNetConfig, PointNetWeights};
use pnlk_lab::bench::{
    bench_cloud, bench_icp, bench_pair, forward_flops, forward_once, icp_once, median_ms,
    register_batch_once, register_once,
};
use serde_json::json;

#[derive(clap::Args)]
#[command(
    after_help = "Timings are medians over --repeats runs after a warm-up, on this machine as it is \
(other load counts). Registration: template preparation (6-forward Jacobian) plus 10 updates with early stop \
off, 17 forwards in all, N points per cloud. Without --model a random PointNet of the default size is timed \
(the cost does not depend on the weights)."
)]
pub struct Args {
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Repeats per measurement.
    #[arg(long, default_value_t = 7)]
    repeats: usize,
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

/// The process's peak resident memory so far, in MB (Linux).
fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Times the training step of the reference unit on `engine`; (median ms, peak RSS MB).
fn train_step_ms(engine: &str, repeats: usize) -> anyhow::Result<(f64, Option<f64>)> {
    use burn::prelude::*;
    use pnlk_train::engine::{BurnEngine, Engine, FusedEngine, bench_batch};
    use pnlk_train::settings::TrainLkSettings;
    let s = TrainLkSettings::new()
        .with_batch_size(32)
        .with_points(1024)
        .with_iterations(10);
    let batch = bench_batch(32, 1024, 3)?;
    let init = PointNetWeights::random(PointNetConfig::default(), 1);
    let mut e: Box<dyn Engine> = match engine {
        "burn" => Box::new(BurnEngine::new(&init, &s, &Device::flex().autodiff())?),
        _ => {
            let mut f = FusedEngine::new(&init, &s)?;
            f.normalise(&batch[0].0);
            Box::new(f)
        }
    };
    let mut err = None;
    let ms = median_ms(repeats, || {
        if let Err(x) = e.step(&batch, 1e-4) {
            err = Some(x);
        }
    });
    if let Some(x) = err {
        return Err(x.into());
    }
    Ok((ms, peak_rss_mb()))
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let weights = match &a.model.model {
        Some(_) => a.model.load()?.weights,
        None => PointNetWeights::random(PointNetConfig::default(), 1),
    };
    let net = FusedPointNet::new(&weights).map_err(anyhow::Error::msg)?;
    let threads = rayon::current_num_threads();
    let sizes: &[usize] = if a.quick {
        &[1000]
    } else {
        &[1000, 10_000, 100_000]
    };
    let mut register_ms = serde_json::Map::new();
    for &n in sizes {
        let (s, t) = bench_pair(n, 1);
        let reps = if n >= 100_000 {
            a.repeats.min(3)
        } else {
            a.repeats
        };
        let ms = median_ms(reps, || register_once(&net, &s, &t));
        if !a.json {
            println!(
                "register N={n:>7}: {ms:9.2} ms  ({:.1} GFLOP/s effective)",
                17.0 * forward_flops(&net, n) / ms / 1e6
            );
        }
        register_ms.insert(n.to_string(), json!(ms));
    }
    let cloud = bench_cloud(1000, 2);
    let fwd = median_ms(a.repeats * 3, || forward_once(&net, &cloud));
    let gflops = forward_flops(&net, 1000) / fwd / 1e6;
    let pairs: Vec<_> = (0..32).map(|i| bench_pair(1000, 10 + i)).collect();
    let batch = median_ms(a.repeats.min(5), || register_batch_once(&net, &pairs));
    let per_s = 32.0 / (batch / 1e3);
    // ICP: kd-tree and brute force, both error models, 10 and 50 iterations, early stop off.
    let mut icp_ms = serde_json::Map::new();
    if !a.no_icp {
        for (search, brute) in [("kdtree", false), ("brute_force", true)] {
            for method in [IcpMethod::PointToPoint, IcpMethod::PointToPlane] {
                for iters in [10usize, 50] {
                    for &n in sizes {
                        // Brute force is O(N²) per iteration: 100k points would take minutes.
                        if brute && n > 10_000 {
                            continue;
                        }
                        let (s, t) = bench_pair(n, 5);
                        let cfg = bench_icp(method, brute, iters);
                        let reps = if n >= 100_000 || (brute && n >= 10_000) {
                            1
                        } else {
                            a.repeats.min(5)
                        };
                        let ms = median_ms(reps, || icp_once(&s, &t, &cfg));
                        if !a.json {
                            println!(
                                "icp {search:>11} {:>14} {iters:>2} it N={n:>7}: {ms:9.2} ms",
                                method
                            );
                        }
                        let key = format!("{search}/{}/{iters}", method);
                        let entry = icp_ms.entry(key).or_insert_with(|| json!({}));
                        entry[n.to_string()] = json!(ms);
                    }
                }
            }
        }
    }
    let mut train = serde_json::Map::new();
    if a.train {
        let (ms, rss) = train_step_ms("fused", a.repeats.min(3))?;
        train.insert("fused_ms".into(), json!(ms));
        train.insert("fused_peak_rss_mb".into(), json!(rss));
        if !a.json {
            println!(
                "train step (fused; B=32, N=1024, 10 it): {:.0} ms, peak RSS {:.0} MB",
                ms,
                rss.unwrap_or(f64::NAN)
            );
        }
        if a.train_burn {
            let (ms, rss) = train_step_ms("burn", 1)?;
            train.insert("burn_ms".into(), json!(ms));
            train.insert("burn_peak_rss_mb".into(), json!(rss));
            if !a.json {
                println!(
                    "train step (burn;  B=32, N=1024, 10 it): {:.0} ms, peak RSS {:.0} MB",
                    ms,
                    rss.unwrap_or(f64::NAN)
                );
            }
        }
    }
    if a.json {
        print_json(&json!({
            "train_step": train,
            "icp_ms": icp_ms,
            "register_ms": register_ms,
            "forward_ms": { "1000": fwd },
            "forward_gflops": { "1000": gflops },
            "batch32_ms": batch,
            "batch32_pairs_per_s": per_s,
            "threads": threads,
            "iterations": 10,
            "model": if a.model.model.is_some() { "loaded" } else { "random" },
        }));
    } else {
        println!("forward  N=   1000: {fwd:9.3} ms  ({gflops:.1} GFLOP/s)");
        println!("batch of 32 pairs of 1000: {batch:.1} ms ({per_s:.1} pairs/s)");
        println!("threads: {threads}");
        if !a.no_icp {
            println!("(ICP brute force is skipped above N = 10000: O(N²) per iteration.)");
        }
    }
    Ok(())
}
