//! The quasi-static model against closed-form facts and against the dynamic model's limit.

mod common;

use chain_dynamics::*;
use common::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use nalgebra::{DVector, Vector2};
use resistive_friction::ContactLaw;

fn stride<L: Locomotor>(sim: &mut L, period: f64, cycles: usize) -> Vector2<f64> {
    sim.advance_to(period * (cycles - 1) as f64).unwrap();
    let a = sim.centre_of_mass();
    sim.advance_to(period * cycles as f64).unwrap();
    sim.centre_of_mass() - a
}

/// The environment's net force and moment vanish at every instant (the defining property).
#[test]
fn forces_balance_at_every_instant() {
    for law in [
        ContactLaw::viscous(0.3, 0.1).unwrap(),
        ContactLaw::coulomb_box(0.4, 0.2).unwrap(),
    ] {
        let mut rng = TestRng(5);
        let chain = random_chain(&mut rng, 9);
        let env = Environment::uniform(&chain, law).unwrap();
        let gait = PaperGait::forward_deg(9, 35.0, 1.0, one_wavelength_phase_lag(9)).unwrap();
        let mut qs = QuasiStatic::new(
            chain.clone(),
            env,
            gait,
            Accuracy::default(),
            Pose::identity(),
        )
        .unwrap();
        for _ in 0..100 {
            qs.step().unwrap();
            let (mut f, mut m) = (Vector2::zeros(), 0.0);
            for (i, fi) in qs.link_forces_body().iter().enumerate() {
                let p = qs.data().link_position(i).unwrap();
                f += fi;
                m += p.x * fi.y - p.y * fi.x;
            }
            assert!(
                f.norm() < 1e-12 && m.abs() < 1e-13,
                "net force {f:?}, moment {m}"
            );
        }
    }
}

/// Coulomb box law: the quasi-static velocity minimises the dissipation. Checked against random
/// perturbations of the body velocity (the dissipation must not decrease) and the Coulomb forces
/// lie in their boxes.
#[test]
fn coulomb_velocity_minimises_dissipation() {
    let chain = Chain::prototype_11_link();
    let (mu_t, mu_n) = (0.5, 0.22);
    let env = Environment::uniform(&chain, ContactLaw::coulomb_box(mu_t, mu_n).unwrap()).unwrap();
    let gait = PaperGait::forward_deg(11, 40.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut qs = QuasiStatic::new(
        chain.clone(),
        env,
        gait,
        Accuracy::default(),
        Pose::identity(),
    )
    .unwrap();
    let mut rng = TestRng(9);
    for _ in 0..50 {
        for _ in 0..5 {
            qs.step().unwrap();
        }
        let xi = qs.body_velocity();
        let dissipation = |xi: &lie_se2::Twist| -> f64 {
            (0..11)
                .map(|i| {
                    let u = link_velocity(qs.data(), i, xi).unwrap();
                    let t = qs.data().link_tangent(i).unwrap();
                    let n = Vector2::new(-t.y, t.x);
                    chain.links()[i].mass()
                        * 9.81
                        * (mu_t * u.dot(&t).abs() + mu_n * u.dot(&n).abs())
                })
                .sum()
        };
        let d0 = dissipation(&xi);
        for _ in 0..20 {
            let dx = lie_se2::Twist::new(
                rng.range(-1e-3, 1e-3),
                rng.range(-1e-3, 1e-3),
                rng.range(-3e-2, 3e-2),
            );
            assert!(
                dissipation(&(xi + dx)) >= d0 - 1e-12,
                "a perturbed velocity dissipates less"
            );
        }
        for (i, f) in qs.link_forces_body().iter().enumerate() {
            let t = qs.data().link_tangent(i).unwrap();
            let w = chain.links()[i].mass() * 9.81;
            assert!(f.dot(&t).abs() <= mu_t * w * (1.0 + 1e-12));
            assert!(f.dot(&Vector2::new(-t.y, t.x)).abs() <= mu_n * w * (1.0 + 1e-12));
        }
    }
}

/// Viscous: the body velocity is linear in r', xi = -A_v(r) r', with the resistive connection.
#[test]
fn viscous_connection_gives_the_velocity() {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.5, 0.22).unwrap()).unwrap();
    let gait = PaperGait::turning_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11), 10.0).unwrap();
    let mut qs = QuasiStatic::new(chain, env, gait, Accuracy::default(), Pose::identity()).unwrap();
    for _ in 0..7 {
        qs.step().unwrap();
    }
    let a = qs.viscous_connection().unwrap();
    let xi = -(a * DVector::from_column_slice(qs.data().joint_rates()));
    let got = qs.body_velocity();
    assert!(
        (xi[0] - got.vx).abs() < 1e-14
            && (xi[1] - got.vy).abs() < 1e-14
            && (xi[2] - got.omega).abs() < 1e-12
    );
}

