//! Exact stick-slip ([`StickSlip::Exact`]): every step's solution holds the set-valued law
//! exactly (stuck components at zero velocity with their force inside the bound, sliding ones at
//! their level opposite their velocity); in the inertia-free limit the motion approaches the
//! quasi-static Coulomb LP; and the regularised model approaches it as its band shrinks.

use chain_dynamics::*;
use gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use lie_se2::Pose;
use nalgebra::Vector2;
use proptest::prelude::*;
use resistive_friction::{ContactLaw, GeneralLaw, Preset, Regularization, StribeckParams};

fn exact<G: ShapeTrajectory>(
    chain: &Chain,
    law: ContactLaw,
    gait: G,
    accuracy: Accuracy,
) -> Simulation<G> {
    let env = Environment::uniform(chain, law).unwrap();
    Simulation::new(
        chain.clone(),
        env,
        gait,
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap()
    .with_stick_slip(StickSlip::Exact)
    .unwrap()
}

/// Centre-of-mass displacement over `[t0, t0 + period]`.
fn stride<L: Locomotor>(model: &mut L, t0: f64, period: f64) -> Vector2<f64> {
    model.advance_to(t0).unwrap();
    let a = model.centre_of_mass();
    model.advance_to(t0 + period).unwrap();
    model.centre_of_mass() - a
}

/// One link velocity component's state in its link frame: velocity and force.
fn link_frame<G: ShapeTrajectory>(sim: &Simulation<G>, i: usize) -> (Vector2<f64>, Vector2<f64>) {
    let th = sim.link_pose(i).unwrap().theta();
    let (t, n) = (
        Vector2::new(th.cos(), th.sin()),
        Vector2::new(-th.sin(), th.cos()),
    );
    let v = sim.link_velocity(i).unwrap();
    let f = sim.link_force(i).unwrap();
    (
        Vector2::new(v.dot(&t), v.dot(&n)),
        Vector2::new(f.dot(&t), f.dot(&n)),
    )
}

/// The exact law's conditions at the end of the last step, on every link component with a
/// Coulomb-type part of levels within `[mu W, sigma W]`: a stuck component has zero velocity
/// (to rounding) and a force inside `[-sigma W, sigma W]`; a sliding one a force opposing its
/// velocity with a magnitude between `mu W` and `sigma W` (no band: never a force below the
/// level at a small velocity). Returns the number of stuck components.
fn check_exact_law<G: ShapeTrajectory>(
    sim: &Simulation<G>,
    mu: [f64; 2],
    sigma: [f64; 2],
    weight: f64,
) -> usize {
    let mut stuck = 0;
    let vscale = 1e-12 * sim.chain().body_length();
    for i in 0..sim.chain().link_count() {
        let (u, f) = link_frame(sim, i);
        let flags = sim.stuck(i).unwrap();
        for k in 0..2 {
            let (uk, fk) = (u[k], f[k]);
            let tol = 1e-9 * weight;
            if flags[k] {
                stuck += 1;
                assert!(uk.abs() <= vscale, "link {i} comp {k}: stuck but u = {uk}");
                assert!(
                    fk.abs() <= sigma[k] * weight + tol,
                    "link {i} comp {k}: stick force {fk} beyond sigma W = {}",
                    sigma[k] * weight
                );
            } else if uk.abs() <= vscale {
                // At zero velocity outside the stuck set (at the instant of break-away or
                // stick onset, or a row dependent on three stuck ones): the force must still be
                // one the rest set allows.
                assert!(
                    fk.abs() <= sigma[k] * weight + tol,
                    "link {i} comp {k}: force {fk} at zero velocity beyond sigma W"
                );
            } else {
                assert!(
                    fk * uk.signum() < 0.0,
                    "link {i} comp {k}: force {fk} does not oppose u = {uk}"
                );
                assert!(
                    fk.abs() >= mu[k] * weight - tol && fk.abs() <= sigma[k] * weight + tol,
                    "link {i} comp {k}: sliding force {fk} outside [mu W, sigma W] at u = {uk}"
                );
            }
        }
    }
    stuck
}

#[test]
fn stuck_and_sliding_components_hold_the_exact_coulomb_law() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut sim = exact(
        &chain,
        ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
        gait,
        Accuracy::fixed_steps_per_cycle(256),
    );
    let w = 0.033 * 9.81;
    let mut stuck = 0;
    for _ in 0..512 {
        sim.step().unwrap();
        stuck += check_exact_law(&sim, [0.44, 0.22], [0.44, 0.22], w);
    }
    // The case exercises sticking (links hold while others slide).
    assert!(stuck > 100, "only {stuck} stuck component-steps");
    assert_eq!(sim.run_stats().regularization, 0.0);
    assert!(sim.run_stats().friction_solver_iterations > 0);
}

