//! # nereis-metrics
//!
//! The numbers the paper reports (M. Sfakiotakis and D. P. Tsakiris, "Polychaete-like
//! undulatory robotic locomotion in unstructured substrates", Section III-B; the workspace's
//! the model page §5), measured at the steady state of a [`chain_dynamics::Locomotor`] (the full
//! dynamic model or the quasi-static one), and parallel, resumable, shardable parameter sweeps
//! over them (the studies behind the paper's figures, the model page §6).
//!
//! ## Definitions (per cycle `[t0, t0 + T]`, `T = 1 / f`; SI units, world frame)
//! Links are 0-based, tail first; link `N - 1` is the end the tangents point to.
//!
//! * `d = CoM(t0 + T) - CoM(t0)` (m): the displacement of the centre of mass.
//! * `e`: the unit vector of the cycle mean of (centre of link `N - 1` minus centre of link 0),
//!   the mean body axis, pointing towards link `N`.
//! * `w = +e` if the gait's wave travels towards link `N` (`phi_lag > 0` in (6)), `-e` if
//!   towards link 1; for the two-wave gaits (7)-(8) and standing waves, `w = +e`.
//! * **Stride length** `S_L = d . w` (m): `> 0` polychaete-like (the body goes the way the wave
//!   travels), `< 0` eel-like. Also in body lengths.
//! * **Mean velocity** `f S_L` (m/s, and m/h as the paper quotes it).
//! * **Average power** `P = (1/T) int sum_i |tau_i phi_i'| dt` (W), trapezoidal over every step.
//! * **Efficiency** `eta = k S_L / P`, `k = m N g / T`, `g = 9.81 m/s^2`
//!   ([`resistive_friction::STANDARD_GRAVITY`]); signed like `S_L`, 0 when `P = 0`.
//! * **Head-link force** `F_h` (N): with `u = d / |d|` the direction of motion and the foremost
//!   link `N - 1` if `d . e > 0`, else 0, the cycle average (trapezoidal) of the environment
//!   force on the foremost link, dotted with `u`; `> 0` pushes the way the body goes. When the
//!   body does not move (`|d|` below [`STILL_FRACTION`] body lengths) `u = w`.
//! * **Heading change** `heading(t0 + T) - heading(t0)` of the central link (rad, unwrapped;
//!   `> 0` counter-clockwise).
//! * **Lateral displacement** `d . (J e)` (m), `J` the +90 deg rotation: `> 0` to the left of
//!   the body axis.
//! * **Joint requirements** ([`JointRequirements`], in [`SteadyState::joints`], for the last
//!   cycle): per joint the peak and RMS torque, peak speed, peak and mean mechanical power, from
//!   the model's joint torques at every step; their net power is the environment's dissipation
//!   plus the change of kinetic energy (tested to 1e-6).
//!
//! **Actuators.** A scenario's `[actuators]` ([`ActuatorsSpec`]) is `model = "ideal"` (the
//! default: the gait is followed exactly) or `model = "servo"`: a hobby servo model of
//! `nereis-servo` (a preset or parameters, per-joint overrides) on every joint, commanded by the
//! gait, on `chain-dynamics`' actuated model; [`servo_tracking`] reports how the servos followed
//! (realised amplitude, phase lag, torque-limited fraction).
//!
//! **Steady state** ([`run_to_steady`], [`SteadyOptions`]): whole cycles are simulated from the
//! model's current time until successive cycles agree in `S_L`, `P`, `F_h`, heading change and
//! lateral displacement within `atol + cycle_rtol |value|` (defaults `cycle_rtol = 1e-3`, `atol` 1e-6 body
//! lengths, 1e-9 W, 1e-9 N, 1e-6 rad) for 2 successive comparisons, after at least 3 cycles and
//! at most 40. Each change counts times the transient's [`transient_tail`] from the model's
//! momentum relaxation time (1 for every paper case), so a body coasting on its start-up
//! momentum over a substrate that barely resists it is not steady
//! ([`SteadyState::slow_relaxation`]). A run that hits the cap says so ([`SteadyState::steady`] is `false` and
//! [`SteadyState::steady_metrics`] returns [`MetricsError::NotSteady`]); every cycle's metrics
//! are kept ([`SteadyState::series`]) so the transient can be inspected.
//!
//! Accuracy: the metrics inherit the time discretisation of the model (`chain-dynamics`'
//! `Accuracy`, about 0.5 % on strides at the default steps per cycle). For gaits that turn, `S_L`
//! and the lateral displacement also depend slightly on where the cycle window starts (the
//! body's yaw oscillates within the cycle); heading change and `P` do not.
//!
//! ## Scenarios
//! A [`Scenario`] is one schema, read from TOML files (`nereis simulate`, and here
//! [`Scenario::from_path`] / [`Scenario::from_toml_str`] with the command's checks and
//! messages, errors [`ScenarioFileError`] with the line and column), the console's JSON and
//! sweep points alike (serde, unknown keys rejected; [`json_schema`] for editors):
//!
//! * `[robot]`: `links`, `length_m`, `width_m`, `mass_kg` (identical links), or
//!   `[[robot.link]]` entries with `length_m`, `width_m`, `mass_kg`, optional `inertia_kg_m2`
//!   and an optional per-link `substrate` ([`Robot`], [`LinkSpec`]);
//! * `[substrate]`: `preset = "NAME"`, or `tangential` and `normal` laws
//!   (`{ law = "viscous", c }`, `{ law = "coulomb", mu }`, `{ law = "general", mu, sigma, c,
//!   v_b }`), and `allow_frictionless` ([`Substrate`]);
//! * `[gait]`: `kind` = `forward` | `turning` | `rotation` | `parking` | `serpenoid` |
//!   `table` and its parameters, optional `ramp_s` ([`GaitSpec`]);
//! * `[start]`: `pose = [x, y, theta]`, `heading` = `"mean-axis"` (default: the body axis
//!   `sum_i L_i t_i` at `t = 0` along `theta`, so the paper robot crawls along +x) or
//!   `"central-link"`, `velocity` = `"rest"` | `"zero-momentum"` ([`Start`]);
//! * `[simulation]`: `model`, every `chain-dynamics` accuracy setting, the steady-state
//!   options and `gravity_m_per_s2` ([`SimulationSpec`]).
//!
//! [`Scenario::validate`] checks physical ranges (the bounds are the constants
//! [`MAX_LINKS`], [`MIN_LINK_SIZE_M`], [`MIN_LINK_MASS_KG`], [`MAX_ANGLE_DEG`],
//! [`MAX_PHASE_LAG_RAD`], ...) with errors that name the dotted key.
//!
//! ## Example
//! ```
//! use approx::assert_relative_eq;
//! use nereis_metrics::{GaitSpec, Scenario, Substrate};
//!
//! // The 11-link robot, viscous c_T = 2 c_N, forward gait A = 30 deg, f = 1 Hz, 2 pi / 11.
//! let scenario = Scenario::new(Substrate::viscous(0.44, 0.22), GaitSpec::default());
//! let outcome = scenario.run()?;
//! let steady = outcome.steady_metrics()?;
//! assert!(steady.stride_m > 0.0); // polychaete-like: along the wave
//! assert_relative_eq!(steady.stride_m, 0.0463, max_relative = 3e-3);
//! assert_relative_eq!(steady.velocity_m_per_h(), 3600.0 * steady.stride_m, max_relative = 1e-12);
//! # Ok::<(), nereis_metrics::MetricsError>(())
//! ```
//!
//! ## Sweeps
//! A [`Sweep`] is a base [`Scenario`] and a [`Grid`] of [`Axis`]es. An axis addresses any
//! field of the scenario by its dotted path, array entries included (`gait.amplitude_deg`,
//! `substrate.normal.mu`, `robot.link[0].mass_kg`, `gait.amplitudes_deg[2]`): the value is set
//! on the serde value of the schema and the scenario re-validated. [`Axis::closure`] sets
//! anything else from Rust (the paper's friction-ratio study keeps the smaller coefficient:
//! [`Substrate::set_ratio`]). Points are numbered row-major (the last axis fastest) and
//! generated lazily; [`Sweep::run`] computes them on rayon's pool (or a local pool of
//! [`RunOptions::threads`]) and returns the rows in grid order whatever the thread count.
//! Progress goes to [`RunOptions::progress`] (the library prints nothing). A point whose
//! scenario or simulation fails gives a [`Row`] with `error` set instead of aborting the sweep;
//! a point that hit the cycle cap has `steady = false`.
//!
//! ```
//! use nereis_metrics::{Axis, GaitSpec, Grid, RunOptions, Scenario, Substrate, Sweep};
//! let mut base = Scenario::new(Substrate::viscous(0.22, 0.22), GaitSpec::default());
//! base.robot.links = 5;
//! let sweep = Sweep::new(base, Grid::new(vec![
//!     Axis::closure("law.ratio", [0.5, 2.0], |s, r| s.substrate.set_ratio(r)),
//!     Axis::new("gait.amplitude_deg", [20.0, 40.0]),
//! ]))?;
//! let rows = sweep.run(&RunOptions::default())?;
//! assert!(rows[0].metrics.unwrap().stride_m < 0.0 && rows[3].metrics.unwrap().stride_m > 0.0);
//! let mut csv = Vec::new();
//! nereis_metrics::write_csv(&sweep.grid, &rows, &mut csv)?;
//! assert!(String::from_utf8(csv).unwrap().starts_with("index,law.ratio,gait.amplitude_deg,"));
//! # Ok::<(), nereis_metrics::MetricsError>(())
//! ```
//!
//! Results serialise to CSV ([`write_csv`], one row per point: index, axis values, the
//! scenario's key parameters, `steady`, `cycles`, `stride_m`, `stride_body_lengths`,
//! `velocity_m_per_s`, `velocity_m_per_h`, `power_w`, `efficiency`, `head_force_n`,
//! `heading_change_deg`, `lateral_m`, `error`) and JSON ([`to_json`], serde).
//!
//! **Resume.** [`Sweep::run_to_file`] appends each finished row to a CSV file as it completes
//! (flushed per row; rows land in completion order and carry their index), skips the indices
//! already in the file when rerun (and reruns error rows with [`RunOptions::retry_failed`]),
//! drops a truncated last line left by a kill, and rewrites the file sorted at the end through
//! a uniquely named temporary file and an atomic rename. A fingerprint of the canonical
//! scenario, the grid and the version ([`Fingerprint`]) ends every row (the
//! [`FINGERPRINT_COLUMN`]), so the file alone proves which sweep wrote it, and is written next
//! to the file (`FILE.meta.json`); a resume refuses a row or sidecar whose fingerprint differs,
//! saying what differs, and an older file without the column. While it runs, the sweep holds an
//! exclusive lock on the sidecar and the file: a second sweep of the same output fails at once.
//! Rows are checked when read ([`read_results`]: numbers parse, metrics are finite).
//!
//! **Threads.** [`RunOptions::threads`] asks for a pool of that many threads; it is bounded by
//! the machine ([`std::thread::available_parallelism`]) and by the points to run
//! ([`sweep_threads`], which front ends with their own pools use too).
//!
//! **Shards.** [`Shard`] `{ k, n }` (0-based `k < n`) runs the `k`-th contiguous block of
//! indices, so the shards' files, concatenated in `k` order with all headers but the first
//! dropped, are the full result. A Slurm job array (a program `sweep` that takes `k n out`):
//!
//! ```text
//! #SBATCH --array=0-31
//! sweep "$SLURM_ARRAY_TASK_ID" 32 "out/shard-$SLURM_ARRAY_TASK_ID.csv"   # rerun = resume
//! # when all are done:
//! head -n 1 out/shard-0.csv > all.csv
//! for k in $(seq 0 31); do tail -n +2 "out/shard-$k.csv" >> all.csv; done
//! ```
//!
//! The same on one host with GNU parallel: `seq 0 7 | parallel -j 8 sweep {} 8 out/shard-{}.csv`
//! (give each shard `threads: Some(1)`), then merge as above.
//!
//! ## Out of scope
//! Plotting, command-line parsing, aperiodic gaits.
//!
//! ## The model page
//! "Model page §N" refers to the workspace's page of conventions, equations and definitions:
//! [`nereis::model`](https://docs.rs/nereis/latest/nereis/model/index.html) on docs.rs,
//! `docs/model.md` in the repository.

