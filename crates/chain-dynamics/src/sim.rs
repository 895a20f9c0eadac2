//! Time integration of the full dynamics under a prescribed shape trajectory.

use gaits::ShapeTrajectory;
use lie_se2::{Pose, Twist, Wrench};
use nalgebra::{Matrix3, Vector2, Vector3};
use resistive_friction::{QuasiStaticForm, Regularization};

use crate::dynamics::{
    forward_dynamics_vec, inverse_dynamics_vec, solve_spd, twist_vec, vec_twist, vec_wrench,
};
use crate::environment::{local_velocities, wrench_and_jacobian, wrench_and_jacobian_lagged};
use crate::kinematics::ChainData;
use crate::{Chain, ChainError, Environment};

/// The accuracy knobs of [`Simulation`], in one place.
///
/// The defaults give stride lengths within 0.5 % of the converged value for the paper's cases
/// (11-link robot, f = 1 Hz, A = 10-50 deg, viscous, Coulomb and fine-sand laws); the crate's
/// convergence test checks this against runs with 8x more steps and a 10x smaller regularisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accuracy {
    /// Time steps per period of a periodic gait; `None` (the default) chooses by the laws:
    /// 32 when every link is viscous, 256 for Coulomb-type laws without stiction, 6400 when a
    /// law has stiction (`sigma > mu`). With stiction the stride converges only to first order in
    /// the step (stick and slip switch within steps): on fine sand at 1600 steps it is 0.8 % off at
    /// A = 10 deg and 3 % off at A = 40 deg (where the stride is small, near its change of sign),
    /// at 6400 within 0.2 %. The defaults are set for strides (and power); quantities that are a
    /// small mean of a large oscillation need finer steps: the head-link force of a viscous run
    /// is 1.6 % off at 32 steps and 0.3 % at 128.
    pub steps_per_cycle: Option<usize>,
    /// Time step for gaits without a period (s; default 2.5e-3 s).
    pub time_step: f64,
    /// Regularisation of the Coulomb-type laws at zero velocity: the sign is replaced by a linear
    /// ramp of this half-width (default [`Regularization::default`]; see `resistive-friction`).
    pub regularization: Regularization,
    /// The implicit step's Newton iteration stops when its update is below this velocity (m/s;
    /// the angular part is scaled by the body length; default 1e-9 m/s).
    pub newton_tolerance: f64,
    /// Newton iterations allowed per step before [`ChainError::NewtonDidNotConverge`] (default 60).
    pub max_newton_iterations: usize,
}

impl Default for Accuracy {
    fn default() -> Self {
        Self {
            steps_per_cycle: None,
            time_step: 2.5e-3,
            regularization: Regularization::default(),
            newton_tolerance: 1e-9,
            max_newton_iterations: 60,
        }
    }
}

impl Accuracy {
    /// The steps per cycle used for `env`: the explicit setting, or the automatic choice.
    pub fn steps_per_cycle_for(&self, env: &Environment) -> usize {
        self.steps_per_cycle.unwrap_or_else(|| {
            if env.links().iter().all(|l| {
                matches!(
                    l.law().quasi_static_form(),
                    Some(QuasiStaticForm::Viscous { .. })
                )
            }) {
                32
            } else if env.links().iter().any(|l| l.law().stiction().is_some()) {
                6400
            } else {
                256
            }
        })
    }

    pub(crate) fn validate(&self) -> Result<(), ChainError> {
        if let Some(n) = self.steps_per_cycle.filter(|&n| n < 4) {
            return Err(ChainError::InvalidOption {
                name: "steps_per_cycle",
                value: n as f64,
            });
        }
        if !(self.time_step.is_finite() && self.time_step > 0.0) {
            return Err(ChainError::InvalidOption {
                name: "time_step",
                value: self.time_step,
            });
        }
        if !(self.newton_tolerance.is_finite() && self.newton_tolerance > 0.0) {
            return Err(ChainError::InvalidOption {
                name: "newton_tolerance",
                value: self.newton_tolerance,
            });
        }
        if self.max_newton_iterations == 0 {
            return Err(ChainError::InvalidOption {
                name: "max_newton_iterations",
                value: 0.0,
            });
        }
        Ok(())
    }
}

