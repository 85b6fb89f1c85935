//! Fuzzes the transform, twist-row and pose-file parsers and format sniffing.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(g) = pnlk_io::transform::parse_transform(data) {
        assert!(g.to_matrix().iter().all(|v| v.is_finite()));
    }
    let _ = pnlk_io::transform::parse_rows(data);
    let _ = pnlk_io::poses::parse_stanford_conf(data);
    let _ = pnlk_io::Format::sniff(data);
});
