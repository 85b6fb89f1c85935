//! Training runs end to end on tiny settings: files written atomically, settings round trip,
//! and an interrupted run resumed from its last epoch ends where an uninterrupted one does.

use burn::prelude::*;
use pnlk_train::PointNetModelConfig;
use pnlk_train::train::{TrainLkSettings, read_settings, train_lk};

fn tiny() -> TrainLkSettings {
    TrainLkSettings::new()
        .with_epochs(2)
        .with_batch_size(4)
        .with_points(48)
        .with_shapes_per_family(1)
        .with_val_shapes_per_family(1)
        .with_iterations(2)
        .with_model(PointNetModelConfig::new().with_widths(vec![3, 8, 16]))
}

#[test]
fn a_run_writes_its_files_and_resumes_where_it_stopped() {
    let device = Device::flex().autodiff();
    let dir = tempfile::tempdir().unwrap();
    let straight = dir.path().join("straight");
    let log = train_lk(&tiny(), &straight, false, &device, |_| {}).unwrap();
    assert_eq!(log.len(), 2);
    assert!(
        log.iter()
            .all(|e| e.loss.is_finite() && e.step_seconds > 0.0)
    );
    for f in [
        "config.json",
        "best.safetensors",
        "last.safetensors",
        "last.module.bpk",
        "last.optimizer.bpk",
        "state.json",
        "log.csv",
    ] {
        assert!(straight.join(f).is_file(), "{f} missing");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&straight)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    assert_eq!(
        std::fs::read_to_string(straight.join("log.csv"))
            .unwrap()
            .lines()
            .count(),
        3
    );
    // The settings written beside the outputs read back to the same run.
    let again = read_settings(&straight.join("config.json")).unwrap();
    assert_eq!(
        serde_json::to_value(&again).unwrap(),
        serde_json::to_value(tiny()).unwrap()
    );
    // Interrupted after epoch 1, then resumed: the same final model.
    let split = dir.path().join("split");
    train_lk(&tiny().with_epochs(1), &split, false, &device, |_| {}).unwrap();
    let mut said = Vec::new();
    let log2 = train_lk(&tiny(), &split, true, &device, |m| said.push(m.to_string())).unwrap();
    assert!(said.iter().any(|m| m.contains("resuming after epoch 1")));
    assert_eq!(log2.len(), 2);
    let a = pnlk::checkpoint::load_model(&straight.join("last.safetensors"), &Default::default())
        .unwrap()
        .weights;
    let b = pnlk::checkpoint::load_model(&split.join("last.safetensors"), &Default::default())
        .unwrap()
        .weights;
    let d = a
        .layers
        .iter()
        .zip(&b.layers)
        .flat_map(|(x, y)| x.weight.iter().zip(&y.weight).map(|(p, q)| (p - q).abs()))
        .fold(0f32, f32::max);
    assert!(
        d < 1e-5,
        "a resumed run differs from an uninterrupted one by {d}"
    );
    // And training moved the weights away from the seeded initialisation.
    let init = pnlk::model::PointNetWeights::random(tiny().model.to_pnlk(), tiny().seed);
    let moved = a
        .layers
        .iter()
        .zip(&init.layers)
        .flat_map(|(x, y)| x.weight.iter().zip(&y.weight).map(|(p, q)| (p - q).abs()))
        .fold(0f32, f32::max);
    assert!(moved > 1e-4, "the weights did not change ({moved})");
}

#[test]
fn settings_files_name_only_what_they_change() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("run.toml");
    std::fs::write(&p, "epochs = 3\npoints = 128\n[model]\npooling = \"avg\"\n").unwrap();
    let s = read_settings(&p).unwrap();
    assert_eq!(
        (s.epochs, s.points, s.batch_size),
        (3, 128, TrainLkSettings::new().batch_size)
    );
    assert_eq!(s.model.pooling, pnlk::model::Pooling::Avg);
    std::fs::write(&p, "epochs = \"many\"\n").unwrap();
    assert!(read_settings(&p).is_err());
}
