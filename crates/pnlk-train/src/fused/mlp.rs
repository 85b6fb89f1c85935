//! The shared per-point MLP as trainable parameters, with reverse-mode differentiation for the
//! points that carry a gradient (the arg-max points of a max pool, or every point of an
//! average pool). BatchNorm is folded into each layer's affine map, as at inference.

use gemm::Parallelism;
use pnlk::model::kernels::relu;
use pnlk::model::{Layer, PointNetConfig, PointNetWeights};
use rayon::prelude::*;

/// Rows per block of the reverse pass: a block's activations stay in cache.
const BLOCK: usize = 512;
/// Groups of blocks run in parallel, each with its own gradients (a fixed number, so the sum
/// is the same on any number of threads).
const GROUPS: usize = 8;

/// `W` (`out × in`, row-major) and `b` of every layer, input first.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// The architecture (widths, pooling).
    pub config: PointNetConfig,
    /// Per layer, the weight `out × in` row-major.
    pub w: Vec<Vec<f32>>,
    /// Per layer, the bias.
    pub b: Vec<Vec<f32>>,
}

/// Gradients of a loss with respect to every parameter of an [`Mlp`], same layout.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpGrads {
    /// Weight gradients.
    pub w: Vec<Vec<f32>>,
    /// Bias gradients.
    pub b: Vec<Vec<f32>>,
}

impl MlpGrads {
    /// All zeros, shaped like `m`.
    pub fn zeros(m: &Mlp) -> Self {
        Self {
            w: m.w.iter().map(|v| vec![0.0; v.len()]).collect(),
            b: m.b.iter().map(|v| vec![0.0; v.len()]).collect(),
        }
    }

    /// The global L2 norm.
    pub fn norm(&self) -> f64 {
        self.w
            .iter()
            .chain(&self.b)
            .flat_map(|v| v.iter())
            .map(|&g| (g as f64) * (g as f64))
            .sum::<f64>()
            .sqrt()
    }

    /// Multiplies every gradient by `s`.
    pub fn scale(&mut self, s: f32) {
        for v in self.w.iter_mut().chain(self.b.iter_mut()) {
            v.iter_mut().for_each(|g| *g *= s);
        }
    }

    /// Adds `other` to these gradients.
    pub fn add(&mut self, other: &MlpGrads) {
        for (a, b) in self
            .w
            .iter_mut()
            .zip(&other.w)
            .chain(self.b.iter_mut().zip(&other.b))
        {
            add_to(a, b);
        }
    }

    /// Whether every gradient is finite.
    pub fn is_finite(&self) -> bool {
        self.w
            .iter()
            .chain(&self.b)
            .all(|v| v.iter().all(|g| g.is_finite()))
    }
}

impl Mlp {
    /// The BatchNorm-folded layers of a model.
    pub fn from_weights(weights: &PointNetWeights) -> Result<Self, pnlk::model::InvalidModel> {
        weights.validate()?;
        let (w, b) = weights.folded().into_iter().unzip();
        Ok(Self {
            config: weights.config.clone(),
            w,
            b,
        })
    }

    /// As a BatchNorm-free model for inference and saving.
    pub fn to_weights(&self) -> PointNetWeights {
        PointNetWeights {
            config: self.config.clone(),
            layers: self
                .w
                .iter()
                .zip(&self.b)
                .map(|(w, b)| Layer {
                    weight: w.clone(),
                    bias: b.clone(),
                    bn: None,
                })
                .collect(),
        }
    }

    fn dims(&self, l: usize) -> (usize, usize) {
        (self.config.widths[l], self.config.widths[l + 1])
    }

    /// The ReLU outputs of the first `layers` layers for `pts` (`rows × width` each), input
    /// first; the GEMMs run with `par`.
    fn activations(&self, pts: &[[f32; 3]], layers: usize, par: Parallelism) -> Vec<Vec<f32>> {
        let u = pts.len();
        let mut acts = vec![pts.iter().flatten().copied().collect::<Vec<f32>>()];
        for l in 0..layers {
            let (cin, cout) = self.dims(l);
            let mut z = vec![0f32; u * cout];
            for r in z.chunks_exact_mut(cout) {
                r.copy_from_slice(&self.b[l]);
            }
            // Z (u × cout) += A (u × cin) · Wᵀ (cin × cout).
            matmul(
                (u, cout, cin),
                Strided::rows(&mut z, cout),
                true,
                Strided::rows(&acts[l], cin),
                Strided::cols(&self.w[l], cin),
                par,
            );
            relu(&mut z);
            acts.push(z);
        }
        acts
    }

