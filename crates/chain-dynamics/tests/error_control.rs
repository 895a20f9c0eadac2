//! Error control: its error estimate against closed forms and converged runs, the work it
//! reports, and the fixed-step warnings.

mod common;

use chain_dynamics::*;
use common::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::{Pose, Twist};
use nalgebra::Vector2;
use resistive_friction::{ContactLaw, Preset};

fn paper_gait() -> PaperGait {
    PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap()
}

/// Isotropic viscous drag with the same c/m on every link: the world linear momentum decays as
/// `P(0) exp(-(c/m) t)` whatever the shape does (closed form). Under error control the error
/// follows the tolerance: below 30 tol (relative to `|P(0)|`) at 1e-3 and 1e-6, and 1e-3 -> 1e-6
/// cuts it by more than 30x (measured 63x; a third-order local error per step gives global
/// errors ~ tol^(2/3), 100x).
#[test]
fn error_follows_the_tolerance_against_a_closed_form() {
    let chain = Chain::prototype_11_link();
    let c = 0.22;
    let env = Environment::uniform(&chain, ContactLaw::viscous(c, c).unwrap()).unwrap();
    let rate = c / chain.links()[0].mass();
    let error = |tol: f64| {
        let mut sim = Simulation::new(
            chain.clone(),
            env.clone(),
            paper_gait(),
            Accuracy::with_tolerance(tol),
            Pose::identity(),
            InitialVelocity::Body(Twist::new(0.02, 0.01, 0.0)),
        )
        .unwrap();
        let momentum = |sim: &Simulation<PaperGait>| {
            (0..11)
                .map(|i| sim.link_velocity(i).unwrap() * chain.links()[i].mass())
                .sum::<Vector2<f64>>()
        };
        let p0 = momentum(&sim);
        sim.advance_to(0.5).unwrap();
        let exact = p0 * (-rate * 0.5).exp();
        (
            // Relative to the initial momentum (the scale of the state; it decays 28x by 0.5 s).
            (momentum(&sim) - exact).norm() / p0.norm(),
            sim.run_stats(),
        )
    };
    let (e3, s3) = error(1e-3);
    let (e6, s6) = error(1e-6);
    assert!(e3 < 30.0 * 1e-3, "tol 1e-3: error {e3:e}");
    assert!(e6 < 30.0 * 1e-6, "tol 1e-6: error {e6:e}");
    assert!(e6 * 30.0 < e3, "1e-3: {e3:e}, 1e-6: {e6:e}");
    // More steps for the tighter tolerance (measured 3.8x).
    assert!(s6.steps_accepted > 3 * s3.steps_accepted, "{s3:?} {s6:?}");
    assert_eq!(s3.tolerance, Some(1e-3));
    assert_eq!(s3.fixed_step, None);
    assert!(s3.newton_iterations >= s3.steps_accepted + s3.steps_rejected);
    assert!(s3.force_evaluations >= s3.newton_iterations);
}

