//! SO(3)/SE(3) against known values and properties (exp/log round trips near 0 and π).

use nalgebra::{Matrix3, Vector3};
use pnlk_geom::metrics::{PoseError, rotation_error_deg};
use pnlk_geom::{Se3, Twist, so3};
use proptest::prelude::*;
use std::f64::consts::PI;

fn max_abs(m: &Matrix3<f64>) -> f64 {
    m.abs().max()
}

fn unit(v: [f64; 3]) -> Vector3<f64> {
    let v = Vector3::from(v);
    let n = v.norm();
    if n < 1e-9 { Vector3::x() } else { v / n }
}

#[test]
fn exp_of_quarter_turn_about_z_maps_x_to_y() {
    let r = so3::exp(&Vector3::new(0.0, 0.0, PI / 2.0));
    let y = r * Vector3::x();
    assert!((y - Vector3::y()).norm() < 1e-12, "{y}");
}

#[test]
fn hat_matches_cross_product_and_vee_inverts_it() {
    let w = Vector3::new(0.3, -1.2, 2.0);
    let v = Vector3::new(-0.7, 0.1, 0.4);
    assert!((so3::hat(&w) * v - w.cross(&v)).norm() < 1e-15);
    assert_eq!(so3::vee(&so3::hat(&w)), w);
}

