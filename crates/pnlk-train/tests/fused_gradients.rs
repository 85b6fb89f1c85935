//! The hand-written reverse pass of the fused training engine against central finite
//! differences of the same loss.

use pnlk::model::{PointNetConfig, PointNetWeights, Pooling};
use pnlk_geom::{Se3, Twist, rng};
use pnlk_train::fused::{Mlp, MlpGrads, StepConfig, TrainPair, lk_step};
use rand::Rng;

fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut r = rng(seed);
    // An anisotropic, lopsided blob, so no rotation is a symmetry.
    (0..n)
        .map(|_| {
            let (x, y, z): (f32, f32, f32) = (r.random(), r.random(), r.random());
            [
                x * 0.8 - 0.3,
                y * y * 0.5 - 0.2,
                z * 0.3 - 0.1 + 0.2 * x * y,
            ]
        })
        .collect()
}

fn small_mlp(pooling: Pooling, seed: u64) -> Mlp {
    let config = PointNetConfig {
        widths: vec![3, 16, 16, 32],
        pooling,
        ..PointNetConfig::default()
    };
    let mut m = Mlp::from_weights(&PointNetWeights::random(config, seed)).unwrap();
    m.normalise_layers(&cloud(256, seed + 1));
    m
}

/// The MLP's outputs at one point, in `f64`: the reference the reverse pass is checked against.
fn outputs_f64(m: &Mlp, p: [f64; 3]) -> Vec<f64> {
    let mut h = p.to_vec();
    for l in 0..m.w.len() {
        let cin = h.len();
        h = (0..m.b[l].len())
            .map(|o| {
                let z: f64 = (0..cin).map(|i| m.w[l][o * cin + i] as f64 * h[i]).sum();
                (z + m.b[l][o] as f64).max(0.0)
            })
            .collect();
    }
    h
}

fn get(m: &Mlp, layer: usize, i: usize, bias: bool) -> f32 {
    if bias { m.b[layer][i] } else { m.w[layer][i] }
}

fn set(m: &mut Mlp, layer: usize, i: usize, bias: bool, v: f32) {
    if bias {
        m.b[layer][i] = v
    } else {
        m.w[layer][i] = v
    }
}

fn grad(g: &MlpGrads, layer: usize, i: usize, bias: bool) -> f64 {
    (if bias { g.b[layer][i] } else { g.w[layer][i] }) as f64
}

/// Compares the analytic gradient with central differences on 40 random parameters; returns
/// how many agree.
fn check(pooling: Pooling, detach: bool) -> (usize, usize) {
    check_it(pooling, detach, 3, false)
}

