//! The real data in `../shared/data` (beside the repository): every file loads with the counts
//! its README gives, and the shipped ground truths align the scans. Skips, saying why, when the
//! folder is absent.

use pnlk_geom::knn::{NearestNeighbors, median, nearest_distances};
use pnlk_geom::{PointCloud, Se3, rng};
use pnlk_io::poses::read_stanford_conf;
use pnlk_io::transform::read_transform;
use pnlk_io::{Format, load};
use std::path::{Path, PathBuf};

/// `../shared/data` beside the workspace root, or `None` (with a printed reason).
fn shared_data() -> Option<PathBuf> {
    pnlk_io::shared_for_test(Path::new(env!("CARGO_MANIFEST_DIR")), "data")
}

/// (path, format, points, faces) for every data file of `../shared/data/README.md`.
const FILES: &[(&str, Format, usize, usize)] = &[
    ("stanford_bunny/data/bun000.ply", Format::Ply, 40256, 0),
    ("stanford_bunny/data/bun045.ply", Format::Ply, 40097, 0),
    ("stanford_bunny/data/bun090.ply", Format::Ply, 30379, 0),
    ("stanford_bunny/data/bun180.ply", Format::Ply, 40251, 0),
    ("stanford_bunny/data/bun270.ply", Format::Ply, 31701, 0),
    ("stanford_bunny/data/bun315.ply", Format::Ply, 35336, 0),
    ("stanford_bunny/data/chin.ply", Format::Ply, 37738, 0),
    ("stanford_bunny/data/ear_back.ply", Format::Ply, 32193, 0),
    ("stanford_bunny/data/top2.ply", Format::Ply, 38298, 0),
    ("stanford_bunny/data/top3.ply", Format::Ply, 36023, 0),
    (
        "stanford_bunny/reconstruction/bun_zipper.ply",
        Format::Ply,
        35947,
        69451,
    ),
    (
        "stanford_bunny/reconstruction/bun_zipper_res2.ply",
        Format::Ply,
        8171,
        16301,
    ),
    (
        "stanford_bunny/reconstruction/bun_zipper_res3.ply",
        Format::Ply,
        1889,
        3851,
    ),
    (
        "stanford_bunny/reconstruction/bun_zipper_res4.ply",
        Format::Ply,
        453,
        948,
    ),
    (
        "stanford_dragon/dragon_vrip_res4.ply",
        Format::Ply,
        5205,
        11102,
    ),
    (
        "stanford_dragon/dragon_vrip_res3.ply",
        Format::Ply,
        22998,
        47794,
    ),
    (
        "modelnet/airplane/airplane_0005.off",
        Format::Off,
        14370,
        35219,
    ),
    (
        "modelnet/airplane/airplane_0006.off",
        Format::Off,
        13091,
        29589,
    ),
    ("modelnet/bathtub/bathtub_0001.off", Format::Off, 3514, 3546),
    ("modelnet/bathtub/bathtub_0002.off", Format::Off, 700, 664),
    ("modelnet/bathtub/bathtub_0004.off", Format::Off, 2842, 3519),
    ("modelnet/bathtub/bathtub_0107.off", Format::Off, 1568, 1820),
    ("modelnet/bathtub/bathtub_0108.off", Format::Off, 352, 322),
    (
        "modelnet/bathtub/bathtub_0109.off",
        Format::Off,
        7422,
        12400,
    ),
    ("modelnet/bed/bed_0001.off", Format::Off, 2095, 1807),
    ("modelnet/bed/bed_0003.off", Format::Off, 2644, 2440),
    ("modelnet/chair/chair_0001.off", Format::Off, 2382, 2234),
    ("modelnet/chair/chair_0002.off", Format::Off, 192, 96),
    ("modelnet/chair/chair_0890.off", Format::Off, 1658, 2996),
    (
        "modelnet/flower_pot/flower_pot_0002.off",
        Format::Off,
        55109,
        18985,
    ),
    ("modelnet/stool/stool_0002.off", Format::Off, 547, 344),
    ("modelnet/toilet/toilet_0001.off", Format::Off, 3739, 6341),
    ("modelnet/toilet/toilet_0002.off", Format::Off, 11098, 17826),
    ("3dmatch_geotransformer_demo/src.npy", Format::Npy, 15953, 0),
    ("3dmatch_geotransformer_demo/ref.npy", Format::Npy, 18977, 0),
    ("lidar_small_gicp/source.ply", Format::Ply, 69792, 0),
    ("lidar_small_gicp/target.ply", Format::Ply, 69088, 0),
    ("pcl_room_scans/room_scan1.pcd", Format::Pcd, 112586, 0),
    ("pcl_room_scans/room_scan2.pcd", Format::Pcd, 112624, 0),
];

