//! ICP and pair making against known ground truth.

use pnlk::icp::{IcpConfig, best_fit, icp};
use pnlk::pairs::{PairSpec, make_pair};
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