/// How the body moves at the start of a simulation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InitialVelocity {
    /// The central link at rest, `xi = 0` (the shape may already be moving).
    Rest,
    /// A given body velocity of the central link.
    Body(Twist),
    /// Zero body momentum, `xi = -A(r) r'` (the "falling cat" start).
    ZeroMomentum,
}

/// A simulation of the full dynamics (MODEL.md §2) of a chain in an environment under a shape
/// trajectory.
///
/// # Scheme
/// The shape is prescribed, so only the three group velocities are unknown. Each step solves
/// the momentum balance implicitly for the body velocity at the end of the step:
///
/// * momentum is integrated in the world frame, where it changes only by the environment's
///   wrench: `mu = Ad*_{g^-1} p`, `mu' = Ad*_{g^-1} f`, by the variable-step BDF2 formula
///   (backward Euler on the first step). With no environment forces the world momentum is
///   conserved to rounding, whatever the step;
/// * the pose is reconstructed from the heading and the centre of mass, both by the trapezoidal
///   rule: `th_{k+1} = th_k + h (omega_k + omega_{k+1}) / 2` and `c_{k+1} = c_k + h (P_k + P_{k+1}) /
///   (2 M)` with `P` the world linear momentum, then the central link is placed so that the
///   chain's centre of mass is at `c`. The pose is built from (x, y, th), so it never leaves
///   SE(2); the centre of mass moves exactly as the momentum says (with zero momentum it does not
///   move at all, whatever the step), and over a periodic steady state the trapezoidal rule on
///   smooth periodic rates is spectrally accurate;
/// * the environment's force is evaluated at the new velocity with the regularised law (a linear
///   ramp of half-width `eps` in place of the sign), and the 3 x 3 nonlinear system is solved by
///   Newton's method with the analytic Jacobian of the laws and a backtracking line search;
/// * the velocity-weakening (Stribeck) factor of the general law (5),
///   `mu + (sigma - mu) exp(-|3v/(2 v_b)|^3)`, is evaluated at the previous step's velocity
///   while the sign (and the viscous term) stay implicit. The law is non-monotone in `v`, so its
///   fully implicit step can have several solutions or none near the last one; with the factor
///   lagged every step is a monotone problem with a unique solution, and the lag vanishes with
///   the step (the convergence test measures what it costs).
///
/// Why this and not an explicit or general-purpose stiff solver: inside the regularisation band
/// the Coulomb-type laws have slopes `m g mu / eps` (about 3e4 N s/m for 33 g links at
/// eps = 1e-5 m/s), far too stiff for explicit steps; an implicit L-stable-like step absorbs
/// them at any step size, and outside the band the regularised law *is* the exact law, so the
/// regularisation changes nothing where the links slide. As `eps -> 0` each step tends to the
/// set-valued (Moreau-type) step. Stiction (`sigma > mu`) is honoured: a link sticks while the
/// force it needs stays within `sigma m g`.
///
/// The hot path ([`Simulation::step`]) allocates nothing.
#[derive(Clone, Debug)]
pub struct Simulation<G> {
    chain: Chain,
    env: Environment,
    gait: G,
    accuracy: Accuracy,
    nominal_step: f64,
    data: ChainData,
    forces: Vec<Vector2<f64>>,
    scratch_forces: Vec<Vector2<f64>>,
    lag: Vec<Vector2<f64>>,
    time: f64,
    pose: Pose,
    heading: f64,
    com: Vector2<f64>,
    xi: Vector3<f64>,
    xi_prev: Vector3<f64>,
    step_prev: f64,
    momentum_world: Vector3<f64>,
    momentum_world_prev: Vector3<f64>,
    wrench: Vector3<f64>,
    steps: u64,
    newton_iterations: u64,
}

