//! The quasi-static Coulomb model allocates nothing per step on long chains too: its
//! line-search buffers are sized for the `2N` terms at construction (a 161-link snake, whose
//! 322 terms overflowed the former fixed 64-entry buffer). Same counting allocator as
//! `no_alloc.rs`: only the stepping thread's allocations are counted.
#![allow(unsafe_code)] // a GlobalAlloc impl is unsafe by definition; it only forwards to System.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use chain_dynamics::*;
use gaits::PaperGait;
use lie_se2::Pose;
use resistive_friction::ContactLaw;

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

#[test]
fn long_chain_quasi_static_steps_do_not_allocate() {
    let n = 161;
    let chain = Chain::uniform(n, Link::plate(0.01, 0.005, 0.002).unwrap()).unwrap();
    let env = Environment::uniform(&chain, ContactLaw::coulomb_box(0.22, 0.66).unwrap()).unwrap();
    let gait = PaperGait::forward_deg(n, 6.0, 1.0, 4.0 * std::f64::consts::PI / n as f64).unwrap();
    let mut qs = QuasiStatic::new(chain, env, gait, Accuracy::default(), Pose::identity()).unwrap();
    let mut torques = vec![0.0; n - 1];
    qs.step().unwrap();
    COUNTING.with(|c| c.set(true));
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for _ in 0..200 {
        qs.step().unwrap();
        qs.joint_torques(&mut torques).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(false));
    assert_eq!(
        after - before,
        0,
        "the hot path allocated {} times",
        after - before
    );
}
