//! PCD (PCL): ascii, binary and binary_compressed (LZF, fields stored one after another).

use crate::text::{Bytes, as_text, lines, number};
use crate::{LoadOptions, Location, Raw, ReadError};

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    ty: u8,
    count: usize,
    /// Byte offset of the field within a binary point record.
    offset: usize,
}

impl Field {
    fn decode(&self, b: &[u8]) -> Option<f64> {
        let b = b.get(..self.size)?;
        Some(match (self.ty, self.size) {
            (b'F', 4) => f32::from_le_bytes(b[..4].try_into().ok()?) as f64,
            (b'F', 8) => f64::from_le_bytes(b[..8].try_into().ok()?),
            (b'I', 1) => b[0] as i8 as f64,
            (b'U', 1) => b[0] as f64,
            (b'I', 2) => i16::from_le_bytes(b[..2].try_into().ok()?) as f64,
            (b'U', 2) => u16::from_le_bytes(b[..2].try_into().ok()?) as f64,
            (b'I', 4) => i32::from_le_bytes(b[..4].try_into().ok()?) as f64,
            (b'U', 4) => u32::from_le_bytes(b[..4].try_into().ok()?) as f64,
            (b'I', 8) => i64::from_le_bytes(b[..8].try_into().ok()?) as f64,
            (b'U', 8) => u64::from_le_bytes(b[..8].try_into().ok()?) as f64,
            _ => return None,
        })
    }
}

