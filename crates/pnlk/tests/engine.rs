//! The fused forward against a plain reference implementation, the analytic Jacobian against
//! finite differences, degenerate inputs, batches and scaling. Random weights: no files needed.

use pnlk::lk::{
    JacobianKind, LkConfig, LkStatus, prepare_template, register_batch, register_batch_pruned,
    register_points,
};
use pnlk::model::{
    FeatureExtractor, FusedPointNet, PointNetConfig, PointNetWeights, Pooling, Precision,
};
use pnlk::register::{RegisterOptions, register};
use pnlk_geom::{PointCloud, Se3, Twist, rng, shapes};

/// φ computed the plain way, in f64, with BatchNorm unfolded.
fn naive(w: &PointNetWeights, pts: &[[f32; 3]]) -> Vec<f64> {
    let k = w.config.dim();
    let mut pooled = vec![
        if w.config.pooling == Pooling::Max {
            f64::NEG_INFINITY
        } else {
            0.0
        };
        k
    ];
    for p in pts {
        let mut h: Vec<f64> = p.iter().map(|&v| v as f64).collect();
        for l in &w.layers {
            let cout = l.bias.len();
            let cin = h.len();
            let mut z: Vec<f64> = (0..cout)
                .map(|o| {
                    l.bias[o] as f64
                        + (0..cin)
                            .map(|i| l.weight[o * cin + i] as f64 * h[i])
                            .sum::<f64>()
                })
                .collect();
            if let Some(bn) = &l.bn {
                for o in 0..cout {
                    z[o] = (z[o] - bn.mean[o] as f64) / (bn.var[o] as f64 + w.config.bn_eps).sqrt()
                        * bn.gamma[o] as f64
                        + bn.beta[o] as f64;
                }
            }
            h = z.into_iter().map(|v| v.max(0.0)).collect();
        }
        for c in 0..k {
            pooled[c] = if w.config.pooling == Pooling::Max {
                pooled[c].max(h[c])
            } else {
                pooled[c] + h[c]
            };
        }
    }
    if w.config.pooling == Pooling::Avg {
        pooled.iter_mut().for_each(|v| *v /= pts.len() as f64);
    }
    pooled
}

/// `‖a − b‖` and `‖b‖` (Euclidean, over all entries).
fn difference_and_norm(a: &[f64], b: &[f64]) -> (f64, f64) {
    let d = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
    (d.sqrt(), b.iter().map(|y| y * y).sum::<f64>().sqrt())
}

fn weights(pooling: Pooling, seed: u64) -> PointNetWeights {
    let mut w = PointNetWeights::random(
        PointNetConfig {
            widths: vec![3, 32, 48, 64, 300],
            pooling,
            bn_eps: 1e-5,
        },
        seed,
    );
    // Non-trivial BatchNorm statistics.
    let mut r = rng(seed + 1);
    for l in &mut w.layers {
        let bn = l.bn.as_mut().unwrap();
        for v in bn.mean.iter_mut() {
            *v = rand::Rng::random::<f32>(&mut r) * 0.2 - 0.1;
        }
        for v in bn.var.iter_mut() {
            *v = 0.5 + rand::Rng::random::<f32>(&mut r);
        }
        for v in bn.gamma.iter_mut() {
            *v = 0.5 + rand::Rng::random::<f32>(&mut r);
        }
    }
    w
}

fn cloud(n: usize, seed: u64) -> PointCloud {
    let mut c = shapes::asymmetric_assembly()
        .sample_surface(n, &mut rng(seed))
        .unwrap()
        .without_normals();
    c.normalize_unit_box().unwrap();
    c
}

