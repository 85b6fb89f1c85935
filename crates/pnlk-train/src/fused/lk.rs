//! One training step of the LK loop on the fused CPU kernels, differentiated by hand: the
//! unrolled loop runs forward in batches (features from the fused path, the 6×6 algebra in
//! `f64`), then its reverse pass walks the updates back, through the Jacobian and its
//! pseudo-inverse unless they are detached, and back-propagates each feature gradient
//! through the MLP at the points that set it.

use super::mlp::{Mlp, MlpGrads};
use nalgebra::{DMatrix, DVector, Matrix4, Vector6};
use pnlk::model::{FusedPointNet, Pooling, Precision};
use pnlk_geom::{Se3, Twist};

/// One training pair: a template, a source, and `igt` with source = igt · template.
pub struct TrainPair<'a> {
    /// The template points.
    pub template: &'a [[f32; 3]],
    /// The source points.
    pub source: &'a [[f32; 3]],
    /// Template → source.
    pub igt: Se3,
}

/// ε in the norm pose term `√(‖·‖² + ε)`.
const POSE_NORM_EPS: f64 = 1e-8;

/// Settings of the differentiable loop and its loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepConfig {
    /// Unrolled updates per pair.
    pub iterations: usize,
    /// The Jacobian's finite-difference step.
    pub delta: f64,
    /// Stop gradients at J and its pseudo-inverse (Revisited).
    pub detach_jacobian: bool,
    /// The feature term as a mean over channels and pairs instead of the reference's sum.
    pub normalise_features: bool,
    /// The weight of the feature term (the reference: 1).
    pub feature_weight: f64,
    /// The weight of the translation part of the pose term (the reference: 1). The
    /// reference loss barely sees translation errors near the success threshold (0.01² next
    /// to a few degrees of rotation), so the network never learns to correct the centroid
    /// noise of independently sampled clouds; a larger weight makes it.
    pub translation_weight: f64,
    /// The pose term per pair as the Frobenius norm `‖G·igt − I‖` (the paper's loss) instead
    /// of its square (the reference code's): every pair's gradient then has the same size, so
    /// the small errors near the success threshold weigh as much as the gross failures.
    pub pose_norm: bool,
    /// The weight of a feature term at the truth, `φ(G_gt·source) − φ(template)` (scaled as
    /// the feature term is; 0: off). The reference's feature term is taken at the estimate.
    pub truth_feature_weight: f64,
}

/// The loss of a batch and its gradient.
pub struct StepOutput {
    /// Total loss, feature terms (at the estimate, and at the truth when weighted), pose term.
    pub loss: [f64; 3],
    /// d loss / d parameters.
    pub grads: MlpGrads,
    /// Each pair's estimate, source → template.
    pub estimates: Vec<Se3>,
}

fn m4(g: &Se3) -> Matrix4<f64> {
    g.to_matrix()
}

fn exp4(xi: &Vector6<f64>) -> Matrix4<f64> {
    Se3::exp(&Twist::from_column_slice(xi.as_slice())).to_matrix()
}

fn translation(t: [f64; 3]) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m[(0, 3)] = t[0];
    m[(1, 3)] = t[1];
    m[(2, 3)] = t[2];
    m
}

fn apply(g: &Matrix4<f64>, pts: &[[f32; 3]]) -> Vec<[f32; 3]> {
    pts.iter()
        .map(|p| {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            [0, 1, 2].map(|r| (g[(r, 0)] * x + g[(r, 1)] * y + g[(r, 2)] * z + g[(r, 3)]) as f32)
        })
        .collect()
}

fn centred(p: &[[f32; 3]]) -> (Vec<[f32; 3]>, [f64; 3]) {
    let n = p.len().max(1) as f64;
    let mut m = [0f64; 3];
    for q in p {
        for d in 0..3 {
            m[d] += q[d] as f64 / n;
        }
    }
    let q = p
        .iter()
        .map(|q| [0, 1, 2].map(|d| (q[d] as f64 - m[d]) as f32))
        .collect();
    (q, m)
}

/// `d⟨D, exp(ξ)⟩/dξ` by central differences in `f64` (exp is smooth; the step is far above
/// round-off and far below the curvature).
fn exp_vjp(xi: &Vector6<f64>, d: &Matrix4<f64>) -> Vector6<f64> {
    let h = 1e-6;
    let mut out = Vector6::zeros();
    for i in 0..6 {
        let (mut a, mut b) = (*xi, *xi);
        a[i] += h;
        b[i] -= h;
        out[i] = (exp4(&a) - exp4(&b)).component_mul(d).sum() / (2.0 * h);
    }
    out
}