impl<G: ShapeTrajectory> Simulation<G> {
    /// A simulation starting at `t = 0` with the central link at `initial_pose` and the given
    /// initial velocity.
    ///
    /// # Errors
    /// [`ChainError::JointCountMismatch`] if the gait's joint count is not the chain's,
    /// [`ChainError::LawCountMismatch`] if the environment is for another number of links,
    /// [`ChainError::InvalidOption`] for bad accuracy settings, and any error of the gait at
    /// `t = 0`.
    pub fn new(
        chain: Chain,
        env: Environment,
        gait: G,
        accuracy: Accuracy,
        initial_pose: Pose,
        initial_velocity: InitialVelocity,
    ) -> Result<Self, ChainError> {
        accuracy.validate()?;
        if gait.joint_count() != chain.joint_count() {
            return Err(ChainError::JointCountMismatch {
                chain: chain.joint_count(),
                other: gait.joint_count(),
            });
        }
        if env.link_count() != chain.link_count() {
            return Err(ChainError::LawCountMismatch {
                links: chain.link_count(),
                laws: env.link_count(),
            });
        }
        let nominal_step = match gait.period() {
            Some(t) if t.is_finite() && t > 0.0 => t / accuracy.steps_per_cycle_for(&env) as f64,
            _ => accuracy.time_step,
        };
        let mut data = ChainData::new(&chain);
        {
            let (r, rd, rdd) = data.shape_buffers();
            gait.evaluate(0.0, r, rd, rdd)?;
        }
        data.check_finite(0.0)?;
        data.update(&chain);
        let xi = match initial_velocity {
            InitialVelocity::Rest => Vector3::zeros(),
            InitialVelocity::Body(tw) => twist_vec(&tw),
            InitialVelocity::ZeroMomentum => -solve_spd(&data.inertia, &data.shape_momentum),
        };
        if !xi.iter().all(|v| v.is_finite()) {
            return Err(ChainError::NonFinite {
                quantity: "initial body velocity",
                value: f64::NAN,
            });
        }
        let n = chain.link_count();
        let mut forces = vec![Vector2::zeros(); n];
        let (wrench, _) =
            wrench_and_jacobian(&env, &accuracy.regularization, &data, &xi, &mut forces);
        let p = data.inertia * xi + data.shape_momentum;
        let mu = wrench_vec(&initial_pose.transform_wrench(&vec_wrench(&p)));
        let com = initial_pose.act_point(data.com);
        let mut lag = vec![Vector2::zeros(); n];
        local_velocities(&data, &xi, &mut lag);
        Ok(Self {
            chain,
            env,
            gait,
            accuracy,
            nominal_step,
            data,
            forces,
            scratch_forces: vec![Vector2::zeros(); n],
            lag,
            time: 0.0,
            pose: initial_pose,
            heading: initial_pose.theta(),
            com,
            xi,
            xi_prev: xi,
            step_prev: 0.0,
            momentum_world: mu,
            momentum_world_prev: mu,
            wrench,
            steps: 0,
            newton_iterations: 0,
        })
    }

    /// Advance by one nominal step (period / `steps_per_cycle`, or `time_step`).
    pub fn step(&mut self) -> Result<(), ChainError> {
        self.step_by(self.nominal_step)
    }