fn check_it(pooling: Pooling, detach: bool, iterations: usize, pose_norm: bool) -> (usize, usize) {
    let mlp = small_mlp(pooling, 3);
    let n = 64;
    let t = [cloud(n, 10), cloud(n, 11)];
    let igts = [
        Se3::exp(&Twist::from_column_slice(&[
            0.3, -0.2, 0.25, 0.05, -0.04, 0.03,
        ])),
        Se3::exp(&Twist::from_column_slice(&[
            -0.1, 0.35, 0.1, -0.03, 0.02, 0.06,
        ])),
    ];
    let s: Vec<Vec<[f32; 3]>> = (0..2)
        .map(|i| {
            cloud(64, 20 + i)
                .iter()
                .map(|p| igts[i as usize].apply_f32(*p))
                .collect()
        })
        .collect();
    let pairs: Vec<TrainPair> = (0..2)
        .map(|i| TrainPair {
            template: &t[i],
            source: &s[i],
            igt: igts[i],
        })
        .collect();
    // A large finite-difference step for J keeps f32 round-off in J (and so in the loss
    // differences below) small; the reverse pass is exact for any step.
    let cfg = StepConfig {
        iterations,
        delta: 0.1,
        detach_jacobian: detach,
        normalise_features: false,
        feature_weight: 0.01,
        translation_weight: 3.0,
        pose_norm,
        // The truth term too, so that its reverse pass is checked against differences.
        truth_feature_weight: 0.02,
    };
    let out = lk_step(&mlp, &pairs, &cfg).unwrap();
    assert!(out.loss.iter().all(|v| v.is_finite()));
    let loss = |m: &Mlp| {
        // Differences of a loss that is not itself differentiated (detached J) would differ
        // from the analytic value: the check below only runs the full gradient against FD.
        lk_step(m, &pairs, &cfg).unwrap().loss[0]
    };
    let mut r = rng(77);
    let (mut agree, mut testable) = (0, 0);
    let gmax = out.grads.norm();
    let fd = |layer: usize, i: usize, bias: bool, h: f32| {
        let v = get(&mlp, layer, i, bias);
        let mut a = mlp.clone();
        set(&mut a, layer, i, bias, v + h);
        let mut b = mlp.clone();
        set(&mut b, layer, i, bias, v - h);
        (loss(&a) - loss(&b)) / (2.0 * h as f64)
    };
    for _ in 0..40 {
        let layer = r.random_range(0..mlp.w.len());
        let bias = r.random_bool(0.3);
        let len = if bias {
            mlp.b[layer].len()
        } else {
            mlp.w[layer].len()
        };
        let i = r.random_range(0..len);
        // ReLU and max-pool kinks make the loss piecewise smooth: only a parameter whose
        // differences agree at two step sizes is in a smooth stretch, and testable.
        let (d1, d2) = (fd(layer, i, bias, 1e-3), fd(layer, i, bias, 5e-4));
        if (d1 - d2).abs() > 0.02 * d1.abs().max(d2.abs()) + 1e-3 * gmax {
            continue;
        }
        testable += 1;
        let an = grad(&out.grads, layer, i, bias);
        if (d2 - an).abs() <= 0.05 * d2.abs().max(an.abs()) + 2e-3 * gmax {
            agree += 1;
        } else {
            eprintln!(
                "layer {layer} {} {i}: analytic {an:.6e}, differences {d2:.6e}",
                if bias { "b" } else { "w" }
            );
        }
    }
    eprintln!("{agree} of {testable} testable parameters agree");
    assert!(
        testable >= 15,
        "only {testable} parameters in a smooth stretch"
    );
    (agree, testable)
}

#[test]
fn full_gradient_matches_finite_differences_max_pool() {
    let (agree, n) = check(Pooling::Max, false);
    // f32 round-off through the loop can spoil a difference now and then.
    assert!(agree * 10 >= n * 9, "{agree}/{n} agree");
}

#[test]
fn full_gradient_matches_finite_differences_with_the_norm_pose_term() {
    let (agree, n) = check_it(Pooling::Max, false, 3, true);
    assert!(agree * 10 >= n * 9, "{agree}/{n} agree");
}

#[test]
fn full_gradient_matches_finite_differences_avg_pool() {
    let (agree, n) = check(Pooling::Avg, false);
    assert!(agree * 10 >= n * 9, "{agree}/{n} agree");
}

