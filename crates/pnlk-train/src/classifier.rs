//! `pnlk train classifier`: PointNet pretrained as a shape classifier (PointNet + FC
//! 1024-512-256-C with BatchNorm, ReLU and dropout), with rotation about z and jitter as
//! augmentation. Its PointNet initialises `pnlk train lk` (`--init`), as in the paper.

use crate::engine::{Step, tensor3};
use crate::epoch::{Batching, pass};
use crate::pointnet::{PointNet, PointNetModelConfig};
use crate::progress::Event;
use crate::run::{TrainError, atomic, write_log};
use burn::module::Module;
use burn::nn::{BatchNorm, BatchNormConfig, Dropout, DropoutConfig, Linear, LinearConfig};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::TensorData;
use burn::tensor::activation::{log_softmax, relu};
use pnlk_data::procedural::{Family, ProceduralSet};
use pnlk_data::{Dataset, Sample};
use pnlk_geom::rng;
use rand::Rng;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Everything a classifier run depends on; written next to its outputs.
#[derive(Config, Debug)]
pub struct TrainClassifierSettings {
    /// Epochs.
    #[config(default = 15)]
    pub epochs: usize,
    /// Clouds per batch.
    #[config(default = 32)]
    pub batch_size: usize,
    /// Points per cloud.
    #[config(default = 512)]
    pub points: usize,
    /// Training shapes per family.
    #[config(default = 64)]
    pub shapes_per_family: usize,
    /// Validation shapes per family (fresh instances).
    #[config(default = 8)]
    pub val_shapes_per_family: usize,
    /// Train on every procedural family (13 classes) instead of the seen ones only (8).
    #[config(default = false)]
    pub all_families: bool,
    /// Adam's learning rate.
    #[config(default = 1e-3)]
    pub learning_rate: f64,
    /// Dropout before the last layer.
    #[config(default = 0.3)]
    pub dropout: f64,
    /// Standard deviation of the per-point jitter.
    #[config(default = 0.01)]
    pub jitter: f64,
    /// The seed.
    #[config(default = 1)]
    pub seed: u64,
    /// Data worker threads.
    #[config(default = 1)]
    pub workers: usize,
    /// The PointNet.
    #[config(default = "PointNetModelConfig::new()")]
    pub model: PointNetModelConfig,
}

/// PointNet followed by the classification head.
#[derive(Module, Debug)]
pub struct Classifier {
    /// The feature extractor, reused by PointNetLK.
    pub pointnet: PointNet,
    fc: Vec<Linear>,
    norms: Vec<BatchNorm>,
    dropout: Dropout,
}

impl Classifier {
    /// A classifier of `classes` classes on top of `pointnet`.
    pub fn new(
        pointnet: PointNet,
        k: usize,
        classes: usize,
        dropout: f64,
        device: &Device,
    ) -> Self {
        let widths = [k, 512, 256, classes];
        Self {
            pointnet,
            fc: widths
                .windows(2)
                .map(|w| LinearConfig::new(w[0], w[1]).init(device))
                .collect(),
            norms: [512, 256]
                .iter()
                .map(|&c| BatchNormConfig::new(c).init(device))
                .collect(),
            dropout: DropoutConfig::new(dropout).init(),
        }
    }

    /// Class logits `[B, C]` of clouds `[B, N, 3]`.
    pub fn forward(&self, points: Tensor<3>) -> Tensor<2> {
        let mut h = self.pointnet.forward(points, None);
        let n = self.fc.len();
        for (i, l) in self.fc.iter().enumerate() {
            h = l.forward(h);
            if i + 1 < n {
                let [b, c] = h.dims();
                h = relu(self.norms[i].forward(h.reshape([b, c, 1])).reshape([b, c]));
                if i + 2 == n {
                    h = self.dropout.forward(h);
                }
            }
        }
        h
    }
}

/// One epoch's figures.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct ClassifierEpoch {
    /// The epoch (1-based).
    pub epoch: usize,
    /// Mean training cross-entropy.
    pub loss: f64,
    /// Training and validation accuracy.
    pub train_accuracy: f64,
    pub val_accuracy: f64,
    /// Seconds of the epoch and per step.
    pub seconds: f64,
    pub step_seconds: f64,
    /// Batches skipped for a non-finite loss.
    #[serde(default)]
    pub skipped: usize,
}

