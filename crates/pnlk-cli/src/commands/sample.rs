//! `pnlk sample`.

use super::LoadArgs;
use pnlk_geom::rng;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The mesh to sample (.ply, .off, .obj or .stl with faces).
    mesh: PathBuf,
    /// How many points to draw.
    #[arg(short = 'n', long = "points", value_name = "N")]
    n: usize,
    /// Where to write the points (.ply keeps the face normals, .xyz/.csv text).
    #[arg(long)]
    out: PathBuf,
    /// The seed of the sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    load: LoadArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.n == 0 {
        anyhow::bail!("-n must be at least 1");
    }
    let loaded = a.load.load(&a.mesh)?;
    let mesh = loaded.mesh().ok_or_else(|| {
        anyhow::anyhow!(
            "{}: the file has no faces to sample (it is a point cloud)",
            a.mesh.display()
        )
    })?;
    let cloud = mesh
        .sample_surface(a.n, &mut rng(a.seed))
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.mesh.display()))?;
    pnlk_io::save(&a.out, &cloud)?;
    eprintln!(
        "wrote {} points sampled from {} triangles to {}",
        cloud.len(),
        mesh.triangles.len(),
        a.out.display()
    );
    Ok(())
}
