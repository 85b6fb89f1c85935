//! STL, ascii and binary. Triangles carry their own copies of the vertices; identical vertices
//! are merged so that the points are the mesh's distinct vertices.

use crate::text::{Bytes, Tokens, as_text, number};
use crate::{LoadOptions, Location, Raw, ReadError};
use std::collections::HashMap;

struct Dedup {
    map: HashMap<[u32; 3], u32>,
}

impl Dedup {
    fn index(&mut self, raw: &mut Raw, p: [f32; 3], at: Location) -> Result<u32, ReadError> {
        // +0.0 and −0.0 are one point.
        let key = p.map(|v| if v == 0.0 { 0 } else { v.to_bits() });
        if let Some(&i) = self.map.get(&key) {
            return Ok(i);
        }
        let i = raw.points.len() as u32;
        raw.push_point(p, at)?;
        self.map.insert(key, i);
        Ok(i)
    }
}

pub(crate) fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Raw, ReadError> {
    let binary_size = |n: usize| n.checked_mul(50).and_then(|b| b.checked_add(84));
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if binary_size(n) == Some(bytes.len()) {
            return read_binary(bytes, n, opts);
        }
        if !bytes.starts_with(b"solid") {
            return Err(ReadError::new(
                Location::Byte(80),
                format!(
                    "a binary STL of {n} triangles must be {} bytes long, the file has {}",
                    84 + 50 * n as u128,
                    bytes.len()
                ),
            ));
        }
    }
    read_ascii(bytes, opts)
}

fn read_binary(bytes: &[u8], n: usize, opts: &LoadOptions) -> Result<Raw, ReadError> {
    let mut raw = Raw::new("binary", opts);
    let mut d = Dedup {
        map: HashMap::new(),
    };
    let mut b = Bytes::new(&bytes[84..], 84);
    for _ in 0..n {
        let rec = b.take(50, "a triangle")?;
        let at = Location::Byte(b.base + b.pos - 50);
        let f = |k: usize| {
            f32::from_le_bytes([rec[4 * k], rec[4 * k + 1], rec[4 * k + 2], rec[4 * k + 3]])
        };
        let mut t = [0u32; 3];
        for (v, slot) in t.iter_mut().enumerate() {
            *slot = d.index(&mut raw, [f(3 + 3 * v), f(4 + 3 * v), f(5 + 3 * v)], at)?;
        }
        raw.push_polygon(&t);
    }
    Ok(raw)
}

fn read_ascii(bytes: &[u8], opts: &LoadOptions) -> Result<Raw, ReadError> {
    let text = as_text(bytes)?;
    let mut raw = Raw::new("ascii", opts);
    let mut d = Dedup {
        map: HashMap::new(),
    };
    let mut t = Tokens::new(text, 1);
    if t.next() != Some("solid") {
        return Err(ReadError::new(
            Location::Line(1),
            "an ascii STL must start with `solid`",
        ));
    }
    let mut tri = Vec::with_capacity(3);
    let mut closed = false;
    while let Some(tok) = t.next() {
        match tok {
            "vertex" => {
                let ln = t.line();
                let mut p = [0f32; 3];
                for v in &mut p {
                    let s = t.expect("a vertex coordinate")?;
                    *v = number(s, t.line(), "a vertex coordinate")?;
                }
                tri.push(d.index(&mut raw, p, Location::Line(ln))?);
            }
            "endloop" => {
                if tri.len() < 3 {
                    return Err(ReadError::new(
                        Location::Line(t.line()),
                        format!("a facet with {} vertices", tri.len()),
                    ));
                }
                raw.push_polygon(&tri);
                tri.clear();
            }
            "endsolid" => {
                closed = true;
                break;
            }
            _ => {}
        }
    }
    if !closed {
        return Err(ReadError::new(
            Location::Line(t.line()),
            "unexpected end of file: no `endsolid`",
        ));
    }
    Ok(raw)
}
