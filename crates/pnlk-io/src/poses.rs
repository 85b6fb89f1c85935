//! Ground-truth pose files: the Stanford `.conf` format.

use crate::text::{as_text, lines};
use crate::{Error, Location, ReadError};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use pnlk_geom::Se3;
use std::path::Path;

/// One `bmesh <file> tx ty tz qx qy qz qw` line of a Stanford `.conf` file.
#[derive(Debug, Clone)]
pub struct ScanPose {
    /// The scan's file name, as written.
    pub file: String,
    /// The transform from the scan's frame into the common (world) frame.
    pub scan_to_world: Se3,
}

/// Reads a Stanford `.conf` file.
///
/// The convention, checked against the bunny data: `p_world = R(q)ᵀ·p_scan + t` for the unit
/// quaternion `q = (qx, qy, qz, qw)`; the literal reading `R(q)·p + t` does not align the scans.
/// `camera` lines are ignored.
pub fn read_stanford_conf(path: &Path) -> Result<Vec<ScanPose>, Error> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_stanford_conf(&bytes).map_err(|e| Error::Read {
        path: path.to_path_buf(),
        format: "conf",
        source: e,
    })
}

/// Parses the content of a Stanford `.conf` file.
pub fn parse_stanford_conf(bytes: &[u8]) -> Result<Vec<ScanPose>, ReadError> {
    let text = as_text(bytes)?;
    let mut out = Vec::new();
    for (ln, line) in lines(text) {
        let t: Vec<&str> = line.split_ascii_whitespace().collect();
        if t.first() != Some(&"bmesh") {
            continue;
        }
        if t.len() != 9 {
            return Err(ReadError::new(
                Location::Line(ln),
                format!(
                    "`bmesh` needs a file and 7 numbers, found {} fields",
                    t.len() - 1
                ),
            ));
        }
        let v: Vec<f64> = t[2..]
            .iter()
            .map(|s| s.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<_>>()
            .ok_or_else(|| {
                ReadError::new(Location::Line(ln), "expected 7 numbers after the file name")
            })?;
        let q = Quaternion::new(v[6], v[3], v[4], v[5]);
        if q.norm() < 1e-9 {
            return Err(ReadError::new(Location::Line(ln), "a zero quaternion"));
        }
        let r = UnitQuaternion::from_quaternion(q)
            .to_rotation_matrix()
            .into_inner()
            .transpose();
        out.push(ScanPose {
            file: t[1].to_string(),
            scan_to_world: Se3::new(r, Vector3::new(v[0], v[1], v[2])),
        });
    }
    Ok(out)
}
