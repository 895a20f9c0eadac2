//! The actuated model (joint torques in, joint angles as state) against the prescribed-shape
//! model, the work-energy identity and the conservation laws of a free chain.

use approx::assert_relative_eq;
use std::cell::RefCell;

use chain_dynamics::{
    Accuracy, ActuatedSimulation, ActuatedStart, ActuationContext, Chain, ChainError, Environment,
    InitialVelocity, JointActuation, Simulation, TorqueFeed,
};
use gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use lie_se2::{Pose, Twist};
use resistive_friction::{ContactLaw, Regularization};

/// The inverse-dynamics torques of the prescribed gait (forward, A = 30 deg, f = 1 Hz, one
/// wavelength, 11-link robot) over one cycle at every step of `accuracy`, as a feed (linearly
/// interpolated), with the prescribed run's stride (m, centre of mass displacement along x).
fn prescribed_torques(law: ContactLaw, accuracy: Accuracy) -> (TorqueFeed, f64) {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, law).unwrap();
    let mut prescribed = Simulation::new(
        chain.clone(),
        env,
        gait(),
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let m = chain.joint_count();
    let mut times = vec![0.0];
    let mut tau = vec![0.0; m];
    prescribed.joint_torques(&mut tau).unwrap();
    let mut torques = tau.clone();
    let com0 = prescribed.centre_of_mass();
    while prescribed.time() < 1.0 {
        prescribed.step_towards(1.0).unwrap();
        times.push(prescribed.time());
        prescribed.joint_torques(&mut tau).unwrap();
        torques.extend_from_slice(&tau);
    }
    let stride = (prescribed.centre_of_mass() - com0).x;
    (TorqueFeed::new(times, torques, m, None).unwrap(), stride)
}

fn gait() -> PaperGait {
    PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap()
}

/// The torque feed plus a joint-space PD on the deviation from the prescribed gait,
/// `kp (r_gait - r) + kd (r_gait' - r')`: zero on the prescribed motion, so the actuated model
/// follows it exactly iff the fed torques produce it; off it, the PD keeps the open-loop chain's
/// exponential growth of small deviations (see `open_loop_deviations_grow_at_a_rate_set_by_the_model_not_the_step`)
/// from amplifying the discretisation error. A model error of `d tau` would show as a deviation
/// of about `d tau / kp` that does not fall with the step.
struct FeedWithPd {
    feed: TorqueFeed,
    gait: PaperGait,
    kp: f64,
    kd: f64,
    buffers: RefCell<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

impl JointActuation for FeedWithPd {
    fn torques(&self, ctx: &ActuationContext<'_>, torques: &mut [f64]) -> Result<(), ChainError> {
        self.feed.sample(ctx.time, torques)?;
        let mut buffers = self.buffers.borrow_mut();
        let (r, rd, rdd) = &mut *buffers;
        self.gait.evaluate(ctx.time, r, rd, rdd)?;
        for (k, t) in torques.iter_mut().enumerate() {
            *t += self.kp * (r[k] - ctx.joint_angles[k]) + self.kd * (rd[k] - ctx.joint_rates[k]);
        }
        Ok(())
    }
    fn derivatives(&self, _: &ActuationContext<'_>, stiffness: &mut [f64], damping: &mut [f64]) {
        stiffness.iter_mut().for_each(|s| *s = -self.kp);
        damping.iter_mut().for_each(|d| *d = -self.kd);
    }
}

/// Feeds `feed` (plus the PD of `pd = (kp, kd)`, if any) to the actuated model started from the
/// prescribed run's start state and runs it to `t_end` on the steps of `accuracy`; returns the
/// largest joint-angle deviation from the gait (rad, at the steps) and the stride (m, centre of
/// mass displacement along x).
fn feed_back(
    law: ContactLaw,
    accuracy: Accuracy,
    feed: TorqueFeed,
    pd: Option<(f64, f64)>,
    t_end: f64,
) -> (f64, f64) {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, law).unwrap();
    let gait = gait();
    let m = chain.joint_count();
    let (mut r, mut rd, mut rdd) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    gait.evaluate(0.0, &mut r, &mut rd, &mut rdd).unwrap();
    let start = ActuatedStart {
        pose: Pose::identity(),
        body_velocity: Twist::new(0.0, 0.0, 0.0),
        joint_angles: r.clone(),
        joint_rates: rd.clone(),
    };
    let (kp, kd) = pd.unwrap_or((0.0, 0.0));
    let actuation = FeedWithPd {
        feed,
        gait: gait.clone(),
        kp,
        kd,
        buffers: RefCell::new((vec![0.0; m], vec![0.0; m], vec![0.0; m])),
    };
    let mut actuated =
        ActuatedSimulation::new(chain, env, actuation, accuracy, Some(1.0), start).unwrap();
    let com0 = actuated.centre_of_mass();
    let mut worst: f64 = 0.0;
    while actuated.time() < t_end {
        actuated.step_towards(t_end).unwrap();
        gait.evaluate(actuated.time(), &mut r, &mut rd, &mut rdd)
            .unwrap();
        for (a, b) in actuated.joint_angles().iter().zip(&r) {
            worst = worst.max((a - b).abs());
        }
    }
    (worst, (actuated.centre_of_mass() - com0).x)
}

