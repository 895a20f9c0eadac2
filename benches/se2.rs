//! Criterion benchmarks of the SE(2) primitives (`lie-se2`): exp, log, compose, Ad, and the
//! matrix-free adjoint actions and Jacobians. Target: each under 20 ns.
//!
//! Run with `cargo bench --bench se2 -- --warm-up-time 1 --measurement-time 3`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use lie_se2::{Pose, Twist, Wrench};

fn bench_se2(c: &mut Criterion) {
    let xi = Twist::new(0.31, -0.12, 0.77);
    let small = Twist::new(0.31, -0.12, 1e-4);
    let g = Pose::new(0.4, -1.1, 2.3);
    let h = Pose::new(-0.2, 0.5, -0.9);
    let w = Wrench::new(1.0, -0.5, 0.25);

    c.bench_function("se2/exp", |b| b.iter(|| Pose::exp(black_box(&xi))));
    c.bench_function("se2/exp_small_angle", |b| {
        b.iter(|| Pose::exp(black_box(&small)))
    });
    c.bench_function("se2/log", |b| b.iter(|| black_box(&g).log()));
    c.bench_function("se2/compose", |b| {
        b.iter(|| black_box(&g).compose(black_box(&h)))
    });
    c.bench_function("se2/inverse", |b| b.iter(|| black_box(&g).inverse()));
    c.bench_function("se2/adjoint_matrix", |b| b.iter(|| black_box(&g).adjoint()));
    c.bench_function("se2/transform_twist", |b| {
        b.iter(|| black_box(&g).transform_twist(black_box(&xi)))
    });
    c.bench_function("se2/transform_wrench", |b| {
        b.iter(|| black_box(&g).transform_wrench(black_box(&w)))
    });
    c.bench_function("se2/coad", |b| {
        b.iter(|| black_box(&xi).coad(black_box(&w)))
    });
    c.bench_function("se2/left_jacobian", |b| {
        b.iter(|| black_box(&xi).left_jacobian())
    });
    c.bench_function("se2/right_jacobian_inv", |b| {
        b.iter(|| black_box(&xi).right_jacobian_inv())
    });
    c.bench_function("se2/interpolate", |b| {
        b.iter(|| black_box(&g).interpolate(black_box(&h), black_box(0.3)))
    });
}

criterion_group!(benches, bench_se2);
criterion_main!(benches);