/// Augments a sample: a random rotation about z and Gaussian jitter, centred on its mean.
fn augment(s: &Sample, points: usize, jitter: f64, seed: u64) -> Vec<[f32; 3]> {
    let mut r = rng(seed);
    let a = r.random::<f64>() * std::f64::consts::TAU;
    let (c, sn) = (a.cos() as f32, a.sin() as f32);
    let pts = &s.cloud.points()[..points];
    let n = pts.len() as f32;
    let m = [0, 1, 2].map(|d| pts.iter().map(|p| p[d]).sum::<f32>() / n);
    pts.iter()
        .map(|p| {
            let q = [p[0] - m[0], p[1] - m[1], p[2] - m[2]];
            let mut g = || {
                let (u, v): (f64, f64) = (r.random::<f64>().max(1e-12), r.random());
                ((-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos() * jitter) as f32
            };
            [
                c * q[0] - sn * q[1] + g(),
                sn * q[0] + c * q[1] + g(),
                q[2] + g(),
            ]
        })
        .collect()
}

fn refs(c: &[Vec<[f32; 3]>]) -> Vec<&[[f32; 3]]> {
    c.iter().map(|v| v.as_slice()).collect()
}

fn one_hot(labels: &[usize], classes: usize, device: &Device) -> Tensor<2> {
    let mut v = vec![0f32; labels.len() * classes];
    for (i, &l) in labels.iter().enumerate() {
        v[i * classes + l] = 1.0;
    }
    Tensor::from_data(TensorData::new(v, [labels.len(), classes]), device)
}

fn argmax_rows(logits: Tensor<2>) -> Vec<usize> {
    let [_, c] = logits.dims();
    let v = logits.into_data().try_to_vec::<f32>().unwrap_or_default();
    v.chunks_exact(c)
        .map(|r| {
            r.iter()
                .enumerate()
                .fold(
                    (0, f32::NEG_INFINITY),
                    |b, (i, &x)| if x > b.1 { (i, x) } else { b },
                )
                .0
        })
        .collect()
}

/// The class index of each family in the run.
fn class_of(families: &[Family], label: usize) -> usize {
    families
        .iter()
        .position(|f| f.label() == label)
        .unwrap_or(0)
}

/// Files of a classifier run.
pub struct ClassifierFiles {
    dir: PathBuf,
}

impl ClassifierFiles {
    /// The settings.
    pub fn settings(&self) -> PathBuf {
        self.dir.join("config.json")
    }
    /// The PointNet of the best epoch, in pnlk's format: `pnlk train lk --init` takes it.
    pub fn pointnet(&self) -> PathBuf {
        self.dir.join("pointnet.safetensors")
    }
    /// The whole classifier (burn record) of the best epoch.
    pub fn classifier(&self) -> PathBuf {
        self.dir.join("classifier.bpk")
    }
    /// The log.
    pub fn log_csv(&self) -> PathBuf {
        self.dir.join("log.csv")
    }
}

/// Trains a classifier into `dir`; returns its log.
pub fn train_classifier(
    s: &TrainClassifierSettings,
    dir: &Path,
    device: &Device,
    mut progress: impl FnMut(Event),
) -> Result<Vec<ClassifierEpoch>, TrainError> {
    if s.batch_size < 2 || s.points < 8 || s.epochs == 0 || s.shapes_per_family == 0 {
        return Err(TrainError::Settings(
            "batch_size must be ≥ 2 (BatchNorm), points ≥ 8, epochs and shapes_per_family ≥ 1"
                .into(),
        ));
    }
    std::fs::create_dir_all(dir).map_err(TrainError::io(dir))?;
    let files = ClassifierFiles {
        dir: dir.to_path_buf(),
    };
    atomic(&files.settings(), |p| s.save(p))?;
    let families: Vec<Family> = if s.all_families {
        Family::ALL.to_vec()
    } else {
        Family::SEEN.to_vec()
    };
    let mk = |per: usize, seed: u64| ProceduralSet {
        families: families.clone(),
        per_family: per,
        points: s.points,
        seed,
    };
    let train = Arc::new(mk(s.shapes_per_family, s.seed));
    let val = mk(s.val_shapes_per_family.max(1), s.seed ^ 0x0C1A_55E5);
    let classes = families.len();
    let init = pnlk::model::PointNetWeights::random(s.model.to_pnlk(), s.seed);
    let pointnet = PointNet::from_weights(&init, device)?;
    let mut model = Classifier::new(
        pointnet,
        s.model.to_pnlk().dim(),
        classes,
        s.dropout,
        device,
    );
    let mut optim = AdamConfig::new().init();
    let mut log: Vec<ClassifierEpoch> = Vec::new();
    let mut best = -1.0;
    for epoch in 0..s.epochs {
        let start = Instant::now();
        let batching = Batching {
            size: s.batch_size,
            seed: s.seed,
            workers: s.workers,
        };
        let (mut right, mut seen) = (0usize, 0usize);
        let trained = pass(
            train.clone(),
            &batching,
            (epoch, s.epochs),
            |bi, batch| {
                if batch.len() < 2 {
                    return Ok(Step::Skipped("fewer than 2 samples (BatchNorm)".into()));
                }
                let clouds: Vec<Vec<[f32; 3]>> = batch
                    .iter()
                    .enumerate()
                    .map(|(k, x)| {
                        augment(
                            x,
                            s.points,
                            s.jitter,
                            s.seed ^ ((epoch as u64) << 32) ^ (bi * s.batch_size + k) as u64,
                        )
                    })
                    .collect();
                let labels: Vec<usize> =
                    batch.iter().map(|x| class_of(&families, x.label)).collect();
                let logits = model.forward(tensor3(&refs(&clouds), device));
                let predicted = argmax_rows(logits.clone().detach());
                right += predicted
                    .iter()
                    .zip(&labels)
                    .filter(|(a, b)| a == b)
                    .count();
                seen += labels.len();
                let loss = (log_softmax(logits, 1) * one_hot(&labels, classes, device))
                    .sum()
                    .neg()
                    .div_scalar(labels.len() as f64);
                let v = loss
                    .clone()
                    .into_data()
                    .try_to_vec::<f32>()
                    .unwrap_or_default();
                let Some(&lv) = v.first().filter(|x| x.is_finite()) else {
                    return Ok(Step::Skipped("a non-finite loss".into()));
                };
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = optim.step(s.learning_rate, model.clone(), grads);
                Ok(Step::Done([lv as f64, 0.0, 0.0]))
            },
            &mut progress,
        )?;
        let step_seconds = start.elapsed().as_secs_f64() / trained.steps.max(1) as f64;
        // Validation in inference mode (running statistics, no dropout).
        let eval = model.valid();
        let (mut vr, mut vn) = (0usize, 0usize);
        for i in (0..val.len()).step_by(s.batch_size) {
            let samples: Vec<Sample> = (i..(i + s.batch_size).min(val.len()))
                .map(|j| val.get(j))
                .collect::<Result<_, _>>()?;
            let clouds: Vec<Vec<[f32; 3]>> = samples
                .iter()
                .enumerate()
                .map(|(k, x)| augment(x, s.points, 0.0, 777 + (i + k) as u64))
                .collect();
            let dev = device.clone().inner();
            let p = argmax_rows(eval.forward(tensor3(&refs(&clouds), &dev)));
            vr += p
                .iter()
                .zip(&samples)
                .filter(|(a, x)| **a == class_of(&families, x.label))
                .count();
            vn += samples.len();
        }
        let e = ClassifierEpoch {
            epoch: epoch + 1,
            loss: trained.mean(0),
            train_accuracy: right as f64 / seen.max(1) as f64,
            val_accuracy: vr as f64 / vn.max(1) as f64,
            seconds: start.elapsed().as_secs_f64(),
            step_seconds,
            skipped: trained.skipped,
        };
        progress(Event::ClassifierEpoch(&e));
        if e.val_accuracy > best {
            best = e.val_accuracy;
            let w = model.pointnet.valid().to_weights(&s.model);
            atomic(&files.pointnet(), |p| pnlk::checkpoint::save_model(p, &w))?;
            atomic(&files.classifier(), |p| model.clone().into_record().save(p))?;
        }
        log.push(e);
        write_log(&files.log_csv(), &log)?;
    }
    Ok(log)
}
