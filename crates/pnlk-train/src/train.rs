//! `pnlk train lk`: training the PointNetLK loop end to end on the procedural shapes (or
//! ModelNet40), with validation, atomic best/last checkpoints every epoch, and resumption with
//! the optimizer state.

use crate::engine::{BurnEngine, Engine, FusedEngine, Pair};
use crate::pointnet::PointNetModelConfig;
use burn::prelude::*;
use pnlk::lk::{LkConfig, prepare_template, register_batch};
use pnlk::model::{FusedPointNet, PointNetWeights};
use pnlk_data::loader::BatchLoader;
use pnlk_data::procedural::ProceduralSet;
use pnlk_data::{Dataset, Sample};
use pnlk_geom::metrics::PoseError;
use pnlk_geom::metrics::{PAPER_THRESHOLDS, Summary};
use pnlk_geom::perturb::{TestPerturbation, training_twist};
use pnlk_geom::{Se3, rng};
use rand::Rng;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Everything a PointNetLK training run depends on; written next to the outputs so the run
/// can be repeated exactly.
#[derive(Config, Debug)]
pub struct TrainLkSettings {
    /// Epochs to run in all.
    #[config(default = 30)]
    pub epochs: usize,
    /// Pairs per batch.
    #[config(default = 16)]
    pub batch_size: usize,
    /// Points per cloud.
    #[config(default = 256)]
    pub points: usize,
    /// Training shapes per seen family.
    #[config(default = 64)]
    pub shapes_per_family: usize,
    /// Validation shapes per seen family (fresh instances). 30 gives 240 pairs; with 6 (48
    /// pairs) one model scored 29% to 58% by the seed alone.
    #[config(default = 30)]
    pub val_shapes_per_family: usize,
    /// Unrolled LK updates per pair.
    #[config(default = 5)]
    pub iterations: usize,
    /// The Jacobian's finite-difference step.
    #[config(default = 0.01)]
    pub delta: f64,
    /// Adam's learning rate.
    #[config(default = 1e-3)]
    pub learning_rate: f64,
    /// Halve the learning rate every this many epochs (0: constant).
    #[config(default = 0)]
    pub halve_every: usize,
    /// Twist magnitudes are uniform in [0, this] (the reference: 0.8).
    #[config(default = 0.8)]
    pub max_perturbation: f64,
    /// When > 0, perturbations are a rotation of an angle uniform in [0, this] degrees about a
    /// uniform axis plus a translation uniform in [0, 0.3]³ (the test protocol's form) instead
    /// of the reference's twist generator.
    #[config(default = 0.0)]
    pub max_angle_deg: f64,
    /// Points per cloud in validation (the evaluation's 1000 by default).
    #[config(default = 1000)]
    pub val_points: usize,
    /// Validation angles run from 0° to this in ten steps.
    #[config(default = 90.0)]
    pub val_max_angle_deg: f64,
    /// The validation loop: `default` (pnlk's, as `pnlk register` runs it) or `reference`
    /// (plain steps, every channel alike, as the training loop steps).
    #[config(default = "String::from(\"default\")")]
    pub val_loop: String,
    /// Stop gradients at the Jacobian (Revisited).
    #[config(default = false)]
    pub detach_jacobian: bool,
    /// Feature term as a mean per channel and sample instead of the reference's sum.
    #[config(default = true)]
    pub normalise_features: bool,
    /// The source is an exact moved copy of the template (the references' protocol) instead
    /// of an independent sample of the same surface.
    #[config(default = false)]
    pub exact_copy: bool,
    /// Clip the gradient norm (0: off).
    #[config(default = 10.0)]
    pub clip_norm: f64,
    /// Data worker threads.
    #[config(default = 1)]
    pub workers: usize,
    /// The seed of the data, the perturbations and the initialisation.
    #[config(default = 1)]
    pub seed: u64,
    /// The weight of the feature term in the loss (the reference: 1).
    #[config(default = 1.0)]
    pub feature_weight: f64,
    /// The weight of the translation part of the pose term (the reference: 1; fused engine).
    #[config(default = 1.0)]
    pub translation_weight: f64,
    /// The pose term per pair as `‖G·igt − I‖_F` (the paper) instead of its square (the
    /// reference code; fused engine).
    #[config(default = false)]
    pub pose_norm: bool,
    /// The training engine: `fused` (pnlk's CPU kernels with a hand-written reverse pass,
    /// BatchNorm folded) or `burn` (burn's autodiff, BatchNorm as the reference handles it).
    #[config(default = "String::from(\"fused\")")]
    pub engine: String,
    /// Start from this model (a classifier's or a PointNetLK checkpoint) instead of the
    /// seeded initialisation.
    pub init: Option<String>,
    /// `tune`: train the PointNet through the LK loop; `fixed`: keep the initial PointNet as
    /// it is (the reference's option, to measure classifier features in the LK loop): epochs
    /// only validate and save.
    #[config(default = "String::from(\"tune\")")]
    pub pointnet: String,
    /// The architecture.
    #[config(default = "PointNetModelConfig::new()")]
    pub model: PointNetModelConfig,
}

