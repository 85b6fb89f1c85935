//! Point-cloud operations, sampling, perturbations, the sensor model and the kd-tree.

use nalgebra::Vector3;
use pnlk_geom::knn::{NearestNeighbors, median};
use pnlk_geom::partial::{
    SENSOR_SHIFT, depth_buffer, depth_mask, depth_span, hidden_point_removal,
    hidden_point_removal_with, masked, seen_from, seen_within, shared_part, views_around,
    visibility_mask,
};
use pnlk_geom::perturb::{TestPerturbation, training_twist};
use pnlk_geom::{GeomError, PointCloud, Se3, Spread, rng, shapes};
use rand::Rng;

fn random_cloud(n: usize, seed: u64) -> PointCloud {
    let mut r = rng(seed);
    PointCloud::new(
        (0..n)
            .map(|_| {
                [
                    r.random::<f32>() * 4.0 - 1.0,
                    r.random(),
                    r.random::<f32>() * 2.0,
                ]
            })
            .collect(),
    )
}

#[test]
fn unit_box_normalisation_matches_reference() {
    let mut c = random_cloud(500, 1);
    let before = c.clone();
    let ub = c.normalize_unit_box().unwrap();
    let b = c.bounding_box().unwrap();
    assert!((b.max_extent() - 1.0).abs() < 1e-5);
    let m = c.centroid().unwrap();
    assert!(m.iter().all(|v| v.abs() < 1e-6), "{m:?}");
    // The returned similarity maps the original onto the normalised cloud and back.
    for (p, q) in before.points().iter().zip(c.points()) {
        let a = ub.apply(*p);
        let back = ub.undo(*q);
        for i in 0..3 {
            assert!((a[i] - q[i]).abs() < 1e-5 && (back[i] - p[i]).abs() < 1e-5);
        }
    }
    let mut flat = PointCloud::new(vec![[1.0, 2.0, 3.0]; 4]);
    assert!(flat.normalize_unit_box().is_err());
}

#[test]
fn centring_and_validation() {
    let mut c = PointCloud::new(vec![[1.0, 0.0, 0.0], [3.0, 2.0, -4.0]]);
    assert_eq!(c.centre().unwrap(), [2.0, 1.0, -2.0]);
    assert_eq!(c.points()[0], [-1.0, -1.0, 2.0]);
    assert!(PointCloud::new(vec![]).validate().is_err());
    assert!(PointCloud::new(vec![]).centroid().is_err());
    let bad = PointCloud::new(vec![[0.0; 3], [0.0, f32::NAN, 0.0]]);
    assert!(matches!(
        bad.validate(),
        Err(pnlk_geom::GeomError::NonFinite { index: 1, .. })
    ));
    assert!(PointCloud::with_normals(vec![[0.0; 3]], vec![]).is_err());
}

#[test]
fn resampling_is_seeded_and_follows_the_reference_scheme() {
    let c = random_cloud(100, 2);
    let a = c.resample(60, &mut rng(7)).unwrap();
    let b = c.resample(60, &mut rng(7)).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c.resample(60, &mut rng(8)).unwrap());
    let idx = pnlk_geom::cloud::resample_indices(100, 60, &mut rng(7)).unwrap();
    let mut s = idx.clone();
    s.sort();
    s.dedup();
    assert_eq!(s.len(), 60, "a subset without replacement");
    // N < n: repeated permutations, so every index appears 2 or 3 times for 250 of 100.
    let idx = pnlk_geom::cloud::resample_indices(100, 250, &mut rng(7)).unwrap();
    let mut counts = [0usize; 100];
    idx.iter().for_each(|&i| counts[i] += 1);
    assert!(counts.iter().all(|&k| k == 2 || k == 3));
    assert_eq!(counts.iter().filter(|&&k| k == 3).count(), 50);
    assert!(c.resample(10, &mut rng(0)).is_ok());
    assert!(PointCloud::default().resample(10, &mut rng(0)).is_err());
}

