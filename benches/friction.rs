//! Friction forces on the 11-link reference robot (model page §1) with the paper's fine-sand
//! law (5) (Table I, single-blade SCM mounted transversely), for one velocity state.
//!
//! Run: `cargo bench --bench friction -- --warm-up-time 1 --measurement-time 3`.
//! Target: under 100 ns for all 11 regularised forces.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix2, Vector2};
use nereis::friction::{LinkEnvironment, Preset, Regularization};

/// Number of links of the reference prototype.
const LINKS: usize = 11;

fn setup() -> ([LinkEnvironment; LINKS], [Vector2<f64>; LINKS]) {
    let law = Preset::FineSandSingleBladeTransverse.contact_law();
    let link = LinkEnvironment::new(law, 0.033).expect("valid preset and mass");
    // A travelling-wave-like state: tangential 0.3-6.3 mm/s, normal up to +-5 mm/s, with
    // components below 2.2 v_b = 2.2 mm/s (so exp is evaluated; 5 of the 22) and one at rest.
    let v = core::array::from_fn(|i| {
        let s = i as f64 / (LINKS - 1) as f64;
        let phase = 2.0 * std::f64::consts::PI * s;
        Vector2::new(3e-3 * (1.0 + phase.cos()) + 3e-4, 5e-3 * phase.sin())
    });
    (core::array::from_fn(|_| link.clone()), v)
}

fn forces(c: &mut Criterion) {
    let (links, v) = setup();
    let reg = Regularization::default();
    c.bench_function("friction/general-law/11-links/force", |b| {
        let mut out = [Vector2::<f64>::zeros(); LINKS];
        b.iter(|| {
            let links = black_box(&links);
            let v = black_box(&v);
            for i in 0..LINKS {
                out[i] = links[i].force(&v[i], &reg);
            }
            black_box(&out);
        })
    });
    // The same links in sliding well above v_b (the Stribeck term is below an ulp of mu and
    // exp is skipped): the cost of the law without exp.
    let fast: [Vector2<f64>; LINKS] =
        core::array::from_fn(|i| Vector2::new(8e-3 + 1e-3 * i as f64, -6e-3 - 5e-4 * i as f64));
    c.bench_function("friction/general-law/11-links/force-sliding", |b| {
        let mut out = [Vector2::<f64>::zeros(); LINKS];
        b.iter(|| {
            let links = black_box(&links);
            let v = black_box(&fast);
            for i in 0..LINKS {
                out[i] = links[i].force(&v[i], &reg);
            }
            black_box(&out);
        })
    });
    c.bench_function("friction/general-law/11-links/force+jacobian", |b| {
        let mut out = [(Vector2::<f64>::zeros(), Matrix2::<f64>::zeros()); LINKS];
        b.iter(|| {
            let links = black_box(&links);
            let v = black_box(&v);
            for i in 0..LINKS {
                out[i] = links[i].force_and_jacobian(&v[i], &reg);
            }
            black_box(&out);
        })
    });
}

criterion_group!(benches, forces);
criterion_main!(benches);