#[test]
fn detached_jacobian_gives_a_different_gradient() {
    let mlp = small_mlp(Pooling::Max, 3);
    let t = cloud(64, 10);
    let igt = Se3::exp(&Twist::from_column_slice(&[
        0.3, -0.2, 0.25, 0.05, -0.04, 0.03,
    ]));
    let s: Vec<[f32; 3]> = cloud(64, 20).iter().map(|p| igt.apply_f32(*p)).collect();
    let pairs = [TrainPair {
        template: &t,
        source: &s,
        igt,
    }];
    let mut cfg = StepConfig {
        iterations: 3,
        delta: 0.01,
        detach_jacobian: false,
        normalise_features: true,
        feature_weight: 1.0,
        translation_weight: 1.0,
        pose_norm: false,
        truth_feature_weight: 0.0,
    };
    let full = lk_step(&mlp, &pairs, &cfg).unwrap();
    cfg.detach_jacobian = true;
    let det = lk_step(&mlp, &pairs, &cfg).unwrap();
    // Same forward, so the same loss; a different gradient.
    assert_eq!(full.loss, det.loss);
    let diff: f64 = full
        .grads
        .w
        .iter()
        .flatten()
        .zip(det.grads.w.iter().flatten())
        .map(|(a, b)| ((a - b) as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(diff > 1e-3 * full.grads.norm(), "{diff}");
}

#[test]
fn mlp_backward_matches_finite_differences_at_the_points() {
    // d/dp of Σ_c w_c·y_c(p) for single points.
    let mlp = small_mlp(Pooling::Max, 5);
    let pts = cloud(8, 30);
    let k = 32;
    let wts: Vec<f32> = (0..k).map(|c| ((c * 7 % 11) as f32 - 5.0) / 5.0).collect();
    let gy: Vec<f32> = (0..pts.len()).flat_map(|_| wts.clone()).collect();
    let mut g = MlpGrads::zeros(&mlp);
    let gp = mlp.backward(&pts, &gy, &mut g, true);
    // The same MLP in f64, point by point.
    let value = |p: [f64; 3]| -> f64 {
        outputs_f64(&mlp, p)
            .iter()
            .zip(&wts)
            .map(|(a, b)| a * *b as f64)
            .sum()
    };
    for (p, g) in pts.iter().zip(&gp) {
        let p = p.map(|v| v as f64);
        for d in 0..3 {
            let h = 1e-7;
            let (mut a, mut b) = (p, p);
            a[d] += h;
            b[d] -= h;
            let fd = (value(a) - value(b)) / (2.0 * h);
            assert!(
                (fd - g[d] as f64).abs() < 1e-3 * fd.abs().max(1.0),
                "{fd} vs {}",
                g[d]
            );
        }
    }
}

#[test]
fn mlp_backward_matches_finite_differences_at_the_weights() {
    let mlp = small_mlp(Pooling::Avg, 6);
    let pts = cloud(3000, 31);
    let k = 32;
    let wts: Vec<f32> = (0..k).map(|c| ((c * 5 % 13) as f32 - 6.0) / 6.0).collect();
    let gy: Vec<f32> = (0..pts.len()).flat_map(|_| wts.clone()).collect();
    let mut g = MlpGrads::zeros(&mlp);
    mlp.backward(&pts, &gy, &mut g, false);
    let value = |m: &Mlp| -> f64 {
        let mut total = 0.0;
        for p in &pts {
            let h = outputs_f64(m, p.map(|v| v as f64));
            total += h.iter().zip(&wts).map(|(a, b)| a * *b as f64).sum::<f64>();
        }
        total
    };
    for l in 0..mlp.w.len() {
        for i in [0, 7, 100 % mlp.w[l].len(), mlp.w[l].len() - 1] {
            let h = 1e-4f32;
            let mut a = mlp.clone();
            a.w[l][i] += h;
            let mut b = mlp.clone();
            b.w[l][i] -= h;
            let fd = (value(&a) - value(&b)) / (2.0 * h as f64);
            let an = g.w[l][i] as f64;
            assert!(
                (fd - an).abs() < 2e-2 * fd.abs().max(1.0),
                "layer {l} w {i}: {an} vs {fd}"
            );
        }
    }
}

#[test]
fn sparse_backward_over_many_blocks_equals_the_dense_one() {
    // 1500 points (several of the reverse pass's blocks), two active channels per point: the
    // sparse path must give what the dense path gives for the same output gradient.
    let mlp = small_mlp(Pooling::Max, 7);
    let pts = cloud(1500, 32);
    let k = 32;
    let mut entries = Vec::new();
    let mut dense = vec![0f32; pts.len() * k];
    for (r, p) in pts.iter().enumerate() {
        let y = outputs_f64(&mlp, p.map(|v| v as f64));
        let active: Vec<usize> = (0..k).filter(|&c| y[c] > 1e-3).collect();
        for &c in active.iter().skip(r % 3).step_by(5).take(2) {
            let g = ((r * 7 + c * 3) % 11) as f32 / 11.0 - 0.5;
            entries.push((r, c, g));
            dense[r * k + c] += g;
        }
    }
    assert!(entries.len() > 2000, "{} entries", entries.len());
    let (mut gs, mut gd) = (MlpGrads::zeros(&mlp), MlpGrads::zeros(&mlp));
    let ps = mlp.backward_sparse(&pts, &entries, &mut gs, true);
    let pd = mlp.backward(&pts, &dense, &mut gd, true);
    assert_eq!(ps.len(), pts.len());
    for (a, b) in ps.iter().zip(&pd) {
        for d in 0..3 {
            assert!(
                (a[d] - b[d]).abs() <= 1e-5 * b[d].abs().max(1.0),
                "{a:?} vs {b:?}"
            );
        }
    }
    for (l, (a, b)) in gs.w.iter().zip(&gd.w).enumerate() {
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-4 * y.abs().max(1.0),
                "layer {l}: {x} vs {y}"
            );
        }
    }
    let norm = gs.norm();
    assert!(norm > 1.0, "the gradient should not vanish: {norm}");
}