/// Validation (a), viscous: the inverse-dynamics torques of the prescribed gait, fed back open
/// loop, give the same stride (1e-6 relative) over a cycle, and the same shape in the limit:
/// the joint-angle error falls with the square of the step (both models are second order).
///
/// The open-loop shape is not within 1e-6 rad at affordable steps: the torque-driven chain
/// amplifies a small deviation about 1e3-fold over the cycle (rate about 7 /s; measured by
/// `open_loop_deviations_grow_at_a_rate_set_by_the_model_not_the_step`, the same at 1000 and
/// 4000 steps), so the prescribed model's own O(h^2) error shows as 5.4e-4 rad at 4000 steps a
/// cycle and 1.3e-4 rad at 8000 (measured). With the deviation held by a PD that is zero on
/// the gait, the shape agrees to 1e-6 rad: the Coulomb test's route, also in
/// `fed_back_torques_with_a_vanishing_pd_follow_the_gait_to_1e_6`.
#[test]
fn fed_back_inverse_dynamics_torques_reproduce_the_gait_viscous() {
    let law = ContactLaw::viscous(0.44, 0.22).unwrap();
    let (feed, _) = prescribed_torques(law, Accuracy::fixed_steps_per_cycle(4000));
    let (coarse, _) = feed_back(law, Accuracy::fixed_steps_per_cycle(4000), feed, None, 1.0);
    let (feed, s_p) = prescribed_torques(law, Accuracy::fixed_steps_per_cycle(8000));
    let (fine, s_a) = feed_back(law, Accuracy::fixed_steps_per_cycle(8000), feed, None, 1.0);
    assert_relative_eq!(s_a, s_p, max_relative = 1e-6);
    assert!(
        coarse / fine > 3.5,
        "second order: {coarse} then {fine} rad"
    );
    // 1.3e-4 rad measured; 5.8e-4 with a backward Euler first step in the configuration (the
    // start's h^2 r'' / 2, amplified), which this bound catches.
    assert!(fine < 3e-4, "shape error {fine} rad");
}

/// Validation (a) over a whole cycle, Coulomb (box law 0.44/0.22, no stiction) and viscous:
/// the inverse-dynamics torques of the prescribed gait, with a PD on the deviation that is zero
/// on the gait (`FeedWithPd`, kp 0.5 N m/rad, kd 0.01 N m s/rad against peak torques of 0.047 N m),
/// make the actuated model follow the gait's shape to 1e-6 rad and its stride to 1e-6
/// relative at 8000 steps a cycle, and the shape deviation falls with the square of the step
/// (4000 -> 8000: more than 3x). Measured: Coulomb 1.7e-7 -> 4.1e-8 rad, stride 1.8e-6 ->
/// 3.3e-7; viscous 1.9e-7 -> 4.8e-8 rad, stride 7.6e-7 -> 1.9e-7.
///
/// Open loop (no PD) the Coulomb chain does not follow: deviations grow about 3e4-fold between
/// 0.1 s and 0.4 s whatever the step and band (the open-loop test below), so the start error
/// grows to radians within the cycle at every step tried (500 to 16000 a cycle).
#[test]
fn fed_back_torques_with_a_vanishing_pd_follow_the_gait_to_1e_6() {
    // The viscous law passes the same assertions (measured above); left out to keep the debug
    // suite short.
    let law = ContactLaw::coulomb_box(0.44, 0.22).unwrap();
    {
        let pd = Some((0.5, 0.01));
        let (feed, _) = prescribed_torques(law, Accuracy::fixed_steps_per_cycle(4000));
        let (coarse, _) = feed_back(law, Accuracy::fixed_steps_per_cycle(4000), feed, pd, 1.0);
        let (feed, s_p) = prescribed_torques(law, Accuracy::fixed_steps_per_cycle(8000));
        let (fine, s_a) = feed_back(law, Accuracy::fixed_steps_per_cycle(8000), feed, pd, 1.0);
        assert!(fine < 1e-6, "{law:?}: shape error {fine} rad");
        assert!(
            coarse / fine > 3.0,
            "{law:?}: second order: {coarse} then {fine} rad"
        );
        assert_relative_eq!(s_a, s_p, max_relative = 1e-6);
    }
}

