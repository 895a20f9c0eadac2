//! The control tick allocates nothing: a counting global allocator around the ticks of the run
//! loop (sensor read, heading controller, command with its C2 blend, 20 ms of dynamics) for the
//! online gait and the CPG. Only the stepping thread's allocations are counted.
#![allow(unsafe_code)] // a GlobalAlloc impl is unsafe by definition; it only forwards to System.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, Simulation};
use gaits::{
    CommandedGait, Cpg, CpgParams, GaitKind, GaitParams, ShapeSource, WaveCommand,
    one_wavelength_phase_lag,
};
use lie_se2::Pose;
use nereis_control::*;
use resistive_friction::Preset;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn ticks<S: ShapeSource>(sim: &mut Simulation<S>, base: GaitParams, n: usize) -> usize {
    let mut ctl = HeadingController::new(
        HeadingGains::default(),
        // The fine-sand map's authority at 15 deg, as a straight line (the table's size does not
        // change what a tick allocates: nothing).
        TurnMap::linear(
            TurnSense::PositivePsiTurnsClockwise,
            26f64.to_radians(),
            15f64.to_radians(),
        )
        .unwrap(),
        base,
        0.5,
    )
    .unwrap();
    let mut sensor = Sensor::new(11, 0.02, 2.0).unwrap();
    let tick =
        |sim: &mut Simulation<S>, ctl: &mut HeadingController, sensor: &mut Sensor, k: usize| {
            sim.sync_source().unwrap();
            let sensed = sensor.read(&*sim, sim.time_scale()).unwrap();
            let d = ctl.update(sensed);
            sim.apply(&d.command.unwrap()).unwrap();
            sim.advance_to(k as f64 * 0.02).unwrap();
        };
    // Warm up (first-use buffers), then count.
    tick(sim, &mut ctl, &mut sensor, 1);
    ALLOCATIONS.store(0, Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    for k in 2..2 + n {
        tick(sim, &mut ctl, &mut sensor, k);
    }
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.load(Ordering::SeqCst)
}

#[test]
fn control_ticks_do_not_allocate() {
    let chain = Chain::prototype_11_link();
    let sand =
        Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law()).unwrap();
    let base = GaitParams {
        amplitude_rad: 0.5,
        frequency_hz: 1.0,
        phase_lag_rad: one_wavelength_phase_lag(11),
        offset_rad: 0.0,
    };
    let gait = CommandedGait::paper(GaitKind::Forward, 11, base).unwrap();
    let mut sim = Simulation::new(
        chain.clone(),
        sand.clone(),
        gait,
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    assert_eq!(ticks(&mut sim, base, 5), 0, "CommandedGait");
    let cpg = Cpg::new(
        WaveCommand::paper(GaitKind::Forward, 11, base).unwrap(),
        CpgParams::default(),
    )
    .unwrap();
    let mut sim = Simulation::new(
        chain,
        sand,
        cpg,
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    assert_eq!(ticks(&mut sim, base, 5), 0, "Cpg");
    assert!(sim.time() > 0.1);
}
