//! `pnlk::fit`: the confidence of a transform, and registrations that never end worse than
//! their start.

use pnlk::fit::{FitScorer, fit};
use pnlk::geom::{PointCloud, Se3, Twist, rng, shapes};
use pnlk::lk::{LkConfig, StepRule};
use pnlk::register::{RegisterOptions, register};

fn chair_like(n: usize, seed: u64) -> PointCloud {
    let mesh = shapes::cuboid([0.5, 0.5, 0.08])
        .merge(&shapes::cuboid([0.5, 0.08, 0.6]).translated([0.0, 0.21, 0.3]))
        .merge(&shapes::cylinder(0.03, 0.45, 8).translated([0.2, -0.2, -0.25]));
    mesh.sample_surface(n, &mut rng(seed))
        .unwrap()
        .without_normals()
}

#[test]
fn the_truth_scores_high_and_a_wrong_pose_or_a_disjoint_cloud_low() {
    let template = chair_like(2000, 1);
    let truth = Se3::exp(&Twist::new(0.3, -0.2, 0.4, 0.1, 0.05, -0.1));
    let source = chair_like(1500, 2).transformed(&truth.inverse());
    let scorer = FitScorer::new(&source, &template, 0).unwrap();
    let right = scorer.fit(&truth);
    let off = scorer.fit(&(truth * Se3::exp(&Twist::new(0.0, 0.0, 0.5, 0.0, 0.0, 0.0))));
    assert!(right.inlier_fraction > 0.95, "{right:?}");
    assert!(
        right.confidence > 0.6 && right.confidence <= 1.0,
        "{right:?}"
    );
    assert!(
        off.confidence < 0.5 * right.confidence,
        "{off:?} vs {right:?}"
    );
    assert!(right.trimmed_distance < right.inlier_distance);
    // A cloud far from the template: nothing lands on it.
    let far = Se3::exp(&Twist::new(0.0, 0.0, 0.0, 5.0, 0.0, 0.0));
    let none = scorer.fit(&far);
    assert_eq!(none.inlier_fraction, 0.0);
    assert_eq!(none.confidence, 0.0);
}

#[test]
fn the_score_does_not_depend_on_the_units() {
    let template = chair_like(1500, 3);
    let truth = Se3::exp(&Twist::new(0.1, 0.2, -0.1, 0.02, 0.0, 0.03));
    let source = chair_like(1200, 4).transformed(&truth.inverse());
    let scale = 40.0f32;
    let big =
        |c: &PointCloud| PointCloud::new(c.points().iter().map(|p| p.map(|v| v * scale)).collect());
    let big_truth = Se3::new(truth.rotation, truth.translation * scale as f64);
    let a = fit(&source, &template, &truth, 7).unwrap();
    let b = fit(&big(&source), &big(&template), &big_truth, 7).unwrap();
    assert!((a.confidence - b.confidence).abs() < 1e-3, "{a:?} vs {b:?}");
    assert!(
        (a.inlier_distance * scale as f64 - b.inlier_distance).abs() < 1e-3 * b.inlier_distance
    );
}

#[test]
fn a_registration_that_would_end_worse_keeps_its_start() {
    // The source already lies on the template (the truth is the identity); a loop with a
    // useless Jacobian (a finite-difference step of 3 radians / units) walks away from it.
    let template = chair_like(1500, 5);
    let source = chair_like(1500, 6);
    let net = pnlk::builtin::network().unwrap();
    let broken = RegisterOptions {
        lk: LkConfig {
            delta: 3.0,
            max_iterations: 5,
            steps: StepRule::Plain,
            ..LkConfig::default()
        },
        points: 0,
        ..RegisterOptions::default()
    };
    let away = register(
        net,
        &source,
        &template,
        &RegisterOptions {
            keep_start: false,
            ..broken
        },
    )
    .unwrap();
    assert!(!away.kept_start);
    let kept = register(net, &source, &template, &broken).unwrap();
    let start = fit(&source, &template, &Se3::identity(), broken.seed).unwrap();
    if away.fit.confidence < start.confidence {
        assert!(
            kept.kept_start,
            "the start scored {start:?}, the result {:?}",
            away.fit
        );
        assert_eq!(kept.transform, Se3::identity());
        assert_eq!(kept.fit, start);
    } else {
        panic!(
            "the broken loop did not end worse ({:?} against the start's {start:?}): the test needs a worse loop",
            away.fit
        );
    }
    // A registration that does improve on its start returns its result.
    let truth = Se3::exp(&Twist::new(0.2, 0.1, -0.2, 0.05, 0.0, 0.02));
    let moved = source.transformed(&truth.inverse());
    let r = register(net, &moved, &template, &RegisterOptions::default()).unwrap();
    assert!(!r.kept_start && r.fit.confidence > 0.5, "{:?}", r.fit);
}

