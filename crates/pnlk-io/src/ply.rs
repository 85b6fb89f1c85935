//! PLY: ascii, binary little endian and binary big endian, any elements and properties.
//!
//! The `vertex` element gives the points (`x y z`, normals from `nx ny nz` or
//! `normal_x normal_y normal_z`), the `face` element the polygons; every other element (such as
//! the Stanford scans' `range_grid`) is parsed and skipped.

use crate::text::{Bytes, Tokens, as_text, lines, number};

use crate::{LoadOptions, Location, Raw, ReadError};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().unwrap_or([0; $n]);
                (if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 => get!(f32, 4),
            Scalar::F64 => get!(f64, 8),
        }
    }
}

#[derive(Debug, Clone)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
    line: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    data_start: usize,
    lines: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, ReadError> {
    // The header is text up to and including the line `end_header`.
    let mut end = None;
    let mut pos = 0;
    let mut n_lines = 0;
    while pos < bytes.len() {
        let nl = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|i| pos + i);
        let line_end = nl.unwrap_or(bytes.len());
        n_lines += 1;
        let line = &bytes[pos..line_end];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.trim_ascii() == b"end_header" {
            end = Some((pos, nl.map_or(bytes.len(), |i| i + 1)));
            break;
        }
        pos = line_end + 1;
    }
    let (header_end, data_start) = end.ok_or_else(|| {
        ReadError::new(
            Location::Line(n_lines.max(1)),
            "the header has no `end_header` line",
        )
    })?;
    let text = as_text(&bytes[..header_end])?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (ln, line) in lines(text) {
        let mut t = line.split_ascii_whitespace();
        let Some(key) = t.next() else { continue };
        let at = Location::Line(ln);
        match key {
            "ply" if ln == 1 => {}
            _ if ln == 1 => return Err(ReadError::new(at, "a PLY file must start with `ply`")),
            "format" => {
                encoding = Some(match t.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLe,
                    Some("binary_big_endian") => Encoding::BinaryBe,
                    other => {
                        return Err(ReadError::new(
                            at,
                            format!("unknown PLY format {:?}", other.unwrap_or("")),
                        ));
                    }
                })
            }
            "comment" | "obj_info" => {}
            "element" => {
                let name = t
                    .next()
                    .ok_or_else(|| ReadError::new(at, "`element` without a name"))?;
                let count = t
                    .next()
                    .ok_or_else(|| ReadError::new(at, "`element` without a count"))?;
                let count: usize = number(count, ln, "an element count")?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                    line: ln,
                });
            }
            "property" => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| ReadError::new(at, "`property` before any `element`"))?;
                let ty = t
                    .next()
                    .ok_or_else(|| ReadError::new(at, "`property` without a type"))?;
                let scalar = |s: Option<&str>| {
                    let s = s.unwrap_or("");
                    Scalar::parse(s)
                        .ok_or_else(|| ReadError::new(at, format!("unknown property type {s:?}")))
                };
                let kind = if ty == "list" {
                    let count = scalar(t.next())?;
                    if !count.is_integer() {
                        return Err(ReadError::new(at, "a list count must have an integer type"));
                    }
                    Kind::List {
                        count,
                        item: scalar(t.next())?,
                    }
                } else {
                    Kind::Scalar(scalar(Some(ty))?)
                };
                let name = t
                    .next()
                    .ok_or_else(|| ReadError::new(at, "`property` without a name"))?;
                el.props.push(Property {
                    name: name.to_string(),
                    kind,
                });
            }
            "end_header" => {}
            other => {
                return Err(ReadError::new(
                    at,
                    format!("unknown header keyword {other:?}"),
                ));
            }
        }
    }
    let encoding = encoding
        .ok_or_else(|| ReadError::new(Location::Line(1), "the header has no `format` line"))?;
    Ok(Header {
        encoding,
        elements,
        data_start,
        lines: n_lines,
    })
}

/// Reads the values of the body, one at a time.
trait Values {
    /// The next value, of property `prop` (named in messages).
    fn value(&mut self, s: Scalar, prop: &str) -> Result<f64, ReadError>;
    fn at(&self) -> Location;
    fn remaining(&self) -> usize;
    /// The fewest bytes one value of this type takes.
    fn min_size(&self, s: Scalar) -> usize;
}

struct Ascii<'a>(Tokens<'a>);

impl Values for Ascii<'_> {
    fn value(&mut self, s: Scalar, prop: &str) -> Result<f64, ReadError> {
        let Some(tok) = self.0.next() else {
            return Err(ReadError::new(
                self.at(),
                format!("unexpected end of file: expected property `{prop}`"),
            ));
        };
        let parsed = tok
            .parse::<f64>()
            .ok()
            .filter(|v| !s.is_integer() || v.fract() == 0.0);
        parsed.ok_or_else(|| {
            ReadError::new(
                self.at(),
                format!("property `{prop}`: expected a number, found {tok:?}"),
            )
        })
    }
    fn at(&self) -> Location {
        Location::Line(self.0.line())
    }
    fn remaining(&self) -> usize {
        usize::MAX
    }
    fn min_size(&self, _: Scalar) -> usize {
        0
    }
}

struct Binary<'a> {
    bytes: Bytes<'a>,
    big: bool,
}

impl Values for Binary<'_> {
    fn value(&mut self, s: Scalar, prop: &str) -> Result<f64, ReadError> {
        if self.bytes.remaining() < s.size() {
            return Err(ReadError::new(
                self.at(),
                format!("unexpected end of file reading property `{prop}`"),
            ));
        }
        let b = self.bytes.take(s.size(), prop)?;
        Ok(s.decode(b, self.big))
    }
    fn at(&self) -> Location {
        self.bytes.at()
    }
    fn remaining(&self) -> usize {
        self.bytes.remaining()
    }
    fn min_size(&self, s: Scalar) -> usize {
        s.size()
    }
}