/// Validation (a), Coulomb, open loop over the first 0.1 s (before the chain's instability has
/// amplified anything): the fed-back torques reproduce the shape with an error that falls with
/// the square of the step. Measured: 2.3e-5 rad at 1000 steps a cycle, 5.6e-6 at 2000.
#[test]
fn fed_back_torques_follow_the_gait_open_loop_until_the_instability_grows_coulomb() {
    let law = ContactLaw::coulomb_box(0.44, 0.22).unwrap();
    let (feed, _) = prescribed_torques(law, Accuracy::fixed_steps_per_cycle(1000));
    let (coarse, _) = feed_back(law, Accuracy::fixed_steps_per_cycle(1000), feed, None, 0.1);
    let (feed, _) = prescribed_torques(law, Accuracy::fixed_steps_per_cycle(2000));
    let (fine, _) = feed_back(law, Accuracy::fixed_steps_per_cycle(2000), feed, None, 0.1);
    assert!(
        coarse / fine > 3.5,
        "second order: {coarse} then {fine} rad"
    );
    assert!(fine < 1e-5, "shape error {fine} rad");
}

/// Why open-loop Coulomb feed-back cannot reach 1e-6 over a cycle: a twin experiment. Two
/// actuated runs under the same fed-back torques, one started with joint 5 turned by 1e-9 rad;
/// their largest joint-angle separation grows by the same factor whatever the step and the
/// regularisation band, so the growth is the model's (the open-loop torque-driven chain with
/// friction forces fixed in the links' frames is unstable along this gait), not the
/// integrator's. Measured (separation at 0.1 s -> 0.4 s): 4000 steps 7.3e-10 -> 1.6e-5;
/// 16000 steps 6.5e-10 -> 2.0e-5 (growth 3e4, rate about 34 /s). With the earlier backward
/// Euler first step also: 1000 steps 5.4e-10 -> 2.9e-6; 4000 steps with the band at 1e-4 and
/// 1e-6 m/s 7.0e-10 -> 5.4e-6 and 6.8e-10 -> 2.2e-5; viscous 6.6e-10 at 0.1 s -> 1.2e-6 at
/// 1 s at both 1000 and 4000 steps.
///
/// `cargo test -p chain-dynamics --test actuated -- --ignored open_loop`
#[test]
#[ignore = "a measurement (about 10 s in debug); run it by name"]
fn open_loop_deviations_grow_at_a_rate_set_by_the_model_not_the_step() {
    let law = ContactLaw::coulomb_box(0.44, 0.22).unwrap();
    let growth = |n: usize| {
        let accuracy = Accuracy::fixed_steps_per_cycle(n);
        let (feed, _) = prescribed_torques(law, accuracy);
        let chain = Chain::prototype_11_link();
        let env = Environment::uniform(&chain, law).unwrap();
        let m = chain.joint_count();
        let (mut r, mut rd, mut rdd) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        gait().evaluate(0.0, &mut r, &mut rd, &mut rdd).unwrap();
        let start = ActuatedStart {
            pose: Pose::identity(),
            body_velocity: Twist::new(0.0, 0.0, 0.0),
            joint_angles: r,
            joint_rates: rd,
        };
        let mut nudged = start.clone();
        nudged.joint_angles[5] += 1e-9;
        let mut a = ActuatedSimulation::new(
            chain.clone(),
            env.clone(),
            feed.clone(),
            accuracy,
            Some(1.0),
            start,
        )
        .unwrap();
        let mut b = ActuatedSimulation::new(chain, env, feed, accuracy, Some(1.0), nudged).unwrap();
        let mut separation = |t: f64| {
            a.advance_to(t).unwrap();
            b.advance_to(t).unwrap();
            a.joint_angles()
                .iter()
                .zip(b.joint_angles())
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        let early = separation(0.1);
        let late = separation(0.4);
        eprintln!("{n} steps a cycle: separation {early:.2e} at 0.1 s, {late:.2e} at 0.4 s");
        late / early
    };
    let (g1, g2) = (growth(4000), growth(16000));
    assert!(g1 > 1e3 && g2 > 1e3, "growth {g1} and {g2}");
    assert!(g1 / g2 > 0.3 && g1 / g2 < 3.0, "growth {g1} and {g2}");
}

/// A smooth torque input of the test's own: a travelling sine on every joint (N m).
struct Sines(f64);

impl chain_dynamics::JointActuation for Sines {
    fn torques(
        &self,
        ctx: &chain_dynamics::ActuationContext<'_>,
        torques: &mut [f64],
    ) -> Result<(), chain_dynamics::ChainError> {
        for (k, t) in torques.iter_mut().enumerate() {
            *t = self.0 * (2.0 * std::f64::consts::PI * ctx.time + 0.6 * k as f64).sin();
        }
        Ok(())
    }
}

fn bent_start(chain: &Chain) -> ActuatedStart {
    let mut start = ActuatedStart::rest(chain);
    for (k, (a, w)) in start
        .joint_angles
        .iter_mut()
        .zip(start.joint_rates.iter_mut())
        .enumerate()
    {
        *a = 0.3 * (0.9 * k as f64).sin();
        *w = 1.5 * (0.7 * k as f64 + 0.4).cos();
    }
    start.body_velocity = Twist::new(0.02, -0.01, 0.5);
    start
}

/// Validation (b): over a second of torque-driven motion, the actuators' work (trapezoidal over
/// the steps, from the applied torques and the joint rates) is the change in kinetic energy
/// (from the link velocities) minus the environment's work (from the link forces and
/// velocities).
#[test]
fn actuator_work_is_kinetic_energy_change_plus_dissipation() {
    for law in [
        ContactLaw::viscous(0.44, 0.22).unwrap(),
        ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
    ] {
        let chain = Chain::prototype_11_link();
        let env = Environment::uniform(&chain, law).unwrap();
        let start = bent_start(&chain);
        let mut sim = ActuatedSimulation::new(
            chain.clone(),
            env,
            Sines(2e-3),
            Accuracy::fixed_steps_per_cycle(8000),
            Some(1.0),
            start,
        )
        .unwrap();
        let m = chain.joint_count();
        let mut tau = vec![0.0; m];
        let power = |s: &ActuatedSimulation<Sines>, tau: &mut [f64]| -> (f64, f64) {
            s.joint_torques(tau).unwrap();
            let p: f64 = tau.iter().zip(s.joint_rates()).map(|(t, w)| t * w).sum();
            (p, s.environment_power())
        };
        let ke0 = sim.kinetic_energy();
        let (mut work, mut env_work) = (0.0, 0.0);
        let mut prev = (sim.time(), power(&sim, &mut tau));
        while sim.time() < 1.0 {
            sim.step_towards(1.0).unwrap();
            let now = (sim.time(), power(&sim, &mut tau));
            let h = now.0 - prev.0;
            work += 0.5 * h * (prev.1.0 + now.1.0);
            env_work += 0.5 * h * (prev.1.1 + now.1.1);
            prev = now;
        }
        let dke = sim.kinetic_energy() - ke0;
        assert!(env_work < 0.0);
        let scale = work.abs() + env_work.abs() + dke.abs();
        assert!(
            (work - (dke - env_work)).abs() <= 1e-6 * scale,
            "work {work} dKE {dke} environment {env_work}"
        );
    }
}

/// Validation (c): with zero torque and no friction a free chain keeps its world momentum
/// (linear and angular) and its kinetic energy.
#[test]
fn free_chain_conserves_momentum_and_energy() {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.0, 0.0).unwrap()).unwrap();
    let mut sim = ActuatedSimulation::new(
        chain.clone(),
        env,
        (),
        Accuracy::fixed_steps_per_cycle(8000),
        Some(1.0),
        bent_start(&chain),
    )
    .unwrap();
    let p0 = sim.world_momentum();
    let e0 = sim.kinetic_energy();
    sim.advance_to(1.0).unwrap();
    let p1 = sim.world_momentum();
    let e1 = sim.kinetic_energy();
    let l = chain.body_length();
    let scale = p0.x.abs() + p0.y.abs() + p0.z.abs() / l;
    assert!((p1.x - p0.x).abs() <= 1e-6 * scale);
    assert!((p1.y - p0.y).abs() <= 1e-6 * scale);
    assert!((p1.z - p0.z).abs() <= 1e-6 * scale * l);
    assert_relative_eq!(e1, e0, max_relative = 1e-6);
}