#[test]
fn fused_forward_matches_the_plain_computation() {
    // bf16 (where the CPU has it, max pooling only) rounds the last layer's inputs and
    // weights to 8 mantissa bits: held to 1% of the largest feature instead of 1e-5.
    let mut cases = vec![
        (Pooling::Max, Precision::F32, 1e-5),
        (Pooling::Avg, Precision::F32, 1e-5),
    ];
    if Precision::fastest() == Precision::Bf16 {
        cases.push((Pooling::Max, Precision::Bf16, 1e-2));
    } else {
        eprintln!("bf16 case skipped: this CPU has no AVX512-BF16");
    }
    for (pooling, precision, tol) in cases {
        let w = weights(pooling, 3);
        let net = FusedPointNet::new(&w).unwrap().with_precision(precision);
        assert_eq!(net.precision(), precision);
        let big = cloud(2000, 4);
        let clouds: Vec<PointCloud> = [1usize, 127, 128, 300, 1000]
            .iter()
            .map(|&n| big.resample(n, &mut rng(n as u64)).unwrap())
            .collect();
        let refs: Vec<&[[f32; 3]]> = clouds.iter().map(|c| c.points()).collect();
        let f = net.features(&refs);
        for (i, c) in clouds.iter().enumerate() {
            let want = naive(&w, c.points());
            let got = &f[i * 300..(i + 1) * 300];
            let err = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (*a as f64 - b).abs())
                .fold(0.0, f64::max);
            let scale = want.iter().fold(0.0f64, |a, b| a.max(b.abs()));
            assert!(
                err <= tol * scale.max(1.0),
                "{pooling:?} {precision:?}, {} points: max error {err:e}",
                c.len()
            );
        }
    }
}

#[test]
fn a_narrowed_network_gives_the_chosen_channels_of_the_full_features_and_their_jacobian() {
    for pooling in [Pooling::Max, Pooling::Avg] {
        let net = FusedPointNet::new(&weights(pooling, 5)).unwrap();
        let channels: Vec<usize> = vec![0, 7, 8, 150, 151, 299];
        let narrow = FeatureExtractor::narrowed(&net, &channels).expect("the fused net narrows");
        assert_eq!(narrow.dim(), channels.len());
        assert_eq!(narrow.pooling(), pooling);
        let clouds = [cloud(300, 6), cloud(129, 7)];
        let refs: Vec<&[[f32; 3]]> = clouds.iter().map(|c| c.points()).collect();
        let (full, few) = (net.features(&refs), narrow.features(&refs));
        for i in 0..refs.len() {
            for (j, &c) in channels.iter().enumerate() {
                let (a, b) = (few[i * channels.len() + j], full[i * 300 + c]);
                assert!(
                    (a - b).abs() <= 1e-5 * b.abs().max(1.0),
                    "{pooling:?} {c}: {a} {b}"
                );
            }
        }
        if pooling == Pooling::Max {
            let (_, jf) = net.analytic_jacobian(refs[0]).unwrap();
            let (_, jn) = narrow.analytic_jacobian(refs[0]).unwrap();
            for (j, &c) in channels.iter().enumerate() {
                for d in 0..6 {
                    let (a, b) = (jn[j * 6 + d], jf[c * 6 + d]);
                    assert!(
                        (a - b).abs() <= 1e-4 * b.abs().max(1.0),
                        "J {c},{d}: {a} {b}"
                    );
                }
            }
        }
    }
}

