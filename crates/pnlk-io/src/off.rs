//! OFF (ModelNet): `OFF` / counts / vertices / faces, also the broken header `OFF490 518 0`,
//! CRLF line ends, comments, `NOFF` normals, `COFF` colours and stray non-numeric lines (such
//! as a converter's `end_header`) before the first vertex.

use crate::text::{as_text, lines, number};
use crate::{LoadOptions, Location, Raw, ReadError};

const KEYWORDS: [&str; 5] = ["CNOFF", "NCOFF", "NOFF", "COFF", "OFF"];

fn keyword(line: &str) -> Option<(&'static str, &str)> {
    KEYWORDS
        .iter()
        .find_map(|k| line.strip_prefix(k).map(|rest| (*k, rest)))
}

/// Whether a first line is an OFF header (`OFF`, `COFF`, `NOFF`, or `OFF` glued to counts).
pub(crate) fn is_off_header(line: &str) -> bool {
    match keyword(line.trim()) {
        Some((_, rest)) => {
            rest.is_empty() || rest.starts_with(|c: char| c.is_ascii_digit() || c.is_whitespace())
        }
        None => false,
    }
}

fn starts_numeric(l: &str) -> bool {
    l.split_ascii_whitespace()
        .next()
        .is_some_and(|t| t.parse::<f64>().is_ok())
}

pub(crate) fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Raw, ReadError> {
    let text = as_text(bytes)?;
    let mut raw = Raw::new("ascii", opts);
    let mut it = lines(text).filter(|(_, l)| {
        let t = l.trim();
        !t.is_empty() && !t.starts_with('#')
    });
    let (ln, first) = it
        .next()
        .ok_or_else(|| ReadError::new(Location::Line(1), "the file is empty"))?;
    let (kw, rest) = keyword(first.trim()).ok_or_else(|| {
        ReadError::new(
            Location::Line(ln),
            format!("expected `OFF`, found {:?}", first.trim()),
        )
    })?;
    let has_normals = kw.contains('N');
    // The counts follow the keyword on the same line (the ModelNet glitch) or on the next.
    let (cl, counts) = if rest.trim().is_empty() {
        it.next().ok_or_else(|| {
            ReadError::new(
                Location::Line(ln),
                "unexpected end of file: expected the vertex and face counts",
            )
        })?
    } else {
        (ln, rest)
    };
    let c: Vec<&str> = counts.split_ascii_whitespace().collect();
    if c.len() < 2 {
        return Err(ReadError::new(
            Location::Line(cl),
            format!(
                "expected `vertices faces edges` counts, found {:?}",
                counts.trim()
            ),
        ));
    }
    let nv: usize = number(c[0], cl, "a vertex count")?;
    let nf: usize = number(c[1], cl, "a face count")?;
    let remaining = text.len();
    if nv > remaining / 6 || nf > remaining / 2 {
        return Err(ReadError::new(
            Location::Line(cl),
            format!("{nv} vertices and {nf} faces cannot fit in a {remaining}-byte file"),
        ));
    }
    raw.points.reserve(nv);
    let mut normals = Vec::new();
    let mut started = false;
    while raw.points.len() < nv {
        let (l, s) = it.next().ok_or_else(|| {
            ReadError::new(
                Location::Line(cl),
                format!(
                    "unexpected end of file: the header says {nv} vertices, found {}",
                    raw.points.len()
                ),
            )
        })?;
        if !started && !starts_numeric(s) {
            continue; // a stray line such as `end_header` before the data
        }
        started = true;
        let t: Vec<&str> = s.split_ascii_whitespace().collect();
        let need = if has_normals { 6 } else { 3 };
        if t.len() < need {
            return Err(ReadError::new(
                Location::Line(l),
                format!("a vertex needs {need} numbers, found {}", t.len()),
            ));
        }
        let v = |i: usize| number::<f32>(t[i], l, "a coordinate");
        raw.push_point([v(0)?, v(1)?, v(2)?], Location::Line(l))?;
        if has_normals {
            normals.push([v(3)?, v(4)?, v(5)?]);
        }
    }
    let mut idx = Vec::new();
    for _ in 0..nf {
        let (l, s) = it.next().ok_or_else(|| {
            ReadError::new(
                Location::Line(cl),
                format!(
                    "unexpected end of file: the header says {nf} faces, found {}",
                    raw.faces
                ),
            )
        })?;
        let mut t = s.split_ascii_whitespace();
        let k: usize = number(
            t.next().unwrap_or(""),
            l,
            "the number of vertices of a face",
        )?;
        idx.clear();
        for _ in 0..k {
            let tok = t.next().ok_or_else(|| {
                ReadError::new(
                    Location::Line(l),
                    format!("a face of {k} vertices lists fewer indices"),
                )
            })?;
            idx.push(number::<u32>(tok, l, "a vertex index")?);
        }
        if let Some(&bad) = idx.iter().find(|&&i| i as usize >= nv) {
            return Err(ReadError::new(
                Location::Line(l),
                format!("vertex index {bad} is out of range (the file has {nv} vertices)"),
            ));
        }
        raw.push_polygon(&idx);
    }
    if has_normals {
        raw.normals = Some(normals);
    }
    Ok(raw)
}