/// A training failure.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Reading or writing the run's files.
    #[error("{0}")]
    Io(String),
    /// Bad settings or data.
    #[error("{0}")]
    Invalid(String),
}

pub(crate) fn io<E: std::fmt::Display>(what: &Path) -> impl Fn(E) -> TrainError + '_ {
    move |e| TrainError::Io(format!("{}: {e}", what.display()))
}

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
}

/// What is kept between epochs.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, Default)]
struct RunState {
    epochs_done: usize,
    best_val_success: f64,
    best_val_rotation_deg: f64,
    log: Vec<EpochLog>,
}

/// Paths of a run folder.
pub struct RunFiles {
    dir: PathBuf,
}

impl RunFiles {
    fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
        }
    }
    /// The run's settings, as used.
    pub fn settings(&self) -> PathBuf {
        self.dir.join("config.json")
    }
    /// The best model (pnlk format, for `pnlk register --model`).
    pub fn best(&self) -> PathBuf {
        self.dir.join("best.safetensors")
    }
    /// The last model (pnlk format).
    pub fn last(&self) -> PathBuf {
        self.dir.join("last.safetensors")
    }
    pub(crate) fn module(&self) -> PathBuf {
        self.dir.join("last.module.bpk")
    }
    pub(crate) fn optimizer(&self) -> PathBuf {
        self.dir.join("last.optimizer.bpk")
    }
    pub(crate) fn adam(&self) -> PathBuf {
        self.dir.join("last.adam.safetensors")
    }
    fn state(&self) -> PathBuf {
        self.dir.join("state.json")
    }
    /// The per-epoch log as CSV.
    pub fn log_csv(&self) -> PathBuf {
        self.dir.join("log.csv")
    }
}

/// Writes with a temporary file and a rename.
pub(crate) fn atomic(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), TrainError> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    write(&tmp).map_err(|e| TrainError::Io(format!("{}: {e}", path.display())))?;
    std::fs::rename(&tmp, path).map_err(io(path))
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
    let source = other.iter().map(|p| igt.apply_f32(*p)).collect();
    (template, source, igt)
}

/// Validation: the inference loop `lk` (fused CPU path, 10 updates) on fresh seen shapes, with
/// the test perturbations at ten angles from 0° to `max_angle`.
fn validate(
    weights: &PointNetWeights,
    val: &ProceduralSet,
    points: usize,
    max_angle: f64,
    lk: LkConfig,
) -> Result<Summary, TrainError> {
    let net = FusedPointNet::new(weights).map_err(|e| TrainError::Invalid(e.0))?;
    let lk = LkConfig {
        max_iterations: 10,
        ..lk
    };
    let mut errors = Vec::new();
    for i in 0..val.len() {
        let s = val.get(i).map_err(|e| TrainError::Invalid(e.to_string()))?;
        let pts = s.cloud.points();
        let template = &pts[..points];
        let angle = max_angle.clamp(0.0, 180.0) * (i % 10) as f64 / 9.0;
        let p = TestPerturbation::sample(angle, 0.3, &mut rng(9000 + i as u64))
            .map_err(|e| TrainError::Invalid(e.to_string()))?;
        let igt = p.transform();
        let source: Vec<[f32; 3]> = pts[points..2 * points]
            .iter()
            .map(|q| igt.apply_f32(*q))
            .collect();
        let r = prepare_template(&net, template, &lk)
            .and_then(|t| register_batch(&net, &[(&t, &source)], &lk));
        match r {
            Ok(r) => errors.push(PoseError::between(&r[0].transform, &igt.inverse())),
            // A model that collapses some shape to a singular Jacobian fails that trial.
            Err(_) => errors.push(PoseError {
                rotation_deg: 180.0,
                translation: f64::INFINITY,
            }),
        }
    }
    Ok(Summary::of(&errors, PAPER_THRESHOLDS))
}

