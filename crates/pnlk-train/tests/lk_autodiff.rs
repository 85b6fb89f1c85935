//! The differentiable loop: its SE(3) pieces against pnlk-geom, the loop against the fused
//! inference path, and gradients that flow and train.

use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::TensorData;
use pnlk::lk::{LkConfig, register_points};
use pnlk::model::{FusedPointNet, PointNetConfig, PointNetWeights, Pooling, Precision};
use pnlk_geom::{Se3, Twist, rng, shapes};
use pnlk_train::lk::{TrainLkConfig, lk_forward, lk_loss};
use pnlk_train::{PointNet, PointNetModelConfig, se3};

fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

fn twists() -> Vec<[f64; 6]> {
    vec![
        [0.0; 6],
        [1e-4, -2e-4, 5e-5, 0.1, 0.2, 0.3],
        [0.3, -0.2, 0.25, 0.1, 0.05, -0.08],
        [1.5, 0.7, -1.1, -0.5, 0.4, 2.0],
    ]
}

#[test]
fn exp_inverse_and_transform_match_the_f64_geometry() {
    let device = Device::flex();
    let xs = twists();
    let flat: Vec<f32> = xs.iter().flatten().map(|&v| v as f32).collect();
    let g = to_vec(se3::exp(Tensor::<2>::from_data(
        TensorData::new(flat, [xs.len(), 6]),
        &device,
    )));
    for (i, x) in xs.iter().enumerate() {
        let want = Se3::exp(&Twist::from_row_slice(x)).to_rows();
        for r in 0..4 {
            for c in 0..4 {
                assert!(
                    (g[i * 16 + r * 4 + c] as f64 - want[r][c]).abs() < 1e-6,
                    "twist {i} ({r},{c})"
                );
            }
        }
    }
    // A symmetric positive definite matrix and its inverse.
    let a = nalgebra::Matrix6::<f64>::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 * 0.1);
    let h = a.transpose() * a + nalgebra::Matrix6::identity();
    let hv: Vec<f32> = h.transpose().iter().map(|&v| v as f32).collect(); // row-major
    let inv = to_vec(se3::inverse(Tensor::<3>::from_data(
        TensorData::new(hv, [1, 6, 6]),
        &device,
    )));
    let want = h.try_inverse().unwrap();
    for r in 0..6 {
        for c in 0..6 {
            assert!((inv[r * 6 + c] as f64 - want[(r, c)]).abs() < 1e-5);
        }
    }
}

fn clouds(n: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Se3) {
    clouds_moved(n, Twist::new(0.2, -0.1, 0.15, 0.05, 0.02, -0.04))
}

fn clouds_moved(n: usize, xi: Twist) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Se3) {
    let mut c = shapes::asymmetric_assembly()
        .sample_surface(n, &mut rng(3))
        .unwrap()
        .without_normals();
    c.normalize_unit_box().unwrap();
    let igt = Se3::exp(&xi);
    let p1 = c.transformed(&igt);
    (c.points().to_vec(), p1.points().to_vec(), igt)
}

fn batch(pts: &[[f32; 3]], device: &Device) -> Tensor<3> {
    Tensor::from_data(
        TensorData::new(
            pts.iter().flatten().copied().collect::<Vec<_>>(),
            [1, pts.len(), 3],
        ),
        device,
    )
}

#[test]
fn the_burn_loop_computes_what_the_inference_loop_does() {
    let device = Device::flex();
    let w = PointNetWeights::random(
        PointNetConfig {
            widths: vec![3, 32, 64, 128],
            pooling: Pooling::Max,
            bn_eps: 1e-5,
        },
        4,
    );
    let model = PointNet::from_weights(&w, &device).unwrap();
    let (p0, p1, _) = clouds(300);
    let cfg = TrainLkConfig {
        iterations: 5,
        update_batch_norm: false,
        ..TrainLkConfig::default()
    };
    let out = lk_forward(&model, batch(&p0, &device), batch(&p1, &device), &cfg);
    let g = to_vec(out.g);
    let fused = FusedPointNet::new(&w)
        .unwrap()
        .with_precision(Precision::F32);
    let r = register_points(
        &fused,
        &p1,
        &p0,
        &LkConfig {
            max_iterations: 5,
            xtol: -1.0,
            ..LkConfig::reference()
        },
    )
    .unwrap();
    let want = r.transform.to_rows();
    let d = (0..16)
        .map(|i| (g[i] as f64 - want[i / 4][i % 4]).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-3, "burn and fused loops differ by {d}");
}

#[test]
fn gradients_flow_through_the_unrolled_loop_and_training_lowers_the_loss() {
    let device = Device::flex().autodiff();
    // A seeded start: burn's own initialisation draws from an unseeded generator, and a few of
    // its draws raised the loss in 20 steps once in CI (seeds 1-12 all lower it).
    let cfg = PointNetModelConfig::new().with_widths(vec![3, 16, 32, 64]);
    let mut model =
        PointNet::from_weights(&PointNetWeights::random(cfg.to_pnlk(), 7), &device).unwrap();
    // A large motion, which the untrained network does not undo in 3 updates.
    let (p0, p1, igt) = clouds_moved(128, Twist::new(0.6, -0.5, 0.4, 0.1, 0.05, -0.1));
    let igt_t = Tensor::<3>::from_data(
        TensorData::new(
            igt.to_rows()
                .iter()
                .flatten()
                .map(|&v| v as f32)
                .collect::<Vec<_>>(),
            [1, 4, 4],
        ),
        &device,
    );
    let lk = TrainLkConfig {
        iterations: 3,
        ..TrainLkConfig::default()
    };
    let mut opt = AdamConfig::new().init();
    let mut losses = Vec::new();
    for step in 0..20 {
        let out = lk_forward(&model, batch(&p0, &device), batch(&p1, &device), &lk);
        let (loss, _, pose) = lk_loss(&out, igt_t.clone(), true);
        losses.push(to_vec(pose.clone())[0]);
        let grads = loss.backward();
        if step == 0 {
            let gw = to_vec(
                model.layers[0]
                    .weight
                    .grad(&grads)
                    .expect("a gradient on the first layer"),
            );
            assert!(
                gw.iter().all(|v| v.is_finite()) && gw.iter().any(|v| *v != 0.0),
                "gradients must be finite and non-zero"
            );
        }
        let grads = GradientsParams::from_grads(grads, &model);
        model = opt.step(1e-2, model, grads);
    }
    let (first, last) = (losses[0], *losses.last().unwrap());
    assert!(
        last.is_finite() && last < first,
        "pose loss {first} → {last}"
    );
}
