//! The exact stick-slip step ([`StickSlip::Exact`]) allocates nothing: a counting global
//! allocator around `Simulation::step`. Only allocations made by the stepping thread itself are
//! counted (the test harness's own threads may allocate at any time).
#![allow(unsafe_code)] // a GlobalAlloc impl is unsafe by definition; it only forwards to System.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use chain_dynamics::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use resistive_friction::{ContactLaw, Preset};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Const-initialised and without a destructor, so reading it never allocates.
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

#[test]
fn exact_stepping_does_not_allocate() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut sims = Vec::new();
    for law in [
        Preset::FineSandSingleBladeTransverse.contact_law(),
        ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
        ContactLaw::viscous(0.44, 0.22).unwrap(),
    ] {
        let env = Environment::uniform(&chain, law).unwrap();
        let mut sim = Simulation::new(
            chain.clone(),
            env,
            gait.clone(),
            Accuracy::fixed_steps_per_cycle(256),
            Pose::identity(),
            InitialVelocity::Rest,
        )
        .unwrap()
        .with_stick_slip(StickSlip::Exact)
        .unwrap();
        sim.step().unwrap();
        sims.push(sim);
    }
    let mut torques = [0.0; 10];
    COUNTING.with(|c| c.set(true));
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for sim in &mut sims {
        for _ in 0..300 {
            sim.step().unwrap();
            sim.joint_torques(&mut torques).unwrap();
        }
        sim.advance_to(1.2345).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(false));
    assert_eq!(
        after - before,
        0,
        "the exact step allocated {} times",
        after - before
    );
}
