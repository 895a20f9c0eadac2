//! Issue 27 (item 3): the steady-state test is consistent with the integration tolerance.
//! Under error control consecutive cycles of a periodic steady state differ by noise of the
//! size of the integration error; with absolute tolerances of 1e-6 (body lengths, rad) fixed
//! whatever the integration tolerance, a run at a looser tolerance never counts as steady.

use std::f64::consts::TAU;

use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, Link, Simulation};
use gaits::Serpenoid;
use lie_se2::Pose;
use nereis_metrics::{STEADY_NOISE, SteadyOptions, run_to_steady};
use resistive_friction::Preset;

const N: usize = 20;

/// Links tapering from the tail (40 mm, 30 g) to the head (25 mm, 15 g), on fine sand, one
/// body wave from head to tail at 15 deg, 1 Hz.
fn snake(tolerance: f64) -> Simulation<Serpenoid> {
    let links = (0..N)
        .map(|i| {
            let s = i as f64 / (N - 1) as f64;
            Link::plate(0.040 - 0.015 * s, 0.02, 0.030 - 0.015 * s).unwrap()
        })
        .collect();
    let chain = Chain::new(links).unwrap();
    let amp = [15f64.to_radians(); N - 1];
    let phases: Vec<f64> = (0..N - 1)
        .map(|k| TAU * k as f64 / (N - 1) as f64)
        .collect();
    let gait = Serpenoid::new(1.0, &amp, &phases, &[0.0; N - 1]).unwrap();
    let env =
        Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law()).unwrap();
    Simulation::new(
        chain,
        env,
        gait,
        Accuracy::with_tolerance(tolerance),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap()
}

#[test]
fn a_loose_tolerance_run_becomes_steady_and_agrees_with_a_tight_one() {
    // Before the fix: at 1e-4 not steady in 40 cycles (last change 248x the tolerance).
    let options = SteadyOptions::default();
    let loose = run_to_steady(&mut snake(1e-4), None, &options).unwrap();
    assert!(
        loose.steady,
        "not steady in {} cycles: {}",
        loose.cycles, loose.last_change
    );
    assert!(loose.cycles <= 12, "{} cycles", loose.cycles);
    // The steady cycle it reports is the locomotion's: within the looser test's allowance of a
    // run at a 100x tighter tolerance, which is steady too.
    let tight = run_to_steady(&mut snake(1e-6), None, &options).unwrap();
    assert!(tight.steady);
    let (a, b) = (
        loose.steady_metrics().unwrap(),
        tight.steady_metrics().unwrap(),
    );
    let l = snake(1e-4).chain().body_length();
    let floor = STEADY_NOISE * 1e-4;
    assert!((a.stride_m - b.stride_m).abs() / l < floor + 1e-2 * b.stride_m.abs() / l);
    assert!((a.heading_change_rad - b.heading_change_rad).abs() < floor);
}

#[test]
fn fixed_steps_keep_the_given_tolerances() {
    let o = SteadyOptions::default();
    assert_eq!(o.consistent_with_tolerance(None), o);
    let c = o.consistent_with_tolerance(Some(1e-4));
    assert_eq!(c.atol_stride, STEADY_NOISE * 1e-4);
    assert_eq!(c.atol_heading, STEADY_NOISE * 1e-4);
    assert_eq!(
        (c.atol_power, c.atol_force, c.cycle_rtol),
        (o.atol_power, o.atol_force, o.cycle_rtol)
    );
    // A tight tolerance never loosens the user's.
    assert_eq!(o.consistent_with_tolerance(Some(1e-12)), o);
}
