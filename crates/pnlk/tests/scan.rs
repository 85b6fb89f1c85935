//! Scan-to-model registration on scans the tests make: the visible part of a shape placed in
//! front of a sensor at the origin, with a known pose.

use nalgebra::Vector3;
use pnlk::icp::{IcpConfig, IcpMethod};
use pnlk::scan::{ScanOptions, Visibility, icp_scan, register_scan};
use pnlk_geom::metrics::PoseError;
use pnlk_geom::partial::seen_from;
use pnlk_geom::{PointCloud, Se3, rng, shapes};

/// The model (a whole asymmetric shape in its unit box) and a scan of it: the shape moved by
/// `truth⁻¹` into the sensor's frame, 3.5 units in front of the origin, and cut to what the
/// sensor at the origin sees. `truth` maps the scan onto the model.
fn scan_and_model(angle_deg: f64, seed: u64) -> (PointCloud, PointCloud, Se3) {
    let mut model = shapes::asymmetric_assembly()
        .sample_surface(6000, &mut rng(seed))
        .unwrap()
        .without_normals();
    model.normalize_unit_box().unwrap();
    let axis = Vector3::new(0.3, 1.0, -0.4).normalize();
    let to_scan = Se3::from_rotation_vector_translation(
        &(axis * angle_deg.to_radians()),
        &Vector3::new(0.2, -0.1, 3.5),
    );
    let other = shapes::asymmetric_assembly()
        .sample_surface(6000, &mut rng(seed + 1))
        .unwrap()
        .without_normals();
    let mut other = other;
    other.normalize_unit_box().unwrap();
    let placed = other.transformed(&to_scan);
    let scan = PointCloud::new(seen_from(placed.points(), [0.0; 3]).unwrap());
    (scan, model, to_scan.inverse())
}

/// The loop's settings for the scans [`scan_and_model`] makes (cut by the paper's model).
fn mean_depth() -> ScanOptions {
    ScanOptions {
        visibility: Visibility::MeanDepth,
        ..ScanOptions::default()
    }
}

#[test]
fn icp_with_visibility_passes_finds_a_scans_pose() {
    let (scan, model, truth) = scan_and_model(10.0, 1);
    assert!(
        scan.len() > 1500 && scan.len() < 4500,
        "{} points seen",
        scan.len()
    );
    // Trimmed: the scan's edge and the model's visible edge never match exactly, and without
    // trimming ICP drifts along with the visibility it re-takes.
    let cfg = IcpConfig {
        method: IcpMethod::PointToPlane,
        max_iterations: 3,
        trim: 0.2,
        ..IcpConfig::default()
    };
    let r = icp_scan(&scan, &model, &cfg, &mean_depth()).unwrap();
    let e = PoseError::between(&r.transform, &truth);
    assert!(
        e.rotation_deg < 1.0 && e.translation < 0.02,
        "{e:?} after {} passes",
        r.passes
    );
    assert!(r.passes > 1 && r.visible > 0 && r.residual.is_finite());
}

#[test]
fn pointnetlk_runs_the_visibility_loop_and_bad_scans_are_named() {
    let net = pnlk::builtin::network().unwrap();
    let (scan, model, _) = scan_and_model(0.0, 2);
    let lk = pnlk::lk::LkConfig::default();
    let r = register_scan(net, &scan, &model, (&lk, 1), &mean_depth()).unwrap();
    assert!(r.passes >= 1 && r.transform.rotation.iter().all(|v| v.is_finite()));
    // Too few points, a sensor inside the model, a flat model.
    let few = PointCloud::new(scan.points()[..10].to_vec());
    let e = register_scan(net, &few, &model, (&lk, 1), &mean_depth()).unwrap_err();
    assert!(e.to_string().contains("at least 20"), "{e}");
    let inside = ScanOptions {
        sensor: [0.2, -0.1, 3.5],
        ..mean_depth()
    };
    let e = register_scan(net, &scan, &model, (&lk, 1), &inside).unwrap_err();
    assert!(
        e.to_string().contains("inside the model's bounding box"),
        "{e}"
    );
    let flat = PointCloud::new(
        (0..400)
            .map(|i| [(i % 20) as f32, (i / 20) as f32, 0.0])
            .collect(),
    );
    let e = register_scan(net, &scan, &flat, (&lk, 1), &mean_depth()).unwrap_err();
    assert!(
        e.to_string().contains("model's points lie on a plane"),
        "{e}"
    );
    // A scan on a line: named, for PointNetLK and ICP alike.
    let line = PointCloud::new((0..50).map(|i| [0.1, 0.02 * i as f32, 1.0]).collect());
    let e = register_scan(net, &line, &model, (&lk, 1), &mean_depth()).unwrap_err();
    assert!(e.to_string().contains("scan's points lie on a line"), "{e}");
    let e = icp_scan(&line, &model, &IcpConfig::default(), &mean_depth()).unwrap_err();
    assert!(e.to_string().contains("scan's points lie on a line"), "{e}");
}

