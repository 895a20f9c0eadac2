//! The hot path allocates nothing: a counting global allocator around `Simulation::step` and
//! `QuasiStatic::step`. Only allocations made by the stepping thread itself are counted (the test
//! harness's own threads may allocate at any time, and did on a loaded CI machine).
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
fn stepping_does_not_allocate() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let sand =
        Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law()).unwrap();
    let mut sim = Simulation::new(
        chain.clone(),
        sand,
        gait.clone(),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let coulomb = Environment::uniform(&chain, ContactLaw::coulomb_box(0.5, 0.2).unwrap()).unwrap();
    // Error control, across two period boundaries (where the step schedule is swapped).
    let mut adaptive = Simulation::new(
        chain.clone(),
        coulomb.clone(),
        gait.clone(),
        Accuracy::with_tolerance(1e-3),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    adaptive.step().unwrap();
    // Radau IIA on a viscous law, across two period boundaries.
    let viscous = Environment::uniform(&chain, ContactLaw::viscous(0.5, 1.0).unwrap()).unwrap();
    let mut radau = Simulation::new(
        chain.clone(),
        viscous,
        gait.clone(),
        Accuracy::error_controlled(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap()
    .with_integrator(Integrator::Radau5)
    .unwrap();
    radau.step().unwrap();
    let mut qs =
        QuasiStatic::new(chain, coulomb, gait, Accuracy::default(), Pose::identity()).unwrap();
    let mut torques = [0.0; 10];
    sim.step().unwrap();
    qs.step().unwrap();
    COUNTING.with(|c| c.set(true));
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for _ in 0..500 {
        sim.step().unwrap();
        sim.joint_torques(&mut torques).unwrap();
        qs.step().unwrap();
        qs.joint_torques(&mut torques).unwrap();
    }
    sim.advance_to(1.2345).unwrap();
    adaptive.advance_to(2.5).unwrap();
    radau.advance_to(2.5).unwrap();
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(false));
    assert_eq!(
        after - before,
        0,
        "the hot path allocated {} times",
        after - before
    );
}
