//! File formats for pnlk: point clouds and meshes in, point clouds out, transforms both ways.
//!
//! [`load`] picks the reader from the file's content and extension and returns the points, and
//! the faces or normals where the file has them. Every reader is written to fail cleanly: a
//! malformed file gives an [`Error`] naming the file, the place (line or byte offset) and what
//! is wrong; no input panics.

mod atomic;
mod error;
pub mod lzf;
mod npy;
mod obj;
mod off;
mod pcd;
mod ply;
pub mod poses;
mod stl;
mod table;
mod text;
pub mod transform;
mod write;
mod xyz;

pub use atomic::{write_atomic, write_atomic_with};
pub use error::{Error, Location, ReadError};
pub use table::csv_bytes;
pub use write::{PlyEncoding, ply_bytes, save, write_ply, write_xyz};

use pnlk_geom::{PointCloud, TriangleMesh};
use std::path::Path;

/// The file formats [`load`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Stanford PLY (ascii, binary little or big endian).
    Ply,
    /// PCL's PCD (ascii, binary, binary_compressed).
    Pcd,
    /// Object File Format (ModelNet).
    Off,
    /// Wavefront OBJ (`v` and `f`).
    Obj,
    /// STL (ascii or binary).
    Stl,
    /// Plain text columns: XYZ, CSV, TXT, PTS.
    Xyz,
    /// NumPy `.npy` (float32 or float64, N×3).
    Npy,
}

impl Format {
    /// The lower-case name used in messages and `pnlk info`.
    pub fn name(self) -> &'static str {
        match self {
            Format::Ply => "ply",
            Format::Pcd => "pcd",
            Format::Off => "off",
            Format::Obj => "obj",
            Format::Stl => "stl",
            Format::Xyz => "xyz",
            Format::Npy => "npy",
        }
    }

    /// The format an extension names, if any.
    pub fn from_extension(ext: &str) -> Option<Format> {
        Some(match ext.to_ascii_lowercase().as_str() {
            "ply" => Format::Ply,
            "pcd" => Format::Pcd,
            "off" => Format::Off,
            "obj" => Format::Obj,
            "stl" => Format::Stl,
            "xyz" | "csv" | "txt" | "pts" | "asc" | "xyzn" => Format::Xyz,
            "npy" => Format::Npy,
            _ => return None,
        })
    }

    /// The format the first bytes of a file announce, where they do so unambiguously.
    pub fn sniff(bytes: &[u8]) -> Option<Format> {
        let head = &bytes[..bytes.len().min(512)];
        if head.starts_with(b"ply\n") || head.starts_with(b"ply\r\n") {
            return Some(Format::Ply);
        }
        if head.starts_with(b"\x93NUMPY") {
            return Some(Format::Npy);
        }
        let text = String::from_utf8_lossy(head);
        let first = text
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty() && !l.starts_with('#'));
        let first = first.unwrap_or("");
        if text.trim_start().starts_with("# .PCD")
            || first.starts_with("VERSION")
            || first.starts_with("FIELDS")
        {
            return Some(Format::Pcd);
        }
        if off::is_off_header(first) {
            return Some(Format::Off);
        }
        if first.starts_with("solid") && text.contains("facet") {
            return Some(Format::Stl);
        }
        None
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Options for [`load_with`].
#[derive(Debug, Clone, Copy, Default)]
pub struct LoadOptions {
    /// Drop points with a NaN or infinite coordinate (and the faces that use them) instead of
    /// failing. Organised PCD scans mark missing returns that way.
    pub skip_invalid: bool,
}

/// What [`load`] read from a file.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The format it was read as.
    pub format: Format,
    /// The variant within the format (`ascii`, `binary_little_endian`, `binary_compressed`…).
    pub encoding: &'static str,
    /// The points, with normals when the file has them.
    pub cloud: PointCloud,
    /// The faces, fan-triangulated.
    pub triangles: Vec<[u32; 3]>,
    /// The number of faces (polygons) as the file counts them.
    pub faces: usize,
    /// Points dropped because of a non-finite coordinate ([`LoadOptions::skip_invalid`]).
    pub skipped: usize,
}

impl Loaded {
    /// The mesh, when the file had faces.
    pub fn mesh(&self) -> Option<TriangleMesh> {
        (!self.triangles.is_empty()).then(|| TriangleMesh {
            vertices: self.cloud.points().to_vec(),
            triangles: self.triangles.clone(),
        })
    }
}

/// Reads a point cloud or mesh, picking the reader from the content and the extension.
pub fn load(path: impl AsRef<Path>) -> Result<Loaded, Error> {
    load_with(path, &LoadOptions::default())
}

/// [`load`] with options.
pub fn load_with(path: impl AsRef<Path>, opts: &LoadOptions) -> Result<Loaded, Error> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .and_then(Format::from_extension);
    let format = Format::sniff(&bytes)
        .or(ext)
        .ok_or_else(|| Error::UnknownFormat {
            path: path.to_path_buf(),
        })?;
    parse(&bytes, format, opts).map_err(|e| Error::read(path, format, e))
}

/// Parses bytes already in memory as the given format.
pub fn parse(bytes: &[u8], format: Format, opts: &LoadOptions) -> Result<Loaded, ReadError> {
    let raw = match format {
        Format::Ply => ply::read(bytes, opts)?,
        Format::Pcd => pcd::read(bytes, opts)?,
        Format::Off => off::read(bytes, opts)?,
        Format::Obj => obj::read(bytes, opts)?,
        Format::Stl => stl::read(bytes, opts)?,
        Format::Xyz => xyz::read(bytes, opts)?,
        Format::Npy => npy::read(bytes, opts)?,
    };
    raw.finish(format)
}

