//! 4×4 transforms as text, JSON and `.npy`, and the reference's twist CSV rows.
//!
//! Text: 4 rows of 4 numbers (or 3 rows, the last row `0 0 0 1` implied), separated by spaces
//! or commas. JSON: a bare array of 4 rows, or an object with a `"transform"` key as
//! `pnlk register --json` prints, so one command's output is the next one's `--init`.

use crate::text::{as_text, lines};
use crate::{Error, Location, ReadError, write_atomic};
use nalgebra::{Matrix4, Vector3};
use pnlk_geom::{Se3, Twist};
use std::path::Path;

/// Reads a transform from a text, JSON or `.npy` file (chosen by content).
pub fn read_transform(path: &Path) -> Result<Se3, Error> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_transform(&bytes).map_err(|e| Error::Read {
        path: path.to_path_buf(),
        format: "transform",
        source: e,
    })
}

/// Parses a transform from the bytes of a text, JSON or `.npy` file.
pub fn parse_transform(bytes: &[u8]) -> Result<Se3, ReadError> {
    let m = if bytes.starts_with(b"\x93NUMPY") {
        let a = crate::npy::parse(bytes)?;
        if a.shape != [4, 4] {
            return Err(ReadError::new(
                Location::None,
                format!("expected a 4×4 array, found shape {:?}", a.shape),
            ));
        }
        Matrix4::from_row_slice(&a.data)
    } else {
        let text = as_text(bytes)?;
        let t = text.trim_start();
        if t.starts_with('[') || t.starts_with('{') {
            parse_json(t)?
        } else {
            parse_text(text)?
        }
    };
    Se3::from_matrix(&m).map_err(|e| ReadError::new(Location::None, e.to_string()))
}

fn parse_text(text: &str) -> Result<Matrix4<f64>, ReadError> {
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (ln, line) in lines(text) {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let row = numbers(l, ln)?;
        if row.is_empty() {
            continue;
        }
        if row.len() != 4 {
            return Err(ReadError::new(
                Location::Line(ln),
                format!(
                    "a row of a 4×4 transform needs 4 numbers, found {}",
                    row.len()
                ),
            ));
        }
        rows.push(row);
    }
    match rows.len() {
        3 => rows.push(vec![0.0, 0.0, 0.0, 1.0]),
        4 => {}
        n => {
            return Err(ReadError::new(
                Location::None,
                format!("expected 4 rows of 4 numbers, found {n} rows"),
            ));
        }
    }
    Ok(Matrix4::from_fn(|i, j| rows[i][j]))
}

fn parse_json(text: &str) -> Result<Matrix4<f64>, ReadError> {
    let v: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| ReadError::new(Location::Line(e.line()), format!("invalid JSON: {e}")))?;
    let m = match &v {
        serde_json::Value::Object(o) => o.get("transform").ok_or_else(|| {
            ReadError::new(Location::None, "the JSON object has no \"transform\" key")
        })?,
        other => other,
    };
    let bad = || ReadError::new(Location::None, "\"transform\" must be 4 rows of 4 numbers");
    let rows = m.as_array().ok_or_else(bad)?;
    let flat: Vec<f64> = if rows.len() == 16 {
        rows.iter()
            .map(|x| x.as_f64().ok_or_else(bad))
            .collect::<Result<_, _>>()?
    } else if rows.len() == 4 {
        let mut f = Vec::with_capacity(16);
        for r in rows {
            let r = r.as_array().filter(|r| r.len() == 4).ok_or_else(bad)?;
            for x in r {
                f.push(x.as_f64().ok_or_else(bad)?);
            }
        }
        f
    } else {
        return Err(bad());
    };
    Ok(Matrix4::from_row_slice(&flat))
}

/// The transform as JSON rows, `[[r00, r01, r02, t0], ..., [0, 0, 0, 1]]`.
pub fn to_json_rows(g: &Se3) -> serde_json::Value {
    serde_json::Value::from(g.to_rows().iter().map(|r| r.to_vec()).collect::<Vec<_>>())
}