    /// Runs `block(b, grads)` for each block of [`BLOCK`] rows out of `u`, in parallel, and
    /// returns the point gradients of the blocks in order. Blocks are split into a fixed number
    /// of groups, each accumulating into its own gradients, and the groups are summed into
    /// `grads` in order, so the result does not depend on the number of threads.
    fn blockwise(
        &self,
        u: usize,
        grads: &mut MlpGrads,
        block: impl Fn(usize, &mut MlpGrads) -> Vec<[f32; 3]> + Sync,
    ) -> Vec<[f32; 3]> {
        let blocks = u.div_ceil(BLOCK);
        let per_group = blocks.div_ceil(GROUPS);
        let groups = blocks.div_ceil(per_group.max(1));
        let parts: Vec<(MlpGrads, Vec<[f32; 3]>)> = (0..groups)
            .into_par_iter()
            .map(|gi| {
                let mut g = MlpGrads::zeros(self);
                let mut points = Vec::new();
                for b in gi * per_group..((gi + 1) * per_group).min(blocks) {
                    points.extend(block(b, &mut g));
                }
                (g, points)
            })
            .collect();
        let mut points = Vec::with_capacity(u);
        for (g, p) in parts {
            grads.add(&g);
            points.extend(p);
        }
        points
    }

    /// Accumulates into `grads` the gradient of a loss whose derivative with respect to the
    /// last layer's ReLU outputs at `pts` is `grad_y` (`pts.len() × K`); returns the gradient
    /// with respect to each point when `want_points`.
    pub fn backward(
        &self,
        pts: &[[f32; 3]],
        grad_y: &[f32],
        grads: &mut MlpGrads,
        want_points: bool,
    ) -> Vec<[f32; 3]> {
        let n = self.w.len();
        let k = self.config.dim();
        self.blockwise(pts.len(), grads, |b, g| {
            let rows = b * BLOCK..((b + 1) * BLOCK).min(pts.len());
            let acts = self.activations(&pts[rows.clone()], n, Parallelism::None);
            let delta: Vec<f32> = grad_y[rows.start * k..rows.end * k]
                .iter()
                .zip(&acts[n])
                .map(|(&g, &a)| if a > 0.0 { g } else { 0.0 })
                .collect();
            self.backward_from(&acts, delta, n, g, want_points)
        })
    }

    /// [`Self::backward`] for a max pool, where each output channel takes its gradient from
    /// one point: `entries` are `(point, channel, gradient)` with the channel active (> 0) at
    /// that point. The last layer is done sparsely, as a handful of channels per point carry
    /// a gradient.
    pub fn backward_sparse(
        &self,
        pts: &[[f32; 3]],
        entries: &[(usize, usize, f32)],
        grads: &mut MlpGrads,
        want_points: bool,
    ) -> Vec<[f32; 3]> {
        let u = pts.len();
        let mut by_block: Vec<Vec<(usize, usize, f32)>> = vec![Vec::new(); u.div_ceil(BLOCK)];
        for &(r, c, g) in entries {
            by_block[r / BLOCK].push((r % BLOCK, c, g));
        }
        let n = self.w.len();
        let (cin, _) = self.dims(n - 1);
        self.blockwise(u, grads, |b, grads| {
            let pts = &pts[b * BLOCK..((b + 1) * BLOCK).min(u)];
            let acts = self.activations(pts, n - 1, Parallelism::None);
            let a = &acts[n - 1];
            let mut delta = vec![0f32; pts.len() * cin];
            for &(r, c, g) in &by_block[b] {
                sparse_row(
                    g,
                    &a[r * cin..(r + 1) * cin],
                    &self.w[n - 1][c * cin..(c + 1) * cin],
                    &mut grads.w[n - 1][c * cin..(c + 1) * cin],
                    &mut delta[r * cin..(r + 1) * cin],
                );
                grads.b[n - 1][c] += g;
            }
            if n == 1 {
                return if want_points {
                    delta.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
                } else {
                    Vec::new()
                };
            }
            relu_mask(&mut delta, a);
            self.backward_from(&acts, delta, n - 1, grads, want_points)
        })
    }

    /// The reverse pass from `delta`, the gradient at the pre-activations of layer
    /// `top − 1`, down through layers `top − 1 … 0`, for one block of rows.
    fn backward_from(
        &self,
        acts: &[Vec<f32>],
        mut delta: Vec<f32>,
        top: usize,
        grads: &mut MlpGrads,
        want_points: bool,
    ) -> Vec<[f32; 3]> {
        let u = acts[0].len() / 3;
        let mut points = Vec::new();
        for l in (0..top).rev() {
            let (cin, cout) = self.dims(l);
            // dW (cout × cin) += Δᵀ (cout × u) · A (u × cin).
            matmul(
                (cout, cin, u),
                Strided::rows(&mut grads.w[l], cin),
                true,
                Strided::cols(&delta, cout),
                Strided::rows(&acts[l], cin),
                Parallelism::None,
            );
            column_sums(&delta, &mut grads.b[l]);
            if l == 0 && !want_points {
                break;
            }
            // Δ_prev (u × cin) = Δ (u × cout) · W (cout × cin).
            let mut prev = vec![0f32; u * cin];
            matmul(
                (u, cin, cout),
                Strided::rows(&mut prev, cin),
                false,
                Strided::rows(&delta, cout),
                Strided::rows(&self.w[l], cin),
                Parallelism::None,
            );
            if l == 0 {
                points = prev.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
                break;
            }
            relu_mask(&mut prev, &acts[l]);
            delta = prev;
        }
        points
    }

