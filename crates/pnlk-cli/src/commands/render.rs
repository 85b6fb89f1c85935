//! `pnlk render`.

use super::LoadArgs;
use anyhow::Context;
use pnlk_geom::{PointCloud, Se3};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
#[command(
    after_help = "Draws SOURCE (orange) and TEMPLATE (blue) before and after the transform, from three \
viewpoints, into --out (PNG), and with --html writes an interactive view (drag to rotate, wheel to zoom) that \
opens from disk. The transform: a file as `pnlk register --json` writes it, a 4×4 text matrix, or .npy; \
default: the identity."
)]
pub struct Args {
    /// The moved cloud.
    source: PathBuf,
    /// The fixed cloud.
    template: PathBuf,
    /// The transform mapping SOURCE onto TEMPLATE.
    #[arg(long, value_name = "FILE")]
    transform: Option<PathBuf>,
    /// The PNG to write.
    #[arg(long, value_name = "PNG")]
    out: Option<PathBuf>,
    /// The HTML page to write.
    #[arg(long, value_name = "HTML")]
    html: Option<PathBuf>,
    #[command(flatten)]
    load: LoadArgs,
}

/// Writes the PNG and the page where asked.
pub fn write_views(
    source: &PointCloud,
    template: &PointCloud,
    g: &Se3,
    png: Option<&Path>,
    html: Option<&Path>,
    title: &str,
) -> anyhow::Result<()> {
    if let Some(p) = png {
        pnlk_io::write_atomic(p, &pnlk_lab::render::render_png(source, template, g))
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    if let Some(p) = html {
        pnlk_io::write_atomic(
            p,
            pnlk_lab::render::render_html(source, template, g, title).as_bytes(),
        )
        .with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<()> {
    if a.out.is_none() && a.html.is_none() {
        anyhow::bail!("nothing to write: pass --out PNG and/or --html HTML");
    }
    let source = a.load.load(&a.source)?.cloud;
    let template = a.load.load(&a.template)?.cloud;
    if source.is_empty() || template.is_empty() {
        anyhow::bail!(
            "an empty cloud: {} has {} points, {} has {}",
            a.source.display(),
            source.len(),
            a.template.display(),
            template.len()
        );
    }
    let g = match &a.transform {
        Some(p) => pnlk_io::transform::read_transform(p)?,
        None => Se3::identity(),
    };
    write_views(
        &source,
        &template,
        &g,
        a.out.as_deref(),
        a.html.as_deref(),
        &format!("{} onto {}", a.source.display(), a.template.display()),
    )?;
    for p in a.out.iter().chain(&a.html) {
        println!("wrote {}", p.display());
    }
    Ok(())
}