/// The transform as text: 4 rows of 4 numbers, full precision.
pub fn to_text(g: &Se3) -> String {
    g.to_rows()
        .iter()
        .map(|r| format!("{:?} {:?} {:?} {:?}\n", r[0], r[1], r[2], r[3]))
        .collect()
}

/// Writes a transform atomically: JSON (`{"transform": rows}`) for `.json`, text otherwise.
pub fn write_transform(path: &Path, g: &Se3) -> Result<(), Error> {
    let is_json = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let body = if is_json {
        let v = serde_json::json!({ "transform": to_json_rows(g) });
        serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
    } else {
        to_text(g)
    };
    write_atomic(path, body.as_bytes())
}

/// How a 6-number row of a perturbation file is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowFormat {
    /// A twist `ξ = (ω, v)`, applied as `exp(ξ)` (Revisited's `gt_poses.csv`).
    Twist,
    /// A rotation vector and a translation `(ω, t)`, `R = exp(ω)` (the original's `--format wt`).
    RotationTranslation,
}

impl RowFormat {
    /// The transform a row stands for.
    pub fn to_se3(self, row: &[f64; 6]) -> Se3 {
        match self {
            RowFormat::Twist => Se3::exp(&Twist::from_row_slice(row)),
            RowFormat::RotationTranslation => Se3::from_rotation_vector_translation(
                &Vector3::new(row[0], row[1], row[2]),
                &Vector3::new(row[3], row[4], row[5]),
            ),
        }
    }

    /// The row that stands for a transform (the inverse of [`RowFormat::to_se3`]).
    pub fn from_se3(self, g: &Se3) -> [f64; 6] {
        match self {
            RowFormat::Twist => {
                let x = g.log();
                std::array::from_fn(|i| x[i])
            }
            RowFormat::RotationTranslation => {
                let w = pnlk_geom::so3::log(&g.rotation);
                let t = g.translation;
                [w.x, w.y, w.z, t.x, t.y, t.z]
            }
        }
    }
}

/// Reads a CSV of 6-number rows (no header), as the reference's perturbation files.
pub fn read_rows(path: &Path) -> Result<Vec<[f64; 6]>, Error> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_rows(&bytes).map_err(|e| Error::Read {
        path: path.to_path_buf(),
        format: "csv",
        source: e,
    })
}

/// Parses 6-number rows.
pub fn parse_rows(bytes: &[u8]) -> Result<Vec<[f64; 6]>, ReadError> {
    let text = as_text(bytes)?;
    let mut out = Vec::new();
    for (ln, line) in lines(text) {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let v = numbers(l, ln)?;
        let row: [f64; 6] = v.try_into().map_err(|v: Vec<f64>| {
            ReadError::new(
                Location::Line(ln),
                format!("expected 6 numbers, found {}", v.len()),
            )
        })?;
        if row.iter().any(|x| !x.is_finite()) {
            return Err(ReadError::new(Location::Line(ln), "a non-finite number"));
        }
        out.push(row);
    }
    Ok(out)
}

/// Writes 6-number rows as CSV, atomically.
pub fn write_rows(path: &Path, rows: &[[f64; 6]]) -> Result<(), Error> {
    let s: String = rows
        .iter()
        .map(|r| {
            r.iter()
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
                .join(",")
                + "\n"
        })
        .collect();
    write_atomic(path, s.as_bytes())
}

/// The numbers of a line, separated by spaces, commas, semicolons or brackets.
fn numbers(line: &str, ln: usize) -> Result<Vec<f64>, ReadError> {
    line.split(|c: char| c == ',' || c.is_ascii_whitespace() || c == '[' || c == ']' || c == ';')
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<f64>().map_err(|_| {
                ReadError::new(
                    Location::Line(ln),
                    format!("expected a number, found {s:?}"),
                )
            })
        })
        .collect()
}