/// The dynamic model tends to the quasi-static one as inertia vanishes: viscous with the link
/// masses (hence the relaxation time m / c) scaled down 1000x.
#[test]
fn dynamic_tends_to_quasi_static_viscous() {
    let law = ContactLaw::viscous(0.44, 0.22).unwrap();
    let light = Chain::uniform(11, Link::plate(0.035, 0.022, 0.033e-3).unwrap()).unwrap();
    let heavy = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let acc = Accuracy {
        steps_per_cycle: Some(200),
        ..Accuracy::default()
    };
    let mut qs = QuasiStatic::new(
        light.clone(),
        Environment::uniform(&light, law).unwrap(),
        gait.clone(),
        acc,
        Pose::identity(),
    )
    .unwrap();
    let mut dl = Simulation::new(
        light.clone(),
        Environment::uniform(&light, law).unwrap(),
        gait.clone(),
        acc,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let mut dh = Simulation::new(
        heavy.clone(),
        Environment::uniform(&heavy, law).unwrap(),
        gait,
        acc,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let sq = stride(&mut qs, 1.0, 3).norm();
    let sl = stride(&mut dl, 1.0, 3).norm();
    let sh = stride(&mut dh, 6.0, 6).norm();
    assert!(
        (sl - sq).abs() < 1e-4 * sq,
        "light dynamic {sl} vs quasi-static {sq}"
    );
    // With the real 33 g links inertia matters at the percent level (relaxation time 0.15 s).
    assert!(
        (sh - sq).abs() > 2e-3 * sq,
        "inertia should show at 33 g: {sh} vs {sq}"
    );
}

/// Coulomb: inertia enters only through the ratio of accelerations to mu g, so the limit is a
/// slow gait. At f = 0.1 Hz the dynamic stride is within 1 % of the quasi-static one.
#[test]
fn dynamic_tends_to_quasi_static_coulomb() {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, ContactLaw::coulomb_box(0.44, 0.22).unwrap()).unwrap();
    let gait = PaperGait::forward_deg(11, 30.0, 0.1, one_wavelength_phase_lag(11)).unwrap();
    let acc = Accuracy {
        steps_per_cycle: Some(800),
        ..Accuracy::default()
    };
    let mut qs = QuasiStatic::new(
        chain.clone(),
        env.clone(),
        gait.clone(),
        acc,
        Pose::identity(),
    )
    .unwrap();
    let mut dy = Simulation::new(
        chain,
        env,
        gait,
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let sq = stride(&mut qs, 10.0, 2).norm();
    let sd = stride(&mut dy, 10.0, 3).norm();
    assert!(
        (sd - sq).abs() < 1e-2 * sq,
        "dynamic {sd} vs quasi-static {sq}"
    );
}

#[test]
fn unsupported_laws_are_refused() {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(
        &chain,
        resistive_friction::Preset::FineSandSingleBladeTransverse.contact_law(),
    )
    .unwrap();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, 0.5).unwrap();
    let err =
        QuasiStatic::new(chain, env, gait, Accuracy::default(), Pose::identity()).unwrap_err();
    assert!(
        matches!(err, ChainError::QuasiStaticUnsupported { .. }),
        "{err}"
    );
}