#[test]
fn analytic_jacobian_agrees_with_finite_differences() {
    let w = weights(Pooling::Max, 5);
    let net = FusedPointNet::new(&w).unwrap();
    let c = cloud(500, 6);
    let mut q = c.clone();
    q.centre().unwrap();
    let fd = prepare_template(
        &net,
        q.points(),
        &LkConfig {
            delta: 1e-3,
            ..LkConfig::default()
        },
    )
    .unwrap();
    let an = prepare_template(
        &net,
        q.points(),
        &LkConfig {
            jacobian: JacobianKind::Analytic,
            ..LkConfig::default()
        },
    )
    .unwrap();
    let f_err = fd
        .features
        .iter()
        .zip(&an.features)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(f_err < 1e-4, "f0 differs by {f_err}");
    let (num, den) = difference_and_norm(&an.jacobian, &fd.jacobian);
    let mut per: Vec<f64> = (0..300)
        .map(|c| {
            let a = &fd.jacobian[c * 6..c * 6 + 6];
            let b = &an.jacobian[c * 6..c * 6 + 6];
            let d: f64 = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt();
            d / b.iter().map(|y| y * y).sum::<f64>().sqrt().max(1e-12)
        })
        .collect();
    per.sort_by(f64::total_cmp);
    // Most channels agree to O(δ); the rest are channels whose arg-max switches within δ,
    // where the backward difference jumps (PointNetLK Revisited, Sec. 3).
    let share_close = per.iter().filter(|&&e| e < 1e-2).count() as f64 / per.len() as f64;
    assert!(
        per[per.len() / 2] < 1e-3,
        "median per-channel relative difference {:e}",
        per[per.len() / 2]
    );
    assert!(
        share_close > 0.8,
        "only {share_close} of the channels agree to 1%"
    );
    assert!(num / den < 0.5, "overall relative difference {}", num / den);
    // Average pooling has no analytic Jacobian: a clear error.
    let avg = FusedPointNet::new(&weights(Pooling::Avg, 5)).unwrap();
    assert!(
        prepare_template(
            &avg,
            q.points(),
            &LkConfig {
                jacobian: JacobianKind::Analytic,
                ..LkConfig::default()
            }
        )
        .is_err()
    );
}

#[test]
fn degenerate_templates_report_a_singular_jacobian() {
    let net = FusedPointNet::new(&weights(Pooling::Max, 7)).unwrap();
    let same = vec![[0.3f32, -0.2, 0.1]; 200];
    let line: Vec<[f32; 3]> = (0..200).map(|i| [i as f32 / 200.0, 0.0, 0.0]).collect();
    let source = cloud(200, 8);
    for (name, t) in [("all points equal", &same), ("a line", &line)] {
        let r = register_points(&net, source.points(), t, &LkConfig::default()).unwrap();
        assert_eq!(r.status, LkStatus::SingularJacobian, "{name}");
        assert!(!r.converged && r.iterations == 0, "{name}");
        assert!(
            r.transform.to_matrix().iter().all(|v| v.is_finite()),
            "{name}"
        );
        assert!(r.residual.is_finite(), "{name}");
    }
    // A plane is not singular for the twist; whatever happens, nothing is NaN.
    let plane: Vec<[f32; 3]> = (0..400)
        .map(|i| [(i % 20) as f32 / 20.0, (i / 20) as f32 / 20.0 * 0.7, 0.0])
        .collect();
    let r = register_points(&net, source.points(), &plane, &LkConfig::default()).unwrap();
    assert!(r.transform.to_matrix().iter().all(|v| v.is_finite()) && r.residual.is_finite());
    // Empty and NaN inputs are errors, not panics.
    assert!(register_points(&net, &[], &plane, &LkConfig::default()).is_err());
    assert!(register_points(&net, &[[f32::NAN, 0.0, 0.0]], &plane, &LkConfig::default()).is_err());
    assert!(
        prepare_template(
            &net,
            &plane,
            &LkConfig {
                delta: 0.0,
                ..LkConfig::default()
            }
        )
        .is_err()
    );
}

