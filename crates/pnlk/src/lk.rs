//! The inverse-compositional Lucas–Kanade loop of PointNetLK, exactly as the reference
//! (conventions.md), with what the references lack: a checked solve that reports a singular
//! Jacobian instead of returning NaN or a silent identity, per-pair convergence in a batch,
//! and a full result per pair.
//!
//! 1. Centre both clouds on their means m0 (template), m1 (source).
//! 2. f0 = φ(q0); J by backward differences on the template, computed once:
//!    `J_k = (f0 − φ(exp(−δ·e_k)·q0)) / δ`.
//! 3. `P = (JᵀJ)⁻¹Jᵀ` by Cholesky.
//! 4. g = I; each pass: `r = φ(g·q1) − f0`, `Δξ = −P·r`; stop when `|Δξ| < xtol` (that step is
//!    not applied), else `g ← exp(s·Δξ)·g`.
//! 5. `G = T(m0)·g·T(−m1)` maps the raw source onto the raw template.
//!
//! pnlk departs from the references in five ways by default ([`LkConfig::reference`] turns
//! them off):
//! - The Jacobian ([`JacobianKind`]): analytic (PointNetLK Revisited) where the model
//!   max-pools: one forward and the tangents of the arg-max points instead of six forwards.
//! - The step length s ([`StepRule`]): the references take s = 1; pnlk tries s = 1, 2 and 4 in
//!   one batched forward and keeps the one with the smallest feature residual. From large
//!   angles the Gauss–Newton step of features linearised at the template falls short. Once the
//!   updates are small, only s = 1 is tried and kept only if it lowers the residual, and the
//!   loop stops when it does not ([`LkStatus::Settled`]): near the answer, sampling noise otherwise lets the
//!   updates creep (on nearly symmetric shapes, about their axis, by degrees).
//! - The channel weights ([`FeatureWeights`]): the references solve with `P = (JᵀJ)⁻¹Jᵀ`; once
//!   the updates are small, pnlk switches to `P = (JᵀWJ)⁻¹JᵀW` with W the inverse of each
//!   channel's variance under resampling (estimated on random halves of the template), so
//!   channels whose max-pooled value jumps with the sampling weigh less, and each channel's
//!   weight is scaled per pair by Cauchy's weight of its residual (iteratively reweighted),
//!   so a channel that jumped in this pair's sampling weighs little too. Independently
//!   sampled clouds register more precisely; far from the answer the equal weights keep
//!   their basin.
//! - The directions ([`Directions`], carried out by [`crate::register::register`]): the
//!   template is registered onto the source too, and the two estimates combined; where the
//!   first way's result is solved, the second way starts from it.
//! - The frames ([`LkConfig::frames`], also carried out by [`crate::register::register`]):
//!   a solved pair is turned into three more frames and solved again from its result in each;
//!   the network sees the sampling noise differently in each, and the corrections' mean lies
//!   nearer the truth.

use crate::model::{FeatureExtractor, Pooling};
use nalgebra::{DMatrix, Matrix6, Vector3, Vector6};
use pnlk_geom::{GeomError, Se3, Twist};
use strum::{Display, EnumString, VariantNames};

/// How the Jacobian of φ is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "lowercase")]
pub enum JacobianKind {
    /// [`JacobianKind::Analytic`] where the model has it (max pooling), otherwise
    /// [`JacobianKind::FiniteDifference`].
    #[default]
    Auto,
    /// Backward finite differences on the template, six extra forwards (the original).
    #[strum(to_string = "fd", serialize = "finite-difference")]
    FiniteDifference,
    /// PointNetLK Revisited's analytic Jacobian: each max-pooled channel differentiated at its
    /// arg-max point (one forward, and the tangents of the arg-max points: about a third of
    /// the finite differences' cost).
    Analytic,
}

/// How far each update goes along the Gauss–Newton step `Δξ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "lowercase")]
pub enum StepRule {
    /// Try `Δξ`, `2·Δξ` and `4·Δξ` (one batched forward) and keep the one with the smallest
    /// feature residual; three forwards per update instead of one. Once an update is smaller
    /// than [`REFINE_BELOW`], take `Δξ` alone (one forward), keep it only if it lowers the
    /// residual (weighted as the solve is), and stop when it does not or when the update is
    /// smaller than [`SETTLE_BELOW`]: near the answer the longer steps hardly ever won.
    #[default]
    Search,
    /// `Δξ` as it is (the references).
    Plain,
}

