//! The training engines behind `pnlk train lk`: one step on a batch, the weights, and the
//! state kept for `--resume`. The epoch loop in [`crate::train`] is the same for both.

use crate::fused::{Adam, Mlp, StepConfig, StepError, TrainPair, lk_step};
use crate::lk::{TrainLkConfig, lk_forward, lk_loss};
use crate::pointnet::{PointNet, PointNetModelConfig};
use crate::run::{RunFiles, TrainError, atomic};
use crate::settings::TrainLkSettings;
use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::TensorData;
use pnlk::model::PointNetWeights;
use pnlk_geom::Se3;

/// A pair as the loop makes it: template, source, and igt (source = igt·template).
pub type Pair = (Vec<[f32; 3]>, Vec<[f32; 3]>, Se3);

/// The outcome of one optimisation step.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// The step was taken: the loss terms `[total, features, pose]`.
    Done([f64; 3]),
    /// The batch was skipped and the model left unchanged, for this reason.
    Skipped(String),
}

/// What the epoch loop needs from an engine.
pub trait Engine {
    /// One optimisation step, or a skipped batch when the loss or its gradient is not finite
    /// or a pair's Jacobian is singular.
    fn step(&mut self, batch: &[Pair], lr: f64) -> Result<Step, TrainError>;
    /// The current model, for validation and saving.
    fn weights(&self) -> PointNetWeights;
    /// Writes what `--resume` needs beyond the model files.
    fn save(&self, files: &RunFiles) -> Result<(), TrainError>;
    /// Restores what [`Engine::save`] wrote.
    fn load(&mut self, files: &RunFiles) -> Result<(), TrainError>;
}

/// burn's autodiff through the unrolled loop; BatchNorm as the reference handles it.
pub struct BurnEngine {
    model: PointNet,
    optim: ModuleOptimizer,
    cfg: TrainLkConfig,
    arch: PointNetModelConfig,
    normalise: bool,
    device: Device,
}

impl BurnEngine {
    /// Starts from `init`.
    pub fn new(
        init: &PointNetWeights,
        s: &TrainLkSettings,
        device: &Device,
    ) -> Result<Self, TrainError> {
        if s.translation_weight != 1.0
            || s.feature_weight != 1.0
            || s.pose_norm
            || s.truth_feature_weight != 0.0
        {
            return Err(TrainError::Settings(
                "the burn engine trains the reference loss: translation_weight and feature_weight must be 1, truth_feature_weight 0 and pose_norm false (the fused engine has them)".into(),
            ));
        }
        let adam = AdamConfig::new().with_grad_clipping(
            (s.clip_norm > 0.0).then_some(GradientClippingConfig::Norm(s.clip_norm as f32)),
        );
        Ok(Self {
            model: PointNet::from_weights(init, device)?,
            optim: adam.init(),
            cfg: TrainLkConfig {
                iterations: s.iterations,
                delta: s.delta,
                detach_jacobian: s.detach_jacobian,
                update_batch_norm: true,
            },
            arch: s.model.clone(),
            normalise: s.normalise_features,
            device: device.clone(),
        })
    }
}

/// Clouds of equal size as one `[B, N, 3]` tensor.
pub(crate) fn tensor3(clouds: &[&[[f32; 3]]], device: &Device) -> Tensor<3> {
    let n = clouds[0].len();
    let flat: Vec<f32> = clouds
        .iter()
        .flat_map(|c| c.iter().flatten().copied())
        .collect();
    Tensor::from_data(TensorData::new(flat, [clouds.len(), n, 3]), device)
}

impl Engine for BurnEngine {
    fn step(&mut self, batch: &[Pair], lr: f64) -> Result<Step, TrainError> {
        let b = batch.len();
        let igts: Vec<f32> = batch
            .iter()
            .flat_map(|p| p.2.to_rows().into_iter().flatten().map(|v| v as f32))
            .collect();
        let igt = Tensor::<3>::from_data(TensorData::new(igts, [b, 4, 4]), &self.device);
        let p0: Vec<&[[f32; 3]]> = batch.iter().map(|p| p.0.as_slice()).collect();
        let p1: Vec<&[[f32; 3]]> = batch.iter().map(|p| p.1.as_slice()).collect();
        let out = lk_forward(
            &self.model,
            tensor3(&p0, &self.device),
            tensor3(&p1, &self.device),
            &self.cfg,
        );
        let (loss, lf, lp) = lk_loss(&out, igt, self.normalise);
        let values: Vec<f32> = Tensor::cat(vec![loss.clone(), lf, lp], 0)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        if values.len() != 3 || values.iter().any(|v| !v.is_finite()) {
            return Ok(Step::Skipped(format!("a non-finite loss {values:?}")));
        }
        let grads = GradientsParams::from_grads(loss.backward(), &self.model);
        self.model = self.optim.step(lr, self.model.clone(), grads);
        Ok(Step::Done([
            values[0] as f64,
            values[1] as f64,
            values[2] as f64,
        ]))
    }

    fn weights(&self) -> PointNetWeights {
        self.model.valid().to_weights(&self.arch)
    }

    fn save(&self, files: &RunFiles) -> Result<(), TrainError> {
        atomic(&files.module(), |p| {
            self.model.clone().into_record().save(p)
        })?;
        atomic(&files.optimizer(), |p| self.optim.save(p))
    }

    fn load(&mut self, files: &RunFiles) -> Result<(), TrainError> {
        let record = ModuleRecord::load(files.module()).map_err(TrainError::io(&files.module()))?;
        self.model = self
            .model
            .clone()
            .try_load_record(record)
            .map_err(TrainError::io(&files.module()))?;
        let optim = std::mem::replace(&mut self.optim, AdamConfig::new().init());
        self.optim = optim
            .load(files.optimizer())
            .map_err(TrainError::io(&files.optimizer()))?;
        Ok(())
    }
}

