//! Time integration of the full dynamics under a prescribed shape trajectory.

use gaits::ShapeTrajectory;
use lie_se2::{Pose, Twist, Wrench};
use nalgebra::{Matrix3, Vector2, Vector3};
use resistive_friction::{FrozenLevelLaw, QuasiStaticForm, Regularization};

use crate::dynamics::{
    forward_dynamics_vec, inverse_dynamics_vec, solve_spd, twist_vec, vec_twist, vec_wrench,
};
use crate::environment::{
    LineTerm, accumulate, freeze_levels, local_velocities, newton_step_length, wrench_and_jacobian,
    wrench_and_jacobian_frozen,
};
use crate::exact::{Component, ExactSolver};
use crate::kinematics::ChainData;
use crate::momentum_ode::{self, ChainSystem, StageShapes};
use crate::radau::{OdeSystem, Radau5, State6};
use crate::{Chain, ChainError, Environment};

/// The accuracy knobs of [`Simulation`], in one place.
///
/// # Error-controlled (`tolerance = Some(tol)`)
/// The full dynamics are integrated with adaptive step-size control to the relative tolerance
/// `tol`: every step's local error in the body velocity is estimated (BDF2 corrector against a
/// quadratic-extrapolation predictor), a step whose error exceeds the tolerance is rejected and
/// retried shorter, and the next step is sized from the error (see [`Simulation`]). The absolute
/// floor of the velocity error is `tol L / T` (`L` the body length, `T` the gait's period, or
/// for an aperiodic gait the time scale of its shape rates at `t = 0`), and the sign
/// regularisation band is brought under the same control: unless set, its half-width is
/// `1e-2 tol L / T`, so a tighter tolerance also narrows the band.
///
/// Steps are also cut at the switches of the links' velocity components: a sign change (from
/// outside the band to outside it), where a Coulomb-type force jumps from one side's level to
/// the other's, and an entry into the band (stick onset), where a sliding link's force jumps to
/// the constraint force that holds it. The other links' forces jump with either (on 21 links
/// on fine sand a link sticking moved the foremost link's force by 0.1 N, 70 % of its level).
/// Such a switch is crossed only by a step at most `1.5 tol T` long: the step before ends just
/// short of it (the cut is repeated as the switch is located more closely in the shorter
/// step), so that a quadrature of the link forces along the steps misplaces each jump by at
/// most that time. Leaving the band (break-away) does not cut a step (the force is continuous
/// there). The error control is on the velocity, so a sticking link's force (a constraint
/// force) can still bend within a step: the cycle means of `nereis-metrics`' `CycleMeter`
/// therefore control their own quadrature error on top (they end steps early where the
/// integrands bend; see its docs). The actuated model ([`ActuatedSimulation`]) shares the
/// location of sign changes but ends its steps just past them, and does not locate band
/// entries.
///
/// [`ActuatedSimulation`]: crate::ActuatedSimulation
///
/// Measured at [`DEFAULT_TOLERANCE`] (5e-7) on the sampled validation grid of issue 13
/// (`nereis-metrics`' `accuracy_grid` test: the paper's robot on fine sand at f 1 and 0.2 Hz; 21
/// links on fine sand; 5 links of 1 kg on multi-blade sand at A 60 deg, f 2 Hz; the light
/// 15-link robot of issue 13 on Coulomb 0.12/0.49 at f 0.2 Hz; 21 links on Coulomb 0.8/0.2; 41
/// links of 1 g on viscous c 0.01; viscous c 10 at A 5 deg, f 0.2 Hz; the turning gait and
/// parallel parking at psi 20 deg; per-link laws with parallel parking) and on the full 33-case
/// grid of `examples/accuracy_grid.rs`: stride, power, head-link force, heading change and
/// lateral displacement of cycle 4 within 0.3 % (or 1e-5 body lengths, 1e-4 rad, 1e-6 W, 1e-6
/// N) of the run at a 100x tighter tolerance in every case (worst: the paper's robot on fine
/// sand at A 50 deg, 0.67 of the allowance). At 1e-6 (`accuracy_grid --tolerance 1e-6`) the
/// full grid holds in 30 of the 33 cases: the head-link force misses by 0.31-0.51 % on the
/// paper's robot on fine sand at A 50 deg, 5 links on fine sand and the light 15-link robot
/// (1.05-1.71x the allowance); before the switch cuts at band
/// entries it missed on 21 links on fine sand by 16x (4.9 %), and tightening the tolerance
/// without them does not help (21x at 5e-7). Consecutive cycles of a periodic steady state
/// differ by noise of the size of the error (on fine sand at 1e-5: about 1e-4 rad of heading
/// and 1e-5 m laterally per cycle), since the stick-slip switches make the steps differ from
/// cycle to cycle.
///
/// # Fixed step (the default)
/// With `tolerance = None`, or with `steps_per_cycle` or `time_step` set, the step is fixed
/// (real-time and deterministic loops; exactly periodic steady states): `steps_per_cycle` per
/// period, else `time_step`, else the laws' automatic count
/// ([`steps_per_cycle_for`](Self::steps_per_cycle_for)) per period, or per time scale of an
/// aperiodic gait (never a constant). [`Simulation::run_stats`] flags a user-set step coarser
/// than the automatic one. The automatic counts give strides within 0.5 % of the converged value
/// for the paper's cases (11-link robot, f = 1 Hz, A = 10-50 deg, viscous, Coulomb and fine-sand
/// laws; the crate's convergence test); elsewhere (other frequencies, light robots) they can be
/// off by several per cent: use error control there.
///
/// [`DEFAULT_TOLERANCE`]: Self::DEFAULT_TOLERANCE
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accuracy {
    /// Error control: the relative tolerance of the local error per step (-, finite, in
    /// `[1e-10, 0.1]`; default `None`, fixed steps). [`Accuracy::DEFAULT_TOLERANCE`] is the
    /// recommended value. Ignored when `steps_per_cycle` or `time_step` is set.
    pub tolerance: Option<f64>,
    /// Fixed-step mode: time steps per period of a periodic gait (>= 4; default `None`: with
    /// `time_step` also `None` and no `tolerance`, as in [`Accuracy::default`], the laws'
    /// automatic count [`steps_per_cycle_for`](Self::steps_per_cycle_for) per period, fixed
    /// steps; error control only with `tolerance` set). With stiction the fixed-step stride converges only to first order in the step
    /// (stick and slip switch within steps); the automatic count is
    /// [`steps_per_cycle_for`](Self::steps_per_cycle_for).
    pub steps_per_cycle: Option<usize>,
    /// Fixed-step mode: the time step (s, finite, > 0; default `None`). Used for gaits without a
    /// period, or for any gait when `steps_per_cycle` is `None`.
    pub time_step: Option<f64>,
    /// Regularisation of the Coulomb-type laws at zero velocity: the sign is replaced by a linear
    /// ramp of this half-width (default `None`: `1e-2 tolerance L / T` in error-controlled mode,
    /// [`Regularization::default`] (1e-5 m/s) in fixed-step mode).
    pub regularization: Option<Regularization>,
    /// The implicit step's Newton iteration stops when its update is below this velocity (m/s;
    /// the angular part is scaled by the body length; default 1e-9 m/s). In error-controlled
    /// mode the iteration also stops below 1e-3 of the velocity error floor, if that is smaller.
    /// The actuated model with linear (viscous) laws also stops when the distance to the
    /// solution estimated from the updates' contraction is below it (see
    /// [`ActuatedSimulation`](crate::ActuatedSimulation)).
    pub newton_tolerance: f64,
    /// Newton iterations allowed per step before the step is retried shorter (default 60).
    pub max_newton_iterations: usize,
}

impl Default for Accuracy {
    fn default() -> Self {
        Self {
            tolerance: None,
            steps_per_cycle: None,
            time_step: None,
            regularization: None,
            newton_tolerance: 1e-9,
            max_newton_iterations: 60,
        }
    }
}

impl Accuracy {
    /// The recommended relative tolerance of error control, 5e-7
    /// ([`Accuracy::error_controlled`]): the loosest of 1e-6 and 5e-7 at which the full
    /// validation grid of issue 13 (`examples/accuracy_grid.rs`, 33 cases) and its sampled test
    /// (`nereis-metrics`' `accuracy_grid`) hold (see [`Accuracy`]). It was 1e-6, at which 30 of
    /// the 33 cases hold; a cycle at 5e-7 costs 12-26 % more instructions than at 1e-6 (11-link
    /// robot, A 30 deg, f 1 Hz: fine sand +16 %, Coulomb +12 %, viscous +26 %; callgrind on the
    /// `cycle/error_controlled` cases of `cargo bench --bench dynamics`).
    pub const DEFAULT_TOLERANCE: f64 = 5e-7;

    /// Error control at [`Accuracy::DEFAULT_TOLERANCE`].
    pub fn error_controlled() -> Self {
        Self::with_tolerance(Self::DEFAULT_TOLERANCE)
    }

    /// Error control at relative tolerance `tolerance` (other settings default).
    pub fn with_tolerance(tolerance: f64) -> Self {
        Self {
            tolerance: Some(tolerance),
            ..Self::default()
        }
    }

    /// Fixed-step mode with `steps` steps per period.
    pub fn fixed_steps_per_cycle(steps: usize) -> Self {
        Self {
            steps_per_cycle: Some(steps),
            ..Self::default()
        }
    }

    /// The same settings with the tolerance divided by `factor` (> 1 tightens), and an explicit
    /// regularisation band narrowed by the same factor (an automatic band follows the tolerance
    /// by itself): the reference of a `verify` run (factor 10) or of a converged run (100).
    /// Fixed-step settings get `factor` times the steps (or a step `factor` times shorter).
    pub fn tightened(&self, factor: f64) -> Self {
        let f = if factor.is_finite() && factor > 0.0 {
            factor
        } else {
            1.0
        };
        Self {
            tolerance: self.tolerance.map(|t| (t / f).max(1e-10)),
            steps_per_cycle: self
                .steps_per_cycle
                .map(|n| ((n as f64) * f).ceil() as usize),
            time_step: self.time_step.map(|h| h / f),
            regularization: self
                .regularization
                .and_then(|r| Regularization::new(r.velocity_scale() / f).ok()),
            ..*self
        }
    }