#[test]
fn turned_starts_find_a_scan_turned_beyond_the_passes_basin() {
    use pnlk::search::SearchMode;
    let (scan, model, truth) = scan_and_model(150.0, 3);
    let cfg = IcpConfig {
        method: IcpMethod::PointToPlane,
        max_iterations: 3,
        trim: 0.2,
        ..IcpConfig::default()
    };
    let local = ScanOptions {
        search: SearchMode::Off,
        ..mean_depth()
    };
    let r = icp_scan(&scan, &model, &cfg, &local).unwrap();
    let e = PoseError::between(&r.transform, &truth);
    assert!(
        !r.searched && e.rotation_deg > 20.0,
        "{e:?}: local passes alone"
    );
    let turned = r;
    let r = icp_scan(&scan, &model, &cfg, &mean_depth()).unwrap();
    let e = PoseError::between(&r.transform, &truth);
    assert!(
        r.searched,
        "the passes from the start did not lay the scan on the model"
    );
    assert!(
        e.rotation_deg < 1.0 && e.translation < 0.02,
        "{e:?} with turned starts"
    );
    assert!(r.fit.solved(), "{:?}", r.fit);
    // `--refine icp` from a result turned over (here the local passes') searches from the
    // start as the options ask, so it ends no worse than searched ICP alone.
    let refined = pnlk::scan::refine_scan(&scan, &model, &turned, &cfg, &mean_depth()).unwrap();
    let e = PoseError::between(&refined.transform, &truth);
    assert!(
        e.rotation_deg < 1.0 && e.translation < 0.02,
        "{e:?} refined from a turned result"
    );
    let refined = pnlk::scan::refine_scan(&scan, &model, &turned, &cfg, &local).unwrap();
    let e = PoseError::between(&refined.transform, &truth);
    assert!(e.rotation_deg > 20.0, "{e:?} refined without the search");
    // PointNetLK's loop (which searches the same way where its passes fail) finds the basin;
    // the last few hundredths of translation are what `--refine icp` is for (on this pair
    // 0.54° / 0.031 in f32, 1.0° / 0.054 in bf16: the scan loop's sampling noise, which
    // `pnlk eval partial` showed is not worse in bf16 over 320 pairs).
    let net = pnlk::builtin::network().unwrap();
    let lk = pnlk::lk::LkConfig::default();
    let r = register_scan(net, &scan, &model, (&lk, 1), &mean_depth()).unwrap();
    let e = PoseError::between(&r.transform, &truth);
    assert!(
        e.rotation_deg < 5.0 && e.translation < 0.07,
        "{e:?} PointNetLK with turned starts"
    );
}

#[test]
fn the_built_in_partial_model_places_a_scan() {
    assert_ne!(
        pnlk::builtin::PARTIAL_MODEL_BYTES,
        pnlk::builtin::MODEL_BYTES,
        "two different models"
    );
    let net = pnlk::builtin::partial_network().unwrap();
    let (scan, model, truth) = scan_and_model(20.0, 4);
    let lk = pnlk::lk::LkConfig::default();
    let r = register_scan(net, &scan, &model, (&lk, 1), &mean_depth()).unwrap();
    let e = PoseError::between(&r.transform, &truth);
    // PointNetLK alone places a scan's rotation well and its translation within a few
    // hundredths (0.035 here); `--refine icp` settles the rest.
    assert!(e.rotation_deg < 2.0 && e.translation < 0.05, "{e:?}");
}

#[test]
fn a_scan_of_the_surface_facing_the_sensor_is_placed_with_surface_visibility() {
    // The default visibility, on a scan cut the way a real one is: the surface facing the
    // sensor, hidden parts left out.
    let mut model = shapes::asymmetric_assembly()
        .sample_surface(6000, &mut rng(7))
        .unwrap()
        .without_normals();
    model.normalize_unit_box().unwrap();
    let to_scan = Se3::from_rotation_vector_translation(
        &(Vector3::new(0.3, 1.0, -0.4).normalize() * 25f64.to_radians()),
        &Vector3::new(0.2, -0.1, 3.5),
    );
    let mut other = shapes::asymmetric_assembly()
        .sample_surface(6000, &mut rng(8))
        .unwrap()
        .without_normals();
    other.normalize_unit_box().unwrap();
    let placed = other.transformed(&to_scan);
    let spacing = 1.0 / (placed.len() as f64).sqrt();
    let mask = pnlk_geom::partial::depth_buffer(placed.points(), [0.0; 3], spacing).unwrap();
    let scan = placed.filter(&mask);
    let truth = to_scan.inverse();
    let net = pnlk::builtin::partial_network().unwrap();
    let lk = pnlk::lk::LkConfig::default();
    let opts = ScanOptions::default();
    assert_eq!(opts.visibility, Visibility::Surface);
    let coarse = register_scan(net, &scan, &model, (&lk, 1), &opts).unwrap();
    let e = PoseError::between(&coarse.transform, &truth);
    assert!(
        e.rotation_deg < 5.0 && e.translation < 0.05,
        "{e:?} PointNetLK"
    );
    let cfg = pnlk::scan::refine_config(IcpMethod::PointToPlane, None);
    let fine = pnlk::scan::refine_scan(&scan, &model, &coarse, &cfg, &opts).unwrap();
    let e = PoseError::between(&fine.transform, &truth);
    assert!(
        e.rotation_deg < 1.0 && e.translation < 0.01,
        "{e:?} refined"
    );
    // The refinement keeps the best of its ICP runs: at least as good as each of them.
    for passes in [opts.passes, pnlk::scan::REFINE_SHORT_PASSES] {
        let one = icp_scan(
            &scan,
            &model,
            &cfg,
            &ScanOptions {
                init: Some(coarse.transform),
                passes,
                search: pnlk::search::SearchMode::Off,
                ..opts
            },
        )
        .unwrap();
        assert!(
            fine.fit.confidence >= one.fit.confidence,
            "{} passes: {:?} against the refinement's {:?}",
            passes,
            one.fit,
            fine.fit
        );
    }
}
