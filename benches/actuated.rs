//! Per-cycle cost of the actuated model (issue 17 targets: the 11-link reference robot, one
//! cycle, fine sand <= 2 ms, viscous <= 100 us), the joints driven by Hitec HS-81 servo models
//! (4.8 V preset) following the forward gait A = 30 deg, f = 1 Hz, phi_lag = 2 pi / 11, at the
//! default accuracy (the laws' automatic fixed steps: 32 a cycle viscous, 6400 with stiction).
//! Each bench prints its work per cycle (steps, Newton iterations, force evaluations) first.
//!
//! `cargo bench --bench actuated -- --measurement-time 5`
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nereis::dynamics::{
    Accuracy, ActuatedSimulation, ActuatedStart, Chain, Environment, Locomotor,
};
use nereis::friction::{ContactLaw, Preset};
use nereis::gaits::{PaperGait, one_wavelength_phase_lag};
use nereis::se2::Pose;
use nereis::servo::{ServoActuation, ServoPreset, Supply};

fn model(env: Environment) -> ActuatedSimulation<ServoActuation<PaperGait>> {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).expect("gait");
    let start = ActuatedStart::on_gait(&gait, Pose::identity()).expect("start");
    let servos =
        ServoActuation::uniform(gait, ServoPreset::HitecHs81.params(Supply::V4_8)).expect("servos");
    ActuatedSimulation::new(chain, env, servos, Accuracy::default(), Some(1.0), start)
        .expect("model")
}

fn bench_cycle<L: Locomotor>(c: &mut Criterion, name: &str, mut model: L) {
    model.advance_to(2.0).expect("warm-up");
    if let Some(before) = model.run_stats() {
        model.advance_to(3.0).expect("cycle");
        let after = model.run_stats().expect("stats");
        println!(
            "{name}: per cycle {} accepted, {} rejected steps, {} Newton iterations, {} force evaluations",
            after.steps_accepted - before.steps_accepted,
            after.steps_rejected - before.steps_rejected,
            after.newton_iterations - before.newton_iterations,
            after.force_evaluations - before.force_evaluations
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

fn actuated(c: &mut Criterion) {
    let chain = Chain::prototype_11_link();
    let sand = Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law())
        .expect("env");
    let viscous =
        Environment::uniform(&chain, ContactLaw::viscous(0.44, 0.22).expect("law")).expect("env");
    bench_cycle(c, "actuated/cycle/viscous", model(viscous));
    bench_cycle(c, "actuated/cycle/fine_sand", model(sand));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = actuated
}
criterion_main!(benches);
