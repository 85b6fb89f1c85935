//! `pnlk info`.

use super::{LoadArgs, print_json};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The file to describe (.ply, .pcd, .off, .obj, .stl, .xyz/.csv/.txt, .npy).
    file: PathBuf,
    /// Print one JSON object: {"format", "encoding", "points", "faces", "bbox_min",
    /// "bbox_max", "has_normals"}.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    load: LoadArgs,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let l = a.load.load(&a.file)?;
    let b = l
        .cloud
        .bounding_box()
        .ok_or_else(|| anyhow::anyhow!("{}: no points", a.file.display()))?;
    if a.json {
        print_json(&json!({
            "format": l.format.name(),
            "encoding": l.encoding,
            "points": l.cloud.len(),
            "faces": l.faces,
            "bbox_min": b.min,
            "bbox_max": b.max,
            "has_normals": l.cloud.normals().is_some(),
            "skipped_invalid": l.skipped,
        }));
    } else {
        println!("file:     {}", a.file.display());
        println!("format:   {} ({})", l.format, l.encoding);
        println!("points:   {}", l.cloud.len());
        println!("faces:    {}", l.faces);
        println!("bbox min: [{}, {}, {}]", b.min[0], b.min[1], b.min[2]);
        println!("bbox max: [{}, {}, {}]", b.max[0], b.max[1], b.max[2]);
        let e = b.extent();
        println!("extent:   [{}, {}, {}]", e[0], e[1], e[2]);
        println!(
            "normals:  {}",
            if l.cloud.normals().is_some() {
                "yes"
            } else {
                "no"
            }
        );
        if l.skipped > 0 {
            println!("skipped:  {} invalid points", l.skipped);
        }
    }
    Ok(())
}