fn stride(env: &Environment, accuracy: Accuracy) -> (f64, RunStats) {
    let mut sim = Simulation::new(
        Chain::prototype_11_link(),
        env.clone(),
        paper_gait(),
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    sim.advance_to(2.0).unwrap();
    let a = sim.centre_of_mass();
    sim.advance_to(3.0).unwrap();
    ((sim.centre_of_mass() - a).norm(), sim.run_stats())
}

/// Through stick-slip switches (Coulomb box law and fine sand): the stride at the default
/// tolerance is within 0.3 % of a run at a 100x tighter tolerance (and so a 100x narrower band),
/// and the looser tolerance 1e-3 is further off than the default.
#[test]
fn switches_do_not_break_the_error_control() {
    let chain = Chain::prototype_11_link();
    for law in [
        ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
        Preset::FineSandSingleBladeTransverse.contact_law(),
    ] {
        let env = Environment::uniform(&chain, law).unwrap();
        let default = Accuracy::error_controlled();
        let (s_ref, _) = stride(&env, default.tightened(100.0));
        let (s, stats) = stride(&env, default);
        let (s_loose, _) = stride(&env, Accuracy::with_tolerance(1e-3));
        let err = (s - s_ref).abs() / s_ref;
        let err_loose = (s_loose - s_ref).abs() / s_ref;
        assert!(err < 3e-3, "{law:?}: {s} vs {s_ref} ({err:e})");
        assert!(
            err < err_loose,
            "{law:?}: default {err:e}, 1e-3 {err_loose:e}"
        );
        assert!(
            stats.steps_rejected > 0,
            "switches cost rejected steps: {stats:?}"
        );
        assert!(!stats.coarse_fixed_step);
    }
}

/// A step rejected by the error control with a switch inside it is retried ending before the
/// switch, not only shortened by the controller (which mostly left the switch inside and was
/// rejected again: the estimate sees the force's jump, which falls as the step, not its cube).
/// Cycle 3 of the 11-link robot at the default tolerance: before this, Coulomb rejected 971
/// steps for 1407 accepted (0.69 per accepted step) and fine sand 930 for 2453 (0.38); with it
/// 512 for 1216 (0.42) and 691 for 2391 (0.29).
#[test]
fn a_rejected_step_holding_a_switch_is_retried_before_it() {
    let chain = Chain::prototype_11_link();
    for (law, bound) in [
        (ContactLaw::coulomb_box(0.44, 0.22).unwrap(), 0.5),
        (Preset::FineSandSingleBladeTransverse.contact_law(), 0.33),
    ] {
        let env = Environment::uniform(&chain, law).unwrap();
        let mut sim = Simulation::new(
            chain.clone(),
            env,
            paper_gait(),
            Accuracy::error_controlled(),
            Pose::identity(),
            InitialVelocity::Rest,
        )
        .unwrap();
        sim.advance_to(2.0).unwrap();
        let before = sim.run_stats();
        sim.advance_to(3.0).unwrap();
        let after = sim.run_stats();
        let accepted = after.steps_accepted - before.steps_accepted;
        let rejected = after.steps_rejected - before.steps_rejected;
        assert!(
            (rejected as f64) < bound * accepted as f64,
            "{law:?}: {rejected} rejected for {accepted} accepted steps a cycle"
        );
    }
}

/// A user-set fixed step coarser than the laws' choice is flagged; the automatic one is not.
#[test]
fn coarse_fixed_steps_are_flagged() {
    let chain = Chain::prototype_11_link();
    let sand =
        Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law()).unwrap();
    let flag = |acc: Accuracy| {
        Simulation::new(
            chain.clone(),
            sand.clone(),
            paper_gait(),
            acc,
            Pose::identity(),
            InitialVelocity::Rest,
        )
        .unwrap()
        .run_stats()
        .coarse_fixed_step
    };
    assert!(flag(Accuracy::fixed_steps_per_cycle(16)));
    assert!(flag(Accuracy {
        time_step: Some(1e-2),
        ..Accuracy::default()
    }));
    assert!(!flag(Accuracy::default()));
    assert!(!flag(Accuracy::fixed_steps_per_cycle(6400)));
    assert!(!flag(Accuracy::error_controlled()));
}

/// Without a period the automatic fixed step follows the shape's time scale (twice the
/// frequencies, half the step), not a constant.
#[test]
fn aperiodic_fixed_step_follows_the_gait() {
    let mut rng = TestRng(3);
    let chain = random_chain(&mut rng, 6);
    let env = Environment::uniform(&chain, ContactLaw::coulomb_box(0.4, 0.3).unwrap()).unwrap();
    let slow = random_wiggle(&mut rng, 5);
    let mut fast = slow.clone();
    fast.freq.iter_mut().for_each(|f| *f *= 2.0);
    let step = |g: Wiggle| {
        Simulation::new(
            chain.clone(),
            env.clone(),
            g,
            Accuracy::default(),
            Pose::identity(),
            InitialVelocity::Rest,
        )
        .unwrap()
        .nominal_step()
    };
    let (h_slow, h_fast) = (step(slow), step(fast));
    approx::assert_relative_eq!(h_slow, 2.0 * h_fast, max_relative = 1e-9);
}

#[test]
fn bad_tolerances_are_typed_errors() {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.1, 0.1).unwrap()).unwrap();
    for tol in [0.0, -1e-3, 0.5, f64::NAN] {
        let err = Simulation::new(
            chain.clone(),
            env.clone(),
            paper_gait(),
            Accuracy::with_tolerance(tol),
            Pose::identity(),
            InitialVelocity::Rest,
        )
        .unwrap_err();
        assert!(
            matches!(err, ChainError::InvalidOption { .. }) && err.to_string().contains("1e-10"),
            "{err}"
        );
    }
}
