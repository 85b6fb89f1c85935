//! The procedural data set and the ModelNet40 reader, on trees the tests write (and on the
//! shared ModelNet meshes when present).

use pnlk_data::Dataset;
use pnlk_data::modelnet::{HALF1, HALF2, ModelNetSet, PointSource, Split};
use pnlk_data::procedural::{Family, ProceduralSet};
use std::path::Path;

fn unit_box(c: &pnlk_geom::PointCloud) {
    let b = c.bounding_box().unwrap();
    assert!(
        (b.max_extent() - 1.0).abs() < 1e-4,
        "extent {}",
        b.max_extent()
    );
    assert!(c.centroid().unwrap().iter().all(|v| v.abs() < 1e-4));
}

#[test]
fn every_family_makes_valid_varied_shapes() {
    for f in Family::ALL {
        let set = ProceduralSet {
            families: vec![f],
            per_family: 3,
            points: 500,
            seed: 1,
        };
        let a = set.get(0).unwrap();
        assert_eq!((a.label, a.class.as_str()), (f.label(), f.name()));
        assert_eq!(a.cloud.len(), 500);
        unit_box(&a.cloud);
        let (_, m0) = set.mesh(0);
        let (_, m1) = set.mesh(1);
        assert!(m0.validate().is_ok() && m0.area() > 0.0, "{f:?}");
        assert_ne!(
            m0.vertices, m1.vertices,
            "{f:?}: instances differ in proportions"
        );
        // Deterministic.
        assert_eq!(set.get(2).unwrap().cloud, set.get(2).unwrap().cloud);
        assert_eq!(Family::from_name(f.name()), Some(f));
    }
    let seen = ProceduralSet::seen(2, 100, 3);
    let unseen = ProceduralSet::unseen(2, 100, 3);
    assert!(
        seen.families.iter().all(|f| !unseen.families.contains(f)),
        "the split is disjoint"
    );
    assert_eq!(
        seen.families.len() + unseen.families.len(),
        Family::ALL.len()
    );
    assert_eq!(seen.len(), 16);
    assert!(seen.get(16).is_err());
    assert_eq!(seen.classes().len(), Family::ALL.len());
}

fn off(n: usize, glued: bool) -> String {
    let mut s = if glued {
        format!("OFF{n} 1 0\n")
    } else {
        format!("OFF\n{n} 1 0\n")
    };
    for i in 0..n {
        s += &format!(
            "{} {} {}\n",
            i as f32 * 10.0,
            (i * i) as f32,
            (i % 3) as f32 * 5.0
        );
    }
    s + "3 0 1 2\n"
}

#[test]
fn modelnet_tree_is_read_in_place() {
    let dir = tempfile::tempdir().unwrap();
    for (cat, split, name, glued) in [
        ("airplane", "train", "airplane_0001.off", false),
        ("airplane", "train", "airplane_0002.off", true),
        ("airplane", "test", "airplane_0627.off", false),
        ("toilet", "train", "toilet_0001.off", false),
    ] {
        let d = dir.path().join(cat).join(split);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(name), off(40, glued)).unwrap();
    }
    let before: Vec<_> = walk(dir.path());
    let train = ModelNetSet::open(
        dir.path(),
        Split::Train,
        &["airplane", "bathtub", "toilet"],
        64,
        PointSource::Vertices,
        1,
    )
    .unwrap();
    assert_eq!(train.len(), 3);
    assert_eq!(train.labels(), vec![0, 0, 2]);
    for i in 0..3 {
        let s = train.get(i).unwrap();
        assert_eq!(s.cloud.len(), 64, "resampled with repeats from 40 vertices");
        // Every vertex is kept (64 ≥ 40), so the unit box shows whole; repeats move the mean.
        let b = s.cloud.bounding_box().unwrap();
        assert!((b.max_extent() - 1.0).abs() < 1e-5);
    }
    let surface = ModelNetSet::open(
        dir.path(),
        Split::Train,
        &["toilet"],
        200,
        PointSource::Surface,
        1,
    )
    .unwrap();
    assert_eq!(surface.get(0).unwrap().cloud.len(), 200);
    let test = ModelNetSet::open(
        dir.path(),
        Split::Test,
        &HALF1,
        32,
        PointSource::Vertices,
        1,
    )
    .unwrap();
    assert_eq!(
        (test.len(), test.get(0).unwrap().class.as_str()),
        (1, "airplane")
    );
    assert!(
        ModelNetSet::open(
            dir.path(),
            Split::Test,
            &HALF2,
            32,
            PointSource::Vertices,
            1
        )
        .is_err()
    );
    assert!(
        ModelNetSet::open(
            &dir.path().join("nope"),
            Split::Train,
            &HALF1,
            32,
            PointSource::Vertices,
            1
        )
        .is_err()
    );
    assert_eq!(walk(dir.path()), before, "the data set is never written to");
}