    /// Data-dependent initialisation: scales and shifts each layer in turn so that its
    /// pre-activations over `pts` have zero mean and unit variance per channel, which is what
    /// BatchNorm does at the start of training.
    pub fn normalise_layers(&mut self, pts: &[[f32; 3]]) {
        for l in 0..self.w.len() {
            let (cin, cout) = self.dims(l);
            let acts = self.activations(pts, l, Parallelism::Rayon(0));
            let a = &acts[l];
            let u = pts.len().max(1) as f64;
            for o in 0..cout {
                let row = &self.w[l][o * cin..(o + 1) * cin];
                let (mut s, mut s2) = (0f64, 0f64);
                for x in a.chunks_exact(cin) {
                    let z: f64 = row
                        .iter()
                        .zip(x)
                        .map(|(&w, &v)| w as f64 * v as f64)
                        .sum::<f64>()
                        + self.b[l][o] as f64;
                    s += z;
                    s2 += z * z;
                }
                let mean = s / u;
                let sd = (s2 / u - mean * mean).max(0.0).sqrt().max(1e-6);
                for w in &mut self.w[l][o * cin..(o + 1) * cin] {
                    *w = (*w as f64 / sd) as f32;
                }
                self.b[l][o] = ((self.b[l][o] as f64 - mean) / sd) as f32;
            }
        }
    }
}

/// A matrix in a slice with its strides: `(row, column)` is at `row * row_stride + column * column_stride`.
struct Strided<T> {
    data: T,
    row_stride: usize,
    column_stride: usize,
}

impl<T> Strided<T> {
    /// A row-major matrix with rows `width` long.
    fn rows(data: T, width: usize) -> Self {
        Strided {
            data,
            row_stride: width,
            column_stride: 1,
        }
    }
    /// The transpose of a row-major matrix with rows `width` long.
    fn cols(data: T, width: usize) -> Self {
        Strided {
            data,
            row_stride: 1,
            column_stride: width,
        }
    }
}

impl<T: AsRef<[f32]>> Strided<T> {
    /// Whether a `rows × cols` matrix with these strides lies inside the slice.
    fn fits(&self, rows: usize, cols: usize) -> bool {
        rows == 0
            || cols == 0
            || (rows - 1) * self.row_stride + (cols - 1) * self.column_stride
                < self.data.as_ref().len()
    }
}

/// `dst (m × n) (+)= lhs (m × k) · rhs (k × n)` with gemm (`par`: on rayon's threads or this
/// one); with `accumulate` false the old content of `dst` is ignored. Panics if a matrix does
/// not fit its slice.
fn matmul(
    (m, n, k): (usize, usize, usize),
    dst: Strided<&mut [f32]>,
    accumulate: bool,
    lhs: Strided<&[f32]>,
    rhs: Strided<&[f32]>,
    par: Parallelism,
) {
    assert!(dst.fits(m, n) && lhs.fits(m, k) && rhs.fits(k, n));
    // SAFETY: the three matrices lie inside their slices (checked above) and `dst` is borrowed
    // mutably, so it does not overlap the others.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.data.as_mut_ptr(),
            dst.column_stride as isize,
            dst.row_stride as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.column_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.column_stride as isize,
            rhs.row_stride as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            par,
        )
    }
}

pnlk::simd_kernels! {
/// `dw += g·x` and `delta += g·w` over one row: a max-pooled channel's gradient at its point.
fn sparse_row(g: f32, x: &[f32], w: &[f32], dw: &mut [f32], delta: &mut [f32]) {
    for ((d, &xv), (dd, &wv)) in dw.iter_mut().zip(x).zip(delta.iter_mut().zip(w)) {
        *d += g * xv;
        *dd += g * wv;
    }
}

/// Zeroes the gradient where the ReLU output `a` is 0 (the unit was inactive).
fn relu_mask(delta: &mut [f32], a: &[f32]) {
    for (d, &x) in delta.iter_mut().zip(a) {
        *d = if x > 0.0 { *d } else { 0.0 };
    }
}

/// `sums[c] += Σ_r rows[r][c]` over rows of `sums.len()`.
fn column_sums(rows: &[f32], sums: &mut [f32]) {
    for r in rows.chunks_exact(sums.len()) {
        add_to(sums, r);
    }
}
}

/// `a += b` element-wise.
#[inline]
fn add_to(a: &mut [f32], b: &[f32]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}
