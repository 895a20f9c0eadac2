//! Per-cycle cost of the chain dynamics (issue targets, 11-link reference robot, forward gait,
//! A = 30 deg, f = 1 Hz, phi_lag = 2 pi / 11, default accuracy):
//! fine-sand law (5) full dynamics <= 0.5 ms; viscous (3) full dynamics <= 50 us;
//! quasi-static viscous <= 50 us; quasi-static Coulomb box <= 200 us.
//!
//! The `cycle/error_controlled/*` benches run the full dynamics at
//! `Accuracy::error_controlled()` (tolerance 5e-7); each prints its work per cycle (accepted and
//! rejected steps, Newton iterations, whole-chain force evaluations) before timing;
//! `cycle/error_controlled/viscous_radau5` is the viscous case with the opt-in Radau IIA
//! integrator (`Integrator::Radau5`).
//!
//! `cargo bench --bench dynamics -- --measurement-time 5 cycle/error_controlled`
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nereis::dynamics::{
    Accuracy, Chain, Environment, InitialVelocity, Integrator, Locomotor, QuasiStatic, Simulation,
};
use nereis::friction::{ContactLaw, Preset};
use nereis::gaits::{PaperGait, one_wavelength_phase_lag};
use nereis::se2::Pose;

fn gait() -> PaperGait {
    PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).expect("valid gait")
}

fn bench_cycle<L: Locomotor>(c: &mut Criterion, name: &str, mut model: L) {
    model.advance_to(2.0).expect("warm-up");
    if let Some(before) = model.run_stats() {
        model.advance_to(3.0).expect("cycle");
        let after = model.run_stats().expect("stats");
        println!(
            "{name}: per cycle {} accepted, {} rejected steps, {} Newton iterations, {} force evaluations, {} line-search evaluations",
            after.steps_accepted - before.steps_accepted,
            after.steps_rejected - before.steps_rejected,
            after.newton_iterations - before.newton_iterations,
            after.force_evaluations - before.force_evaluations,
            after.line_search_evaluations - before.line_search_evaluations
        );
    }
    c.bench_function(name, |b| {
        b.iter(|| {
            let t = model.time();
            model.advance_to(t + 1.0).expect("cycle");
            black_box(model.centre_of_mass())
        })
    });
}

fn dynamics(c: &mut Criterion) {
    let chain = Chain::prototype_11_link();
    let acc = Accuracy::default();
    let sand = Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law())
        .expect("env");
    let viscous =
        Environment::uniform(&chain, ContactLaw::viscous(0.44, 0.22).expect("law")).expect("env");
    let coulomb = Environment::uniform(&chain, ContactLaw::coulomb_box(0.44, 0.22).expect("law"))
        .expect("env");
    let start = Pose::identity();
    let rest = InitialVelocity::Rest;
    let ec = Accuracy::error_controlled();
    for (name, env) in [
        ("cycle/error_controlled/fine_sand", &sand),
        ("cycle/error_controlled/coulomb", &coulomb),
        ("cycle/error_controlled/viscous", &viscous),
    ] {
        bench_cycle(
            c,
            name,
            Simulation::new(chain.clone(), env.clone(), gait(), ec, start, rest).expect("sim"),
        );
    }
    bench_cycle(
        c,
        "cycle/error_controlled/viscous_radau5",
        Simulation::new(chain.clone(), viscous.clone(), gait(), ec, start, rest)
            .expect("sim")
            .with_integrator(Integrator::Radau5)
            .expect("radau"),
    );
    bench_cycle(
        c,
        "cycle/dynamic/fine_sand",
        Simulation::new(chain.clone(), sand, gait(), acc, start, rest).expect("sim"),
    );
    bench_cycle(
        c,
        "cycle/dynamic/viscous",
        Simulation::new(chain.clone(), viscous.clone(), gait(), acc, start, rest).expect("sim"),
    );
    bench_cycle(
        c,
        "cycle/dynamic/coulomb",
        Simulation::new(chain.clone(), coulomb.clone(), gait(), acc, start, rest).expect("sim"),
    );
    bench_cycle(
        c,
        "cycle/quasi_static/viscous",
        QuasiStatic::new(chain.clone(), viscous, gait(), acc, start).expect("qs"),
    );
    bench_cycle(
        c,
        "cycle/quasi_static/coulomb",
        QuasiStatic::new(chain, coulomb, gait(), acc, start).expect("qs"),
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = dynamics
}
criterion_main!(benches);