    /// Advance to time `t_end` (s) with nominal steps, shortening the last one or two so that the
    /// simulation lands exactly on `t_end`. Does nothing if `t_end <= time()`.
    pub fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
        while let Some((step, last)) = next_step(self.time, t_end, self.nominal_step)? {
            self.step_by(step)?;
            if last {
                self.time = t_end;
            }
        }
        Ok(())
    }

    /// Advance by a step of `h` seconds (positive and finite).
    ///
    /// If the implicit step's Newton iteration fails (it can, with velocity-weakening Stribeck
    /// laws, whose implicit step need not have a unique solution at large steps), the step is
    /// retried as two half steps, down to 1/64 of `h`, before
    /// [`ChainError::NewtonDidNotConverge`] is returned.
    pub fn step_by(&mut self, h: f64) -> Result<(), ChainError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(ChainError::InvalidOption {
                name: "step",
                value: h,
            });
        }
        self.step_with_retries(h, 0)
    }

    fn step_with_retries(&mut self, h: f64, depth: u32) -> Result<(), ChainError> {
        match self.try_step(h) {
            Err(ChainError::NewtonDidNotConverge { .. }) if depth < 6 => {
                self.step_with_retries(0.5 * h, depth + 1)?;
                self.step_with_retries(0.5 * h, depth + 1)
            }
            other => other,
        }
    }

    /// One implicit step; leaves the state untouched if it fails.
    fn try_step(&mut self, h: f64) -> Result<(), ChainError> {
        let t1 = self.time + h;
        {
            let (r, rd, rdd) = self.data.shape_buffers();
            self.gait.evaluate(t1, r, rd, rdd)?;
        }
        self.data.check_finite(t1)?;
        self.data.update(&self.chain);

        // Variable-step BDF2 on the world momentum (backward Euler on the first step).
        let (a1, a0, beta, guess) = if self.steps == 0 {
            (1.0, 0.0, 1.0, self.xi)
        } else {
            let w = h / self.step_prev;
            let d = 1.0 + 2.0 * w;
            (
                (1.0 + w) * (1.0 + w) / d,
                -w * w / d,
                (1.0 + w) / d,
                self.xi + (self.xi - self.xi_prev) * w,
            )
        };
        let mu_hat = self.momentum_world * a1 + self.momentum_world_prev * a0;
        let bh = beta * h;
        let scale = Vector3::new(1.0, 1.0, self.chain.body_length());
        let inertia = self.data.inertia;
        let b = self.data.shape_momentum;

        let reg = self.accuracy.regularization;
        let xi0 = self.xi;
        let heading0 = self.heading;
        let com0 = self.com;
        let linear0 = self.momentum_world.xy();
        let half_step_per_mass = 0.5 * h / self.chain.total_mass();
        let com_body = self.data.com;
        let env = &self.env;
        let data = &self.data;
        let lag = Some(&self.lag[..]);
        // The pose at the end of the step for end velocity x: heading by the trapezoidal rule on
        // omega, centre of mass by the trapezoidal rule on the world linear momentum, and the
        // central link placed so that the chain's centre of mass is there.
        let end_pose = move |x: &Vector3<f64>, p_body: &Vector3<f64>| {
            let heading = heading0 + 0.5 * h * (xi0.z + x.z);
            let (s, c) = heading.sin_cos();
            let linear1 = Vector2::new(c * p_body.x - s * p_body.y, s * p_body.x + c * p_body.y);
            let com1 = com0 + (linear0 + linear1) * half_step_per_mass;
            let offset = Vector2::new(
                c * com_body.x - s * com_body.y,
                s * com_body.x + c * com_body.y,
            );
            let t = com1 - offset;
            (Pose::new(t.x, t.y, heading), heading, com1)
        };
        // Residual of the implicit step and its (approximate) Jacobian at body velocity x.
        let eval = |x: &Vector3<f64>, forces: &mut [Vector2<f64>]| {
            let p_body = inertia * x + b;
            let (g1, _, _) = end_pose(x, &p_body);
            let target = wrench_vec(&g1.inverse().transform_wrench(&vec_wrench(&mu_hat)));
            let (f, df) = wrench_and_jacobian_lagged(env, &reg, data, x, lag, forces);
            let residual = p_body - target - f * bh;
            // d target / dx: turning the end frame by d omega changes the transported momentum
            // by ad_d^T target, with d = (h / 2) dx for the rotation (the translation's share is
            // of order h / M and left out of this approximate Jacobian).
            let k = Matrix3::new(
                0.0, 0.0, target.y, //
                0.0, 0.0, -target.x, //
                -target.y, target.x, 0.0,
            );
            let jac: Matrix3<f64> = inertia - k * (0.5 * h) - df * bh;
            (residual, jac, f, g1)
        };
        let norm = |r: &Vector3<f64>| Vector3::new(r.x, r.y, r.z / scale.z).norm();

        let mut x = guess;
        let (mut res, mut jac, mut f, _) = eval(&x, &mut self.forces);
        let mut converged = false;
        let mut iterations = 0;
        for _ in 0..self.accuracy.max_newton_iterations {
            iterations += 1;
            let Some(jinv) = jac.try_inverse() else {
                break;
            };
            let dx = -(jinv * res);
            if dx.component_mul(&scale).norm() <= self.accuracy.newton_tolerance {
                // The remaining correction is below the tolerance: take it without another
                // evaluation (the forces stay those at x, off by less than the tolerance).
                x += dx;
                converged = true;
                break;
            }
            let r0 = norm(&res);
            let mut s = 1.0;
            loop {
                let xt = x + dx * s;
                let trial = eval(&xt, &mut self.scratch_forces);
                if norm(&trial.0) <= (1.0 - 1e-4 * s) * r0 || s < 1e-8 {
                    std::mem::swap(&mut self.forces, &mut self.scratch_forces);
                    x = xt;
                    (res, jac, f, _) = trial;
                    break;
                }
                s *= 0.5;
            }
        }
        self.newton_iterations += iterations;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(ChainError::Diverged { time: t1 });
        }
        if !converged {
            return Err(ChainError::NewtonDidNotConverge {
                time: t1,
                residual: norm(&res),
            });
        }
        let p1 = inertia * x + b;
        let (g1, heading1, com1) = end_pose(&x, &p1);
        self.xi_prev = self.xi;
        self.xi = x;
        self.step_prev = h;
        self.pose = g1;
        self.heading = heading1;
        self.com = com1;
        self.momentum_world_prev = self.momentum_world;
        self.momentum_world = wrench_vec(&self.pose.transform_wrench(&vec_wrench(&p1)));
        self.wrench = f;
        local_velocities(&self.data, &self.xi, &mut self.lag);
        self.time = t1;
        self.steps += 1;
        Ok(())
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// The nominal time step (s).
    pub fn nominal_step(&self) -> f64 {
        self.nominal_step
    }
    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Newton iterations taken so far (over all steps).
    pub fn newton_iterations(&self) -> u64 {
        self.newton_iterations
    }
    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }
    /// The environment.
    pub fn environment(&self) -> &Environment {
        &self.env
    }
    /// The shape trajectory.
    pub fn gait(&self) -> &G {
        &self.gait
    }
    /// The accuracy settings.
    pub fn accuracy(&self) -> &Accuracy {
        &self.accuracy
    }
    /// The shape kinematics and reduced objects at the current time.
    pub fn data(&self) -> &ChainData {
        &self.data
    }
    /// Pose `g` of the central link (`world_from_body`).
    pub fn pose(&self) -> Pose {
        self.pose
    }
    /// Body velocity `xi = g^-1 g'` of the central link.
    pub fn body_velocity(&self) -> Twist {
        vec_twist(&self.xi)
    }
    /// Body momentum `p = I(r) xi + B(r) r'` (body frame).
    pub fn body_momentum(&self) -> Wrench {
        vec_wrench(&(self.data.inertia * self.xi + self.data.shape_momentum))
    }
    /// Total linear and angular momentum in the world frame (angular about the world origin).
    pub fn world_momentum(&self) -> Wrench {
        vec_wrench(&self.momentum_world)
    }
    /// The environment's wrench on the body (body frame, about the central link's centre).
    pub fn environment_wrench(&self) -> Wrench {
        vec_wrench(&self.wrench)
    }
    /// Environment forces on every link in the body frame (N), tail first.
    pub fn link_forces_body(&self) -> &[Vector2<f64>] {
        &self.forces
    }
    /// Environment force on link `i` in the world frame (N).
    pub fn link_force(&self, i: usize) -> Option<Vector2<f64>> {
        self.forces.get(i).map(|f| self.pose.act_vector(*f))
    }
    /// World pose of link `i` (its centre and its tangent's angle).
    pub fn link_pose(&self, i: usize) -> Option<Pose> {
        self.data.world_link_pose(&self.pose, i)
    }
    /// World velocity of link `i`'s centre (m/s).
    pub fn link_velocity(&self, i: usize) -> Option<Vector2<f64>> {
        self.data.world_link_velocity(&self.pose, &self.xi, i)
    }
    /// World position of joint `k` (the front end of link `k`, m).
    pub fn joint_position(&self, k: usize) -> Option<Vector2<f64>> {
        let link = self.chain.links().get(k)?;
        let p = self.data.pos[k] + self.data.tangent[k] * (0.5 * link.length());
        Some(self.pose.act_point(p))
    }
    /// World position of the centre of mass of the whole chain (m).
    pub fn centre_of_mass(&self) -> Vector2<f64> {
        self.com
    }
    /// Heading of the central link (rad), unwrapped: it counts whole turns instead of wrapping
    /// to (-pi, pi].
    pub fn heading(&self) -> f64 {
        self.heading
    }
    /// Body acceleration `xi'` at the current state (from the Newton-Euler forward dynamics with
    /// the current environment forces).
    pub fn body_acceleration(&self) -> Twist {
        let f = self.wrench;
        vec_twist(&forward_dynamics_vec(&self.chain, &self.data, &self.xi, &f))
    }
    /// Joint torques (N m) that realise the shape motion at the current state, written into
    /// `torques` (length `N - 1`); see [`inverse_dynamics`](crate::inverse_dynamics).
    pub fn joint_torques(&self, torques: &mut [f64]) -> Result<(), ChainError> {
        if torques.len() != self.chain.joint_count() {
            return Err(ChainError::JointCountMismatch {
                chain: self.chain.joint_count(),
                other: torques.len(),
            });
        }
        let xd = forward_dynamics_vec(&self.chain, &self.data, &self.xi, &self.wrench);
        inverse_dynamics_vec(
            &self.chain,
            &self.data,
            &self.xi,
            &xd,
            &self.forces,
            torques,
        );
        Ok(())
    }
    /// Kinetic energy of the chain (J).
    pub fn kinetic_energy(&self) -> f64 {
        crate::kinetic_energy(&self.chain, &self.data, &self.body_velocity())
    }

    /// Run to each of `times` (s, non-decreasing, not before `time()`) and record a [`Sample`]
    /// there. Allocates the samples (a convenience, not the hot path).
    pub fn record(&mut self, times: &[f64]) -> Result<Vec<Sample>, ChainError> {
        let mut out = Vec::with_capacity(times.len());
        for &t in times {
            self.advance_to(t)?;
            out.push(self.sample()?);
        }
        Ok(out)
    }

    /// A snapshot of the current state (allocates).
    pub fn sample(&self) -> Result<Sample, ChainError> {
        let n = self.chain.link_count();
        let mut torques = vec![0.0; n - 1];
        self.joint_torques(&mut torques)?;
        Ok(Sample {
            time: self.time,
            pose: self.pose,
            body_velocity: self.body_velocity(),
            link_poses: (0..n).filter_map(|i| self.link_pose(i)).collect(),
            link_forces: (0..n).filter_map(|i| self.link_force(i)).collect(),
            joint_torques: torques,
        })
    }
}