#[test]
fn fine_sand_breaks_away_at_the_static_level() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut sim = exact(
        &chain,
        Preset::FineSandSingleBladeTransverse.contact_law(),
        gait,
        Accuracy::fixed_steps_per_cycle(512),
    );
    let w = 0.033 * 9.81;
    // Blades transverse: tangential {mu 0.88, sigma 1.18}, normal {mu 0.73, sigma 1.08}.
    let mut stuck = 0;
    for _ in 0..1024 {
        sim.step().unwrap();
        stuck += check_exact_law(&sim, [0.88, 0.73], [1.18, 1.08], w);
    }
    assert!(stuck > 100, "only {stuck} stuck component-steps");
}

/// The inertia-free limit: with a slower gait the accelerations fall as `f^2` against `mu g`,
/// and the exact dynamic stride approaches the quasi-static Coulomb LP's (an independent
/// formulation: dissipation minimisation, no time stepping of momentum).
#[test]
fn a_slow_gait_approaches_the_quasi_static_lp() {
    let chain = Chain::prototype_11_link();
    let law = ContactLaw::coulomb_box(0.44, 0.22).unwrap();
    let mut errors = Vec::new();
    for f in [0.2, 0.05] {
        let period = 1.0 / f;
        let gait = PaperGait::forward_deg(11, 30.0, f, one_wavelength_phase_lag(11)).unwrap();
        let acc = Accuracy::fixed_steps_per_cycle(400);
        let mut qs = QuasiStatic::new(
            chain.clone(),
            Environment::uniform(&chain, law).unwrap(),
            gait.clone(),
            acc,
            Pose::identity(),
        )
        .unwrap();
        let mut dy = exact(&chain, law, gait, acc);
        let sq = stride(&mut qs, period, period);
        let sd = stride(&mut dy, 2.0 * period, period);
        errors.push((sd - sq).norm() / sq.norm());
    }
    assert!(errors[0] < 2e-2, "f 0.2 Hz: {errors:?}");
    // Four times slower: the inertial part 16 times smaller (allowing for the discretisation).
    assert!(errors[1] < errors[0] / 6.0, "{errors:?}");
}

/// As the band shrinks, the regularised step (same BDF2 steps, Newton on the ramp) approaches
/// the exact step: the stride over a cycle from rest, on Coulomb and on fine sand.
#[test]
fn the_regularised_model_approaches_the_exact_one_as_the_band_shrinks() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    for law in [
        ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
        Preset::FineSandSingleBladeTransverse.contact_law(),
    ] {
        let steps = 400;
        let mut reference = exact(
            &chain,
            law,
            gait.clone(),
            Accuracy::fixed_steps_per_cycle(steps),
        );
        let se = stride(&mut reference, 0.0, 1.0);
        let mut diffs = Vec::new();
        for eps in [1e-3, 1e-4, 1e-5, 1e-6, 1e-7] {
            let acc = Accuracy {
                regularization: Some(Regularization::new(eps).unwrap()),
                ..Accuracy::fixed_steps_per_cycle(steps)
            };
            let mut reg = Simulation::new(
                chain.clone(),
                Environment::uniform(&chain, law).unwrap(),
                gait.clone(),
                acc,
                Pose::identity(),
                InitialVelocity::Rest,
            )
            .unwrap();
            let sr = stride(&mut reg, 0.0, 1.0);
            diffs.push((sr - se).norm() / se.norm());
        }
        // First order in the band (measured: 10x per decade below 1e-4 m/s on both laws).
        for w in diffs.windows(2) {
            assert!(
                w[1] < w[0] / 3.0,
                "{law:?}: not shrinking with the band: {diffs:?}"
            );
        }
        assert!(diffs[4] < 1e-5, "{law:?}: {diffs:?}");
    }
}

