//! The error measures against known answers.

use nalgebra::Vector3;
use pnlk_geom::metrics::{add_s, rotation_error_deg};
use pnlk_geom::{Se3, rng, shapes};

fn about_z(deg: f64) -> Se3 {
    Se3::from_rotation_vector_translation(
        &Vector3::new(0.0, 0.0, deg.to_radians()),
        &Vector3::zeros(),
    )
}

#[test]
fn add_s_forgives_a_symmetry_and_not_a_wrong_pose() {
    // A dense ring about z: turning it about z is a symmetry.
    let ring: Vec<[f32; 3]> = (0..3600)
        .map(|i| {
            let a = (i as f64 / 3600.0) * std::f64::consts::TAU;
            [a.cos() as f32, a.sin() as f32, 0.0]
        })
        .collect();
    let truth = Se3::identity();
    assert_eq!(add_s(&ring, &truth, &truth).unwrap(), 0.0);
    let turned = about_z(40.0);
    assert!((rotation_error_deg(&turned, &truth) - 40.0).abs() < 1e-9);
    // The gap between neighbours is 2π/3600 ≈ 0.0017: the turned ring lands within it.
    assert!(add_s(&ring, &turned, &truth).unwrap() < 0.001);
    // Tilting the ring is not a symmetry.
    let tilted =
        Se3::from_rotation_vector_translation(&Vector3::new(0.5, 0.0, 0.0), &Vector3::zeros());
    assert!(add_s(&ring, &tilted, &truth).unwrap() > 0.1);
    // A translation of 0.05 is an ADD-S of 0.05 on an asymmetric shape.
    let shape = shapes::asymmetric_assembly()
        .sample_surface(2000, &mut rng(1))
        .unwrap();
    let shifted = Se3::from_translation(Vector3::new(0.0, 0.0, 0.05));
    let e = add_s(shape.points(), &shifted, &truth).unwrap();
    assert!(e > 0.02 && e <= 0.05 + 1e-6, "{e}");
}