fn walk(p: &Path) -> Vec<(std::path::PathBuf, u64)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(p).unwrap() {
        let e = e.unwrap();
        if e.path().is_dir() {
            out.extend(walk(&e.path()));
        } else {
            out.push((e.path(), e.metadata().unwrap().len()));
        }
    }
    out.sort();
    out
}

#[test]
fn shared_modelnet_meshes_load_as_a_flat_tree() {
    let Some(root) =
        pnlk_io::shared_for_test(Path::new(env!("CARGO_MANIFEST_DIR")), "data/modelnet")
    else {
        return;
    };
    let seen =
        ModelNetSet::open(&root, Split::Flat, &HALF1, 1024, PointSource::Surface, 1).unwrap();
    let unseen =
        ModelNetSet::open(&root, Split::Flat, &HALF2, 1024, PointSource::Vertices, 1).unwrap();
    // README: airplane 2, bathtub 6, bed 2, chair 3, flower_pot 1 (half1); stool 1, toilet 2 (half2).
    assert_eq!((seen.len(), unseen.len()), (14, 3));
    for set in [&seen, &unseen] {
        for i in 0..set.len() {
            let s = set.get(i).unwrap();
            assert_eq!(s.cloud.len(), 1024);
        }
    }
}

#[test]
fn batches_come_in_order_from_worker_threads_and_cover_the_epoch() {
    use pnlk_data::loader::BatchLoader;
    use std::sync::Arc;
    let set = Arc::new(ProceduralSet::seen(5, 64, 9)); // 40 samples
    let collect = |epoch: u64, workers: usize| -> Vec<Vec<usize>> {
        BatchLoader::new(set.clone(), 6, epoch, 1, workers, false)
            .map(|b| b.unwrap().iter().map(|s| s.label).collect())
            .collect()
    };
    let a = collect(0, 3);
    assert_eq!(a.len(), 7);
    assert_eq!(a.iter().map(|b| b.len()).sum::<usize>(), 40);
    assert_eq!(
        a,
        collect(0, 1),
        "the same batches whatever the number of workers"
    );
    assert_ne!(a, collect(1, 3), "each epoch is shuffled anew");
    let dropped = BatchLoader::new(set.clone(), 6, 0, 1, 2, true);
    assert_eq!(dropped.batches(), 6);
    // Dropping a loader part-way stops its workers.
    let mut early = BatchLoader::new(set, 6, 0, 1, 2, false);
    assert!(early.next().unwrap().is_ok());
    drop(early);
}

/// Writes `ply_data_<split>0.h5` as h5py writes the modelnet40_ply_hdf5_2048 files: `data`
/// (shapes × points × 3, f32) and `label` (shapes × 1, u8).
fn write_h5(dir: &Path, split: &str, clouds: &[Vec<[f32; 3]>], labels: &[u8]) {
    let points = clouds[0].len() as u64;
    let data: Vec<f32> = clouds.iter().flatten().flatten().copied().collect();
    let mut b = hdf5_pure::FileBuilder::new();
    b.create_dataset("data")
        .with_f32_data(&data)
        .with_shape(&[clouds.len() as u64, points, 3]);
    b.create_dataset("label")
        .with_data(labels)
        .with_shape(&[labels.len() as u64, 1]);
    b.write(dir.join(format!("ply_data_{split}0.h5"))).unwrap();
}