    /// Whether this is fixed-step mode (no tolerance, or `steps_per_cycle` or `time_step` set).
    pub fn is_fixed_step(&self) -> bool {
        self.tolerance.is_none() || self.steps_per_cycle.is_some() || self.time_step.is_some()
    }

    /// The automatic steps per cycle of fixed-step mode for `env`: 32 when every link is viscous,
    /// 256 for Coulomb-type laws without stiction, 6400 when a law has stiction (`sigma > mu`).
    /// On the paper's 11-link robot at 1 Hz these give strides within 0.5 % of the converged
    /// value (the crate's convergence test); elsewhere use error control.
    pub fn steps_per_cycle_for(&self, env: &Environment) -> usize {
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
    }

    pub(crate) fn validate(&self) -> Result<(), ChainError> {
        if let Some(t) = self
            .tolerance
            .filter(|t| !(t.is_finite() && (1e-10..=0.1).contains(t)))
        {
            return Err(ChainError::InvalidOption {
                name: "tolerance (allowed: 1e-10 to 0.1)",
                value: t,
            });
        }
        if let Some(n) = self.steps_per_cycle.filter(|&n| n < 4) {
            return Err(ChainError::InvalidOption {
                name: "steps_per_cycle (allowed: 4 or more)",
                value: n as f64,
            });
        }
        if let Some(h) = self.time_step.filter(|h| !(h.is_finite() && *h > 0.0)) {
            return Err(ChainError::InvalidOption {
                name: "time_step (allowed: finite, > 0 s)",
                value: h,
            });
        }
        if !(self.newton_tolerance.is_finite() && self.newton_tolerance > 0.0) {
            return Err(ChainError::InvalidOption {
                name: "newton_tolerance (allowed: finite, > 0 m/s)",
                value: self.newton_tolerance,
            });
        }
        if self.max_newton_iterations == 0 {
            return Err(ChainError::InvalidOption {
                name: "max_newton_iterations (allowed: 1 or more)",
                value: 0.0,
            });
        }
        Ok(())
    }
}

/// The work and accuracy record of a run (since the model was made), for callers that report
/// how a result was obtained (a CLI's `accuracy` object).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[non_exhaustive]
pub struct RunStats {
    /// The relative tolerance of error-controlled mode (`None` in fixed-step mode).
    pub tolerance: Option<f64>,
    /// The fixed step (s) of fixed-step mode (`None` in error-controlled mode).
    pub fixed_step: Option<f64>,
    /// The regularisation half-width used (m/s).
    pub regularization: f64,
    /// Steps accepted.
    pub steps_accepted: u64,
    /// Steps rejected (error above the tolerance, cut at a link's switch, or Newton failed) and
    /// retried shorter.
    pub steps_rejected: u64,
    /// Newton iterations over all steps tried.
    pub newton_iterations: u64,
    /// Force-law evaluations of the whole chain (each evaluates every link's law).
    pub force_evaluations: u64,
    /// Evaluations of the Newton line search's model: every link's law, frozen at the step's
    /// lag, along the Newton direction (no kinematics, no wrench; a fraction of the cost of a
    /// force evaluation). Zero for laws without a frozen form (user laws), which backtrack on
    /// the residual with force evaluations instead.
    pub line_search_evaluations: u64,
    /// Exact stick-slip ([`StickSlip::Exact`]) only: iterations of the per-step friction
    /// solve (active-set iterations, each one 3 x 3 solve; summed over the outer iterations
    /// counted in `newton_iterations`). Its passes over the links' frozen laws (line-search
    /// evaluations and assembly) are counted in `line_search_evaluations`.
    pub friction_solver_iterations: u64,
    /// Fixed-step mode only: the step is coarser than the laws' automatic choice
    /// ([`Accuracy::steps_per_cycle_for`]), so results can be off by more than the stated
    /// accuracy. Never set in error-controlled mode.
    pub coarse_fixed_step: bool,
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

/// How a [`Simulation`] treats the set-valued (Coulomb-type) friction of a link velocity
/// component at zero velocity ([`Simulation::with_stick_slip`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum StickSlip {
    /// The sign is replaced by a linear ramp of half-width `eps` ([`Accuracy::regularization`],
    /// [`Regularization`]); the step is solved by Newton's method (see [`Simulation`]). The
    /// default.
    #[default]
    Regularized,
    /// Opt-in, fixed steps only: no band. Each implicit step is solved exactly as the strictly
    /// convex, piecewise-quadratic problem of model page §9 in the three body velocities,
    /// `min 1/2 xi^T I(r+) xi - q^T xi + beta h sum_ij psi_ij(u_ij(xi))` (`psi` the Coulomb
    /// level times `|u|` plus the viscous part's potential, per side), by an active-set method
    /// over the stuck components (at most three) with an exact line search over the kinks; the
    /// rotation of the transported momentum (which depends on the new heading) is iterated
    /// around it, each iteration solved exactly. A component is stuck exactly (`u = 0`) while
    /// its constraint force stays inside its bound, and slides at its level otherwise. With
    /// stiction (law (5), `sigma > mu`) a component stuck at the step's start is weighted by
    /// its static level `sigma m g` and a sliding one by its level at the previous step's
    /// velocity (model page §9's convexification); it breaks away when its stick force reaches
    /// `sigma m g`. Needs every law to be separable and shipped (viscous, Coulomb box or the
    /// general law (5) per direction).
    ///
    /// Measured (11-link robot, A 30 deg, f 1 Hz, Coulomb 0.44/0.22 and fine sand; the crate
    /// page has the figures and `examples/exact_stick_convergence.rs` the table): at equal
    /// steps per cycle it is as accurate as the regularised fixed step (band 1e-5 m/s), both
    /// about first order in the step with a scatter, since stick and slip still switch inside
    /// steps; error control at 5e-7, which locates the switches, is more accurate with fewer
    /// steps. Its use today is a step without a band parameter whose every state satisfies the
    /// set-valued law exactly (for checks, and as the building block of event location or an
    /// order-raising scheme).
    Exact,
}

/// The one-step method of error-controlled integration ([`Simulation::with_integrator`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum Integrator {
    /// The variable-step BDF2 momentum step of [`Simulation`]'s scheme, with the trapezoidal
    /// pose, its switch cuts and its two passes for stiction (second order). The default.
    #[default]
    Bdf2,
    /// Opt-in: the three-stage Radau IIA method (order 5, stiffly accurate, L-stable) on the
    /// six-state form of the model (centre of mass, heading, world linear momentum, angular
    /// momentum about the centre of mass; the pose at the method's order), with its embedded
    /// order-3 error estimate and simplified Newton on the 18 stage unknowns (Hairer and
    /// Wanner, *Solving ODEs II*, §IV.8). The laws are evaluated fully implicitly (the Stribeck
    /// level too) with the regularised sign; no switch cuts: a switch is handled by the error
    /// control alone. Error-controlled mode and [`StickSlip::Regularized`] only. The crate
    /// page has what was measured with it.
    Radau5,
}

/// The Radau IIA integrator's state (see [`Integrator::Radau5`]).
#[derive(Clone, Debug)]
struct RadauRun {
    core: Radau5,
    stages: StageShapes,
    /// The six states at the current time, and their rate.
    y: State6,
    rate: State6,
    /// The shape and the link forces at a time inside the last step
    /// ([`Simulation::within_last_step`]).
    probe: ChainData,
    probe_forces: Vec<Vector2<f64>>,
}

/// A simulation of the full dynamics (model page §2) of a chain in an environment under a shape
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
///   Newton's method with the analytic Jacobian of the laws. For the shipped separable laws the
///   step length along each Newton direction is the exact minimiser of the step's convex
///   potential on the laws' piecewise-linear form (no extra force evaluation; see
///   [`RunStats::line_search_evaluations`]); other laws backtrack on the residual;
/// * the velocity-weakening (Stribeck) factor of the general law (5),
///   `mu + (sigma - mu) exp(-|3v/(2 v_b)|^3)` (any law's part behind
///   [`FrictionLaw::force_and_jacobian_lagged`](resistive_friction::FrictionLaw::force_and_jacobian_lagged)),
///   is evaluated at a lagged velocity while the sign (and the viscous term) stay implicit. The
///   law is non-monotone in `v`, so its fully implicit step can have several solutions or none
///   near the last one; with the factor lagged every step is a monotone problem with a unique
///   solution. In fixed-step mode the lag is the previous step's velocity (first order in the
///   step; the convergence test measures what it costs). Under error control the step is solved
///   twice, first with the factor at the predictor's velocity, then at the first solution's, and
///   the change between the two enters the error estimate, so the factor is implicit to within
///   the tolerance;
/// * error control (see [`Accuracy`]): the local error is estimated from the difference between
///   the BDF2 corrector and a quadratic extrapolation of the last three body velocities (the
///   predictor, also Newton's first guess), scaled by `(2/9)/(1 + 2/9)`; a step above the
///   tolerance is rejected, and the next step is `0.9 err^(-1/3)` times the last (at most 4x,
///   at least 0.2x). A step is also cut where a link velocity component switches inside it (a
///   sign change, or entry into the band: stick onset, located by linear interpolation): to end
///   half the switch resolution `r = tol T` before the switch, so that the following step,
///   at most `1.5 r` long, crosses it (at most 8 such cuts a step). A step that the tolerance
///   rejects is cut the same way when it holds a switch (the jump, not the smooth error, is then
///   what the estimate sees), instead of being shortened by the controller. On a periodic gait
///   the steps never cross a period boundary and each cycle first proposes the previous cycle's
///   accepted steps.
///
/// [`StickSlip::Exact`] (opt-in, fixed steps) replaces the regularised law and Newton's method
/// by an exact solve of the same implicit step's convex problem (see [`StickSlip`]).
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
    /// The regularisation in use (resolved from `accuracy`).
    regularization: Regularization,
    /// Fixed step (s), or `None` for error control.
    fixed_step: Option<f64>,
    /// Error control: the velocity error floor (m/s).
    velocity_floor: f64,
    /// Error control: the step to try next (s).
    next_step: f64,
    /// Error control: the smallest step allowed (s).
    min_step: f64,
    /// Error control of a periodic gait: the step schedule (see [`Schedule`]).
    schedule: Schedule,
    /// Whether a law has a velocity-weakening part (two passes per step under error control).
    has_stiction: bool,
    data: ChainData,
    /// The time (s) whose shape `data` holds (`NaN`: unknown, e.g. after `gait_mut`), so that
    /// a step tried again at the same end time (the second pass of error control) does not
    /// evaluate the gait and the kinematics again.
    shape_time: f64,
    forces: Vec<Vector2<f64>>,
    scratch_forces: Vec<Vector2<f64>>,
    saved_forces: Vec<Vector2<f64>>,
    lag: Vec<Vector2<f64>>,
    /// The links' laws with their velocity-weakening level frozen at `lag` (per step).
    frozen: Vec<Option<FrozenLevelLaw>>,
    /// The Newton line search's per-link terms at the iterate (velocities and forces written
    /// by the evaluation there), and those of the trial point (swapped with `forces`).
    line_terms: Vec<LineTerm>,
    scratch_line_terms: Vec<LineTerm>,
    /// Error control: the links' local velocities at the start of the step being tried.
    start_velocities: Vec<Vector2<f64>>,
    /// Error control: the links' local velocities at the end of the step being tried by the
    /// predictor (to locate a band entry, see [`located_switch`]).
    predicted_velocities: Vec<Vector2<f64>>,
    /// Per link: whether its law is set-valued at rest (its force jumps where a velocity
    /// component changes sign or enters the band, so error control ends a step at such a
    /// switch).
    set_valued: Vec<bool>,
    /// Some link's law is set-valued (else no step is cut at switches).
    any_set_valued: bool,
    /// The treatment of the set-valued friction (see [`StickSlip`]).
    stick_slip: StickSlip,
    /// The exact per-step friction solve (components `2 i` and `2 i + 1`: link `i`'s
    /// tangential and normal velocity); empty unless [`StickSlip::Exact`].
    exact: ExactSolver,
    /// Error control: the length (s) of a step that may contain a switch (see
    /// [`SWITCH_RESOLUTION`]).
    switch_resolution: f64,
    /// The Radau IIA integrator, if chosen ([`Integrator::Radau5`]).
    radau: Option<Box<RadauRun>>,
    state: State,
    stats: RunStats,
}

