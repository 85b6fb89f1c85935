//! The PointNet φ as a burn module: shared per-point layers (Linear + BatchNorm + ReLU on the
//! points as rows), then max or average pooling, with an optional validity mask applied before
//! pooling.

use burn::module::{Param, RunningState};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::TensorData;
use burn::tensor::activation::relu;
use pnlk::model::{
    BatchNorm as BnWeights, FeatureExtractor, InvalidModel, Layer, PointNetConfig, PointNetWeights,
    Pooling, transpose,
};

/// Describes a burn PointNet.
#[derive(Config, Debug)]
pub struct PointNetModelConfig {
    /// Layer widths, starting with the 3 input coordinates.
    #[config(default = "vec![3, 64, 64, 64, 128, 1024]")]
    pub widths: Vec<usize>,
    /// Max or average pooling.
    #[config(default = "Pooling::Max")]
    pub pooling: Pooling,
    /// BatchNorm epsilon.
    #[config(default = 1e-5)]
    pub bn_eps: f64,
    /// BatchNorm momentum of the running statistics.
    #[config(default = 0.1)]
    pub bn_momentum: f64,
}

impl PointNetModelConfig {
    /// The same architecture as pnlk's inference config.
    pub fn from_pnlk(c: &PointNetConfig) -> Self {
        Self::new()
            .with_widths(c.widths.clone())
            .with_pooling(c.pooling)
            .with_bn_eps(c.bn_eps)
    }

    /// pnlk's inference config of this architecture.
    pub fn to_pnlk(&self) -> PointNetConfig {
        PointNetConfig {
            widths: self.widths.clone(),
            pooling: self.pooling,
            bn_eps: self.bn_eps,
        }
    }

    /// A freshly initialised model on `device`.
    pub fn init(&self, device: &Device) -> PointNet {
        let layers = self
            .widths
            .windows(2)
            .map(|w| LinearConfig::new(w[0], w[1]).init(device))
            .collect();
        let norms = self.widths[1..]
            .iter()
            .map(|&c| {
                BatchNormConfig::new(c)
                    .with_epsilon(self.bn_eps)
                    .with_momentum(self.bn_momentum)
                    .init(device)
            })
            .collect();
        PointNet {
            layers,
            norms,
            pooling: self.pooling,
        }
    }
}

/// PointNet φ in burn.
#[derive(Module, Debug)]
pub struct PointNet {
    /// The per-point affine maps (weights `[in, out]`).
    pub layers: Vec<Linear>,
    /// The BatchNorm after each.
    pub norms: Vec<BatchNorm>,
    /// The pooling over points.
    #[module(skip)]
    pub pooling: Pooling,
}

fn tensor1(v: &[f32], device: &Device) -> Tensor<1> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), device)
}

