//! Probes for instruction counts (not run by default): one error-controlled cycle of the
//! 11-link robot (A 30 deg, f 1 Hz) after a two-cycle warm-up, on fine sand, Coulomb and viscous
//! ground, at the default tolerance. Run one under callgrind for a load-independent cost:
//!
//! `cargo test --release -p chain-dynamics --test cycle_probe --no-run`, then
//! `valgrind --tool=callgrind <test binary> --ignored --exact probe_fine_sand`
//! (the warm-up's share is the same before and after a change; subtract a warm-up-only run
//! for the cycle alone). Each prints its cycle's work (steps, Newton iterations, evaluations).

use chain_dynamics::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use resistive_friction::{ContactLaw, Preset};

fn probe(law: ContactLaw, cycles: f64) {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, law).unwrap();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut sim = Simulation::new(
        chain,
        env,
        gait,
        // `PROBE_TOL` (e.g. 1e-4): another tolerance than the default.
        std::env::var("PROBE_TOL")
            .ok()
            .and_then(|t| t.parse().ok())
            .map_or(Accuracy::error_controlled(), Accuracy::with_tolerance),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    sim.advance_to(2.0).unwrap();
    let before = sim.run_stats();
    sim.advance_to(2.0 + cycles).unwrap();
    let after = sim.run_stats();
    println!(
        "per {cycles} cycle(s): {} accepted, {} rejected steps, {} Newton iterations, {} force evaluations, com {:?}",
        after.steps_accepted - before.steps_accepted,
        after.steps_rejected - before.steps_rejected,
        after.newton_iterations - before.newton_iterations,
        after.force_evaluations - before.force_evaluations,
        sim.centre_of_mass()
    );
}

#[test]
#[ignore = "a probe for callgrind"]
fn probe_fine_sand() {
    probe(Preset::FineSandSingleBladeTransverse.contact_law(), 1.0);
}

#[test]
#[ignore = "a probe for callgrind"]
fn probe_coulomb() {
    probe(ContactLaw::coulomb_box(0.44, 0.22).unwrap(), 1.0);
}

#[test]
#[ignore = "a probe for callgrind"]
fn probe_viscous() {
    probe(ContactLaw::viscous(0.44, 0.22).unwrap(), 1.0);
}

/// The warm-up alone (subtract from a probe's count for the cycle's).
#[test]
#[ignore = "a probe for callgrind"]
fn probe_warm_up_only_fine_sand() {
    probe(Preset::FineSandSingleBladeTransverse.contact_law(), 0.0);
}

/// The warm-up alone on Coulomb ground.
#[test]
#[ignore = "a probe for callgrind"]
fn probe_warm_up_only_coulomb() {
    probe(ContactLaw::coulomb_box(0.44, 0.22).unwrap(), 0.0);
}