/// `n` points far from everything else and from each other (more than τ apart).
fn isolated(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut r = rng(seed);
    (0..n)
        .map(|_| {
            let mut p = [0f32; 3];
            for v in &mut p {
                *v = 3.0 + 10.0 * rand::Rng::random::<f32>(&mut r);
            }
            p
        })
        .collect()
}

#[test]
fn a_template_sampled_thinly_in_places_counts_a_pair_solved_below_the_usual_fraction() {
    // 3% of the template's points have no other near them (as a chair's legs in a 1000-point
    // sample), and an independent sample of the same object has its own such points.
    let with_strays = |seed: u64| {
        let mut p = chair_like(970, seed).points().to_vec();
        p.extend(isolated(30, seed + 100));
        PointCloud::new(p)
    };
    let template = with_strays(1);
    let truth = Se3::exp(&Twist::new(0.3, -0.2, 0.4, 0.1, 0.05, -0.1));
    let source = with_strays(2).transformed(&truth.inverse());
    let scorer = FitScorer::new(&source, &template, 0).unwrap();
    let right = scorer.fit(&truth);
    assert!(right.inlier_fraction < 0.98, "{right:?}");
    assert!(right.solved(), "{right:?}");
    // The same source jittered by up to 0.4 τ per coordinate: about as many inliers, but
    // farther than the template's own points are from each other.
    let tau = scorer.inlier_distance() as f32;
    let mut r = rng(9);
    let jittered = PointCloud::new(
        source
            .points()
            .iter()
            .map(|p| p.map(|v| v + 0.4 * tau * (2.0 * rand::Rng::random::<f32>(&mut r) - 1.0)))
            .collect(),
    );
    let off = FitScorer::new(&jittered, &template, 0).unwrap().fit(&truth);
    assert!(off.inlier_fraction > 0.9, "{off:?}");
    assert!(!off.solved(), "{off:?}");
    // A template without strays: the usual fraction decides.
    let plain = chair_like(1000, 3);
    let scorer = FitScorer::new(&chair_like(1000, 4), &plain, 0).unwrap();
    let f = scorer.fit(&Se3::identity());
    assert!(f.inlier_fraction >= 0.98 && f.solved(), "{f:?}");
    let f = scorer.fit(&Se3::exp(&Twist::new(
        0.0,
        0.0,
        0.0,
        0.5 * scorer.inlier_distance(),
        0.0,
        0.0,
    )));
    assert_eq!(f.solved(), f.inlier_fraction >= 0.98, "{f:?}");
}

#[test]
fn a_source_on_the_template_but_farther_than_its_own_points_does_not_lie_close() {
    use pnlk::fit::SCAN_DISTANCE_MARGIN;
    let template = chair_like(2000, 1);
    let source = chair_like(1000, 2);
    let scorer = FitScorer::new(&source, &template, 0).unwrap();
    let right = scorer.fit(&Se3::identity());
    assert!(scorer.lies_close(&right, SCAN_DISTANCE_MARGIN), "{right:?}");
    // Moved off the surface by most of τ: most points still within τ, but farther on average.
    let tau = scorer.inlier_distance();
    let d = 0.7 * tau / 3f64.sqrt();
    let off = scorer.fit(&Se3::exp(&Twist::new(0.0, 0.0, 0.0, d, d, d)));
    assert!(off.inlier_fraction > 0.8, "{off:?}");
    assert!(!scorer.lies_close(&off, SCAN_DISTANCE_MARGIN), "{off:?}");
}