fn find(props: &[Property], names: &[&str]) -> Option<usize> {
    names.iter().find_map(|n| {
        props
            .iter()
            .position(|p| p.name == *n && matches!(p.kind, Kind::Scalar(_)))
    })
}

fn read_body(h: &Header, src: &mut dyn Values, raw: &mut Raw) -> Result<(), ReadError> {
    let mut seen_vertex = false;
    for el in &h.elements {
        let is_vertex = el.name == "vertex" && !seen_vertex;
        let is_face = el.name == "face";
        if is_vertex {
            seen_vertex = true;
        }
        if el.props.is_empty() || el.count == 0 {
            continue;
        }
        let row_min: usize = el
            .props
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => src.min_size(s),
                Kind::List { count, .. } => src.min_size(count),
            })
            .sum();
        if row_min > 0 && el.count > src.remaining() / row_min {
            return Err(ReadError::new(
                src.at(),
                format!(
                    "element `{}` (header line {}) declares {} rows of at least {row_min} bytes, but only {} bytes remain",
                    el.name,
                    el.line,
                    el.count,
                    src.remaining()
                ),
            ));
        }
        let xyz = if is_vertex {
            match (
                find(&el.props, &["x"]),
                find(&el.props, &["y"]),
                find(&el.props, &["z"]),
            ) {
                (Some(x), Some(y), Some(z)) => Some([x, y, z]),
                _ => {
                    return Err(ReadError::new(
                        Location::Line(el.line),
                        "the `vertex` element lacks an `x`, `y` or `z` property",
                    ));
                }
            }
        } else {
            None
        };
        let nxyz = if is_vertex {
            let n = |a: &str, b: &str| find(&el.props, &[a, b]);
            match (
                n("nx", "normal_x"),
                n("ny", "normal_y"),
                n("nz", "normal_z"),
            ) {
                (Some(x), Some(y), Some(z)) => Some([x, y, z]),
                _ => None,
            }
        } else {
            None
        };
        let index_list = if is_face {
            el.props
                .iter()
                .position(|p| {
                    matches!(p.kind, Kind::List { .. })
                        && (p.name == "vertex_indices" || p.name == "vertex_index")
                })
                .or_else(|| {
                    el.props
                        .iter()
                        .position(|p| matches!(p.kind, Kind::List { .. }))
                })
        } else {
            None
        };
        let mut normals = Vec::new();
        let mut row = vec![0.0f64; el.props.len()];
        let mut poly: Vec<u32> = Vec::new();
        for _ in 0..el.count {
            let at = src.at();
            for (k, p) in el.props.iter().enumerate() {
                match p.kind {
                    Kind::Scalar(s) => row[k] = src.value(s, &p.name)?,
                    Kind::List { count, item } => {
                        let n = src.value(count, &p.name)?;
                        if !(n >= 0.0 && n.fract() == 0.0) {
                            return Err(ReadError::new(
                                src.at(),
                                format!("list `{}` has a bad count {n}", p.name),
                            ));
                        }
                        let n = n as usize;
                        if n > 0
                            && src.min_size(item) > 0
                            && n > src.remaining() / src.min_size(item)
                        {
                            return Err(ReadError::new(
                                src.at(),
                                format!(
                                    "list `{}` claims {n} items, more than the file holds",
                                    p.name
                                ),
                            ));
                        }
                        let collect = index_list == Some(k);
                        if collect {
                            poly.clear();
                        }
                        for _ in 0..n {
                            let v = src.value(item, &p.name)?;
                            if collect {
                                if !(v >= 0.0 && v <= u32::MAX as f64 && v.fract() == 0.0) {
                                    return Err(ReadError::new(
                                        src.at(),
                                        format!("bad vertex index {v} in a face"),
                                    ));
                                }
                                poly.push(v as u32);
                            }
                        }
                    }
                }
            }
            if let Some([x, y, z]) = xyz {
                raw.push_point([row[x] as f32, row[y] as f32, row[z] as f32], at)?;
            }
            if let Some([x, y, z]) = nxyz {
                normals.push([row[x] as f32, row[y] as f32, row[z] as f32]);
            }
            if index_list.is_some() {
                raw.push_polygon(&poly);
            }
        }
        if nxyz.is_some() {
            raw.normals = Some(normals);
        }
    }
    if !seen_vertex {
        return Err(ReadError::new(
            Location::None,
            "the file has no `vertex` element",
        ));
    }
    Ok(())
}

pub(crate) fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Raw, ReadError> {
    let h = parse_header(bytes)?;
    let body = &bytes[h.data_start..];
    match h.encoding {
        Encoding::Ascii => {
            let mut raw = Raw::new("ascii", opts);
            let text = as_text(body).map_err(|e| match e.at {
                Location::Byte(b) => ReadError::new(Location::Byte(b + h.data_start), e.message),
                _ => e,
            })?;
            let mut src = Ascii(Tokens::new(text, h.lines + 1));
            read_body(&h, &mut src, &mut raw)?;
            Ok(raw)
        }
        Encoding::BinaryLe | Encoding::BinaryBe => {
            let big = h.encoding == Encoding::BinaryBe;
            let mut raw = Raw::new(
                if big {
                    "binary_big_endian"
                } else {
                    "binary_little_endian"
                },
                opts,
            );
            let mut src = Binary {
                bytes: Bytes::new(body, h.data_start),
                big,
            };
            read_body(&h, &mut src, &mut raw)?;
            Ok(raw)
        }
    }
}