/// Features of clouds, with the arg-max points for max pooling.
struct Features {
    f: Vec<f32>,
    arg: Option<Vec<u32>>,
}

fn features(net: &FusedPointNet, clouds: &[&[[f32; 3]]]) -> Features {
    match net.config().pooling {
        Pooling::Max => {
            let (f, a) = net.forward_argmax(clouds);
            Features { f, arg: Some(a) }
        }
        Pooling::Avg => Features {
            f: net.forward(clouds),
            arg: None,
        },
    }
}

/// Rows per MLP backward call (bounds the memory of the `rows × 1024` matrices).
const ROWS: usize = 16384;

/// Back-propagates the feature gradients `gf` (`clouds × K`) into `grads`; returns per cloud
/// the points that got a gradient and that gradient, when `want_points`.
fn backprop(
    mlp: &Mlp,
    clouds: &[&[[f32; 3]]],
    feats: &Features,
    gf: &[f64],
    grads: &mut MlpGrads,
    want_points: bool,
) -> Vec<Vec<(usize, [f32; 3])>> {
    let k = mlp.config.dim();
    let mut out = vec![Vec::new(); clouds.len()];
    let mut rows: Vec<(usize, usize)> = Vec::new();
    let mut finish = |rows: &mut Vec<(usize, usize)>, gp: Vec<[f32; 3]>| {
        if want_points {
            for (&(c, p), g) in rows.iter().zip(gp) {
                out[c].push((p, g));
            }
        }
        rows.clear();
    };
    match &feats.arg {
        // Max pooling: each active channel's gradient goes to its arg-max point.
        Some(arg) => {
            let mut entries: Vec<(usize, usize, f32)> = Vec::new();
            for c in 0..clouds.len() {
                let a = &arg[c * k..(c + 1) * k];
                let g = &gf[c * k..(c + 1) * k];
                let mut pts: Vec<u32> = (0..k)
                    .filter(|&ch| a[ch] != u32::MAX && g[ch] != 0.0)
                    .map(|ch| a[ch])
                    .collect();
                pts.sort_unstable();
                pts.dedup();
                let start = rows.len();
                rows.extend(pts.iter().map(|&p| (c, p as usize)));
                for ch in 0..k {
                    if a[ch] != u32::MAX && g[ch] != 0.0 {
                        let r = start + pts.binary_search(&a[ch]).unwrap_or(0);
                        entries.push((r, ch, g[ch] as f32));
                    }
                }
                if rows.len() >= ROWS || c + 1 == clouds.len() {
                    let pts: Vec<[f32; 3]> = rows.iter().map(|&(c, p)| clouds[c][p]).collect();
                    let gp = mlp.backward_sparse(&pts, &entries, grads, want_points);
                    finish(&mut rows, gp);
                    entries.clear();
                }
            }
        }
        // Average pooling: every point gets 1/N of the gradient.
        None => {
            let mut gy: Vec<f32> = Vec::new();
            for (c, cloud) in clouds.iter().enumerate() {
                let g = &gf[c * k..(c + 1) * k];
                let n = cloud.len() as f64;
                for p in 0..cloud.len() {
                    rows.push((c, p));
                    gy.extend(g.iter().map(|&v| (v / n) as f32));
                    let last = c + 1 == clouds.len() && p + 1 == cloud.len();
                    if rows.len() >= ROWS || last {
                        let pts: Vec<[f32; 3]> = rows.iter().map(|&(c, p)| clouds[c][p]).collect();
                        let gp = mlp.backward(&pts, &gy, grads, want_points);
                        finish(&mut rows, gp);
                        gy.clear();
                    }
                }
            }
        }
    }
    out
}

/// Why a training step could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    /// No pairs.
    #[error("an empty batch")]
    EmptyBatch,
    /// The parameters do not make a usable PointNet.
    #[error(transparent)]
    Model(#[from] pnlk::model::InvalidModel),
    /// `JᵀJ` of this pair is not positive definite.
    #[error("pair {0}: the Jacobian is singular (JᵀJ is not positive definite)")]
    SingularJacobian(usize),
}

