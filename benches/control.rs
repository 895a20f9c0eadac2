//! One 50 Hz control tick on fine sand (issue 16 target: at least 100x faster than real time,
//! i.e. under 200 us for the 20 ms tick): the 11-link robot, forward gait A 30 deg, f 1 Hz, one
//! wavelength, driven online (`CommandedGait`) by the heading controller (target 30 deg), at
//! `Accuracy::error_controlled()` (tolerance 5e-7) and at the default accuracy (fixed steps from
//! the laws: 6400 per cycle, so 128 per tick). The tick is what
//! `nereis_control::run` does at each tick: synchronise the source, read the sensor, update the
//! controller, apply its command (a C2 blend) and advance the dynamics by 20 ms.
//!
//! Each bench prints its work per tick (steps, Newton iterations, force evaluations) first.
//!
//! `cargo bench --bench control -- --measurement-time 5`
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nereis::control::{
    Controller, HeadingController, HeadingGains, Plant, Sensor, TurnMap, TurnSense,
};
use nereis::dynamics::{Accuracy, Chain, Environment, InitialVelocity, Simulation};
use nereis::friction::Preset;
use nereis::gaits::{CommandedGait, GaitKind, GaitParams, one_wavelength_phase_lag};
use nereis::se2::Pose;

fn control(c: &mut Criterion) {
    bench_tick(
        c,
        "control/tick_50hz/fine_sand/error_controlled",
        Accuracy::error_controlled(),
    );
    bench_tick(
        c,
        "control/tick_50hz/fine_sand/fixed_step",
        Accuracy::default(),
    );
}

fn bench_tick(c: &mut Criterion, name: &str, accuracy: Accuracy) {
    let chain = Chain::prototype_11_link();
    let sand = Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law())
        .expect("env");
    let base = GaitParams {
        amplitude_rad: 30f64.to_radians(),
        frequency_hz: 1.0,
        phase_lag_rad: one_wavelength_phase_lag(11),
        offset_rad: 0.0,
    };
    let gait = CommandedGait::paper(GaitKind::Forward, 11, base).expect("gait");
    let mut sim = Simulation::new(
        chain,
        sand,
        gait,
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .expect("sim");
    let mut ctl = HeadingController::new(
        HeadingGains::default(),
        TurnMap::linear(
            TurnSense::PositivePsiTurnsClockwise,
            26f64.to_radians(),
            15f64.to_radians(),
        )
        .expect("map"),
        base,
        30f64.to_radians(),
    )
    .expect("controller");
    let tick = 1.0 / ctl.rate_hz();
    let mut sensor = Sensor::new(11, tick, 2.0).expect("sensor");
    let mut k: u64 = 0;
    let mut one_tick = |sim: &mut Simulation<CommandedGait>| {
        sim.sync_source().expect("sync");
        let sensed = sensor.read(&*sim, sim.time_scale()).expect("read");
        let decision = ctl.update(sensed);
        if let Some(cmd) = decision.command {
            sim.apply(&cmd).expect("apply");
        }
        k += 1;
        sim.advance_to(k as f64 * tick).expect("tick");
        black_box(sim.centre_of_mass())
    };
    // Warm up into the steady gait (2 s).
    for _ in 0..100 {
        one_tick(&mut sim);
    }
    // The work of one tick, averaged over the next second (50 ticks).
    let before = sim.run_stats();
    for _ in 0..50 {
        one_tick(&mut sim);
    }
    let after = sim.run_stats();
    let per_tick = |a: u64, b: u64| (a - b) as f64 / 50.0;
    println!(
        "{name}: per tick {:.1} accepted, {:.1} rejected steps, {:.1} Newton iterations, {:.1} force evaluations",
        per_tick(after.steps_accepted, before.steps_accepted),
        per_tick(after.steps_rejected, before.steps_rejected),
        per_tick(after.newton_iterations, before.newton_iterations),
        per_tick(after.force_evaluations, before.force_evaluations),
    );
    c.bench_function(name, |b| b.iter(|| one_tick(&mut sim)));
}

criterion_group!(benches, control);
criterion_main!(benches);