/// The lengths [`StepRule::Search`] tries.
const SEARCH_LENGTHS: [f64; 3] = [1.0, 2.0, 4.0];

impl StepRule {
    /// The lengths an update tries, `refining` or not.
    fn lengths(self, refining: bool) -> &'static [f64] {
        match self {
            StepRule::Search if !refining => &SEARCH_LENGTHS,
            _ => &SEARCH_LENGTHS[..1],
        }
    }
}

/// How the feature channels are weighted in the solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "lowercase")]
pub enum FeatureWeights {
    /// [`FeatureWeights::SamplingNoise`], each channel's weight further scaled, per pair and
    /// update, by Cauchy's `1 / (1 + (z / (c·s))²)` of its weighted residual z (s the median
    /// |z| × 1.4826 when refining begins, c = [`CAUCHY_C`]; iteratively reweighted least
    /// squares): a channel whose max-pooled value jumped in this pair's sampling (its arg-max
    /// point sampled in one cloud and not in the other) weighs little, wherever it lies on
    /// the template. A 6 × 6 solve per update; no extra forward.
    #[default]
    Robust,
    /// Equal weights until an update is smaller than [`REFINE_BELOW`], then
    /// `W = diag(1 / (σ²_c + 0.3·mean σ²))`, σ²_c the variance of channel c over random halves
    /// of the template (the unions of half of its [`NOISE_PARTS`] random parts): one extra
    /// forward, once per template.
    #[strum(serialize = "noise")]
    SamplingNoise,
    /// Every channel alike (the references).
    Equal,
}

/// Cauchy's tuning constant for [`FeatureWeights::Robust`], in units of the residuals'
/// robust scale. 2.385 (95% efficiency under Gaussian noise) gave median errors of 0.0036 /
/// 0.49° on ModelNet pairs within 60°; 0.8–1.6 gave 0.0034–0.0036 / 0.46° (equal to each other
/// within the noise of 120 pairs), against 0.0040 / 0.56° unweighted by it.
pub const CAUCHY_C: f64 = 1.2;

/// Which ways [`crate::register::register`] solves a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "lowercase")]
pub enum Directions {
    /// Source onto template, and template onto source (its template prepared on the source),
    /// both from the start: where the two estimates agree within [`AGREE_DEG`] their
    /// midpoint, otherwise the one with the smaller feature residual. About twice the cost;
    /// the two solves' sampling noise partly cancels, and from large angles one of them often
    /// finds the basin the other misses.
    Both,
    /// Source onto template only (the references).
    One,
    /// As [`Directions::Both`], except that where the first way's result lays at least
    /// [`crate::fit::SOLVED_INLIER_FRACTION`] of the source points on the template, the
    /// second way starts from it instead of from the start: it then settles in a few updates,
    /// and still halves the sampling noise (with [`LkConfig::frames`] above 1 the turned
    /// frames do that instead, and the second way is left out there). Pairs the first way
    /// misses get the second way's chance from the start; where
    /// [`crate::register::register`]'s orientation search runs, after it, and only where it
    /// fails too (the search costs less and finds more).
    #[default]
    Auto,
}

/// The rotation between the two ways' estimates below which [`Directions::Both`] takes their
/// midpoint, degrees.
pub const AGREE_DEG: f64 = 5.0;

/// `|Δξ|` below which [`FeatureWeights::SamplingNoise`] switches to the weighted solve and
/// [`StepRule::Search`] to descent only (about 1° of rotation or 0.02 of translation in the
/// unit box). Weighting from the start loses the learning3d checkpoint on a bunny from 60°;
/// descent only from the start loses pairs from large angles, whose residual rises before it
/// falls.
pub const REFINE_BELOW: f64 = 0.02;

/// `|Δξ|` below which a refining update of [`StepRule::Search`] ends the loop as converged
/// (about 0.02° or 0.0003 of the unit box): the reweighted solve of [`FeatureWeights::Robust`]
/// otherwise creeps on by ever smaller steps. On ModelNet pairs to 180° (`--search auto`)
/// it took the median time from 117 to 106 ms (on cores shared with another run) with the
/// same median errors (0.0035 / 0.45°).
pub const SETTLE_BELOW: f64 = 3e-4;

/// The seeded random parts (eighths) of the template whose unions by half are the halves on
/// which [`FeatureWeights::SamplingNoise`] measures each channel's variance: the 70 halves of
/// 8 parts cost one forward of the template (16 random halves, each its own forward, cost 8).
pub const NOISE_PARTS: usize = 8;