/// The starting model: `settings.init` when given, else the seeded random initialisation.
fn initial_weights(settings: &TrainLkSettings) -> Result<(PointNetWeights, bool), TrainError> {
    match &settings.init {
        Some(path) => {
            let path = Path::new(path);
            let m =
                pnlk::checkpoint::load_model(path, &settings.model.to_pnlk()).map_err(io(path))?;
            if m.weights.config.widths != settings.model.widths {
                return Err(TrainError::Invalid(format!(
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

/// Runs (or resumes) training into `dir`; `progress` gets a line per step. Returns the log.
pub fn train_lk(
    settings: &TrainLkSettings,
    dir: &Path,
    resume: bool,
    device: &Device,
    mut progress: impl FnMut(&str),
) -> Result<Vec<EpochLog>, TrainError> {
    if settings.batch_size == 0 || settings.points < 8 || settings.epochs == 0 {
        return Err(TrainError::Invalid(
            "batch_size, epochs must be ≥ 1 and points ≥ 8".into(),
        ));
    }
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let files = RunFiles::new(dir);
    let mut state = RunState::default();
    let train_set = Arc::new(ProceduralSet::seen(
        settings.shapes_per_family,
        2 * settings.points,
        settings.seed,
    ));
    let val_set = ProceduralSet::seen(
        settings.val_shapes_per_family,
        2 * settings.val_points.max(8),
        settings.seed ^ 0x005E_ED0F_7A11,
    );
    let (init, random) = initial_weights(settings)?;
    let mut engine: Box<dyn Engine> = match settings.engine.as_str() {
        "burn" => Box::new(BurnEngine::new(&init, settings, device)?),
        "fused" => {
            let mut e = FusedEngine::new(&init, settings)?;
            if random {
                // BatchNorm's start for the folded layers: normalise on training shapes.
                let mut pts = Vec::new();
                for i in 0..train_set.len().min(16) {
                    let s = train_set
                        .get(i * train_set.len() / train_set.len().min(16))
                        .map_err(|e| TrainError::Invalid(e.to_string()))?;
                    pts.extend_from_slice(&s.cloud.points()[..settings.points]);
                }
                e.normalise(&pts);
            }
            Box::new(e)
        }
        other => {
            return Err(TrainError::Invalid(format!(
                "unknown engine {other:?} (expected fused or burn)"
            )));
        }
    };
    let fixed = match settings.pointnet.as_str() {
        "tune" => false,
        "fixed" => true,
        other => {
            return Err(TrainError::Invalid(format!(
                "unknown pointnet mode {other:?} (expected tune or fixed)"
            )));
        }
    };
    let val_loop = match settings.val_loop.as_str() {
        "default" => LkConfig::default(),
        "reference" => LkConfig::reference(),
        other => {
            return Err(TrainError::Invalid(format!(
                "unknown val_loop {other:?} (expected default or reference)"
            )));
        }
    };
    if resume && files.state().exists() {
        let text = std::fs::read_to_string(files.state()).map_err(io(&files.state()))?;
        state = serde_json::from_str(&text).map_err(io(&files.state()))?;
        engine.load(&files)?;
        progress(&format!("resuming after epoch {}", state.epochs_done));
    }
    atomic(&files.settings(), |p| {
        settings.save(p).map_err(|e| e.to_string())
    })?;
    for epoch in state.epochs_done..settings.epochs {
        let start = Instant::now();
        let halvings = epoch.checked_div(settings.halve_every).unwrap_or(0);
        let lr = settings.learning_rate * 0.5f64.powi(halvings as i32);
        let loader = BatchLoader::new(
            train_set.clone(),
            settings.batch_size,
            epoch as u64,
            settings.seed,
            settings.workers.max(1),
            true,
        );
        let batches = loader.batches();
        let (mut sum, mut sum_f, mut sum_p, mut steps, mut skipped) =
            (0.0, 0.0, 0.0, 0usize, 0usize);
        for (bi, batch) in loader.enumerate() {
            if fixed {
                break;
            }
            let batch = batch.map_err(|e| TrainError::Invalid(e.to_string()))?;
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
            let Some(values) = engine.step(&pairs, lr)? else {
                skipped += 1;
                progress(&format!(
                    "epoch {}: batch {bi} skipped (a non-finite loss or gradient, or a singular Jacobian)",
                    epoch + 1
                ));
                continue;
            };
            sum += values[0];
            sum_f += values[1];
            sum_p += values[2];
            steps += 1;
            let el = start.elapsed().as_secs_f64();
            let rate = (bi + 1) as f64 / el;
            progress(&format!(
                "epoch {}/{} batch {}/{batches} loss {:.4} ({:.2} s/step, ETA {:.0} s)",
                epoch + 1,
                settings.epochs,
                bi + 1,
                sum / steps as f64,
                1.0 / rate,
                (batches - bi - 1) as f64 / rate
            ));
        }
        let train_seconds = start.elapsed().as_secs_f64();
        let weights = engine.weights();
        let v = validate(
            &weights,
            &val_set,
            settings.val_points.max(8),
            settings.val_max_angle_deg,
            val_loop,
        )?;
        let n = steps.max(1) as f64;
        let entry = EpochLog {
            epoch: epoch + 1,
            loss: sum / n,
            loss_features: sum_f / n,
            loss_pose: sum_p / n,
            skipped,
            val_success: v.success_rate,
            val_rotation_deg: v.median_rotation_deg,
            val_translation: v.median_translation,
            seconds: start.elapsed().as_secs_f64(),
            step_seconds: train_seconds / n,
        };
        progress(&format!(
            "epoch {}: loss {:.4} (features {:.4}, pose {:.4}), validation success {:.0}%, median errors {:.2}° / {:.4}",
            entry.epoch,
            entry.loss,
            entry.loss_features,
            entry.loss_pose,
            100.0 * entry.val_success,
            entry.val_rotation_deg,
            entry.val_translation
        ));
        // Checkpoints: the engine's resume state, the pnlk models (for register), then the
        // state, each atomically; the state goes last, so an interruption at any moment
        // leaves a consistent last epoch.
        let better = entry.val_success > state.best_val_success
            || (entry.val_success == state.best_val_success
                && entry.val_rotation_deg < state.best_val_rotation_deg)
            || state.log.is_empty();
        atomic(&files.last(), |p| {
            pnlk::checkpoint::save_model(p, &weights).map_err(|e| e.to_string())
        })?;
        engine.save(&files)?;
        if better {
            atomic(&files.best(), |p| {
                pnlk::checkpoint::save_model(p, &weights).map_err(|e| e.to_string())
            })?;
            state.best_val_success = entry.val_success;
            state.best_val_rotation_deg = entry.val_rotation_deg;
        }
        state.log.push(entry);
        state.epochs_done = epoch + 1;
        let csv = std::iter::once("epoch,loss,loss_features,loss_pose,skipped,val_success,val_rotation_deg,val_translation,seconds,step_seconds".to_string())
            .chain(state.log.iter().map(|e| {
                format!(
                    "{},{},{},{},{},{},{},{},{},{}",
                    e.epoch, e.loss, e.loss_features, e.loss_pose, e.skipped, e.val_success, e.val_rotation_deg, e.val_translation, e.seconds, e.step_seconds
                )
            }))
            .collect::<Vec<_>>()
            .join("\n")
            + "\n";
        atomic(&files.log_csv(), |p| {
            std::fs::write(p, &csv).map_err(|e| e.to_string())
        })?;
        let json = serde_json::to_string_pretty(&state).unwrap_or_default();
        atomic(&files.state(), |p| {
            std::fs::write(p, &json).map_err(|e| e.to_string())
        })?;
    }
    Ok(state.log)
}

/// Reads settings from a TOML or JSON file (by extension), as written to a run's folder.
pub fn read_settings(path: &Path) -> Result<TrainLkSettings, TrainError> {
    read_json_or_toml(path, &TrainLkSettings::new())
}

/// Reads settings of any kind from a TOML or JSON file (by extension), merged over `defaults`
/// so a file may name only what it changes.
pub fn read_json_or_toml<T: serde::Serialize + serde::de::DeserializeOwned>(
    path: &Path,
    defaults: &T,
) -> Result<T, TrainError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let is_toml = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    let value: serde_json::Value = if is_toml {
        let v: toml::Value = toml::from_str(&text).map_err(io(path))?;
        serde_json::to_value(v).map_err(io(path))?
    } else {
        serde_json::from_str(&text).map_err(io(path))?
    };
    let mut base = serde_json::to_value(defaults).map_err(io(path))?;
    merge(&mut base, value, "")
        .map_err(|e| TrainError::Invalid(format!("{}: {e}", path.display())))?;
    serde_json::from_value(base).map_err(io(path))
}

/// Merges `over` into `base`; a key that `base` does not have is an error (a misspelt or
/// misplaced setting would otherwise be ignored without a word).
fn merge(base: &mut serde_json::Value, over: serde_json::Value, at: &str) -> Result<(), String> {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                let path = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                let Some(slot) = b.get_mut(&k) else {
                    let known: Vec<&String> = b.keys().collect();
                    return Err(format!("unknown setting {path:?} (known here: {known:?})"));
                };
                merge(slot, v, &path)?;
            }
            Ok(())
        }
        (b, o) => {
            *b = o;
            Ok(())
        }
    }
}
