//! NumPy `.npy`: float32 or float64 arrays, either byte order, C or Fortran order.

use crate::text::Bytes;
use crate::{LoadOptions, Location, Raw, ReadError};

/// A parsed `.npy` array of floats as `f64`, with its shape.
pub(crate) struct Array {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
    /// `float32` or `float64`.
    pub dtype: &'static str,
    /// Where the data starts in the file.
    pub data_offset: usize,
}

fn header_value<'a>(h: &'a str, key: &str) -> Option<&'a str> {
    let i = h
        .find(&format!("'{key}'"))
        .or_else(|| h.find(&format!("\"{key}\"")))?;
    let rest = &h[i + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':')?.trim_start();
    Some(rest)
}

pub(crate) fn parse(bytes: &[u8]) -> Result<Array, ReadError> {
    let mut b = Bytes::new(bytes, 0);
    if b.take(6, "the magic")? != b"\x93NUMPY" {
        return Err(ReadError::new(
            Location::Byte(0),
            "not a .npy file (bad magic)",
        ));
    }
    let ver = b.take(2, "the version")?;
    let hlen = match ver[0] {
        1 => u16::from_le_bytes(b.take(2, "the header length")?.try_into().unwrap_or([0; 2]))
            as usize,
        2 | 3 => u32::from_le_bytes(b.take(4, "the header length")?.try_into().unwrap_or([0; 4]))
            as usize,
        v => {
            return Err(ReadError::new(
                Location::Byte(6),
                format!("unsupported .npy version {v}"),
            ));
        }
    };
    let hat = b.at();
    let header = b.take(hlen, "the header")?;
    let header =
        std::str::from_utf8(header).map_err(|_| ReadError::new(hat, "the header is not text"))?;
    let descr = header_value(header, "descr")
        .ok_or_else(|| ReadError::new(hat, "the header has no 'descr'"))?;
    let descr = descr.trim_start_matches(['\'', '"']);
    let descr = &descr[..descr.find(['\'', '"']).unwrap_or(descr.len())];
    let (big, size) = match descr {
        "<f4" | "=f4" | "|f4" => (false, 4),
        ">f4" => (true, 4),
        "<f8" | "=f8" | "|f8" => (false, 8),
        ">f8" => (true, 8),
        other => {
            return Err(ReadError::new(
                hat,
                format!("unsupported dtype {other:?} (expected float32 or float64)"),
            ));
        }
    };
    let fortran = header_value(header, "fortran_order").is_some_and(|v| v.starts_with("True"));
    let shape = header_value(header, "shape")
        .ok_or_else(|| ReadError::new(hat, "the header has no 'shape'"))?;
    let shape = shape
        .strip_prefix('(')
        .ok_or_else(|| ReadError::new(hat, "bad 'shape'"))?;
    let shape = &shape[..shape
        .find(')')
        .ok_or_else(|| ReadError::new(hat, "bad 'shape'"))?];
    let shape: Vec<usize> = shape
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| ReadError::new(hat, format!("bad 'shape' entry {s:?}")))
        })
        .collect::<Result<_, _>>()?;
    let count = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(|| ReadError::new(hat, "the shape overflows"))?;
    let at = b.at();
    let need = count
        .checked_mul(size)
        .ok_or_else(|| ReadError::new(hat, "the shape overflows"))?;
    if b.remaining() < need {
        return Err(ReadError::new(
            at,
            format!(
                "shape {shape:?} needs {need} bytes of data, the file has {}",
                b.remaining()
            ),
        ));
    }
    let raw = b.take(need, "the data")?;
    let mut data: Vec<f64> = raw
        .chunks_exact(size)
        .map(|c| match (size, big) {
            (4, false) => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            (4, true) => f32::from_be_bytes([c[0], c[1], c[2], c[3]]) as f64,
            (_, false) => f64::from_le_bytes(c.try_into().unwrap_or([0; 8])),
            (_, true) => f64::from_be_bytes(c.try_into().unwrap_or([0; 8])),
        })
        .collect();
    if fortran && shape.len() == 2 {
        let (r, c) = (shape[0], shape[1]);
        let mut t = vec![0.0; data.len()];
        for i in 0..r {
            for j in 0..c {
                t[i * c + j] = data[j * r + i];
            }
        }
        data = t;
    } else if fortran && shape.len() > 2 {
        return Err(ReadError::new(
            hat,
            "Fortran-order arrays of more than 2 dimensions are not supported",
        ));
    }
    let dtype = if size == 4 { "float32" } else { "float64" };
    let data_offset = match at {
        Location::Byte(b) => b,
        _ => 0,
    };
    Ok(Array {
        shape,
        data,
        dtype,
        data_offset,
    })
}

pub(crate) fn read(bytes: &[u8], opts: &LoadOptions) -> Result<Raw, ReadError> {
    let a = parse(bytes)?;
    if a.shape.len() != 2 || a.shape[1] != 3 {
        return Err(ReadError::new(
            Location::None,
            format!("expected an N×3 array of points, found shape {:?}", a.shape),
        ));
    }
    let mut raw = Raw::new(a.dtype, opts);
    let row_bytes = if a.dtype == "float32" { 12 } else { 24 };
    for (i, p) in a.data.chunks_exact(3).enumerate() {
        raw.push_point(
            [p[0] as f32, p[1] as f32, p[2] as f32],
            Location::Byte(a.data_offset + i * row_bytes),
        )?;
    }
    Ok(raw)
}
