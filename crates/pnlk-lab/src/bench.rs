//! The workloads of `pnlk bench` and the criterion benches: registration at several sizes,
//! the default loop, batch throughput, the φ forward and ICP, timed as medians over repeats
//! into one [`BenchResult`], printed as text or JSON.
//!
//! Every row is warmed up before it is timed (at least [`WARM_UP`] of runs), so a figure
//! does not depend on what ran before it: thread pools, scratch buffers and first-touched
//! pages are paid for outside the timed region. What a one-shot command pays for them is
//! measured apart, first thing: the first default registration in the process, with its
//! minor page faults.

use pnlk::icp::IcpMethod;
use pnlk::lk::{LkConfig, prepare_template, register_batch};
use pnlk::model::{FeatureExtractor, FusedPointNet, Precision};
use pnlk::register::{RegisterOptions, register};
use pnlk_geom::{PointCloud, Se3, Twist, rng, shapes};
use std::time::Instant;

/// A test cloud of `n` points on an asymmetric object in the unit box.
pub fn bench_cloud(n: usize, seed: u64) -> PointCloud {
    let mut c = shapes::asymmetric_assembly()
        .sample_surface(n, &mut rng(seed))
        .expect("a valid mesh")
        .without_normals();
    c.normalize_unit_box().expect("a non-degenerate shape");
    c
}

/// A source for [`bench_cloud`]: the same object moved by 30°.
pub fn bench_pair(n: usize, seed: u64) -> (PointCloud, PointCloud) {
    let t = bench_cloud(n, seed);
    let g = Se3::exp(&Twist::new(0.3, -0.3, 0.2, 0.05, 0.02, -0.03));
    (t.transformed(&g), t)
}

/// A source for [`bench_cloud`] turned by 150°, beyond the loop's basin: `pnlk register`
/// searches it ([`pnlk::search`]).
pub fn bench_far_pair(n: usize, seed: u64) -> (PointCloud, PointCloud) {
    let t = bench_cloud(n, seed);
    let axis = nalgebra::Vector3::new(0.6, -0.5, 0.62).normalize() * 150f64.to_radians();
    let g = Se3::exp(&Twist::new(axis.x, axis.y, axis.z, 0.05, 0.02, -0.03));
    (t.transformed(&g), t)
}

/// The least time each measurement is warmed up for (and at least one run: a run longer than
/// this is its own warm-up).
pub const WARM_UP: std::time::Duration = std::time::Duration::from_millis(200);

/// The median of `repeats` timings of `f`, in milliseconds, after [`WARM_UP`] of untimed
/// runs (at least one).
pub fn median_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    let start = Instant::now();
    let mut runs = 0;
    while runs < 1 || start.elapsed() < WARM_UP {
        f();
        runs += 1;
    }
    let mut t: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// The LK settings of the benches: the reference's loop (for comparable timings), 10 updates,
/// no early stop, finite differences.
pub fn bench_lk() -> LkConfig {
    LkConfig {
        max_iterations: 10,
        xtol: -1.0,
        ..LkConfig::reference()
    }
}

/// One registration (template preparation and 10 updates) of an `n`-point pair.
pub fn register_once(net: &FusedPointNet, source: &PointCloud, template: &PointCloud) {
    let cfg = bench_lk();
    let t = prepare_template(net, template.points(), &cfg).expect("valid template");
    let r = register_batch(net, &[(&t, source.points())], &cfg).expect("valid source");
    std::hint::black_box(r);
}

/// One registration as `pnlk register` makes it: the default loop, options and points.
pub fn register_default_once(net: &FusedPointNet, source: &PointCloud, template: &PointCloud) {
    let r = register(net, source, template, &RegisterOptions::default()).expect("valid clouds");
    std::hint::black_box(r);
}

/// The process's minor page faults so far (Linux; `None` elsewhere).
pub fn minor_faults() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Field 10, counted after the command name's closing parenthesis (it may hold spaces).
    s.rsplit_once(')')?
        .1
        .split_whitespace()
        .nth(7)?
        .parse()
        .ok()
}

/// Registers `pairs` together as one batch.
pub fn register_batch_once(net: &FusedPointNet, pairs: &[(PointCloud, PointCloud)]) {
    let cfg = bench_lk();
    let ts: Vec<_> = pairs
        .iter()
        .map(|(_, t)| prepare_template(net, t.points(), &cfg).expect("valid template"))
        .collect();
    let batch: Vec<_> = ts
        .iter()
        .zip(pairs)
        .map(|(t, (s, _))| (t, s.points()))
        .collect();
    std::hint::black_box(register_batch(net, &batch, &cfg).expect("valid sources"));
}

