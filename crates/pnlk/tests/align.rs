//! `pnlk::align`, the one-call registration with the built-in model: it finds a known pose in
//! the clouds' own units and names bad input instead of returning NaN.

use pnlk::geom::{GeomError, PointCloud, Se3, Spread, Twist, rng, shapes};

fn chair_like(n: usize, seed: u64) -> PointCloud {
    let mesh = shapes::cuboid([0.5, 0.5, 0.08])
        .merge(&shapes::cuboid([0.5, 0.08, 0.6]).translated([0.0, 0.21, 0.3]))
        .merge(&shapes::cylinder(0.03, 0.45, 8).translated([0.2, -0.2, -0.25]))
        .merge(&shapes::cylinder(0.03, 0.45, 8).translated([-0.2, -0.2, -0.25]));
    mesh.sample_surface(n, &mut rng(seed))
        .unwrap()
        .without_normals()
}

#[test]
fn align_recovers_a_known_pose_in_the_clouds_units() {
    // A template 40 units across, and an independent sample of it moved by 20° and 3 units.
    let scale = 40.0f32;
    let scaled =
        |c: PointCloud| PointCloud::new(c.points().iter().map(|p| p.map(|v| v * scale)).collect());
    let template = scaled(chair_like(3000, 1));
    let truth = Se3::exp(&Twist::new(0.2, -0.25, 0.1, 2.0, -1.0, 3.0));
    let source = scaled(chair_like(3000, 2)).transformed(&truth.inverse());
    let r = pnlk::align(&source, &template).unwrap();
    let e = pnlk::geom::metrics::PoseError::between(&r.transform, &truth);
    assert!(e.rotation_deg < 3.0, "rotation error {}°", e.rotation_deg);
    assert!(
        e.translation < 0.02 * scale as f64,
        "translation error {}",
        e.translation
    );
}

#[test]
fn align_names_an_empty_or_flat_cloud() {
    let template = chair_like(500, 3);
    let empty = PointCloud::new(Vec::new());
    assert!(pnlk::align(&empty, &template).is_err());
    assert!(pnlk::align(&template, &empty).is_err());
    let one_point = PointCloud::new(vec![[0.5, 0.5, 0.5]; 100]);
    let err = pnlk::align(&template, &one_point).unwrap_err();
    assert!(
        matches!(err, pnlk::Error::Geom(GeomError::ZeroExtent)),
        "{err}"
    );
    // A source of one repeated point or on a line: named, not registered.
    let line = PointCloud::new((0..100).map(|i| [i as f32 * 0.01, 0.5, 0.2]).collect());
    for (source, spread) in [(&one_point, Spread::Coincident), (&line, Spread::Collinear)] {
        let err = pnlk::align(source, &template).unwrap_err();
        assert!(
            matches!(
                err,
                pnlk::Error::Geom(GeomError::Degenerate { what: "source", spread: s }) if s == spread
            ),
            "{err}"
        );
    }
}

#[test]
fn register_many_gives_each_pair_what_register_gives_it_alone() {
    // Three pairs of different sizes, subsampled (more points than `points`) and not: the
    // batch computes their features together, and each result must be the single call's.
    let net = pnlk::builtin::network().unwrap();
    let opts = pnlk::register::RegisterOptions {
        points: 700,
        seed: 5,
        ..Default::default()
    };
    let clouds: Vec<(PointCloud, PointCloud)> = [(1500, 11u64), (600, 12), (900, 13)]
        .into_iter()
        .enumerate()
        .map(|(i, (n, seed))| {
            let g = Se3::exp(&Twist::new(0.3, 0.1 * i as f64, -0.2, 0.05, 0.0, -0.04));
            (
                chair_like(n, seed).transformed(&g),
                chair_like(n + 100, seed + 50),
            )
        })
        .collect();
    let pairs: Vec<(&PointCloud, &PointCloud)> = clouds.iter().map(|(s, t)| (s, t)).collect();
    let batch = pnlk::register::register_many(net, &pairs, &opts).unwrap();
    for (i, ((s, t), b)) in pairs.iter().zip(&batch).enumerate() {
        let one = pnlk::register::register(net, s, t, &opts).unwrap();
        let (a, b) = (one.transform.to_rows(), b.transform.to_rows());
        for r in 0..4 {
            for c in 0..4 {
                assert!(
                    (a[r][c] - b[r][c]).abs() < 1e-9,
                    "pair {i}: alone {a:?}, in the batch {b:?}"
                );
            }
        }
        assert_eq!(one.lk.iterations, batch[i].lk.iterations, "pair {i}");
    }
}
