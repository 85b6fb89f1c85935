//! The default loop's departures from the references' one way: `Directions::Auto` (the second
//! way from the first's result where that is solved, from the start where it is in doubt),
//! `JacobianKind::Auto` (analytic on max pooling, finite differences otherwise) and the
//! turned frames (`LkConfig::frames`).

use pnlk::geom::metrics::PoseError;
use pnlk::geom::{PointCloud, Se3, Twist, rng, shapes};
use pnlk::lk::{DEFAULT_FRAMES, Directions, JacobianKind, LkConfig, prepare_template};
use pnlk::model::{FeatureExtractor, FusedPointNet, PointNetConfig, PointNetWeights, Pooling};
use pnlk::overlap::OverlapMode;
use pnlk::register::{RegisterOptions, register};
use pnlk::search::{SearchConfig, SearchMode};
use rand::Rng;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The built-in network, counting the points it is asked to embed.
struct Counting {
    net: &'static FusedPointNet,
    points: AtomicUsize,
}

impl FeatureExtractor for Counting {
    fn dim(&self) -> usize {
        self.net.dim()
    }
    fn pooling(&self) -> Pooling {
        self.net.pooling()
    }
    fn features(&self, clouds: &[&[[f32; 3]]]) -> Vec<f32> {
        let n: usize = clouds.iter().map(|c| c.len()).sum();
        self.points.fetch_add(n, Ordering::Relaxed);
        self.net.features(clouds)
    }
    fn analytic_jacobian(&self, points: &[[f32; 3]]) -> Option<(Vec<f32>, Vec<f64>)> {
        self.points.fetch_add(points.len(), Ordering::Relaxed);
        self.net.analytic_jacobian(points)
    }
}

fn counting() -> Counting {
    Counting {
        net: pnlk::builtin::network().unwrap(),
        points: AtomicUsize::new(0),
    }
}

/// `n` points of one dense sample of an asymmetric shape in the unit box (`seed`: which).
fn assembly(n: usize, seed: u64) -> PointCloud {
    sampled(&shapes::asymmetric_assembly(), n, seed)
}

/// `n` points of one dense sample of `mesh` in the unit box (`seed`: which).
fn sampled(mesh: &pnlk::geom::TriangleMesh, n: usize, seed: u64) -> PointCloud {
    let mut dense = mesh
        .sample_surface(10_000, &mut rng(0))
        .unwrap()
        .without_normals();
    dense.normalize_unit_box().unwrap();
    dense.resample(n, &mut rng(seed)).unwrap()
}

/// The plain loop alone, with these directions (in the pair's own frame only).
fn options(directions: Directions) -> RegisterOptions {
    RegisterOptions {
        lk: LkConfig {
            directions,
            frames: 1,
            ..LkConfig::default()
        },
        overlap: OverlapMode::Off,
        search: SearchConfig {
            mode: SearchMode::Off,
            ..SearchConfig::default()
        },
        ..RegisterOptions::default()
    }
}

#[test]
fn a_solved_pair_gets_its_second_way_from_the_first_and_costs_less() {
    // Independent samples, 30° and a shift apart: every way finds the pose.
    let truth = Se3::exp(&Twist::new(0.3, -0.3, 0.2, 0.05, 0.02, -0.03));
    let template = assembly(1000, 1);
    let source = assembly(1000, 2).transformed(&truth.inverse());
    let mut embedded = Vec::new();
    for directions in [Directions::Both, Directions::Auto] {
        let net = counting();
        let r = register(&net, &source, &template, &options(directions)).unwrap();
        let e = PoseError::between(&r.transform, &truth);
        assert!(
            e.within(2.0, 0.01),
            "{directions}: {:.2}°, {:.4}",
            e.rotation_deg,
            e.translation
        );
        assert!(r.fit.solved(), "{directions}: {:?}", r.fit);
        embedded.push(net.points.load(Ordering::Relaxed));
    }
    println!(
        "points embedded: both {}, auto {}",
        embedded[0], embedded[1]
    );
    // The second way from the first's answer settles in a few updates instead of redoing
    // the approach from 30°.
    assert!(
        embedded[1] * 4 < embedded[0] * 3,
        "points embedded: both {}, auto {}",
        embedded[0],
        embedded[1]
    );
}

#[test]
fn a_pair_in_doubt_gets_both_ways_from_the_start() {
    // The template is half the shape, the source all of it: at best half the source lands on
    // the template, so the first way is never solved and auto runs exactly what both runs.
    let whole = assembly(2000, 3);
    let template = PointCloud::new(
        whole
            .points()
            .iter()
            .copied()
            .filter(|p| p[0] < 0.0)
            .collect(),
    );
    let truth = Se3::exp(&Twist::new(0.1, 0.2, -0.1, 0.02, 0.0, 0.01));
    let source = assembly(1000, 4).transformed(&truth.inverse());
    let net = pnlk::builtin::network().unwrap();
    let both = register(net, &source, &template, &options(Directions::Both)).unwrap();
    let auto = register(net, &source, &template, &options(Directions::Auto)).unwrap();
    assert!(!auto.fit.solved(), "{:?}", auto.fit);
    assert_eq!(both.lk.transform.to_rows(), auto.lk.transform.to_rows());
    assert_eq!(both.lk.iterations, auto.lk.iterations);
}

