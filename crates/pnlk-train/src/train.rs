//! `pnlk train lk`: training the PointNetLK loop end to end on the procedural shapes or
//! ModelNet40, with validation, atomic best/last checkpoints every epoch, and resumption with
//! the optimizer state.

use crate::engine::{BurnEngine, Engine, FusedEngine, Pair};
use crate::epoch::{Batching, Pass, pass};
use crate::progress::Event;
use crate::run::{RunFiles, TrainError, atomic, write_log};
use crate::settings::{EngineKind, PointNetMode, TrainLkSettings};
use burn::prelude::*;
use pnlk::lk::{LkConfig, prepare_template, register_batch};
use pnlk::model::{FusedPointNet, PointNetWeights, Precision};
use pnlk_data::modelnet::{HALF1, ModelNetSet, PointSource, Split};
use pnlk_data::procedural::{Family, ProceduralSet};
use pnlk_data::{Dataset, Sample, Spread};
use pnlk_geom::metrics::PoseError;
use pnlk_geom::metrics::{PAPER_THRESHOLDS, Summary};
use pnlk_geom::partial::{random_sensor, seen_from};
use pnlk_geom::perturb::{TestPerturbation, training_twist};
use pnlk_geom::{Se3, rng};
use rand::Rng;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// One epoch's figures, as logged.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EpochLog {
    /// The epoch (1-based).
    pub epoch: usize,
    /// Mean training loss, feature term and pose term.
    pub loss: f64,
    pub loss_features: f64,
    pub loss_pose: f64,
    /// Batches skipped for a non-finite loss.
    pub skipped: usize,
    /// Validation: success rate at 5°/0.01 and median errors.
    pub val_success: f64,
    pub val_rotation_deg: f64,
    pub val_translation: f64,
    /// Seconds of the epoch and seconds per training step.
    pub seconds: f64,
    pub step_seconds: f64,
    /// Validation trials whose registration failed (a singular Jacobian), counted as failures.
    #[serde(default)]
    pub val_failed: usize,
}

/// What is kept between epochs.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, Default)]
struct RunState {
    epochs_done: usize,
    best_val_success: f64,
    best_val_rotation_deg: f64,
    log: Vec<EpochLog>,
}

/// A training pair from a sample of 2·points: template and source are its two halves
/// (independent samples of the surface), or the source is an exact copy.
fn pair(sample: &Sample, points: usize, exact: bool, twist_seed: u64, s: &TrainLkSettings) -> Pair {
    let pts = sample.cloud.points();
    let template = pts[..points].to_vec();
    let other = if exact {
        &pts[..points]
    } else {
        &pts[points..2 * points]
    };
    let mut r = rng(twist_seed);
    let igt = if s.max_angle_deg > 0.0 {
        let angle = r.random::<f64>() * s.max_angle_deg.min(180.0);
        TestPerturbation::sample(angle, 0.3, &mut r)
            .map(|p| p.transform())
            .unwrap_or_else(|_| Se3::identity())
    } else {
        Se3::exp(&training_twist(s.max_perturbation, &mut r))
    };
    let moved = |c: &[[f32; 3]]| -> Vec<[f32; 3]> { c.iter().map(|p| igt.apply_f32(*p)).collect() };
    if !s.partial {
        return (template, moved(other), igt);
    }
    // One sensor for both: the template's view, and the moved source's from the same place
    // (or, with `partial_same_view`, the source's view before it moved).
    let Ok(centre) = pnlk_geom::centroid(&template) else {
        return (template, moved(other), igt);
    };
    let sensor = random_sensor(centre, &mut r);
    let cut = |c: &[[f32; 3]]| seen_from(c, sensor).unwrap_or_else(|_| c.to_vec());
    let source = if s.partial_same_view {
        moved(&cut(other))
    } else {
        cut(&moved(other))
    };
    (cut(&template), source, igt)
}

