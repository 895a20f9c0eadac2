//! The Radau IIA integrator ([`Integrator::Radau5`]) against independent checks: the BDF2
//! integrator (another state formulation: world momentum and a trapezoidal pose) run to a much
//! tighter tolerance, the conservation of momentum with no environment forces, and the settings
//! it refuses.

use chain_dynamics::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::{Pose, Twist, Wrench};
use resistive_friction::ContactLaw;

fn sim(law: ContactLaw, accuracy: Accuracy, integrator: Integrator) -> Simulation<PaperGait> {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let env = Environment::uniform(&chain, law).unwrap();
    Simulation::new(
        chain,
        env,
        gait,
        accuracy,
        Pose::new(0.3, -0.2, 0.4),
        InitialVelocity::Rest,
    )
    .unwrap()
    .with_integrator(integrator)
    .unwrap()
}

#[test]
fn radau_agrees_with_a_much_tighter_bdf2_run_and_takes_far_fewer_steps() {
    for (c_t, c_n) in [(0.5, 1.0), (0.05, 0.3)] {
        let law = ContactLaw::viscous(c_t, c_n).unwrap();
        let mut radau = sim(law, Accuracy::error_controlled(), Integrator::Radau5);
        let mut bdf2 = sim(law, Accuracy::error_controlled(), Integrator::Bdf2);
        let mut reference = sim(law, Accuracy::with_tolerance(1e-9), Integrator::Bdf2);
        for s in [&mut radau, &mut bdf2, &mut reference] {
            s.advance_to(2.0).unwrap();
        }
        let mut converged = sim(law, Accuracy::with_tolerance(1e-10), Integrator::Radau5);
        converged.advance_to(2.0).unwrap();
        let l = reference.chain().body_length();
        let off = |a: &Simulation<PaperGait>, b: &Simulation<PaperGait>| {
            let (v, w) = (a.body_velocity(), b.body_velocity());
            (
                (a.centre_of_mass() - b.centre_of_mass()).norm() / l,
                (a.heading() - b.heading()).abs(),
                (v.vx - w.vx).hypot(v.vy - w.vy) / l,
            )
        };
        // The two formulations converge to one solution: BDF2 at 1e-9 is within about 2e-7 (L,
        // rad) of it after two cycles (measured against Radau at 1e-10).
        let (dc, dth, dv) = off(&converged, &reference);
        assert!(
            dc < 5e-7 && dth < 5e-7 && dv < 5e-7,
            "c_n {c_n}: {dc:e} L, {dth:e} rad, {dv:e} L/s"
        );
        // Radau at the default tolerance: within 1e-9 of its converged value (measured 6e-10),
        // 1e-4 of the tolerance, where BDF2 at the same tolerance is 1e-5 off.
        let (dc, dth, dv) = off(&radau, &converged);
        assert!(
            dc < 5e-9 && dth < 5e-9 && dv < 5e-8,
            "c_n {c_n}: {dc:e} L, {dth:e} rad, {dv:e} L/s"
        );
        // And more accurately than BDF2 at the same tolerance, in far fewer steps.
        let (dc_bdf2, _, _) = off(&bdf2, &converged);
        assert!(100.0 * dc < dc_bdf2, "{dc:e} against BDF2's {dc_bdf2:e}");
        let (r, b) = (radau.run_stats(), bdf2.run_stats());
        assert!(
            5 * r.steps_accepted < b.steps_accepted,
            "Radau {} steps, BDF2 {}",
            r.steps_accepted,
            b.steps_accepted
        );
        assert!(r.force_evaluations < b.force_evaluations);
        // The step's end lands on the requested time.
        assert_eq!(radau.time(), 2.0);
        assert_eq!(radau.integrator(), Integrator::Radau5);
    }
}

