//! The paper's viscous study (model page §6 item 1) as a sweep: 21 ratios c_T/c_N from 1/4 to 4
//! (c_T = 0.22 kg/s below 1, c_N = 0.22 kg/s above) x 21 amplitudes 10..50 deg, 11-link robot,
//! f = 1 Hz, phi_lag = 2 pi / 11, dynamic model, each point to its steady state; on 1 and 2
//! threads.
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nereis::metrics::{Axis, GaitSpec, Grid, Law, RunOptions, Scenario, Sweep};

fn viscous_study() -> Sweep {
    let base = Scenario::new(
        Law::Viscous {
            c_t: 0.22,
            c_n: 0.22,
        },
        GaitSpec::default(),
    );
    // 4^(j/10), j = -10..=10: 11 ratios in [1/4, 1] and 11 in [1, 4], sharing 1.
    let ratios = (-10..=10).map(|j| 4f64.powf(j as f64 / 10.0));
    let amplitudes = (0..21).map(|j| 10.0 + 2.0 * j as f64);
    Sweep::new(
        base,
        Grid::new(vec![
            Axis::closure("law.ratio", ratios, |s, r| s.substrate.set_ratio(r)),
            Axis::new("gait.amplitude_deg", amplitudes),
        ]),
    )
    .expect("valid axes")
}

fn sweep(c: &mut Criterion) {
    let study = viscous_study();
    let mut group = c.benchmark_group("viscous_study_21x21");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    for threads in [1, 2] {
        group.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| {
                let rows = study
                    .run(&RunOptions {
                        threads: Some(threads),
                        ..RunOptions::default()
                    })
                    .unwrap();
                assert!(rows.iter().all(|r| r.steady));
                rows
            })
        });
    }
    group.finish();
}

criterion_group!(benches, sweep);
criterion_main!(benches);