/// The variance added to every channel's, as a fraction of the mean channel variance, so that
/// no channel's weight rests on a variance estimated near zero.
const NOISE_FLOOR: f64 = 0.3;

/// The frames [`crate::register::register`] solves a registered pair in by default
/// ([`LkConfig::frames`]): its own and three turned ones. On 147 ModelNet pairs of 1000
/// independent points (`scripts/compare_global.py --seed 2`) `--search auto` then places
/// 95–100% per angle by 5° / 0.01 against 81–90% in the pair's own frame; six frames placed
/// no more, three fewer (95% at 30° and 60°, 90% at 180°). About 1.5× the cost of one.
pub const DEFAULT_FRAMES: usize = 4;

/// Settings of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LkConfig {
    /// The most updates to apply (the original uses 10 in training, 20 at test).
    pub max_iterations: usize,
    /// Stop when `|Δξ|₂` falls below this; a negative value never stops early.
    pub xtol: f64,
    /// The finite-difference step on each twist coordinate.
    pub delta: f64,
    /// Finite differences or analytic.
    pub jacobian: JacobianKind,
    /// The step length of each update.
    pub steps: StepRule,
    /// The channel weights of the solve.
    pub weights: FeatureWeights,
    /// Which ways [`crate::register::register`] solves a pair ([`register_batch`] and
    /// [`register_points`] run the loop one way).
    pub directions: Directions,
    /// Frames in which [`crate::register::register`] solves a pair its loop placed (1: only
    /// its own, the references; at most 6): the pair turned by each of
    /// [`crate::register::FRAME_TURNS`] in turn and re-solved from the estimate, the
    /// corrections averaged. With [`Directions::Auto`] the second way is then left out where
    /// the first is solved.
    pub frames: usize,
    /// Keep the transform after every update.
    pub record_trajectory: bool,
}

impl Default for LkConfig {
    fn default() -> Self {
        Self {
            max_iterations: 20,
            xtol: 1e-7,
            delta: 0.01,
            jacobian: JacobianKind::Auto,
            steps: StepRule::Search,
            weights: FeatureWeights::Robust,
            directions: Directions::Auto,
            frames: DEFAULT_FRAMES,
            record_trajectory: false,
        }
    }
}

impl LkConfig {
    /// The references' loop: finite differences, plain steps, every channel alike, one way
    /// (otherwise the defaults).
    pub fn reference() -> Self {
        Self {
            jacobian: JacobianKind::FiniteDifference,
            steps: StepRule::Plain,
            weights: FeatureWeights::Equal,
            directions: Directions::One,
            frames: 1,
            ..Self::default()
        }
    }

    /// `jacobian: auto, steps: search, channel weights: robust, directions: auto`: the
    /// departures from the references, for reports.
    pub fn describe(&self) -> String {
        format!(
            "jacobian: {}, steps: {}, channel weights: {}, directions: {}, frames: {}",
            self.jacobian, self.steps, self.weights, self.directions, self.frames
        )
    }
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LkStatus {
    /// `|Δξ|` fell below `xtol`.
    Converged,
    /// The iteration limit was reached first.
    MaxIterations,
    /// `JᵀJ` is singular (a degenerate template: all points equal, a line...): no update was
    /// made and the transform only aligns the centroids.
    SingularJacobian,
    /// The features became NaN or infinite.
    NonFinite,
    /// Refining, no step length lowered the residual: the loop is at the noise floor of its
    /// features ([`StepRule::Search`]).
    Settled,
}

impl LkStatus {
    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            LkStatus::Converged => "converged",
            LkStatus::MaxIterations => "max-iterations",
            LkStatus::SingularJacobian => "singular-jacobian",
            LkStatus::NonFinite => "non-finite",
            LkStatus::Settled => "settled",
        }
    }
}

/// The outcome for one pair.
#[derive(Debug, Clone, PartialEq)]
pub struct LkResult {
    /// Maps the source onto the template (in the clouds' frame).
    pub transform: Se3,
    /// Updates applied.
    pub iterations: usize,
    /// Whether the loop ended on its own: `|Δξ| < xtol`, or no step lowered the residual.
    pub converged: bool,
    /// Why the loop ended.
    pub status: LkStatus,
    /// `‖φ(G·P_S) − φ(P_T)‖` at the end (centred clouds, as the loop measures it).
    pub residual: f64,
    /// The transform before any update and after each one (with `record_trajectory`).
    pub trajectory: Vec<Se3>,
}

