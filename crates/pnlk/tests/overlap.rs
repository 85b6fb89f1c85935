//! Pairs that overlap in part: `register` detects them and aligns them (the overlap stage),
//! and leaves whole shapes to PointNetLK.

use pnlk::geom::metrics::PoseError;
use pnlk::geom::partial::seen_from;
use pnlk::geom::{PointCloud, Se3, Twist, rng, shapes};
use pnlk::overlap::OverlapMode;
use pnlk::register::{RegisterOptions, register};

fn dense(seed: u64) -> PointCloud {
    let mut c = shapes::asymmetric_assembly()
        .sample_surface(12_000, &mut rng(seed))
        .unwrap()
        .without_normals();
    c.normalize_unit_box().unwrap();
    c
}

/// What a sensor at `angle_deg` about the vertical axis (distance 2) sees, 1000 points.
fn view(cloud: &PointCloud, angle_deg: f64, seed: u64) -> PointCloud {
    let a = angle_deg.to_radians();
    let sensor = [2.0 * a.cos(), 2.0 * a.sin(), 0.6];
    PointCloud::new(seen_from(cloud.points(), sensor).unwrap())
        .resample(1000, &mut rng(seed))
        .unwrap()
}

/// `cloud` turned by `twist`'s rotation about its own centroid: (moved, the transform back).
fn turned(cloud: &PointCloud, w: [f64; 3]) -> (PointCloud, Se3) {
    let c = cloud.centroid().unwrap();
    let c = nalgebra::Vector3::new(c[0], c[1], c[2]);
    let r = Se3::exp(&Twist::new(w[0], w[1], w[2], 0.0, 0.0, 0.0)).rotation;
    let turn = Se3::new(r, c - r * c);
    (cloud.transformed(&turn), turn.inverse())
}

#[test]
fn two_views_of_a_shape_are_detected_as_a_partial_overlap_and_aligned() {
    let net = pnlk::builtin::network().unwrap();
    let shape = dense(1);
    let template = view(&shape, 0.0, 2);
    let (source, truth) = turned(&view(&shape, 60.0, 3), [0.1, 0.35, -0.2]);
    let r = register(net, &source, &template, &RegisterOptions::default()).unwrap();
    let o = r.overlap.expect("a partial overlap");
    let e = PoseError::between(&r.transform, &truth);
    assert!(e.within(2.0, 0.01), "overlap stage: {e:?}, {o:?}");
    assert!(r.fit.confidence > 0.3 && !r.kept_start, "{:?}", r.fit);
    // PointNetLK alone ends well off on the same pair, and says so with a lower confidence.
    let off = RegisterOptions {
        overlap: OverlapMode::Off,
        ..RegisterOptions::default()
    };
    let plain = register(net, &source, &template, &off).unwrap();
    assert!(plain.overlap.is_none());
    let e0 = PoseError::between(&plain.transform, &truth);
    assert!(e0.rotation_deg > e.rotation_deg, "{e0:?} against {e:?}");
    assert!(plain.fit.confidence < r.fit.confidence);
}

#[test]
fn a_whole_shape_pointnetlk_aligns_is_left_to_it() {
    let net = pnlk::builtin::network().unwrap();
    let shape = dense(4);
    let template = shape.resample(1000, &mut rng(5)).unwrap();
    let (source, truth) = turned(
        &shape.resample(1000, &mut rng(6)).unwrap(),
        [0.2, -0.25, 0.1],
    );
    let r = register(net, &source, &template, &RegisterOptions::default()).unwrap();
    assert!(r.overlap.is_none(), "{:?}", r.fit);
    assert!(r.fit.inlier_fraction > 0.95);
    assert!(PoseError::between(&r.transform, &truth).within(3.0, 0.02));
    // Forced on, the stage runs and still lands on the truth.
    let on = RegisterOptions {
        overlap: OverlapMode::On,
        ..RegisterOptions::default()
    };
    let forced = register(net, &source, &template, &on).unwrap();
    assert!(forced.overlap.is_some());
    assert!(PoseError::between(&forced.transform, &truth).within(2.0, 0.01));
}

