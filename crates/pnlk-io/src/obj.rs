//! Wavefront OBJ: `v` lines give the points and `f` lines the polygons (with `v/vt/vn` forms
//! and negative, relative indices). Other statements are ignored.

use crate::text::{as_text, lines, number};
use crate::{LoadOptions, Location, Raw, ReadError};

pub(crate) fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Raw, ReadError> {
    let text = as_text(bytes)?;
    let mut raw = Raw::new("ascii", opts);
    let mut faces: Vec<(usize, Vec<i64>)> = Vec::new();
    for (ln, line) in lines(text) {
        let mut t = line.split_ascii_whitespace();
        match t.next() {
            Some("v") => {
                let mut c = [0f32; 3];
                for v in &mut c {
                    *v = number(t.next().unwrap_or(""), ln, "a vertex coordinate")?;
                }
                raw.push_point(c, Location::Line(ln))?;
            }
            Some("f") => {
                let mut idx = Vec::new();
                for tok in t {
                    let first = tok.split('/').next().unwrap_or("");
                    idx.push(number::<i64>(first, ln, "a vertex index")?);
                }
                if idx.len() < 3 {
                    return Err(ReadError::new(
                        Location::Line(ln),
                        "a face needs at least 3 vertices",
                    ));
                }
                // Relative indices refer to the vertices read so far.
                let n = raw.points.len() as i64;
                for i in &mut idx {
                    *i = match *i {
                        0 => {
                            return Err(ReadError::new(
                                Location::Line(ln),
                                "vertex index 0 (OBJ indices start at 1)",
                            ));
                        }
                        i if i < 0 => n + i,
                        i => i - 1,
                    };
                }
                faces.push((ln, idx));
            }
            _ => {}
        }
    }
    let n = raw.points.len();
    let mut poly = Vec::new();
    for (ln, idx) in faces {
        poly.clear();
        for i in idx {
            if i < 0 || i as usize >= n {
                return Err(ReadError::new(
                    Location::Line(ln),
                    format!("a face refers to a vertex that does not exist (the file has {n})"),
                ));
            }
            poly.push(i as u32);
        }
        raw.push_polygon(&poly);
    }
    Ok(raw)
}
