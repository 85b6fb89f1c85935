//! The orientation search: pairs turned beyond the loop's basin are found, pairs within it
//! are left to the plain loop, and bad settings or clouds give clear errors.

use pnlk::geom::metrics::PoseError;
use pnlk::geom::{PointCloud, Se3, Twist, rng, shapes};
use pnlk::overlap::OverlapMode;
use pnlk::register::{RegisterOptions, register};
use pnlk::search::{SearchConfig, SearchMode};

fn dense(seed: u64) -> PointCloud {
    let mut c = shapes::asymmetric_assembly()
        .sample_surface(12_000, &mut rng(seed))
        .unwrap()
        .without_normals();
    c.normalize_unit_box().unwrap();
    c
}

/// An independent 1000-point sample of the shape, turned by `w` (a rotation vector) about its
/// centroid and shifted by `shift`: (source, the truth mapping it back).
fn moved(shape: &PointCloud, w: [f64; 3], shift: [f64; 3], seed: u64) -> (PointCloud, Se3) {
    let c = shape.resample(1000, &mut rng(seed)).unwrap();
    let m = c.centroid().unwrap();
    let m = nalgebra::Vector3::new(m[0], m[1], m[2]);
    let r = Se3::exp(&Twist::new(w[0], w[1], w[2], 0.0, 0.0, 0.0)).rotation;
    let g = Se3::new(r, m - r * m + nalgebra::Vector3::from(shift));
    (c.transformed(&g), g.inverse())
}

fn options(mode: SearchMode) -> RegisterOptions {
    RegisterOptions {
        overlap: OverlapMode::Off,
        search: SearchConfig {
            mode,
            ..SearchConfig::default()
        },
        ..RegisterOptions::default()
    }
}

#[test]
fn a_pair_turned_by_160_degrees_is_found_by_the_search_and_missed_without_it() {
    let net = pnlk::builtin::network().unwrap();
    let shape = dense(1);
    let template = shape.resample(1000, &mut rng(2)).unwrap();
    // 160° about an oblique axis.
    let axis = nalgebra::Vector3::new(0.3, -0.8, 0.5).normalize() * 160f64.to_radians();
    let (source, truth) = moved(&shape, [axis.x, axis.y, axis.z], [0.1, 0.2, 0.05], 3);

    let plain = register(net, &source, &template, &options(SearchMode::Off)).unwrap();
    let e = PoseError::between(&plain.transform, &truth);
    assert!(plain.search.is_none());
    assert!(
        e.rotation_deg > 30.0,
        "the plain loop alone found it: {e:?}"
    );

    let r = register(net, &source, &template, &options(SearchMode::Auto)).unwrap();
    let s = r
        .search
        .expect("the plain loop's result fails the check: the search runs");
    assert!(s.won);
    assert_eq!(s.outcome.hypotheses, SearchConfig::default().grid + 4);
    let e = PoseError::between(&r.transform, &truth);
    assert!(e.within(5.0, 0.02), "{e:?}");
    assert!(r.fit.inlier_fraction > 0.9, "{:?}", r.fit);
}

#[test]
fn a_pair_within_the_basin_is_not_searched_in_auto_and_full_changes_nothing() {
    let net = pnlk::builtin::network().unwrap();
    let shape = dense(4);
    let template = shape.resample(1000, &mut rng(5)).unwrap();
    let (source, truth) = moved(&shape, [0.3, -0.2, 0.25], [0.05, 0.0, 0.1], 6);
    let auto = register(net, &source, &template, &options(SearchMode::Auto)).unwrap();
    assert!(auto.search.is_none(), "a solved pair was searched");
    let plain = register(net, &source, &template, &options(SearchMode::Off)).unwrap();
    assert_eq!(auto.transform, plain.transform);
    let full = register(net, &source, &template, &options(SearchMode::Full)).unwrap();
    assert!(full.search.is_some());
    let e = PoseError::between(&full.transform, &truth);
    assert!(e.within(5.0, 0.01), "{e:?}");
}

#[test]
fn a_grid_out_of_range_is_a_clear_error() {
    let net = pnlk::builtin::network().unwrap();
    let shape = dense(7);
    let template = shape.resample(500, &mut rng(8)).unwrap();
    let mut o = options(SearchMode::Full);
    o.search.grid = 0;
    let err = register(net, &template, &template, &o).unwrap_err();
    assert!(err.to_string().contains("search grid"), "{err}");
}

#[test]
fn collinear_and_identical_points_give_an_error_or_a_finite_result() {
    let net = pnlk::builtin::network().unwrap();
    let line: Vec<[f32; 3]> = (0..200).map(|i| [i as f32 / 200.0, 0.0, 0.0]).collect();
    let same = vec![[0.5f32, 0.5, 0.5]; 200];
    let shape = dense(9).resample(500, &mut rng(10)).unwrap();
    for cloud in [line, same] {
        let c = PointCloud::new(cloud);
        for (s, t) in [(&c, &shape), (&shape, &c)] {
            match register(net, s, t, &options(SearchMode::Full)) {
                Ok(r) => assert!(
                    r.transform
                        .to_rows()
                        .iter()
                        .flatten()
                        .all(|v| v.is_finite()),
                    "{:?}",
                    r.transform
                ),
                Err(e) => assert!(!e.to_string().is_empty()),
            }
        }
    }
}

