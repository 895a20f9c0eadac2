//! # chain-dynamics
//!
//! Reduced Lagrangian dynamics of a planar serial chain of `N` rigid links on SE(2), moved by a
//! prescribed shape trajectory (a gait) against resistive environment forces: how the body moves
//! on the plane, and the joint torques the shape motion needs. This is the model of
//! M. Sfakiotakis and D. P. Tsakiris, "Polychaete-like undulatory robotic locomotion in
//! unstructured substrates", eq. (2), with the conventions of the workspace's model page (`docs/model.md`, `nereis::model`).
//!
//! ## Conventions
//! * Links `0..N` tail first (the paper's `1..N`); joint `k` joins the front of link `k` to the
//!   back of link `k + 1`, `phi_k = th_{k+1} - th_k`. Tangents `t_i` point towards link `N - 1`
//!   (the head for polychaete-like motion), normals `n_i = J t_i` (+90 deg).
//! * The group variable `g = (x, y, th)` is the pose of the central link `(N - 1) / 2` (0-based;
//!   see [`Chain`] for even `N`), `xi = g^-1 g' = (v_x, v_y, omega)` its body velocity, in its own
//!   frame. SI units throughout: m, kg, s, rad, N, N m.
//! * The shape `r = (phi_0 .. phi_{N-2})` is prescribed with `r, r', r''` (kinematic shape
//!   control); joint torques are outputs.
//!
//! ## Equations
//! With `G_i = [I_2 | J p_i]` mapping the body velocity to link `i`'s centre velocity
//! (`p_i` its centre in the body frame), the locked inertia tensor is
//! `I(r) = sum_i m_i G_i^T G_i + J_i e_3 e_3^T` and the body momentum `p = I(r) (xi + A(r) r')`
//! with the local mechanical connection `A(r)`. The reduced equations (2) read
//!
//! ```text
//! g'  = g (-A(r) r' + I(r)^-1 p)
//! p'  = ad*_xi p + f,        ad*_xi = ad_xi^T,   f = sum_i (F_i, p_i x F_i)
//! ```
//!
//! where `F_i` is the environment force on link `i` (from its centre velocity split into
//! tangential and normal parts, `resistive-friction`). The third equation of (2) is replaced by
//! its equivalent, the inverse dynamics of the prescribed shape: [`inverse_dynamics`] gives the
//! torques by a moment balance sweep from the tail.
//!
//! Two independent formulations of the forward dynamics are provided and cross-checked in the
//! tests: [`forward_dynamics_reduced`] (the momentum equation above) and [`forward_dynamics`]
//! (Newton-Euler on the whole body's group block).
//!
//! ## Simulation
//! [`Simulation`] integrates the full dynamics with an implicit momentum step (BDF2 in the world
//! frame, Newton on the three group velocities, pose reconstruction on the group) that handles
//! Coulomb-type laws soundly; see its docs for the scheme and [`Accuracy`] for the one set of
//! knobs: fixed steps chosen from the laws (the default), or error control to a relative
//! tolerance ([`Accuracy::error_controlled`], 5e-7: every metric within 0.3 % or its absolute
//! floor of a 100x tighter run on the validation grid of `examples/accuracy_grid.rs`, 33 cases,
//! and its sampled test in `nereis-metrics`). [`Simulation::run_stats`] reports the work (accepted and rejected
//! steps, Newton iterations, force evaluations) and flags a user-set fixed step coarser than the
//! laws' choice. [`QuasiStatic`] is the inertia-free fast path (model page §7): the viscous
//! resistive connection, and the Coulomb box law by convex dissipation minimisation.
//!
//! ## Start pose
//! [`Simulation::new`] and [`QuasiStatic::new`] take the pose of the **central link**
//! (`Pose::identity()`: the central link's centre at the origin, along `+x`; the body axis of a
//! bent start shape is then off `+x`, by 53 deg for the 11-link robot's forward gait at A 30 deg,
//! and so is the heading `nereis_control::Sensor` reads). The front ends start elsewhere by
//! default, and [`Chain::body_axis_start`] gives their pose: the body axis of the shape at
//! `t = 0` along a heading (what every closed loop starts from: `nereis simulate` with
//! `[control]`, the console, `nereis_metrics::Scenario::start_pose`). Open-loop scenario runs
//! (`nereis simulate`, `nereis_metrics::Scenario::build`, Python's `Scenario.simulate()` and
//! `Simulation`) then turn it so that the first cycle's mean body axis is along the heading
//! (`[start] heading = "mean-axis"`, the default).
//!
//! ## Exact stick-slip (opt-in, fixed steps)
//! [`Simulation::with_stick_slip`]`(`[`StickSlip::Exact`]`)` replaces the regularisation band of
//! the Coulomb-type laws by an exact solve of each implicit step (model page §9): the step is the
//! minimiser of a strictly convex, piecewise-quadratic function of the three body velocities,
//! found by an active-set method over the stuck link components (at most three) with an exact
//! line search over the kinks, so a stuck component's velocity is zero and its force inside its
//! bound, and a sliding one's force is at its level opposite its velocity (tests:
//! `tests/exact_stick.rs`, the solver's KKT conditions in its unit tests). With stiction a
//! component stuck at the step's start is weighted by `sigma m g`, a sliding one by its level at
//! the previous step's velocity. It takes fixed steps and the separable shipped laws; the default
//! stays the regularised law.
//!
//! Measured (`cargo run --release -p chain-dynamics --example exact_stick_convergence`; 11-link
//! robot, A 30 deg, f 1 Hz, cycle 4 from rest; error as model page §8 against error control at
//! 5e-9, itself within 1.2e-6 of 5e-10): at equal steps per cycle the exact step and the
//! regularised one (band 1e-5 m/s) have the same error to within its scatter, so at fixed steps
//! the band is not what limits accuracy; the step is, as stick and slip switch inside steps (the
//! errors fall roughly as `1/n` with a scatter of 2-5x). Coulomb 0.44/0.22: stride, power and
//! head-link force within 2.0e-3, 1.6e-3, 1.1e-2 at 256 steps, 8.5e-4, 9.8e-5, 3.7e-4 at 1024,
//! 7.0e-5, 1.5e-5, 8.4e-5 at 12 800; fine sand: 3.4e-3, 2.0e-4, 2.7e-2 at 256, 6.4e-4, 8.9e-4,
//! 5.5e-3 at 1024, 5.2e-4, 1.3e-5, 1.1e-5 at 12 800. Error control at 5e-7 does better with
//! fewer steps (Coulomb 1692 steps tried: 2.2e-5, 1.4e-5, 5.6e-6; fine sand 3105: 3.2e-5,
//! 9.4e-6, 1.2e-5), because it locates the switches. The exact step's work per step (256 to
//! 12 800 steps per cycle): 3.8 to 2.0 outer iterations (the new heading's rotation of the momentum, each
//! solved exactly), 6.3 to 2.6 active-set iterations in all, and 21 to 9 passes over the links'
//! frozen laws (no kinematics), against the regularised step's 3.4 to 2.0 Newton iterations and
//! 3.9 to 2.0 force evaluations. In instructions (callgrind, the example's `probe` mode, the
//! marginal cost of a step between 256 and 1024 steps per cycle, with the example's per-step
//! sampling of torques and forces): about 24 000 per exact step on either law, against 12 600
//! (fine sand) and 10 800 (Coulomb) per regularised step; two thirds of the exact step's are
//! the active-set solver's, which re-assembles the piece over every link at each iteration.
//!
//! Events per cycle, the floor of an event-driven method (model page §9: a high-order smooth
//! method between events, each event located to the tolerance). Counted on the exact fixed
//! steps at 12 800, 51 200 and 204 800 steps per cycle, on cycle 4 (`cargo run --release -p
//! chain-dynamics --example exact_stick_events`). An event is a stick onset, a break-away, or a
//! slip reversal (a sliding component's velocity changes sign, so its force jumps). A stick of
//! one step (0 to 36 a cycle) is the fixed step landing near zero, not a real stick: it is
//! counted as a reversal when the velocity reversed across it (all but 4 of them). Per cycle, at the finest
//! step: paper's robot on Coulomb 0.44/0.22, 16 tangential sticks (none shorter than 2.6e-3 T),
//! 48 to 52 reversals, 64 to 68 event instants, 30 to 32 intervals of constant stuck set (8 distinct
//! sets, the longest 0.196 T), at most 2 stuck at once, some stuck during 39 % of the cycle; on
//! fine sand 34 sticks (6 shorter than 1e-3 T, the shortest 1.0e-4 T), 40 reversals, 81, 86 and
//! 90 event instants, 52 to 64 intervals (at most 2 stuck, 69 % of the cycle). The count still
//! rises slowly at the finest step on sand, so it is a lower bound. Off the paper's case:
//! A 15 deg, f 0.5 Hz, Coulomb 100, 102 and 122 events (68 to 76 sticks, at most 3 stuck, always some
//! stuck), fine sand 126 to 142; a 21-link robot of the same length and mass, Coulomb 76 (8
//! sticks, 62 reversals), fine sand 220, 232 and 240, not converged (142 normal-component sticks,
//! 48 of them shorter than 1e-3 T, the shortest 1.5e-5 T).
//!
//! The arithmetic. Take about 10 instructions a nanosecond. That comes from pairing the
//! instruction baseline (`benches/baseline/instructions.json`: fixed-step cycles of 5.11 M
//! instructions on Coulomb, 72.2 M on fine sand, 0.437 M viscous) with issue 27's criterion times
//! for the same cycles (500 us, 7.0 ms, 45 us). The three ratios agree within 6 %. So the targets
//! are about 5 M instructions (fine sand, 0.5 ms) and 2 M (Coulomb, 200 us). At 24 000 per
//! exact solve that is about 210 and 85 solves a cycle. An event-driven method ends a step at
//! every event. So per cycle it spends `E x c_locate` solves to find the `E` events (3 to 5 each
//! by bisection or secant on re-solved steps, none by root-finding on dense output), plus
//! `(E + S) x c_step` for its steps: at least one in each interval, and `S` more for the smooth
//! motion. An order-3 to 5 method needs perhaps `S` = 15 to 75 a cycle, scaling BDF2's 648 viscous
//! steps at 5e-7 as `tol^(-1/p)` (an estimate, not a measurement). `c_step` is 2 to 3 solves for a
//! Radau IIA or ESDIRK step built from today's exact solve.
//!
//! (a) Today's solve, bracketing location (`c_locate` = 4, `c_step` = 1, the most favourable
//! step): Coulomb, paper's case, `E` = 66: 66 x 5 = 330 solves, 7.9 M instructions, about
//! 0.8 ms, 4x the 200 us target. Fine sand, `E` = 90: 450 solves, 10.8 M, about 1.1 ms, 2x the
//! 0.5 ms target. With `c_step` = 2.5 and `S` = 30 it is 1.2 ms and 1.6 ms.
//!
//! (b) Location on the dense output (`c_locate` = 0), `S` = 30, with today's solve in every stage
//! (`c_step` = 2.5): Coulomb 96 x 2.5 = 240 solves, 0.58 ms; fine sand 300 solves, 0.72 ms.
//! Still over both targets.
//!
//! (c) As (b), but each stage a mode-fixed step. The stuck set is known between events, so the
//! active-set search, two thirds of today's solve, falls away, leaving an equality-constrained
//! Newton stage of at most 3 x 3 rows: an estimated 8 000 instructions, 24 000 a 3-stage step.
//! Coulomb 96 steps: 2.3 M, 0.23 ms, just over 200 us. Fine sand 120 steps: 2.9 M, 0.29 ms,
//! inside 0.5 ms.
//!
//! So an event-driven method reaches the fine-sand target only with (c): events located on the
//! dense output without extra solves, and a stage several times cheaper than today's exact step.
//! It misses the Coulomb target even then, unless the 48 to 52 slip reversals (3/4 of the Coulomb
//! events) are crossed without ending a step: a reversal changes no constraint, only the force's
//! sign. Off the paper's case the counts are 1.2x to 2.7x higher. The 21-link robot on sand has at
//! least 240 events: 5.8 M instructions (0.58 ms) at 24 000 each, step included. So a fixed time
//! target is further away there.
//!
//! ## Radau IIA (opt-in; smooth laws)
//! [`Simulation::with_integrator`]`(`[`Integrator::Radau5`]`)` integrates under error control
//! with the three-stage Radau IIA method (order 5, stiffly accurate, L-stable; Hairer and
//! Wanner, *Solving ODEs II*, §IV.8) on the model's six-state form (centre of mass, heading,
//! world linear momentum, angular momentum about the centre of mass), with its embedded order-3
//! error estimate, simplified Newton on the 18 stage unknowns with the analytic Jacobian, and
//! the step's collocation polynomial as dense output ([`Simulation::within_last_step`]), which
//! `nereis-metrics`' `CycleMeter` uses to integrate the cycle means by Simpson's rule on every
//! step's midpoint. Written here, not taken from an ODE crate, for control (the simulation
//! drives it a step at a time, caps steps at period boundaries and reads the dense output) and
//! allocation (fixed-size stack matrices; `tests/no_alloc.rs`). Tests: `tests/radau.rs` (against
//! BDF2 at a 2000x tighter tolerance, momentum conserved to rounding with no forces, the dense
//! output against a run that stops there), the method's order and error weights against the
//! book's closed forms (unit tests), and `nereis-metrics`' `accuracy_grid` test (three viscous
//! grid cases at the default tolerance).
//!
//! Measured on viscous laws (`cargo run --release -p chain-dynamics --example integrator_work
//! -- 1e-3 1e-4 1e-5 1e-6 5e-7 1e-7 1e-8`; 11-link robot, A 30 deg, f 1 Hz, four cycles from
//! rest, c 0.5/1 and 0.44/0.22 kg/s; error of the centre of mass after four cycles against BDF2
//! at 1e-10, itself within about 1e-8 L): at 5e-7, 69-71 steps a cycle (145-150 Newton
//! iterations, 574-592 force evaluations) against BDF2's 647-674 steps (1303-1356), and an error
//! of 6e-9 to 2e-8 L against 1.6e-6 to 4.9e-6 L; at 1e-4, 19 steps a cycle and 4e-7 to 8e-7 L,
//! more accurate than BDF2 at 5e-7 with 1/35 of its steps. Steps grow as `tol^(-1/4)`, as the
//! order-3 estimate says (1e-3: 11-12, 1e-8: 180-191). Through `CycleMeter` at 5e-7 on the
//! grid's four viscous cases (c_n 0.01 to 10): 47-72 steps a cycle, every metric within 0.04 of
//! its allowance against BDF2 at 5e-9 (`cargo run --release --example accuracy_grid -- --only
//! viscous --integrator radau5`).
//!
//! Not for set-valued laws yet: with the Coulomb-type laws' regularisation band of `1e-2 tol L /
//! T` and no location of the switches, a step that crosses a band edge fails Newton or the
//! error test until it is tiny (Coulomb 0.44/0.22 at 5e-7: 406 372 accepted and 611 240
//! rejected steps a cycle; fine sand 3.3 million). Locating the switches on the dense output
//! is the next step (model page §9).
//!
//! ## The actuated model
//! [`ActuatedSimulation`] makes the joint angles state (`N + 2` degrees of freedom) under joint
//! torques from a [`JointActuation`] (a servo model, an ideal [`TorqueFeed`], a user's model), in
//! the same friction laws: Kane's equations with the joint-space mass matrix, BDF2 steps with
//! Newton on the implicit step, fixed by default or error controlled with
//! [`Accuracy::tolerance`] (the same controller and tolerance semantics as [`Simulation`]; see
//! the [`ActuatedSimulation`] docs). It implements
//! [`Locomotor`], so the cycle metrics run on it. Tests check that forward dynamics of the
//! inverse-dynamics torques is the prescribed motion (to 1e-9 at sampled states, viscous, Coulomb
//! and fine sand), the work-energy identity over a torque-driven run, and conservation of
//! momentum and energy of a free chain (1e-6).
//!
//! ## Friction laws
//! The environment holds any [`resistive_friction::FrictionLaw`] per link
//! ([`Environment::from_laws`], [`Environment::uniform_law`]); the dynamics uses only the trait
//! (force, Jacobian, the lagged form of a velocity-weakening part, `stiction()`,
//! `quasi_static_form()`), so a user's law runs as a shipped one does.
//!
//! ## Example: the 11-link robot on fine sand for two cycles
//! ```
//! use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, Simulation};
//! use gaits::{PaperGait, one_wavelength_phase_lag};
//! use lie_se2::Pose;
//! use resistive_friction::Preset;
//!
//! let chain = Chain::prototype_11_link();
//! let env = Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law()).unwrap();
//! let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
//! let mut sim = Simulation::new(chain, env, gait, Accuracy::default(), Pose::identity(),
//!                               InitialVelocity::Rest).unwrap();
//! sim.advance_to(1.0).unwrap();
//! let start = sim.centre_of_mass();
//! sim.advance_to(2.0).unwrap();
//! let stride = sim.centre_of_mass() - start;
//! // Polychaete-like: the body moves towards link N (the +x direction of the straight body),
//! // the way the wave travels, by some millimetres per cycle.
//! assert!(stride.x > 0.005 && stride.x < 0.1, "stride {stride:?}");
//! approx::assert_relative_eq!(sim.time(), 2.0, epsilon = 1e-12);
//! ```
//!
//! ## Out of scope
//! Contact between links, out-of-plane motion, forces that depend on acceleration (added mass);
//! actuator physics beyond a torque input (servo models live in `nereis-servo`).
//!
//! ## The model page
//! "Model page §N" refers to the workspace's page of conventions, equations and definitions:
//! [`nereis::model`](https://docs.rs/nereis/latest/nereis/model/index.html) on docs.rs,
//! `docs/model.md` in the repository.

#![deny(missing_docs)]

mod actuated;
mod chain;
mod dynamics;
mod environment;
mod error;
mod exact;
mod kinematics;
mod locomotor;
mod momentum_ode;
mod quasi_static;
mod radau;
mod sim;

pub use actuated::{
    ActuatedSimulation, ActuatedStart, ActuationContext, JointActuation, TorqueFeed,
};
pub use chain::{Chain, Link};
pub use dynamics::{
    body_momentum, environment_power, external_wrench, forward_dynamics, forward_dynamics_reduced,
    inverse_dynamics, kinetic_energy, link_acceleration, link_velocity,
};
pub use environment::Environment;
pub use error::ChainError;
pub use kinematics::ChainData;
pub use locomotor::Locomotor;
pub use quasi_static::QuasiStatic;
pub use sim::{Accuracy, InitialVelocity, Integrator, RunStats, Sample, Simulation, StickSlip};