/// A cloud of `n` points on a box of the given size (to tell the shapes apart by extent).
fn box_cloud(n: usize, size: [f32; 3], seed: u64) -> Vec<[f32; 3]> {
    let mut r = pnlk_geom::rng(seed);
    (0..n)
        .map(|_| {
            let mut p = [0f32; 3];
            for (v, s) in p.iter_mut().zip(size) {
                *v = (rand::Rng::random::<f32>(&mut r) - 0.5) * s;
            }
            p
        })
        .collect()
}

#[test]
fn modelnet_hdf5_release_is_read_with_the_same_category_halves() {
    let dir = tempfile::tempdir().unwrap();
    // shape_names.txt: label 0 airplane (half 1), 1 bathtub (half 1), 2 toilet (half 2).
    std::fs::write(
        dir.path().join("shape_names.txt"),
        "airplane\nbathtub\ntoilet\n",
    )
    .unwrap();
    let clouds = [
        box_cloud(64, [2.0, 1.0, 1.0], 1),
        box_cloud(64, [1.0, 3.0, 1.0], 2),
        box_cloud(64, [1.0, 1.0, 4.0], 3),
        box_cloud(64, [5.0, 1.0, 1.0], 4),
    ];
    write_h5(dir.path(), "train", &clouds, &[2, 0, 1, 0]);
    write_h5(dir.path(), "test", &clouds[..2], &[1, 2]);
    let before = walk(dir.path());

    let train =
        ModelNetSet::open(dir.path(), Split::Train, &HALF1, 0, PointSource::Surface, 1).unwrap();
    assert!(train.is_hdf5());
    // The airplanes (release label 0) first, in file order, then the bathtub; no toilet.
    assert_eq!(train.labels(), vec![0, 0, 1]);
    let classes: Vec<String> = (0..3).map(|i| train.get(i).unwrap().class).collect();
    assert_eq!(classes, ["airplane", "airplane", "bathtub"]);
    // Each shape is its own points in the unit box: the long axis tells them apart.
    let longest = |i: usize| {
        let c = train.get(i).unwrap().cloud;
        assert_eq!(c.len(), 64);
        let b = c.bounding_box().unwrap();
        assert!((b.max_extent() - 1.0).abs() < 1e-5);
        let e = b.extent();
        (0..3).max_by(|&a, &b| e[a].total_cmp(&e[b])).unwrap()
    };
    assert_eq!((longest(0), longest(1), longest(2)), (1, 0, 2));

    let unseen =
        ModelNetSet::open(dir.path(), Split::Test, &HALF2, 32, PointSource::Surface, 1).unwrap();
    assert_eq!(unseen.len(), 1);
    let s = unseen.get(0).unwrap();
    assert_eq!((s.class.as_str(), s.cloud.len()), ("toilet", 32));
    let all =
        ModelNetSet::open(dir.path(), Split::Flat, &HALF1, 0, PointSource::Surface, 1).unwrap();
    assert_eq!(all.len(), 4);
    assert_eq!(walk(dir.path()), before, "read in place, nothing written");

    // A label beyond shape_names.txt, or a file without `data`, is named.
    write_h5(dir.path(), "test", &clouds[..1], &[7]);
    let e = ModelNetSet::open(dir.path(), Split::Test, &HALF2, 0, PointSource::Surface, 1)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("label 7") && e.contains("ply_data_test0.h5"),
        "{e}"
    );
    let mut b = hdf5_pure::FileBuilder::new();
    b.create_dataset("points").with_f32_data(&[0.0; 3]);
    b.write(dir.path().join("ply_data_test0.h5")).unwrap();
    let e = ModelNetSet::open(dir.path(), Split::Test, &HALF2, 0, PointSource::Surface, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("`data`"), "{e}");
}
