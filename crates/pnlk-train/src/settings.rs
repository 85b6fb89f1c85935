//! The settings of a training run (typed, with defaults; a file names only what it changes)
//! and their readers.

use crate::pointnet::PointNetModelConfig;
use crate::run::TrainError;
use burn::prelude::*;
use std::path::Path;

/// The training engine.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
    strum::Display,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum EngineKind {
    /// pnlk's CPU kernels with a hand-written reverse pass (BatchNorm folded).
    Fused,
    /// burn's autodiff, BatchNorm as the reference handles it (CPU or GPU).
    Burn,
}

/// What happens to the PointNet during LK training.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum PointNetMode {
    /// Trained through the LK loop.
    Tune,
    /// Kept as it is (epochs only validate and save).
    Fixed,
}

/// The loop validation runs.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum ValLoop {
    /// pnlk's, as `pnlk register` runs it.
    Default,
    /// The references' (plain steps, every channel alike).
    Reference,
}

impl ValLoop {
    /// The inference loop it names.
    pub fn lk(self) -> pnlk::lk::LkConfig {
        match self {
            ValLoop::Default => pnlk::lk::LkConfig::default(),
            ValLoop::Reference => pnlk::lk::LkConfig::reference(),
        }
    }
}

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
    #[config(default = "ValLoop::Default")]
    pub val_loop: ValLoop,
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
    /// The weight of a feature term at the truth, `φ(G_gt·source) − φ(template)` (scaled as
    /// the feature term is; 0: off; fused engine). The reference's feature term is taken at
    /// the loop's estimate.
    #[config(default = 0.0)]
    pub truth_feature_weight: f64,
    /// The weight of the translation part of the pose term (the reference: 1; fused engine).
    #[config(default = 1.0)]
    pub translation_weight: f64,
    /// The pose term per pair as `‖G·igt − I‖_F` (the paper) instead of its square (the
    /// reference code; fused engine).
    #[config(default = false)]
    pub pose_norm: bool,
    /// The training engine: `fused` (pnlk's CPU kernels with a hand-written reverse pass,
    /// BatchNorm folded) or `burn` (burn's autodiff, BatchNorm as the reference handles it).
    #[config(default = "EngineKind::Fused")]
    pub engine: EngineKind,
    /// Start from this model (a classifier's or a PointNetLK checkpoint) instead of the
    /// seeded initialisation.
    pub init: Option<String>,
    /// Partial views (the paper's 2.5-D data): template and source each cut to what a sensor
    /// sees (the paper's mean-depth model, from a random direction at distance 2√3 per pair,
    /// the source after its perturbation, so the two visible halves differ), validation too.
    /// Fused engine only (its batches take clouds of different sizes).
    #[config(default = false)]
    pub partial: bool,
    /// With `partial`: cut the source before its perturbation (the sensor moves with it), so
    /// both show the same side of the shape, as scan-to-model registration sees them at the
    /// answer, instead of the paper's two different views.
    #[config(default = false)]
    pub partial_same_view: bool,
    /// Train on ModelNet40 in this folder (the `.off` tree or the HDF5 release) instead of
    /// the procedural shapes: the paper's first half of the categories, train split;
    /// validation on `val_shapes_per_family × 8` shapes spread over their test split.
    pub modelnet40: Option<String>,
    /// `tune`: train the PointNet through the LK loop; `fixed`: keep the initial PointNet as
    /// it is (the reference's option, to measure classifier features in the LK loop): epochs
    /// only validate and save.
    #[config(default = "PointNetMode::Tune")]
    pub pointnet: PointNetMode,
    /// The architecture.
    #[config(default = "PointNetModelConfig::new()")]
    pub model: PointNetModelConfig,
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
    let text = std::fs::read_to_string(path).map_err(TrainError::io(path))?;
    let is_toml = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    let value: serde_json::Value = if is_toml {
        let v: toml::Value = toml::from_str(&text).map_err(TrainError::io(path))?;
        serde_json::to_value(v).map_err(TrainError::io(path))?
    } else {
        serde_json::from_str(&text).map_err(TrainError::io(path))?
    };
    let mut base = serde_json::to_value(defaults).map_err(TrainError::io(path))?;
    merge(&mut base, value, "")
        .map_err(|unknown| TrainError::Settings(format!("{}: {unknown}", path.display())))?;
    serde_json::from_value(base).map_err(TrainError::io(path))
}

/// A settings file's key that the settings do not have.
#[derive(Debug, thiserror::Error)]
#[error("unknown setting {path:?} (known here: {known:?})")]
struct UnknownSetting {
    /// The key, with its tables (`model.pooling`).
    path: String,
    /// The keys of that table.
    known: Vec<String>,
}

/// Merges `over` into `base`; a key that `base` does not have is an error (a misspelt or
/// misplaced setting would otherwise be ignored without a word).
fn merge(
    base: &mut serde_json::Value,
    over: serde_json::Value,
    at: &str,
) -> Result<(), UnknownSetting> {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                let path = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                let Some(slot) = b.get_mut(&k) else {
                    return Err(UnknownSetting {
                        path,
                        known: b.keys().cloned().collect(),
                    });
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
