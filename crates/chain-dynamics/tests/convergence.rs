//! The default accuracy gives stride lengths within 0.5 % of the converged value for the paper's
//! laws (11-link robot, f = 1 Hz, phi_lag = 2 pi / 11): the reference runs take 8x the steps and,
//! for the Coulomb-type laws, a 10x smaller regularisation.

use chain_dynamics::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use resistive_friction::{ContactLaw, Preset, Regularization};

fn stride(law: &ContactLaw, amplitude_deg: f64, accuracy: Accuracy) -> f64 {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, *law).unwrap();
    let gait =
        PaperGait::forward_deg(11, amplitude_deg, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut sim = Simulation::new(
        chain,
        env,
        gait,
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    sim.advance_to(4.0).unwrap();
    let a = sim.centre_of_mass();
    sim.advance_to(5.0).unwrap();
    (sim.centre_of_mass() - a).norm()
}

fn check(law: ContactLaw, amplitude_deg: f64) {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, law).unwrap();
    let default = Accuracy::default();
    let steps = default.steps_per_cycle_for(&env);
    let fine = Accuracy {
        steps_per_cycle: Some(8 * steps),
        regularization: Some(
            Regularization::new(Regularization::default().velocity_scale() / 10.0).unwrap(),
        ),
        ..default
    };
    let s = stride(&law, amplitude_deg, default);
    let s_ref = stride(&law, amplitude_deg, fine);
    let err = (s - s_ref).abs() / s_ref;
    assert!(
        err < 5e-3,
        "{law:?} A = {amplitude_deg}: default {s} vs converged {s_ref} ({:.3} %)",
        err * 100.0
    );
}

#[test]
fn viscous_default_accuracy() {
    for a in [10.0, 30.0, 50.0] {
        check(ContactLaw::viscous(0.88, 0.22).unwrap(), a);
        check(ContactLaw::viscous(0.22, 0.88).unwrap(), a);
    }
}

#[test]
fn coulomb_default_accuracy() {
    for a in [10.0, 30.0, 50.0] {
        check(ContactLaw::coulomb_box(0.88, 0.22).unwrap(), a);
    }
}

#[test]
fn fine_sand_default_accuracy() {
    for a in [10.0, 30.0, 40.0, 50.0] {
        check(Preset::FineSandSingleBladeTransverse.contact_law(), a);
    }
}