/// The template's part of the problem, computed once and reused for every source.
#[derive(Debug, Clone)]
pub struct Template {
    /// The template's mean m0.
    pub mean: Vector3<f64>,
    /// f0 = φ(q0).
    pub features: Vec<f32>,
    /// J, `K × 6` row-major.
    pub jacobian: Vec<f64>,
    /// The channel weights W (all 1 for [`FeatureWeights::Equal`], or where they cannot be
    /// measured).
    pub channel_weights: Vec<f64>,
    /// P = (JᵀJ)⁻¹Jᵀ, `6 × K` row-major; `None` when JᵀJ is singular.
    pub pinv: Option<Vec<f64>>,
    /// P = (JᵀWJ)⁻¹JᵀW, for the refining updates; `None` with equal weights.
    pub pinv_weighted: Option<Vec<f64>>,
}

/// The mean of the points, and the points minus it. Fails on an empty cloud or a
/// non-finite coordinate.
fn centred(points: &[[f32; 3]]) -> Result<(Vector3<f64>, Vec<[f32; 3]>), GeomError> {
    if points.is_empty() {
        return Err(GeomError::EmptyCloud);
    }
    let mut m = [0f64; 3];
    for (index, p) in points.iter().enumerate() {
        if p.iter().any(|v| !v.is_finite()) {
            return Err(GeomError::NonFinite { index, value: *p });
        }
        for i in 0..3 {
            m[i] += p[i] as f64;
        }
    }
    let m = m.map(|v| v / points.len() as f64);
    let q = points
        .iter()
        .map(|p| std::array::from_fn(|i| (p[i] as f64 - m[i]) as f32))
        .collect();
    Ok((Vector3::from(m), q))
}

/// Above this many points the six perturbed templates are evaluated one at a time, so memory
/// stays at a few copies of the cloud; below it they go in one call, for parallelism.
const BATCHED_JACOBIAN_POINTS: usize = 16_384;

fn transformed(points: &[[f32; 3]], g: &Se3, out: &mut Vec<[f32; 3]>) {
    out.clear();
    out.extend(points.iter().map(|p| g.apply_f32(*p)));
}

/// `(JᵀJ)⁻¹Jᵀ` by Cholesky, or `None` when `JᵀJ` is singular or ill-conditioned beyond use.
pub fn pseudo_inverse(j: &[f64], k: usize) -> Option<Vec<f64>> {
    let jm = DMatrix::from_row_slice(k, 6, j);
    let h: Matrix6<f64> = Matrix6::from_iterator((jm.transpose() * &jm).iter().copied());
    if h.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let eig = h.symmetric_eigenvalues();
    let (lo, hi) = eig.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &e| {
        (a.min(e), b.max(e.abs()))
    });
    if hi <= 0.0 || lo <= hi * 1e-12 {
        return None;
    }
    let chol = h.cholesky()?;
    let jt = jm.transpose(); // 6 × K
    let mut p = vec![0.0; 6 * k];
    for c in 0..k {
        let col = Vector6::from_iterator(jt.column(c).iter().copied());
        let x = chol.solve(&col);
        for r in 0..6 {
            p[r * k + c] = x[r];
        }
    }
    Some(p)
}

/// Prepares the template: centring, f0, the Jacobian and its pseudo-inverse.
pub fn prepare_template<F: FeatureExtractor + ?Sized>(
    net: &F,
    template: &[[f32; 3]],
    cfg: &LkConfig,
) -> Result<Template, GeomError> {
    if !(cfg.delta > 0.0 && cfg.delta.is_finite()) {
        return Err(GeomError::InvalidParameter(format!(
            "the finite-difference step δ = {} must be positive",
            cfg.delta
        )));
    }
    let (mean, q0) = centred(template)?;
    let k = net.dim();
    let analytic = || net.analytic_jacobian(&q0);
    let (features, jacobian) = match cfg.jacobian {
        JacobianKind::Analytic => analytic().ok_or_else(|| {
            GeomError::InvalidParameter(
                "this model has no analytic Jacobian (it needs max pooling)".into(),
            )
        })?,
        JacobianKind::Auto => analytic().unwrap_or_else(|| finite_differences(net, &q0, cfg.delta)),
        JacobianKind::FiniteDifference => finite_differences(net, &q0, cfg.delta),
    };
    let pinv = pseudo_inverse(&jacobian, k);
    let noise = match cfg.weights {
        FeatureWeights::SamplingNoise | FeatureWeights::Robust if pinv.is_some() => {
            sampling_noise_weights(net, &q0)
        }
        _ => None,
    };
    let pinv_weighted = noise
        .as_ref()
        .and_then(|w| weighted_pseudo_inverse(&jacobian, w));
    let channel_weights = noise.unwrap_or_else(|| vec![1.0; k]);
    Ok(Template {
        mean,
        features,
        jacobian,
        channel_weights,
        pinv,
        pinv_weighted,
    })
}