/// pnlk's fused CPU kernels with the hand-written reverse pass ([`crate::fused`]).
pub struct FusedEngine {
    mlp: Mlp,
    adam: Adam,
    cfg: StepConfig,
    clip: f64,
}

impl FusedEngine {
    /// Starts from `init` (BatchNorm folded in).
    pub fn new(init: &PointNetWeights, s: &TrainLkSettings) -> Result<Self, TrainError> {
        let mlp = Mlp::from_weights(init)?;
        Ok(Self {
            adam: Adam::new(&mlp),
            mlp,
            cfg: StepConfig {
                iterations: s.iterations,
                delta: s.delta,
                detach_jacobian: s.detach_jacobian,
                normalise_features: s.normalise_features,
                feature_weight: s.feature_weight,
                translation_weight: s.translation_weight,
                pose_norm: s.pose_norm,
                truth_feature_weight: s.truth_feature_weight,
            },
            clip: s.clip_norm,
        })
    }

    /// Re-centres and re-scales every layer on `points` (BatchNorm's start), for a seeded
    /// random initialisation.
    pub fn normalise(&mut self, points: &[[f32; 3]]) {
        self.mlp.normalise_layers(points);
    }
}

impl Engine for FusedEngine {
    fn step(&mut self, batch: &[Pair], lr: f64) -> Result<Step, TrainError> {
        let pairs: Vec<TrainPair> = batch
            .iter()
            .map(|p| TrainPair {
                template: &p.0,
                source: &p.1,
                igt: p.2,
            })
            .collect();
        let mut out = match lk_step(&self.mlp, &pairs, &self.cfg) {
            Ok(o) => o,
            // A singular Jacobian in one pair: skip the batch like a non-finite loss.
            Err(e @ StepError::SingularJacobian(_)) => return Ok(Step::Skipped(e.to_string())),
            Err(StepError::EmptyBatch) => {
                return Err(TrainError::Settings("an empty training batch".into()));
            }
            Err(StepError::Model(e)) => return Err(e.into()),
        };
        if out.loss.iter().any(|v| !v.is_finite()) {
            return Ok(Step::Skipped(format!("a non-finite loss {:?}", out.loss)));
        }
        if !out.grads.is_finite() {
            return Ok(Step::Skipped("a non-finite gradient".into()));
        }
        let norm = out.grads.norm();
        if self.clip > 0.0 && norm > self.clip {
            out.grads.scale((self.clip / norm) as f32);
        }
        self.adam.step(&mut self.mlp, &out.grads, lr);
        Ok(Step::Done(out.loss))
    }

    fn weights(&self) -> PointNetWeights {
        self.mlp.to_weights()
    }

    fn save(&self, files: &RunFiles) -> Result<(), TrainError> {
        let bytes = self
            .adam
            .to_bytes()
            .map_err(TrainError::io(&files.adam()))?;
        atomic(&files.adam(), |p| std::fs::write(p, &bytes))
    }

    fn load(&mut self, files: &RunFiles) -> Result<(), TrainError> {
        let m = pnlk::checkpoint::load_model(&files.last(), &self.mlp.config)
            .map_err(TrainError::io(&files.last()))?;
        self.mlp = Mlp::from_weights(&m.weights)?;
        let bytes = std::fs::read(files.adam()).map_err(TrainError::io(&files.adam()))?;
        self.adam = Adam::from_bytes(&self.mlp, &bytes).map_err(TrainError::io(&files.adam()))?;
        Ok(())
    }
}

/// A batch of `b` training pairs of `n` points (procedural shapes, independent samples, the
/// reference perturbations): the workload of the step timings in `pnlk bench --train`.
pub fn bench_batch(b: usize, n: usize, seed: u64) -> Result<Vec<Pair>, TrainError> {
    use pnlk_data::Dataset;
    let set = pnlk_data::procedural::ProceduralSet::seen(b.div_ceil(8).max(1), 2 * n, seed);
    (0..b)
        .map(|i| {
            let s = set.get(i % set.len())?;
            let pts = s.cloud.points();
            let igt = Se3::exp(&pnlk_geom::perturb::training_twist(
                0.8,
                &mut pnlk_geom::rng(seed.wrapping_add(i as u64)),
            ));
            Ok((
                pts[..n].to_vec(),
                pts[n..2 * n].iter().map(|p| igt.apply_f32(*p)).collect(),
                igt,
            ))
        })
        .collect()
}

/// The engine and batch that `pnlk bench --train` times: B = 32 pairs of N = 1024 points, 10
/// unrolled iterations, J not detached, from a random PointNet of the default size.
pub fn bench_engine(
    kind: crate::settings::EngineKind,
) -> Result<(Box<dyn Engine>, Vec<Pair>), TrainError> {
    use crate::settings::EngineKind;
    use pnlk::model::PointNetConfig;
    let s = TrainLkSettings::new()
        .with_batch_size(32)
        .with_points(1024)
        .with_iterations(10);
    let batch = bench_batch(32, 1024, 3)?;
    let init = PointNetWeights::random(PointNetConfig::default(), 1);
    let engine: Box<dyn Engine> = match kind {
        EngineKind::Burn => Box::new(BurnEngine::new(&init, &s, &Device::flex().autodiff())?),
        EngineKind::Fused => {
            let mut f = FusedEngine::new(&init, &s)?;
            f.normalise(&batch[0].0);
            Box::new(f)
        }
    };
    Ok((engine, batch))
}