#[test]
fn a_batch_gives_each_pair_its_own_result_and_stops_each_on_its_own() {
    let net = FusedPointNet::new(&weights(Pooling::Max, 9)).unwrap();
    let t = cloud(400, 10);
    let moved = t.transformed(&Se3::exp(&Twist::new(0.1, 0.05, -0.08, 0.02, 0.0, 0.01)));
    let cfg = LkConfig {
        max_iterations: 15,
        ..LkConfig::default()
    };
    let tp = prepare_template(&net, t.points(), &cfg).unwrap();
    let batch = register_batch(&net, &[(&tp, t.points()), (&tp, moved.points())], &cfg).unwrap();
    // The identical pair stops at once (Δξ = 0 exactly).
    assert_eq!(
        (batch[0].iterations, batch[0].status),
        (0, LkStatus::Converged)
    );
    assert!(batch[0].residual == 0.0);
    let alone = register_points(&net, moved.points(), t.points(), &cfg).unwrap();
    assert_eq!(batch[1], alone, "a batch computes what a single call does");
    assert!(batch[1].iterations > 0);
    let traj = register_points(
        &net,
        moved.points(),
        t.points(),
        &LkConfig {
            record_trajectory: true,
            ..cfg
        },
    )
    .unwrap();
    assert_eq!(traj.trajectory.len(), traj.iterations + 1);
    assert_eq!(*traj.trajectory.last().unwrap(), traj.transform);
}

#[test]
fn a_pruned_batch_keeps_the_smallest_residuals_and_runs_the_survivors_on() {
    let net = FusedPointNet::new(&weights(Pooling::Max, 9)).unwrap();
    let t = cloud(300, 10);
    let starts: Vec<PointCloud> = (0..6)
        .map(|i| {
            let a = 0.15 * i as f64;
            t.transformed(&Se3::exp(&Twist::new(
                a,
                -0.5 * a,
                0.3,
                0.02 * a,
                0.0,
                0.01,
            )))
        })
        .collect();
    let cfg = LkConfig {
        max_iterations: 5,
        xtol: -1.0,
        ..LkConfig::default()
    };
    let tp = prepare_template(&net, t.points(), &cfg).unwrap();
    let pairs: Vec<_> = starts.iter().map(|s| (&tp, s.points())).collect();
    let pruned = register_batch_pruned(&net, &pairs, &cfg, &[3, 1]).unwrap();
    // What the pruning should keep, from unpruned runs of 1 and 2 updates.
    let after = |n: usize, among: &[usize]| -> Vec<usize> {
        let run = register_batch(
            &net,
            &pairs,
            &LkConfig {
                max_iterations: n,
                ..cfg
            },
        )
        .unwrap();
        let mut order = among.to_vec();
        order.sort_by(|&a, &b| run[a].residual.total_cmp(&run[b].residual));
        order
    };
    let three: Vec<usize> = after(1, &[0, 1, 2, 3, 4, 5])[..3].to_vec();
    let one = after(2, &three)[0];
    for (i, r) in pruned.iter().enumerate() {
        assert_eq!(
            r.is_some(),
            i == one,
            "hypothesis {i}: kept {}",
            r.is_some()
        );
    }
    // The survivor runs on as if alone.
    let alone = register_batch(&net, &pairs[one..=one], &cfg)
        .unwrap()
        .remove(0);
    assert_eq!(pruned[one].as_ref(), Some(&alone));
    assert_eq!(alone.iterations, 5);
}

#[test]
fn registration_is_scale_covariant() {
    let net = FusedPointNet::new(&weights(Pooling::Max, 11)).unwrap();
    let t = cloud(600, 12);
    let g = Se3::exp(&Twist::new(0.05, -0.1, 0.07, 0.03, 0.01, -0.02));
    let s = t.transformed(&g);
    let big =
        |c: &PointCloud| PointCloud::new(c.points().iter().map(|p| p.map(|v| v * 250.0)).collect());
    let opts = RegisterOptions {
        points: 0,
        ..RegisterOptions::default()
    };
    let a = register(&net, &s, &t, &opts).unwrap();
    let b = register(&net, &big(&s), &big(&t), &opts).unwrap();
    assert!((a.transform.rotation - b.transform.rotation).abs().max() < 1e-4);
    assert!((a.transform.translation * 250.0 - b.transform.translation).norm() < 1e-3 * 250.0);
    assert!((b.scale / a.scale - 250.0).abs() < 1e-3);
    assert!(
        register(&net, &s, &PointCloud::new(vec![[1.0; 3]; 10]), &opts).is_err(),
        "a zero-extent template"
    );
}

