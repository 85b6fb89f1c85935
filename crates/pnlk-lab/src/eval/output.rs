//! What an experiment leaves in its folder: per-trial CSV (also in the reference's 12-column
//! twist form), summaries as CSV and JSON, plots as PNG and SVG, and a Markdown report.
//! Every file is written atomically.

use super::{CellSummary, Trial};
use crate::plot::{Chart, Series};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A failure to write an output.
pub type Result<T> = std::result::Result<T, pnlk_io::Error>;

/// Writes `bytes` to `dir/name` atomically; returns the path.
pub fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf> {
    let p = dir.join(name);
    pnlk_io::write_atomic(&p, bytes)?;
    Ok(p)
}

/// The per-trial CSV.
pub fn trials_csv(trials: &[Trial], thresholds: (f64, f64)) -> String {
    let mut s = String::from(
        "group,method,protocol,angle_deg,noise,trial,rotation_error_deg,translation_error,success,seconds\n",
    );
    for t in trials {
        let e = t.error();
        let _ = writeln!(
            s,
            "\"{}\",\"{}\",{},{},{},{},{:.6},{:.6},{},{:.6}",
            t.group.replace('"', "'"),
            t.method.replace('"', "'"),
            t.protocol.name(),
            t.angle_deg,
            t.noise,
            t.index,
            e.rotation_deg,
            e.translation,
            u8::from(e.within(thresholds.0, thresholds.1)),
            t.seconds
        );
    }
    s
}

/// The reference test's result rows: `log(G_est)` then `log(igt)` (12 twists, rotation
/// first, no header), where the ideal estimate is `G_est = igt⁻¹`.
pub fn twist_csv(trials: &[Trial]) -> String {
    let mut s = String::new();
    for t in trials {
        let a = t.estimate.log();
        let b = t.truth.inverse().log();
        let row: Vec<String> = a
            .iter()
            .chain(b.iter())
            .map(|v| format!("{v:.9}"))
            .collect();
        s.push_str(&row.join(","));
        s.push('\n');
    }
    s
}

/// The summaries as CSV.
pub fn summary_csv(cells: &[CellSummary]) -> String {
    let mut s = String::from(
        "group,method,protocol,angle_deg,noise,count,success_rate,mean_rotation_deg,median_rotation_deg,mean_translation,median_translation,euler_rmse_deg,euler_mae_deg,translation_rmse,translation_mae,mean_seconds\n",
    );
    for c in cells {
        let _ = writeln!(
            s,
            "\"{}\",\"{}\",{},{},{},{},{:.4},{:.4},{:.4},{:.6},{:.6},{:.4},{:.4},{:.6},{:.6},{:.6}",
            c.group.replace('"', "'"),
            c.method.replace('"', "'"),
            c.protocol.name(),
            c.angle_deg,
            c.noise,
            c.count,
            c.success_rate,
            c.mean_rotation_deg,
            c.median_rotation_deg,
            c.mean_translation,
            c.median_translation,
            c.euler_rmse_deg,
            c.euler_mae_deg,
            c.translation_rmse,
            c.translation_mae,
            c.mean_seconds
        );
    }
    s
}

/// Writes a chart as `stem.png` and `stem.svg`; returns the PNG's file name.
pub fn write_chart(dir: &Path, stem: &str, chart: &Chart) -> Result<String> {
    write(dir, &format!("{stem}.png"), &chart.to_png())?;
    write(dir, &format!("{stem}.svg"), chart.to_svg().as_bytes())?;
    Ok(format!("{stem}.png"))
}

/// Distinct values in first-seen order.
pub fn distinct<T: PartialEq + Clone>(v: impl Iterator<Item = T>) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for x in v {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}

/// A file-name-safe form of a label.
pub fn slug(s: &str) -> String {
    let s: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    s.split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

/// One chart per (group, protocol): `y(cell)` against `x(cell)`, one line per method.
pub fn charts_by_group(
    cells: &[CellSummary],
    title: &str,
    x_label: &str,
    y_label: &str,
    x: impl Fn(&CellSummary) -> f64,
    y: impl Fn(&CellSummary) -> f64,
) -> Vec<(String, Chart)> {
    let keys = distinct(cells.iter().map(|c| (c.group.clone(), c.protocol)));
    keys.into_iter()
        .map(|(g, p)| {
            let methods = distinct(
                cells
                    .iter()
                    .filter(|c| c.group == g && c.protocol == p)
                    .map(|c| c.method.clone()),
            );
            let series = methods
                .iter()
                .map(|m| Series {
                    name: m.clone(),
                    points: cells
                        .iter()
                        .filter(|c| c.group == g && c.protocol == p && &c.method == m)
                        .map(|c| (x(c), y(c)))
                        .collect(),
                    dashed: m.contains("ICP") && !m.contains("PointNetLK"),
                })
                .collect();
            (
                format!("{}-{}", slug(&g), p.name()),
                Chart {
                    title: format!("{title}: {g}, {} protocol", p.name()),
                    x_label: x_label.into(),
                    y_label: y_label.into(),
                    series,
                    ..Default::default()
                },
            )
        })
        .collect()
}

/// A Markdown table of one value per (row key, method).
pub fn markdown_table(
    cells: &[CellSummary],
    row_label: &str,
    row: impl Fn(&CellSummary) -> String,
    value: impl Fn(&CellSummary) -> String,
) -> String {
    let methods = distinct(cells.iter().map(|c| c.method.clone()));
    let rows = distinct(cells.iter().map(&row));
    let mut s = format!("| {row_label} | {} |\n|", methods.join(" | "));
    for _ in 0..=methods.len() {
        s.push_str("---|");
    }
    s.push('\n');
    for r in rows {
        let vals: Vec<String> = methods
            .iter()
            .map(|m| {
                cells
                    .iter()
                    .find(|c| row(c) == r && &c.method == m)
                    .map_or("–".to_string(), &value)
            })
            .collect();
        let _ = writeln!(s, "| {r} | {} |", vals.join(" | "));
    }
    s
}
