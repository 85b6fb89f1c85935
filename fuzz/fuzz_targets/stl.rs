//! Fuzzes the stl reader: any bytes must give points or an error, never a panic.
#![no_main]
mod common;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| common::check(data, pnlk_io::Format::Stl));
