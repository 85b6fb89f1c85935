//! Success rates and error summaries over many registrations, and their text tables.

use pnlk_geom::metrics::PoseError;

/// The paper's success thresholds: rotation error below 5°, translation error below 0.01 (unit box).
pub const PAPER_THRESHOLDS: (f64, f64) = (5.0, 0.01);

/// A summary of registration errors for one setting (one angle, one method).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Number of registrations.
    pub count: usize,
    /// The fraction within the thresholds.
    pub success_rate: f64,
    /// Median rotation error, degrees.
    pub median_rotation_deg: f64,
    /// Median translation error.
    pub median_translation: f64,
    /// Mean rotation error, degrees.
    pub mean_rotation_deg: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

impl Summary {
    /// Summarises errors at the given thresholds (rotation degrees, translation).
    pub fn of(errors: &[PoseError], thresholds: (f64, f64)) -> Self {
        let n = errors.len();
        let ok = errors
            .iter()
            .filter(|e| e.within(thresholds.0, thresholds.1))
            .count();
        Summary {
            count: n,
            success_rate: if n == 0 {
                f64::NAN
            } else {
                ok as f64 / n as f64
            },
            median_rotation_deg: median(errors.iter().map(|e| e.rotation_deg).collect()),
            median_translation: median(errors.iter().map(|e| e.translation).collect()),
            mean_rotation_deg: errors.iter().map(|e| e.rotation_deg).sum::<f64>() / n.max(1) as f64,
        }
    }
}

/// A plain text table with a header row, columns padded to their widest cell.
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut w: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (i, c) in r.iter().enumerate() {
            if i < w.len() {
                w[i] = w[i].max(c.chars().count());
            }
        }
    }
    let line = |cells: Vec<String>| -> String {
        let s: Vec<String> = cells
            .iter()
            .enumerate()
            .map(|(i, c)| format!("{c:>width$}", width = w[i.min(w.len() - 1)]))
            .collect();
        s.join("  ").trim_end().to_string() + "\n"
    };
    let mut out = line(header.iter().map(|s| s.to_string()).collect());
    out += &line(w.iter().map(|&n| "-".repeat(n)).collect());
    for r in rows {
        out += &line(r.clone());
    }
    out
}
