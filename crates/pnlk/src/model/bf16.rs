//! The last layer's max pooling in bfloat16 (AVX512-BF16's `vdpbf16ps`): inputs and weights
//! rounded to bf16 (8-bit mantissa, to nearest even), products and sums in f32. It does twice
//! the multiply-adds of an f32 FMA per instruction, and the last layer (128 → 1024) is 89% of
//! a forward's. Written here rather than taken from a crate: the `gemm` crate has no bf16
//! kernel, and fusing the max into the kernel means the layer's output is never stored.
//!
//! The rounding moves the built-in model's features 4–5% as far as an independent resampling
//! of the same shape does (tests/engine.rs; that sampling noise is what the LK loop's residual
//! at the answer is made of), and the template and every source go through the same kernel,
//! so the loop compares like with like. Used only where the CPU has AVX512-BF16
//! ([`supported`]); elsewhere the f32 GEMM.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Output channels per block: four 16-lane registers.
const BLOCK: usize = 64;
/// Points per register block (4 × 6 accumulators, 4 weight registers, 1 broadcast).
const POINTS: usize = 6;

/// Whether this CPU runs the bf16 kernel.
pub fn supported() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// f32 to bf16, rounded to nearest even (NaN stays NaN).
pub fn to_bf16(v: f32) -> u16 {
    let b = v.to_bits();
    if v.is_nan() {
        return ((b >> 16) | 0x40) as u16;
    }
    ((b + 0x7FFF + ((b >> 16) & 1)) >> 16) as u16
}

/// A layer's weights (`cin × cout`, row-major) in the kernel's layout: per block of 64 output
/// channels, per pair of inputs `(2j, 2j + 1)`, 64 lanes each holding the pair of bf16
/// weights of one output channel (the low half the even input). Inputs and outputs padded
/// with zeros to an even count and a whole block.
#[derive(Clone)]
pub struct PackedBf16 {
    pairs: usize,
    cout: usize,
    data: Vec<u32>,
}

impl PackedBf16 {
    pub fn new(wt: &[f32], cin: usize, cout: usize) -> Self {
        assert_eq!(wt.len(), cin * cout);
        let pairs = cin.div_ceil(2);
        let blocks = cout.div_ceil(BLOCK);
        let w = |k: usize, o: usize| -> u32 {
            if k < cin && o < cout {
                to_bf16(wt[k * cout + o]) as u32
            } else {
                0
            }
        };
        let mut data = vec![0u32; blocks * pairs * BLOCK];
        for b in 0..blocks {
            for j in 0..pairs {
                for l in 0..BLOCK {
                    let o = b * BLOCK + l;
                    data[(b * pairs + j) * BLOCK + l] = w(2 * j, o) | (w(2 * j + 1, o) << 16);
                }
            }
        }
        Self { pairs, cout, data }
    }

    /// Input pairs per point (`cin` rounded up to even, halved).
    pub fn pairs(&self) -> usize {
        self.pairs
    }

    /// Output channels rounded up to a whole block: the length `max_rows` writes.
    pub fn padded_cout(&self) -> usize {
        self.cout.div_ceil(BLOCK) * BLOCK
    }

    /// Rounds the rows of `x` (`t × cin`, f32) to bf16 pairs in `out` (`t × pairs`).
    pub fn pack_inputs(&self, x: &[f32], cin: usize, out: &mut [u32]) {
        #[cfg(target_arch = "x86_64")]
        if cin.is_multiple_of(32) && supported() {
            // SAFETY: the CPU has the features; the loop stays within both slices.
            unsafe { pack_avx512(x, cin, self.pairs, out) };
            return;
        }
        let t = x.len() / cin;
        for (row, o) in x
            .chunks_exact(cin)
            .zip(out.chunks_exact_mut(self.pairs))
            .take(t)
        {
            for (j, v) in o.iter_mut().enumerate() {
                let lo = to_bf16(row[2 * j]) as u32;
                let hi = row.get(2 * j + 1).map_or(0, |&v| to_bf16(v) as u32);
                *v = lo | (hi << 16);
            }
        }
    }

    /// `colmax[o] = max(colmax[o], max over the t points of Σ_k x[p][k]·W[k][o])` for the
    /// packed inputs `xp` (`t × pairs`, from [`Self::pack_inputs`]); `colmax` holds
    /// [`Self::padded_cout`] values. Only where [`supported`].
    pub fn max_rows(&self, xp: &[u32], colmax: &mut [f32]) {
        assert!(supported(), "the bf16 kernel needs AVX512-BF16");
        assert_eq!(xp.len() % self.pairs, 0);
        assert!(colmax.len() >= self.padded_cout());
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has the features (checked above); the slices have the lengths the
        // kernel reads (checked above and by construction of `data`).
        unsafe {
            max_rows_avx512(self, xp, colmax)
        }
    }
}