/// ICP settings of the benches: `iterations` with early stop off.
pub fn bench_icp(
    method: pnlk::icp::IcpMethod,
    brute_force: bool,
    iterations: usize,
) -> pnlk::icp::IcpConfig {
    pnlk::icp::IcpConfig {
        method,
        brute_force,
        max_iterations: iterations,
        tolerance: -1.0,
        ..Default::default()
    }
}

/// One ICP registration.
pub fn icp_once(source: &PointCloud, template: &PointCloud, cfg: &pnlk::icp::IcpConfig) {
    std::hint::black_box(
        pnlk::icp::icp(source, template, &Se3::identity(), cfg).expect("valid clouds"),
    );
}

/// One forward of φ on a cloud.
pub fn forward_once(net: &FusedPointNet, cloud: &PointCloud) {
    std::hint::black_box(net.features(&[cloud.points()]));
}

/// FLOPs of one forward of φ on `n` points (2 per multiply-add).
pub fn forward_flops(net: &FusedPointNet, n: usize) -> f64 {
    2.0 * net.config().macs_per_point() as f64 * n as f64
}

/// This CPU's fp32 multiply-add rate on every thread, GFLOP/s: independent FMA chains held in
/// vector registers (16 of AVX-512's, or 12 of AVX2's, per thread), the most the forward's
/// GEMMs could reach. `None` without AVX2 + FMA (or off x86-64).
pub fn fma_peak_gflops() -> Option<f64> {
    const ITERATIONS: usize = 4_000_000;
    let (kernel, flops) = fma_kernel()?;
    let threads = rayon::current_num_threads();
    let ms = median_ms(3, || {
        use rayon::prelude::*;
        let sum: f32 = (0..threads)
            .into_par_iter()
            .map(|_| kernel(ITERATIONS))
            .sum();
        std::hint::black_box(sum);
    });
    Some(flops * ITERATIONS as f64 * threads as f64 / ms / 1e6)
}

/// An FMA kernel (`iterations` → a sum that keeps the work alive) and its FLOPs per iteration.
type FmaKernel = (fn(usize) -> f32, f64);

/// The widest FMA kernel this CPU runs.
#[cfg(target_arch = "x86_64")]
fn fma_kernel() -> Option<FmaKernel> {
    use std::arch::x86_64::*;
    #[target_feature(enable = "avx512f")]
    fn avx512(iterations: usize) -> f32 {
        let (m, a) = (_mm512_set1_ps(0.999_9), _mm512_set1_ps(1e-7));
        let mut acc = [_mm512_set1_ps(1.0); 16];
        for _ in 0..iterations {
            for v in acc.iter_mut() {
                *v = _mm512_fmadd_ps(*v, m, a);
            }
        }
        acc.iter().map(|v| _mm512_reduce_add_ps(*v)).sum()
    }
    #[target_feature(enable = "avx2,fma")]
    fn avx2(iterations: usize) -> f32 {
        let (m, a) = (_mm256_set1_ps(0.999_9), _mm256_set1_ps(1e-7));
        let mut acc = [_mm256_set1_ps(1.0); 12];
        for _ in 0..iterations {
            for v in acc.iter_mut() {
                *v = _mm256_fmadd_ps(*v, m, a);
            }
        }
        let mut lanes = [0f32; 8];
        let s = acc
            .iter()
            .fold(_mm256_setzero_ps(), |s, v| _mm256_add_ps(s, *v));
        // SAFETY: `lanes` holds the 8 floats stored.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), s) };
        lanes.iter().sum()
    }
    if is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F (checked above).
        Some((|n| unsafe { avx512(n) }, 16.0 * 16.0 * 2.0))
    } else if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA (checked above).
        Some((|n| unsafe { avx2(n) }, 12.0 * 8.0 * 2.0))
    } else {
        None
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn fma_kernel() -> Option<FmaKernel> {
    None
}

/// What `pnlk bench` times.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Repeats per measurement (fewer for the largest clouds).
    pub repeats: usize,
    /// Points per cloud of the registration and ICP rows.
    pub sizes: Vec<usize>,
    /// Time ICP too.
    pub icp: bool,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            repeats: 7,
            sizes: vec![1000, 10_000, 100_000],
            icp: true,
        }
    }
}

