//! The check every reader target makes: any bytes give points or an error, never a panic, and
//! what is read is consistent.

use pnlk_io::{Format, LoadOptions, parse};

pub fn check(data: &[u8], format: Format) {
    for skip_invalid in [false, true] {
        if let Ok(l) = parse(data, format, &LoadOptions { skip_invalid }) {
            let n = l.cloud.len();
            assert!(n > 0);
            assert!(l.triangles.iter().flatten().all(|&v| (v as usize) < n));
            if !skip_invalid || l.skipped > 0 {
                continue;
            }
            assert!(l.cloud.points().iter().flatten().all(|v| v.is_finite()));
        }
    }
}
