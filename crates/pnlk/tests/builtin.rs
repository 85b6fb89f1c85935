//! The built-in model: it parses, has the paper's architecture, and registers a pair of an
//! unseen procedural family.

use pnlk::model::{FusedPointNet, PointNetConfig};
use pnlk::register::{RegisterOptions, register};
use pnlk_geom::metrics::PoseError;

#[test]
fn the_built_in_model_loads_with_the_papers_architecture() {
    let m = pnlk::builtin::model().unwrap();
    assert_eq!(m.weights.config.widths, PointNetConfig::default().widths);
    m.weights.validate().unwrap();
    assert!(pnlk::builtin::MODEL_BYTES.len() < 700_000);
}

#[test]
fn the_built_in_model_registers_unseen_shapes() {
    let net = FusedPointNet::new(&pnlk::builtin::model().unwrap().weights).unwrap();
    let set = pnlk::demo::unseen_set(1, 3).unwrap();
    let mut ok = 0;
    let mut n = 0;
    for (i, cloud) in set.clouds.iter().enumerate() {
        for seed in 0..2u64 {
            let spec = pnlk::pairs::PairSpec {
                angle_deg: 20.0,
                resample: Some(1000),
                seed: seed + 10 * i as u64,
                ..Default::default()
            };
            let pair = pnlk::pairs::make_pair(cloud, &spec).unwrap();
            let template = cloud
                .resample(1000, &mut pnlk_geom::rng(99 + seed))
                .unwrap();
            let r = register(&net, &pair.source, &template, &RegisterOptions::default()).unwrap();
            let e = PoseError::between(&r.transform, &pair.truth);
            n += 1;
            if e.rotation_deg < 5.0 {
                ok += 1;
            }
        }
    }
    // Rotationally symmetric shapes (mugs, bottles) leave one angle unobservable.
    assert!(ok * 10 >= n * 6, "{ok}/{n} within 5°");
}