/// f0 = φ(q0) and J by backward differences: `J_k = (f0 − φ(exp(−δ·e_k)·q0)) / δ`.
fn finite_differences<F: FeatureExtractor + ?Sized>(
    net: &F,
    q0: &[[f32; 3]],
    delta: f64,
) -> (Vec<f32>, Vec<f64>) {
    let k = net.dim();
    // φ(q0), then φ(exp(−δ·e_i)·q0) for the six twist coordinates.
    let f = features_of(net, q0.len(), 7, |i| {
        if i == 0 {
            return q0.to_vec();
        }
        let mut e = Twist::zeros();
        e[i - 1] = -delta;
        let mut out = Vec::with_capacity(q0.len());
        transformed(q0, &Se3::exp(&e), &mut out);
        out
    });
    let f0 = f[..k].to_vec();
    let mut j = vec![0.0; k * 6];
    for i in 0..6 {
        let fi = &f[(i + 1) * k..(i + 2) * k];
        for c in 0..k {
            j[c * 6 + i] = (f0[c] as f64 - fi[c] as f64) / delta;
        }
    }
    (f0, j)
}

/// The features of the `count` clouds that `make(i)` builds from a template of `points`
/// points: in one batched forward up to [`BATCHED_JACOBIAN_POINTS`] points, otherwise one
/// cloud per forward (memory stays at one cloud).
fn features_of<F: FeatureExtractor + ?Sized>(
    net: &F,
    points: usize,
    count: usize,
    mut make: impl FnMut(usize) -> Vec<[f32; 3]>,
) -> Vec<f32> {
    if points <= BATCHED_JACOBIAN_POINTS {
        let clouds: Vec<Vec<[f32; 3]>> = (0..count).map(&mut make).collect();
        let refs: Vec<&[[f32; 3]]> = clouds.iter().map(|c| c.as_slice()).collect();
        net.features(&refs)
    } else {
        let mut f = Vec::with_capacity(count * net.dim());
        for i in 0..count {
            f.extend(net.features(&[&make(i)]));
        }
        f
    }
}

/// `1 / (σ²_c + NOISE_FLOOR·mean σ²)` per channel, σ²_c over the random halves of the
/// (centred) template that unite [`NOISE_PARTS`] / 2 of its seeded random eighths (every such
/// union): pooling is a max or a mean, so a half's feature follows from its eighths', and all
/// the halves cost one forward of the template. `None` for a template too small to halve or
/// with no variance.
fn sampling_noise_weights<F: FeatureExtractor + ?Sized>(
    net: &F,
    q0: &[[f32; 3]],
) -> Option<Vec<f64>> {
    use rand::seq::SliceRandom;
    let k = net.dim();
    let n = q0.len();
    if n / 2 < 8 {
        return None;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut pnlk_geom::rng(0x5EED_4A1F));
    let bounds: Vec<usize> = (0..=NOISE_PARTS).map(|p| p * n / NOISE_PARTS).collect();
    let parts = features_of(net, n, NOISE_PARTS, |p| {
        order[bounds[p]..bounds[p + 1]]
            .iter()
            .map(|&i| q0[i])
            .collect()
    });
    let sizes: Vec<f64> = bounds.windows(2).map(|w| (w[1] - w[0]) as f64).collect();
    // Every half: a set of NOISE_PARTS / 2 eighths, as a bit mask.
    let halves: Vec<u32> = (0u32..1 << NOISE_PARTS)
        .filter(|m| m.count_ones() as usize == NOISE_PARTS / 2)
        .collect();
    let pooling = net.pooling();
    let mut sum = vec![0f64; k];
    let mut sum_sq = vec![0f64; k];
    let mut feature = vec![0f64; k];
    for &m in &halves {
        let chosen = (0..NOISE_PARTS).filter(|p| m & (1 << p) != 0);
        feature.fill(match pooling {
            Pooling::Max => f64::NEG_INFINITY,
            Pooling::Avg => 0.0,
        });
        let mut size = 0.0;
        for p in chosen {
            let f = &parts[p * k..(p + 1) * k];
            for (v, &x) in feature.iter_mut().zip(f) {
                match pooling {
                    Pooling::Max => *v = v.max(x as f64),
                    Pooling::Avg => *v += x as f64 * sizes[p],
                }
            }
            size += sizes[p];
        }
        for c in 0..k {
            let v = match pooling {
                Pooling::Max => feature[c],
                Pooling::Avg => feature[c] / size,
            };
            sum[c] += v;
            sum_sq[c] += v * v;
        }
    }
    let h = halves.len() as f64;
    let var: Vec<f64> = (0..k)
        .map(|c| ((sum_sq[c] - sum[c] * sum[c] / h) / (h - 1.0)).max(0.0))
        .collect();
    let floor = NOISE_FLOOR * var.iter().sum::<f64>() / k as f64;
    (floor > 0.0 && floor.is_finite()).then(|| var.iter().map(|v| 1.0 / (v + floor)).collect())
}