pub(crate) fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Raw, ReadError> {
    // Header: text lines up to and including `DATA ...`.
    let mut pos = 0;
    let mut line_no = 0;
    let mut fields: Vec<String> = Vec::new();
    let mut sizes: Vec<usize> = Vec::new();
    let mut types: Vec<u8> = Vec::new();
    let mut counts: Option<Vec<usize>> = None;
    let (mut width, mut height, mut points): (Option<usize>, usize, Option<usize>) =
        (None, 1, None);
    let mut data: Option<(String, usize)> = None;
    while pos < bytes.len() {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| pos + i);
        line_no += 1;
        let text = as_text(&bytes[pos..end])
            .map_err(|_| ReadError::new(Location::Line(line_no), "the header is not text"))?;
        let next = (end + 1).min(bytes.len());
        let text = text.trim();
        let at = Location::Line(line_no);
        pos = next;
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let mut t = text.split_ascii_whitespace();
        let key = t.next().unwrap_or("");
        let rest: Vec<&str> = t.collect();
        let one = |what: &str| -> Result<usize, ReadError> {
            let v = rest
                .first()
                .ok_or_else(|| ReadError::new(at, format!("`{key}` needs {what}")))?;
            number(v, line_no, what)
        };
        match key {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" => fields = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => {
                sizes = rest
                    .iter()
                    .map(|s| number(s, line_no, "a field size"))
                    .collect::<Result<_, _>>()?
            }
            "TYPE" => {
                types = rest
                    .iter()
                    .map(|s| match *s {
                        "F" | "I" | "U" => Ok(s.as_bytes()[0]),
                        _ => Err(ReadError::new(
                            at,
                            format!("unknown field type {s:?} (expected F, I or U)"),
                        )),
                    })
                    .collect::<Result<_, _>>()?
            }
            "COUNT" => {
                counts = Some(
                    rest.iter()
                        .map(|s| number(s, line_no, "a field count"))
                        .collect::<Result<_, _>>()?,
                )
            }
            "WIDTH" => width = Some(one("a width")?),
            "HEIGHT" => height = one("a height")?,
            "POINTS" => points = Some(one("a point count")?),
            "DATA" => {
                let kind = rest.first().copied().unwrap_or("");
                data = Some((kind.to_string(), next));
                break;
            }
            other => {
                return Err(ReadError::new(
                    at,
                    format!("unknown header keyword {other:?}"),
                ));
            }
        }
    }
    let (kind, data_start) = data.ok_or_else(|| {
        ReadError::new(
            Location::Line(line_no.max(1)),
            "the header has no `DATA` line",
        )
    })?;
    let n_fields = fields.len();
    if n_fields == 0 {
        return Err(ReadError::new(Location::None, "the header has no `FIELDS`"));
    }
    let counts = counts.unwrap_or_else(|| vec![1; n_fields]);
    if sizes.len() != n_fields || types.len() != n_fields || counts.len() != n_fields {
        return Err(ReadError::new(
            Location::None,
            format!(
                "FIELDS has {n_fields} entries but SIZE has {}, TYPE {} and COUNT {}",
                sizes.len(),
                types.len(),
                counts.len()
            ),
        ));
    }
    let mut offset = 0usize;
    let mut fs = Vec::with_capacity(n_fields);
    for i in 0..n_fields {
        let f = Field {
            name: fields[i].clone(),
            size: sizes[i],
            ty: types[i],
            count: counts[i],
            offset,
        };
        if f.decode(&[0u8; 8]).is_none() {
            return Err(ReadError::new(
                Location::None,
                format!(
                    "field `{}` has an unsupported type {}{}",
                    f.name, f.ty as char, f.size
                ),
            ));
        }
        offset = f
            .size
            .checked_mul(f.count)
            .and_then(|s| offset.checked_add(s))
            .ok_or_else(|| ReadError::new(Location::None, "field sizes overflow"))?;
        fs.push(f);
    }
    let stride = offset;
    let n = match (points, width) {
        (Some(p), _) => p,
        (None, Some(w)) => w
            .checked_mul(height)
            .ok_or_else(|| ReadError::new(Location::None, "WIDTH × HEIGHT overflows"))?,
        (None, None) => {
            return Err(ReadError::new(
                Location::None,
                "the header gives neither POINTS nor WIDTH",
            ));
        }
    };
    let pick = |names: &[&str]| {
        names
            .iter()
            .find_map(|nm| fs.iter().position(|f| f.name == *nm))
    };
    let (x, y, z) = match (pick(&["x"]), pick(&["y"]), pick(&["z"])) {
        (Some(x), Some(y), Some(z)) => (x, y, z),
        _ => {
            return Err(ReadError::new(
                Location::None,
                "the fields lack `x`, `y` or `z`",
            ));
        }
    };
    let normals = match (
        pick(&["normal_x", "nx"]),
        pick(&["normal_y", "ny"]),
        pick(&["normal_z", "nz"]),
    ) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    for i in [x, y, z].into_iter().chain(normals.into_iter().flatten()) {
        if fs[i].count == 0 {
            return Err(ReadError::new(
                Location::None,
                format!("field `{}` has COUNT 0", fs[i].name),
            ));
        }
    }
    let body = &bytes[data_start..];
    let mut raw;
    let mut ns = Vec::new();
    match kind.as_str() {
        "ascii" => {
            raw = Raw::new("ascii", opts);
            // Column of each field's first value.
            let mut col = Vec::with_capacity(n_fields);
            let mut c = 0;
            for f in &fs {
                col.push(c);
                c += f.count;
            }
            let text = as_text(body).map_err(|e| {
                ReadError::new(
                    Location::Byte(
                        data_start
                            + match e.at {
                                Location::Byte(b) => b,
                                _ => 0,
                            },
                    ),
                    e.message,
                )
            })?;
            for (ln, l) in lines(text) {
                if raw.points.len() == n {
                    break;
                }
                let ln = ln + line_no;
                let toks: Vec<&str> = l.split_ascii_whitespace().collect();
                if toks.is_empty() {
                    continue;
                }
                if toks.len() < c {
                    return Err(ReadError::new(
                        Location::Line(ln),
                        format!("expected {c} values, found {}", toks.len()),
                    ));
                }
                let v = |i: usize| -> Result<f32, ReadError> {
                    number::<f32>(toks[col[i]], ln, "a number")
                };
                raw.push_point([v(x)?, v(y)?, v(z)?], Location::Line(ln))?;
                if let Some([a, b, cc]) = normals {
                    ns.push([v(a)?, v(b)?, v(cc)?]);
                }
            }
            if raw.points.len() < n {
                return Err(ReadError::new(
                    Location::None,
                    format!(
                        "the header says {n} points, the data has {}",
                        raw.points.len()
                    ),
                ));
            }
        }
        "binary" => {
            raw = Raw::new("binary", opts);
            let need = n
                .checked_mul(stride)
                .filter(|&b| b <= body.len())
                .ok_or_else(|| {
                    ReadError::new(
                        Location::Byte(data_start),
                        format!(
                            "{n} points of {stride} bytes need more than the {} bytes the file has",
                            body.len()
                        ),
                    )
                })?;
            let body = &body[..need];
            let get = |rec: &[u8], i: usize| {
                fs[i].decode(&rec[fs[i].offset..]).unwrap_or(f64::NAN) as f32
            };
            if stride == 0 && n > 0 {
                return Err(ReadError::new(Location::None, "the fields have zero size"));
            }
            for (k, rec) in body.chunks_exact(stride.max(1)).enumerate() {
                raw.push_point(
                    [get(rec, x), get(rec, y), get(rec, z)],
                    Location::Byte(data_start + k * stride),
                )?;
                if let Some([a, b, c]) = normals {
                    ns.push([get(rec, a), get(rec, b), get(rec, c)]);
                }
            }
        }
        "binary_compressed" => {
            raw = Raw::new("binary_compressed", opts);
            let mut b = Bytes::new(body, data_start);
            let csize = u32::from_le_bytes(
                b.take(4, "the compressed size")?
                    .try_into()
                    .unwrap_or([0; 4]),
            ) as usize;
            let usize_ = u32::from_le_bytes(
                b.take(4, "the uncompressed size")?
                    .try_into()
                    .unwrap_or([0; 4]),
            ) as usize;
            let expect = n
                .checked_mul(stride)
                .ok_or_else(|| ReadError::new(Location::None, "POINTS × point size overflows"))?;
            if usize_ != expect {
                return Err(ReadError::new(
                    Location::Byte(data_start + 4),
                    format!(
                        "the uncompressed size is {usize_} bytes, but {n} points of {stride} bytes need {expect}"
                    ),
                ));
            }
            let at = b.at();
            let comp = b.take(csize, "the compressed data")?;
            let data = crate::lzf::decompress(comp, usize_)
                .map_err(|m| ReadError::new(at, format!("LZF data: {m}")))?;
            // Field-major: all values of field 0, then of field 1, ...
            let mut start = Vec::with_capacity(n_fields);
            let mut s = 0;
            for f in &fs {
                start.push(s);
                s += n * f.size * f.count;
            }
            let get = |i: usize, k: usize| {
                let f = &fs[i];
                let o = start[i] + k * f.size * f.count;
                f.decode(&data[o..o + f.size]).unwrap_or(f64::NAN) as f32
            };
            for k in 0..n {
                raw.push_point(
                    [get(x, k), get(y, k), get(z, k)],
                    Location::Byte(data_start + 8),
                )
                .map_err(|e| {
                    ReadError::new(e.at, format!("{} (in the compressed data)", e.message))
                })?;
                if let Some([a, bb, c]) = normals {
                    ns.push([get(a, k), get(bb, k), get(c, k)]);
                }
            }
        }
        other => {
            return Err(ReadError::new(
                Location::Line(line_no),
                format!(
                    "unknown DATA kind {other:?} (expected ascii, binary or binary_compressed)"
                ),
            ));
        }
    }
    if normals.is_some() {
        raw.normals = Some(ns);
    }
    Ok(raw)
}
