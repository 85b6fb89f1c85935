//! What an experiment leaves in its folder, built as an [`EvalReport`] before anything is
//! written: per-trial CSV (also in the reference's 12-column twist form), summaries as CSV and
//! JSON, plots as PNG and SVG, and a Markdown report. [`EvalReport::write`] writes every file
//! atomically.

use super::{CellSummary, Protocol, RunInfo, Trial, summarise};
use crate::LabError;
use crate::plot::{Chart, Series};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Everything an experiment leaves in its folder.
#[derive(Debug, Clone)]
pub struct EvalReport {
    /// The experiment: `angle`, `noise`, `time`, `cost`, `scans`.
    pub name: String,
    /// What was run, as Markdown prose.
    pub description: String,
    /// The results: Markdown tables or a sentence (what the command line prints).
    pub results: String,
    /// Data files: (file name, content).
    pub files: Vec<(String, Vec<u8>)>,
    /// Charts: (file stem, chart), each written as PNG and SVG.
    pub charts: Vec<(String, Chart)>,
}

impl EvalReport {
    /// `report.md`: a title, the description, the results and the charts' PNGs.
    pub fn markdown(&self) -> String {
        let mut md = format!(
            "# pnlk eval {}\n\n{}\n\n{}\n",
            self.name, self.description, self.results
        );
        for (stem, _) in &self.charts {
            let _ = writeln!(md, "![{stem}.png]({stem}.png)\n");
        }
        md
    }

    /// Writes every file, the charts and `report.md` into `dir` (created if absent); returns
    /// the paths written.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, LabError> {
        std::fs::create_dir_all(dir).map_err(|source| pnlk_io::Error::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let mut paths = Vec::new();
        for (name, bytes) in &self.files {
            paths.push(write(dir, name, bytes)?);
        }
        for (stem, chart) in &self.charts {
            paths.push(write(dir, &format!("{stem}.png"), &chart.to_png())?);
            paths.push(write(
                dir,
                &format!("{stem}.svg"),
                chart.to_svg().as_bytes(),
            )?);
        }
        paths.push(write(dir, "report.md", self.markdown().as_bytes())?);
        Ok(paths)
    }
}

/// Writes `bytes` to `dir/name` atomically (`name` may name a subfolder); returns the path.
pub fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf, pnlk_io::Error> {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).map_err(|source| pnlk_io::Error::Io {
            path: parent.to_path_buf(),
            source,
        })?;
    }
    pnlk_io::write_atomic(&p, bytes)?;
    Ok(p)
}

/// `rows` as CSV with a header, for the file `name`.
pub fn csv<T: Serialize>(
    name: &str,
    rows: impl IntoIterator<Item = T>,
) -> Result<Vec<u8>, LabError> {
    pnlk_io::csv_bytes(rows).map_err(LabError::format(name))
}

/// `value` as pretty JSON, for the file `name`.
pub fn json<T: Serialize + ?Sized>(name: &str, value: &T) -> Result<Vec<u8>, LabError> {
    serde_json::to_vec_pretty(value).map_err(LabError::format(name))
}

/// One row of `trials.csv`.
#[derive(Serialize)]
struct TrialRow<'a> {
    group: &'a str,
    method: &'a str,
    protocol: Protocol,
    angle_deg: f64,
    noise: f64,
    trial: usize,
    rotation_error_deg: f64,
    translation_error: f64,
    success: u8,
    seconds: f64,
    confidence: Option<f64>,
    add_s: Option<f64>,
    add_s_success: Option<u8>,
    symmetric: Option<u8>,
    symmetry_aware_success: Option<u8>,
}

/// The per-trial CSV.
pub fn trials_csv(trials: &[Trial], thresholds: (f64, f64)) -> Result<Vec<u8>, LabError> {
    csv(
        "trials.csv",
        trials.iter().map(|t| {
            let e = t.error();
            TrialRow {
                group: &t.group,
                method: &t.method,
                protocol: t.protocol,
                angle_deg: t.angle_deg,
                noise: t.noise,
                trial: t.index,
                rotation_error_deg: e.rotation_deg,
                translation_error: e.translation,
                success: u8::from(e.within(thresholds.0, thresholds.1)),
                seconds: t.seconds,
                confidence: t.confidence,
                add_s: t.add_s,
                add_s_success: t.add_s_success().map(u8::from),
                symmetric: t.symmetric.map(u8::from),
                symmetry_aware_success: t.symmetry_aware_success(thresholds).map(u8::from),
            }
        }),
    )
}

/// A grid experiment's results (angle, noise, scans): its trials, their summaries per cell and
/// the success charts.
pub struct Grid {
    /// Every registration.
    pub trials: Vec<Trial>,
    /// The summaries per (group, method, protocol, angle, noise).
    pub cells: Vec<CellSummary>,
    /// Success against `x`, one chart per group and protocol.
    pub charts: Vec<(String, Chart)>,
}