/// `(JᵀWJ)⁻¹JᵀW` for diagonal weights, through [`pseudo_inverse`] of `W^½·J`.
fn weighted_pseudo_inverse(j: &[f64], w: &[f64]) -> Option<Vec<f64>> {
    let k = w.len();
    let s: Vec<f64> = w.iter().map(|v| v.sqrt()).collect();
    let js: Vec<f64> = j.iter().enumerate().map(|(i, v)| v * s[i / 6]).collect();
    let mut p = pseudo_inverse(&js, k)?;
    for row in p.chunks_mut(k) {
        for (v, sc) in row.iter_mut().zip(&s) {
            *v *= sc;
        }
    }
    Some(p)
}

struct Active<'a> {
    template: &'a Template,
    mean: Vector3<f64>,
    q1: Vec<[f32; 3]>,
    /// `g·q1`.
    moved: Vec<[f32; 3]>,
    g: Se3,
    updates: usize,
    /// `r = φ(g·q1) − f0` and its norm.
    r: Vec<f64>,
    residual: f64,
    status: Option<LkStatus>,
    trajectory: Vec<Se3>,
    /// An update has been smaller than [`REFINE_BELOW`]: solve with the channel weights.
    refining: bool,
    /// [`FeatureWeights::Robust`]'s residual scale s, fixed when refining begins.
    scale: Option<f64>,
}

impl Active<'_> {
    fn raw(&self, g: &Se3) -> Se3 {
        Se3::from_translation(self.template.mean) * *g * Se3::from_translation(-self.mean)
    }

    /// Whether the solve uses the channel weights.
    fn weighted(&self) -> bool {
        self.refining && self.template.pinv_weighted.is_some()
    }

    /// `|r|` in the norm the solve minimises: weighted by the channel weights when refining,
    /// and through Cauchy's ρ once the robust scale is set.
    fn norm(&self, r: &[f64]) -> f64 {
        if !self.weighted() {
            return r.iter().map(|v| v * v).sum::<f64>().sqrt();
        }
        let w = &self.template.channel_weights;
        match self.scale {
            Some(s) => {
                let c2 = (CAUCHY_C * s).powi(2);
                r.iter()
                    .zip(w)
                    .map(|(v, w)| c2 * (v * v * w / c2).ln_1p())
                    .sum::<f64>()
                    .sqrt()
            }
            None => r.iter().zip(w).map(|(v, w)| v * v * w).sum::<f64>().sqrt(),
        }
    }

    /// Sets [`FeatureWeights::Robust`]'s scale from the current residual, once refining.
    fn set_scale(&mut self, weights: FeatureWeights) {
        if weights != FeatureWeights::Robust || !self.weighted() || self.scale.is_some() {
            return;
        }
        let w = &self.template.channel_weights;
        let mut z: Vec<f64> = self
            .r
            .iter()
            .zip(w)
            .map(|(v, w)| (v * v * w).sqrt())
            .collect();
        z.sort_by(f64::total_cmp);
        let s = 1.4826 * z[z.len() / 2];
        self.scale = (s > 0.0 && s.is_finite()).then_some(s);
    }

    /// The Gauss–Newton step `Δξ = −P·r` (reweighted by Cauchy's weights once the robust
    /// scale is set).
    fn step(&self, k: usize) -> Option<Twist> {
        if let (Some(s), true) = (self.scale, self.weighted()) {
            let c2 = (CAUCHY_C * s).powi(2);
            let (j, w) = (&self.template.jacobian, &self.template.channel_weights);
            let mut h = Matrix6::<f64>::zeros();
            let mut b = Vector6::<f64>::zeros();
            for c in 0..k {
                let z2 = self.r[c] * self.r[c] * w[c];
                let d = w[c] / (1.0 + z2 / c2);
                let row = Vector6::from_row_slice(&j[c * 6..c * 6 + 6]);
                h += row * row.transpose() * d;
                b += row * (d * self.r[c]);
            }
            // A singular reweighted system (hardly possible: every weight is positive) falls
            // back on the noise weights' solve.
            if let Some(ch) = h.cholesky() {
                return Some(-ch.solve(&b));
            }
        }
        let p = match &self.template.pinv_weighted {
            Some(p) if self.weighted() => p,
            _ => self.template.pinv.as_ref()?,
        };
        Some(Twist::from_fn(|row, _| {
            -(0..k).map(|c| p[row * k + c] * self.r[c]).sum::<f64>()
        }))
    }
}

