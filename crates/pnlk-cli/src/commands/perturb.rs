//! `pnlk perturb`.

use super::{LoadArgs, print_json};
use anyhow::Context;
use pnlk_data::pairs::{PairSpec, make_pair};
use pnlk_io::transform::{to_json_rows, write_transform};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(
    after_help = "Prints {\"transform\": 4×4 rows mapping OUT back onto FILE, ...} on stdout: \
the ground truth that `pnlk register OUT FILE` should find. The motion is the reference's test \
protocol: a rotation of exactly --angle degrees about a uniformly random axis through the origin, \
then a translation uniform in [0, --max-translation] on each axis."
)]
pub struct Args {
    /// The cloud or mesh to move (its vertices are used).
    file: PathBuf,
    /// The rotation angle in degrees, in [0, 180].
    #[arg(long)]
    angle: f64,
    /// The seed of the random axis, translation and resampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the moved copy (.ply, .xyz or .csv).
    #[arg(long)]
    out: PathBuf,
    /// Each translation component is uniform in [0, T], in the file's units.
    #[arg(long, default_value_t = 0.3, value_name = "T")]
    max_translation: f64,
    /// Resample the copy to N points (a subset without replacement, or repeated permutations
    /// when the file has fewer), so the pair does not share points.
    #[arg(long, value_name = "N")]
    resample: Option<usize>,
    /// Add Gaussian noise of this standard deviation (file units) to the copy.
    #[arg(long, default_value_t = 0.0, value_name = "SIGMA")]
    noise: f64,
    /// Also write the ground truth to this file (.json, or text for any other extension).
    #[arg(long, value_name = "PATH")]
    truth: Option<PathBuf>,
    #[command(flatten)]
    load: LoadArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let cloud = a.load.load(&a.file)?.cloud;
    let spec = PairSpec {
        angle_deg: a.angle,
        max_translation: a.max_translation,
        resample: a.resample,
        noise: a.noise,
        seed: a.seed,
    };
    let pair =
        make_pair(&cloud, &spec).with_context(|| format!("cannot perturb {}", a.file.display()))?;
    pnlk_io::save(&a.out, &pair.source)?;
    if let Some(t) = &a.truth {
        write_transform(t, &pair.truth)?;
    }
    let p = &pair.perturbation;
    print_json(&json!({
        "transform": to_json_rows(&pair.truth),
        "angle_deg": a.angle,
        "seed": a.seed,
        "points": pair.source.len(),
        "perturbation_wt": p.row(),
    }));
    Ok(())
}
