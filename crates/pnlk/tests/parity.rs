//! Parity with the reference implementation: the learning3d checkpoint imported from the
//! legacy PyTorch pickle and from safetensors, φ, the Jacobian and every LK iterate on the
//! fixture bunny, for max and average pooling. Skips, saying why, when ../shared is absent.

use pnlk::checkpoint::{Layout, load_model, model_bytes, parse_model};
use pnlk::lk::{LkConfig, prepare_template, register_points};
use pnlk::model::{FeatureExtractor, FusedPointNet, PointNetConfig, Pooling, Precision};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn fixtures() -> Option<PathBuf> {
    pnlk_io::shared_for_test(Path::new(env!("CARGO_MANIFEST_DIR")), "fixtures")
}

fn points(path: &Path) -> Vec<[f32; 3]> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0] as f32, v[1] as f32, v[2] as f32]
        })
        .collect()
}

fn vec_f64(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn mat4(v: &Value) -> nalgebra::Matrix4<f64> {
    let rows: Vec<Vec<f64>> = v.as_array().unwrap().iter().map(vec_f64).collect();
    nalgebra::Matrix4::from_fn(|i, j| rows[i][j])
}

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    num / b.iter().map(|y| y * y).sum::<f64>().sqrt()
}

fn net(dir: &Path, pooling: Pooling) -> FusedPointNet {
    let base = PointNetConfig {
        pooling,
        ..PointNetConfig::default()
    };
    let m = load_model(&dir.join("learning3d_exp_pnlk_best_model.t7"), &base).unwrap();
    assert_eq!(
        (m.layout, m.container),
        (Layout::Learning3d, "torch-legacy")
    );
    // f32: the reference's arithmetic (bf16, where the CPU has it, is the default).
    FusedPointNet::new(&m.weights)
        .unwrap()
        .with_precision(Precision::F32)
}

#[test]
fn legacy_pickle_and_safetensors_hold_the_same_weights() {
    let Some(dir) = fixtures() else { return };
    let base = PointNetConfig::default();
    let a = load_model(&dir.join("learning3d_exp_pnlk_best_model.t7"), &base).unwrap();
    let b = load_model(
        &dir.join("learning3d_exp_pnlk_best_model.safetensors"),
        &base,
    )
    .unwrap();
    assert_eq!(b.container, "safetensors");
    assert_eq!(a.weights, b.weights);
    assert_eq!(a.weights.config.widths, vec![3, 64, 64, 64, 128, 1024]);
    // Our own format round-trips, carrying the config.
    let ours = parse_model(
        &model_bytes(&a.weights).unwrap(),
        &PointNetConfig {
            pooling: Pooling::Avg,
            ..base
        },
    )
    .unwrap();
    assert_eq!((ours.layout, &ours.weights), (Layout::Pnlk, &a.weights));
}

fn check_pooling(pooling: Pooling, file: &str) {
    let Some(dir) = fixtures() else { return };
    let reference: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap();
    let net = net(&dir, pooling);
    let p0 = points(&dir.join("bunny_template_1024.txt"));
    let p1 = points(&dir.join("bunny_source_1024.txt"));
    let cfg = LkConfig {
        max_iterations: 10,
        xtol: 1e-7,
        delta: 0.01,
        record_trajectory: true,
        ..LkConfig::reference()
    };

    // φ of the template and of the perturbed templates.
    let t = prepare_template(&net, &p0, &cfg).unwrap();
    let f0: Vec<f64> = t.features.iter().map(|&v| v as f64).collect();
    let e_phi = rel_err(&f0, &vec_f64(&reference["phi_template"]));
    assert!(e_phi < 1e-5, "φ(q0) relative error {e_phi:e}");
    let m0 = vec_f64(&reference["template_mean"]);
    assert!((0..3).all(|i| (t.mean[i] - m0[i]).abs() < 1e-8));
    let uncentred: Vec<f64> = net.features(&[&p0]).iter().map(|&v| v as f64).collect();
    assert!(rel_err(&uncentred, &vec_f64(&reference["phi_template_uncentred"])) < 1e-5);

    // The Jacobian: K × 6.
    let j_ref: Vec<f64> = reference["J"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(vec_f64)
        .collect();
    let e_j = rel_err(&t.jacobian, &j_ref);
    assert!(e_j < 1e-4, "J relative error {e_j:e}");

    // Every iterate of the fixed 10-update run (no early stop), and the early-stopping run.
    let fixed = &reference["fixed10"];
    let r = register_points(&net, &p1, &p0, &LkConfig { xtol: -1.0, ..cfg }).unwrap();
    let series = fixed["G_series"].as_array().unwrap();
    assert_eq!(r.trajectory.len(), series.len());
    let mut worst = 0.0f64;
    for (g, want) in r.trajectory.iter().zip(series) {
        worst = worst.max((g.to_matrix() - mat4(want)).abs().max());
    }
    assert!(worst < 1e-5, "per-iteration transforms differ by {worst:e}");
    let e_final = (r.transform.to_matrix() - mat4(&fixed["G_final"]))
        .abs()
        .max();
    assert!(e_final < 1e-5, "final transform differs by {e_final:e}");

    let r = register_points(&net, &p1, &p0, &cfg).unwrap();
    let e_final = (r.transform.to_matrix() - mat4(&reference["G_final"]))
        .abs()
        .max();
    assert!(
        e_final < 1e-5,
        "final transform (xtol run) differs by {e_final:e}"
    );
    let updates = reference["dx_per_iter"].as_array().unwrap().len();
    println!(
        "{file}: φ rel {e_phi:.2e}, J rel {e_j:.2e}, iterates max |ΔG| {worst:.2e}, final {e_final:.2e}; updates {} (reference {updates}), converged {}",
        r.iterations, r.converged
    );
}

#[test]
fn max_pooling_matches_the_reference() {
    check_pooling(Pooling::Max, "reference_max_f32.json");
}

#[test]
fn avg_pooling_matches_the_reference() {
    check_pooling(Pooling::Avg, "reference_avg_f32.json");
}