/// Marks all but the `keep` pairs with the smallest finite residuals as dropped (ties keep
/// the earlier pair).
fn drop_worst(state: &[Active], dropped: &mut [bool], keep: usize) {
    let key = |i: usize| {
        let r = state[i].residual;
        if r.is_finite() { r } else { f64::INFINITY }
    };
    let mut order: Vec<usize> = (0..state.len()).filter(|&i| !dropped[i]).collect();
    order.sort_by(|&a, &b| key(a).total_cmp(&key(b)));
    for &i in order.iter().skip(keep) {
        dropped[i] = true;
    }
}

/// `φ(cloud) − f0` and its norm.
fn residual(f: &[f32], template: &Template) -> (Vec<f64>, f64) {
    let r: Vec<f64> = f
        .iter()
        .zip(&template.features)
        .map(|(a, b)| *a as f64 - *b as f64)
        .collect();
    let norm = r.iter().map(|v| v * v).sum::<f64>().sqrt();
    (r, norm)
}

/// Registers many sources, each onto its prepared template. Each pair stops on its own: a
/// converged pair costs nothing in later passes.
pub fn register_batch<F: FeatureExtractor + ?Sized>(
    net: &F,
    pairs: &[(&Template, &[[f32; 3]])],
    cfg: &LkConfig,
) -> Result<Vec<LkResult>, GeomError> {
    Ok(register_batch_pruned(net, pairs, cfg, &[])?
        .into_iter()
        .map(|r| r.expect("nothing pruned"))
        .collect())
}

