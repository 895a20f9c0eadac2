//! # nereis
//!
//! Simulation and control of undulatory robots: planar chains of rigid links that crawl and swim
//! by travelling body waves, tail-to-head like the polychaete worm *Nereis* or head-to-tail like
//! an eel or a snake.
//!
//! This facade re-exports the workspace's small crates under short names, so one dependency
//! gives the whole system. Each module is the corresponding crate, unchanged; see its own
//! documentation for the mathematics it implements.
//!
//! The physics follows M. Sfakiotakis and D. P. Tsakiris, "Polychaete-like undulatory robotic
//! locomotion in unstructured substrates" (reduced Lagrangian dynamics on SE(2), resistive
//! environment forces, travelling-wave gaits).
//!
//! | module | crate | what it is |
//! |---|---|---|
//! | [`se2`] | `lie-se2` | SE(2) poses, twists, wrenches |
//! | [`friction`] | `resistive-friction` | environment force laws (3)-(5) and the fine-sand presets |
//! | [`gaits`] | `gaits` | the gaits (6)-(8) and general travelling waves |
//! | [`dynamics`] | `chain-dynamics` | the reduced dynamics (2): simulation, inverse dynamics |
//! | [`metrics`] | `nereis-metrics` | stride, power, efficiency, head-link force; sweeps |
//! | [`control`] | `nereis-control` | closed loop: sensing, controllers (heading, waypoints), run loop |
//! | [`pololu`] | `protocol-pololu` | the servo controllers' serial protocols |
//! | [`servo`] | `nereis-servo` | hobby servo models and presets, the actuated model's joint input |
//! | [`nalgebra`] | `nalgebra` | the small fixed-size vectors and matrices of every API (`Vector2`, ...) |
//! | `optimize` | `nereis-optimize` | gait search (particle swarm, Nelder-Mead) and substrate identification (Levenberg-Marquardt); feature `optimize`, on by default |
//!
//! This is a library only: its dependencies are the eight crates and what they need (the
//! optimiser brings argmin, with its `rand`, and rmpfit; `default-features = false` leaves
//! it out). The applications built on it live in their own packages: the `nereis` command and
//! its console (`crates/nereis-cli`), and the paper's studies and SVG figures
//! (`crates/nereis-paper`, driven by `examples/`).
//!
//! # Example: the fastest forward gait within a box
//!
//! `nereis::optimize` searches named parameters of a scenario for the best objective
//! along a direction relative to the body wave (by default with it, polychaete-like):
//!
//! ```
//! use nereis::metrics::{Law, ModelKind, Scenario};
//! use nereis::optimize::{Direction, Objective, Parameter, SearchOptions, optimize};
//!
//! // 5 links, viscous drag with c_T = 2 c_N: every gait travels with its wave.
//! let mut base = Scenario { substrate: Law::Viscous { c_t: 0.44, c_n: 0.22 }.into(), ..Scenario::default() };
//! base.robot.links = 5;
//! base.simulation.model = ModelKind::QuasiStatic;
//! let result = optimize(
//!     &[Parameter::new("amplitude_deg", 10.0, 50.0)],
//!     |x: &[f64]| -> Result<Scenario, String> {
//!         let mut s = base.clone();
//!         s.gait.amplitude_deg = x[0];
//!         Ok(s)
//!     },
//!     Objective::Speed,
//!     &[],
//!     &SearchOptions { max_evaluations: 20, ..SearchOptions::default() },
//! )?;
//! assert_eq!(result.direction, Direction::WithWave);
//! assert!(result.metrics.velocity_m_per_s > 0.0);
//! assert_eq!(result.objective, result.metrics.velocity_m_per_s);
//! # Ok::<(), nereis::optimize::OptimizeError>(())
//! ```
//!
//! **Start pose.** `dynamics::Simulation::new` takes the central link's pose (`Pose::identity()`
//! leaves a bent start shape's body axis off `+x`: 53 deg for the 11-link forward gait at A 30 deg).
//! Every front end starts with the body axis along the heading instead: take the pose from
//! [`dynamics::Chain::body_axis_start`] (the closed loops' start; see `chain-dynamics`' "Start
//! pose"); scenarios' open-loop runs and Python's `Simulation` also turn it so that the first
//! cycle's mean body axis is along the heading (`[start] heading = "mean-axis"`, the default).
//!
//! # Example: the stride of the 11-link robot, polychaete-like against eel-like
//!
//! With viscous drag (3), a larger tangential coefficient makes the body move the way its wave
//! travels (stride > 0), a larger normal one the other way (model page §6 item 1):
//!
//! ```
//! use nereis::metrics::{Law, Scenario};
//!
//! let stride = |c_t: f64, c_n: f64| {
//!     let scenario = Scenario { substrate: Law::Viscous { c_t, c_n }.into(), ..Scenario::default() };
//!     scenario.run().unwrap().steady_metrics().unwrap().stride_m
//! };
//! let (polychaete, eel) = (stride(0.44, 0.22), stride(0.22, 0.44));
//! assert!(polychaete > 0.0 && eel < 0.0);
//! // Within 0.5 mm of the 46.3 mm and -58.4 mm per cycle measured at 8x the steps.
//! approx::assert_abs_diff_eq!(polychaete, 0.0463, epsilon = 5e-4);
//! approx::assert_abs_diff_eq!(eel, -0.0584, epsilon = 5e-4);
//! ```

#![deny(missing_docs)]

/// The model page: the conventions, equations and definitions every crate of the workspace
/// follows (frames, signs, indices, units; the paper's equations (1)-(8); the metrics). The
/// crates' documentation cites it as "the model page, §N". Also in the repository as
/// `docs/model.md`.
#[doc = include_str!("../docs/model.md")]
pub mod model {}

pub use chain_dynamics as dynamics;
pub use gaits;
pub use lie_se2 as se2;
pub use nalgebra;
pub use nereis_control as control;
pub use nereis_metrics as metrics;
#[cfg(feature = "optimize")]
pub use nereis_optimize as optimize;
pub use nereis_servo as servo;
pub use protocol_pololu as pololu;
pub use resistive_friction as friction;