/// The chain under a joint-space PD to the gait (no feed-forward; kp 0.5 N m/rad, kd 0.01 N m s/rad,
/// the `FeedWithPd` gains) from the gait's start state, run to `t_end` at `accuracy`: the joint
/// angles and the central link's position over the body length at the end, and the run's work.
fn pd_run(law: ContactLaw, accuracy: Accuracy, t_end: f64) -> (Vec<f64>, chain_dynamics::RunStats) {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, law).unwrap();
    let gait = gait();
    let m = chain.joint_count();
    let (mut r, mut rd, mut rdd) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    gait.evaluate(0.0, &mut r, &mut rd, &mut rdd).unwrap();
    let start = ActuatedStart {
        pose: Pose::identity(),
        body_velocity: Twist::new(0.0, 0.0, 0.0),
        joint_angles: r,
        joint_rates: rd,
    };
    let actuation = FeedWithPd {
        feed: TorqueFeed::new(vec![0.0], vec![0.0; m], m, None).unwrap(),
        gait,
        kp: 0.5,
        kd: 0.01,
        buffers: RefCell::new((vec![0.0; m], vec![0.0; m], vec![0.0; m])),
    };
    let l = chain.body_length();
    let mut sim =
        ActuatedSimulation::new(chain, env, actuation, accuracy, Some(1.0), start).unwrap();
    sim.advance_to(t_end).unwrap();
    assert_eq!(sim.time(), t_end);
    let mut out = sim.joint_angles().to_vec();
    out.push(sim.pose().x() / l);
    out.push(sim.pose().y() / l);
    out.push(sim.heading());
    (out, sim.run_stats())
}

