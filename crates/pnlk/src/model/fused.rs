//! The fused CPU inference path for φ.
//!
//! BatchNorm is folded into the weights; points go through all layers in tiles that stay in
//! cache; the layers are GEMMs (the `gemm` crate, which picks AVX-512/AVX2 kernels at run time)
//! with the bias pre-filled; ReLU and the pooling of the last layer are fused into one pass over
//! a tile, so no N×1024 matrix ever exists and memory does not grow with N. Tiles run in
//! parallel (rayon); the partition depends only on N, so results do not depend on the number
//! of threads.

use super::bf16::PackedBf16;
use super::{FeatureExtractor, PointNetConfig, PointNetWeights, Pooling, kernels};
use gemm::Parallelism;
use rayon::prelude::*;

/// Points per tile.
const TILE: usize = 128;
/// Output channels of the last layer computed at once.
const CHUNK: usize = 256;

#[derive(Clone)]
struct Dense {
    cin: usize,
    cout: usize,
    /// `cin × cout`, row-major: the transposed weight, so `Y = X·Wt`.
    wt: Vec<f32>,
    bias: Vec<f32>,
}

/// How a forward multiplies in the last layer (the other layers are always f32).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    /// f32 throughout: the reference's arithmetic (the parity tests hold it to 1e-6).
    F32,
    /// The last layer's inputs and weights rounded to bf16, products summed in f32
    /// (`model::bf16`), about twice as fast; only where the CPU has AVX512-BF16.
    Bf16,
}

impl Precision {
    /// The fastest this CPU runs: bf16 where it has AVX512-BF16, else f32.
    pub fn fastest() -> Self {
        if super::bf16::supported() {
            Precision::Bf16
        } else {
            Precision::F32
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        }
    }
}

/// The precision a user asks for (the CLI's `--precision`, Python's `precision=`): `auto` is
/// [`Precision::fastest`].
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    strum::Display,
    strum::EnumString,
    strum::VariantNames,
)]
#[strum(serialize_all = "lowercase")]
pub enum PrecisionSetting {
    #[default]
    Auto,
    F32,
    Bf16,
}

/// bf16 asked for on a CPU without AVX512-BF16.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("bf16: this CPU has no AVX512-BF16 (ask for auto or f32)")]
pub struct Bf16Unsupported;

impl PrecisionSetting {
    /// The precision this asks for on this CPU.
    pub fn resolve(self) -> Result<Precision, Bf16Unsupported> {
        match self {
            PrecisionSetting::Auto => Ok(Precision::fastest()),
            PrecisionSetting::F32 => Ok(Precision::F32),
            PrecisionSetting::Bf16 if super::bf16::supported() => Ok(Precision::Bf16),
            PrecisionSetting::Bf16 => Err(Bf16Unsupported),
        }
    }
}

/// PointNet φ evaluated by the fused CPU kernels (inference only, BatchNorm in eval mode).
#[derive(Clone)]
pub struct FusedPointNet {
    config: PointNetConfig,
    layers: Vec<Dense>,
    max_hidden: usize,
    /// The last layer in bf16, where [`Precision::Bf16`] is in use (max pooling only).
    last_bf16: Option<PackedBf16>,
}

struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
    colmax: Vec<f32>,
    packed: Vec<u32>,
}

impl FusedPointNet {
    /// Folds BatchNorm and lays the weights out for the kernels.
    pub fn new(w: &PointNetWeights) -> Result<Self, super::InvalidModel> {
        w.validate()?;
        let widths = &w.config.widths;
        let layers: Vec<Dense> = w
            .folded()
            .into_iter()
            .enumerate()
            .map(|(i, (wo, b))| {
                let (cin, cout) = (widths[i], widths[i + 1]);
                let wt = super::transpose(&wo, cout, cin);
                Dense {
                    cin,
                    cout,
                    wt,
                    bias: b,
                }
            })
            .collect();
        let max_hidden = widths[1..widths.len() - 1]
            .iter()
            .copied()
            .max()
            .unwrap_or(1);
        Ok(Self {
            config: w.config.clone(),
            layers,
            max_hidden,
            last_bf16: None,
        }
        .with_precision(Precision::fastest()))
    }

