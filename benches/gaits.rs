//! Criterion benchmarks of the `gaits` crate.
//!
//! Headline: the paper's 11-link forward gait (6) (A = 30 deg, f = 1 Hz, phi_lag = 2 pi / 11),
//! all 10 joints with velocities and accelerations at one instant (target < 100 ns).
//!
//! Run with `cargo bench --bench gaits -- --warm-up-time 1 --measurement-time 3`.
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nereis::gaits::{
    PaperGait, Schedule, SegmentDuration, ShapeTrajectory, one_wavelength_phase_lag,
};

fn gaits(c: &mut Criterion) {
    let lag = one_wavelength_phase_lag(11);
    let forward = PaperGait::forward_deg(11, 30.0, 1.0, lag).expect("valid gait");
    let (mut p, mut v, mut a) = ([0.0; 10], [0.0; 10], [0.0; 10]);
    let mut t = 0.0;
    c.bench_function("gaits/forward_11_links_evaluate", |b| {
        b.iter(|| {
            t += 1e-3;
            black_box(&forward)
                .evaluate(black_box(t), &mut p, &mut v, &mut a)
                .expect("buffers fit");
            black_box((&p, &v, &a));
        })
    });
    c.bench_function("gaits/forward_11_links_angles", |b| {
        b.iter(|| {
            black_box(&forward)
                .angles(black_box(0.37), &mut p)
                .expect("buffers fit");
            black_box(&p);
        })
    });
    let turning = PaperGait::turning_deg(11, 30.0, 1.0, lag, 10.0).expect("valid gait");
    let schedule = Schedule::new(forward.clone(), SegmentDuration::Cycles(10.0))
        .and_then(|s| s.then(turning, SegmentDuration::Cycles(20.0)))
        .expect("valid schedule");
    c.bench_function("gaits/schedule_evaluate_in_blend", |b| {
        b.iter(|| {
            schedule
                .evaluate(black_box(10.25), &mut p, &mut v, &mut a)
                .expect("buffers fit");
            black_box((&p, &v, &a));
        })
    });
}

criterion_group!(benches, gaits);
criterion_main!(benches);
