//! # nereis-optimize
//!
//! Two questions asked of the model of M. Sfakiotakis and D. P. Tsakiris ("Polychaete-like
//! undulatory robotic locomotion in unstructured substrates") after the paper's sweeps:
//!
//! * **Which gait is best** on this substrate, within these limits? [`optimize`] searches a
//!   box of named [`Parameter`]s; a closure builds each candidate's
//!   [`nereis::metrics::Scenario`](nereis_metrics::Scenario), which is run to the steady state; the [`Objective`]
//!   (speed, efficiency, cost of transport `P / (M g |v|)`, the model page §8), measured
//!   along the [`Direction`] the robot should travel relative to its wave (with it,
//!   polychaete-like, by default: [`SearchOptions::direction`]), and the [`Constraint`]s read
//!   its [`MetricSet`] (the metrics `nereis simulate --json` reports).
//!   Particle swarm (candidates simulated in parallel) then Nelder-Mead, both from `argmin`;
//!   seeded, logged to CSV, resumable.
//! * **Which substrate** made the robot move as it did? [`fit_substrate`] fits named
//!   parameters by least squares (Levenberg-Marquardt) so that simulations match tracked
//!   marker positions ([`MarkerTracks`]) sample by sample, each run's camera frame fitted as
//!   a rigid motion (or, as an option, per-cycle metrics), with confidence intervals from the
//!   Jacobian and a residual table.
//!
//! Measurements and simulations are measured by one function, [`cycle_kinematics`]: a
//! simulation is turned into marker tracks ([`simulate_tracks`]) at the same links, and both go
//! through it. With a marker on every link it agrees with `nereis-metrics`' centre-of-mass
//! metrics (tested).
//!
//! The search space and the scenario are decoupled: the closure maps a point to a scenario
//! however the caller likes (struct fields, a dotted key set in the scenario's serde value, ...).
//!
//! ```no_run
//! use nereis::metrics::{GaitSpec, Law, Scenario};
//! use nereis_optimize::{Objective, Parameter, SearchOptions, optimize};
//!
//! let base = Scenario::new(
//!     Law::Preset { name: "fine-sand-single-blade-transverse".into() },
//!     GaitSpec::default(),
//! );
//! let params = [Parameter::new("A_deg", 10.0, 50.0), Parameter::new("f_hz", 0.5, 1.5)];
//! let result = optimize(
//!     &params,
//!     |x: &[f64]| -> Result<Scenario, String> {
//!         let mut s = base.clone();
//!         s.gait.amplitude_deg = x[0];
//!         s.gait.frequency_hz = x[1];
//!         Ok(s)
//!     },
//!     Objective::Speed,
//!     &[],
//!     &SearchOptions { seed: 1, ..SearchOptions::default() },
//! )?;
//! println!("best A = {} deg, f = {} Hz: {} m/s", result.best[0], result.best[1], result.objective);
//! # Ok::<(), nereis_optimize::OptimizeError>(())
//! ```
//!
//! The crate is also the facade's `nereis::optimize` module (feature `optimize`, on by
//! default): with the `nereis` dependency alone, `use nereis::optimize::{optimize, ...}`.
//!
//! ## The model page
//! "Model page §N" refers to the workspace's page of conventions, equations and definitions:
//! [`nereis::model`](https://docs.rs/nereis/latest/nereis/model/index.html) on docs.rs,
//! `docs/model.md` in the repository.

#![deny(missing_docs)]

mod error;
mod identify;
mod kinematics;
mod objective;
mod search;

pub use error::OptimizeError;
pub use identify::{
    CameraFrame, Coordinate, FitMetric, FitOptions, FitParameter, FitResiduals, FitResult,
    MeasuredRun, Residual, ResidualSource, add_marker_noise, fit_substrate, normal_quantile,
    rigid_alignment, student_t_quantile,
};
pub use kinematics::{
    KinematicMetrics, MarkerTracks, cycle_kinematics, measure_cycles, sample_tracks,
    simulate_tracks,
};
pub use objective::{Bound, Constraint, Direction, MetricSet, Objective, cost_of_transport};
pub use search::{
    Evaluation, Parameter, SearchOptions, SearchResult, Stage, history_header, optimize,
    read_history,
};