impl Grid {
    /// Summarises `trials` at `info`'s thresholds and charts success against `x` (`x_label`).
    pub fn new(
        trials: Vec<Trial>,
        info: &RunInfo,
        x_label: &str,
        x: impl Fn(&CellSummary) -> f64 + Copy,
    ) -> Self {
        let cells = summarise(&trials, info.thresholds);
        let charts = success_charts(&cells, info.thresholds, x_label, x);
        Self {
            trials,
            cells,
            charts,
        }
    }

    /// The report: `trials.csv`, `trials_twist.csv`, `summary.csv` and `summary.json` beside
    /// the charts, `tables` as the results, and a description that ends with the success
    /// thresholds, the seed and what each file holds.
    pub fn report(
        self,
        name: &str,
        protocol_text: &str,
        tables: String,
        (thresholds, seed): ((f64, f64), u64),
    ) -> Result<EvalReport, LabError> {
        let description = format!(
            "{protocol_text}\n\nSuccess: rotation error < {}° and translation error < {} (unit box). \
Seed {seed}. pnlk {}.\n\nFiles: `trials.csv` (one row per registration), `trials_twist.csv` (the reference test's 12 \
columns: log of the estimate, then log of igt), `summary.csv` / `summary.json` (per cell: success, mean and median \
errors, Euler-angle RMSE and MAE as in PointNetLK Revisited, time, and success by ADD-S with its median).\n\n\
ADD-S, the symmetry-aware error: the mean distance from each source point moved by the estimate to the nearest \
source point moved by the truth, as a share of the template's largest extent; success by ADD-S: below {} (a \
bottle turned about its axis counts as solved).",
            thresholds.0,
            thresholds.1,
            env!("CARGO_PKG_VERSION"),
            pnlk_geom::metrics::ADD_S_SUCCESS
        );
        let results = match confidence_table(&self.trials, thresholds) {
            Some(c) => format!("{tables}\n{c}"),
            None => tables,
        };
        Ok(EvalReport {
            name: name.into(),
            description,
            results,
            files: vec![
                ("trials.csv".into(), trials_csv(&self.trials, thresholds)?),
                (
                    "trials_twist.csv".into(),
                    twist_csv(&self.trials).into_bytes(),
                ),
                ("summary.csv".into(), csv("summary.csv", &self.cells)?),
                ("summary.json".into(), json("summary.json", &self.cells)?),
            ],
            charts: self.charts,
        })
    }
}

/// The confidence above which a result is called solved in reports.
pub const CONFIDENT: f64 = 0.5;

/// How well the confidence separates successes from failures: per method, the trials at or
/// above [`CONFIDENT`] and below it, and the success rate of each (`None` when no trial has a
/// confidence).
pub fn confidence_table(trials: &[Trial], thresholds: (f64, f64)) -> Option<String> {
    let scored: Vec<(&Trial, f64)> = trials
        .iter()
        .filter_map(|t| t.confidence.map(|c| (t, c)))
        .collect();
    if scored.is_empty() {
        return None;
    }
    let mut out = format!(
        "Confidence ≥ {CONFIDENT} against success, all cells together:\n\n\
| method | trials ≥ {CONFIDENT} | success among them | trials < {CONFIDENT} | success among them |\n|---|---|---|---|---|\n"
    );
    let rate = |v: &[bool]| {
        if v.is_empty() {
            "–".to_string()
        } else {
            format!(
                "{:.0}%",
                100.0 * v.iter().filter(|s| **s).count() as f64 / v.len() as f64
            )
        }
    };
    for method in distinct(scored.iter().map(|(t, _)| t.method.clone())) {
        let (mut high, mut low) = (Vec::new(), Vec::new());
        for (t, c) in scored.iter().filter(|(t, _)| t.method == method) {
            let ok = t.error().within(thresholds.0, thresholds.1);
            if *c >= CONFIDENT {
                high.push(ok);
            } else {
                low.push(ok);
            }
        }
        out.push_str(&format!(
            "| {method} | {} | {} | {} | {} |\n",
            high.len(),
            rate(&high),
            low.len(),
            rate(&low)
        ));
    }
    Some(out)
}

/// Success-rate charts, one per group and protocol; the title states the thresholds.
pub fn success_charts(
    cells: &[CellSummary],
    (max_rotation_deg, max_translation): (f64, f64),
    x_label: &str,
    x: impl Fn(&CellSummary) -> f64 + Copy,
) -> Vec<(String, Chart)> {
    let title =
        format!("Success (rotation < {max_rotation_deg}°, translation < {max_translation})");
    charts_by_group(cells, &title, x_label, "success rate (%)", x, |c| {
        100.0 * c.success_rate
    })
    .into_iter()
    .map(|(s, mut ch)| {
        ch.y_range = Some((0.0, 100.0));
        (format!("success-{s}"), ch)
    })
    .chain(add_s_charts(cells, x_label, x))
    .collect()
}

