//! Writers: PLY (binary little endian or ascii) and XYZ, always atomically.

use crate::{Error, write_atomic};
use pnlk_geom::PointCloud;
use std::fmt::Write as _;
use std::path::Path;

/// The encoding of a written PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyEncoding {
    /// `binary_little_endian`: compact and exact.
    #[default]
    Binary,
    /// `ascii`: readable; floats printed with enough digits to read back exactly.
    Ascii,
}

/// The bytes of a PLY file with the points (and normals) of `cloud` and optional triangles.
pub fn ply_bytes(cloud: &PointCloud, triangles: &[[u32; 3]], encoding: PlyEncoding) -> Vec<u8> {
    let normals = cloud.normals();
    let mut h = String::from("ply\n");
    h += match encoding {
        PlyEncoding::Binary => "format binary_little_endian 1.0\n",
        PlyEncoding::Ascii => "format ascii 1.0\n",
    };
    h += "comment written by pnlk\n";
    let _ = writeln!(h, "element vertex {}", cloud.len());
    h += "property float x\nproperty float y\nproperty float z\n";
    if normals.is_some() {
        h += "property float nx\nproperty float ny\nproperty float nz\n";
    }
    if !triangles.is_empty() {
        let _ = writeln!(h, "element face {}", triangles.len());
        h += "property list uchar int vertex_indices\n";
    }
    h += "end_header\n";
    let mut out = h.into_bytes();
    match encoding {
        PlyEncoding::Binary => {
            out.reserve(
                cloud.len() * if normals.is_some() { 24 } else { 12 } + triangles.len() * 13,
            );
            for (i, p) in cloud.points().iter().enumerate() {
                p.iter()
                    .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
                if let Some(ns) = normals {
                    ns[i]
                        .iter()
                        .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
                }
            }
            for t in triangles {
                out.push(3);
                t.iter()
                    .for_each(|v| out.extend_from_slice(&(*v as i32).to_le_bytes()));
            }
        }
        PlyEncoding::Ascii => {
            let mut s = String::with_capacity(cloud.len() * 32);
            for (i, p) in cloud.points().iter().enumerate() {
                let _ = write!(s, "{} {} {}", p[0], p[1], p[2]);
                if let Some(ns) = normals {
                    let n = ns[i];
                    let _ = write!(s, " {} {} {}", n[0], n[1], n[2]);
                }
                s.push('\n');
            }
            for t in triangles {
                let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
            }
            out.extend_from_slice(s.as_bytes());
        }
    }
    out
}

/// The text of an XYZ file: `x y z` (and `nx ny nz`) per line.
pub fn xyz_text(cloud: &PointCloud) -> String {
    let mut s = String::with_capacity(cloud.len() * 32);
    for (i, p) in cloud.points().iter().enumerate() {
        let _ = write!(s, "{} {} {}", p[0], p[1], p[2]);
        if let Some(ns) = cloud.normals() {
            let n = ns[i];
            let _ = write!(s, " {} {} {}", n[0], n[1], n[2]);
        }
        s.push('\n');
    }
    s
}

/// Writes a PLY file atomically.
pub fn write_ply(
    path: &Path,
    cloud: &PointCloud,
    triangles: &[[u32; 3]],
    encoding: PlyEncoding,
) -> Result<(), Error> {
    check(path, cloud)?;
    write_atomic(path, &ply_bytes(cloud, triangles, encoding))
}

/// Writes an XYZ file atomically.
pub fn write_xyz(path: &Path, cloud: &PointCloud) -> Result<(), Error> {
    check(path, cloud)?;
    write_atomic(path, xyz_text(cloud).as_bytes())
}

/// Writes a cloud in the format its extension names: `.ply` (binary), `.xyz`/`.txt`/`.csv`…
/// (text columns, comma separated for `.csv`).
pub fn save(path: &Path, cloud: &PointCloud) -> Result<(), Error> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "ply" => write_ply(path, cloud, &[], PlyEncoding::Binary),
        "xyz" | "txt" | "pts" | "asc" => write_xyz(path, cloud),
        "csv" => {
            check(path, cloud)?;
            write_atomic(path, xyz_text(cloud).replace(' ', ",").as_bytes())
        }
        _ => Err(Error::invalid(
            path,
            format!("cannot write {ext:?} files: use .ply, .xyz or .csv"),
        )),
    }
}

fn check(path: &Path, cloud: &PointCloud) -> Result<(), Error> {
    if cloud.is_empty() {
        return Err(Error::invalid(
            path,
            "refusing to write an empty point cloud",
        ));
    }
    Ok(())
}