    /// The same network computing in `precision` (f32 where bf16 is asked for on a CPU
    /// without AVX512-BF16, or for an average-pooling model: see [`Self::precision`]).
    pub fn with_precision(mut self, precision: Precision) -> Self {
        let last = self.layers.last().expect("at least one layer");
        self.last_bf16 = (precision == Precision::Bf16
            && super::bf16::supported()
            && self.config.pooling == Pooling::Max
            && self.layers.len() > 1)
            .then(|| PackedBf16::new(&last.wt, last.cin, last.cout));
        self
    }

    /// The precision a forward computes in.
    pub fn precision(&self) -> Precision {
        if self.last_bf16.is_some() {
            Precision::Bf16
        } else {
            Precision::F32
        }
    }

    /// Loads a model file (pnlk's own, or a reference checkpoint with max pooling) and
    /// prepares it for inference.
    pub fn load(path: &std::path::Path) -> Result<Self, crate::checkpoint::CheckpointError> {
        let m = crate::checkpoint::load_model(path, &PointNetConfig::default())?;
        Self::new(&m.weights).map_err(|e| crate::checkpoint::CheckpointError::Format(e.0))
    }

    /// The architecture.
    pub fn config(&self) -> &PointNetConfig {
        &self.config
    }

    /// Runs `f` with this thread's scratch buffers, grown to this model's sizes. The buffers
    /// live as long as the thread, so a forward allocates nothing per tile (fresh pages per
    /// call cost more than the arithmetic of a small tile).
    fn with_scratch<R>(&self, f: impl FnOnce(&mut Scratch) -> R) -> R {
        thread_local! {
            static SCRATCH: std::cell::RefCell<Scratch> =
                const { std::cell::RefCell::new(Scratch { a: Vec::new(), b: Vec::new(), c: Vec::new(), colmax: Vec::new(), packed: Vec::new() }) };
        }
        SCRATCH.with(|cell| {
            let mut guard = cell.borrow_mut();
            let s = &mut *guard;
            let h = TILE * self.max_hidden.max(3);
            for (buf, n) in [
                (&mut s.a, h),
                (&mut s.b, h),
                (&mut s.c, TILE * CHUNK),
                (
                    &mut s.colmax,
                    CHUNK.max(self.last_bf16.as_ref().map_or(0, |p| p.padded_cout())),
                ),
            ] {
                if buf.len() < n {
                    buf.resize(n, 0.0);
                }
            }
            if let Some(p) = &self.last_bf16
                && s.packed.len() < TILE * p.pairs()
            {
                s.packed.resize(TILE * p.pairs(), 0);
            }
            f(s)
        })
    }

    /// Runs one tile of points through every layer and pools it into `acc` (max: the running
    /// maximum, starting from 0 as ReLU outputs are ≥ 0; avg: the sum).
    fn tile(&self, pts: &[[f32; 3]], s: &mut Scratch, acc: &mut [f32]) {
        self.tile_arg(pts, s, acc, None)
    }

