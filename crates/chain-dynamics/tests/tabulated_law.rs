//! The tabulated angle-of-attack law (`resistive_friction::TabulatedLaw`) through the
//! simulator: a table of constants is the box law (4) and moves as it in both models; a
//! granular-form table fitted from Table I's means runs in the dynamic model and is refused by
//! the quasi-static one.

use std::sync::Arc;

use approx::assert_relative_eq;
use chain_dynamics::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use nalgebra::Vector2;
use resistive_friction::{
    AngleFitOptions, AngleRow, AngleSample, ContactLaw, TABLE_I_SINGLE_BLADE, TabulatedLaw,
};

fn gait() -> PaperGait {
    PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap()
}

fn stride<L: Locomotor>(mut model: L) -> Vector2<f64> {
    model.advance_to(1.0).unwrap();
    let a = model.centre_of_mass();
    model.advance_to(2.0).unwrap();
    model.centre_of_mass() - a
}

fn sim(env: Environment) -> Simulation<PaperGait> {
    Simulation::new(
        Chain::prototype_11_link(),
        env,
        gait(),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap()
}

fn quasi_static(env: Environment) -> Result<QuasiStatic<PaperGait>, ChainError> {
    QuasiStatic::new(
        Chain::prototype_11_link(),
        env,
        gait(),
        Accuracy::default(),
        Pose::identity(),
    )
}

#[test]
fn table_of_constants_moves_as_the_box_law_in_both_models() {
    let chain = Chain::prototype_11_link();
    let (mu_t, mu_n) = (0.44, 0.22);
    let table = TabulatedLaw::new(&[
        AngleRow::new(0.0, mu_t, mu_n),
        AngleRow::new(40.0, mu_t, mu_n),
        AngleRow::new(90.0, mu_t, mu_n),
    ])
    .unwrap();
    let tabulated = Environment::uniform_law(&chain, Arc::new(table)).unwrap();
    let shipped =
        Environment::uniform(&chain, ContactLaw::coulomb_box(mu_t, mu_n).unwrap()).unwrap();
    let (a, b) = (stride(sim(tabulated.clone())), stride(sim(shipped.clone())));
    assert!(a.norm() > 1e-4, "{a:?}");
    assert_relative_eq!(a, b, max_relative = 1e-9, epsilon = 1e-9 * a.norm());
    let (a, b) = (
        stride(quasi_static(tabulated).unwrap()),
        stride(quasi_static(shipped).unwrap()),
    );
    assert!(a.norm() > 1e-4, "{a:?}");
    assert_relative_eq!(a, b, max_relative = 1e-9, epsilon = 1e-9 * a.norm());
}

/// Table I's single-blade means with the blades transverse (0.88 along the link, 0.73 across
/// it), fitted in the projected form `(0.88 cos a, 0.73 sin a)`: the dynamic model runs it, and
/// since `mu_N < mu_T` here, as for the box law with the same coefficients, the robot is pushed
/// the same way (the strides point within 30 deg of each other).
#[test]
fn table_i_fit_runs_in_the_dynamic_model() {
    let chain = Chain::prototype_11_link();
    let (par, perp) = TABLE_I_SINGLE_BLADE.quoted_means;
    let fit = TabulatedLaw::fit(
        &[AngleSample::drag(0.0, perp), AngleSample::drag(90.0, par)],
        AngleFitOptions::default(),
    )
    .unwrap();
    let env = Environment::uniform_law(&chain, Arc::new(fit.law)).unwrap();
    assert!(matches!(
        quasi_static(env.clone()),
        Err(ChainError::QuasiStaticUnsupported { .. })
    ));
    let s = stride(sim(env));
    let reference = stride(sim(Environment::uniform(
        &chain,
        ContactLaw::coulomb_box(perp, par).unwrap(),
    )
    .unwrap()));
    assert!(s.iter().all(|v| v.is_finite()) && s.norm() > 1e-4, "{s:?}");
    let cos = s.dot(&reference) / (s.norm() * reference.norm());
    assert!(cos > 30f64.to_radians().cos(), "{s:?} vs {reference:?}");
}
