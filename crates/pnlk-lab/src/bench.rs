//! The workloads of `pnlk bench` and the criterion benches: registration at several sizes,
//! batch throughput and the φ forward, timed as medians over repeats.

use pnlk::lk::{LkConfig, prepare_template, register_batch};
use pnlk::model::{FeatureExtractor, FusedPointNet};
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

/// The median of `repeats` timings of `f`, in milliseconds (after one warm-up run).
pub fn median_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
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