    /// [`Self::tile`], also tracking (max pooling) the index of the point that sets each
    /// channel: `arg` holds `base + i` for point `i` of the tile, or `u32::MAX` where the
    /// channel is 0 (ReLU inactive at every point).
    fn tile_arg(
        &self,
        pts: &[[f32; 3]],
        s: &mut Scratch,
        acc: &mut [f32],
        mut arg: Option<(&mut [u32], u32)>,
    ) {
        let t = pts.len();
        let n_layers = self.layers.len();
        let first = &self.layers[0];
        // Layer 1 (3 inputs): a direct loop is faster than a GEMM of depth 3.
        if n_layers == 1 {
            let c = first.cout;
            let no_bias = vec![0f32; c];
            for (i, p) in pts.iter().enumerate() {
                let row = &mut s.c[..c];
                kernels::first_layer(std::slice::from_ref(p), &first.wt, &first.bias, row, false);
                match arg.as_mut() {
                    Some((arg, base)) if self.config.pooling == Pooling::Max => {
                        kernels::argmax_rows(row, &no_bias, acc, arg, *base + i as u32)
                    }
                    _ => kernels::pool_rows(row, self.config.pooling, acc),
                }
            }
            return;
        }
        let c1 = first.cout;
        kernels::first_layer(pts, &first.wt, &first.bias, &mut s.a[..t * c1], true);
        // Hidden layers: X (t × cin) · Wt (cin × cout) + bias, ReLU.
        for l in &self.layers[1..n_layers - 1] {
            let (x, y) = (&s.a[..t * l.cin], &mut s.b[..t * l.cout]);
            for r in y.chunks_exact_mut(l.cout) {
                r.copy_from_slice(&l.bias);
            }
            unsafe {
                gemm_rows(
                    t,
                    l.cout,
                    l.cin,
                    y.as_mut_ptr(),
                    l.cout,
                    x.as_ptr(),
                    l.cin,
                    l.wt.as_ptr(),
                    l.cout,
                    true,
                )
            };
            kernels::relu(y);
            std::mem::swap(&mut s.a, &mut s.b);
        }
        // Last layer, in chunks of output channels, with ReLU and pooling fused.
        let l = &self.layers[n_layers - 1];
        let x = &s.a[..t * l.cin];
        if let (Some(p), None) = (&self.last_bf16, arg.as_ref()) {
            let xp = &mut s.packed[..t * p.pairs()];
            p.pack_inputs(x, l.cin, xp);
            let m = &mut s.colmax[..p.padded_cout()];
            m.fill(f32::NEG_INFINITY);
            p.max_rows(xp, m);
            for ((a, v), b) in acc.iter_mut().zip(m.iter()).zip(&l.bias) {
                *a = a.max(v + b);
            }
            return;
        }
        let mut c0 = 0;
        while c0 < l.cout {
            let w = CHUNK.min(l.cout - c0);
            let y = &mut s.c[..t * w];
            let bias = &l.bias[c0..c0 + w];
            // Max pooling: max over points of (v + b) is (max over points of v) + b, so the
            // bias is added once per channel after the pooling, not to every point.
            let max_pool = self.config.pooling == Pooling::Max;
            if !max_pool {
                for r in y.chunks_exact_mut(w) {
                    r.copy_from_slice(bias);
                }
            }
            unsafe {
                gemm_rows(
                    t,
                    w,
                    l.cin,
                    y.as_mut_ptr(),
                    w,
                    x.as_ptr(),
                    l.cin,
                    l.wt.as_ptr().add(c0),
                    l.cout,
                    !max_pool,
                )
            };
            let out = &mut acc[c0..c0 + w];
            if let (true, Some((arg, base))) = (max_pool, arg.as_mut()) {
                kernels::argmax_rows(y, bias, out, &mut arg[c0..c0 + w], *base);
            } else if max_pool {
                kernels::max_rows(y, bias, &mut s.colmax, out);
            } else {
                kernels::pool_rows(y, self.config.pooling, out);
            }
            c0 += w;
        }
    }

    /// Runs `f(points, index of the first, scratch)` on every tile of every cloud, in
    /// parallel; returns each tile's cloud and result, cloud by cloud, tile by tile.
    fn map_tiles<T: Send>(
        &self,
        clouds: &[&[[f32; 3]]],
        f: impl Fn(&[[f32; 3]], usize, &mut Scratch) -> T + Sync,
    ) -> Vec<(usize, T)> {
        let items: Vec<(usize, usize)> = clouds
            .iter()
            .enumerate()
            .flat_map(|(ci, c)| (0..c.len()).step_by(TILE).map(move |lo| (ci, lo)))
            .collect();
        items
            .par_iter()
            .map(|&(ci, lo)| {
                let pts = &clouds[ci][lo..(lo + TILE).min(clouds[ci].len())];
                (ci, self.with_scratch(|s| f(pts, lo, s)))
            })
            .collect()
    }

