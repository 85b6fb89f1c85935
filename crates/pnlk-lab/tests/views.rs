//! The two-view experiment: views in the overlap range, and the overlap stage aligning them.

use pnlk_geom::{rng, shapes};
use pnlk_lab::eval::angle::Group;
use pnlk_lab::eval::methods::{Kind, Method};
use pnlk_lab::eval::summarise;
use pnlk_lab::eval::views::{ViewsConfig, run, two_views};

fn assembly() -> pnlk_geom::PointCloud {
    let mut c = shapes::asymmetric_assembly()
        .sample_surface(10_000, &mut rng(1))
        .unwrap()
        .without_normals();
    c.normalize_unit_box().unwrap();
    c
}

#[test]
fn views_overlap_in_the_range_asked_and_gicp_aligns_them() {
    let dense = assembly();
    let cfg = ViewsConfig {
        errors_deg: vec![20.0],
        trials: 3,
        points: 600,
        ..ViewsConfig::default()
    };
    let (a, b, overlap) = two_views(&dense, &cfg, 7).unwrap();
    assert!((0.4..=0.9).contains(&overlap), "{overlap}");
    assert!(a.len() <= 600 && b.len() <= 600 && a.len() > 300 && b.len() > 300);
    let groups = [Group {
        name: "assembly".into(),
        clouds: vec![dense],
    }];
    let methods = [Method {
        name: "GICP".into(),
        kind: Kind::Gicp,
    }];
    let (trials, overlaps) = run(&groups, &methods, &cfg, |_, _| {}).unwrap();
    assert_eq!((trials.len(), overlaps.len()), (3, 3));
    let cells = summarise(&trials, (5.0, 0.01));
    // Turned 20° about its centroid, each second view comes back within 5° and 0.01.
    assert_eq!(cells.len(), 1);
    assert!(cells[0].success_rate >= 2.0 / 3.0, "{:?}", cells[0]);
    // Views that cannot overlap that much: a clear error.
    let impossible = ViewsConfig {
        overlap: (0.999, 1.0),
        ..cfg
    };
    let err = two_views(&groups[0].clouds[0], &impossible, 7).unwrap_err();
    assert!(err.to_string().contains("overlapped"), "{err}");
}