/// Validation: the inference loop `lk` (fused CPU path, 10 updates) on fresh seen shapes, with
/// the test perturbations at ten angles from 0° to `max_angle`, on partial views (seeded
/// sensors) when `partial.0`, both of the same side when `partial.1`. A trial whose registration
/// fails (a model that collapses a shape to a singular Jacobian) counts as a failure at 180°;
/// their number is returned beside the summary.
fn validate(
    weights: &PointNetWeights,
    val: &dyn Dataset,
    points: usize,
    max_angle: f64,
    (lk, partial): (LkConfig, (bool, bool)),
) -> Result<(Summary, usize), TrainError> {
    // f32, so that a run validates the same on every CPU (and as before bf16 existed).
    let net = FusedPointNet::new(weights)?.with_precision(Precision::F32);
    let lk = LkConfig {
        max_iterations: 10,
        ..lk
    };
    let mut errors = Vec::new();
    let mut failed = 0;
    for i in 0..val.len() {
        let s = val.get(i)?;
        let pts = s.cloud.points();
        let template = &pts[..points];
        let angle = max_angle.clamp(0.0, 180.0) * (i % 10) as f64 / 9.0;
        let p = TestPerturbation::sample(angle, 0.3, &mut rng(9000 + i as u64))?;
        let igt = p.transform();
        let source: Vec<[f32; 3]> = pts[points..2 * points]
            .iter()
            .map(|q| igt.apply_f32(*q))
            .collect();
        let (template, source) = if partial.0 {
            let centre = pnlk_geom::centroid(template)?;
            let sensor = random_sensor(centre, &mut rng(7000 + i as u64));
            let source = if partial.1 {
                // The source's view before it moved, then moved.
                let seen = seen_from(&pts[points..2 * points], sensor)?;
                seen.iter().map(|q| igt.apply_f32(*q)).collect()
            } else {
                seen_from(&source, sensor)?
            };
            (seen_from(template, sensor)?, source)
        } else {
            (template.to_vec(), source)
        };
        let r = prepare_template(&net, &template, &lk)
            .and_then(|t| register_batch(&net, &[(&t, &source)], &lk));
        match r {
            Ok(r) => errors.push(PoseError::between(&r[0].transform, &igt.inverse())),
            Err(_) => {
                failed += 1;
                errors.push(PoseError {
                    rotation_deg: 180.0,
                    translation: f64::INFINITY,
                })
            }
        }
    }
    Ok((Summary::of(&errors, PAPER_THRESHOLDS), failed))
}

/// A set of shapes to train or validate on.
type Shapes = Box<dyn Dataset + Send>;

/// The training and validation shapes the settings name, each sample `2·points` points (two
/// independent halves): the procedural seen families (validation on fresh instances), or
/// ModelNet40's first half of the categories (validation on a spread of their test split).
fn shapes(settings: &TrainLkSettings) -> Result<(Shapes, Shapes), TrainError> {
    let (train_points, val_points) = (2 * settings.points, 2 * settings.val_points.max(8));
    let val_count = settings.val_shapes_per_family;
    Ok(match &settings.modelnet40 {
        None => (
            Box::new(ProceduralSet::seen(
                settings.shapes_per_family,
                train_points,
                settings.seed,
            )),
            Box::new(ProceduralSet::seen(
                val_count,
                val_points,
                settings.seed ^ 0x005E_ED0F_7A11,
            )),
        ),
        Some(dir) => {
            let open = |split, points| {
                ModelNetSet::open(
                    Path::new(dir),
                    split,
                    &HALF1,
                    points,
                    PointSource::Surface,
                    settings.seed,
                )
            };
            let train = open(Split::Train, train_points)?;
            let val = open(Split::Test, val_points)?;
            let n = val_count * Family::SEEN.len();
            (Box::new(train), Box::new(Spread { set: val, n }))
        }
    })
}

/// The starting model: `settings.init` when given, else the seeded random initialisation.
fn initial_weights(settings: &TrainLkSettings) -> Result<(PointNetWeights, bool), TrainError> {
    match &settings.init {
        Some(path) => {
            let path = Path::new(path);
            let m = pnlk::checkpoint::load_model(path, &settings.model.to_pnlk())
                .map_err(TrainError::io(path))?;
            if m.weights.config.widths != settings.model.widths {
                return Err(TrainError::Settings(format!(
                    "{}: layer widths {:?}, the settings ask for {:?}",
                    path.display(),
                    m.weights.config.widths,
                    settings.model.widths
                )));
            }
            let mut w = m.weights;
            w.config.pooling = settings.model.pooling;
            Ok((w, false))
        }
        None => Ok((
            PointNetWeights::random(settings.model.to_pnlk(), settings.seed),
            true,
        )),
    }
}