#[test]
fn disjoint_parts_and_other_units_give_finite_results_and_a_tiny_scan_a_clear_error() {
    let net = pnlk::builtin::network().unwrap();
    let shape = dense(7);
    // Two parts of one shape that share no surface, in their true poses: the stage runs
    // (few points land on the template) and ends finite, with a confidence that says how
    // much it laid on the template.
    let part = |keep: fn(f32) -> bool| {
        let pts: Vec<_> = shape
            .points()
            .iter()
            .copied()
            .filter(|p| keep(p[0]))
            .collect();
        PointCloud::new(pts).resample(800, &mut rng(8)).unwrap()
    };
    let template = part(|x| x < -0.2);
    let source = part(|x| x > 0.2);
    let r = register(net, &source, &template, &RegisterOptions::default()).unwrap();
    assert!(r.overlap.is_some());
    assert!(r.transform.to_matrix().iter().all(|v| v.is_finite()));
    assert!(
        (0.0..=r.fit.inlier_fraction).contains(&r.fit.confidence),
        "{:?}",
        r.fit
    );
    // A scan in millimetres onto one in metres: finite, and a confidence that says it failed.
    let view_m = view(&shape, 0.0, 10);
    let in_mm = PointCloud::new(
        view(&shape, 40.0, 11)
            .points()
            .iter()
            .map(|p| p.map(|v| v * 1000.0))
            .collect(),
    );
    let r = register(net, &in_mm, &view_m, &RegisterOptions::default()).unwrap();
    assert!(r.transform.to_matrix().iter().all(|v| v.is_finite()));
    assert!(r.fit.confidence < 0.05, "{:?}", r.fit);
    // A scan of two points: a clear error, not a panic.
    let few = PointCloud::new(source.points()[..2].to_vec());
    let err = register(net, &few, &template, &RegisterOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            pnlk::geom::GeomError::TooFewPoints {
                what: "source",
                points: 2,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_pair_with_most_points_on_the_template_but_not_solved_goes_through_the_stage() {
    // 93% of the source on the template and 7% off it: what a high-overlap scan pair gives a
    // few degrees off (bunny scans 45° apart: 0.90–0.94 within τ at 5–7° off).
    let surface: Vec<[f32; 3]> = (0..900)
        .map(|i| {
            let (x, y) = ((i % 30) as f32 / 29.0, (i / 30) as f32 / 29.0);
            [x, y, 0.1 * (3.0 * x).sin() + 0.05 * (5.0 * y).cos()]
        })
        .collect();
    let template = PointCloud::new(surface.clone());
    let off: Vec<[f32; 3]> = surface
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if i % 100 < 7 {
                [p[0], p[1], p[2] + 0.5]
            } else {
                *p
            }
        })
        .collect();
    let scorer = pnlk::fit::FitScorer::new(&PointCloud::new(off), &template, 1).unwrap();
    let partly = scorer.fit(&Se3::identity());
    assert!((partly.inlier_fraction - 0.93).abs() < 0.005, "{partly:?}");
    assert!(!partly.solved() && OverlapMode::Auto.applies(&partly));
    // The same source wholly on the template: solved, left to PointNetLK.
    let whole = pnlk::fit::FitScorer::new(&template, &template, 1)
        .unwrap()
        .fit(&Se3::identity());
    assert!(whole.solved() && !OverlapMode::Auto.applies(&whole));
    assert!(OverlapMode::On.applies(&whole) && !OverlapMode::Off.applies(&partly));
}

#[test]
fn turned_starts_reach_pairs_beyond_one_starts_basin() {
    use pnlk::fit::FitScorer;
    use pnlk::overlap::{TURN_DEG, align_overlap, turned_starts};
    use rand::Rng;
    let (mut alone_failed, mut turned_solved) = (0, 0);
    for seed in 0..6u64 {
        let shape = dense(20 + seed);
        let template = view(&shape, 0.0, 30 + seed);
        // A turn of 75° about a random axis: beyond the basin of one GICP run.
        let mut r = rng(40 + seed);
        let w: [f64; 3] = std::array::from_fn(|_| r.random::<f64>() - 0.5);
        let n = w.iter().map(|v| v * v).sum::<f64>().sqrt();
        let (source, truth) = turned(
            &view(&shape, 50.0, 50 + seed),
            w.map(|v| v * 75f64.to_radians() / n),
        );
        let scorer = FitScorer::new(&source, &template, 0).unwrap();
        let c = nalgebra::Vector3::from(source.centroid().unwrap());
        let starts = turned_starts(&Se3::identity(), &c);
        assert_eq!(starts.len(), 6);
        for g in &starts {
            // Each is the start turned by TURN_DEG about the moved centroid, which stays put.
            assert!((g.angle_deg() - TURN_DEG).abs() < 1e-9);
            assert!((g.apply(&c) - c).norm() < 1e-12);
        }
        let identity = [Se3::identity()];
        let alone = align_overlap(&source, &template, &identity, &[], &scorer, 0).unwrap();
        let with = align_overlap(&source, &template, &identity, &starts, &scorer, 0).unwrap();
        alone_failed +=
            usize::from(!PoseError::between(&alone.transform, &truth).within(5.0, 0.01));
        let e = PoseError::between(&with.transform, &truth);
        turned_solved += usize::from(e.within(1.0, 0.005));
        assert!(with.fit.confidence >= alone.fit.confidence, "{e:?}");
    }
    // From the identity alone most of these fail (4 of 6 when written); with the turned
    // starts all are solved.
    assert!(alone_failed >= 3, "{alone_failed}");
    assert_eq!(turned_solved, 6);
}