#![deny(missing_docs)]

mod actuators;
mod control;
mod cycle;
mod error;
mod fixed;
mod report;
mod scenario;
mod scenario_file;
mod sweep;
mod torques;
mod trajectory;

pub use actuators::{
    ActuatorModel, ActuatorsSpec, JointServo, ServoSpec, servo_model, servo_tracking,
};
pub use control::{
    ControlKind, ControlSpec, CpgSpec, MAX_WAYPOINT_M, MAX_WAYPOINTS, TurnSenseName,
};
pub use cycle::{
    AccuracyReport, AllowanceRatios, CycleMeter, CycleMetrics, MetricDifferences, STEADY_NOISE,
    STILL_FRACTION, SteadyOptions, SteadyState, VERIFY_RTOL, Verification, run_to_steady,
    transient_tail, verify,
};
pub use error::{MAX_MESSAGE_CHARS, MAX_QUOTED_CHARS, MetricsError, message_line};
pub use report::{
    joint_requirements_json, metrics_json, servo_tracking_json, simulate_json, simulate_report,
};
pub use scenario::{
    DirectionLaw, GaitName, GaitSpec, Heading, Law, LinkSpec, MAX_ANGLE_DEG, MAX_COULOMB,
    MAX_FREQUENCY_HZ, MAX_GRAVITY, MAX_LINK_MASS_KG, MAX_LINK_SIZE_M, MAX_LINKS, MAX_PHASE_LAG_RAD,
    MAX_START_POSITION_M, MAX_TABLE_PHASE_RAD, MAX_VISCOUS, MIN_LINK_MASS_KG, MIN_LINK_SIZE_M,
    ModelKind, Outcome, Robot, Scenario, SimulationSpec, Start, StartVelocity, Substrate, Travel,
    json_schema, parse_phase_lag,
};
pub use scenario_file::{ScenarioFileError, build_error_message, parse_toml, read_scenario_text};
pub use sweep::{
    Axis, AxisEntry, AxisValue, FINGERPRINT_COLUMN, FileRun, Fingerprint, Grid, MAX_GRID_POINTS,
    Progress, Row, RowMetrics, RunOptions, Setter, Shard, Sweep, VERSION, check_output_path,
    csv_header, fingerprint_path, parse_results_text, read_results, sweep_threads, to_json,
    write_csv,
};
pub use torques::JointRequirements;
pub use trajectory::{DEFAULT_MAX_TRAJECTORY_ROWS, Sampling, Trajectory, TrajectoryRow};

/// Maximum size of a scenario file the readers accept (bytes): 1 MiB.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// The name of a gait kind as written in files, JSON and CSV (one spelling each).
pub fn gait_kind_name(kind: impl Into<GaitName>) -> &'static str {
    kind.into().name()
}
