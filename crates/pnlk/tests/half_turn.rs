//! `pnlk::half_turn`: a result turned over on a nearly half-turn-symmetric shape is found
//! and replaced by the refinement; a right result stays.

use nalgebra::{Matrix3, Vector3};
use pnlk::fit::FitScorer;
use pnlk::geom::metrics::PoseError;
use pnlk::geom::{PointCloud, Se3, Twist, rng, shapes};
use pnlk::half_turn::{MARGIN, SCREEN_POINTS, best_half_turn, half_turns, turned_back_if_better};
use pnlk::icp::{IcpConfig, IcpMethod, IcpProblem};

/// A long box with a block on one end: a half turn about its vertical axis puts the block
/// on the other end, and the two shorter sides are nearly equal, so their principal axes
/// are not the box's.
fn tub(n: usize, seed: u64) -> PointCloud {
    shapes::cuboid([1.0, 0.5, 0.46])
        .merge(&shapes::cuboid([0.25, 0.25, 0.2]).translated([0.35, 0.0, 0.33]))
        .sample_surface(n, &mut rng(seed))
        .unwrap()
        .without_normals()
}

#[test]
fn a_result_turned_over_is_turned_back_and_a_right_one_is_kept() {
    let template = tub(1500, 1);
    let truth = Se3::exp(&Twist::new(0.9, -1.4, 0.6, 0.2, 0.1, -0.15));
    let source = tub(1500, 2).transformed(&truth.inverse());
    let scorer = FitScorer::new(&source, &template, 0).unwrap();
    let cfg = IcpConfig {
        method: IcpMethod::PointToPlane,
        ..IcpConfig::default()
    };
    let problem = IcpProblem::new(&source, &template, &cfg).unwrap();
    let c = Vector3::from(source.centroid().unwrap());
    // The turned-over pose: the truth, then a half turn about the box's vertical axis through
    // its centre. ICP from there stays there, and counts it nearly solved.
    let spin = Se3::new(
        Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)),
        Vector3::zeros(),
    );
    let turned = problem.run(&(spin * truth), &[None]).unwrap().transform;
    assert!(PoseError::between(&turned, &truth).rotation_deg > 170.0);
    let wrong = scorer.fit(&turned);
    assert!(wrong.inlier_fraction > 0.8, "{wrong:?}");
    let starts = half_turns(&turned, &c, template.points());
    assert_eq!(starts.len(), pnlk::half_turn::AXES);
    let (back, fit) = best_half_turn(&problem, &starts, &scorer, wrong.confidence, SCREEN_POINTS)
        .unwrap()
        .expect("the turned-back pose scores higher");
    let e = PoseError::between(&back.transform, &truth);
    assert!(e.within(1.0, 0.01), "{e:?}");
    assert!(
        fit.confidence > wrong.confidence + MARGIN,
        "{fit:?} against {wrong:?}"
    );
    let r = problem.run(&(spin * truth), &[None]).unwrap();
    let chosen = turned_back_if_better(&problem, r, &scorer).unwrap();
    assert!(PoseError::between(&chosen.transform, &truth).within(1.0, 0.01));
    // From the right result no half turn scores higher: it stays as it is.
    let r = problem.run(&truth, &[None]).unwrap();
    let right = r.transform;
    let starts = half_turns(&right, &c, template.points());
    let own = scorer.fit(&right).confidence;
    assert!(
        best_half_turn(&problem, &starts, &scorer, own, SCREEN_POINTS)
            .unwrap()
            .is_none()
    );
    assert_eq!(
        turned_back_if_better(&problem, r, &scorer)
            .unwrap()
            .transform,
        right
    );
    // No start, no run.
    let none = best_half_turn(&problem, &[], &scorer, f64::NEG_INFINITY, SCREEN_POINTS).unwrap();
    assert!(none.is_none());
}

#[test]
fn registers_check_finds_the_turned_over_pose_and_leaves_a_right_one() {
    use pnlk::half_turn::turned_over;
    let template = tub(1500, 3);
    let truth = Se3::exp(&Twist::new(-0.7, 0.5, 1.9, -0.1, 0.2, 0.05));
    let source = tub(1500, 4).transformed(&truth.inverse());
    let scorer = FitScorer::new(&source, &template, 0).unwrap();
    let spin = Se3::new(
        Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)),
        Vector3::zeros(),
    );
    let g = turned_over(&source, &template, &(spin * truth), &scorer, 0)
        .unwrap()
        .expect("the pose turned back scores higher");
    let e = PoseError::between(&g, &truth);
    assert!(e.within(1.0, 0.01), "{e:?}");
    assert!(
        turned_over(&source, &template, &truth, &scorer, 0)
            .unwrap()
            .is_none()
    );
}

#[test]
fn register_turns_back_a_tub_started_end_for_end() {
    use pnlk::register::{RegisterOptions, register};
    let net = pnlk::builtin::network().unwrap();
    let template = tub(1000, 5);
    // The source turned end for end and a little more: the loop from the identity settles
    // on the turned-over pose, which lays most of the tub on itself.
    let spin = Se3::new(
        Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)),
        Vector3::zeros(),
    );
    let truth = Se3::exp(&Twist::new(0.05, -0.08, 0.1, 0.05, -0.03, 0.02)) * spin;
    let source = tub(1000, 6).transformed(&truth.inverse());
    let r = register(net, &source, &template, &RegisterOptions::default()).unwrap();
    let e = PoseError::between(&r.transform, &truth);
    assert!(e.within(5.0, 0.01), "{e:?}");
}