/// Runs (or resumes) training into `dir`; `progress` gets an [`Event`] per step and epoch.
/// Returns the log.
pub fn train_lk(
    settings: &TrainLkSettings,
    dir: &Path,
    resume: bool,
    device: &Device,
    mut progress: impl FnMut(Event),
) -> Result<Vec<EpochLog>, TrainError> {
    if settings.batch_size == 0 || settings.points < 8 || settings.epochs == 0 {
        return Err(TrainError::Settings(
            "batch_size, epochs must be ≥ 1 and points ≥ 8".into(),
        ));
    }
    for (name, w) in [
        ("feature_weight", settings.feature_weight),
        ("truth_feature_weight", settings.truth_feature_weight),
        ("translation_weight", settings.translation_weight),
    ] {
        if !(w.is_finite() && w >= 0.0) {
            return Err(TrainError::Settings(format!(
                "{name} is {w}: a loss weight must be a finite number ≥ 0"
            )));
        }
    }
    std::fs::create_dir_all(dir).map_err(TrainError::io(dir))?;
    let files = RunFiles::new(dir);
    let mut state = RunState::default();
    let (train_set, val_set) = shapes(settings)?;
    let train_set = Arc::new(train_set);
    if settings.partial && settings.engine != EngineKind::Fused {
        return Err(TrainError::Settings(
            "partial training needs the fused engine (its batches take clouds of different sizes)"
                .into(),
        ));
    }
    let (init, random) = initial_weights(settings)?;
    let mut engine: Box<dyn Engine> = match settings.engine {
        EngineKind::Burn => Box::new(BurnEngine::new(&init, settings, device)?),
        EngineKind::Fused => {
            let mut e = FusedEngine::new(&init, settings)?;
            if random {
                // BatchNorm's start for the folded layers: normalise on training shapes.
                let mut pts = Vec::new();
                for i in 0..train_set.len().min(16) {
                    let s = train_set.get(i * train_set.len() / train_set.len().min(16))?;
                    pts.extend_from_slice(&s.cloud.points()[..settings.points]);
                }
                e.normalise(&pts);
            }
            Box::new(e)
        }
    };
    let fixed = settings.pointnet == PointNetMode::Fixed;
    let val_loop = settings.val_loop.lk();
    if resume && files.state().exists() {
        let text =
            std::fs::read_to_string(files.state()).map_err(TrainError::io(&files.state()))?;
        state = serde_json::from_str(&text).map_err(TrainError::io(&files.state()))?;
        engine.load(&files)?;
        progress(Event::Resumed {
            epochs_done: state.epochs_done,
        });
    }
    atomic(&files.settings(), |p| settings.save(p))?;
    for epoch in state.epochs_done..settings.epochs {
        let start = Instant::now();
        let halvings = epoch.checked_div(settings.halve_every).unwrap_or(0);
        let lr = settings.learning_rate * 0.5f64.powi(halvings as i32);
        let batching = Batching {
            size: settings.batch_size,
            seed: settings.seed,
            workers: settings.workers,
        };
        let trained = if fixed {
            Pass::default()
        } else {
            pass(
                train_set.clone(),
                &batching,
                (epoch, settings.epochs),
                |bi, batch| {
                    let pairs: Vec<Pair> = batch
                        .iter()
                        .enumerate()
                        .map(|(k, s)| {
                            let seed = settings.seed.wrapping_mul(1_000_003)
                                ^ ((epoch as u64) << 32)
                                ^ (bi * settings.batch_size + k) as u64;
                            pair(s, settings.points, settings.exact_copy, seed, settings)
                        })
                        .collect();
                    engine.step(&pairs, lr)
                },
                &mut progress,
            )?
        };
        let train_seconds = start.elapsed().as_secs_f64();
        let weights = engine.weights();
        let (v, val_failed) = validate(
            &weights,
            val_set.as_ref(),
            settings.val_points.max(8),
            settings.val_max_angle_deg,
            (val_loop, (settings.partial, settings.partial_same_view)),
        )?;
        let entry = EpochLog {
            epoch: epoch + 1,
            loss: trained.mean(0),
            loss_features: trained.mean(1),
            loss_pose: trained.mean(2),
            skipped: trained.skipped,
            val_success: v.success_rate,
            val_rotation_deg: v.median_rotation_deg,
            val_translation: v.median_translation,
            seconds: start.elapsed().as_secs_f64(),
            step_seconds: train_seconds / trained.steps.max(1) as f64,
            val_failed,
        };
        progress(Event::LkEpoch(&entry));
        // Checkpoints: the engine's resume state, the pnlk models (for register), then the
        // state, each atomically; the state goes last, so an interruption at any moment
        // leaves a consistent last epoch.
        let better = entry.val_success > state.best_val_success
            || (entry.val_success == state.best_val_success
                && entry.val_rotation_deg < state.best_val_rotation_deg)
            || state.log.is_empty();
        atomic(&files.last(), |p| pnlk::checkpoint::save_model(p, &weights))?;
        engine.save(&files)?;
        if better {
            atomic(&files.best(), |p| pnlk::checkpoint::save_model(p, &weights))?;
            state.best_val_success = entry.val_success;
            state.best_val_rotation_deg = entry.val_rotation_deg;
        }
        state.log.push(entry);
        state.epochs_done = epoch + 1;
        write_log(&files.log_csv(), &state.log)?;
        let json = serde_json::to_string_pretty(&state).unwrap_or_default();
        atomic(&files.state(), |p| std::fs::write(p, &json))?;
    }
    Ok(state.log)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_pairs_are_two_different_views_of_one_shape() {
        let set = ProceduralSet::seen(1, 2 * 400, 3);
        let sample = set.get(0).unwrap();
        let s = TrainLkSettings::new()
            .with_partial(true)
            .with_max_angle_deg(60.0);
        let (t, src, igt) = pair(&sample, 400, false, 11, &s);
        // About half of each cloud is seen (mean-depth visibility), and the two halves differ.
        for c in [&t, &src] {
            assert!(
                (100..300).contains(&c.len()),
                "{} of 400 points seen",
                c.len()
            );
        }
        assert_ne!(t.len(), src.len());
        // The source is still the perturbed surface: moved back, its points lie on the shape.
        let whole = pnlk_geom::PointCloud::new(sample.cloud.points().to_vec());
        let tree = pnlk_geom::NearestNeighbors::new(whole.points()).unwrap();
        let back: Vec<[f32; 3]> = src.iter().map(|p| igt.inverse().apply_f32(*p)).collect();
        let d = pnlk_geom::knn::nearest_distances(&tree, &back);
        assert!(d.iter().all(|&v| v < 0.2), "a source point off the shape");
        // With `partial_same_view` both show the same side: moved back, the source lies on the
        // template's part; the paper's two views overlap less.
        let overlap = |s: &TrainLkSettings| {
            let (t, src, igt) = pair(&sample, 400, false, 11, s);
            let tree = pnlk_geom::NearestNeighbors::new(&t).unwrap();
            let back: Vec<[f32; 3]> = src.iter().map(|p| igt.inverse().apply_f32(*p)).collect();
            let d = pnlk_geom::knn::nearest_distances(&tree, &back);
            d.iter().filter(|&&v| v < 0.12).count() as f64 / d.len() as f64
        };
        let same = overlap(&s.clone().with_partial_same_view(true));
        let different = overlap(&s);
        assert!(
            same > different + 0.1,
            "overlap {same} (same view), {different}"
        );
        // Without `partial` the pair is whole.
        let (t, src, _) = pair(&sample, 400, false, 11, &s.clone().with_partial(false));
        assert_eq!((t.len(), src.len()), (400, 400));
    }

    #[test]
    fn partial_training_runs_on_the_fused_engine_only() {
        let dir = tempfile::tempdir().unwrap();
        let s = TrainLkSettings::new()
            .with_epochs(1)
            .with_batch_size(4)
            .with_points(64)
            .with_shapes_per_family(1)
            .with_val_shapes_per_family(1)
            .with_val_points(64)
            .with_iterations(2)
            .with_partial(true)
            .with_model(crate::PointNetModelConfig::new().with_widths(vec![3, 8, 16]));
        let log = train_lk(
            &s,
            &dir.path().join("a"),
            false,
            &Default::default(),
            |_| {},
        )
        .unwrap();
        assert_eq!(log.len(), 1);
        assert!(log[0].loss.is_finite(), "{:?}", log[0]);
        let burn = s.with_engine(EngineKind::Burn);
        let e = train_lk(
            &burn,
            &dir.path().join("b"),
            false,
            &Default::default(),
            |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("fused engine"), "{e}");
    }

    #[test]
    fn a_negative_or_nan_loss_weight_is_refused_before_anything_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        for s in [
            TrainLkSettings::new().with_truth_feature_weight(-1.0),
            TrainLkSettings::new().with_feature_weight(f64::NAN),
            TrainLkSettings::new().with_translation_weight(f64::INFINITY),
        ] {
            let e = train_lk(&s, &out, false, &Default::default(), |_| {})
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("weight") && e.contains("finite number ≥ 0"),
                "{e}"
            );
        }
        assert!(!out.exists(), "nothing written for refused settings");
    }
}