impl BenchConfig {
    /// The rows [`run`] measures (its `tick`s).
    pub fn row_count(&self) -> usize {
        let brute = self.sizes.iter().filter(|&&n| n <= MAX_BRUTE_FORCE).count();
        let icp = if self.icp {
            4 * (self.sizes.len() + brute)
        } else {
            0
        };
        self.sizes.len() + 5 + icp
    }
}

/// One ICP timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpTime {
    /// Brute-force correspondences instead of a kd-tree.
    pub brute_force: bool,
    /// The error model.
    pub method: IcpMethod,
    /// Iterations, early stop off.
    pub iterations: usize,
    /// Points per cloud.
    pub points: usize,
    /// Median milliseconds.
    pub ms: f64,
}

/// One training step's timing.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainStepTime {
    /// The engine: `fused` or `burn`.
    pub engine: String,
    /// Median milliseconds.
    pub ms: f64,
    /// The process's peak resident memory after it, MB.
    pub peak_rss_mb: Option<f64>,
}

/// The first registration of a process, before anything is warm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColdStart {
    /// Its wall time, ms.
    pub ms: f64,
    /// The minor page faults it took (first-touched memory), where the OS says.
    pub minor_faults: Option<u64>,
}

/// Everything `pnlk bench` measured.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchResult {
    /// The first default registration of the 1000-point pair in this process (what a one-shot
    /// `pnlk register` pays for its first touch of memory and threads).
    pub cold_register: ColdStart,
    /// (points, median ms) of one registration as `pnlk register` makes it (the default loop,
    /// options and feature points) of a pair 30° apart.
    pub register_default_ms: Vec<(usize, f64)>,
    /// (points, median ms) of one registration: the 6-forward Jacobian plus 10 updates.
    pub register_ms: Vec<(usize, f64)>,
    /// The same for a pair 150° apart ([`bench_far_pair`]), which the default loop searches.
    pub register_searched_ms: f64,
    /// The arithmetic of the network timed (`"bf16"` or `"f32"`); the reference loop's rows
    /// are always f32.
    pub precision: &'static str,
    /// Where the network is bf16: the default loop's two rows (30°, 150°) in f32, same pairs.
    pub register_default_f32_ms: Option<(f64, f64)>,
    /// The effective GFLOP/s of each registration row (17 forwards).
    pub register_gflops: Vec<f64>,
    /// One forward of 1000 points, ms, and its GFLOP/s (in the network's precision; for bf16
    /// the f32 multiply-adds it replaces, per second).
    pub forward_ms: f64,
    pub forward_gflops: f64,
    /// The same forward in f32.
    pub forward_f32_ms: f64,
    /// The CPU's measured fp32 FMA rate on every thread ([`fma_peak_gflops`]).
    pub fma_peak_gflops: Option<f64>,
    /// 32 pairs of 1000 points registered as one batch, ms.
    pub batch32_ms: f64,
    /// ICP rows (empty when ICP was not timed).
    pub icp: Vec<IcpTime>,
    /// Training steps (empty unless asked for; the caller times them).
    pub train: Vec<TrainStepTime>,
    /// rayon's threads.
    pub threads: usize,
    /// The model: `"built-in"` or the file given.
    pub model: String,
}

/// The largest cloud brute-force ICP is timed on: it is O(N²) per iteration.
pub const MAX_BRUTE_FORCE: usize = 10_000;