mod goicp {
    use super::*;
    use pnlk::goicp::{GoIcpConfig, goicp};

    fn small() -> GoIcpConfig {
        GoIcpConfig {
            points: 150,
            grid: 48,
            ..GoIcpConfig::default()
        }
    }

    /// Points of `template` itself turned by `w` about their centroid and shifted: a pair
    /// whose optimum has no residual, so the bounds close fast.
    fn copy_moved(template: &PointCloud, w: [f64; 3], shift: [f64; 3]) -> (PointCloud, Se3) {
        let m = template.centroid().unwrap();
        let m = nalgebra::Vector3::new(m[0], m[1], m[2]);
        let r = Se3::exp(&Twist::new(w[0], w[1], w[2], 0.0, 0.0, 0.0)).rotation;
        let g = Se3::new(r, m - r * m + nalgebra::Vector3::from(shift));
        (template.transformed(&g), g.inverse())
    }

    #[test]
    fn go_icp_finds_a_pair_turned_by_170_degrees_where_icp_does_not() {
        let shape = dense(11);
        let template = shape.resample(800, &mut rng(12)).unwrap();
        let axis = nalgebra::Vector3::new(-0.6, 0.2, 0.77).normalize() * 170f64.to_radians();
        let (source, truth) = copy_moved(&template, [axis.x, axis.y, axis.z], [0.15, -0.1, 0.2]);
        let local =
            pnlk::icp::icp(&source, &template, &Se3::identity(), &Default::default()).unwrap();
        assert!(PoseError::between(&local.transform, &truth).rotation_deg > 30.0);
        let r = goicp(&source, &template, &small()).unwrap();
        let e = PoseError::between(&r.transform, &truth);
        assert!(r.converged);
        assert!(e.within(1.0, 0.01), "{e:?}");
        assert!(r.rmse.is_finite() && r.rmse < 0.01, "{}", r.rmse);
    }

    #[test]
    fn go_icp_is_precise_on_independent_samples() {
        // Two independent samples: point-to-point ICP's optimum lies off the truth by about a
        // point spacing; the polish on all the source's points brings it in.
        let shape = dense(21);
        let template = shape.resample(1000, &mut rng(22)).unwrap();
        let axis = nalgebra::Vector3::new(0.3, -0.8, 0.5).normalize() * 150f64.to_radians();
        let (source, truth) = moved(&shape, [axis.x, axis.y, axis.z], [0.1, 0.2, -0.1], 23);
        let r = goicp(&source, &template, &small()).unwrap();
        let e = PoseError::between(&r.transform, &truth);
        // Without the polish: 0.54° (0.0028); point-to-plane 0.23° (0.0035); generalized
        // ICP 0.29° (0.0026).
        assert!(e.within(0.4, 0.005), "{e:?}");
    }

    #[test]
    fn go_icp_with_trimming_aligns_a_source_with_outliers() {
        let shape = dense(14);
        let template = shape.resample(800, &mut rng(15)).unwrap();
        let (source, truth) = copy_moved(&template, [1.2, -0.9, 0.4], [0.0, 0.1, 0.0]);
        // A fifth of the source replaced by points far off the shape.
        let mut pts = source.points().to_vec();
        for (i, p) in pts.iter_mut().enumerate().take(160) {
            *p = [
                1.5 + (i % 7) as f32 * 0.05,
                -1.2,
                0.9 + (i % 5) as f32 * 0.05,
            ];
        }
        let cfg = GoIcpConfig {
            trim: 0.25,
            ..small()
        };
        let r = goicp(&PointCloud::new(pts), &template, &cfg).unwrap();
        let e = PoseError::between(&r.transform, &truth);
        assert!(e.within(2.0, 0.02), "{e:?}");
    }

    #[test]
    fn go_icp_refuses_bad_settings_and_tiny_clouds() {
        let shape = dense(17).resample(300, &mut rng(18)).unwrap();
        for cfg in [
            GoIcpConfig {
                trim: 0.95,
                ..small()
            },
            GoIcpConfig { grid: 2, ..small() },
            GoIcpConfig {
                mse_threshold: f64::NAN,
                ..small()
            },
        ] {
            let err = goicp(&shape, &shape, &cfg).unwrap_err();
            assert!(err.to_string().contains("Go-ICP"), "{err}");
        }
        let few = PointCloud::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]);
        let err = goicp(&few, &shape, &small()).unwrap_err();
        assert!(err.to_string().contains("at least 20"), "{err}");
        // A flat template leaves a turn and a shift free (the search would run to its node
        // limit); a source on a line, the turn about it.
        let plane = PointCloud::new(
            (0..400)
                .map(|i| [(i % 20) as f32 / 20.0, (i / 20) as f32 / 20.0, 0.0])
                .collect(),
        );
        let err = goicp(&shape, &plane, &small()).unwrap_err();
        assert!(
            err.to_string().contains("template's points lie on a plane"),
            "{err}"
        );
        let line = PointCloud::new((0..50).map(|i| [0.02 * i as f32, 0.0, 0.0]).collect());
        let err = goicp(&line, &shape, &small()).unwrap_err();
        assert!(
            err.to_string().contains("source's points lie on a line"),
            "{err}"
        );
    }
}