    /// Features of many clouds at once (all their tiles in parallel).
    pub fn forward(&self, clouds: &[&[[f32; 3]]]) -> Vec<f32> {
        let k = self.config.dim();
        let partial = self.map_tiles(clouds, |pts, _, s| {
            let mut acc = vec![0f32; k];
            self.tile(pts, s, &mut acc);
            acc
        });
        let mut out = vec![0f32; clouds.len() * k];
        match self.config.pooling {
            Pooling::Max => {
                for (ci, p) in &partial {
                    for (o, v) in out[ci * k..(ci + 1) * k].iter_mut().zip(p) {
                        *o = o.max(*v);
                    }
                }
            }
            Pooling::Avg => {
                // Each tile holds its points' sum; the mean in f64 over the whole cloud.
                let mut sums = vec![0f64; clouds.len() * k];
                for (ci, p) in &partial {
                    for (s, v) in sums[ci * k..(ci + 1) * k].iter_mut().zip(p) {
                        *s += *v as f64;
                    }
                }
                for (ci, c) in clouds.iter().enumerate() {
                    let n = c.len().max(1) as f64;
                    for (o, s) in out[ci * k..(ci + 1) * k].iter_mut().zip(&sums[ci * k..]) {
                        *o = (s / n) as f32;
                    }
                }
            }
        }
        out
    }
}

impl FusedPointNet {
    /// The values and tangents (forward-mode differentiation) of `pts` at the input of the
    /// last layer: `(h, t)`, h `pts.len() × cin`, t `3·pts.len() × cin`, row `3i + d` the
    /// derivative of point i's values along axis d. The tangents go through the same GEMMs
    /// as the values, masked by the ReLUs the values switch on: three rows per point where
    /// finite differences would need six forwards of the whole cloud. The last layer is left
    /// to the caller, which needs only the channels each point sets (a full 1024-wide tangent
    /// GEMM cost about a forward, and its fresh memory, cleared by the OS on first touch, as
    /// much again in a one-shot `pnlk register`).
    fn hidden_tangents(&self, pts: &[[f32; 3]]) -> (Vec<f32>, Vec<f32>) {
        let m = pts.len();
        let width = self.max_hidden.max(3);
        // Two buffers each for values and tangents, swapped layer by layer (one allocation
        // each, not one per layer: fresh memory is what a one-shot run pays for).
        let mut h = vec![0f32; m * width];
        let mut z = vec![0f32; m * width];
        let mut t = vec![0f32; 3 * m * width];
        let mut tz = vec![0f32; 3 * m * width];
        for (i, p) in pts.iter().enumerate() {
            h[3 * i..3 * i + 3].copy_from_slice(p);
            for d in 0..3 {
                t[(3 * i + d) * 3 + d] = 1.0;
            }
        }
        let mut cin = 3;
        for l in &self.layers[..self.layers.len() - 1] {
            debug_assert_eq!(l.cin, cin);
            let cout = l.cout;
            for row in z[..m * cout].chunks_exact_mut(cout) {
                row.copy_from_slice(&l.bias);
            }
            // SAFETY: z is m × cout, h m × cin, tz 3m × cout, t 3m × cin, wt cin × cout,
            // all row-major and densely packed within buffers of m·width and 3m·width.
            unsafe {
                gemm_rows(
                    m,
                    cout,
                    cin,
                    z.as_mut_ptr(),
                    cout,
                    h.as_ptr(),
                    cin,
                    l.wt.as_ptr(),
                    cout,
                    true,
                );
                gemm_rows(
                    3 * m,
                    cout,
                    cin,
                    tz.as_mut_ptr(),
                    cout,
                    t.as_ptr(),
                    cin,
                    l.wt.as_ptr(),
                    cout,
                    false,
                );
            }
            for i in 0..m {
                for o in 0..cout {
                    if z[i * cout + o] <= 0.0 {
                        z[i * cout + o] = 0.0;
                        for d in 0..3 {
                            tz[(3 * i + d) * cout + o] = 0.0;
                        }
                    }
                }
            }
            std::mem::swap(&mut h, &mut z);
            std::mem::swap(&mut t, &mut tz);
            cin = cout;
        }
        h.truncate(m * cin);
        t.truncate(3 * m * cin);
        (h, t)
    }

