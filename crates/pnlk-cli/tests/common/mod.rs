//! Running the `pnlk` binary from the tests.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// Runs `pnlk` with `args`.
pub fn pnlk(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pnlk"))
        .args(args)
        .output()
        .expect("run pnlk")
}

/// Runs a command that must succeed; returns its stdout.
pub fn ok(args: &[&str]) -> String {
    let o = pnlk(args);
    assert!(
        o.status.success(),
        "pnlk {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

/// A path as `&str`.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}
