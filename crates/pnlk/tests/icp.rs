//! ICP and pair making against known ground truth.

use pnlk::icp::{IcpConfig, best_fit, icp};
use pnlk_data::pairs::{PairSpec, make_pair};
use pnlk_geom::metrics::PoseError;
use pnlk_geom::{Se3, Twist, rng, shapes};

fn shape(n: usize, seed: u64) -> pnlk_geom::PointCloud {
    let mut c = shapes::asymmetric_assembly()
        .sample_surface(n, &mut rng(seed))
        .unwrap()
        .without_normals();
    c.normalize_unit_box().unwrap();
    c
}

#[test]
fn best_fit_recovers_an_exact_transform() {
    let g = Se3::exp(&Twist::new(0.3, -0.5, 1.2, 0.4, 0.1, -0.2));
    let a: Vec<_> = shape(100, 1)
        .points()
        .iter()
        .map(|p| nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let b: Vec<_> = a.iter().map(|p| g.apply(p)).collect();
    let f = best_fit(&a, &b).unwrap();
    assert!((f.to_matrix() - g.to_matrix()).abs().max() < 1e-5);
    assert!(best_fit(&[], &[]).is_none());
}

#[test]
fn pairs_carry_their_ground_truth() {
    let c = shape(800, 2);
    let pair = make_pair(
        &c,
        &PairSpec {
            angle_deg: 45.0,
            seed: 9,
            ..PairSpec::default()
        },
    )
    .unwrap();
    assert!((pair.truth.angle_deg() - 45.0).abs() < 1e-9);
    let back = pair.source.transformed(&pair.truth);
    for (p, q) in back.points().iter().zip(c.points()) {
        assert!((0..3).all(|i| (p[i] - q[i]).abs() < 1e-5));
    }
    assert!(
        make_pair(
            &c,
            &PairSpec {
                resample: Some(0),
                ..PairSpec::default()
            }
        )
        .is_err()
    );
}

#[test]
fn icp_recovers_exact_and_resampled_pairs_at_30_degrees() {
    let c = shape(3000, 3);
    // Exact copy (the references' protocol): essentially exact.
    let pair = make_pair(
        &c,
        &PairSpec {
            angle_deg: 30.0,
            seed: 4,
            ..PairSpec::default()
        },
    )
    .unwrap();
    let r = icp(&pair.source, &c, &Se3::identity(), &IcpConfig::default()).unwrap();
    let e = PoseError::between(&r.transform, &pair.truth);
    assert!(e.rotation_deg < 1e-3 && e.translation < 1e-4, "{e:?}");
    assert!(r.rmse < 1e-4 && (r.fitness - 1.0).abs() < 1e-12);
    // An independent resample of the same surface: within the paper's thresholds.
    let template = c.resample(1000, &mut rng(5)).unwrap();
    let pair = make_pair(
        &c,
        &PairSpec {
            angle_deg: 30.0,
            seed: 6,
            resample: Some(1000),
            ..PairSpec::default()
        },
    )
    .unwrap();
    let r = icp(
        &pair.source,
        &template,
        &Se3::identity(),
        &IcpConfig::default(),
    )
    .unwrap();
    let e = PoseError::between(&r.transform, &pair.truth);
    assert!(e.within(5.0, 0.01), "{e:?}");
}

use pnlk::icp::IcpMethod;
use pnlk_geom::PointCloud;

fn resampled_pair(angle: f64, seed: u64, n: usize) -> (PointCloud, PointCloud, Se3) {
    let c = shape(6000, 20 + seed);
    let template = c.resample(n, &mut rng(seed + 100)).unwrap();
    let pair = make_pair(
        &c,
        &PairSpec {
            angle_deg: angle,
            seed,
            resample: Some(n),
            max_translation: 0.1,
            ..PairSpec::default()
        },
    )
    .unwrap();
    (pair.source, template, pair.truth)
}

#[test]
fn point_to_plane_recovers_exact_and_resampled_pairs() {
    let c = shape(3000, 7);
    let pair = make_pair(
        &c,
        &PairSpec {
            angle_deg: 20.0,
            seed: 8,
            ..PairSpec::default()
        },
    )
    .unwrap();
    let cfg = IcpConfig {
        method: IcpMethod::PointToPlane,
        ..IcpConfig::default()
    };
    let r = icp(&pair.source, &c, &Se3::identity(), &cfg).unwrap();
    let e = PoseError::between(&r.transform, &pair.truth);
    assert!(e.rotation_deg < 1e-3 && e.translation < 1e-4, "{e:?}");
    let (s, t, truth) = resampled_pair(20.0, 9, 2000);
    for method in [
        IcpMethod::PointToPoint,
        IcpMethod::PointToPlane,
        IcpMethod::Gicp,
    ] {
        let r = icp(
            &s,
            &t,
            &Se3::identity(),
            &IcpConfig {
                method,
                ..IcpConfig::default()
            },
        )
        .unwrap();
        let e = PoseError::between(&r.transform, &truth);
        assert!(e.within(2.0, 0.01), "{method:?}: {e:?}");
        assert!(r.fitness == 1.0 && r.rmse < 0.02, "{method:?}: {r:?}");
    }
}

#[test]
fn noise_and_outliers_with_trimming() {
    let (mut s, t, truth) = resampled_pair(15.0, 10, 2000);
    s.add_gaussian_noise(0.005, &mut rng(11)).unwrap();
    let r = icp(&s, &t, &Se3::identity(), &IcpConfig::default()).unwrap();
    assert!(PoseError::between(&r.transform, &truth).within(3.0, 0.01));
    // 25% of the source replaced by far-away clutter: trimming 30% recovers the pose.
    let mut pts = s.points().to_vec();
    let mut r2 = rng(12);
    for p in pts.iter_mut().take(500) {
        *p = std::array::from_fn(|_| rand::Rng::random::<f32>(&mut r2) * 4.0 - 2.0);
    }
    let cluttered = PointCloud::new(pts);
    let plain = PoseError::between(
        &icp(&cluttered, &t, &Se3::identity(), &IcpConfig::default())
            .unwrap()
            .transform,
        &truth,
    );
    let trimmed = PoseError::between(
        &icp(
            &cluttered,
            &t,
            &Se3::identity(),
            &IcpConfig {
                trim: 0.3,
                ..IcpConfig::default()
            },
        )
        .unwrap()
        .transform,
        &truth,
    );
    assert!(trimmed.within(3.0, 0.01), "trimmed: {trimmed:?}");
    assert!(
        trimmed.rotation_deg < plain.rotation_deg || trimmed.translation < plain.translation,
        "plain {plain:?}, trimmed {trimmed:?}"
    );
    // A maximum distance also rejects the clutter, and fitness counts what is left.
    let r = icp(
        &cluttered,
        &t,
        &Se3::identity(),
        &IcpConfig {
            max_distance: Some(0.1),
            ..IcpConfig::default()
        },
    )
    .unwrap();
    assert!(PoseError::between(&r.transform, &truth).within(3.0, 0.01));
    assert!(r.fitness > 0.7 && r.fitness < 0.8, "fitness {}", r.fitness);
}

#[test]
fn brute_force_and_kd_tree_agree_and_bad_settings_fail() {
    let (s, t, _) = resampled_pair(25.0, 13, 600);
    for method in [IcpMethod::PointToPoint, IcpMethod::PointToPlane] {
        let a = icp(
            &s,
            &t,
            &Se3::identity(),
            &IcpConfig {
                method,
                ..IcpConfig::default()
            },
        )
        .unwrap();
        let b = icp(
            &s,
            &t,
            &Se3::identity(),
            &IcpConfig {
                method,
                brute_force: true,
                ..IcpConfig::default()
            },
        )
        .unwrap();
        assert_eq!(a.iterations, b.iterations, "{method:?}");
        assert!(
            (a.transform.to_matrix() - b.transform.to_matrix())
                .abs()
                .max()
                < 1e-9,
            "{method:?}"
        );
    }
    assert!(
        icp(
            &s,
            &t,
            &Se3::identity(),
            &IcpConfig {
                trim: 1.5,
                ..IcpConfig::default()
            }
        )
        .is_err()
    );
    assert!(
        icp(
            &s,
            &t,
            &Se3::identity(),
            &IcpConfig {
                max_distance: Some(0.0),
                ..IcpConfig::default()
            }
        )
        .is_err()
    );
    assert!(
        icp(
            &PointCloud::default(),
            &t,
            &Se3::identity(),
            &IcpConfig::default()
        )
        .is_err()
    );
    // One point, or points on a line, leave a rotation free: named, for either cloud.
    let one = PointCloud::new(vec![[0.3, 0.1, 0.2]]);
    let line = PointCloud::new((0..60).map(|i| [0.0, 0.0, 0.01 * i as f32]).collect());
    for (source, template, message) in [
        (&one, &t, "source's points all coincide"),
        (&s, &line, "template's points lie on a line"),
    ] {
        for method in [
            IcpMethod::PointToPoint,
            IcpMethod::PointToPlane,
            IcpMethod::Gicp,
        ] {
            let cfg = IcpConfig {
                method,
                ..IcpConfig::default()
            };
            let e = icp(source, template, &Se3::identity(), &cfg).unwrap_err();
            assert!(e.to_string().contains(message), "{method:?}: {e}");
        }
    }
}

#[test]
fn an_initial_guess_near_the_truth_converges_to_it() {
    let (s, t, truth) = resampled_pair(120.0, 14, 1500);
    // From identity a 120° pair is out of reach; from near the truth it is not.
    let near = Se3::exp(&pnlk_geom::Twist::new(0.05, -0.03, 0.04, 0.02, 0.0, -0.01)) * truth;
    let r = icp(
        &s,
        &t,
        &near,
        &IcpConfig {
            method: IcpMethod::PointToPlane,
            ..IcpConfig::default()
        },
    )
    .unwrap();
    assert!(PoseError::between(&r.transform, &truth).within(2.0, 0.01));
}

#[test]
fn gicp_recovers_an_exact_pair_and_aligns_two_partial_views() {
    let c = shape(3000, 31);
    let pair = make_pair(
        &c,
        &PairSpec {
            angle_deg: 20.0,
            seed: 32,
            ..PairSpec::default()
        },
    )
    .unwrap();
    let gicp = IcpConfig {
        method: IcpMethod::Gicp,
        ..IcpConfig::default()
    };
    let r = icp(&pair.source, &c, &Se3::identity(), &gicp).unwrap();
    let e = PoseError::between(&r.transform, &pair.truth);
    assert!(e.rotation_deg < 1e-3 && e.translation < 1e-4, "{e:?}");
    assert!(r.converged && r.rmse < 1e-4, "{r:?}");

    // Two views from sensors 60° apart (each about half the shape, overlapping in part), the
    // source turned 15° about its centroid: with a maximum correspondence distance, the
    // plane-to-plane error aligns the overlap, and it does better than point-to-point.
    let dense = shape(8000, 33);
    let a = [2.0, 0.0, 0.0];
    let b = [2.0 * 0.5, 2.0 * 0.75f64.sqrt(), 0.0];
    let view = |sensor: [f64; 3], seed: u64| {
        let pts = pnlk_geom::partial::seen_from(dense.points(), sensor).unwrap();
        PointCloud::new(pts).resample(1200, &mut rng(seed)).unwrap()
    };
    let template = view(a, 34);
    let seen = view(b, 35);
    let turn = Se3::exp(&Twist::new(0.0, 0.26, 0.0, 0.0, 0.0, 0.0));
    let source = seen.transformed(&turn.inverse());
    let bounded = |method| IcpConfig {
        method,
        max_distance: Some(0.1),
        ..IcpConfig::default()
    };
    let r = icp(
        &source,
        &template,
        &Se3::identity(),
        &bounded(IcpMethod::Gicp),
    )
    .unwrap();
    let e = PoseError::between(&r.transform, &turn);
    assert!(e.within(1.0, 0.005), "gicp on two views: {e:?}");
    let p2p = icp(
        &source,
        &template,
        &Se3::identity(),
        &bounded(IcpMethod::PointToPoint),
    )
    .unwrap();
    let e2 = PoseError::between(&p2p.transform, &turn);
    assert!(
        e.rotation_deg < e2.rotation_deg,
        "gicp {e:?} against point-to-point {e2:?}"
    );
}
