//! Fuzzes the pcd reader: any bytes must give points or an error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use pnlk_io::{Format, LoadOptions, parse};

fuzz_target!(|data: &[u8]| {
    for skip_invalid in [false, true] {
        if let Ok(l) = parse(data, Format::Pcd, &LoadOptions { skip_invalid }) {
            let n = l.cloud.len();
            assert!(n > 0);
            assert!(l.triangles.iter().flatten().all(|&v| (v as usize) < n));
            if !skip_invalid || l.skipped > 0 {
                continue;
            }
            assert!(l.cloud.points().iter().flatten().all(|v| v.is_finite()));
        }
    }
});
