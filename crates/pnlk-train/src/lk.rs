//! The LK loop in burn, differentiable end to end (the Jacobian and the 6×6 solve included,
//! or the Jacobian detached as Revisited does), and the reference training loss.
//!
//! Training follows the reference: BatchNorm statistics are first updated by one train-mode
//! pass on each cloud, then the loop runs with the running statistics while gradients flow
//! through the whole unrolled loop.

use crate::pointnet::PointNet;
use crate::se3::{exp, inverse, transform, translation};
use burn::prelude::*;
use pnlk_geom::{Se3, Twist};

/// Settings of the differentiable loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainLkConfig {
    /// Updates per pair (no early stop in training).
    pub iterations: usize,
    /// The finite-difference step of the Jacobian.
    pub delta: f64,
    /// Stop gradients at J (PointNetLK Revisited) instead of through it (the original).
    pub detach_jacobian: bool,
    /// Update the BatchNorm running statistics with one train-mode pass per cloud first.
    pub update_batch_norm: bool,
}

impl Default for TrainLkConfig {
    fn default() -> Self {
        Self {
            iterations: 10,
            delta: 0.01,
            detach_jacobian: false,
            update_batch_norm: true,
        }
    }
}

/// The outcome of the loop on a batch.
pub struct LkOutput {
    /// `[B, 4, 4]`: maps each raw source onto its raw template.
    pub g: Tensor<3>,
    /// `[B, K]`: the feature residual of the last pass, `φ(g·q1) − φ(q0)`.
    pub residual: Tensor<2>,
}

/// The six backward-difference perturbations `exp(−δ·e_k)` as `[6, 4, 4]` constants.
fn perturbations(delta: f64, device: &Device) -> Tensor<3> {
    let mut v = Vec::with_capacity(96);
    for k in 0..6 {
        let mut e = Twist::zeros();
        e[k] = -delta;
        v.extend(Se3::exp(&e).to_rows().iter().flatten().map(|&x| x as f32));
    }
    Tensor::from_data(burn::tensor::TensorData::new(v, [6, 4, 4]), device)
}

/// Registers sources `p1` `[B, N, 3]` onto templates `p0` `[B, M, 3]`.
pub fn lk_forward(net: &PointNet, p0: Tensor<3>, p1: Tensor<3>, cfg: &TrainLkConfig) -> LkOutput {
    let [b, m, _] = p0.dims();
    let device = p0.device();
    let m0 = p0.clone().mean_dim(1); // [B, 1, 3]
    let m1 = p1.clone().mean_dim(1);
    let q0 = (p0 - m0.clone()).detach();
    let q1 = (p1 - m1.clone()).detach();
    if cfg.update_batch_norm {
        let _ = net.forward(q0.clone(), None);
        let _ = net.forward(q1.clone(), None);
    }
    let f0 = net.forward_running_stats(q0.clone(), None); // [B, K]
    let k = f0.dims()[1];
    // J: the six perturbed templates in one batch [6B, M, 3].
    let pert = perturbations(cfg.delta, &device); // [6, 4, 4]
    let g6 = pert
        .unsqueeze_dim::<4>(1)
        .expand([6, b, 4, 4])
        .reshape([6 * b, 4, 4]);
    let q6 = q0
        .clone()
        .unsqueeze_dim::<4>(0)
        .expand([6, b, m, 3])
        .reshape([6 * b, m, 3]);
    let f6 = net
        .forward_running_stats(transform(g6, q6), None)
        .reshape([6, b, k]);
    let j = (f0.clone().unsqueeze_dim::<3>(0) - f6).div_scalar(cfg.delta); // [6, B, K]
    let j = j.permute([1, 2, 0]); // [B, K, 6]
    let j = if cfg.detach_jacobian { j.detach() } else { j };
    let jt = j.clone().swap_dims(1, 2); // [B, 6, K]
    let pinv = inverse(jt.clone().matmul(j)).matmul(jt); // [B, 6, K]
    let mut g = Tensor::<2>::eye(4, &device)
        .unsqueeze_dim::<3>(0)
        .expand([b, 4, 4]);
    let mut r = Tensor::<2>::zeros([b, k], &device);
    for _ in 0..cfg.iterations {
        let f = net.forward_running_stats(transform(g.clone(), q1.clone()), None);
        r = f - f0.clone();
        let dx = pinv
            .clone()
            .matmul(r.clone().unsqueeze_dim::<3>(2))
            .reshape([b, 6])
            .neg();
        g = exp(dx).matmul(g);
    }
    let g = translation(m0.reshape([b, 3]))
        .matmul(g)
        .matmul(translation(m1.reshape([b, 3]).neg()));
    LkOutput { g, residual: r }
}

/// The reference loss: the feature residual `Σ r²` (or its mean per sample with
/// `normalise_features`) plus the batch mean of `‖G·igt − I‖²_F`; returns (total, feature
/// term, pose term).
pub fn lk_loss(
    out: &LkOutput,
    igt: Tensor<3>,
    normalise_features: bool,
) -> (Tensor<1>, Tensor<1>, Tensor<1>) {
    let [b, _, _] = igt.dims();
    let device = igt.device();
    let eye = Tensor::<2>::eye(4, &device)
        .unsqueeze_dim::<3>(0)
        .expand([b, 4, 4]);
    let d = out.g.clone().matmul(igt) - eye;
    let pose = (d.clone() * d).sum().div_scalar(b as f64);
    let r2 = out.residual.clone() * out.residual.clone();
    let feat = if normalise_features {
        r2.mean()
    } else {
        r2.sum()
    };
    (feat.clone() + pose.clone(), feat, pose)
}