    /// Channel `c` of the last layer at the point whose hidden values are `h` (cin) and
    /// tangents `t` (3 × cin): its tangent along x, y and z, zero where its ReLU is off.
    fn last_tangent(&self, c: usize, h: &[f32], t: &[f32]) -> [f64; 3] {
        let l = self.layers.last().expect("at least one layer");
        let col = |x: &[f32]| -> f64 {
            x.iter()
                .enumerate()
                .map(|(i, &v)| v as f64 * l.wt[i * l.cout + c] as f64)
                .sum()
        };
        if l.bias[c] as f64 + col(h) <= 0.0 {
            return [0.0; 3];
        }
        [0, 1, 2].map(|d| col(&t[d * l.cin..(d + 1) * l.cin]))
    }

    /// Max-pooled features of many clouds and, per cloud and channel, the index of the point
    /// that sets it (`u32::MAX` where the channel is 0, so no point does). Both
    /// `clouds.len() × K`, row by row. For max pooling only.
    pub fn forward_argmax(&self, clouds: &[&[[f32; 3]]]) -> (Vec<f32>, Vec<u32>) {
        assert_eq!(
            self.config.pooling,
            Pooling::Max,
            "arg-max needs max pooling"
        );
        let k = self.config.dim();
        let partial = self.map_tiles(clouds, |pts, lo, s| {
            let mut acc = vec![0f32; k];
            let mut arg = vec![u32::MAX; k];
            self.tile_arg(pts, s, &mut acc, Some((&mut arg, lo as u32)));
            (acc, arg)
        });
        let mut f = vec![0f32; clouds.len() * k];
        let mut a = vec![u32::MAX; clouds.len() * k];
        for (ci, (pf, pa)) in &partial {
            let (fo, ao) = (&mut f[ci * k..(ci + 1) * k], &mut a[ci * k..(ci + 1) * k]);
            for c in 0..k {
                if pf[c] > fo[c] {
                    fo[c] = pf[c];
                    ao[c] = pa[c];
                }
            }
        }
        (f, a)
    }

    /// The same network with only `channels` of its last layer (in that order): a forward
    /// costs about the share of the last layer's multiply-adds it keeps.
    ///
    /// # Panics
    /// On an empty list or a channel out of range.
    pub fn narrowed(&self, channels: &[usize]) -> FusedPointNet {
        let last = self.layers.last().expect("at least one layer");
        assert!(!channels.is_empty() && channels.iter().all(|&c| c < last.cout));
        let wt = (0..last.cin)
            .flat_map(|r| channels.iter().map(move |&c| last.wt[r * last.cout + c]))
            .collect();
        let mut layers = self.layers[..self.layers.len() - 1].to_vec();
        layers.push(Dense {
            cin: last.cin,
            cout: channels.len(),
            wt,
            bias: channels.iter().map(|&c| last.bias[c]).collect(),
        });
        let mut config = self.config.clone();
        *config.widths.last_mut().expect("widths") = channels.len();
        FusedPointNet {
            config,
            layers,
            max_hidden: self.max_hidden,
            last_bf16: None,
        }
        .with_precision(self.precision())
    }

    /// The folded layers `(W out×in row-major, b)`, as the kernels use them.
    pub fn folded_layers(&self) -> Vec<(Vec<f32>, Vec<f32>)> {
        self.layers
            .iter()
            .map(|l| (super::transpose(&l.wt, l.cin, l.cout), l.bias.clone()))
            .collect()
    }
}

impl FeatureExtractor for FusedPointNet {
    fn dim(&self) -> usize {
        self.config.dim()
    }

    fn pooling(&self) -> Pooling {
        self.config.pooling
    }

    fn features(&self, clouds: &[&[[f32; 3]]]) -> Vec<f32> {
        self.forward(clouds)
    }