#[test]
fn large_templates_take_the_sequential_jacobian_path_with_the_same_result() {
    // 20 000 points exceed the batched threshold; the Jacobian must equal the batched one of
    // the same cloud split into two halves evaluated... simply: equal to per-column forwards.
    let net = FusedPointNet::new(&weights(Pooling::Max, 13)).unwrap();
    let c = cloud(20_000, 14);
    let fd = LkConfig {
        jacobian: JacobianKind::FiniteDifference,
        ..LkConfig::default()
    };
    let t = prepare_template(&net, c.points(), &fd).unwrap();
    let mut q = c.clone();
    q.centre().unwrap();
    let f0 = net.features(&[q.points()]);
    assert_eq!(t.features, f0);
    let e = Se3::exp(&Twist::new(0.0, 0.0, -0.01, 0.0, 0.0, 0.0));
    let f3 = net.features(&[q.transformed(&e).points()]);
    for ch in 0..300 {
        let want = (f0[ch] as f64 - f3[ch] as f64) / 0.01;
        assert!((t.jacobian[ch * 6 + 2] - want).abs() < 1e-9, "channel {ch}");
    }
}

#[test]
fn a_one_layer_model_has_an_analytic_jacobian_that_agrees_with_finite_differences() {
    // One layer takes the forward's direct path; its arg-max must still name the points.
    let w = PointNetWeights::random(
        PointNetConfig {
            widths: vec![3, 64],
            pooling: Pooling::Max,
            bn_eps: 1e-5,
        },
        8,
    );
    let net = FusedPointNet::new(&w).unwrap();
    let mut q = cloud(300, 9);
    q.centre().unwrap();
    let (f, arg) = net.forward_argmax(&[q.points()]);
    for (c, (&v, &a)) in f.iter().zip(&arg).enumerate() {
        assert_eq!(
            a == u32::MAX,
            v == 0.0,
            "channel {c}: value {v}, arg-max {a}"
        );
    }
    let prepared = |jacobian| {
        prepare_template(
            &net,
            q.points(),
            &LkConfig {
                jacobian,
                delta: 1e-3,
                ..LkConfig::default()
            },
        )
        .unwrap()
    };
    let (fd, an) = (
        prepared(JacobianKind::FiniteDifference),
        prepared(JacobianKind::Analytic),
    );
    let (num, den) = difference_and_norm(&an.jacobian, &fd.jacobian);
    assert!(den > 0.0, "a zero Jacobian");
    assert!(num / den < 0.05, "relative difference {}", num / den);
}

#[test]
fn masked_features_pool_the_visible_points_and_name_bad_masks() {
    use pnlk::model::{
        FeatureExtractor, FusedPointNet, PointNetConfig, PointNetWeights, masked_features,
    };
    let net = FusedPointNet::new(&PointNetWeights::random(PointNetConfig::default(), 3)).unwrap();
    let a: Vec<[f32; 3]> = (0..300)
        .map(|i| {
            [
                (i as f32 * 0.37).sin(),
                (i as f32 * 0.11).cos(),
                i as f32 / 300.0,
            ]
        })
        .collect();
    let b: Vec<[f32; 3]> = a.iter().map(|p| [p[1], p[2], p[0]]).collect();
    let ma = pnlk_geom::partial::depth_mask(&a, [0.0, 0.0, 4.0]).unwrap();
    let mb = pnlk_geom::partial::depth_mask(&b, [4.0, 0.0, 0.0]).unwrap();
    let f = masked_features(&net, &[&a, &b], &[&ma, &mb]).unwrap();
    let visible = |c: &[[f32; 3]], m: &[bool]| -> Vec<[f32; 3]> {
        c.iter()
            .zip(m)
            .filter(|(_, s)| **s)
            .map(|(p, _)| *p)
            .collect()
    };
    let (va, vb) = (visible(&a, &ma), visible(&b, &mb));
    assert_eq!(f, net.features(&[&va, &vb]));
    // Pooling over a part differs from pooling over the whole.
    assert_ne!(&f[..net.dim()], &net.features(&[&a])[..]);
    let none = vec![false; a.len()];
    let e = masked_features(&net, &[&a], &[&none])
        .unwrap_err()
        .to_string();
    assert!(e.contains("no point visible"), "{e}");
    let e = masked_features(&net, &[&a], &[&ma[..10]])
        .unwrap_err()
        .to_string();
    assert!(e.contains("10 values for 300 points"), "{e}");
    assert!(masked_features(&net, &[&a, &b], &[&ma]).is_err());
}