/// Partial views (issue 13): each pair keeps only what a sensor sees, so the clouds of one
/// batch differ in size. The batch's loss and gradient are the means of each pair's alone.
#[test]
fn a_batch_of_clouds_of_different_sizes_is_the_mean_of_its_pairs() {
    for pooling in [Pooling::Max, Pooling::Avg] {
        let mlp = small_mlp(pooling, 21);
        let full = [cloud(300, 22), cloud(300, 23)];
        let sensors = [[0.0, 0.0, 3.0], [3.0, -1.0, 0.5]];
        let visible: Vec<Vec<[f32; 3]>> = full
            .iter()
            .zip(sensors)
            .map(|(c, s)| {
                let mask = pnlk_geom::partial::depth_mask(c, s).unwrap();
                c.iter()
                    .zip(&mask)
                    .filter(|(_, m)| **m)
                    .map(|(p, _)| *p)
                    .collect()
            })
            .collect();
        assert_ne!(visible[0].len(), visible[1].len());
        let igts = [
            Se3::exp(&Twist::new(0.2, -0.1, 0.15, 0.05, 0.0, -0.02)),
            Se3::exp(&Twist::new(-0.1, 0.2, 0.05, 0.0, 0.03, 0.01)),
        ];
        let moved: Vec<Vec<[f32; 3]>> = visible
            .iter()
            .zip(&igts)
            .map(|(v, g)| v.iter().map(|p| g.apply_f32(*p)).collect())
            .collect();
        let pair = |i: usize| TrainPair {
            template: &visible[i],
            source: &moved[i],
            igt: igts[i],
        };
        let cfg = StepConfig {
            iterations: 2,
            delta: 0.05,
            detach_jacobian: false,
            normalise_features: true,
            feature_weight: 1.0,
            translation_weight: 1.0,
            pose_norm: false,
            truth_feature_weight: 0.0,
        };
        let both = lk_step(&mlp, &[pair(0), pair(1)], &cfg).unwrap();
        let one = [
            lk_step(&mlp, &[pair(0)], &cfg).unwrap(),
            lk_step(&mlp, &[pair(1)], &cfg).unwrap(),
        ];
        for t in 0..3 {
            let mean = (one[0].loss[t] + one[1].loss[t]) / 2.0;
            assert!(
                (both.loss[t] - mean).abs() <= 1e-5 * mean.abs().max(1e-3),
                "{pooling:?} loss term {t}: {} against the mean {mean}",
                both.loss[t]
            );
        }
        let (mut diff, mut size) = (0f64, 0f64);
        for l in 0..both.grads.w.len() {
            for (i, g) in both.grads.w[l].iter().enumerate() {
                let mean = (one[0].grads.w[l][i] + one[1].grads.w[l][i]) as f64 / 2.0;
                diff = diff.max((*g as f64 - mean).abs());
                size = size.max(mean.abs());
            }
        }
        assert!(
            diff <= 1e-3 * size,
            "{pooling:?}: gradients differ by {diff:e} (largest {size:e})"
        );
    }
}