/// Times the default registration (cold, then warm), the reference loop at each size, the
/// forward, a batch and (with `cfg.icp`) ICP; `tick` after each row. `model` names `net`.
pub fn run(
    net: &FusedPointNet,
    cfg: &BenchConfig,
    model: &str,
    mut tick: impl FnMut(),
) -> BenchResult {
    let f32_net = net.clone().with_precision(Precision::F32);
    let (s, t) = bench_pair(1000, 1);
    let faults = minor_faults();
    let start = Instant::now();
    register_default_once(net, &s, &t);
    let cold_register = ColdStart {
        ms: start.elapsed().as_secs_f64() * 1e3,
        minor_faults: faults.zip(minor_faults()).map(|(a, b)| b - a),
    };
    tick();
    let register_default_ms = vec![(
        1000,
        median_ms(cfg.repeats, || register_default_once(net, &s, &t)),
    )];
    tick();
    let (far_s, far_t) = bench_far_pair(1000, 1);
    let register_searched_ms =
        median_ms(cfg.repeats, || register_default_once(net, &far_s, &far_t));
    tick();
    let register_default_f32_ms = (net.precision() != Precision::F32).then(|| {
        let near = median_ms(cfg.repeats, || register_default_once(&f32_net, &s, &t));
        let far = median_ms(cfg.repeats, || {
            register_default_once(&f32_net, &far_s, &far_t)
        });
        (near, far)
    });
    tick();
    let mut register_ms = Vec::new();
    let mut register_gflops = Vec::new();
    for &n in &cfg.sizes {
        let (s, t) = bench_pair(n, 1);
        let reps = if n >= 100_000 {
            cfg.repeats.min(3)
        } else {
            cfg.repeats
        };
        let ms = median_ms(reps, || register_once(&f32_net, &s, &t));
        register_ms.push((n, ms));
        register_gflops.push(17.0 * forward_flops(net, n) / ms / 1e6);
        tick();
    }
    let cloud = bench_cloud(1000, 2);
    let forward_ms = median_ms(cfg.repeats * 3, || forward_once(net, &cloud));
    let forward_f32_ms = median_ms(cfg.repeats * 3, || forward_once(&f32_net, &cloud));
    let fma_peak_gflops = fma_peak_gflops();
    tick();
    let pairs: Vec<_> = (0..32).map(|i| bench_pair(1000, 10 + i)).collect();
    let batch32_ms = median_ms(cfg.repeats.min(5), || register_batch_once(net, &pairs));
    tick();
    let mut icp = Vec::new();
    if cfg.icp {
        for brute_force in [false, true] {
            for method in [IcpMethod::PointToPoint, IcpMethod::PointToPlane] {
                for iterations in [10usize, 50] {
                    for &n in &cfg.sizes {
                        if brute_force && n > MAX_BRUTE_FORCE {
                            continue;
                        }
                        let (s, t) = bench_pair(n, 5);
                        let icp_cfg = bench_icp(method, brute_force, iterations);
                        let reps = if n >= 100_000 || (brute_force && n >= MAX_BRUTE_FORCE) {
                            1
                        } else {
                            cfg.repeats.min(5)
                        };
                        let ms = median_ms(reps, || icp_once(&s, &t, &icp_cfg));
                        icp.push(IcpTime {
                            brute_force,
                            method,
                            iterations,
                            points: n,
                            ms,
                        });
                        tick();
                    }
                }
            }
        }
    }
    BenchResult {
        cold_register,
        register_default_ms,
        register_searched_ms,
        precision: net.precision().name(),
        register_default_f32_ms,
        register_ms,
        register_gflops,
        forward_ms,
        forward_gflops: forward_flops(net, 1000) / forward_ms / 1e6,
        forward_f32_ms,
        fma_peak_gflops,
        batch32_ms,
        icp,
        train: Vec::new(),
        threads: rayon::current_num_threads(),
        model: model.to_string(),
    }
}

impl IcpTime {
    fn search(&self) -> &'static str {
        if self.brute_force {
            "brute_force"
        } else {
            "kdtree"
        }
    }
}

impl BenchResult {
    /// The reference loop's 1000-point time over its FLOP floor (its 17 forwards at the
    /// measured FMA peak).
    pub fn register_floor_ratio(&self) -> Option<f64> {
        let i = self.register_ms.iter().position(|(n, _)| *n == 1000)?;
        Some(self.fma_peak_gflops? / self.register_gflops[i])
    }

    /// Pairs per second of the batch row.
    pub fn batch32_pairs_per_s(&self) -> f64 {
        32.0 / (self.batch32_ms / 1e3)
    }

