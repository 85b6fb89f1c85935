//! The burn PointNet and pnlk's fused CPU path compute the same φ, for max and average pooling,
//! on random weights and (when ../shared is present) on the imported learning3d checkpoint; the
//! mask keeps points out of the pooling; weights survive the round trip through burn.

use burn::prelude::*;
use burn::tensor::TensorData;
use pnlk::lk::{JacobianKind, LkConfig, register_points};
use pnlk::model::{
    FeatureExtractor, FusedPointNet, PointNetConfig, PointNetWeights, Pooling, Precision,
};
use pnlk_geom::{Se3, Twist, rng, shapes};
use pnlk_train::{BurnFeatures, PointNet, PointNetModelConfig};
use std::path::Path;

fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut c = shapes::asymmetric_assembly()
        .sample_surface(n, &mut rng(seed))
        .unwrap()
        .without_normals();
    c.normalize_unit_box().unwrap();
    c.points().to_vec()
}

fn rel(a: &[f32], b: &[f32]) -> f64 {
    let d: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    d / b
        .iter()
        .map(|y| (*y as f64).powi(2))
        .sum::<f64>()
        .sqrt()
        .max(1e-30)
}

fn check(w: &PointNetWeights, what: &str) {
    let device = Device::flex();
    let model = PointNet::from_weights(w, &device).unwrap();
    let burn = BurnFeatures { model, device };
    let fused = FusedPointNet::new(w)
        .unwrap()
        .with_precision(Precision::F32);
    let pts = cloud(700, 3);
    let e = rel(&burn.features(&[&pts]), &fused.features(&[&pts]));
    assert!(
        e < 1e-5,
        "{what}: burn and fused φ differ by {e:e} (relative)"
    );
    // The LK loop gives the same transform on either (with finite differences: burn's model
    // has no analytic Jacobian, so `auto` would take different Jacobians on the two).
    let src: Vec<[f32; 3]> = pts
        .iter()
        .map(|p| Se3::exp(&Twist::new(0.1, -0.05, 0.08, 0.02, 0.01, 0.0)).apply_f32(*p))
        .collect();
    let cfg = LkConfig {
        max_iterations: 5,
        jacobian: JacobianKind::FiniteDifference,
        ..LkConfig::default()
    };
    let a = register_points(&burn, &src, &pts, &cfg).unwrap();
    let b = register_points(&fused, &src, &pts, &cfg).unwrap();
    let d = (a.transform.to_matrix() - b.transform.to_matrix())
        .abs()
        .max();
    assert!(d < 1e-4, "{what}: LK transforms differ by {d:e}");
    println!("{what}: φ relative difference {e:.2e}, LK transform difference {d:.2e}");
}

#[test]
fn burn_and_fused_agree_on_random_weights() {
    for pooling in [Pooling::Max, Pooling::Avg] {
        let w = PointNetWeights::random(
            PointNetConfig {
                pooling,
                ..PointNetConfig::default()
            },
            7,
        );
        check(&w, &format!("random {pooling:?}"));
    }
}

#[test]
fn burn_and_fused_agree_on_the_learning3d_checkpoint() {
    let Some(path) = pnlk_io::shared_for_test(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        "fixtures/learning3d_exp_pnlk_best_model.t7",
    ) else {
        return;
    };
    for pooling in [Pooling::Max, Pooling::Avg] {
        let base = PointNetConfig {
            pooling,
            ..PointNetConfig::default()
        };
        let w = pnlk::checkpoint::load_model(&path, &base).unwrap().weights;
        check(&w, &format!("learning3d {pooling:?}"));
    }
}

#[test]
fn mask_keeps_points_out_of_the_pooling_and_weights_round_trip() {
    let device = Device::flex();
    for pooling in [Pooling::Max, Pooling::Avg] {
        let cfg = PointNetModelConfig::new()
            .with_widths(vec![3, 16, 32])
            .with_pooling(pooling);
        let model = cfg.init(&device);
        let w = model.to_weights(&cfg);
        let again = PointNet::from_weights(&w, &device)
            .unwrap()
            .to_weights(&cfg);
        assert_eq!(w, again);
        // Two clouds in one batch, each masked by what a sensor sees of it (different
        // counts, scattered through the cloud).
        let clouds = [cloud(50, 4), cloud(50, 5)];
        let masks = [
            pnlk_geom::partial::depth_mask(&clouds[0], [0.0, 0.0, 3.0]).unwrap(),
            pnlk_geom::partial::depth_mask(&clouds[1], [3.0, 1.0, 0.0]).unwrap(),
        ];
        let flat: Vec<f32> = clouds.iter().flatten().flatten().copied().collect();
        let x = Tensor::<3>::from_data(TensorData::new(flat, [2, 50, 3]), &device);
        let bits: Vec<f32> = masks
            .iter()
            .flatten()
            .map(|&v| f32::from(u8::from(v)))
            .collect();
        let m = Tensor::<2>::from_data(TensorData::new(bits, [2, 50]), &device);
        let masked = model
            .forward(x, Some(m))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let visible: Vec<Vec<[f32; 3]>> = clouds
            .iter()
            .zip(&masks)
            .map(|(c, m)| {
                c.iter()
                    .zip(m)
                    .filter(|(_, v)| **v)
                    .map(|(p, _)| *p)
                    .collect()
            })
            .collect();
        assert_ne!(visible[0].len(), visible[1].len());
        let fused = FusedPointNet::new(&w)
            .unwrap()
            .with_precision(Precision::F32);
        let e = rel(&masked, &fused.features(&[&visible[0], &visible[1]]));
        assert!(
            e < 1e-5,
            "{pooling:?}: masked pooling differs from pooling the visible points by {e:e}"
        );
    }
}