/// Reads a file and keeps only the points (normals kept when present).
pub fn load_cloud(path: impl AsRef<Path>) -> Result<PointCloud, Error> {
    Ok(load(path)?.cloud)
}

/// Reads a mesh; a file without faces is an error.
pub fn load_mesh(path: impl AsRef<Path>) -> Result<TriangleMesh, Error> {
    let path = path.as_ref();
    let loaded = load(path)?;
    loaded.mesh().ok_or_else(|| Error::NoFaces {
        path: path.to_path_buf(),
    })
}

/// What a reader produced, before the checks common to all formats.
#[derive(Default)]
pub(crate) struct Raw {
    pub encoding: &'static str,
    pub points: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub triangles: Vec<[u32; 3]>,
    pub faces: usize,
    pub skip_invalid: bool,
}

impl Raw {
    pub fn new(encoding: &'static str, opts: &LoadOptions) -> Self {
        Raw {
            encoding,
            skip_invalid: opts.skip_invalid,
            ..Default::default()
        }
    }

    /// Adds a point, failing on a non-finite coordinate unless invalid points are skipped.
    pub fn push_point(&mut self, p: [f32; 3], at: Location) -> Result<(), ReadError> {
        if !self.skip_invalid && p.iter().any(|v| !v.is_finite()) {
            return Err(ReadError::new(
                at,
                format!(
                    "point {} has a non-finite coordinate {p:?} (use --skip-invalid to drop such points)",
                    self.points.len()
                ),
            ));
        }
        self.points.push(p);
        Ok(())
    }

    /// Adds a polygon as a triangle fan and counts it as one face.
    pub fn push_polygon(&mut self, idx: &[u32]) {
        self.faces += 1;
        for k in 2..idx.len() {
            self.triangles.push([idx[0], idx[k - 1], idx[k]]);
        }
    }

    fn finish(mut self, format: Format) -> Result<Loaded, ReadError> {
        let n = self.points.len();
        if let Some(ns) = &self.normals
            && ns.len() != n
        {
            return Err(ReadError::new(
                Location::None,
                format!("{} normals for {n} points", ns.len()),
            ));
        }
        for (face, t) in self.triangles.iter().enumerate() {
            if let Some(v) = t.iter().find(|&&v| v as usize >= n) {
                return Err(ReadError::new(
                    Location::None,
                    format!(
                        "a face (triangle {face}) refers to vertex {v}, but the file has {n} vertices"
                    ),
                ));
            }
        }
        let mut skipped = 0;
        if self.skip_invalid {
            let keep: Vec<bool> = self
                .points
                .iter()
                .map(|p| p.iter().all(|v| v.is_finite()))
                .collect();
            skipped = keep.iter().filter(|k| !**k).count();
            if skipped > 0 {
                let mut map = vec![u32::MAX; n];
                let mut next = 0u32;
                for (i, k) in keep.iter().enumerate() {
                    if *k {
                        map[i] = next;
                        next += 1;
                    }
                }
                self.points = keep_where(&self.points, &keep);
                self.normals = self.normals.as_deref().map(|ns| keep_where(ns, &keep));
                self.triangles = self
                    .triangles
                    .iter()
                    .filter(|t| t.iter().all(|&v| map[v as usize] != u32::MAX))
                    .map(|t| t.map(|v| map[v as usize]))
                    .collect();
            }
        }
        if self.points.is_empty() {
            let why = if skipped > 0 {
                format!("all {skipped} points are invalid")
            } else {
                "the file has no points".into()
            };
            return Err(ReadError::new(Location::None, why));
        }
        let cloud = match self.normals {
            Some(ns) => PointCloud::with_normals(self.points, ns)
                .map_err(|e| ReadError::new(Location::None, e.to_string()))?,
            None => PointCloud::new(self.points),
        };
        Ok(Loaded {
            format,
            encoding: self.encoding,
            cloud,
            triangles: self.triangles,
            faces: self.faces,
            skipped,
        })
    }
}

/// The entries of `v` whose `keep` flag is set.
fn keep_where(v: &[[f32; 3]], keep: &[bool]) -> Vec<[f32; 3]> {
    v.iter()
        .zip(keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| *p)
        .collect()
}

/// The `shared` folder beside the root of the Cargo workspace that contains `start` (or the
/// folder `$PNLK_SHARED` names), when it exists. Tests and the demo read real data from it;
/// users usually do not have it.
pub fn find_shared(start: &Path) -> Option<std::path::PathBuf> {
    if let Some(p) = std::env::var_os("PNLK_SHARED") {
        let p = std::path::PathBuf::from(p);
        return p.is_dir().then_some(p);
    }
    let mut dir = start.to_path_buf();
    loop {
        let manifest = std::fs::read_to_string(dir.join("Cargo.toml")).unwrap_or_default();
        if manifest.contains("[workspace]") {
            let shared = dir.join("../shared");
            return shared.is_dir().then_some(shared);
        }
        if !dir.pop() {
            return None;
        }
    }
}

/// For tests that need `../shared/<sub>` (found as [`find_shared`] does; `sub` a file, a
/// folder, or `""` for the folder itself): its path, or `None` after printing why the test is
/// skipped. Under `CI=true` an absent folder fails the
/// test instead, so that CI never passes without checking.
///
/// # Panics
/// Under `CI=true`, when the folder is absent.
pub fn shared_for_test(start: &Path, sub: &str) -> Option<std::path::PathBuf> {
    let found = find_shared(start)
        .map(|s| s.join(sub))
        .filter(|p| p.exists());
    if found.is_none() {
        let why = format!("../shared/{sub} beside the workspace is absent");
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("{why}, and under CI=true a test that needs it fails instead of skipping");
        }
        println!("skipped: {why}");
    }
    found
}
