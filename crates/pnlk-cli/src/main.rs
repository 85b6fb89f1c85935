//! `pnlk`: the command-line tool. A thin layer over the `pnlk`, `pnlk-geom` and `pnlk-io`
//! crates: it parses arguments, calls the library and prints.

mod commands;
mod progress;

use clap::{Parser, Subcommand};

/// mimalloc: the burn training step and the fused forward allocate short-lived buffers often;
/// the system allocator's fresh pages and faults cost up to a third of the time there.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;
use std::process::ExitCode;

/// pnlk: learned, correspondence-free rigid point-cloud registration (PointNetLK).
#[derive(Parser)]
#[command(name = "pnlk", version, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Register SOURCE onto TEMPLATE with PointNetLK and print the transform.
    Register(commands::register::Args),
    /// Draw SOURCE and TEMPLATE before and after a transform (PNG, interactive HTML).
    Render(commands::render::Args),
    /// Register SOURCE onto TEMPLATE with ICP (point-to-point or point-to-plane).
    Icp(commands::icp::Args),
    /// Register SOURCE onto TEMPLATE with Go-ICP: globally optimal, from any start (slow).
    Goicp(commands::goicp::Args),
    /// Train a model (PointNetLK end to end) on the built-in procedural shapes.
    #[command(subcommand)]
    Train(commands::train::What),
    /// Import a PointNetLK checkpoint into pnlk's model format.
    Convert(commands::convert::Args),
    /// Time registration, batches and the PointNet forward on this machine.
    Bench(commands::bench::Args),
    /// Describe a point cloud or mesh file: format, points, faces, bounding box, normals.
    Info(commands::info::Args),
    /// Write a rigidly moved (optionally resampled) copy of a cloud and print the ground truth.
    Perturb(commands::perturb::Args),
    /// Sample points uniformly over the surface of a mesh.
    Sample(commands::sample::Args),
    /// Run one of the paper's experiments (angle, noise, time, cost, scans): CSV, JSON, plots
    /// and a Markdown report in --out.
    ///
    /// Success is judged three ways where measured: rotation and translation errors below the
    /// thresholds (5° / 0.01 of the unit box); ADD-S below 0.02 of the extent (symmetric
    /// solutions forgiven); and, in `angle` and `partial`, symmetry-aware: shapes that a
    /// rotation of 10° or more lays on themselves (bottles, boxes) by ADD-S, the others by the
    /// thresholds.
    #[command(subcommand)]
    Eval(commands::eval::Experiment),
    /// Register pairs made from built-in shapes (and ../shared/data when present) and print
    /// success rates per initial angle.
    Demo(commands::demo::Args),
}

/// Output piped into a reader that stops early (`pnlk demo | head`): end quietly, as other
/// command-line tools do, instead of panicking on the broken pipe (Rust ignores SIGPIPE).
#[cfg(unix)]
fn default_sigpipe() {
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    unsafe extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    // SAFETY: restores the default disposition of one signal before any thread starts.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

fn main() -> ExitCode {
    #[cfg(unix)]
    default_sigpipe();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Register(a) => commands::register::run(a),
        Command::Icp(a) => commands::icp::run(a),
        Command::Goicp(a) => commands::goicp::run(a),
        Command::Render(a) => commands::render::run(a),
        Command::Train(w) => commands::train::run(w),
        Command::Convert(a) => commands::convert::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Info(a) => commands::info::run(a),
        Command::Perturb(a) => commands::perturb::run(a),
        Command::Sample(a) => commands::sample::run(a),
        Command::Demo(a) => commands::demo::run(a),
        Command::Eval(e) => commands::eval::run(e),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, each said once: a cause whose text its parent
/// already includes (errors that print their source) is not repeated.
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
    }
    out
}
