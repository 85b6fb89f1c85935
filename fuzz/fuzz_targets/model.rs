//! Fuzzes the model-file readers (safetensors, the PyTorch zip archive and the legacy pickle).
#![no_main]
use libfuzzer_sys::fuzz_target;
use pnlk::model::PointNetConfig;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = pnlk::checkpoint::parse_model(data, &PointNetConfig::default()) {
        assert!(m.weights.validate().is_ok());
    }
});