/// The integrator's state at the current time, and the history that the multistep formula and
/// its predictor use.
#[derive(Clone, Copy, Debug)]
struct State {
    time: f64,
    pose: Pose,
    heading: f64,
    com: Vector2<f64>,
    xi: Vector3<f64>,
    /// Body velocity one and two accepted steps back.
    xi_prev: Vector3<f64>,
    xi_prev2: Vector3<f64>,
    /// Body acceleration at the start (for the first step's error estimate).
    xi_dot0: Vector3<f64>,
    /// The last two accepted steps (s).
    step_prev: f64,
    step_prev2: f64,
    momentum_world: Vector3<f64>,
    momentum_world_prev: Vector3<f64>,
    wrench: Vector3<f64>,
    steps: u64,
}

/// Where a step evaluates the laws' velocity-weakening (Stribeck) part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Lag {
    /// At the previous step's velocities (fixed-step mode: first order in the step).
    Previous,
    /// At the predictor's velocities at the end of the step (error control, first pass).
    Predictor,
    /// At the velocities already in `lag` (error control, second pass: the first pass's
    /// solution, so that the level is implicit to within the change between the passes).
    Given,
}

/// The step schedule of error control on a periodic gait.
///
/// A step-size controller feeds the state's own error back into the step sizes, so a run whose
/// state is periodic does not repeat its steps from cycle to cycle, and its cycles differ by
/// noise of the size of the tolerance (which a steady-state search, or a symmetry, would see).
/// So each cycle proposes the accepted steps of the previous one (their end phases in the
/// period), every step still checked against the tolerance: a rejected step is shortened by the
/// controller as usual and the new steps are recorded for the next cycle, a step accepted with an
/// error below [`MERGE_ERROR`] may take two of the old steps at once, and steps never cross a
/// period boundary. Once the state is periodic the steps repeat exactly, and so do the cycles.
#[derive(Clone, Debug)]
pub(crate) struct Schedule {
    /// The period (s); `None`: no schedule.
    period: Option<f64>,
    /// End phases (s, in `(0, T]`) of the previous cycle's accepted steps, increasing.
    previous: Vec<f64>,
    /// End phases recorded in the current cycle.
    current: Vec<f64>,
    /// The last accepted step's error was below [`MERGE_ERROR`].
    may_merge: bool,
}

/// A step accepted with an error below this may be followed by a step spanning two of the
/// schedule's (`2^-3`: twice the step, with the third-order error, would still be within 1).
const MERGE_ERROR: f64 = 0.125;

/// The largest number of steps per cycle a schedule records (beyond it the controller alone
/// chooses; the buffers are allocated once).
const MAX_SCHEDULE: usize = 1 << 15;

impl Schedule {
    pub(crate) fn new(period: Option<f64>) -> Self {
        let capacity = if period.is_some() { MAX_SCHEDULE } else { 0 };
        Self {
            period,
            previous: Vec::with_capacity(capacity),
            current: Vec::with_capacity(capacity),
            may_merge: false,
        }
    }

    /// Cycle index and phase (s) of `time`.
    fn phase(t: f64, period: f64) -> (f64, f64) {
        let k = ((t + 1e-9 * period) / period).floor();
        (k, (t - k * period).max(0.0))
    }

    /// The step to take at `time` given the controller's proposal `h`: up to the next point of
    /// the previous cycle's steps (or the one after, if merging), never across the period's end.
    pub(crate) fn proposal(&self, time: f64, h: f64) -> Option<f64> {
        let period = self.period?;
        let (k, phase) = Self::phase(time, period);
        let to_boundary = (k + 1.0) * period - time;
        let slack = 1e-9 * period;
        // The phases are increasing: the first one past `phase` by bisection.
        let first = self.previous.partition_point(|&p| p <= phase + slack);
        let mut next = self.previous[first..].iter().copied();
        let scheduled = match (next.next(), self.may_merge) {
            (Some(p), true) => next.next().or(Some(p)),
            (p, _) => p,
        };
        let step = match scheduled {
            // The schedule's step, unless a rejection put the run just short of its point: then
            // the controller's step up to the following one.
            Some(p) if p - phase > 0.2 * h.min(to_boundary) => (p - phase).min(to_boundary),
            _ => h.min(to_boundary),
        };
        // No sliver before the boundary.
        Some(if to_boundary - step < 0.2 * step {
            to_boundary
        } else {
            step
        })
    }

    /// Records an accepted step from `t0` to `t1` with error `err`.
    pub(crate) fn accepted(&mut self, t0: f64, t1: f64, err: f64) {
        let Some(period) = self.period else {
            return;
        };
        self.may_merge = err < MERGE_ERROR;
        let (k0, _) = Self::phase(t0, period);
        let (k1, phase1) = Self::phase(t1, period);
        if k1 > k0 {
            // The step ended the cycle: its steps become the schedule.
            if self.current.len() < self.current.capacity() {
                self.current.push(period);
            }
            std::mem::swap(&mut self.previous, &mut self.current);
            self.current.clear();
            if phase1 > 1e-9 * period {
                self.current.push(phase1);
            }
        } else if self.current.len() < self.current.capacity() {
            self.current.push(phase1);
        }
    }
}

/// The actuated model's switch cuts: a switch (a link velocity component changing sign) later
/// than this fraction of a step is taken as located; an earlier one cuts the step to just past
/// it. ([`Simulation`] cuts to the switch resolution instead, see [`SWITCH_RESOLUTION`].)
pub(crate) const SWITCH_LATE: f64 = 0.95;
/// A band entry counts as a switch only from a velocity above this many band half-widths: a
/// component at the edge of the band (a link held near its force bound, whose regularised
/// velocity sits at `|v| ~ eps`) crosses the edge back and forth with a continuous force.
pub(crate) const ENTRY_MARGIN: f64 = 10.0;
/// The switch resolution of [`Simulation`]'s error control over `tolerance T` (`T` the period
/// or time scale): a step crosses a switch (a link force's jump) only if it is at most 1.5 times
/// this long, so that a quadrature of the forces along the steps (a cycle mean) misplaces at
/// most `0.75 tol T` times each jump. Issue 13's grid: 21 links on fine sand had the
/// foremost link's force 4.9 % off at 1e-6 with switches inside long steps.
pub(crate) const SWITCH_RESOLUTION: f64 = 1.0;
/// Cuts at switches per step of [`Simulation`] at most (then the error control alone decides):
/// locating a switch to within the resolution takes a few cuts (each ends before the switch as
/// located in the shorter step).
pub(crate) const MAX_LOCATION_CUTS: u32 = 8;
/// The actuated model's cut step ends this factor past the interpolated switch.
pub(crate) const SWITCH_OVERSHOOT: f64 = 1.02;
/// The actuated model's cuts at switches per step at most (then the error control alone
/// decides).
pub(crate) const MAX_SWITCH_CUTS: u32 = 4;

/// The regularisation half-width of error-controlled mode over `tolerance L / T`.
pub(crate) const BAND_FACTOR: f64 = 1e-2;

/// Safety factor and bounds of the step-size controller.
pub(crate) const SAFETY: f64 = 0.9;
pub(crate) const MAX_GROWTH: f64 = 4.0;
pub(crate) const MIN_SHRINK: f64 = 0.2;
/// The local error of variable-step BDF2 over the difference between the corrector and the
/// quadratic-extrapolation predictor: `(2/9) / (1 + 2/9)` at constant steps (the BDF2 error
/// constant is `-(2/9) h^3 x'''`, the predictor's `h^3 x'''`).
pub(crate) const BDF2_ESTIMATE: f64 = 2.0 / 11.0;

