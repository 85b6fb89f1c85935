//! One module per subcommand.

pub mod bench;
pub mod convert;
pub mod demo;
pub mod eval;
pub mod icp;
pub mod info;
pub mod model_args;
pub mod perturb;
pub mod register;
pub mod render;
pub mod sample;
pub mod train;

use pnlk_io::{LoadOptions, Loaded};
use std::path::Path;

/// Loading flags shared by the commands that read clouds.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct LoadArgs {
    /// Drop points with NaN or infinite coordinates instead of failing (organised scans mark
    /// missing returns that way).
    #[arg(long)]
    pub skip_invalid: bool,
}

impl LoadArgs {
    /// Loads a file with these flags.
    pub fn load(&self, path: &Path) -> anyhow::Result<Loaded> {
        Ok(pnlk_io::load_with(
            path,
            &LoadOptions {
                skip_invalid: self.skip_invalid,
            },
        )?)
    }
}

/// Prints a JSON value on one line.
pub fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string(v).unwrap_or_default());
}
