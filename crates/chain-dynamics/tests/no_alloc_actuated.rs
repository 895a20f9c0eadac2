//! The actuated model's hot path allocates nothing: a counting global allocator around
//! `ActuatedSimulation::step` (viscous and fine sand, a torque feed, fixed steps and error
//! control), counting only the
//! allocations of the stepping thread.
#![allow(unsafe_code)] // a GlobalAlloc impl is unsafe by definition; it only forwards to System.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use chain_dynamics::*;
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
fn actuated_stepping_does_not_allocate() {
    let chain = Chain::prototype_11_link();
    let m = chain.joint_count();
    // A torque feed over one second, 64 samples, repeated with the period.
    let times: Vec<f64> = (0..64).map(|s| s as f64 / 64.0).collect();
    let torques: Vec<f64> = (0..64 * m)
        .map(|i| 5e-3 * ((i / m) as f64 * 0.3 + (i % m) as f64).sin())
        .collect();
    let feed = TorqueFeed::new(times, torques, m, Some(1.0)).unwrap();
    let laws = [
        ContactLaw::viscous(0.44, 0.22).unwrap(),
        Preset::FineSandSingleBladeTransverse.contact_law(),
    ];
    // Fixed steps, and error control (its schedule and buffers are allocated at construction).
    let accuracies = [
        Accuracy::fixed_steps_per_cycle(400),
        Accuracy::with_tolerance(1e-4),
    ];
    for (law, accuracy) in laws
        .iter()
        .flat_map(|l| accuracies.iter().map(move |a| (*l, *a)))
    {
        let env = Environment::uniform(&chain, law).unwrap();
        let mut sim = ActuatedSimulation::new(
            chain.clone(),
            env,
            feed.clone(),
            accuracy,
            Some(1.0),
            ActuatedStart::rest(&chain),
        )
        .unwrap();
        sim.step().unwrap();
        ALLOCATIONS.store(0, Ordering::SeqCst);
        COUNTING.with(|c| c.set(true));
        for _ in 0..200 {
            sim.step().unwrap();
        }
        COUNTING.with(|c| c.set(false));
        assert_eq!(
            ALLOCATIONS.load(Ordering::SeqCst),
            0,
            "{law:?} {accuracy:?}"
        );
    }
}
