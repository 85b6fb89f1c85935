//! Plain text columns (XYZ, CSV, TXT, PTS): whitespace, comma or semicolon separated.
//!
//! The first three columns are x, y, z unless a header line names the columns (`x,y,z,nx,...`,
//! CloudCompare's `//X,Y,Z`); normals come from columns named `nx ny nz` / `normal_x ...`, or,
//! without a header, from columns 4–6 when every row has them and they are all unit vectors.
//! `#` and `//` comment lines are skipped, and so is a first line holding only a point count.

use crate::text::{as_text, lines, number};
use crate::{LoadOptions, Location, Raw, ReadError};

fn split(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c == ',' || c == ';' || c.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

pub(crate) fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Raw, ReadError> {
    let text = as_text(bytes)?;
    let mut raw = Raw::new("ascii", opts);
    let mut cols = [0usize, 1, 2];
    let mut normal_cols: Option<[usize; 3]> = None;
    let mut header_seen = false;
    let mut first_data = true;
    let mut normals = Vec::new();
    let mut unnamed_normals = true; // candidate columns 4–6 when there is no header
    for (ln, line) in lines(text) {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') || (l.starts_with("//") && header_seen) {
            continue;
        }
        let toks: Vec<&str> = split(l.trim_start_matches("//")).collect();
        if toks.is_empty() {
            continue;
        }
        if first_data && toks.iter().any(|t| t.parse::<f64>().is_err()) {
            if header_seen {
                return Err(ReadError::new(
                    Location::Line(ln),
                    format!("expected numbers, found {l:?}"),
                ));
            }
            // A header naming the columns.
            header_seen = true;
            let names: Vec<String> = toks
                .iter()
                .map(|t| t.trim_matches('"').to_ascii_lowercase())
                .collect();
            let find =
                |cands: &[&str]| cands.iter().find_map(|c| names.iter().position(|n| n == c));
            match (find(&["x"]), find(&["y"]), find(&["z"])) {
                (Some(x), Some(y), Some(z)) => cols = [x, y, z],
                _ => {
                    return Err(ReadError::new(
                        Location::Line(ln),
                        format!("the header {l:?} names no x, y and z columns"),
                    ));
                }
            }
            normal_cols = match (
                find(&["nx", "normal_x"]),
                find(&["ny", "normal_y"]),
                find(&["nz", "normal_z"]),
            ) {
                (Some(a), Some(b), Some(c)) => Some([a, b, c]),
                _ => None,
            };
            unnamed_normals = false;
            continue;
        }
        if first_data && !header_seen && toks.len() == 1 && toks[0].parse::<u64>().is_ok() {
            first_data = false;
            continue; // a PTS-style point count
        }
        first_data = false;
        let need = cols
            .iter()
            .chain(normal_cols.iter().flatten())
            .max()
            .copied()
            .unwrap_or(2)
            + 1;
        if toks.len() < need {
            return Err(ReadError::new(
                Location::Line(ln),
                format!("expected at least {need} columns, found {}", toks.len()),
            ));
        }
        let v = |i: usize| number::<f32>(toks[i], ln, "a number");
        raw.push_point([v(cols[0])?, v(cols[1])?, v(cols[2])?], Location::Line(ln))?;
        if let Some([a, b, c]) = normal_cols {
            normals.push([v(a)?, v(b)?, v(c)?]);
        } else if unnamed_normals {
            let n = if toks.len() >= 6 {
                (v(3), v(4), v(5))
            } else {
                (Ok(f32::NAN), Ok(0.0), Ok(0.0))
            };
            match n {
                (Ok(a), Ok(b), Ok(c)) if ((a * a + b * b + c * c).sqrt() - 1.0).abs() < 1e-3 => {
                    normals.push([a, b, c])
                }
                _ => unnamed_normals = false,
            }
        }
    }
    if normal_cols.is_some() || (unnamed_normals && !normals.is_empty()) {
        raw.normals = Some(normals);
    }
    Ok(raw)
}