#[test]
fn surface_sampling_is_area_weighted_and_on_the_surface() {
    // A 2×1×1 box: the four long faces hold 8 of the 10 units of area.
    let mesh = shapes::cuboid([2.0, 1.0, 1.0]);
    assert!((mesh.area() - 10.0).abs() < 1e-9);
    let c = mesh.sample_surface(20000, &mut rng(3)).unwrap();
    let mut on_ends = 0;
    for (p, n) in c.points().iter().zip(c.normals().unwrap()) {
        let on_face = (p[0].abs() - 1.0).abs() < 1e-5
            || (p[1].abs() - 0.5).abs() < 1e-5
            || (p[2].abs() - 0.5).abs() < 1e-5;
        assert!(on_face, "{p:?} is not on the box");
        assert!(((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-5);
        if (p[0].abs() - 1.0).abs() < 1e-5 {
            on_ends += 1;
        }
    }
    let frac = on_ends as f64 / 20000.0;
    assert!(
        (frac - 0.2).abs() < 0.01,
        "end faces hold {frac}, expected 0.2"
    );
    let flat = pnlk_geom::TriangleMesh::new(vec![[0.0; 3]; 3], vec![[0, 1, 2]]).unwrap();
    assert!(flat.sample_surface(10, &mut rng(0)).is_err());
    assert!(pnlk_geom::TriangleMesh::new(vec![[0.0; 3]; 3], vec![[0, 1, 3]]).is_err());
}

#[test]
fn gaussian_noise_has_the_requested_spread() {
    let mut c = PointCloud::new(vec![[0.0; 3]; 20000]);
    c.add_gaussian_noise(0.02, &mut rng(4)).unwrap();
    let var: f64 = c
        .points()
        .iter()
        .flat_map(|p| p.iter())
        .map(|&v| (v as f64).powi(2))
        .sum::<f64>()
        / 60000.0;
    assert!((var.sqrt() - 0.02).abs() < 0.0005, "std {}", var.sqrt());
    let mut j = PointCloud::new(vec![[0.0; 3]; 1000]);
    j.jitter(0.05, 0.05, &mut rng(5)).unwrap();
    assert!(
        j.points()
            .iter()
            .flat_map(|p| p.iter())
            .all(|v| v.abs() <= 0.05)
    );
}

#[test]
fn transform_moves_points_and_rotates_normals() {
    let g = Se3::exp(&pnlk_geom::Twist::new(
        0.0,
        0.0,
        std::f64::consts::FRAC_PI_2,
        1.0,
        0.0,
        0.0,
    ));
    let c = PointCloud::with_normals(vec![[1.0, 0.0, 0.0]], vec![[1.0, 0.0, 0.0]]).unwrap();
    let t = c.transformed(&g);
    let expect = g.apply(&Vector3::new(1.0, 0.0, 0.0));
    assert!(
        (t.points()[0][0] as f64 - expect.x).abs() < 1e-6
            && (t.points()[0][1] as f64 - expect.y).abs() < 1e-6
    );
    assert!((t.normals().unwrap()[0][1] - 1.0).abs() < 1e-6);
}

#[test]
fn sensor_model_keeps_the_near_half() {
    let mut c = shapes::sphere(0.5, 24, 48)
        .sample_surface(10000, &mut rng(6))
        .unwrap();
    c.centre().unwrap();
    let mask = visibility_mask(c.points()).unwrap();
    let kept = mask.iter().filter(|m| **m).count() as f64 / mask.len() as f64;
    assert!((0.4..0.6).contains(&kept), "kept {kept}");
    // The kept points face the sensor: they lie on the side of −[1,1,1].
    let dir = Vector3::from(SENSOR_SHIFT).normalize();
    for (p, &m) in c.points().iter().zip(&mask) {
        let d = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64).dot(&dir);
        if m {
            assert!(d < 0.05, "visible point on the far side: {d}");
        }
    }
    assert!(visibility_mask(&[]).is_err());
}

#[test]
fn a_sensor_anywhere_keeps_the_near_half() {
    let mut c = shapes::sphere(0.5, 24, 48)
        .sample_surface(4000, &mut rng(2))
        .unwrap();
    c.centre().unwrap();
    // The paper's model is the depth mask from −SENSOR_SHIFT.
    assert_eq!(
        visibility_mask(c.points()).unwrap(),
        depth_mask(c.points(), SENSOR_SHIFT.map(|v| -v)).unwrap()
    );
    // From +y: the visible points are on the +y side.
    let mask = depth_mask(c.points(), [0.0, 4.0, 0.0]).unwrap();
    for (p, &m) in c.points().iter().zip(&mask) {
        if m {
            assert!(p[1] > -0.05, "visible point on the far side: {p:?}");
        }
    }
    assert!(depth_mask(&[], [0.0; 3]).is_err());
    assert!(depth_mask(c.points(), [f64::NAN, 0.0, 0.0]).is_err());
}

#[test]
fn hidden_point_removal_sees_one_cap_of_a_sphere() {
    let r = 0.5f64;
    let mut c = shapes::sphere(r as f32, 48, 96)
        .sample_surface(3000, &mut rng(3))
        .unwrap();
    c.centre().unwrap();
    // A sensor on the z axis at distance d sees the cap z > r²/d (tangent lines).
    let d = 3.0 * r;
    let mask = hidden_point_removal(c.points(), [0.0, 0.0, d]).unwrap();
    let cap = r * r / d;
    let (mut right, mut visible_below) = (0, 0);
    for (p, &m) in c.points().iter().zip(&mask) {
        let z = p[2] as f64;
        right += usize::from(m == (z > cap));
        visible_below += usize::from(m && z < cap - 0.05);
    }
    let n = c.len();
    assert!(
        right as f64 >= 0.97 * n as f64,
        "{right}/{n} classified as the cap"
    );
    assert_eq!(visible_below, 0, "points well below the horizon seen");
}

/// Of a 2-unit cube's points seen along its diagonal from (4, 4, 4), with the faces x = 1,
/// y = 1, z = 1 towards the sensor: (points on those faces, of them seen, others seen).
fn cube_faces_seen(points: &[[f32; 3]], mask: &[bool]) -> (usize, usize, usize) {
    let (mut near, mut near_seen, mut far_seen) = (0, 0, 0);
    for (p, &m) in points.iter().zip(mask) {
        if p.iter().any(|&v| v > 1.0 - 1e-4) {
            near += 1;
            near_seen += usize::from(m);
        } else {
            far_seen += usize::from(m);
        }
    }
    (near, near_seen, far_seen)
}

#[test]
fn hidden_point_removal_sees_three_faces_of_a_cube_along_its_diagonal() {
    let c = shapes::cuboid([2.0, 2.0, 2.0])
        .sample_surface(6000, &mut rng(4))
        .unwrap();
    let mask = hidden_point_removal(c.points(), [4.0, 4.0, 4.0]).unwrap();
    let (near, near_seen, far_seen) = cube_faces_seen(c.points(), &mask);
    // Far-face points next to the silhouette edges may pass (HPR is exact only in the limit);
    // none away from them.
    let deep_seen = c
        .points()
        .iter()
        .zip(&mask)
        .filter(|(p, m)| **m && p.iter().all(|&v| v < 0.8))
        .count();
    assert!(
        near_seen as f64 >= 0.95 * near as f64,
        "{near_seen}/{near} near-face points seen"
    );
    assert!(far_seen <= c.len() / 100, "{far_seen} far-face points seen");
    assert_eq!(
        deep_seen, 0,
        "far-face points away from the silhouette seen"
    );
}

#[test]
fn hidden_point_removal_names_what_it_cannot_do() {
    let c = shapes::cuboid([2.0, 2.0, 2.0])
        .sample_surface(200, &mut rng(5))
        .unwrap();
    let e = hidden_point_removal(c.points(), [0.0, 0.0, 0.0]).unwrap_err();
    assert!(
        e.to_string().contains("inside the cloud's bounding box"),
        "{e}"
    );
    let e = hidden_point_removal(&c.points()[..3], [5.0, 0.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("at least 4"), "{e}");
    assert!(hidden_point_removal_with(c.points(), [5.0, 0.0, 0.0], 0.5).is_err());
    // A plane seen edge-on (the sensor in its plane) spans no volume.
    let plane: Vec<[f32; 3]> = (0..50)
        .map(|i| [(i % 7) as f32, (i / 7) as f32, 0.0])
        .collect();
    let e = hidden_point_removal(&plane, [20.0, 3.0, 0.0]).unwrap_err();
    assert!(e.to_string().contains("spans no volume"), "{e}");
    assert!(hidden_point_removal(&[], [1.0; 3]).is_err());
}

#[test]
fn training_perturbations_match_the_reference_distribution() {
    let mut r = rng(9);
    let angles: Vec<f64> = (0..20000)
        .map(|_| {
            let xi = training_twist(0.8, &mut r);
            assert!(xi.norm() <= 0.8 + 1e-12);
            Se3::exp(&xi).angle_deg()
        })
        .collect();
    let mean = angles.iter().sum::<f64>() / angles.len() as f64;
    let max = angles.iter().cloned().fold(0.0, f64::max);
    // conventions.md: rotation angles up to 45.7°, mean 15.6°.
    assert!((mean - 15.6).abs() < 0.4, "mean {mean}");
    assert!(max <= 45.84 && max > 40.0, "max {max}");
}

#[test]
fn test_perturbations_have_the_exact_angle() {
    let mut r = rng(10);
    for _ in 0..200 {
        let p = TestPerturbation::sample(30.0, 0.3, &mut r).unwrap();
        assert!((p.transform().angle_deg() - 30.0).abs() < 1e-9);
        assert!(p.translation.iter().all(|t| (0.0..=0.3).contains(t)));
        assert_eq!(
            p.row()[3..],
            [p.translation.x, p.translation.y, p.translation.z]
        );
    }
    let a = TestPerturbation::sample(45.0, 0.3, &mut rng(1)).unwrap();
    assert_eq!(a, TestPerturbation::sample(45.0, 0.3, &mut rng(1)).unwrap());
    assert!(TestPerturbation::sample(200.0, 0.3, &mut r).is_err());
    assert!(TestPerturbation::sample(10.0, -1.0, &mut r).is_err());
}

#[test]
fn kd_tree_agrees_with_brute_force() {
    let c = random_cloud(3000, 11);
    let q = random_cloud(300, 12);
    let tree = NearestNeighbors::new(c.points()).unwrap();
    for p in q.points() {
        let brute = c
            .points()
            .iter()
            .map(|x| (0..3).map(|i| (x[i] - p[i]).powi(2)).sum::<f32>())
            .fold(f32::INFINITY, f32::min);
        let (i, d) = tree.nearest(p);
        assert!((d - brute).abs() < 1e-6);
        let x = c.points()[i];
        assert!(((0..3).map(|k| (x[k] - p[k]).powi(2)).sum::<f32>() - brute).abs() < 1e-6);
        let knn = tree.k_nearest(p, 5);
        assert_eq!(knn.len(), 5);
        assert!(knn.windows(2).all(|w| w[0].1 <= w[1].1));
        assert!((knn[0].1 - brute).abs() < 1e-6);
    }
    // Degenerate sets do not panic: all points equal, and an empty or NaN set is an error.
    let same = NearestNeighbors::new(&vec![[0.5f32; 3]; 1000]).unwrap();
    assert_eq!(same.nearest(&[0.0; 3]).1, 0.75);
    assert_eq!(same.k_nearest(&[0.0; 3], 2000).len(), 1000);
    assert!(NearestNeighbors::new(&[]).is_err());
    assert!(NearestNeighbors::new(&[[f32::INFINITY, 0.0, 0.0]]).is_err());
    assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
}

#[test]
fn voxel_downsampling_averages_each_voxel() {
    let c = PointCloud::new(vec![
        [0.1, 0.1, 0.1],
        [0.3, 0.3, 0.3],
        [1.5, 0.2, 0.2],
        [-0.5, 0.0, 0.0],
    ]);
    let d = c.voxel_downsample(1.0).unwrap();
    assert_eq!(d.len(), 3);
    assert!((d.points()[0][0] - 0.2).abs() < 1e-6);
    assert_eq!(d.points()[1], [1.5, 0.2, 0.2]);
    assert!(c.voxel_downsample(0.0).is_err());
    let dense = shapes::cuboid([1.0, 1.0, 1.0])
        .sample_surface(20000, &mut rng(1))
        .unwrap();
    let d = dense.voxel_downsample(0.1).unwrap();
    assert!(d.len() < 1000 && d.len() > 400, "{}", d.len());
    assert!(d.normals().is_some());
}

/// The median distance from a point to its nearest other one, over every point (exact, where
/// `knn::median_spacing` takes a sample of 500).
fn spacing(points: &[[f32; 3]]) -> f64 {
    let tree = pnlk_geom::knn::NearestNeighbors::new(points).unwrap();
    let mut d: Vec<f64> = points
        .iter()
        .map(|p| (tree.k_nearest(p, 2)[1].1 as f64).sqrt())
        .collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

#[test]
fn the_depth_buffer_sees_one_cap_of_a_sphere() {
    let r = 0.5f64;
    let mut c = shapes::sphere(r as f32, 48, 96)
        .sample_surface(3000, &mut rng(3))
        .unwrap();
    c.centre().unwrap();
    let d = 3.0 * r;
    let mask = depth_buffer(c.points(), [0.0, 0.0, d], spacing(c.points())).unwrap();
    // The cap z > r²/d faces the sensor; the depth buffer's cells blur the horizon, where the
    // hidden side lies just behind the seen one, and a cell that no front point fell in lets
    // the back show through: few points of the far half are seen.
    let cap = r * r / d;
    let (mut right, mut far, mut far_seen) = (0, 0, 0);
    for (p, &m) in c.points().iter().zip(&mask) {
        let z = p[2] as f64;
        right += usize::from(m == (z > cap));
        if z < -0.1 {
            far += 1;
            far_seen += usize::from(m);
        }
    }
    let n = c.len();
    assert!(
        right as f64 >= 0.9 * n as f64,
        "{right}/{n} classified as the cap"
    );
    // (A sensor this near, at three radii, makes the front's cells small: about 9% show through.)
    assert!(
        far_seen * 10 <= far,
        "{far_seen}/{far} of the far half seen"
    );
    assert!(
        depth_buffer(c.points(), [0.0, 0.0, 0.1], 0.03).is_err(),
        "a sensor inside"
    );
    assert!(
        depth_buffer(c.points(), [0.0, 0.0, d], 0.0).is_err(),
        "no spacing"
    );
}

#[test]
fn the_depth_buffer_sees_three_faces_of_a_cube_along_its_diagonal() {
    let c = shapes::cuboid([2.0, 2.0, 2.0])
        .sample_surface(6000, &mut rng(4))
        .unwrap();
    let mask = depth_buffer(c.points(), [4.0, 4.0, 4.0], spacing(c.points())).unwrap();
    // Far-face points by the silhouette edges share cells with near-face ones.
    let (near, near_seen, far_seen) = cube_faces_seen(c.points(), &mask);
    assert!(
        near_seen as f64 >= 0.95 * near as f64,
        "{near_seen}/{near} near-face points seen"
    );
    assert!(far_seen <= c.len() / 25, "{far_seen} far-face points seen");
}

#[test]
fn spread_counts_the_dimensions_a_cloud_spans_and_names_a_degenerate_one() {
    let mut r = rng(41);
    let mut jitter = |scale: f32| (r.random::<f32>() - 0.5) * scale;
    let along = |t: f32| [1.0 + 2.0 * t, -3.0 + t, 0.5 - t];
    let line: Vec<[f32; 3]> = (0..300).map(|i| along(i as f32 / 300.0)).collect();
    // A plane tilted off the axes, with rounding-size noise off it.
    let plane: Vec<[f32; 3]> = (0..300)
        .map(|i| {
            let (u, v) = ((i % 20) as f32 / 20.0, (i / 20) as f32 / 15.0);
            let n = jitter(2e-6);
            [u + n, v - n, 0.3 * u - 0.2 * v + n]
        })
        .collect();
    // A slab 1% as thick as it is wide is solid.
    let slab: Vec<[f32; 3]> = (0..300)
        .map(|i| [(i % 20) as f32 / 20.0, (i / 20) as f32 / 15.0, jitter(0.01)])
        .collect();
    let cases = [
        (vec![[0.1, -1.3, 7.7]; 51], Spread::Coincident),
        (line, Spread::Collinear),
        (plane, Spread::Planar),
        (slab, Spread::Solid),
        (random_cloud(200, 42).points().to_vec(), Spread::Solid),
    ];
    for (points, expected) in &cases {
        assert_eq!(Spread::of(points).unwrap(), *expected);
    }
    assert!(matches!(Spread::of(&[]), Err(GeomError::EmptyCloud)));
    // `require` names the cloud and what its points do; a solid cloud passes.
    let e = Spread::require(&cases[1].0, "source", Spread::Planar).unwrap_err();
    assert_eq!(
        e,
        GeomError::Degenerate {
            what: "source",
            spread: Spread::Collinear
        }
    );
    assert!(
        e.to_string()
            .starts_with("the source's points lie on a line"),
        "{e}"
    );
    assert!(
        Spread::require(&cases[2].0, "model", Spread::Solid)
            .unwrap_err()
            .to_string()
            .contains("model's points lie on a plane")
    );
    assert!(Spread::require(&cases[2].0, "template", Spread::Planar).is_ok());
}

#[test]
fn views_around_a_sensor_turn_it_evenly_about_the_centre() {
    let centre = [0.1, -0.2, 0.3];
    for sensor in [[2.0, 2.0, 2.0], [3.0, 0.0, 0.0], [0.1, -0.2, -2.7]] {
        let views = views_around(sensor, centre, 9, 3.0).unwrap();
        assert_eq!(views.len(), 9);
        assert_eq!(views[0], sensor);
        let c = Vector3::from(centre);
        let d0 = Vector3::from(sensor) - c;
        let mut sum = Vector3::zeros();
        for (k, v) in views.iter().enumerate() {
            let d = Vector3::from(*v) - c;
            assert!((d.norm() - d0.norm()).abs() < 1e-9, "view {k} {v:?}");
            let expected = if k == 0 {
                0.0
            } else if k <= 4 {
                3.0
            } else {
                6.0
            };
            assert!(
                (d.angle(&d0).to_degrees() - expected).abs() < 1e-9,
                "view {k}"
            );
            sum += d.normalize();
        }
        // Opposite turns: the views' mean direction is the first view's.
        assert!(sum.normalize().angle(&d0).to_degrees() < 1e-9);
        // Two axes, not one: the four first turns do not lie in a plane with the centre.
        let a = Vector3::from(views[1]) - Vector3::from(views[3]);
        let b = Vector3::from(views[2]) - Vector3::from(views[4]);
        assert!(a.normalize().dot(&b.normalize()).abs() < 1e-9);
    }
    assert_eq!(
        views_around([1.0; 3], [0.0; 3], 1, 3.0).unwrap(),
        vec![[1.0; 3]]
    );
    assert!(views_around([0.5; 3], [0.5; 3], 5, 3.0).is_err());
    assert!(views_around([f64::NAN, 0.0, 0.0], [0.0; 3], 5, 3.0).is_err());
}

#[test]
fn a_cut_matched_to_a_scan_ends_where_the_scan_ends() {
    let sphere = shapes::sphere(0.5, 48, 96);
    let (a, b) = (
        sphere.sample_surface(2000, &mut rng(3)).unwrap(),
        sphere.sample_surface(2000, &mut rng(4)).unwrap(),
    );
    let sensor = [0.0, 0.0, 3.0];
    let far = |pts: &[[f32; 3]], s: [f64; 3]| {
        pts.iter()
            .map(|p| {
                Vector3::new(p[0] as f64 - s[0], p[1] as f64 - s[1], p[2] as f64 - s[2]).norm()
            })
            .fold(0.0, f64::max)
    };
    // The scan: sample a cut at its mean depth; its span from the nearest point.
    let scan = seen_from(a.points(), sensor).unwrap();
    let span = depth_span(&scan, sensor).unwrap();
    // From distance 3 the sphere's points lie 2.5 to 3.5 away; the mean cut lies near 3.03.
    assert!(span > 0.4 && span < 0.65, "span {span}");
    // The other sample cut at that span ends where the scan does and keeps as large a share.
    let model = seen_within(b.points(), sensor, span).unwrap();
    assert!((far(&model, sensor) - far(&scan, sensor)).abs() < 0.01);
    // (Two samples' shares of a cap differ by about 0.016 from sampling alone.)
    let share = |n: usize| n as f64 / 2000.0;
    let (m, s) = (share(model.len()), share(scan.len()));
    assert!((m - s).abs() < 0.05, "{m} against {s}");
    // A sensor moved along its line of sight keeps nearly the same points.
    let moved = seen_within(b.points(), [0.0, 0.0, 3.1], span).unwrap();
    assert!(
        moved.len().abs_diff(model.len()) < 40,
        "{} against {}",
        moved.len(),
        model.len()
    );
    // A span of zero keeps the nearest point; bad spans and clouds are named errors.
    assert_eq!(seen_within(b.points(), sensor, 0.0).unwrap().len(), 1);
    assert!(seen_within(b.points(), sensor, -0.1).is_err());
    assert!(seen_within(b.points(), sensor, f64::NAN).is_err());
    assert!(seen_within(&[], sensor, 0.5).is_err());
    assert!(depth_span(&[], sensor).is_err());
}

#[test]
fn shared_part_keeps_what_both_samples_hold() {
    // Two grids on the plane z = 0 (step 0.02), a on x in [0, 1] and b on x in [0.31, 1.31]
    // offset by half a step in x and y: where both lie, each point's nearest in the other is
    // 0.0141 away (the gap); a point one step beyond the other's edge is 0.0316 away.
    let grid = |x0: f32| -> Vec<[f32; 3]> {
        (0..51)
            .flat_map(|i| (0..51).map(move |j| [x0 + 0.02 * i as f32, 0.02 * j as f32, 0.0]))
            .collect()
    };
    let a = grid(0.0);
    let b: Vec<[f32; 3]> = grid(0.31)
        .iter()
        .map(|p| [p[0], p[1] + 0.01, 0.0])
        .collect();
    let (in_a, in_b) = shared_part(&a, &b, 2.0).unwrap();
    for (p, kept) in a.iter().zip(&in_a) {
        assert_eq!(*kept, p[0] > 0.295, "a's point at x = {}", p[0]);
    }
    for (p, kept) in b.iter().zip(&in_b) {
        assert_eq!(*kept, p[0] < 1.015, "b's point at x = {}", p[0]);
    }
    assert_eq!(masked(&a, &in_a).len(), 36 * 51);
    assert_eq!(masked(&b, &in_b).len(), 36 * 51);
    // Lifted 0.2 off the plane (an estimate far off), the gap widens and b keeps every point.
    let lifted: Vec<[f32; 3]> = b.iter().map(|p| [p[0], p[1], 0.2]).collect();
    let (_, in_lifted) = shared_part(&a, &lifted, 2.0).unwrap();
    assert!(in_lifted.iter().all(|k| *k));
    // Bad factors and empty clouds are named errors.
    for f in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(shared_part(&a, &b, f).is_err(), "factor {f}");
    }
    assert!(shared_part(&[], &b, 2.0).is_err());
    assert!(shared_part(&a, &[], 2.0).is_err());
}