/// The next step towards `t_end` from `time` with nominal step `h`: `None` when there, else the
/// step and whether it is the last. Nominal steps, with the last one or two shortened so that the
/// run lands exactly on `t_end` without a sliver of a step.
pub(crate) fn next_step(time: f64, t_end: f64, h: f64) -> Result<Option<(f64, bool)>, ChainError> {
    if !t_end.is_finite() {
        return Err(ChainError::NonFinite {
            quantity: "end time",
            value: t_end,
        });
    }
    let remaining = t_end - time;
    if remaining <= 1e-12 * h.max(t_end.abs()) {
        return Ok(None);
    }
    Ok(Some(if remaining <= h * (1.0 + 1e-9) {
        (remaining, true)
    } else if remaining < 2.0 * h {
        (0.5 * remaining, false)
    } else {
        (h, false)
    }))
}

fn wrench_vec(w: &Wrench) -> Vector3<f64> {
    Vector3::new(w.fx, w.fy, w.tau)
}

/// A recorded state of a [`Simulation`].
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Time (s).
    pub time: f64,
    /// Pose of the central link.
    pub pose: Pose,
    /// Body velocity of the central link.
    pub body_velocity: Twist,
    /// World pose of every link, tail first.
    pub link_poses: Vec<Pose>,
    /// Environment force on every link in the world frame (N), tail first.
    pub link_forces: Vec<Vector2<f64>>,
    /// Joint torques (N m), joint 0 first.
    pub joint_torques: Vec<f64>,
}