/// A cell's success rate by one measure, where measured.
type Rate = fn(&CellSummary) -> Option<f64>;

/// Success by ADD-S and the symmetry-aware success against `x`, one chart each per group and
/// protocol, where measured.
fn add_s_charts(
    cells: &[CellSummary],
    x_label: &str,
    x: impl Fn(&CellSummary) -> f64 + Copy,
) -> Vec<(String, Chart)> {
    let add_s_title = format!(
        "Success by ADD-S (< {} of the template's extent; symmetric solutions count)",
        pnlk_geom::metrics::ADD_S_SUCCESS
    );
    let charts: [(&str, String, Rate); 2] = [
        ("add-s", add_s_title, |c| c.add_s_success_rate),
        (
            "symmetry-aware",
            "Success, symmetric shapes by ADD-S, the others by the thresholds".into(),
            |c| c.symmetry_aware_success_rate,
        ),
    ];
    charts
        .into_iter()
        .flat_map(|(name, title, rate)| {
            let measured: Vec<CellSummary> = cells
                .iter()
                .filter(|c| rate(c).is_some())
                .cloned()
                .collect();
            charts_by_group(&measured, &title, x_label, "success rate (%)", x, |c| {
                100.0 * rate(c).unwrap_or(0.0)
            })
            .into_iter()
            .map(move |(s, mut ch)| {
                ch.y_range = Some((0.0, 100.0));
                (format!("success-{name}-{s}"), ch)
            })
        })
        .collect()
}

/// A table cell: the success rate by ADD-S and the median ADD-S (as a share of the
/// template's extent).
pub fn add_s_cell(x: &CellSummary) -> String {
    match (x.add_s_success_rate, x.median_add_s) {
        (Some(r), Some(m)) => format!("{:.0}% ({m:.4})", 100.0 * r),
        _ => "–".into(),
    }
}

/// A table cell: the success rate with symmetric shapes judged by ADD-S, and the share of
/// the trials on symmetric shapes.
fn symmetry_aware_cell(x: &CellSummary) -> String {
    match (x.symmetry_aware_success_rate, x.symmetric_share) {
        (Some(r), Some(s)) => format!("{:.0}% ({:.0}% symmetric)", 100.0 * r, 100.0 * s),
        _ => "–".into(),
    }
}

/// A table cell: the success rate and the median rotation error.
pub fn success_cell(x: &CellSummary) -> String {
    format!(
        "{:.0}% ({:.2}°)",
        100.0 * x.success_rate,
        x.median_rotation_deg
    )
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
                format!("{}-{}", slug(&g), p),
                Chart {
                    title: format!("{title}: {g}, {} protocol", p),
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

/// One success table per group (`## group: success rate (median rotation error)`), rows by
/// angle under the heading `row_label`.
pub fn success_tables_by_group(cells: &[CellSummary], row_label: &str) -> String {
    let mut tables = String::new();
    for g in distinct(cells.iter().map(|x| x.group.clone())) {
        let sub: Vec<CellSummary> = cells.iter().filter(|x| x.group == g).cloned().collect();
        tables.push_str(&group_tables(&sub, &g, row_label, angle_row));
    }
    tables
}

/// A group's tables: success at the thresholds, then where measured success by ADD-S and the
/// symmetry-aware success; rows by `row` under the heading `row_label`.
pub fn group_tables(
    sub: &[CellSummary],
    title: &str,
    row_label: &str,
    row: fn(&CellSummary) -> String,
) -> String {
    let mut tables = format!(
        "## {title}: success rate (median rotation error)\n\n{}\n",
        markdown_table(sub, row_label, row, success_cell)
    );
    if sub.iter().any(|c| c.add_s_success_rate.is_some()) {
        tables.push_str(&format!(
            "### {title}: success by ADD-S < {} (median ADD-S)\n\n{}\n",
            pnlk_geom::metrics::ADD_S_SUCCESS,
            markdown_table(sub, row_label, row, add_s_cell)
        ));
    }
    if sub.iter().any(|c| c.symmetry_aware_success_rate.is_some()) {
        tables.push_str(&format!(
            "### {title}: {SYMMETRY_AWARE_TITLE}\n\n{}\n",
            markdown_table(sub, row_label, row, symmetry_aware_cell)
        ));
    }
    tables
}

fn angle_row(x: &CellSummary) -> String {
    format!("{:.0}°", x.angle_deg)
}

/// The heading of the symmetry-aware success tables.
const SYMMETRY_AWARE_TITLE: &str = "success with symmetric shapes judged by ADD-S, the others \
    by the thresholds (share of trials on symmetric shapes: a rotation of 10° or more lays them \
    on themselves as closely as the identity does)";