    fn narrowed(&self, channels: &[usize]) -> Option<Box<dyn FeatureExtractor>> {
        Some(Box::new(FusedPointNet::narrowed(self, channels)))
    }

    /// Revisited's analytic Jacobian: channel k of the max pool is differentiated at its
    /// arg-max point p, `J_k = ∂φ_k/∂p · [−[p]× | I]` (the derivative of `exp(ξ)·p` at ξ = 0),
    /// which matches the backward differences of the original up to max-pool switching.
    fn analytic_jacobian(&self, points: &[[f32; 3]]) -> Option<(Vec<f32>, Vec<f64>)> {
        if self.config.pooling != Pooling::Max || points.is_empty() {
            return None;
        }
        let k = self.config.dim();
        // A channel that is 0 everywhere has a zero tangent at any point: use point 0.
        // f0 from the forward itself, so the loop's residuals are measured against the same
        // values its own forwards give.
        let (f0, arg) = self.forward_argmax(&[points]);
        // The arg-max forward is f32; in bf16 the values come from the loop's own forward.
        let f0 = match self.precision() {
            Precision::F32 => f0,
            Precision::Bf16 => self.forward(&[points]),
        };
        let arg: Vec<usize> = arg
            .iter()
            .map(|&a| if a == u32::MAX { 0 } else { a as usize })
            .collect();
        let mut unique: Vec<usize> = arg.clone();
        unique.sort_unstable();
        unique.dedup();
        // The arg-max points in one group per thread (of at least 32, so each group's GEMMs
        // are worth their start-up), each group's tangents in GEMMs.
        let group = unique.len().div_ceil(rayon::current_num_threads()).max(32);
        // Each channel's row in `unique`; each group's channels are finished on the thread
        // that made its tangents (so their buffers are freed where they were made, and reused).
        let slot: Vec<usize> = arg
            .iter()
            .map(|a| unique.binary_search(a).unwrap_or(0))
            .collect();
        let cin = self.layers.last().expect("at least one layer").cin;
        let lows: Vec<usize> = (0..unique.len()).step_by(group).collect();
        let tangents: Vec<Vec<(usize, [f64; 3])>> = lows
            .par_iter()
            .map(|&lo| {
                let hi = (lo + group).min(unique.len());
                let pts: Vec<[f32; 3]> = unique[lo..hi].iter().map(|&i| points[i]).collect();
                let (h, t) = self.hidden_tangents(&pts);
                (0..k)
                    .filter(|&c| (lo..hi).contains(&slot[c]))
                    .map(|c| {
                        let r = slot[c] - lo;
                        let (h, t) = (
                            &h[r * cin..(r + 1) * cin],
                            &t[3 * r * cin..3 * (r + 1) * cin],
                        );
                        (c, self.last_tangent(c, h, t))
                    })
                    .collect()
            })
            .collect();
        let mut j = vec![0f64; k * 6];
        for &(c, g) in tangents.iter().flatten() {
            let p = points[arg[c]].map(|v| v as f64);
            // g · (−[p]×): the row vector g × p... written out: −(g · hat(p)) = p × g.
            j[c * 6] = p[1] * g[2] - p[2] * g[1];
            j[c * 6 + 1] = p[2] * g[0] - p[0] * g[2];
            j[c * 6 + 2] = p[0] * g[1] - p[1] * g[0];
            j[c * 6 + 3..c * 6 + 6].copy_from_slice(&g);
        }
        Some((f0, j))
    }
}

/// `Y (m × n, row stride ldy) (+)= X (m × k, row stride ldx) · W (k × n, row stride ldw)`;
/// with `accumulate` false, Y's old content is ignored.
///
/// # Safety
/// The pointers must address matrices of those shapes and strides.
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_rows(
    m: usize,
    n: usize,
    k: usize,
    y: *mut f32,
    ldy: usize,
    x: *const f32,
    ldx: usize,
    w: *const f32,
    ldw: usize,
    accumulate: bool,
) {
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            y,
            1,
            ldy as isize,
            accumulate,
            x,
            1,
            ldx as isize,
            w,
            1,
            ldw as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        )
    }
}
