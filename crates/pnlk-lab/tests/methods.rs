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

#[test]
fn object_add_s_forgives_a_half_view_turned_about_the_objects_axis_only() {
    use pnlk_geom::Se3;
    use pnlk_geom::metrics::ADD_S_SUCCESS;
    use pnlk_lab::eval::{object_add_s, relative_add_s};
    let axis_turn = Se3::new(
        nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), 2.5).into(),
        nalgebra::Vector3::zeros(),
    );
    // A cylinder about z is its own image under the turn; an assembly of parts is not.
    for (mesh, symmetric) in [
        (shapes::cylinder(0.3, 1.0, 64), true),
        (shapes::asymmetric_assembly(), false),
    ] {
        let dense = mesh
            .sample_surface(10_000, &mut rng(3))
            .unwrap()
            .without_normals();
        let model = dense.resample(1000, &mut rng(4)).unwrap();
        // The half facing +x, in the model's frame; truth: the identity.
        let half = pnlk_geom::PointCloud::new(
            model
                .points()
                .iter()
                .copied()
                .filter(|p| p[0] > 0.0)
                .collect(),
        );
        let truth = Se3::identity();
        let object = object_add_s(&model, &dense, &axis_turn, &truth).unwrap();
        let on_view = relative_add_s((&half, None), &model, &axis_turn, &truth).unwrap();
        assert!(on_view > 0.1, "the view's own points moved off: {on_view}");
        if symmetric {
            assert!(object < ADD_S_SUCCESS / 2.0, "cylinder: {object}");
        } else {
            assert!(object > 3.0 * ADD_S_SUCCESS, "assembly: {object}");
        }
        assert!(object_add_s(&model, &dense, &truth, &truth).unwrap() < ADD_S_SUCCESS / 2.0);
    }
}