impl<G: ShapeTrajectory> Simulation<G> {
    /// A simulation starting at `t = 0` with the central link at `initial_pose` and the given
    /// initial velocity. To start with the body axis along a heading, as the front ends do,
    /// take `initial_pose` from [`Chain::body_axis_start`] (see the crate page's "Start pose").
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
        let mut data = ChainData::new(&chain);
        data.load_shape(&chain, &gait, 0.0)?;
        let time_scale = gait_time_scale(gait.time_scale(), &data);
        let auto_steps = accuracy.steps_per_cycle_for(&env);
        let (fixed_step, coarse) = fixed_step_for(&accuracy, gait.period(), time_scale, auto_steps);
        let velocity_scale = chain.body_length() / time_scale;
        let tolerance = accuracy.tolerance.unwrap_or(Accuracy::DEFAULT_TOLERANCE);
        let regularization = match (accuracy.regularization, fixed_step) {
            (Some(r), _) => r,
            (None, Some(_)) => Regularization::default(),
            (None, None) => Regularization::new(BAND_FACTOR * tolerance * velocity_scale)?,
        };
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
        let (wrench, _) = wrench_and_jacobian(&env, &regularization, &data, &xi, &mut forces);
        let xi_dot0 = forward_dynamics_vec(&chain, &data, &xi, &wrench);
        let p = data.inertia * xi + data.shape_momentum;
        let mu = wrench_vec(&initial_pose.transform_wrench(&vec_wrench(&p)));
        let com = initial_pose.act_point(data.com);
        let mut lag = vec![Vector2::zeros(); n];
        local_velocities(&data, &xi, &mut lag);
        let has_stiction = env.links().iter().any(|l| l.law().stiction().is_some());
        let set_valued: Vec<bool> = env
            .links()
            .iter()
            .map(|l| l.law().is_set_valued_at_rest())
            .collect();
        let any_set_valued = set_valued.iter().any(|&s| s);
        let schedule = Schedule::new(
            gait.period()
                .filter(|t| t.is_finite() && *t > 0.0 && fixed_step.is_none()),
        );
        Ok(Self {
            chain,
            env,
            gait,
            accuracy,
            regularization,
            fixed_step,
            velocity_floor: tolerance * velocity_scale,
            next_step: 1e-3 * time_scale * tolerance.sqrt(),
            min_step: 1e-12 * time_scale,
            has_stiction,
            schedule,
            data,
            shape_time: 0.0,
            forces,
            scratch_forces: vec![Vector2::zeros(); n],
            saved_forces: vec![Vector2::zeros(); n],
            lag,
            frozen: vec![None; n],
            line_terms: vec![LineTerm::default(); n],
            scratch_line_terms: vec![LineTerm::default(); n],
            start_velocities: vec![Vector2::zeros(); n],
            predicted_velocities: vec![Vector2::zeros(); n],
            set_valued,
            any_set_valued,
            stick_slip: StickSlip::Regularized,
            exact: ExactSolver::default(),
            switch_resolution: SWITCH_RESOLUTION * tolerance * time_scale,
            radau: None,
            state: State {
                time: 0.0,
                pose: initial_pose,
                heading: initial_pose.theta(),
                com,
                xi,
                xi_prev: xi,
                xi_prev2: xi,
                xi_dot0,
                step_prev: 0.0,
                step_prev2: 0.0,
                momentum_world: mu,
                momentum_world_prev: mu,
                wrench,
                steps: 0,
            },
            stats: RunStats {
                tolerance: fixed_step.is_none().then_some(tolerance),
                fixed_step,
                regularization: regularization.velocity_scale(),
                coarse_fixed_step: coarse,
                ..RunStats::default()
            },
        })
    }

    /// The same simulation with the set-valued friction treated as `mode` says (see
    /// [`StickSlip`]; the default is [`StickSlip::Regularized`]). Call it before the first step.
    ///
    /// # Errors
    /// [`ChainError::ExactStickUnsupported`] for [`StickSlip::Exact`] under error control (it
    /// takes fixed steps: set [`Accuracy::steps_per_cycle`] or [`Accuracy::time_step`]) or with
    /// a law that is not a separable shipped law.
    pub fn with_stick_slip(mut self, mode: StickSlip) -> Result<Self, ChainError> {
        if mode == StickSlip::Exact {
            if self.fixed_step.is_none() {
                return Err(ChainError::ExactStickUnsupported {
                    reason: "it takes fixed steps: set Accuracy::steps_per_cycle or \
                             Accuracy::time_step (error control of it is not built yet)",
                });
            }
            if self
                .env
                .links()
                .iter()
                .any(|l| l.frozen_level(&Vector2::zeros()).is_none())
            {
                return Err(ChainError::ExactStickUnsupported {
                    reason: "every link's law must be a separable shipped law (viscous, \
                             Coulomb box or the general law (5) per direction); the friction \
                             circle, the projected law and user laws are not supported",
                });
            }
            self.exact = ExactSolver::new(2 * self.chain.link_count());
            self.stats.regularization = 0.0;
        } else {
            self.exact = ExactSolver::default();
            self.stats.regularization = self.regularization.velocity_scale();
        }
        self.stick_slip = mode;
        Ok(self)
    }

    /// The same simulation integrated by `integrator` under error control (see
    /// [`Integrator`]; the default is [`Integrator::Bdf2`]). Call it before the first step.
    ///
    /// # Errors
    /// [`ChainError::IntegratorUnsupported`] for [`Integrator::Radau5`] in fixed-step mode,
    /// with [`StickSlip::Exact`], or after the first step.
    pub fn with_integrator(mut self, integrator: Integrator) -> Result<Self, ChainError> {
        match integrator {
            Integrator::Bdf2 => self.radau = None,
            Integrator::Radau5 => {
                if self.fixed_step.is_some() {
                    return Err(ChainError::IntegratorUnsupported {
                        reason: "Radau IIA runs under error control: set Accuracy::tolerance \
                                 and leave steps_per_cycle and time_step unset",
                    });
                }
                if self.stick_slip != StickSlip::Regularized {
                    return Err(ChainError::IntegratorUnsupported {
                        reason: "Radau IIA takes the regularised law (StickSlip::Regularized)",
                    });
                }
                if self.state.steps > 0 {
                    return Err(ChainError::IntegratorUnsupported {
                        reason: "choose the integrator before the first step",
                    });
                }
                let tol = self
                    .accuracy
                    .tolerance
                    .unwrap_or(Accuracy::DEFAULT_TOLERANCE);
                let l = self.chain.body_length();
                let m = self.chain.total_mass();
                let v = self.velocity_floor;
                let spin = self.data.inertia[(2, 2)];
                // Relative on the momenta, absolute on the position and heading (which grow
                // with the distance travelled): the floors are the velocity floor's
                // `tol L / T` as momentum and `tol L` and `tol` rad per step.
                let rtol = State6::new(0.0, 0.0, 0.0, tol, tol, tol);
                let atol = State6::new(tol * l, tol * l, tol, m * v, m * v, spin * v / l);
                let y = momentum_ode::state_of(
                    &self.data,
                    &self.state.pose,
                    self.state.heading,
                    &self.state.xi,
                );
                let mut stages = StageShapes::new(&self.chain);
                let mut sys = ChainSystem {
                    chain: &self.chain,
                    env: &self.env,
                    gait: &self.gait,
                    reg: &self.regularization,
                    current: &self.data,
                    current_time: self.state.time,
                    stages: &mut stages,
                    forces: &mut self.scratch_forces,
                    evaluations: 0,
                };
                let rate = sys.rhs(self.state.time, &y)?;
                self.radau = Some(Box::new(RadauRun {
                    core: Radau5::new(tol, rtol, atol, self.next_step, self.min_step),
                    stages,
                    y,
                    rate,
                    probe: ChainData::new(&self.chain),
                    probe_forces: vec![Vector2::zeros(); self.chain.link_count()],
                }));
            }
        }
        Ok(self)
    }

    /// Calls `f` with the simulation as it was at time `t` inside its last step, from the
    /// integrator's dense output (the state from the step's collocation polynomial, order 3
    /// between the nodes; the shape, the link forces and every observable evaluated there),
    /// and returns its result; `None`, without calling `f`, unless the integrator is
    /// [`Integrator::Radau5`] and `t` lies strictly inside the last accepted step, which ends
    /// at [`time`](Self::time). The simulation is unchanged afterwards. Allocates nothing.
    ///
    /// # Errors
    /// Any error of the gait at `t`.
    pub fn within_last_step<R>(
        &mut self,
        t: f64,
        f: impl FnOnce(&Self) -> R,
    ) -> Result<Option<R>, ChainError> {
        let Some(run) = self.radau.as_deref_mut() else {
            return Ok(None);
        };
        let Some(last) = run.core.last else {
            return Ok(None);
        };
        let end = last.t0 + last.h;
        let ends_now = (end - self.state.time).abs() <= 1e-12 * last.h.max(end.abs());
        if !(ends_now && t > last.t0 && t < end) {
            return Ok(None);
        }
        let y = last.at_fraction((t - last.t0) / last.h, run.core.nodes());
        run.probe.load_shape(&self.chain, &self.gait, t)?;
        let (xi, _) = momentum_ode::body_velocity(&run.probe, &y);
        let f_w = crate::environment::wrench(
            &self.env,
            &self.regularization,
            &run.probe,
            &xi,
            &mut run.probe_forces,
        );
        std::mem::swap(&mut self.data, &mut run.probe);
        std::mem::swap(&mut self.forces, &mut run.probe_forces);
        let saved = self.state;
        let pose = momentum_ode::pose_of(&self.data, &y);
        let p = self.data.inertia * xi + self.data.shape_momentum;
        let s = &mut self.state;
        s.time = t;
        s.pose = pose;
        s.heading = y[2];
        s.com = Vector2::new(y[0], y[1]);
        s.xi = xi;
        s.wrench = f_w;
        s.momentum_world = wrench_vec(&pose.transform_wrench(&vec_wrench(&p)));
        let out = f(self);
        self.state = saved;
        if let Some(run) = self.radau.as_deref_mut() {
            std::mem::swap(&mut self.data, &mut run.probe);
            std::mem::swap(&mut self.forces, &mut run.probe_forces);
        }
        Ok(Some(out))
    }

    /// The integrator of error-controlled mode (see [`with_integrator`](Self::with_integrator)).
    pub fn integrator(&self) -> Integrator {
        if self.radau.is_some() {
            Integrator::Radau5
        } else {
            Integrator::Bdf2
        }
    }

    /// The treatment of the set-valued friction (see [`with_stick_slip`](Self::with_stick_slip)).
    pub fn stick_slip(&self) -> StickSlip {
        self.stick_slip
    }

    /// Under [`StickSlip::Exact`], whether link `link`'s tangential and normal velocity
    /// components are stuck at the end of the last step (velocity exactly zero, force the
    /// constraint force inside its bound); `None` under [`StickSlip::Regularized`] or for a
    /// link out of range.
    pub fn stuck(&self, link: usize) -> Option<[bool; 2]> {
        if self.stick_slip != StickSlip::Exact || link >= self.chain.link_count() {
            return None;
        }
        Some([
            self.exact.is_stuck(2 * link),
            self.exact.is_stuck(2 * link + 1),
        ])
    }

    /// Advance by one step: in error-controlled mode one accepted adaptive step, in fixed-step
    /// mode one fixed step.
    pub fn step(&mut self) -> Result<(), ChainError> {
        match self.fixed_step {
            Some(h) => self.step_by(h),
            None => {
                let h = self.proposal();
                self.adaptive(h).map(|_| ())
            }
        }
    }

    /// Advance by one step (as [`step`](Self::step)) that does not pass `t_end` (s); does nothing
    /// if `t_end <= time()`. Callers that integrate along the run (cycle means) step with this
    /// and sample after every step.
    pub fn step_towards(&mut self, t_end: f64) -> Result<(), ChainError> {
        let h = match self.fixed_step {
            Some(h) => h,
            None => self.proposal(),
        };
        if let Some((step, last)) = next_step(self.state.time, t_end, h)? {
            let taken = match self.fixed_step {
                Some(_) => {
                    self.step_with_retries(step, 0)?;
                    step
                }
                None => self.adaptive(step)?,
            };
            // The error control may have shortened the step: land on `t_end` (removing the
            // rounding of the sum of steps) only if the step taken was the last one.
            if last && taken == step {
                self.state.time = t_end;
            }
        }
        Ok(())
    }

    /// Advance to time `t_end` (s), landing exactly on it: adaptive steps (error control) or
    /// fixed steps, with the last one or two shortened. Does nothing if `t_end <= time()`.
    pub fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
        while self.state.time < t_end {
            let before = self.state.time;
            self.step_towards(t_end)?;
            if self.state.time == before {
                break;
            }
        }
        Ok(())
    }

    /// Advance by a step of `h` seconds (positive and finite), without error control.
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
        let guess = self.linear_guess(h);
        match self.try_step(h, Lag::Previous, guess) {
            Err(ChainError::NewtonDidNotConverge { .. }) if depth < 6 => {
                self.stats.steps_rejected += 1;
                self.step_with_retries(0.5 * h, depth + 1)?;
                self.step_with_retries(0.5 * h, depth + 1)
            }
            Ok(()) => {
                self.stats.steps_accepted += 1;
                Ok(())
            }
            other => other,
        }
    }

    /// Newton's first guess in fixed-step mode: linear extrapolation of the last two velocities.
    fn linear_guess(&self, h: f64) -> Vector3<f64> {
        let s = &self.state;
        if s.steps == 0 {
            s.xi
        } else {
            s.xi + (s.xi - s.xi_prev) * (h / s.step_prev)
        }
    }

    /// The predictor: extrapolation of the body velocity to `time + h` through the last three
    /// accepted values (quadratic), the last two (linear) after one step, or with the initial
    /// acceleration (Euler) at the start.
    fn extrapolate(&self, h: f64) -> Vector3<f64> {
        let s = &self.state;
        match s.steps {
            0 => s.xi + s.xi_dot0 * h,
            1 => s.xi + (s.xi - s.xi_prev) * (h / s.step_prev),
            _ => {
                let (h1, h2) = (s.step_prev, s.step_prev2);
                let l0 = (h + h1) * (h + h1 + h2) / (h1 * (h1 + h2));
                let l1 = -h * (h + h1 + h2) / (h1 * h2);
                let l2 = h * (h + h1) / ((h1 + h2) * h2);
                s.xi * l0 + s.xi_prev * l1 + s.xi_prev2 * l2
            }
        }
    }

    /// The step to try next under error control: the controller's proposal, or for a periodic
    /// gait the schedule's (see [`Schedule`]).
    fn proposal(&self) -> f64 {
        self.schedule
            .proposal(self.state.time, self.next_step)
            .unwrap_or(self.next_step)
    }

    /// One accepted step of error-controlled integration by the chosen integrator, no longer
    /// than `h`; returns the step taken (s).
    fn adaptive(&mut self, h: f64) -> Result<f64, ChainError> {
        if self.radau.is_some() {
            self.radau_step(h)
        } else {
            self.adaptive_step(h)
        }
    }

    /// One accepted Radau IIA step no longer than `h` (see [`Integrator::Radau5`]).
    fn radau_step(&mut self, h: f64) -> Result<f64, ChainError> {
        let Some(run) = self.radau.as_deref_mut() else {
            return self.adaptive_step(h);
        };
        let t0 = self.state.time;
        if self.shape_time != t0 {
            // The gait was changed at this time (`gait_mut`): the shape, and the stages'.
            self.shape_time = f64::NAN;
            self.data.load_shape(&self.chain, &self.gait, t0)?;
            self.shape_time = t0;
            run.stages.clear();
        }
        let before = run.core.work;
        let mut sys = ChainSystem {
            chain: &self.chain,
            env: &self.env,
            gait: &self.gait,
            reg: &self.regularization,
            current: &self.data,
            current_time: t0,
            stages: &mut run.stages,
            forces: &mut self.scratch_forces,
            evaluations: 0,
        };
        run.core.h = h;
        let outcome = run.core.step(&mut sys, t0, &run.y, &run.rate, h);
        let mut evaluations = sys.evaluations;
        let work = run.core.work;
        self.stats.steps_accepted += work.accepted - before.accepted;
        self.stats.steps_rejected += work.rejected - before.rejected;
        self.stats.newton_iterations += work.newton_iterations - before.newton_iterations;
        let accepted = match outcome {
            Ok(a) => a,
            Err(e) => {
                self.stats.force_evaluations += evaluations;
                return Err(e);
            }
        };
        let t1 = t0 + accepted.h;
        // The end's shape: the last stage's (c_3 = 1), made the current one.
        match run.stages.find(t1) {
            Some(k) => run.stages.swap_into(k, &mut self.data),
            None => self.data.load_shape(&self.chain, &self.gait, t1)?,
        }
        self.shape_time = t1;
        let y1 = accepted.y1;
        let mut sys = ChainSystem {
            chain: &self.chain,
            env: &self.env,
            gait: &self.gait,
            reg: &self.regularization,
            current: &self.data,
            current_time: t1,
            stages: &mut run.stages,
            forces: &mut self.forces,
            evaluations: 0,
        };
        let (rate, xi, f) = sys.evaluate(t1, &y1)?;
        evaluations += sys.evaluations;
        self.stats.force_evaluations += evaluations;
        run.y = y1;
        run.rate = rate;
        self.next_step = run.core.h;
        let pose = momentum_ode::pose_of(&self.data, &y1);
        let p = self.data.inertia * xi + self.data.shape_momentum;
        let s = &mut self.state;
        s.xi_prev2 = s.xi_prev;
        s.xi_prev = s.xi;
        s.xi = xi;
        s.step_prev2 = s.step_prev;
        s.step_prev = accepted.h;
        s.pose = pose;
        s.heading = y1[2];
        s.com = Vector2::new(y1[0], y1[1]);
        s.momentum_world_prev = s.momentum_world;
        s.momentum_world = wrench_vec(&pose.transform_wrench(&vec_wrench(&p)));
        s.wrench = f;
        s.time = t1;
        s.steps += 1;
        local_velocities(&self.data, &xi, &mut self.lag);
        self.schedule.accepted(t0, t1, accepted.err);
        Ok(accepted.h)
    }

    /// One accepted step of error-controlled integration, trying `h` first; returns the step
    /// taken (s).
    fn adaptive_step(&mut self, mut h: f64) -> Result<f64, ChainError> {
        let scale_z = self.chain.body_length();
        let tol = self
            .accuracy
            .tolerance
            .unwrap_or(Accuracy::DEFAULT_TOLERANCE);
        let floor = self.velocity_floor;
        let mut rejected_before = false;
        let mut switch_cuts = 0;
        // The step that passed the error control before cuts at switches.
        let mut uncut: Option<f64> = None;
        local_velocities(&self.data, &self.state.xi, &mut self.start_velocities);
        loop {
            if h < self.min_step {
                return Err(ChainError::StepTooSmall {
                    time: self.state.time,
                    step: h,
                });
            }
            let guess = self.extrapolate(h);
            let saved = self.state;
            self.saved_forces.copy_from_slice(&self.forces);
            let mut outcome = self.try_step(h, Lag::Predictor, guess);
            let mut first_pass = None;
            if outcome.is_ok() && self.has_stiction {
                // Second pass with the Stribeck level at the first pass's velocities.
                let first = self.state.xi;
                first_pass = Some(first);
                // Restored without its lag: the second pass's lag is the first pass's solution.
                self.state = saved;
                std::mem::swap(&mut self.forces, &mut self.saved_forces);
                local_velocities(&self.data, &first, &mut self.lag);
                self.saved_forces.copy_from_slice(&self.forces);
                outcome = self.try_step(h, Lag::Given, first);
            }
            match outcome {
                Ok(()) => {}
                Err(ChainError::NewtonDidNotConverge { .. }) => {
                    self.restore(saved);
                    self.stats.steps_rejected += 1;
                    rejected_before = true;
                    h *= 0.25;
                    continue;
                }
                Err(e) => {
                    self.restore(saved);
                    return Err(e);
                }
            }
            // The local error, from the corrector - predictor difference.
            let coefficient = match saved.steps {
                0 => 0.5,
                1 => 1.0,
                _ => BDF2_ESTIMATE,
            };
            let x = self.state.xi;
            let mut err: f64 = 0.0;
            for k in 0..3 {
                let w = if k == 2 { scale_z } else { 1.0 };
                let d = (x[k] - guess[k]).abs() * w * coefficient;
                // The change between the two passes: what lagging the Stribeck level leaves.
                let lagging = first_pass.map_or(0.0, |f: Vector3<f64>| (x[k] - f[k]).abs() * w);
                let size = x[k].abs().max(saved.xi[k].abs()) * w;
                err = err.max(d.max(lagging) / (floor + tol * size));
            }
            let order_exponent = if saved.steps == 0 { 0.5 } else { 1.0 / 3.0 };
            let factor = if err > 0.0 {
                SAFETY * err.powf(-order_exponent)
            } else {
                MAX_GROWTH
            };
            // A link's velocity component that changes sign within the step (from outside the
            // regularisation band to outside it) or enters the band switches its Coulomb-type
            // force there, and the other links' forces jump with it: end the step just before the
            // first switch, so that the next step crosses it in a step no longer than the
            // resolution (see `SWITCH_RESOLUTION`). Also when the error control rejects the step:
            // the force's jump is then most often what the estimate sees (it is that of a smooth
            // solution's third derivative, and a kink makes it fall only as the step, not its
            // cube), so the controller's shorter step would still hold the switch and be rejected
            // again; the step that ends before the switch is smooth. (Issue 13: on 11 links this
            // took Coulomb's rejected steps per cycle from 971 to 512, fine sand's 930 to 691.)
            let locate = self.any_set_valued
                && switch_cuts < MAX_LOCATION_CUTS
                && h > self.switch_resolution;
            let cut = if locate {
                // The predictor's link velocities at the end (`data` holds the end's shape).
                local_velocities(&self.data, &guess, &mut self.predicted_velocities);
                self.switch_cut(h)
            } else {
                None
            };
            if let Some(cut) = cut {
                self.restore(saved);
                self.stats.steps_rejected += 1;
                switch_cuts += 1;
                if err <= 1.0 {
                    uncut.get_or_insert(h);
                    h = cut;
                } else {
                    rejected_before = true;
                    h = cut.min(h * SAFETY);
                }
                continue;
            }
            if err <= 1.0 {
                self.stats.steps_accepted += 1;
                let growth = if rejected_before { 1.0 } else { MAX_GROWTH };
                // After a cut at a switch, at least the rest of the step that the error control
                // had accepted (the steps need not grow back from the resolution).
                self.next_step =
                    (h * factor.clamp(MIN_SHRINK, growth)).max(uncut.map_or(0.0, |u| u - h));
                self.schedule.accepted(saved.time, self.state.time, err);
                return Ok(h);
            }
            self.restore(saved);
            self.stats.steps_rejected += 1;
            rejected_before = true;
            h *= factor.clamp(MIN_SHRINK, SAFETY);
        }
    }

    /// The step to try instead of `h` because a link component switches inside it (changes
    /// sign or enters the band, located by [`located_switch`]; `self.lag` holds the end
    /// velocities and `self.predicted_velocities` the predictor's), if one does: ending half the
    /// switch resolution `r` before the switch if it is more than `r` from the start, else half
    /// of `r` past it (the step that crosses it, at most `1.5 r` long). `None` if `h` is already
    /// that crossing step.
    fn switch_cut(&self, h: f64) -> Option<f64> {
        let theta = located_switch(
            &self.start_velocities,
            &self.lag,
            Some(&self.predicted_velocities),
            &self.set_valued,
            self.regularization.velocity_scale(),
        )?;
        let r = self.switch_resolution;
        let at = theta * h;
        let cut = if at > r { at - 0.5 * r } else { at + 0.5 * r };
        (cut < h).then_some(cut)
    }

    fn restore(&mut self, saved: State) {
        self.state = saved;
        std::mem::swap(&mut self.forces, &mut self.saved_forces);
        local_velocities(&self.data, &self.state.xi, &mut self.lag);
    }

    /// One implicit step from Newton's guess `guess` (the predictor); leaves the state untouched
    /// if it fails. `lag`: where the laws' velocity-weakening part is evaluated.
    fn try_step(&mut self, h: f64, lag: Lag, guess: Vector3<f64>) -> Result<(), ChainError> {
        let st = self.state;
        let t1 = st.time + h;
        if self.shape_time != t1 {
            // Marked unknown first: if the gait fails, the buffers hold a partial shape.
            self.shape_time = f64::NAN;
            self.data.load_shape(&self.chain, &self.gait, t1)?;
            self.shape_time = t1;
        }
        if lag == Lag::Predictor {
            local_velocities(&self.data, &guess, &mut self.lag);
        }
        // The lag is fixed for the whole Newton iteration: freeze the laws' levels at it once.
        let line_model = freeze_levels(&self.env, &self.lag, &mut self.frozen);

        // Variable-step BDF2 on the world momentum (backward Euler on the first step).
        let (a1, a0, beta) = if st.steps == 0 {
            (1.0, 0.0, 1.0)
        } else {
            let w = h / st.step_prev;
            let d = 1.0 + 2.0 * w;
            ((1.0 + w) * (1.0 + w) / d, -w * w / d, (1.0 + w) / d)
        };
        let mu_hat = st.momentum_world * a1 + st.momentum_world_prev * a0;
        let bh = beta * h;
        let scale = Vector3::new(1.0, 1.0, self.chain.body_length());
        let inertia = self.data.inertia;
        let b = self.data.shape_momentum;

        let reg = self.regularization;
        let xi0 = st.xi;
        let heading0 = st.heading;
        let com0 = st.com;
        let linear0 = st.momentum_world.xy();
        let half_step_per_mass = 0.5 * h / self.chain.total_mass();
        let com_body = self.data.com;
        // The pose at the end of the step for end velocity x: heading by the trapezoidal rule on
        // omega, centre of mass by the trapezoidal rule on the world linear momentum, and the
        // central link placed so that the chain's centre of mass is there. Returned as the
        // central link's position, the heading's (cos, sin), the heading and the centre of mass
        // (the `Pose` is built once, for the solution: it would take the same `sin_cos` again).
        let end_pose = move |x: &Vector3<f64>, p_body: &Vector3<f64>| {
            let heading = heading0 + 0.5 * h * (xi0.z + x.z);
            let (s, c) = heading.sin_cos();
            let linear1 = Vector2::new(c * p_body.x - s * p_body.y, s * p_body.x + c * p_body.y);
            let com1 = com0 + (linear0 + linear1) * half_step_per_mass;
            let offset = Vector2::new(
                c * com_body.x - s * com_body.y,
                s * com_body.x + c * com_body.y,
            );
            (com1 - offset, (c, s), heading, com1)
        };
        if self.stick_slip == StickSlip::Exact {
            let (x, f) = self.exact_solve(t1, &guess, &mu_hat, bh, end_pose)?;
            self.finish_step(h, t1, x, f, end_pose);
            return Ok(());
        }
        let env = &self.env;
        let data = &self.data;
        let lag = &self.lag[..];
        let frozen = &self.frozen[..];
        let evaluations = std::cell::Cell::new(0u64);
        // Residual of the implicit step and its (approximate) Jacobian at body velocity x.
        let eval = |x: &Vector3<f64>, forces: &mut [Vector2<f64>], terms: &mut [LineTerm]| {
            evaluations.set(evaluations.get() + 1);
            let p_body = inertia * x + b;
            let (pos1, (c, s), _, _) = end_pose(x, &p_body);
            // The world momentum transported to the end frame, `g1^-1 . mu_hat`: the arithmetic
            // of `Pose::inverse` and `Pose::transform_wrench`, without building the pose.
            let (ix, iy) = (-(c * pos1.x + s * pos1.y), s * pos1.x - c * pos1.y);
            let fx = c * mu_hat.x + s * mu_hat.y;
            let fy = -s * mu_hat.x + c * mu_hat.y;
            let target = Vector3::new(fx, fy, mu_hat.z + ix * fy - iy * fx);
            let (f, df) =
                wrench_and_jacobian_frozen(env, &reg, data, x, lag, frozen, forces, terms);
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
            (residual, jac, f)
        };
        let norm = |r: &Vector3<f64>| Vector3::new(r.x, r.y, r.z / scale.z).norm();
        let newton_tolerance = if self.fixed_step.is_some() {
            self.accuracy.newton_tolerance
        } else {
            self.accuracy
                .newton_tolerance
                .min(1e-3 * self.velocity_floor)
                .min(1e-2 * self.regularization.velocity_scale())
        };

        let mut x = guess;
        let (mut res, mut jac, mut f) = eval(&x, &mut self.forces, &mut self.line_terms);
        let mut converged = false;
        let mut iterations = 0;
        let mut line_evaluations = 0;
        // The step length along each Newton direction (see `newton_step_length`): with every
        // law frozen and one of them Coulomb-type, under error control (a band of 1e-2 tol L /
        // T, which full steps overshoot) the model's exact minimiser; in fixed-step mode the
        // full step when it reduces the residual, else the model's; otherwise (user laws,
        // linear laws) the full step, halved until the residual falls.
        let model = line_model;
        let model_first = model && self.fixed_step.is_none();
        for _ in 0..self.accuracy.max_newton_iterations {
            iterations += 1;
            let Some(jinv) = jac.try_inverse() else {
                break;
            };
            let dx = -(jinv * res);
            if dx.component_mul(&scale).norm() <= newton_tolerance {
                // The remaining correction is below the tolerance: take it without another
                // evaluation (the forces stay those at x, off by less than the tolerance).
                x += dx;
                converged = true;
                break;
            }
            let mut line = |terms: &mut [LineTerm]| {
                let found = newton_step_length(data, frozen, &reg, &dx, &res, &inertia, bh, terms);
                found.map(|(s, n)| {
                    line_evaluations += n;
                    s
                })
            };
            let mut s = 1.0;
            if model_first && let Some(length) = line(&mut self.line_terms) {
                s = length;
            }
            let r0 = norm(&res);
            loop {
                let xt = x + dx * s;
                let trial = eval(&xt, &mut self.scratch_forces, &mut self.scratch_line_terms);
                let accept = model_first || norm(&trial.0) <= (1.0 - 1e-4 * s) * r0 || s < 1e-8;
                // The full step does not reduce the residual: the model's step length, if the
                // laws have one, else halving.
                let next = match (s == 1.0 && model, accept) {
                    (true, false) => line(&mut self.line_terms).filter(|&l| l < 1.0),
                    _ => None,
                };
                if accept {
                    std::mem::swap(&mut self.forces, &mut self.scratch_forces);
                    std::mem::swap(&mut self.line_terms, &mut self.scratch_line_terms);
                    x = xt;
                    (res, jac, f) = trial;
                    break;
                }
                match next {
                    Some(length) => {
                        let xt = x + dx * length;
                        let trial =
                            eval(&xt, &mut self.scratch_forces, &mut self.scratch_line_terms);
                        std::mem::swap(&mut self.forces, &mut self.scratch_forces);
                        std::mem::swap(&mut self.line_terms, &mut self.scratch_line_terms);
                        x = xt;
                        (res, jac, f) = trial;
                        break;
                    }
                    None => s *= 0.5,
                }
            }
        }
        self.stats.newton_iterations += iterations;
        self.stats.line_search_evaluations += line_evaluations;
        self.stats.force_evaluations += evaluations.get();
        if !x.iter().all(|v| v.is_finite()) {
            return Err(ChainError::Diverged { time: t1 });
        }
        if !converged {
            return Err(ChainError::NewtonDidNotConverge {
                time: t1,
                residual: norm(&res),
            });
        }
        self.finish_step(h, t1, x, f, end_pose);
        Ok(())
    }

    /// The state update of an implicit step that found the end velocity `x` and wrench `f`.
    fn finish_step(
        &mut self,
        h: f64,
        t1: f64,
        x: Vector3<f64>,
        f: Vector3<f64>,
        end_pose: impl Fn(&Vector3<f64>, &Vector3<f64>) -> EndPose,
    ) {
        let p1 = self.data.inertia * x + self.data.shape_momentum;
        let (pos1, _, heading1, com1) = end_pose(&x, &p1);
        let g1 = Pose::new(pos1.x, pos1.y, heading1);
        let s = &mut self.state;
        s.xi_prev2 = s.xi_prev;
        s.xi_prev = s.xi;
        s.xi = x;
        s.step_prev2 = s.step_prev;
        s.step_prev = h;
        s.pose = g1;
        s.heading = heading1;
        s.com = com1;
        s.momentum_world_prev = s.momentum_world;
        s.momentum_world = wrench_vec(&g1.transform_wrench(&vec_wrench(&p1)));
        s.wrench = f;
        s.time = t1;
        s.steps += 1;
        local_velocities(&self.data, &x, &mut self.lag);
        if self.stick_slip == StickSlip::Exact {
            // A stuck component's velocity is zero exactly (not its rounding): its level in the
            // next step is the static one.
            for &j in self.exact.stuck_set() {
                let v = &mut self.lag[j / 2];
                if j % 2 == 0 {
                    v.x = 0.0;
                } else {
                    v.y = 0.0;
                }
            }
        }
    }

    /// The exact implicit step of [`StickSlip::Exact`]: the end velocity and the wrench (and
    /// the link forces, into `self.forces`). The laws are frozen at `self.lag` (see
    /// [`freeze_levels`]); the transported momentum's rotation with the new heading is iterated,
    /// every iteration solving the step's convex problem exactly (see [`ExactSolver`]), until
    /// the velocity changes by less than the Newton tolerance.
    fn exact_solve(
        &mut self,
        t1: f64,
        guess: &Vector3<f64>,
        mu_hat: &Vector3<f64>,
        bh: f64,
        end_pose: impl Fn(&Vector3<f64>, &Vector3<f64>) -> EndPose,
    ) -> Result<(Vector3<f64>, Vector3<f64>), ChainError> {
        let inertia = self.data.inertia;
        let b = self.data.shape_momentum;
        for (i, (rows, law)) in self.data.rows.iter().zip(&self.frozen).enumerate() {
            let Some(law) = law else {
                return Err(ChainError::ExactStickUnsupported {
                    reason: "a link's law has no frozen separable form",
                });
            };
            let (level, viscous) = (law.levels(), law.viscous_coefficients());
            self.exact.comps[2 * i] = Component {
                a: rows.tangent,
                d: rows.offset.x,
                level: level[0],
                viscous: viscous[0],
            };
            self.exact.comps[2 * i + 1] = Component {
                a: rows.normal,
                d: rows.offset.y,
                level: level[1],
                viscous: viscous[1],
            };
        }
        let scale_z = self.chain.body_length();
        let tolerance = self.accuracy.newton_tolerance;
        let cap = 16 + 4 * self.exact.comps.len() as u32;
        let mut x = *guess;
        let (mut converged, mut outer, mut change) = (false, 0, f64::INFINITY);
        for _ in 0..self.accuracy.max_newton_iterations {
            outer += 1;
            // The world momentum transported to the end frame at the current estimate of the
            // end pose (as the regularised step's residual does).
            let p_body = inertia * x + b;
            let (pos1, (c, s), _, _) = end_pose(&x, &p_body);
            let (ix, iy) = (-(c * pos1.x + s * pos1.y), s * pos1.x - c * pos1.y);
            let fx = c * mu_hat.x + s * mu_hat.y;
            let fy = -s * mu_hat.x + c * mu_hat.y;
            let target = Vector3::new(fx, fy, mu_hat.z + ix * fy - iy * fx);
            let q = target - b;
            // Warm from the last stuck set; should that fail (the iteration cap), cold from the
            // current estimate.
            let Some(solved) = self
                .exact
                .solve(&inertia, &q, bh, &x, true, cap)
                .or_else(|| self.exact.solve(&inertia, &q, bh, &x, false, cap))
            else {
                break;
            };
            self.stats.friction_solver_iterations += u64::from(solved.iterations);
            self.stats.line_search_evaluations += u64::from(solved.passes);
            let dx = solved.x - x;
            x = solved.x;
            change = Vector3::new(dx.x, dx.y, dx.z * scale_z).norm();
            if change <= tolerance {
                converged = true;
                break;
            }
        }
        self.stats.newton_iterations += outer;
        self.stats.force_evaluations += 1;
        if !x.iter().all(|v| v.is_finite()) {
            self.exact.clear_stuck();
            return Err(ChainError::Diverged { time: t1 });
        }
        if !converged {
            self.exact.clear_stuck();
            return Err(ChainError::NewtonDidNotConverge {
                time: t1,
                residual: change,
            });
        }
        let mut f = Vector3::zeros();
        for i in 0..self.chain.link_count() {
            let fl = Vector2::new(self.exact.force(2 * i), self.exact.force(2 * i + 1));
            accumulate(&self.data, i, &fl, &mut f, &mut self.forces);
        }
        Ok((x, f))
    }

    /// The work and accuracy record of the run so far.
    pub fn run_stats(&self) -> RunStats {
        self.stats
    }

    /// The regularisation in use (resolved from [`Accuracy::regularization`]).
    pub fn regularization(&self) -> &Regularization {
        &self.regularization
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        self.state.time
    }
    /// The step (s) the next [`step`](Self::step) tries: the fixed step, or in error-controlled
    /// mode the controller's proposal.
    pub fn nominal_step(&self) -> f64 {
        self.fixed_step.unwrap_or(self.next_step)
    }
    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.state.steps
    }
    /// Newton iterations taken so far (over all steps).
    pub fn newton_iterations(&self) -> u64 {
        self.stats.newton_iterations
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

    /// The shape trajectory, mutable: change an online source's command between steps (e.g.
    /// `gaits::ShapeSource::command` at [`time`](Self::time)), then call
    /// [`refresh_time_scale`](Self::refresh_time_scale) if its time scale changed. The change
    /// must keep the shape continuous (C2) at the current time, as `gaits`' online sources do:
    /// the integrator does not re-start.
    pub fn gait_mut(&mut self) -> &mut G {
        self.shape_time = f64::NAN;
        if let Some(run) = self.radau.as_deref_mut() {
            run.stages.clear();
        }
        &mut self.gait
    }

    /// Re-sizes the automatic fixed step from the gait's current
    /// [`time_scale`](ShapeTrajectory::time_scale) (the laws' count per time scale; see
    /// [`Accuracy`]). A user-set `time_step`, or `steps_per_cycle` of a periodic gait, is kept;
    /// under error control nothing changes (the controller sizes the steps).
    pub fn refresh_time_scale(&mut self) {
        if self.fixed_step.is_none() {
            return;
        }
        let scale = gait_time_scale(self.gait.time_scale(), &self.data);
        let auto = self.accuracy.steps_per_cycle_for(&self.env);
        let (fixed, coarse) = fixed_step_for(&self.accuracy, self.gait.period(), scale, auto);
        self.fixed_step = fixed;
        self.stats.fixed_step = fixed;
        self.stats.coarse_fixed_step |= coarse;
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
        self.state.pose
    }
    /// Body velocity `xi = g^-1 g'` of the central link.
    pub fn body_velocity(&self) -> Twist {
        vec_twist(&self.state.xi)
    }
    /// Body momentum `p = I(r) xi + B(r) r'` (body frame).
    pub fn body_momentum(&self) -> Wrench {
        vec_wrench(&(self.data.inertia * self.state.xi + self.data.shape_momentum))
    }
    /// Total linear and angular momentum in the world frame (angular about the world origin).
    pub fn world_momentum(&self) -> Wrench {
        vec_wrench(&self.state.momentum_world)
    }
    /// The environment's wrench on the body (body frame, about the central link's centre).
    pub fn environment_wrench(&self) -> Wrench {
        vec_wrench(&self.state.wrench)
    }
    /// Environment forces on every link in the body frame (N), tail first.
    pub fn link_forces_body(&self) -> &[Vector2<f64>] {
        &self.forces
    }
    /// Environment force on link `i` in the world frame (N).
    pub fn link_force(&self, i: usize) -> Option<Vector2<f64>> {
        self.forces.get(i).map(|f| self.state.pose.act_vector(*f))
    }
    /// World pose of link `i` (its centre and its tangent's angle).
    pub fn link_pose(&self, i: usize) -> Option<Pose> {
        self.data.world_link_pose(&self.state.pose, i)
    }
    /// World velocity of link `i`'s centre (m/s).
    pub fn link_velocity(&self, i: usize) -> Option<Vector2<f64>> {
        self.data
            .world_link_velocity(&self.state.pose, &self.state.xi, i)
    }
    /// World position of joint `k` (the front end of link `k`, m).
    pub fn joint_position(&self, k: usize) -> Option<Vector2<f64>> {
        let link = self.chain.links().get(k)?;
        let p = self.data.pos[k] + self.data.tangent[k] * (0.5 * link.length());
        Some(self.state.pose.act_point(p))
    }
    /// World position of the centre of mass of the whole chain (m).
    pub fn centre_of_mass(&self) -> Vector2<f64> {
        self.state.com
    }
    /// Heading of the central link (rad), unwrapped: it counts whole turns instead of wrapping
    /// to (-pi, pi].
    pub fn heading(&self) -> f64 {
        self.state.heading
    }
    /// Body acceleration `xi'` at the current state (from the Newton-Euler forward dynamics with
    /// the current environment forces).
    pub fn body_acceleration(&self) -> Twist {
        let f = self.state.wrench;
        vec_twist(&forward_dynamics_vec(
            &self.chain,
            &self.data,
            &self.state.xi,
            &f,
        ))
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
        let xd = forward_dynamics_vec(&self.chain, &self.data, &self.state.xi, &self.state.wrench);
        inverse_dynamics_vec(
            &self.chain,
            &self.data,
            &self.state.xi,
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
            time: self.state.time,
            pose: self.state.pose,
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

/// The gait's time scale (s): its [`time_scale`](ShapeTrajectory::time_scale) (the period, or an
/// online source's current `1 / f`), or when it has none `2 pi` over the shape's
/// angular rate at `t = 0`, `sqrt(sum r''^2 / sum r'^2)` (exact for a harmonic wave whose
/// joints' phases spread over a cycle), or 1 s for a shape at rest.
pub(crate) fn gait_time_scale(scale: Option<f64>, data: &ChainData) -> f64 {
    let period = scale;
    if let Some(t) = period.filter(|t| t.is_finite() && *t > 0.0) {
        return t;
    }
    let rate2: f64 = data.rd.iter().map(|v| v * v).sum();
    let acc2: f64 = data.rdd.iter().map(|v| v * v).sum();
    let omega = if rate2 > 0.0 && acc2 > 0.0 {
        (acc2 / rate2).sqrt()
    } else {
        0.0
    };
    if omega.is_finite() && omega > 0.0 {
        2.0 * std::f64::consts::PI / omega
    } else {
        1.0
    }
}

/// The fixed step (s) of fixed-step mode (`None`: error control) and whether it is coarser than
/// the laws' automatic choice of `auto_steps` per cycle (or per time scale).
fn fixed_step_for(
    accuracy: &Accuracy,
    period: Option<f64>,
    time_scale: f64,
    auto_steps: usize,
) -> (Option<f64>, bool) {
    let periodic = period.filter(|t| t.is_finite() && *t > 0.0);
    let auto = time_scale / auto_steps as f64;
    match (periodic, accuracy.steps_per_cycle, accuracy.time_step) {
        (Some(t), Some(n), _) => (Some(t / n as f64), n < auto_steps),
        (_, _, Some(h)) => (Some(h), h > auto * (1.0 + 1e-9)),
        // Steps per cycle asked of an aperiodic gait: the laws' count over its time scale.
        (None, Some(_), None) => (Some(auto), false),
        (_, None, None) => match accuracy.tolerance {
            Some(_) => (None, false),
            // The automatic fixed step: the laws' count per period, or per time scale of an
            // aperiodic gait.
            None => (Some(auto), false),
        },
    }
}

/// The fraction of a step at which the first velocity component of a link with a set-valued
/// law switches, if one does so before [`SWITCH_LATE`] of the step: the switch location of both
/// models' error control (see [`located_switch`] for what counts as a switch and how it is
/// located). `predicted`: the links' velocities at the end of the step by the predictor, or
/// `None` to locate sign changes only.
pub(crate) fn first_switch(
    start: &[Vector2<f64>],
    end: &[Vector2<f64>],
    predicted: Option<&[Vector2<f64>]>,
    set_valued: &[bool],
    eps: f64,
) -> Option<f64> {
    located_switch(start, end, predicted, set_valued, eps).filter(|&theta| theta < SWITCH_LATE)
}

/// The fraction of a step (in `[0, 1]`) at which the first velocity component of a link with a
/// set-valued law switches, if one does:
/// - a **sign change** from outside the band `|v| <= eps` at the start (`start`) to outside it
///   at the end (`end`): the law's force jumps from one side's level to the other's; located by
///   linear interpolation of the velocity, `|v_a| / (|v_a| + |v_b|)`;
/// - a **band entry** (stick onset), from outside the band at the start to inside it at the
///   end (only with `predicted`, the links' velocities at the end of the step by the
///   predictor): the force jumps from the sliding level to the constraint force that holds the
///   link, and the other links' forces jump with it (on 21 links on fine sand, a link sticking
///   inside a step moved the foremost link's force by 0.1 N, 70 % of its level). The end
///   velocity says nothing about when the band was reached (it is held there), so the entry is
///   located where the velocity's linear interpolation from the start towards the predictor's
///   end value reaches the band edge, `(|v_a| - eps) / (|v_a| - s v_p)` (`s` the sign of
///   `v_a`) if the predictor reaches the band within the step, else at half the step (the link
///   stuck sooner than its predicted motion says, e.g. held by another link's switch: bisection,
///   which the cuts refine).
///
/// Leaving the band (break-away) is not a switch: the force is continuous there (it reaches the
/// bound the law allows and slides from it), and a break-away caused by another link's switch
/// is located at that switch.
pub(crate) fn located_switch(
    start: &[Vector2<f64>],
    end: &[Vector2<f64>],
    predicted: Option<&[Vector2<f64>]>,
    set_valued: &[bool],
    eps: f64,
) -> Option<f64> {
    let mut first: Option<f64> = None;
    for (i, ((a, b), _)) in start
        .iter()
        .zip(end)
        .zip(set_valued)
        .enumerate()
        .filter(|(_, (_, set_valued))| **set_valued)
    {
        let p = predicted.and_then(|p| p.get(i));
        let components = [(a.x, b.x, p.map(|p| p.x)), (a.y, b.y, p.map(|p| p.y))];
        for (va, vb, vp) in components {
            if va.abs() <= eps {
                continue;
            }
            let theta = if vb.abs() > eps {
                if va * vb >= 0.0 {
                    continue;
                }
                va.abs() / (va.abs() + vb.abs())
            } else if let Some(vp) = vp.filter(|_| va.abs() > ENTRY_MARGIN * eps) {
                let (a, p) = (va.abs(), vp * va.signum());
                if p <= eps { (a - eps) / (a - p) } else { 0.5 }
            } else {
                continue;
            };
            first = Some(first.map_or(theta, |f: f64| f.min(theta)));
        }
    }
    first
}

/// The end pose of an implicit step: the central link's position, the heading's (cos, sin),
/// the heading and the centre of mass.
type EndPose = (Vector2<f64>, (f64, f64), f64, Vector2<f64>);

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

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn a_sign_change_is_located_by_linear_interpolation() {
        // Normal component 3e-3 -> -1e-3: zero at 3/4 of the step.
        let theta = located_switch(&[v(0.1, 3e-3)], &[v(0.1, -1e-3)], None, &[true], 1e-8);
        assert!((theta.unwrap() - 0.75).abs() < 1e-12);
        // Not for a link whose law is not set-valued.
        assert_eq!(
            located_switch(&[v(0.1, 3e-3)], &[v(0.1, -1e-3)], None, &[false], 1e-8),
            None
        );
    }

    #[test]
    fn a_band_entry_is_located_where_the_predicted_motion_reaches_the_band() {
        let eps = 1e-8;
        // The tangential component slides at 2e-3 and is held in the band at the end; the
        // predictor continues it to -2e-3, so it reached the band edge at (2e-3 - eps) / 4e-3.
        let (start, end, predicted) = ([v(2e-3, 0.1)], [v(1e-11, 0.1)], [v(-2e-3, 0.1)]);
        let theta = located_switch(&start, &end, Some(&predicted), &[true], eps).unwrap();
        assert!((theta - (2e-3 - eps) / 4e-3).abs() < 1e-12);
        // The predictor not reaching the band: bisection.
        let theta = located_switch(&start, &end, Some(&[v(1e-3, 0.1)]), &[true], eps).unwrap();
        assert_eq!(theta, 0.5);
        // Without the predictor (the actuated model) an entry is not located.
        assert_eq!(located_switch(&start, &end, None, &[true], eps), None);
        // Nor from the edge of the band, nor when leaving it (break-away).
        let edge = [v(5.0 * eps, 0.1)];
        assert_eq!(
            located_switch(&edge, &end, Some(&predicted), &[true], eps),
            None
        );
        assert_eq!(
            located_switch(&end, &start, Some(&predicted), &[true], eps),
            None
        );
    }

    #[test]
    fn the_first_of_several_switches_counts() {
        let eps = 1e-8;
        let start = [v(2e-3, 0.1), v(0.1, 1e-3)];
        let end = [v(1e-11, 0.1), v(0.1, -3e-3)];
        let predicted = [v(-2e-3, 0.1), v(0.1, -3e-3)];
        let theta = located_switch(&start, &end, Some(&predicted), &[true, true], eps).unwrap();
        assert!((theta - 0.25).abs() < 1e-12);
        // `first_switch` (the actuated model's): only before `SWITCH_LATE`.
        let late = [v(0.1, 1e-3)];
        let after = [v(0.1, -1e-5)];
        assert_eq!(first_switch(&late, &after, None, &[true], eps), None);
    }
}