#[test]
fn every_shared_file_loads_with_its_documented_counts() {
    let Some(data) = shared_data() else { return };
    for &(rel, format, points, faces) in FILES {
        let l = load(data.join(rel)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            (l.format, l.cloud.len(), l.faces),
            (format, points, faces),
            "{rel}"
        );
        assert!(l.cloud.validate().is_ok(), "{rel}");
    }
    let room = load(data.join("pcl_room_scans/room_scan1.pcd")).unwrap();
    assert_eq!(room.encoding, "binary_compressed");
    let lidar = load(data.join("lidar_small_gicp/source.ply")).unwrap();
    assert_eq!(lidar.encoding, "binary_little_endian");
    // The other files: the perturbation tables and the pose files.
    let pert = data.join("pointnetlk_perturbations");
    for (name, rows, deg) in [("pert_000.csv", 1202, 0.0), ("pert_010.csv", 1202, 10.0)] {
        let r = pnlk_io::transform::read_rows(&pert.join(name)).unwrap();
        assert_eq!(r.len(), rows);
        for row in &r {
            let g = pnlk_io::transform::RowFormat::RotationTranslation.to_se3(row);
            assert!(
                (g.angle_deg() - deg).abs() < 1e-3,
                "{name}: {}",
                g.angle_deg()
            );
        }
    }
    let r = pnlk_io::transform::read_rows(&pert.join("gt_poses_pointnetlk_revisited.csv")).unwrap();
    assert_eq!(r.len(), 10000);
    assert!(r.iter().all(|x| {
        ((x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
            .sqrt()
            .to_degrees()
            - 40.0)
            .abs()
            < 1e-3
    }));
}

fn subsample(c: &PointCloud, n: usize) -> PointCloud {
    c.resample(n.min(c.len()), &mut rng(0)).unwrap()
}

fn inlier_stats(src: &PointCloud, g: &Se3, tree: &NearestNeighbors, radius: f32) -> (f64, f32) {
    let d = nearest_distances(tree, src.transformed(g).points());
    let inl: Vec<f32> = d.iter().copied().filter(|&x| x < radius).collect();
    (inl.len() as f64 / d.len() as f64, median(&d).unwrap())
}

#[test]
fn bunny_conf_poses_bring_every_scan_onto_the_zippered_mesh() {
    let Some(data) = shared_data() else { return };
    let dir = data.join("stanford_bunny");
    let poses = read_stanford_conf(&dir.join("data/bun.conf")).unwrap();
    assert_eq!(poses.len(), 10);
    let zipper = load(dir.join("reconstruction/bun_zipper.ply"))
        .unwrap()
        .cloud;
    let tree = NearestNeighbors::new(zipper.points()).unwrap();
    for p in &poses {
        let scan = subsample(&load(dir.join("data").join(&p.file)).unwrap().cloud, 1500);
        let (within_2mm, med) = inlier_stats(&scan, &p.scan_to_world, &tree, 0.002);
        assert!(med < 0.001, "{}: median distance {med} m", p.file);
        assert!(within_2mm > 0.95, "{}: {within_2mm} within 2 mm", p.file);
        if p.file == "bun045.ply" {
            let (_, med_literal) = inlier_stats(
                &scan,
                &Se3::new(
                    p.scan_to_world.rotation.transpose(),
                    p.scan_to_world.translation,
                ),
                &tree,
                0.002,
            );
            assert!(
                med_literal > 0.002,
                "{}: the literal reading must not align ({med_literal})",
                p.file
            );
        }
    }
}

#[test]
fn three_d_match_and_lidar_ground_truths_bring_source_near_target() {
    let Some(data) = shared_data() else { return };
    let d = data.join("3dmatch_geotransformer_demo");
    let src = subsample(&load(d.join("src.npy")).unwrap().cloud, 3000);
    let reference = load(d.join("ref.npy")).unwrap().cloud;
    let gt = read_transform(&d.join("gt.npy")).unwrap();
    let tree = NearestNeighbors::new(reference.points()).unwrap();
    let (with_gt, _) = inlier_stats(&src, &gt, &tree, 0.05);
    let (with_id, _) = inlier_stats(&src, &Se3::identity(), &tree, 0.05);
    // README: 43.6% within 5 cm with gt, 17% with identity.
    assert!(
        with_gt > 0.38 && with_id < 0.25,
        "3DMatch: gt {with_gt}, identity {with_id}"
    );

    let d = data.join("lidar_small_gicp");
    let src = subsample(&load(d.join("source.ply")).unwrap().cloud, 5000);
    let target = load(d.join("target.ply")).unwrap().cloud;
    let gt = read_transform(&d.join("T_target_source.txt")).unwrap();
    let tree = NearestNeighbors::new(target.points()).unwrap();
    let (with_gt, med_gt) = inlier_stats(&src, &gt, &tree, 0.2);
    let (with_id, med_id) = inlier_stats(&src, &Se3::identity(), &tree, 0.2);
    // README: 83% within 20 cm with T (median 5.0 cm), 73% with identity (6.0 cm).
    assert!(
        with_gt > 0.8 && with_gt > with_id + 0.05,
        "LiDAR: T {with_gt}, identity {with_id}"
    );
    assert!(
        med_gt < med_id,
        "LiDAR medians: T {med_gt}, identity {med_id}"
    );
}