#[test]
fn the_jacobian_is_analytic_on_max_pooling_and_finite_differences_otherwise() {
    let q = {
        let mut c = assembly(400, 5);
        c.centre().unwrap();
        c
    };
    let prepared = |net: &FusedPointNet, jacobian| {
        let cfg = LkConfig {
            jacobian,
            ..LkConfig::default()
        };
        prepare_template(net, q.points(), &cfg)
    };
    for pooling in [Pooling::Max, Pooling::Avg] {
        let w = PointNetWeights::random(
            PointNetConfig {
                widths: vec![3, 16, 32, 64],
                pooling,
                bn_eps: 1e-5,
            },
            7,
        );
        let net = FusedPointNet::new(&w).unwrap();
        let auto = prepared(&net, JacobianKind::Auto).unwrap();
        let expected = match pooling {
            Pooling::Max => prepared(&net, JacobianKind::Analytic).unwrap(),
            Pooling::Avg => {
                // No analytic Jacobian for average pooling: asked for by name, an error.
                assert!(prepared(&net, JacobianKind::Analytic).is_err());
                prepared(&net, JacobianKind::FiniteDifference).unwrap()
            }
        };
        assert_eq!(auto.jacobian, expected.jacobian, "{pooling:?}");
        assert_eq!(auto.features, expected.features, "{pooling:?}");
    }
}

#[test]
fn a_pair_beyond_the_basin_is_searched_instead_of_getting_the_second_way_from_the_start() {
    // 160° about an oblique axis: the first way misses, and so does the second from the start.
    let template = assembly(1000, 1);
    let axis = nalgebra::Vector3::new(0.3, -0.8, 0.5).normalize() * 160f64.to_radians();
    let truth = Se3::exp(&Twist::new(axis.x, axis.y, axis.z, 0.05, 0.0, -0.05));
    let source = assembly(1000, 2).transformed(&truth.inverse());
    let with = |mode| RegisterOptions {
        overlap: OverlapMode::Off,
        search: SearchConfig {
            mode,
            ..SearchConfig::default()
        },
        ..RegisterOptions::default()
    };
    let net = counting();
    let off = register(&net, &source, &template, &with(SearchMode::Off)).unwrap();
    let off_points = net.points.load(Ordering::Relaxed);
    let e = PoseError::between(&off.transform, &truth);
    assert!(e.rotation_deg > 30.0, "the plain loop found it: {e:?}");

    let net = counting();
    let auto = register(&net, &source, &template, &with(SearchMode::Auto)).unwrap();
    let auto_points = net.points.load(Ordering::Relaxed);
    assert!(auto.search.is_some_and(|s| s.won));
    let e = PoseError::between(&auto.transform, &truth);
    assert!(e.within(5.0, 0.02), "{e:?}");
    // The screening's forwards: every hypothesis at the start and after each update, then the
    // kept ones' continued updates, and the screening template. Had the second way from the
    // start run first, the search would cost that much on top of everything `off` embedded.
    let c = SearchConfig::default();
    let screening = c.points * (c.hypotheses() * (c.updates + 1) + c.keep * (c.continued + 1) + 1);
    println!("points embedded: off {off_points}, auto {auto_points}, screening {screening}");
    assert!(
        auto_points < off_points + screening,
        "off {off_points}, auto {auto_points}, screening {screening}"
    );
}

#[test]
fn turned_frames_average_out_the_sampling_noise() {
    // Independent 1000-point samples of a box (flat faces, as ModelNet's bathtubs and beds,
    // where the noise is largest) 20° and a shift apart: the loop's answer is off by the
    // features' sampling noise, which each turned frame sees differently.
    let cuboid = shapes::cuboid([1.0, 0.6, 0.35]);
    let template = sampled(&cuboid, 1000, 21);
    let net = pnlk::builtin::network().unwrap();
    let mut errors = [Vec::new(), Vec::new()];
    for k in 0..8u64 {
        let mut r = rng(100 + k);
        let axis = nalgebra::Vector3::new(
            r.random::<f64>() - 0.5,
            r.random::<f64>() - 0.5,
            r.random::<f64>() - 0.5,
        )
        .normalize();
        let truth = Se3::from_rotation_vector_translation(
            &(axis * 20f64.to_radians()),
            &nalgebra::Vector3::new(0.05, -0.02, 0.03),
        );
        let source = sampled(&cuboid, 1000, 200 + k).transformed(&truth.inverse());
        for (i, frames) in [1, DEFAULT_FRAMES].into_iter().enumerate() {
            let opts = RegisterOptions {
                lk: LkConfig {
                    frames,
                    ..LkConfig::default()
                },
                ..options(Directions::Auto)
            };
            let reg = register(net, &source, &template, &opts).unwrap();
            let e = PoseError::between(&reg.transform, &truth);
            assert!(e.within(3.0, 0.02), "{frames} frames: {e:?}");
            errors[i].push(e.rotation_deg);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (own, turned) = (mean(&errors[0]), mean(&errors[1]));
    println!("mean rotation error: own frame {own:.3}°, {DEFAULT_FRAMES} frames {turned:.3}°");
    assert!(
        turned < 0.85 * own,
        "own frame {own:.3}°, {DEFAULT_FRAMES} frames {turned:.3}°"
    );
}

#[test]
fn turned_frames_keep_an_exact_answer_and_refuse_a_count_out_of_range() {
    // The source an exact moved copy: every frame's answer is the truth, and so is their mean.
    let template = assembly(1000, 31);
    let truth = Se3::exp(&Twist::new(0.2, 0.1, -0.25, 0.03, 0.01, 0.02));
    let source = template.transformed(&truth.inverse());
    let net = pnlk::builtin::network().unwrap();
    let r = register(net, &source, &template, &RegisterOptions::default()).unwrap();
    let e = PoseError::between(&r.transform, &truth);
    assert!(e.within(0.1, 0.001), "{e:?}");
    for frames in [0, 7] {
        let opts = RegisterOptions {
            lk: LkConfig {
                frames,
                ..LkConfig::default()
            },
            ..RegisterOptions::default()
        };
        let err = register(net, &source, &template, &opts).unwrap_err();
        assert!(err.to_string().contains("takes 1 to 6"), "{err}");
    }
}