    /// One line per measurement.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let p = self.precision;
        let f32_row = |ms: f64, of: f64| {
            format!(
                "register N=   1000: {ms:9.2} ms  (the same in f32: {:.2}× as long)\n",
                ms / of
            )
        };
        for &(n, ms) in &self.register_default_ms {
            s += &format!(
                "register N={n:>7}: {ms:9.2} ms  (the default loop, as `pnlk register`; {p})\n"
            );
        }
        if let (Some((near, _)), Some(&(_, ms))) = (
            self.register_default_f32_ms,
            self.register_default_ms.first(),
        ) {
            s += &f32_row(near, ms);
        }
        s += &format!(
            "register N=   1000: {:9.2} ms  (the default loop, a pair 150° apart: searched; {p})\n",
            self.register_searched_ms
        );
        if let Some((_, far)) = self.register_default_f32_ms {
            s += &f32_row(far, self.register_searched_ms);
        }
        s += &format!(
            "first registration in the process: {:.2} ms{}\n",
            self.cold_register.ms,
            self.cold_register
                .minor_faults
                .map_or(String::new(), |f| format!(", {f} minor page faults"))
        );
        for (&(n, ms), g) in self.register_ms.iter().zip(&self.register_gflops) {
            s += &format!(
                "register N={n:>7}: {ms:9.2} ms  (the reference loop, 10 updates, f32; {g:.1} GFLOP/s effective)\n"
            );
        }
        for r in &self.icp {
            s += &format!(
                "icp {:>11} {:>14} {:>2} it N={:>7}: {:9.2} ms\n",
                r.search(),
                r.method.to_string(),
                r.iterations,
                r.points,
                r.ms
            );
        }
        for t in &self.train {
            s += &format!(
                "train step ({}; B=32, N=1024, 10 it): {:.0} ms, peak RSS {}\n",
                t.engine,
                t.ms,
                t.peak_rss_mb
                    .map_or("unknown".into(), |m| format!("{m:.0} MB"))
            );
        }
        s += &format!(
            "forward  N=   1000: {:9.3} ms  ({p}; {:.1} GFLOP/s{})\n",
            self.forward_ms,
            self.forward_gflops,
            if p == "f32" { "" } else { " of the f32 work" }
        );
        if p != "f32" {
            s += &format!(
                "forward  N=   1000: {:9.3} ms  (f32: {:.2}× as long)\n",
                self.forward_f32_ms,
                self.forward_f32_ms / self.forward_ms
            );
        }
        if let Some(peak) = self.fma_peak_gflops {
            s += &format!("fp32 FMA peak (all threads): {peak:.1} GFLOP/s\n");
        }
        if let Some(r) = self.register_floor_ratio() {
            s += &format!("reference loop N=1000: {r:.2}× its FLOP floor at that peak\n");
        }
        s += &format!(
            "batch of 32 pairs of 1000: {:.1} ms ({:.1} pairs/s)\n",
            self.batch32_ms,
            self.batch32_pairs_per_s()
        );
        s += &format!("threads: {}\n", self.threads);
        if !self.icp.is_empty() {
            s += &format!(
                "(ICP brute force is skipped above N = {MAX_BRUTE_FORCE}: O(N²) per iteration.)\n"
            );
        }
        s
    }

    /// The JSON object of `pnlk bench --json`.
    pub fn json(&self) -> serde_json::Value {
        use serde_json::{Map, Value, json};
        let by_size = |rows: &mut dyn Iterator<Item = (usize, f64)>| -> Value {
            Value::Object(rows.map(|(n, ms)| (n.to_string(), json!(ms))).collect())
        };
        let mut icp = Map::new();
        for r in &self.icp {
            let key = format!("{}/{}/{}", r.search(), r.method, r.iterations);
            let entry = icp.entry(key).or_insert_with(|| json!({}));
            entry[r.points.to_string()] = json!(r.ms);
        }
        let mut train = Map::new();
        for t in &self.train {
            train.insert(format!("{}_ms", t.engine), json!(t.ms));
            train.insert(format!("{}_peak_rss_mb", t.engine), json!(t.peak_rss_mb));
        }
        json!({
            "train_step": train,
            "icp_ms": icp,
            "register_ms": by_size(&mut self.register_ms.iter().copied()),
            "register_default_ms": by_size(&mut self.register_default_ms.iter().copied()),
            "register_searched_ms": { "1000": self.register_searched_ms },
            "cold_register_ms": self.cold_register.ms,
            "cold_register_minor_faults": self.cold_register.minor_faults,
            "forward_ms": { "1000": self.forward_ms },
            "forward_ms_fp32": { "1000": self.forward_f32_ms },
            "precision": self.precision,
            "register_default_ms_fp32": self.register_default_f32_ms.map(|(near, _)| json!({ "1000": near })),
            "register_searched_ms_fp32": self.register_default_f32_ms.map(|(_, far)| json!({ "1000": far })),
            "forward_gflops": { "1000": self.forward_gflops },
            "fma_peak_gflops": self.fma_peak_gflops,
            "register_floor_ratio": { "1000": self.register_floor_ratio() },
            "batch32_ms": self.batch32_ms,
            "batch32_pairs_per_s": self.batch32_pairs_per_s(),
            "threads": self.threads,
            "iterations": 10,
            "model": self.model,
        })
    }
}

/// The process's peak resident memory so far, in MB (Linux; `None` elsewhere).
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