/// [`register_batch`] that drops the worst pairs as it goes: after update `u + 1` only the
/// `keep_after[u]` pairs with the smallest residuals stay (the others, running or stopped,
/// come back as `None`); past the end of `keep_after` no pair is dropped. Many starts of one
/// pair are screened this way (successive halving) without restarting the survivors.
pub fn register_batch_pruned<F: FeatureExtractor + ?Sized>(
    net: &F,
    pairs: &[(&Template, &[[f32; 3]])],
    cfg: &LkConfig,
    keep_after: &[usize],
) -> Result<Vec<Option<LkResult>>, GeomError> {
    let k = net.dim();
    let mut dropped = vec![false; pairs.len()];
    let mut state: Vec<Active> = pairs
        .iter()
        .map(|(t, src)| {
            let (mean, q1) = centred(src)?;
            let singular = t.pinv.is_none();
            Ok(Active {
                template: t,
                mean,
                moved: q1.clone(),
                q1,
                g: Se3::identity(),
                updates: 0,
                r: Vec::new(),
                residual: f64::NAN,
                status: singular.then_some(LkStatus::SingularJacobian),
                trajectory: Vec::new(),
                refining: false,
                scale: None,
            })
        })
        .collect::<Result<_, GeomError>>()?;
    // The residual at g = I (for a singular pair, the only one it gets).
    let clouds: Vec<&[[f32; 3]]> = state.iter().map(|a| a.moved.as_slice()).collect();
    let f = net.features(&clouds);
    for (n, a) in state.iter_mut().enumerate() {
        (a.r, a.residual) = residual(&f[n * k..(n + 1) * k], a.template);
        if a.status.is_none() && !a.residual.is_finite() {
            a.status = Some(LkStatus::NonFinite);
        }
        if cfg.record_trajectory {
            a.trajectory.push(a.raw(&Se3::identity()));
        }
    }
    for update in 0..cfg.max_iterations {
        // The step of every pair still running.
        let mut steps: Vec<(usize, Twist)> = Vec::new();
        for (i, a) in state.iter_mut().enumerate() {
            if a.status.is_some() || dropped[i] {
                continue;
            }
            a.set_scale(cfg.weights);
            match a.step(k) {
                Some(dx) if dx.iter().all(|v| v.is_finite()) => {
                    let settle = a.refining && cfg.steps == StepRule::Search;
                    if dx.norm() < cfg.xtol || (settle && dx.norm() < SETTLE_BELOW) {
                        a.status = Some(LkStatus::Converged);
                    } else {
                        a.refining |= dx.norm() < REFINE_BELOW;
                        steps.push((i, dx));
                    }
                }
                _ => a.status = Some(LkStatus::NonFinite),
            }
        }
        if steps.is_empty() {
            break;
        }
        // Every candidate length of every step, in one forward.
        let candidates: Vec<(Se3, Vec<[f32; 3]>)> = steps
            .iter()
            .flat_map(|(i, dx)| {
                let a = &state[*i];
                cfg.steps.lengths(a.refining).iter().map(move |s| {
                    let g = Se3::exp(&(dx * *s)) * a.g;
                    let mut moved = Vec::with_capacity(a.q1.len());
                    transformed(&a.q1, &g, &mut moved);
                    (g, moved)
                })
            })
            .collect();
        let clouds: Vec<&[[f32; 3]]> = candidates.iter().map(|c| c.1.as_slice()).collect();
        let f = net.features(&clouds);
        let mut candidates = candidates.into_iter();
        let mut at = 0;
        for (i, _) in &steps {
            let tried = cfg.steps.lengths(state[*i].refining).len();
            let a = &mut state[*i];
            // Refining with searched steps, staying put is a candidate too.
            let descent_only = a.refining && cfg.steps == StepRule::Search;
            let mut current = a.norm(&a.r);
            // The first length wins ties; a non-finite residual never beats a finite one.
            let mut best: Option<(Se3, Vec<[f32; 3]>)> = None;
            for _ in 0..tried {
                let candidate = candidates.next().expect("one per length");
                let (r, norm) = residual(&f[at..at + k], a.template);
                at += k;
                let measured = a.norm(&r);
                let better = (best.is_none() && !descent_only)
                    || measured < current
                    || (!current.is_finite() && measured.is_finite());
                if better {
                    (a.r, a.residual, current) = (r, norm, measured);
                    best = Some(candidate);
                }
            }
            let Some(best) = best else {
                a.status = Some(LkStatus::Settled);
                continue;
            };
            (a.g, a.moved) = best;
            a.updates += 1;
            if !a.residual.is_finite() {
                a.status = Some(LkStatus::NonFinite);
            }
            if cfg.record_trajectory {
                let raw = a.raw(&a.g);
                a.trajectory.push(raw);
            }
        }
        if let Some(&keep) = keep_after.get(update) {
            drop_worst(&state, &mut dropped, keep);
        }
    }
    // Where every pair stopped before the last pruning, they are cut to what it would leave
    // (a no-op otherwise: no pruning ever lets more pairs stay than one before it did).
    if let Some(&keep) = keep_after.iter().min() {
        drop_worst(&state, &mut dropped, keep);
    }
    Ok(state
        .into_iter()
        .zip(dropped)
        .map(|(a, dropped)| {
            let status = a.status.unwrap_or(LkStatus::MaxIterations);
            (!dropped).then(|| LkResult {
                transform: a.raw(&a.g),
                iterations: a.updates,
                converged: matches!(status, LkStatus::Converged | LkStatus::Settled),
                status,
                residual: a.residual,
                trajectory: a.trajectory,
            })
        })
        .collect())
}

/// Registers one source onto one template (points already in a common frame).
pub fn register_points<F: FeatureExtractor + ?Sized>(
    net: &F,
    source: &[[f32; 3]],
    template: &[[f32; 3]],
    cfg: &LkConfig,
) -> Result<LkResult, GeomError> {
    let t = prepare_template(net, template, cfg)?;
    let mut r = register_batch(net, &[(&t, source)], cfg)?;
    Ok(r.remove(0))
}
