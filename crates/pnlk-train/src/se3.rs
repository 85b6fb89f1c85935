//! SE(3) on burn tensors, differentiable: hat, the exponential (Taylor series below θ = 0.01,
//! chosen by masks over a "safe" θ so no NaN gradient leaks), rigid transforms of point
//! batches, and a batched 6×6 inverse by Gauss–Jordan elimination (burn has no solve).

use burn::prelude::*;

/// `[B, 3] → [B, 3, 3]`: the skew matrices `[ω]×`.
pub fn hat(w: Tensor<2>) -> Tensor<3> {
    let [b, _] = w.dims();
    let c = |i: usize| w.clone().narrow(1, i, 1);
    let z = Tensor::<2>::zeros([b, 1], &w.device());
    Tensor::cat(
        vec![
            z.clone(),
            -c(2),
            c(1),
            c(2),
            z.clone(),
            -c(0),
            -c(1),
            c(0),
            z,
        ],
        1,
    )
    .reshape([b, 3, 3])
}

/// The coefficients `s1 = sin θ/θ`, `s2 = (1 − cos θ)/θ²`, `s3 = (θ − sin θ)/θ³` from `θ²`
/// (`[B, 1]`), with their Taylor series below θ = 0.01.
fn coefficients(theta2: Tensor<2>) -> [Tensor<2>; 3] {
    let small = theta2.clone().lower_elem(1e-4);
    let t2 = theta2.clone();
    let t4 = theta2.clone() * theta2.clone();
    let taylor = [
        t2.clone()
            .mul_scalar(-1.0 / 6.0)
            .add(t4.clone().mul_scalar(1.0 / 120.0))
            .add_scalar(1.0),
        t2.clone()
            .mul_scalar(-1.0 / 24.0)
            .add(t4.clone().mul_scalar(1.0 / 720.0))
            .add_scalar(0.5),
        t2.mul_scalar(-1.0 / 120.0)
            .add(t4.mul_scalar(1.0 / 5040.0))
            .add_scalar(1.0 / 6.0),
    ];
    // A θ that is never small, so the closed forms (and their gradients) stay finite where the
    // series is used instead.
    let safe2 = theta2.mask_fill(small.clone(), 1.0);
    let t = safe2.clone().sqrt();
    let (s, c) = (t.clone().sin(), t.clone().cos());
    let closed = [
        s.clone() / t.clone(),
        (c.neg().add_scalar(1.0)) / safe2.clone(),
        (t.clone() - s) / (safe2 * t),
    ];
    let [a, b, c3] = closed;
    let [ta, tb, tc] = taylor;
    [
        a.mask_where(small.clone(), ta),
        b.mask_where(small.clone(), tb),
        c3.mask_where(small, tc),
    ]
}

/// `[B, 6] → [B, 4, 4]`: the exponential of twists `(ω, v)`.
pub fn exp(xi: Tensor<2>) -> Tensor<3> {
    let [b, _] = xi.dims();
    let device = xi.device();
    let w = xi.clone().narrow(1, 0, 3);
    let v = xi.narrow(1, 3, 3);
    let theta2 = (w.clone() * w.clone()).sum_dim(1); // [B, 1]
    let [s1, s2, s3] = coefficients(theta2).map(|s| s.unsqueeze_dim::<3>(2)); // [B, 1, 1]
    let wh = hat(w);
    let wh2 = wh.clone().matmul(wh.clone());
    let eye = Tensor::<2>::eye(3, &device)
        .unsqueeze_dim::<3>(0)
        .expand([b, 3, 3]);
    let r = eye.clone() + wh.clone() * s1 + wh2.clone() * s2.clone();
    let vm = eye + wh * s2 + wh2 * s3;
    let t = vm.matmul(v.unsqueeze_dim::<3>(2)); // [B, 3, 1]
    let top = Tensor::cat(vec![r, t], 2); // [B, 3, 4]
    let bottom = Tensor::<2>::from_floats([[0.0, 0.0, 0.0, 1.0]], &device)
        .unsqueeze_dim::<3>(0)
        .expand([b, 1, 4]);
    Tensor::cat(vec![top, bottom], 1)
}

/// Applies `g` `[B, 4, 4]` to points `[B, N, 3]`: `p' = R·p + t`.
pub fn transform(g: Tensor<3>, p: Tensor<3>) -> Tensor<3> {
    let r = g.clone().narrow(1, 0, 3).narrow(2, 0, 3); // [B, 3, 3]
    let t = g.narrow(1, 0, 3).narrow(2, 3, 1).swap_dims(1, 2); // [B, 1, 3]
    p.matmul(r.swap_dims(1, 2)) + t
}

/// The translations `[B, 4, 4]` by `t` `[B, 3]`.
pub fn translation(t: Tensor<2>) -> Tensor<3> {
    let [b, _] = t.dims();
    let device = t.device();
    let eye = Tensor::<2>::eye(4, &device)
        .unsqueeze_dim::<3>(0)
        .expand([b, 4, 4]);
    let col = Tensor::cat(vec![t, Tensor::<2>::zeros([b, 1], &device)], 1).unsqueeze_dim::<3>(2); // [B, 4, 1]
    let pad = Tensor::<3>::zeros([b, 4, 3], &device);
    eye + Tensor::cat(vec![pad, col], 2)
}

/// The inverses of `[B, n, n]` matrices by Gauss–Jordan elimination without pivoting, for the
/// symmetric positive definite `JᵀJ` of the LK loop. Differentiable.
pub fn inverse(h: Tensor<3>) -> Tensor<3> {
    let [b, n, _] = h.dims();
    let device = h.device();
    let eye = Tensor::<2>::eye(n, &device)
        .unsqueeze_dim::<3>(0)
        .expand([b, n, n]);
    let mut aug = Tensor::cat(vec![h, eye], 2); // [B, n, 2n]
    for k in 0..n {
        let pivot_row = aug.clone().narrow(1, k, 1); // [B, 1, 2n]
        let pivot = pivot_row.clone().narrow(2, k, 1); // [B, 1, 1]
        let pivot_row = pivot_row / pivot;
        let factors = aug.clone().narrow(2, k, 1); // [B, n, 1]
        let eliminated = aug - factors * pivot_row.clone();
        let mut parts = Vec::with_capacity(3);
        if k > 0 {
            parts.push(eliminated.clone().narrow(1, 0, k));
        }
        parts.push(pivot_row);
        if k + 1 < n {
            parts.push(eliminated.narrow(1, k + 1, n - k - 1));
        }
        aug = Tensor::cat(parts, 1);
    }
    aug.narrow(2, n, n)
}
