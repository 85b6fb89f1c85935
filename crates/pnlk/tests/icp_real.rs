//! ICP on the real pairs in ../shared/data: the LiDAR and 3DMatch pairs recover their ground
//! truth from a guess near it, and the bunny scan bun045 converges onto bun000 from identity.
//! Skips, saying why, when the folder is absent.

use pnlk::icp::{IcpConfig, IcpMethod, icp};
use pnlk_geom::knn::{median, nearest_distances};
use pnlk_geom::metrics::PoseError;
use pnlk_geom::{NearestNeighbors, PointCloud, Se3, Twist};
use pnlk_io::load;
use pnlk_io::poses::read_stanford_conf;
use pnlk_io::transform::read_transform;
use std::path::{Path, PathBuf};

fn data() -> Option<PathBuf> {
    pnlk_io::shared_for_test(Path::new(env!("CARGO_MANIFEST_DIR")), "data")
}

/// The fraction of `src` points (moved by `g`) within `radius` of `dst`, and the median
/// distance of those inliers: the alignment measures the data README states.
fn overlap(src: &PointCloud, dst: &NearestNeighbors, g: &Se3, radius: f32) -> (f64, f32) {
    let d = nearest_distances(dst, src.transformed(g).points());
    let inl: Vec<f32> = d.iter().copied().filter(|&x| x < radius).collect();
    (
        inl.len() as f64 / d.len() as f64,
        median(&inl).unwrap_or(f32::INFINITY),
    )
}

#[test]
fn lidar_pair_recovers_its_reference_transform() {
    let Some(d) = data() else { return };
    let d = d.join("lidar_small_gicp");
    let src = load(d.join("source.ply"))
        .unwrap()
        .cloud
        .voxel_downsample(0.25)
        .unwrap();
    let tgt = load(d.join("target.ply"))
        .unwrap()
        .cloud
        .voxel_downsample(0.25)
        .unwrap();
    let gt = read_transform(&d.join("T_target_source.txt")).unwrap();
    // The reference is 0.7° and 0.5 m from identity: identity is the guess near it.
    let tree = NearestNeighbors::new(tgt.points()).unwrap();
    let (gt_in, gt_med) = overlap(&src, &tree, &gt, 0.2);
    for method in [IcpMethod::PointToPoint, IcpMethod::PointToPlane] {
        let cfg = IcpConfig {
            method,
            max_distance: Some(0.5),
            max_iterations: 60,
            ..IcpConfig::default()
        };
        let r = icp(&src, &tgt, &Se3::identity(), &cfg).unwrap();
        let e = PoseError::between(&r.transform, &gt);
        let (inl, med) = overlap(&src, &tree, &r.transform, 0.2);
        println!(
            "LiDAR {method:?}: {e:?}, {} iterations; within 20 cm {inl:.3} (reference {gt_in:.3}), median {med:.3} m (reference {gt_med:.3})",
            r.iterations
        );
        assert!(
            e.rotation_deg < 0.5 && e.translation < 0.03,
            "{method:?}: {e:?}"
        );
        // Point-to-plane minimises plane distances, so its point distances may be a little larger.
        assert!(
            inl >= gt_in - 0.03 && med <= gt_med * 1.15,
            "{method:?}: ICP aligns worse than the reference"
        );
    }
}

#[test]
fn three_d_match_pair_recovers_its_ground_truth() {
    let Some(d) = data() else { return };
    let d = d.join("3dmatch_geotransformer_demo");
    let src = load(d.join("src.npy")).unwrap().cloud;
    let reference = load(d.join("ref.npy")).unwrap().cloud;
    let gt = read_transform(&d.join("gt.npy")).unwrap();
    let tree = NearestNeighbors::new(reference.points()).unwrap();
    let (gt_in, gt_med) = overlap(&src, &tree, &gt, 0.05);
    // A guess 1.7° and 3.5 cm from the truth.
    let init = Se3::exp(&Twist::new(0.01, -0.01, 0.01, 0.02, -0.02, 0.02)) * gt;
    let cfg = IcpConfig {
        method: IcpMethod::PointToPlane,
        max_distance: Some(0.05),
        max_iterations: 60,
        ..IcpConfig::default()
    };
    let r = icp(&src, &reference, &init, &cfg).unwrap();
    let e = PoseError::between(&r.transform, &gt);
    let (inl, med) = overlap(&src, &tree, &r.transform, 0.05);
    println!(
        "3DMatch: {e:?}, {} iterations; within 5 cm {inl:.3} (ground truth {gt_in:.3}), inlier median {med:.4} m (ground truth {gt_med:.4})",
        r.iterations
    );
    // README: with gt 43.6% of the points lie within 5 cm, inlier median 1.6 cm. ICP reaches an
    // alignment at least that good; on this 40%-overlap pair of mostly planar surfaces it slides
    // up to a few degrees and centimetres along them, so the pose is checked loosely.
    assert!(
        inl >= gt_in && med <= gt_med * 1.1,
        "ICP aligns worse than the ground truth"
    );
    assert!(e.rotation_deg < 2.5 && e.translation < 0.15, "{e:?}");
}

#[test]
fn bunny_scans_converge_to_the_conf_pose_from_identity() {
    let Some(d) = data() else { return };
    let d = d.join("stanford_bunny/data");
    let poses = read_stanford_conf(&d.join("bun.conf")).unwrap();
    let pose = |f: &str| poses.iter().find(|p| p.file == f).unwrap().scan_to_world;
    // T_B→A = T_A⁻¹ · T_B: bun045's frame onto bun000's.
    let gt = pose("bun000.ply").inverse() * pose("bun045.ply");
    let a = load(d.join("bun000.ply")).unwrap().cloud;
    let b = load(d.join("bun045.ply"))
        .unwrap()
        .cloud
        .voxel_downsample(0.002)
        .unwrap();
    for method in [IcpMethod::PointToPoint, IcpMethod::PointToPlane] {
        let cfg = IcpConfig {
            method,
            max_iterations: 100,
            trim: 0.1,
            ..IcpConfig::default()
        };
        let r = icp(&b, &a, &Se3::identity(), &cfg).unwrap();
        let e = PoseError::between(&r.transform, &gt);
        println!(
            "bunny bun045 → bun000, {method:?}: {e:?} (truth {:.1}°), {} iterations",
            gt.angle_deg(),
            r.iterations
        );
        assert!(
            e.rotation_deg < 1.0 && e.translation < 0.002,
            "{method:?}: {e:?}"
        );
    }
}
