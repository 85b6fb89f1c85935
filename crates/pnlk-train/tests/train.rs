//! Training runs end to end on tiny settings: files written atomically, settings round trip,
//! and an interrupted run resumed from its last epoch ends where an uninterrupted one does.

use burn::prelude::*;
use pnlk_train::PointNetModelConfig;
use pnlk_train::progress::Event;
use pnlk_train::settings::{EngineKind, PointNetMode, TrainLkSettings, read_settings};
use pnlk_train::train::train_lk;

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
fn a_burn_run_writes_its_files_and_resumes_where_it_stopped() {
    runs_and_resumes(EngineKind::Burn, &["last.module.bpk", "last.optimizer.bpk"]);
}

#[test]
fn a_fused_run_writes_its_files_and_resumes_where_it_stopped() {
    runs_and_resumes(EngineKind::Fused, &["last.adam.safetensors"]);
}

fn runs_and_resumes(engine: EngineKind, engine_files: &[&str]) {
    let tiny = || tiny().with_engine(engine);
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
        "state.json",
        "log.csv",
    ]
    .iter()
    .chain(engine_files)
    {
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
    let log2 = train_lk(&tiny(), &split, true, &device, |e| {
        if let Event::Resumed { epochs_done } = e {
            said.push(epochs_done)
        }
    })
    .unwrap();
    assert_eq!(said, [1]);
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
    let net = |w: &pnlk::model::PointNetWeights| pnlk::model::FusedPointNet::new(w).unwrap();
    let probe: Vec<[f32; 3]> = (0..40)
        .map(|i| {
            let t = i as f32 * 0.37;
            [t.sin() * 0.4, (t * 1.3).cos() * 0.3, (t * 0.7).sin() * 0.2]
        })
        .collect();
    let f_init = net(&init).forward(&[&probe]);
    let f_end = net(&a).forward(&[&probe]);
    let moved = f_init
        .iter()
        .zip(&f_end)
        .map(|(p, q)| (p - q).abs())
        .fold(0f32, f32::max);
    assert!(moved > 1e-4, "training did not change the model ({moved})");
}

#[test]
fn fused_training_lowers_the_loss() {
    let dir = tempfile::tempdir().unwrap();
    let s = tiny()
        .with_epochs(6)
        .with_shapes_per_family(2)
        .with_points(64)
        .with_iterations(3)
        .with_learning_rate(3e-3)
        .with_model(PointNetModelConfig::new().with_widths(vec![3, 16, 32, 64]));
    let log = train_lk(&s, dir.path(), false, &Device::flex().autodiff(), |_| {}).unwrap();
    let first = log[0].loss_pose;
    let last = log.last().unwrap().loss_pose;
    assert!(last < 0.9 * first, "pose loss {first} → {last}");
}

#[test]
fn a_fixed_pointnet_stays_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let init_dir = tempfile::tempdir().unwrap();
    let init_path = init_dir.path().join("init.safetensors");
    let w = pnlk::model::PointNetWeights::random(tiny().model.to_pnlk(), 9);
    pnlk::checkpoint::save_model(&init_path, &w).unwrap();
    let s = tiny()
        .with_epochs(1)
        .with_init(Some(init_path.display().to_string()))
        .with_pointnet(PointNetMode::Fixed);
    train_lk(&s, dir.path(), false, &Device::flex().autodiff(), |_| {}).unwrap();
    let out =
        pnlk::checkpoint::load_model(&dir.path().join("last.safetensors"), &Default::default())
            .unwrap()
            .weights;
    let probe: Vec<[f32; 3]> = (0..30)
        .map(|i| [i as f32 * 0.01, (i as f32 * 0.3).sin() * 0.2, 0.1])
        .collect();
    let a = pnlk::model::FusedPointNet::new(&w)
        .unwrap()
        .forward(&[&probe]);
    let b = pnlk::model::FusedPointNet::new(&out)
        .unwrap()
        .forward(&[&probe]);
    let d = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(d < 1e-4, "a fixed PointNet changed by {d}");
}