#[test]
fn with_no_environment_forces_the_world_momentum_is_conserved_to_rounding() {
    // A shape change in the void from a moving start: the centre of mass moves in a straight
    // line at the start's speed, whatever the steps.
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 40.0, 1.5, one_wavelength_phase_lag(11)).unwrap();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.0, 0.0).unwrap()).unwrap();
    let start = Twist::new(0.02, -0.01, 0.3);
    let mut sim = Simulation::new(
        chain,
        env,
        gait,
        Accuracy::with_tolerance(1e-6),
        Pose::new(1.0, 2.0, -0.3),
        InitialVelocity::Body(start),
    )
    .unwrap()
    .with_integrator(Integrator::Radau5)
    .unwrap();
    let p0 = sim.world_momentum();
    let c0 = sim.centre_of_mass();
    let m = sim.chain().total_mass();
    sim.advance_to(1.7).unwrap();
    let p1 = sim.world_momentum();
    let linear = |w: &Wrench| nalgebra::Vector2::new(w.fx, w.fy);
    assert!(
        (linear(&p1) - linear(&p0)).norm() < 1e-15,
        "{p0:?} -> {p1:?}"
    );
    assert!((p1.tau - p0.tau).abs() < 1e-15, "{p0:?} -> {p1:?}");
    let expected = c0 + linear(&p0) * (1.7 / m);
    assert!((sim.centre_of_mass() - expected).norm() < 1e-12);
}

#[test]
fn fixed_steps_and_exact_stick_are_refused_with_a_reason() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let env = Environment::uniform(&chain, ContactLaw::coulomb_box(0.44, 0.22).unwrap()).unwrap();
    let make = |accuracy| {
        Simulation::new(
            chain.clone(),
            env.clone(),
            gait.clone(),
            accuracy,
            Pose::identity(),
            InitialVelocity::Rest,
        )
        .unwrap()
    };
    let fixed = make(Accuracy::fixed_steps_per_cycle(256));
    let err = fixed.with_integrator(Integrator::Radau5).unwrap_err();
    assert!(matches!(err, ChainError::IntegratorUnsupported { .. }));
    assert!(err.to_string().contains("tolerance"), "{err}");
    let exact = make(Accuracy::fixed_steps_per_cycle(256))
        .with_stick_slip(StickSlip::Exact)
        .unwrap();
    assert!(exact.with_integrator(Integrator::Radau5).is_err());
    let mut stepped = make(Accuracy::error_controlled());
    stepped.step().unwrap();
    let err = stepped.with_integrator(Integrator::Radau5).unwrap_err();
    assert!(err.to_string().contains("before the first step"), "{err}");
    // BDF2 stays available and is the default.
    let plain = make(Accuracy::error_controlled());
    assert_eq!(plain.integrator(), Integrator::Bdf2);
}

#[test]
fn the_dense_output_inside_a_step_agrees_with_a_run_that_stops_there() {
    let law = ContactLaw::viscous(0.5, 1.0).unwrap();
    let mut sim = sim(law, Accuracy::error_controlled(), Integrator::Radau5);
    sim.advance_to(1.3).unwrap();
    let t0 = sim.time();
    sim.step().unwrap();
    let (t1, com1, heading1) = (sim.time(), sim.centre_of_mass(), sim.heading());
    let force1 = sim.link_force(10).unwrap();
    // Inside the last step (about 14 ms here).
    let t = t0 + 0.6 * (t1 - t0);
    let (com, heading, force, time) = sim
        .within_last_step(t, |s| {
            (
                s.centre_of_mass(),
                s.heading(),
                s.link_force(10).unwrap(),
                s.time(),
            )
        })
        .unwrap()
        .expect("Radau has dense output");
    assert_eq!(time, t);
    // An independent run to `t` (its own steps, landing there).
    let mut other = sim_at(law, t);
    let l = other.chain().body_length();
    assert!((com - other.centre_of_mass()).norm() < 1e-8 * l);
    assert!((heading - other.heading()).abs() < 1e-8);
    assert!((force - other.link_force(10).unwrap()).norm() < 1e-5 * force.norm().max(1e-3));
    // The simulation is unchanged, bit for bit.
    assert_eq!(sim.time(), t1);
    assert_eq!(sim.centre_of_mass(), com1);
    assert_eq!(sim.heading(), heading1);
    assert_eq!(sim.link_force(10).unwrap(), force1);
    // Outside the last step, and with BDF2: no dense output.
    assert!(sim.within_last_step(t1 + 1e-3, |_| ()).unwrap().is_none());
    assert!(sim.within_last_step(1.0, |_| ()).unwrap().is_none());
    other.advance_to(t + 0.01).unwrap();
    let mut bdf2 = self::sim(law, Accuracy::error_controlled(), Integrator::Bdf2);
    bdf2.advance_to(0.5).unwrap();
    assert!(bdf2.within_last_step(0.4999, |_| ()).unwrap().is_none());
}

fn sim_at(law: ContactLaw, t: f64) -> Simulation<PaperGait> {
    let mut s = sim(law, Accuracy::error_controlled(), Integrator::Radau5);
    s.advance_to(t).unwrap();
    s
}
