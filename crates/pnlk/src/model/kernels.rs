//! The element-wise loops of the fused forward (the first layer, ReLU, pooling and arg-max),
//! compiled for x86-64-v4 (AVX-512) and x86-64-v3 (AVX2 + FMA) besides the baseline and chosen
//! at run time, so one release binary runs on any x86-64 and uses AVX-512 where the CPU has it.
//! The GEMMs dispatch on their own (the `gemm` crate).
//!
//! Each loop is written branch-free so that the compiler vectorises it.

/// Compiles each function given for x86-64-v4's vector features (AVX-512) and for AVX2 + FMA
/// besides baseline x86-64, and picks the best the CPU has at run time (the `multiversion`
/// crate, which the calling crate must depend on). pnlk's hot loops and the training engine's
/// share it, so every kernel is built for the same targets.
#[macro_export]
macro_rules! simd_kernels {
    ($($f:item)+) => {
        $(
            #[multiversion::multiversion(targets(
                "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma",
                "x86_64+avx2+fma"
            ))]
            $f
        )+
    };
}

use super::Pooling;

crate::simd_kernels! {
/// The first layer (3 inputs) for each point: `out[i] = b + Σ_k p_i[k]·Wt[k]` (rows of
/// `bias.len()`), followed by ReLU when `relu`. A direct loop beats a GEMM of depth 3.
pub(super) fn first_layer(pts: &[[f32; 3]], wt: &[f32], bias: &[f32], out: &mut [f32], relu: bool) {
    let c = bias.len();
    let (w0, w1, w2) = (&wt[..c], &wt[c..2 * c], &wt[2 * c..3 * c]);
    for (p, row) in pts.iter().zip(out.chunks_exact_mut(c)) {
        for ((((o, &b), &a0), &a1), &a2) in row.iter_mut().zip(bias).zip(w0).zip(w1).zip(w2) {
            let v = b + p[0] * a0 + p[1] * a1 + p[2] * a2;
            *o = if relu { v.max(0.0) } else { v };
        }
    }
}

/// ReLU in place.
pub fn relu(y: &mut [f32]) {
    for v in y {
        *v = v.max(0.0);
    }
}

/// Max pooling of `y` (rows of `bias.len()`) with the bias added once per channel:
/// `acc[c] = max(acc[c], max_i y[i][c] + b[c])`, with `acc` starting at 0 so that ReLU is folded
/// in. `colmax` is scratch of at least `bias.len()`.
pub(super) fn max_rows(y: &[f32], bias: &[f32], colmax: &mut [f32], acc: &mut [f32]) {
    let w = bias.len();
    let m = &mut colmax[..w];
    m.copy_from_slice(&y[..w]);
    for r in y[w..].chunks_exact(w) {
        for (a, v) in m.iter_mut().zip(r) {
            *a = a.max(*v);
        }
    }
    for ((a, v), b) in acc.iter_mut().zip(m.iter()).zip(bias) {
        *a = a.max(v + b);
    }
}

/// [`max_rows`] also tracking the point that sets each channel: where row `i` plus the bias
/// exceeds `acc[c]`, `acc[c]` takes that value and `arg[c]` becomes `base + i` (the first such
/// row on ties, as in a scalar scan).
pub(super) fn argmax_rows(y: &[f32], bias: &[f32], acc: &mut [f32], arg: &mut [u32], base: u32) {
    let w = bias.len();
    for (i, r) in y.chunks_exact(w).enumerate() {
        let idx = base + i as u32;
        for (((a, g), &v), &b) in acc.iter_mut().zip(arg.iter_mut()).zip(r).zip(bias) {
            let v = v + b;
            let gt = v > *a;
            *a = if gt { v } else { *a };
            *g = if gt { idx } else { *g };
        }
    }
}

/// Pools rows of width `acc.len()` into `acc`: the running max (ReLU folded in, `acc` ≥ 0)
/// or the sum of the ReLU outputs.
pub(super) fn pool_rows(y: &[f32], pooling: Pooling, acc: &mut [f32]) {
    let w = acc.len();
    match pooling {
        Pooling::Max => {
            for r in y.chunks_exact(w) {
                for (a, v) in acc.iter_mut().zip(r) {
                    *a = a.max(*v);
                }
            }
        }
        Pooling::Avg => {
            for r in y.chunks_exact(w) {
                for (a, v) in acc.iter_mut().zip(r) {
                    *a += v.max(0.0);
                }
            }
        }
    }
}
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scalar reference of [`argmax_rows`].
    fn argmax_scalar(y: &[f32], bias: &[f32], acc: &mut [f32], arg: &mut [u32], base: u32) {
        let w = bias.len();
        for (i, r) in y.chunks_exact(w).enumerate() {
            for c in 0..w {
                let v = r[c] + bias[c];
                if v > acc[c] {
                    acc[c] = v;
                    arg[c] = base + i as u32;
                }
            }
        }
    }

    fn data(n: usize, seed: u32) -> Vec<f32> {
        // A small LCG with ties and negatives, so that arg-max ties and ReLU both occur.
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                ((s >> 20) % 17) as f32 * 0.25 - 2.0
            })
            .collect()
    }

    #[test]
    fn argmax_matches_a_scalar_scan_ties_included() {
        let (rows, w) = (37, 70);
        let y = data(rows * w, 3);
        let bias = data(w, 9);
        let (mut a1, mut g1) = (vec![0f32; w], vec![u32::MAX; w]);
        let (mut a2, mut g2) = (a1.clone(), g1.clone());
        argmax_rows(&y, &bias, &mut a1, &mut g1, 100);
        argmax_scalar(&y, &bias, &mut a2, &mut g2, 100);
        assert_eq!(a1, a2);
        assert_eq!(g1, g2);
        assert!(g1.contains(&u32::MAX), "some channel should stay inactive");
        assert!(g1.iter().any(|&g| g != u32::MAX && g > 100));
    }

    #[test]
    fn max_rows_adds_the_bias_once_and_folds_relu() {
        let (rows, w) = (9, 33);
        let y = data(rows * w, 5);
        let bias = data(w, 7);
        let mut acc = vec![0f32; w];
        max_rows(&y, &bias, &mut vec![0f32; w], &mut acc);
        for c in 0..w {
            let m = (0..rows)
                .map(|i| y[i * w + c] + bias[c])
                .fold(0f32, f32::max);
            assert_eq!(acc[c], m);
        }
    }

    #[test]
    fn first_layer_is_the_affine_map_then_relu() {
        let pts = [[0.5f32, -1.0, 2.0], [-0.25, 0.75, 0.0]];
        let c = 5;
        let wt = data(3 * c, 11);
        let bias = data(c, 13);
        let mut out = vec![0f32; 2 * c];
        first_layer(&pts, &wt, &bias, &mut out, true);
        for (i, p) in pts.iter().enumerate() {
            for o in 0..c {
                let v = bias[o] + p[0] * wt[o] + p[1] * wt[c + o] + p[2] * wt[2 * c + o];
                assert!((out[i * c + o] - v.max(0.0)).abs() < 1e-6);
            }
        }
    }
}
