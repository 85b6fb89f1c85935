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
    let set = pnlk_lab::demo::unseen_set(1, 3).unwrap();
    let mut ok = 0;
    let mut n = 0;
    for (i, cloud) in set.clouds.iter().enumerate() {
        for seed in 0..2u64 {
            let spec = pnlk_data::pairs::PairSpec {
                angle_deg: 20.0,
                resample: Some(1000),
                seed: seed + 10 * i as u64,
                ..Default::default()
            };
            let pair = pnlk_data::pairs::make_pair(cloud, &spec).unwrap();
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

/// A source moved by `angle` and a template, each an independent sample of 1000 points.
fn resampled_pair(
    cloud: &pnlk_geom::PointCloud,
    angle: f64,
    seed: u64,
    template_seed: u64,
) -> (pnlk_data::pairs::Pair, pnlk_geom::PointCloud) {
    let spec = pnlk_data::pairs::PairSpec {
        angle_deg: angle,
        resample: Some(1000),
        seed,
        ..Default::default()
    };
    let pair = pnlk_data::pairs::make_pair(cloud, &spec).unwrap();
    let template = cloud
        .resample(1000, &mut pnlk_geom::rng(template_seed))
        .unwrap();
    (pair, template)
}

/// Pairs of unseen shapes from `angle`: (rotation errors with searched steps, with plain
/// steps), 10 updates each.
fn errors_by_step_rule(angle: f64) -> Vec<(f64, f64)> {
    use pnlk::lk::{LkConfig, StepRule, register_points};
    let net = FusedPointNet::new(&pnlk::builtin::model().unwrap().weights).unwrap();
    let set = pnlk_lab::demo::unseen_set(4, 5).unwrap();
    let mut out = Vec::new();
    for (i, cloud) in set.clouds.iter().enumerate() {
        let (pair, template) = resampled_pair(cloud, angle, 7 + i as u64, 50 + i as u64);
        let run = |steps| {
            let cfg = LkConfig {
                max_iterations: 10,
                steps,
                record_trajectory: true,
                ..LkConfig::default()
            };
            let r = register_points(&net, pair.source.points(), template.points(), &cfg).unwrap();
            assert_eq!(r.trajectory.len(), r.iterations + 1);
            assert!(r.residual.is_finite());
            PoseError::between(&r.transform, &pair.truth).rotation_deg
        };
        out.push((run(StepRule::Search), run(StepRule::Plain)));
    }
    out
}

#[test]
fn searched_steps_reach_large_angles_that_plain_steps_do_not() {
    // From 80° the model's Gauss–Newton step falls short: plain steps leave most pairs
    // short of 5° after 10 updates, the searched steps (1, 2 or 4 times it) reach more.
    let e = errors_by_step_rule(80.0);
    let within = |f: fn(&(f64, f64)) -> f64| e.iter().filter(|x| f(x) < 5.0).count();
    let (search, plain) = (within(|x| x.0), within(|x| x.1));
    println!(
        "from 80°, within 5° after 10 updates: searched {search}, plain {plain} of {}",
        e.len()
    );
    assert!(
        search >= plain + e.len() / 10,
        "within 5°: searched {search}, plain {plain} of {}",
        e.len()
    );
    // Near the answer the search changes little: both reach the same accuracy from 10°.
    let e = errors_by_step_rule(10.0);
    let mean = |f: fn(&(f64, f64)) -> f64| e.iter().map(f).sum::<f64>() / e.len() as f64;
    assert!(mean(|x| x.0) < 1.5 * mean(|x| x.1) + 0.5, "{e:?}");
}

#[test]
fn noise_and_robust_weights_give_a_left_inverse_and_more_successes() {
    use pnlk::lk::{FeatureWeights, LkConfig, prepare_template, register_batch};
    let net = FusedPointNet::new(&pnlk::builtin::model().unwrap().weights).unwrap();
    let set = pnlk_lab::demo::unseen_set(4, 1).unwrap();
    let (mut equal, mut noise, mut robust) = (0, 0, 0);
    let mut errors: [Vec<f64>; 2] = Default::default();
    let mut n = 0;
    for (i, cloud) in set.clouds.iter().enumerate() {
        for (a, angle) in [0.0, 20.0].into_iter().enumerate() {
            for trial in 0..2u64 {
                let seed = 1000 * a as u64 + 10 * i as u64 + trial;
                let (pair, template) = resampled_pair(cloud, angle, 30 + seed, 60 + seed);
                for (weights, out) in [
                    (FeatureWeights::Equal, &mut equal),
                    (FeatureWeights::SamplingNoise, &mut noise),
                    (FeatureWeights::Robust, &mut robust),
                ] {
                    let cfg = LkConfig {
                        max_iterations: 10,
                        weights,
                        ..LkConfig::default()
                    };
                    let t = prepare_template(&net, template.points(), &cfg).unwrap();
                    assert!(t.channel_weights.iter().all(|w| *w > 0.0 && w.is_finite()));
                    assert_eq!(t.pinv_weighted.is_some(), weights != FeatureWeights::Equal);
                    // P = (JᵀWJ)⁻¹JᵀW is a left inverse of J whatever W is.
                    let (j, k) = (&t.jacobian, t.features.len());
                    for p in [t.pinv.as_ref(), t.pinv_weighted.as_ref()]
                        .into_iter()
                        .flatten()
                    {
                        for r in 0..6 {
                            for c in 0..6 {
                                let v: f64 = (0..k).map(|x| p[r * k + x] * j[x * 6 + c]).sum();
                                let want = if r == c { 1.0 } else { 0.0 };
                                assert!((v - want).abs() < 1e-6, "(PJ)[{r}][{c}] = {v}");
                            }
                        }
                    }
                    // The template prepared above, not a second time.
                    let r = register_batch(&net, &[(&t, pair.source.points())], &cfg)
                        .unwrap()
                        .remove(0);
                    let e = PoseError::between(&r.transform, &pair.truth);
                    *out += e.within(5.0, 0.01) as usize;
                    if weights != FeatureWeights::Equal {
                        errors[(weights == FeatureWeights::Robust) as usize].push(e.translation);
                    }
                }
                n += 1;
            }
        }
    }
    let [noise_t, robust_t] = errors.map(|mut e| {
        e.sort_by(f64::total_cmp);
        e[e.len() / 2]
    });
    println!(
        "within 5° and 0.01 from 0° and 20°, of {n} pairs: equal weights {equal}, noise weights \
         {noise}, robust {robust}; median translation error noise {noise_t:.4}, robust {robust_t:.4}"
    );
    assert!(
        noise >= equal + n / 20,
        "noise weights {noise}, equal {equal} of {n}"
    );
    // Cauchy's reweighting on top: at least as many solved, and more precise.
    assert!(robust >= noise, "robust {robust}, noise {noise} of {n}");
    assert!(
        robust_t < noise_t,
        "median translation error robust {robust_t}, noise {noise_t}"
    );
}

#[test]
fn a_template_too_small_to_halve_weighs_every_channel_alike() {
    use pnlk::lk::{LkConfig, prepare_template};
    let net = FusedPointNet::new(&pnlk::builtin::model().unwrap().weights).unwrap();
    let pts: Vec<[f32; 3]> = (0..10)
        .map(|i| [i as f32 * 0.1, (i * i) as f32 * 0.01, (i % 3) as f32 * 0.2])
        .collect();
    let t = prepare_template(&net, &pts, &LkConfig::default()).unwrap();
    assert!(t.channel_weights.iter().all(|w| *w == 1.0));
}

#[test]
fn refining_updates_do_not_creep_about_a_symmetry_axis() {
    use pnlk::lk::{LkConfig, LkStatus, register_points};
    use pnlk_data::Dataset;
    use pnlk_data::procedural::{Family, ProceduralSet};
    let net = FusedPointNet::new(&pnlk::builtin::model().unwrap().weights).unwrap();
    let set = ProceduralSet {
        families: vec![Family::Bottle],
        per_family: 10,
        points: 10_000,
        seed: 4,
    };
    let cfg = LkConfig {
        max_iterations: 10,
        ..LkConfig::default()
    };
    let reference = LkConfig {
        max_iterations: 10,
        ..LkConfig::reference()
    };
    let (mut ours, mut theirs, mut settled, mut n) = (0, 0, 0, 0);
    for i in 0..set.len() {
        let cloud = set.get(i).unwrap().cloud;
        for t in 0..2u64 {
            let (pair, template) =
                resampled_pair(&cloud, 0.0, 40 + 2 * i as u64 + t, 80 + 2 * i as u64 + t);
            let ok = |cfg: &LkConfig| {
                let r =
                    register_points(&net, pair.source.points(), template.points(), cfg).unwrap();
                (
                    PoseError::between(&r.transform, &pair.truth).rotation_deg < 5.0,
                    r.status,
                )
            };
            let (a, status) = ok(&cfg);
            ours += a as usize;
            settled += (status == LkStatus::Settled) as usize;
            theirs += ok(&reference).0 as usize;
            n += 1;
        }
    }
    println!(
        "bottles from 0°, within 5°: default loop {ours}, reference loop {theirs} of {n}; {settled} settled"
    );
    // Without the descent rule the searched, weighted loop creeps about the axis: 13 of 20.
    assert!(ours * 20 >= n * 17, "{ours} of {n} within 5°");
    assert!(ours + 1 >= theirs, "default {ours}, reference {theirs}");
    assert!(settled > 0);
}

#[test]
fn both_ways_find_more_basins_from_large_angles() {
    use pnlk::lk::{Directions, LkConfig};
    let net = FusedPointNet::new(&pnlk::builtin::model().unwrap().weights).unwrap();
    let set = pnlk_lab::demo::unseen_set(4, 1).unwrap();
    let (mut one, mut both, mut auto, mut n) = (0, 0, 0, 0);
    for (i, cloud) in set.clouds.iter().enumerate() {
        for angle in [70.0, 90.0] {
            let seed = 500 + 10 * i as u64 + angle as u64;
            let (pair, template) = resampled_pair(cloud, angle, seed, seed + 7);
            for (directions, out) in [
                (Directions::One, &mut one),
                (Directions::Both, &mut both),
                (Directions::Auto, &mut auto),
            ] {
                // The loop's directions alone: no orientation search, no overlap stage.
                let opts = RegisterOptions {
                    points: 0,
                    lk: LkConfig {
                        max_iterations: 10,
                        directions,
                        // The ways compared in the pair's own frame only.
                        frames: 1,
                        ..LkConfig::default()
                    },
                    search: pnlk::search::SearchConfig {
                        mode: pnlk::search::SearchMode::Off,
                        ..Default::default()
                    },
                    overlap: pnlk::overlap::OverlapMode::Off,
                    ..RegisterOptions::default()
                };
                let r = register(&net, &pair.source, &template, &opts).unwrap();
                *out += PoseError::between(&r.transform, &pair.truth).within(5.0, 0.01) as usize;
            }
            n += 1;
        }
    }
    println!(
        "from 70° and 90°, within 5° and 0.01: one way {one}, both ways {both}, auto {auto} of {n}"
    );
    assert!(
        both >= one + n / 20,
        "both ways {both}, one way {one} of {n}"
    );
    // Auto gives the pairs the first way misses the same second chance.
    assert!(auto >= one + n / 20, "auto {auto}, one way {one} of {n}");
}