/// Every exact step is solved at its first try (no step retried as halves). Before the
/// solver took a move of a few ulps towards the piece's minimiser as arrival, it cycled there
/// until its iteration cap at two steps of this run (t = 2.501 s and 3.495 s).
#[test]
fn exact_steps_are_solved_without_retries() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut sim = exact(
        &chain,
        ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
        gait,
        Accuracy::fixed_steps_per_cycle(2048),
    );
    sim.advance_to(2.6).unwrap();
    let stats = sim.run_stats();
    assert_eq!(stats.steps_rejected, 0, "{stats:?}");
}

#[test]
fn unsupported_settings_are_refused() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let env = Environment::uniform(&chain, ContactLaw::coulomb_box(0.4, 0.2).unwrap()).unwrap();
    let controlled = Simulation::new(
        chain.clone(),
        env,
        gait.clone(),
        Accuracy::error_controlled(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let err = controlled.with_stick_slip(StickSlip::Exact).unwrap_err();
    assert!(
        matches!(err, ChainError::ExactStickUnsupported { .. })
            && err.to_string().contains("fixed steps"),
        "{err}"
    );
    let circle = Environment::uniform(&chain, ContactLaw::friction_circle(0.3).unwrap()).unwrap();
    let sim = Simulation::new(
        chain,
        circle,
        gait,
        Accuracy::fixed_steps_per_cycle(64),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let err = sim.with_stick_slip(StickSlip::Exact).unwrap_err();
    assert!(err.to_string().contains("separable"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]
    /// Random robots, laws (with and without stiction, anisotropic) and gaits: at every step a
    /// stuck component's force is inside its bound and its velocity zero, and a sliding one's
    /// force is at a level opposite its velocity at the step's end, so a velocity that changed
    /// sign within a step is never left with the force of its old side.
    #[test]
    fn every_step_holds_the_set_valued_law(
        links in 3usize..10,
        mu_t in 0.05f64..1.0,
        mu_n in 0.05f64..1.0,
        stiction in 0.0f64..0.5,
        amplitude in 10.0f64..50.0,
        frequency in 0.3f64..2.0,
        steps in 48usize..300,
        mass in 0.005f64..0.2,
    ) {
        let chain = Chain::uniform(links, Link::plate(0.035, 0.022, mass).unwrap()).unwrap();
        let side = |mu: f64| StribeckParams::new(mu, mu * (1.0 + stiction), 0.0, 1e-3).unwrap();
        let law = ContactLaw::general(
            GeneralLaw::symmetric(side(mu_t)).unwrap(),
            GeneralLaw::symmetric(side(mu_n)).unwrap(),
        )
        .unwrap();
        let lag = one_wavelength_phase_lag(links);
        let gait = PaperGait::forward_deg(links, amplitude, frequency, lag).unwrap();
        let mut sim = exact(&chain, law, gait, Accuracy::fixed_steps_per_cycle(steps));
        let w = mass * 9.81;
        let (mu, sigma) = ([mu_t, mu_n], [mu_t * (1.0 + stiction), mu_n * (1.0 + stiction)]);
        let mut signs: Vec<[f64; 2]> = vec![[0.0; 2]; links];
        let mut reversals = 0;
        for _ in 0..(2 * steps) {
            sim.step().unwrap();
            check_exact_law(&sim, mu, sigma, w);
            for (i, s) in signs.iter_mut().enumerate() {
                let (u, f) = link_frame(&sim, i);
                let stuck = sim.stuck(i).unwrap();
                for k in 0..2 {
                    let at_rest = stuck[k] || u[k].abs() <= 1e-12 * sim.chain().body_length();
                    let now = if at_rest { 0.0 } else { u[k].signum() };
                    if now != 0.0 && s[k] != 0.0 && now != s[k] {
                        // Reversed within the step without sticking: the force is the new side's.
                        reversals += 1;
                        prop_assert!(f[k] * now < 0.0);
                    }
                    s[k] = now;
                }
            }
        }
        let _ = reversals;
    }
}