fn to_vec(t: Tensor<1>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

impl PointNet {
    /// Per-point features channels first, `[B, K, N]`, of clouds `[B, N, 3]`. Each layer is a
    /// batched `W·X` on `[B, C, N]` (no reshapes of the large activations), BatchNorm over
    /// batch and points; with `running_stats` BatchNorm uses its running statistics even where
    /// gradients are recorded (the LK loop's "eval mode" in training; gradients still reach the
    /// weights, γ and β), otherwise it follows the device and the training flag.
    fn channels_first(&self, points: Tensor<3>, running_stats: bool) -> Tensor<3> {
        let [b, _, _] = points.dims();
        let mut h = points.swap_dims(1, 2); // [B, 3, N]
        for (l, bn) in self.layers.iter().zip(&self.norms) {
            let [cin, cout] = l.weight.dims();
            let w = l
                .weight
                .val()
                .transpose()
                .unsqueeze_dim::<3>(0)
                .expand([b, cout, cin]);
            let mut z = w.matmul(h); // [B, out, N]
            if let Some(bias) = &l.bias {
                z = z + bias.val().reshape([1, cout, 1]);
            }
            let z = if running_stats {
                let mean = bn.running_mean.value().detach();
                let var = bn.running_var.value().detach();
                burn::tensor::module::batch_norm(
                    z,
                    bn.gamma.val(),
                    bn.beta.val(),
                    mean,
                    var,
                    bn.epsilon,
                )
            } else {
                bn.forward(z)
            };
            h = relu(z);
        }
        h
    }

    /// Per-point features `[B, N, K]` of clouds `[B, N, 3]`.
    pub fn per_point(&self, points: Tensor<3>) -> Tensor<3> {
        self.channels_first(points, false).swap_dims(1, 2)
    }

    /// Global features with BatchNorm on its running statistics even where gradients are
    /// recorded (see [`PointNet::forward`]).
    pub fn forward_running_stats(&self, points: Tensor<3>, mask: Option<Tensor<2>>) -> Tensor<2> {
        let h = self.channels_first(points, true);
        self.pool(h, mask)
    }

    /// Global features `[B, K]` of clouds `[B, N, 3]`; `mask` `[B, N]` (1 valid, 0 not) keeps
    /// invalid points out of the pooling. On an autodiff device with training enabled,
    /// BatchNorm uses the batch statistics and updates its running ones.
    pub fn forward(&self, points: Tensor<3>, mask: Option<Tensor<2>>) -> Tensor<2> {
        let h = self.channels_first(points, false);
        self.pool(h, mask)
    }

    /// Pools features `[B, K, N]` over the points (the last dimension) into `[B, K]`.
    fn pool(&self, h: Tensor<3>, mask: Option<Tensor<2>>) -> Tensor<2> {
        let [b, k, n] = h.dims();
        let pooled = match (self.pooling, mask) {
            // Features are ≥ 0 after ReLU, so zeroing invalid points leaves the maximum of the
            // valid ones (a cloud with no valid point pools to 0).
            (Pooling::Max, Some(m)) => (h * m.unsqueeze_dim::<3>(1)).max_dim(2),
            (Pooling::Max, None) => h.max_dim(2),
            (Pooling::Avg, Some(m)) => {
                let count = m.clone().sum_dim(1).clamp_min(1.0).unsqueeze_dim::<3>(1);
                (h * m.unsqueeze_dim::<3>(1)).sum_dim(2) / count
            }
            (Pooling::Avg, None) => h.sum_dim(2) / (n as f64),
        };
        pooled.reshape([b, k])
    }

    /// A model holding `w` (BatchNorm statistics included) on `device`.
    pub fn from_weights(w: &PointNetWeights, device: &Device) -> Result<Self, InvalidModel> {
        w.validate()?;
        let cfg = PointNetModelConfig::from_pnlk(&w.config);
        let mut model = cfg.init(device);
        for (i, l) in w.layers.iter().enumerate() {
            let (cin, cout) = (w.config.widths[i], w.config.widths[i + 1]);
            let wt = transpose(&l.weight, cout, cin);
            model.layers[i].weight =
                Param::from_tensor(Tensor::from_data(TensorData::new(wt, [cin, cout]), device));
            model.layers[i].bias = Some(Param::from_tensor(tensor1(&l.bias, device)));
            let bn = &mut model.norms[i];
            match &l.bn {
                Some(b) => {
                    bn.gamma = Param::from_tensor(tensor1(&b.gamma, device));
                    bn.beta = Param::from_tensor(tensor1(&b.beta, device));
                    bn.running_mean = RunningState::new(tensor1(&b.mean, device));
                    bn.running_var = RunningState::new(tensor1(&b.var, device));
                }
                None => {
                    return Err(InvalidModel(format!(
                        "layer {}: the burn model needs BatchNorm parameters",
                        i + 1
                    )));
                }
            }
        }
        Ok(model)
    }

    /// The weights in pnlk's plain form (to save, or to run on the fused CPU path).
    pub fn to_weights(&self, config: &PointNetModelConfig) -> PointNetWeights {
        let layers = self
            .layers
            .iter()
            .zip(&self.norms)
            .map(|(l, bn)| {
                let [cin, cout] = l.weight.dims();
                let wt = l
                    .weight
                    .val()
                    .into_data()
                    .try_to_vec::<f32>()
                    .unwrap_or_default();
                let weight = transpose(&wt, cin, cout);
                Layer {
                    weight,
                    bias: l
                        .bias
                        .as_ref()
                        .map(|b| to_vec(b.val()))
                        .unwrap_or_else(|| vec![0.0; cout]),
                    bn: Some(BnWeights {
                        gamma: to_vec(bn.gamma.val()),
                        beta: to_vec(bn.beta.val()),
                        mean: to_vec(bn.running_mean.value()),
                        var: to_vec(bn.running_var.value()),
                    }),
                }
            })
            .collect();
        PointNetWeights {
            config: config.to_pnlk(),
            layers,
        }
    }
}

/// A burn PointNet on a device, as a [`FeatureExtractor`] for the LK loop (inference:
/// BatchNorm uses its running statistics).
pub struct BurnFeatures {
    /// The model.
    pub model: PointNet,
    /// Where it runs.
    pub device: Device,
}

impl FeatureExtractor for BurnFeatures {
    fn pooling(&self) -> Pooling {
        self.model.pooling
    }

    fn dim(&self) -> usize {
        self.model
            .layers
            .last()
            .map(|l| l.weight.dims()[1])
            .unwrap_or(0)
    }

    fn features(&self, clouds: &[&[[f32; 3]]]) -> Vec<f32> {
        let mut out = Vec::with_capacity(clouds.len() * self.dim());
        for c in clouds {
            let flat: Vec<f32> = c.iter().flatten().copied().collect();
            let x = Tensor::<3>::from_data(TensorData::new(flat, [1, c.len(), 3]), &self.device);
            out.extend(
                self.model
                    .forward(x, None)
                    .into_data()
                    .try_to_vec::<f32>()
                    .unwrap_or_default(),
            );
        }
        out
    }
}