#[test]
fn a_classifier_run_learns_and_writes_its_files() {
    use pnlk_train::classifier::{TrainClassifierSettings, train_classifier};
    let dir = tempfile::tempdir().unwrap();
    let s = TrainClassifierSettings::new()
        .with_epochs(3)
        .with_batch_size(8)
        .with_points(64)
        .with_shapes_per_family(4)
        .with_val_shapes_per_family(2)
        .with_model(PointNetModelConfig::new().with_widths(vec![3, 16, 64]));
    let log = train_classifier(&s, dir.path(), &Device::flex().autodiff(), |_| {}).unwrap();
    assert_eq!(log.len(), 3);
    assert!(log.last().unwrap().loss < log[0].loss, "{log:?}");
    for f in [
        "config.json",
        "pointnet.safetensors",
        "classifier.bpk",
        "log.csv",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    // Its PointNet loads as a model with the run's architecture.
    let m = pnlk::checkpoint::load_model(
        &dir.path().join("pointnet.safetensors"),
        &Default::default(),
    )
    .unwrap();
    assert_eq!(m.weights.config.widths, vec![3, 16, 64]);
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
    // A key in the wrong table (after [model]) is named, not ignored.
    std::fs::write(&p, "[model]\npooling = \"avg\"\ntranslation_weight = 3.0\n").unwrap();
    let e = read_settings(&p).unwrap_err().to_string();
    assert!(e.contains("model.translation_weight"), "{e}");
    // An engine or mode that does not exist is named.
    std::fs::write(&p, "pointnet = \"frozen\"\n").unwrap();
    let e = read_settings(&p).unwrap_err().to_string();
    assert!(e.contains("frozen") && e.contains("tune"), "{e}");
    std::fs::write(&p, "engine = \"burn\"\nval_loop = \"reference\"\n").unwrap();
    let s = read_settings(&p).unwrap();
    assert_eq!(s.engine, EngineKind::Burn);
}

/// `mesh` as OFF text.
fn off(mesh: &pnlk_geom::TriangleMesh) -> String {
    let mut s = format!("OFF\n{} {} 0\n", mesh.vertices.len(), mesh.triangles.len());
    for v in &mesh.vertices {
        s += &format!("{} {} {}\n", v[0], v[1], v[2]);
    }
    for f in &mesh.triangles {
        s += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
    }
    s
}

#[test]
fn a_run_trains_on_a_modelnet_tree_and_names_one_it_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("modelnet");
    let shapes = [
        pnlk_geom::shapes::asymmetric_assembly(),
        pnlk_geom::shapes::cuboid([1.0, 0.5, 0.3]),
    ];
    for (cat, shape) in ["airplane", "bathtub"].iter().zip(&shapes) {
        for split in ["train", "test"] {
            let d = root.join(cat).join(split);
            std::fs::create_dir_all(&d).unwrap();
            for i in 0..2 {
                std::fs::write(d.join(format!("{cat}_{split}_{i}.off")), off(shape)).unwrap();
            }
        }
    }
    let s = tiny()
        .with_epochs(1)
        .with_val_points(48)
        .with_modelnet40(Some(root.display().to_string()));
    let out = dir.path().join("run");
    let log = train_lk(&s, &out, false, &Default::default(), |_| {}).unwrap();
    assert_eq!(log.len(), 1);
    assert!(log[0].loss.is_finite() && log[0].loss > 0.0, "{:?}", log[0]);
    assert!(out.join("best.safetensors").is_file());
    // The settings record the data, so --resume trains on the same shapes.
    let saved = read_settings(&out.join("config.json")).unwrap();
    assert_eq!(
        saved.modelnet40.as_deref(),
        Some(root.display().to_string().as_str())
    );

    // A tree without the train split, and a folder that does not exist, are named.
    let flat = dir.path().join("flat/airplane");
    std::fs::create_dir_all(&flat).unwrap();
    std::fs::write(flat.join("a.off"), off(&shapes[0])).unwrap();
    for bad in [dir.path().join("flat"), dir.path().join("absent")] {
        let s = tiny().with_modelnet40(Some(bad.display().to_string()));
        let e = train_lk(
            &s,
            &dir.path().join("bad"),
            false,
            &Default::default(),
            |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains(&bad.display().to_string()), "{e}");
    }
}