#[test]
fn se3_exp_translation_follows_v_matrix() {
    // A pure translation twist is a pure translation.
    let g = Se3::exp(&Twist::new(0.0, 0.0, 0.0, 1.0, 2.0, 3.0));
    assert_eq!(g.translation, Vector3::new(1.0, 2.0, 3.0));
    // A screw motion: rotation π about z with v = (0, 0, 1) moves along z by 1.
    let g = Se3::exp(&Twist::new(0.0, 0.0, PI, 0.0, 0.0, 1.0));
    assert!((g.translation - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
}

#[test]
fn log_of_identity_is_zero_and_finite() {
    let xi = Se3::identity().log();
    assert_eq!(xi, Twist::zeros());
}

#[test]
fn taylor_branch_is_continuous_at_threshold() {
    for t in [
        so3::TAYLOR_THRESHOLD * (1.0 - 1e-9),
        so3::TAYLOR_THRESHOLD * (1.0 + 1e-9),
    ] {
        let a = so3::sinc1(t) - t.sin() / t;
        let b = so3::sinc2(t) - (1.0 - t.cos()) / (t * t);
        assert!(a.abs() < 1e-13 && b.abs() < 1e-9, "t={t} {a} {b}");
    }
    let below = Se3::exp(&Twist::new(0.0, 0.0, 0.009_999_999, 1.0, 0.0, 0.0));
    let above = Se3::exp(&Twist::new(0.0, 0.0, 0.010_000_001, 1.0, 0.0, 0.0));
    assert!(max_abs(&(below.rotation - above.rotation)) < 1e-8);
    assert!((below.translation - above.translation).norm() < 1e-8);
}

#[test]
fn log_at_exactly_pi_is_correct_not_zero() {
    for axis in [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [1.0, -2.0, 3.0],
    ] {
        let n = unit(axis);
        // The reference's acos((tr R − 1)/2) gives NaN here from round-off.
        let r = so3::exp(&(n * PI));
        let w = so3::log(&r);
        assert!(w.iter().all(|v| v.is_finite()));
        assert!((w.norm() - PI).abs() < 1e-7, "|w| = {}", w.norm());
        assert!(max_abs(&(so3::exp(&w) - r)) < 1e-9);
    }
}

#[test]
fn from_matrix_rejects_non_rigid() {
    let mut m = Se3::identity().to_matrix();
    m[(0, 0)] = -1.0; // reflection
    assert!(Se3::from_matrix(&m).is_err());
    let mut m = Se3::identity().to_matrix();
    m[(3, 0)] = 0.5;
    assert!(Se3::from_matrix(&m).is_err());
    let mut m = Se3::identity().to_matrix();
    m[(1, 1)] = 2.0;
    assert!(Se3::from_matrix(&m).is_err());
    let mut m = Se3::identity().to_matrix();
    m[(0, 3)] = f64::NAN;
    assert!(Se3::from_matrix(&m).is_err());
    let g = Se3::exp(&Twist::new(0.1, 0.2, 0.3, 1.0, 2.0, 3.0));
    let back = Se3::from_matrix(&g.to_matrix()).unwrap();
    assert!(max_abs(&(back.rotation - g.rotation)) < 1e-14);
}

#[test]
fn pose_error_of_known_offsets() {
    let a = Se3::identity();
    let b = Se3::exp(&Twist::new(0.0, 10f64.to_radians(), 0.0, 0.0, 0.0, 0.0));
    assert!((rotation_error_deg(&a, &b) - 10.0).abs() < 1e-10);
    let c = Se3::from_translation(Vector3::new(0.0, 0.003, 0.004));
    let e = PoseError::between(&c, &a);
    assert!((e.translation - 0.005).abs() < 1e-15 && e.rotation_deg == 0.0);
    assert!(e.within(5.0, 0.01) && !e.within(5.0, 0.001));
}

fn twist_strategy(max_angle: f64) -> impl Strategy<Value = Twist> {
    (
        prop::array::uniform3(-1.0f64..1.0),
        0.0..max_angle,
        prop::array::uniform3(-3.0f64..3.0),
    )
        .prop_map(|(axis, angle, v)| {
            let w = unit(axis) * angle;
            Twist::new(w.x, w.y, w.z, v[0], v[1], v[2])
        })
}

proptest! {
    #[test]
    fn exp_log_round_trip(xi in twist_strategy(PI - 1e-6)) {
        let back = Se3::exp(&xi).log();
        prop_assert!((back - xi).norm() < 1e-8 * (1.0 + xi.norm()), "{xi} -> {back}");
    }

    #[test]
    fn exp_log_round_trip_near_zero(xi in twist_strategy(0.02), scale in 1e-9f64..1.0) {
        let xi = Twist::from_fn(|i, _| if i < 3 { xi[i] * scale } else { xi[i] });
        let back = Se3::exp(&xi).log();
        prop_assert!((back - xi).norm() < 1e-12 * (1.0 + xi.norm()), "{xi} -> {back}");
    }

    #[test]
    fn log_exp_round_trip_near_pi(axis in prop::array::uniform3(-1.0f64..1.0), eps in 0.0f64..1e-3, v in prop::array::uniform3(-1.0f64..1.0)) {
        let w = unit(axis) * (PI - eps);
        let g = Se3::exp(&Twist::new(w.x, w.y, w.z, v[0], v[1], v[2]));
        let xi = g.log();
        prop_assert!(xi.iter().all(|x| x.is_finite()));
        let again = Se3::exp(&xi);
        prop_assert!(max_abs(&(again.rotation - g.rotation)) < 1e-8);
        prop_assert!((again.translation - g.translation).norm() < 1e-6);
        prop_assert!((so3::angle(&g.rotation) - (PI - eps)).abs() < 1e-9);
    }

    #[test]
    fn inverse_composes_to_identity(xi in twist_strategy(PI)) {
        let g = Se3::exp(&xi);
        for e in [g.compose(&g.inverse()), g.inverse().compose(&g)] {
            prop_assert!(max_abs(&(e.rotation - Matrix3::identity())) < 1e-12);
            prop_assert!(e.translation.norm() < 1e-12);
        }
    }

    #[test]
    fn composition_applies_right_to_left(a in twist_strategy(PI), b in twist_strategy(PI), p in prop::array::uniform3(-5.0f64..5.0)) {
        let (ga, gb) = (Se3::exp(&a), Se3::exp(&b));
        let p = Vector3::from(p);
        let lhs = (ga * gb).apply(&p);
        let rhs = ga.apply(&gb.apply(&p));
        prop_assert!((lhs - rhs).norm() < 1e-10);
        // Rotation error is symmetric and zero on the diagonal.
        prop_assert!((rotation_error_deg(&ga, &gb) - rotation_error_deg(&gb, &ga)).abs() < 1e-6);
        prop_assert!(rotation_error_deg(&ga, &ga) < 1e-5);
    }

    #[test]
    fn rotation_stays_orthonormal(xi in twist_strategy(PI)) {
        let r = Se3::exp(&xi).rotation;
        prop_assert!(max_abs(&(r.transpose() * r - Matrix3::identity())) < 1e-12);
        prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
    }
}
