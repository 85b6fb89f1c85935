//! The methods compared by the experiments: a PointNetLK stage shared by PointNetLK alone and
//! PointNetLK + ICP gives the estimates of separate runs.

use pnlk::icp::{IcpConfig, IcpMethod, icp};
use pnlk::lk::LkConfig;
use pnlk::model::{FeatureExtractor, FusedPointNet, PointNetConfig, PointNetWeights};
use pnlk::register::{RegisterOptions, register};
use pnlk_data::pairs::{PairSpec, make_pair};
use pnlk_geom::{rng, shapes};
use pnlk_lab::eval::methods::{Budget, Kind, Method};

#[test]
fn a_shared_lk_stage_gives_the_estimates_of_separate_runs() {
    let net = FusedPointNet::new(&PointNetWeights::random(
        PointNetConfig {
            widths: vec![3, 32, 64, 128],
            ..PointNetConfig::default()
        },
        4,
    ))
    .unwrap();
    let mut cloud = shapes::asymmetric_assembly()
        .sample_surface(600, &mut rng(1))
        .unwrap()
        .without_normals();
    cloud.normalize_unit_box().unwrap();
    let pair = make_pair(
        &cloud,
        &PairSpec {
            angle_deg: 30.0,
            resample: Some(400),
            ..PairSpec::default()
        },
    )
    .unwrap();
    let template = cloud.resample(400, &mut rng(2)).unwrap();
    let lk = LkConfig::default();
    let f: &dyn FeatureExtractor = &net;
    let methods = [
        Method {
            name: "LK+ICP".into(),
            kind: Kind::LkIcp(f, lk, IcpMethod::PointToPoint),
        },
        Method {
            name: "LK".into(),
            kind: Kind::Lk(f, lk),
        },
    ];
    let budget = Budget::default();
    let shared = Method::run_all(&methods, &pair.source, &template, &budget).unwrap();
    let options = RegisterOptions {
        points: 0,
        lk: LkConfig {
            max_iterations: budget.lk_iterations,
            ..lk
        },
        // What `Kind::Lk` runs: PointNetLK alone.
        overlap: pnlk::overlap::OverlapMode::Off,
        ..RegisterOptions::default()
    };
    let alone = register(&net, &pair.source, &template, &options)
        .unwrap()
        .transform;
    let refined = icp(
        &pair.source,
        &template,
        &alone,
        &IcpConfig {
            method: IcpMethod::PointToPoint,
            max_iterations: budget.icp_iterations,
            ..IcpConfig::default()
        },
    )
    .unwrap()
    .transform;
    assert_eq!(shared[1].transform.to_rows(), alone.to_rows());
    assert_eq!(shared[0].transform.to_rows(), refined.to_rows());
    assert!(shared[0].seconds >= shared[1].seconds);
}