/// The loss of a batch under the current parameters and its gradient.
pub fn lk_step(mlp: &Mlp, pairs: &[TrainPair], cfg: &StepConfig) -> Result<StepOutput, StepError> {
    let b = pairs.len();
    if b == 0 {
        return Err(StepError::EmptyBatch);
    }
    // f32: the reverse pass differentiates the f32 forward.
    let net = FusedPointNet::new(&mlp.to_weights())?.with_precision(Precision::F32);
    let k = mlp.config.dim();
    let (q0, m0): (Vec<_>, Vec<_>) = pairs.iter().map(|p| centred(p.template)).unzip();
    let (q1, m1): (Vec<_>, Vec<_>) = pairs.iter().map(|p| centred(p.source)).unzip();
    // The template features and the six perturbed templates (backward differences).
    let f0 = features(&net, &q0.iter().map(|v| v.as_slice()).collect::<Vec<_>>());
    let perts: Vec<Matrix4<f64>> = (0..6)
        .map(|i| {
            let mut e = Vector6::zeros();
            e[i] = -cfg.delta;
            exp4(&e)
        })
        .collect();
    let q6: Vec<Vec<[f32; 3]>> = (0..6)
        .flat_map(|i| q0.iter().map(move |q| (i, q)))
        .map(|(i, q)| apply(&perts[i], q))
        .collect();
    let q6r: Vec<&[[f32; 3]]> = q6.iter().map(|v| v.as_slice()).collect();
    let f6 = features(&net, &q6r);
    // Per pair: J (K × 6), A⁻¹ = (JᵀJ)⁻¹, P = A⁻¹Jᵀ.
    let mut jac = Vec::with_capacity(b);
    let mut ainv = Vec::with_capacity(b);
    let mut pinv = Vec::with_capacity(b);
    for p in 0..b {
        let j = DMatrix::from_fn(k, 6, |c, i| {
            (f0.f[p * k + c] as f64 - f6.f[(i * b + p) * k + c] as f64) / cfg.delta
        });
        let a = j.transpose() * &j;
        let ai = a
            .clone()
            .cholesky()
            .map(|c| c.inverse())
            .ok_or(StepError::SingularJacobian(p))?;
        pinv.push(&ai * j.transpose());
        ainv.push(ai);
        jac.push(j);
    }
    // Forward: g ← exp(−P·r)·g.
    let mut gs: Vec<Vec<Matrix4<f64>>> = vec![vec![Matrix4::identity(); b]];
    let mut xis: Vec<Vec<Vector6<f64>>> = Vec::new();
    let mut rs: Vec<Vec<DVector<f64>>> = Vec::new();
    let mut clouds: Vec<Vec<Vec<[f32; 3]>>> = Vec::new();
    let mut feats: Vec<Features> = Vec::new();
    for _ in 0..cfg.iterations {
        let g = gs.last().cloned().unwrap_or_default();
        let moved: Vec<Vec<[f32; 3]>> = (0..b).map(|p| apply(&g[p], &q1[p])).collect();
        let fk = features(
            &net,
            &moved.iter().map(|v| v.as_slice()).collect::<Vec<_>>(),
        );
        let mut xk = Vec::with_capacity(b);
        let mut rk = Vec::with_capacity(b);
        let mut gn = Vec::with_capacity(b);
        for p in 0..b {
            let r = DVector::from_fn(k, |c, _| fk.f[p * k + c] as f64 - f0.f[p * k + c] as f64);
            let x = -(&pinv[p] * &r);
            let x = Vector6::from_column_slice(x.as_slice());
            gn.push(exp4(&x) * g[p]);
            xk.push(x);
            rk.push(r);
        }
        gs.push(gn);
        xis.push(xk);
        rs.push(rk);
        clouds.push(moved);
        feats.push(fk);
    }
    // The loss.
    let last_g = gs.last().cloned().unwrap_or_default();
    let mut estimates = Vec::with_capacity(b);
    let mut pose = 0.0;
    let mut g_bar: Vec<Matrix4<f64>> = Vec::with_capacity(b);
    for p in 0..b {
        let t0 = translation(m0[p]);
        let t1 = translation(m1[p].map(|v| -v));
        let est = t0 * last_g[p] * t1;
        let igt = m4(&pairs[p].igt);
        let d = est * igt - Matrix4::identity();
        let mut dw = d;
        for r in 0..3 {
            dw[(r, 3)] *= cfg.translation_weight;
        }
        let squared = d.component_mul(&dw).sum();
        let est_bar = if cfg.pose_norm {
            // d/dd √(q + ε) = dw / √(q + ε); ε keeps an exact solution differentiable.
            let norm = (squared + POSE_NORM_EPS).sqrt();
            pose += norm / b as f64;
            dw * igt.transpose() * (1.0 / (norm * b as f64))
        } else {
            pose += squared / b as f64;
            dw * igt.transpose() * (2.0 / b as f64)
        };
        g_bar.push(t0.transpose() * est_bar * t1.transpose());
        estimates.push(Se3::from_matrix(&est).unwrap_or_else(|_| Se3::identity()));
    }
    // A feature term's weight, as a mean over channels and pairs where asked.
    let scaled = |w: f64| {
        if cfg.normalise_features {
            w / (b * k) as f64
        } else {
            w
        }
    };
    let feat_scale = scaled(cfg.feature_weight);
    let mut feat_loss = rs
        .last()
        .map(|r| r.iter().map(|v| v.norm_squared()).sum::<f64>() * feat_scale)
        .unwrap_or(0.0);
    let mut grads = MlpGrads::zeros(mlp);
    let mut f0_bar = vec![0f64; b * k];
    if cfg.truth_feature_weight > 0.0 {
        // The centred source at the truth: t0 · g · t1 = igt⁻¹.
        let truth_scale = scaled(cfg.truth_feature_weight);
        let at_truth: Vec<Vec<[f32; 3]>> = (0..b)
            .map(|p| {
                let g = translation(m0[p].map(|v| -v))
                    * m4(&pairs[p].igt.inverse())
                    * translation(m1[p]);
                apply(&g, &q1[p])
            })
            .collect();
        let refs: Vec<&[[f32; 3]]> = at_truth.iter().map(|v| v.as_slice()).collect();
        let ft = features(&net, &refs);
        let mut ft_bar = vec![0f64; b * k];
        for i in 0..b * k {
            let r = ft.f[i] as f64 - f0.f[i] as f64;
            feat_loss += r * r * truth_scale;
            ft_bar[i] = 2.0 * truth_scale * r;
            f0_bar[i] -= ft_bar[i];
        }
        backprop(mlp, &refs, &ft, &ft_bar, &mut grads, false);
    }
    // Reverse.
    let mut p_bar: Vec<DMatrix<f64>> = vec![DMatrix::zeros(6, k); b];
    for it in (0..cfg.iterations).rev() {
        let mut fk_bar = vec![0f64; b * k];
        for p in 0..b {
            let e = exp4(&xis[it][p]);
            let d_e = g_bar[p] * gs[it][p].transpose();
            g_bar[p] = e.transpose() * g_bar[p];
            let x_bar = exp_vjp(&xis[it][p], &d_e);
            let x_bar = DVector::from_column_slice(x_bar.as_slice());
            let mut r_bar = -(pinv[p].transpose() * &x_bar);
            if it + 1 == cfg.iterations {
                r_bar += &rs[it][p] * (2.0 * feat_scale);
            }
            if !cfg.detach_jacobian {
                p_bar[p] -= &x_bar * rs[it][p].transpose();
            }
            for c in 0..k {
                fk_bar[p * k + c] = r_bar[c];
                f0_bar[p * k + c] -= r_bar[c];
            }
        }
        let refs: Vec<&[[f32; 3]]> = clouds[it].iter().map(|v| v.as_slice()).collect();
        let want_points = it > 0;
        let pts_bar = backprop(mlp, &refs, &feats[it], &fk_bar, &mut grads, want_points);
        if want_points {
            // The moved source is g·q1: its gradient flows into g.
            for p in 0..b {
                for &(i, gp) in &pts_bar[p] {
                    let q = q1[p][i];
                    for r in 0..3 {
                        for c in 0..3 {
                            g_bar[p][(r, c)] += gp[r] as f64 * q[c] as f64;
                        }
                        g_bar[p][(r, 3)] += gp[r] as f64;
                    }
                }
            }
        }
    }
    // Through P = A⁻¹Jᵀ into J, then into the template features.
    let mut f6_bar = vec![0f64; 6 * b * k];
    if !cfg.detach_jacobian {
        for p in 0..b {
            let j = &jac[p];
            let ai = &ainv[p];
            let m = ai * (&p_bar[p] * j).transpose() * ai;
            let j_bar = p_bar[p].transpose() * ai - j * (&m + m.transpose());
            for c in 0..k {
                for i in 0..6 {
                    let v = j_bar[(c, i)] / cfg.delta;
                    f0_bar[p * k + c] += v;
                    f6_bar[(i * b + p) * k + c] -= v;
                }
            }
        }
        backprop(mlp, &q6r, &f6, &f6_bar, &mut grads, false);
    }
    let q0r: Vec<&[[f32; 3]]> = q0.iter().map(|v| v.as_slice()).collect();
    backprop(mlp, &q0r, &f0, &f0_bar, &mut grads, false);
    Ok(StepOutput {
        loss: [pose + feat_loss, feat_loss, pose],
        grads,
        estimates,
    })
}