/// [`PackedBf16::pack_inputs`] 32 values at a time (`vcvtne2ps2bf16`: to nearest even, as
/// [`to_bf16`], with denormals flushed, as `vdpbf16ps` treats them anyway).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512bf16")]
unsafe fn pack_avx512(x: &[f32], cin: usize, pairs: usize, out: &mut [u32]) {
    for (row, o) in x.chunks_exact(cin).zip(out.chunks_exact_mut(pairs)) {
        for (src, dst) in row.chunks_exact(32).zip(o.chunks_exact_mut(16)) {
            // SAFETY: src holds 32 f32 and dst 16 u32.
            unsafe {
                let lo = _mm512_loadu_ps(src.as_ptr());
                let hi = _mm512_loadu_ps(src.as_ptr().add(16));
                let v = _mm512_cvtne2ps_pbh(hi, lo);
                _mm512_storeu_si512(
                    dst.as_mut_ptr() as *mut __m512i,
                    std::mem::transmute::<__m512bh, __m512i>(v),
                );
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512bf16")]
unsafe fn max_rows_avx512(w: &PackedBf16, xp: &[u32], colmax: &mut [f32]) {
    let kp = w.pairs;
    let t = xp.len() / kp;
    let blocks = w.cout.div_ceil(BLOCK);
    for b in 0..blocks {
        let wb = &w.data[b * kp * BLOCK..(b + 1) * kp * BLOCK];
        let cm = &mut colmax[b * BLOCK..(b + 1) * BLOCK];
        // SAFETY (all loads and stores below): wb has kp · 64 u32, cm 64 f32, xp t · kp u32.
        unsafe {
            let mut m = [0usize, 1, 2, 3].map(|q| _mm512_loadu_ps(cm.as_ptr().add(16 * q)));
            let mut p0 = 0;
            while p0 + POINTS <= t {
                block::<POINTS>(wb, &xp[p0 * kp..(p0 + POINTS) * kp], kp, &mut m);
                p0 += POINTS;
            }
            while p0 < t {
                block::<1>(wb, &xp[p0 * kp..(p0 + 1) * kp], kp, &mut m);
                p0 += 1;
            }
            for (q, v) in m.iter().enumerate() {
                _mm512_storeu_ps(cm.as_mut_ptr().add(16 * q), *v);
            }
        }
    }
}

/// P points against one block of 64 output channels, the maxima into `m`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512bf16")]
#[inline]
unsafe fn block<const P: usize>(wb: &[u32], xp: &[u32], kp: usize, m: &mut [__m512; 4]) {
    // SAFETY: wb holds kp · 64 u32 and xp P · kp (the caller's slices).
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); 4]; P];
        let wp = wb.as_ptr();
        let x = xp.as_ptr();
        for j in 0..kp {
            let wj = wp.add(j * BLOCK);
            let bw = [0usize, 1, 2, 3].map(|q| {
                std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(
                    wj.add(16 * q) as *const __m512i
                ))
            });
            for (p, a) in acc.iter_mut().enumerate() {
                let xv = std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(
                    *x.add(p * kp + j) as i32,
                ));
                for q in 0..4 {
                    a[q] = _mm512_dpbf16_ps(a[q], xv, bw[q]);
                }
            }
        }
        for a in &acc {
            for q in 0..4 {
                m[q] = _mm512_max_ps(m[q], a[q]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bf(v: f32) -> f32 {
        f32::from_bits((to_bf16(v) as u32) << 16)
    }

    #[test]
    fn rounding_to_bf16_is_to_nearest_even() {
        assert_eq!(bf(1.0), 1.0);
        // 1 + 2^-8 lies halfway between 1 and 1 + 2^-7: to the even one, 1.
        assert_eq!(bf(1.0 + 1.0 / 256.0), 1.0);
        assert_eq!(bf(1.0 + 3.0 / 256.0), 1.0 + 4.0 / 256.0);
        assert_eq!(bf(-2.5), -2.5);
        assert!(bf(f32::NAN).is_nan());
    }

    /// The kernel's maxima equal those of the same bf16-rounded numbers multiplied in f64,
    /// for sizes that are not whole blocks or whole register groups.
    #[test]
    fn kernel_matches_bf16_rounded_arithmetic() {
        if !supported() {
            eprintln!("skipped: this CPU has no AVX512-BF16");
            return;
        }
        let (t, cin, cout) = (13, 11, 70);
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        let wt: Vec<f32> = (0..cin * cout).map(|_| rnd()).collect();
        let x: Vec<f32> = (0..t * cin).map(|_| rnd()).collect();
        let w = PackedBf16::new(&wt, cin, cout);
        let mut xp = vec![0u32; t * w.pairs()];
        w.pack_inputs(&x, cin, &mut xp);
        let mut colmax = vec![f32::NEG_INFINITY; w.padded_cout()];
        w.max_rows(&xp, &mut colmax);
        for o in 0..cout {
            let want = (0..t)
                .map(|p| {
                    (0..cin)
                        .map(|k| bf(x[p * cin + k]) as f64 * bf(wt[k * cout + o]) as f64)
                        .sum::<f64>()
                })
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                (colmax[o] as f64 - want).abs() < 1e-5,
                "channel {o}: {} against {want}",
                colmax[o]
            );
        }
        assert!(colmax[cout..].iter().all(|&v| v == 0.0), "padding is 0");
    }

    /// The vector packing (32 inputs at a time) rounds as the scalar one.
    #[test]
    fn vector_packing_matches_scalar_rounding() {
        if !supported() {
            eprintln!("skipped: this CPU has no AVX512-BF16");
            return;
        }
        let (t, cin) = (5, 64);
        let x: Vec<f32> = (0..t * cin)
            .map(|i| ((i as f32) * 0.7311).sin() * 3.0 + 1.0 / 512.0)
            .collect();
        let w = PackedBf16::new(&vec![0.0; cin * 8], cin, 8);
        let mut got = vec![0u32; t * w.pairs()];
        w.pack_inputs(&x, cin, &mut got);
        let want: Vec<u32> = x
            .chunks_exact(2)
            .map(|p| to_bf16(p[0]) as u32 | (to_bf16(p[1]) as u32) << 16)
            .collect();
        assert_eq!(got, want);
    }
}