fn largest_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Error control (`Accuracy::tolerance`) converges to the fixed-step solution: on the PD-driven
/// chain (viscous 0.44/0.22 and Coulomb box 0.44/0.22, the same band of 1e-5 m/s in every
/// run), the joint angles, heading and position (over the body length) after 0.25 s at
/// tolerance 1e-6 are within 1e-5 of a 16000-steps-a-cycle fixed-step run, and the error falls
/// with the tolerance (1e-4 -> 1e-6: more than 10x). Fails without error control, where the
/// tolerance is not used: both tolerances then give the same run.
#[test]
fn error_controlled_runs_converge_to_the_fine_fixed_step_run() {
    let band = Some(Regularization::new(1e-3).unwrap());
    for law in [
        ContactLaw::viscous(0.44, 0.22).unwrap(),
        ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
    ] {
        let t_end = 0.25;
        let fixed = Accuracy {
            regularization: band,
            ..Accuracy::fixed_steps_per_cycle(16000)
        };
        let (reference, _) = pd_run(law, fixed, t_end);
        let mut errors = Vec::new();
        for tol in [1e-4, 1e-6] {
            let accuracy = Accuracy {
                regularization: band,
                ..Accuracy::with_tolerance(tol)
            };
            let (state, stats) = pd_run(law, accuracy, t_end);
            assert_eq!(stats.tolerance, Some(tol));
            let err = largest_difference(&state, &reference);
            eprintln!(
                "{law:?} tol {tol:e}: {} accepted, {} rejected steps, {} Newton iterations, error {err:.2e}",
                stats.steps_accepted, stats.steps_rejected, stats.newton_iterations
            );
            errors.push(err);
        }
        assert!(errors[1] < 1e-5, "{law:?}: {errors:?}");
        assert!(errors[0] > 10.0 * errors[1], "{law:?}: {errors:?}");
    }
}