/// With the built-in model, bf16 moves a feature far less than an independent resampling of
/// the same shape does (the noise the LK loop lives with: 4–5% as far on these pairs), and
/// registers pairs as f32 does (within 0.1° / 0.001 here).
#[test]
fn bf16_features_move_less_than_resampling_and_register_as_f32_does() {
    if Precision::fastest() != Precision::Bf16 {
        eprintln!("skipped: this CPU has no AVX512-BF16");
        return;
    }
    let w = pnlk::builtin::model().unwrap().weights;
    let f32_net = FusedPointNet::new(&w)
        .unwrap()
        .with_precision(Precision::F32);
    let bf16_net = FusedPointNet::new(&w)
        .unwrap()
        .with_precision(Precision::Bf16);
    let dist = |a: &[f32], b: &[f32]| -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| ((x - y) as f64).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let mut worst_ratio = 0.0f64;
    for seed in 0..6u64 {
        let t = cloud(1000, 100 + seed);
        let s = cloud(1000, 200 + seed);
        let (ft, fs) = (
            f32_net.features(&[t.points()]),
            f32_net.features(&[s.points()]),
        );
        let bt = bf16_net.features(&[t.points()]);
        worst_ratio = worst_ratio.max(dist(&ft, &bt) / dist(&ft, &fs));
        let g = Se3::exp(&Twist::new(0.3, -0.2, 0.25, 0.05, 0.1, -0.08));
        let moved = s.transformed(&g);
        let opts = RegisterOptions::default();
        let a = register(&f32_net, &moved, &t, &opts).unwrap();
        let b = register(&bf16_net, &moved, &t, &opts).unwrap();
        for (name, r) in [("f32", &a), ("bf16", &b)] {
            let e = r.transform.compose(&g);
            assert!(
                e.angle_deg() < 2.0 && e.translation.norm() < 0.04,
                "{name}, pair {seed}: {:.2}° / {:.4} from the truth",
                e.angle_deg(),
                e.translation.norm()
            );
        }
        let d = a.transform.inverse().compose(&b.transform);
        assert!(
            d.angle_deg() < 0.3 && d.translation.norm() < 0.003,
            "pair {seed}: bf16 ends {:.2}° / {:.4} from f32",
            d.angle_deg(),
            d.translation.norm()
        );
    }
    assert!(
        worst_ratio < 0.1,
        "bf16 moved a template's features {worst_ratio:.2}× as far as a resampling"
    );
}

#[test]
fn precision_settings_resolve_on_this_cpu() {
    use pnlk::model::PrecisionSetting;
    let parse = |s: &str| s.parse::<PrecisionSetting>().unwrap().resolve();
    assert_eq!(parse("auto"), Ok(Precision::fastest()));
    assert_eq!(parse("f32"), Ok(Precision::F32));
    let bf16 = parse("bf16");
    if Precision::fastest() == Precision::Bf16 {
        assert_eq!(bf16, Ok(Precision::Bf16));
    } else {
        assert!(bf16.unwrap_err().to_string().contains("AVX512-BF16"));
    }
    assert!("f16".parse::<PrecisionSetting>().is_err());
}
