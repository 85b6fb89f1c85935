//! Criterion benches of the kernels `pnlk bench` times: the φ forward, one registration
//! (Jacobian + 10 updates) and a batch of 32 pairs, at N = 1000, plus point-to-point ICP.

use criterion::{Criterion, criterion_group, criterion_main};
use pnlk::icp::{IcpConfig, icp};
use pnlk::model::{FusedPointNet, PointNetConfig, PointNetWeights};
use pnlk_geom::Se3;
use pnlk_lab::bench::{bench_cloud, bench_pair, forward_once, register_batch_once, register_once};

fn kernels(c: &mut Criterion) {
    let net = FusedPointNet::new(&PointNetWeights::random(PointNetConfig::default(), 1))
        .expect("valid weights");
    let cloud = bench_cloud(1000, 2);
    c.bench_function("forward_1000", |b| b.iter(|| forward_once(&net, &cloud)));
    let (s, t) = bench_pair(1000, 3);
    c.bench_function("register_1000_10_iterations", |b| {
        b.iter(|| register_once(&net, &s, &t))
    });
    let pairs: Vec<_> = (0..32).map(|i| bench_pair(1000, 10 + i)).collect();
    let mut g = c.benchmark_group("batch");
    g.sample_size(10);
    g.bench_function("register_32_pairs_of_1000", |b| {
        b.iter(|| register_batch_once(&net, &pairs))
    });
    g.finish();
    let cfg = IcpConfig {
        max_iterations: 10,
        tolerance: -1.0,
        ..IcpConfig::default()
    };
    c.bench_function("icp_point_to_point_1000_10_iterations", |b| {
        b.iter(|| icp(&s, &t, &Se3::identity(), &cfg))
    });
}

criterion_group!(benches, kernels);
criterion_main!(benches);
