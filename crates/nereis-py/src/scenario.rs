//! `nereis.Scenario`, `nereis.SimulationResult`, `nereis.Trajectory`.

use std::path::PathBuf;

use nereis::metrics::{
    DEFAULT_MAX_TRAJECTORY_ROWS, MetricsError, Sampling, Scenario, ScenarioFileError,
    Trajectory as RunTrajectory, TrajectoryRow, run_to_steady, simulate_report,
};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyAttributeError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{from_py, to_py, value_error};
use crate::interrupt::{Interruptible, Signals};

/// `text` on one line, echoed input cut and lists of allowed values whole (the command's
/// `cut_message`: [`nereis::metrics::message_line`]).
fn one_line(text: &str) -> String {
    nereis::metrics::message_line(text)
}

/// Checks a scenario the way `nereis simulate` does before it runs ([`Scenario::checked`]:
/// every range and combination, then one build of the model), so every error surfaces when the
/// scenario is made. The message is the command's, prefixed with `what` (`scenario` for a
/// dict).
fn validated(scenario: Scenario, what: &str) -> PyResult<Scenario> {
    scenario
        .checked(None)
        .map_err(|e| value_error(format!("{what}: {}", one_line(&e.to_string()))))
}

/// A scenario file's error as Python's: OSError for a file that cannot be read, ValueError for
/// its content (the message is the command's).
fn file_error(e: ScenarioFileError) -> PyErr {
    let text = one_line(&e.to_string());
    match e {
        ScenarioFileError::Read { .. } | ScenarioFileError::NotRegular { .. } => {
            PyOSError::new_err(text)
        }
        _ => value_error(text),
    }
}

/// A scenario: the robot, the substrate (contact laws), the gait, the start and the simulation
/// settings of one run (the Rust library's `nereis::metrics::Scenario`, the schema of the
/// `nereis` command's scenario files; `nereis schema` prints it as JSON Schema).
///
/// Units: lengths m (`length_m`, `width_m`), masses kg (`mass_kg`), moments of inertia
/// kg m^2, viscous coefficients `c` kg/s, Coulomb coefficients `mu`, `sigma` dimensionless,
/// Stribeck velocity `v_b` m/s, amplitude and offset deg (`amplitude_deg`, `offset_deg`),
/// frequency Hz (`frequency_hz`), phase lag rad (`phase_lag_rad`), start pose m, m, rad, time
/// step s, gravity m/s^2.
///
/// Tables (dict keys): `robot` (`links`, `length_m`, `width_m`, `mass_kg`, or `link`: a list of
/// per-link dicts), `substrate` (`preset`, or `tangential` and `normal` direction laws such as
/// `{"law": "viscous", "c": 0.44}`, `{"law": "coulomb", "mu": 0.3}` or
/// `{"law": "general", "mu": .., "sigma": .., "c": .., "v_b": ..}`), `gait` (`kind`,
/// `amplitude_deg`, `frequency_hz`, `phase_lag_rad` or `phase_lag` as text such as "2pi/N",
/// `offset_deg`, ...), `start` (`pose`, `heading`, `velocity`) and `simulation` (`model`:
/// "dynamic" or "quasi-static", `tolerance`, `steps_per_cycle`, `time_step`, `cycle_rtol`,
/// `max_cycles`, ...). `substrate` and `gait` are required; the defaults of the rest: the
/// paper's 11-link prototype (35 mm x 22 mm, 33 g links), the start at the origin along +x at
/// rest, the dynamic model, steps per cycle chosen from the law, steady state within 1e-3
/// after 3 to 40 cycles; in `gait`, the forward kind, 1 Hz, phase lag 2 pi / N.
///
/// Make one with `Scenario.from_file(path)` (TOML) or `Scenario.from_dict(d)`; unknown keys and
/// out-of-range values raise `ValueError` with the message of the `nereis` command.
///
/// Example:
///     s = nereis.Scenario.from_dict({
///         "substrate": {"tangential": {"law": "viscous", "c": 0.44},
///                       "normal": {"law": "viscous", "c": 0.22}},
///         "gait": {"amplitude_deg": 30.0}})
///     r = s.simulate()
///     r.stride_m   # m per cycle, > 0 along the wave (polychaete-like)
#[pyclass(name = "Scenario", module = "nereis", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    /// The library's scenario.
    pub inner: Scenario,
}

#[pymethods]
impl PyScenario {
    /// Reads a TOML scenario file (the `nereis` command's schema; unknown keys are errors), at
    /// most 1 MiB.
    ///
    /// Raises `ValueError` with the command's message (the file name, the line and column or
    /// the dotted key, what is allowed) for malformed, unknown or out-of-range values, and
    /// `OSError` if the file cannot be read.
    #[staticmethod]
    fn from_file(path: PathBuf) -> PyResult<Self> {
        Ok(Self {
            inner: Scenario::from_path(&path).map_err(file_error)?,
        })
    }

    /// A scenario from a dict with the tables of a scenario file (nested dicts for `robot`,
    /// `substrate`, `gait`, `start`, `simulation`; lists for `robot.link`). Raises `ValueError`
    /// naming the dotted key for bad input.
    #[staticmethod]
    fn from_dict(d: &Bound<'_, PyAny>) -> PyResult<Self> {
        let inner = validated(from_py(d, "scenario")?, "scenario")?;
        Ok(Self { inner })
    }

    /// The scenario as a dict (every key, defaults filled in); `from_dict` reads it back.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner)
    }

    /// Runs whole gait cycles from rest until successive cycles agree (the steady state) or
    /// the cycle cap, with the GIL released. Returns a `SimulationResult` (the last cycle's
    /// metrics, named like `nereis simulate --json`'s keys). With `trajectory=True` the run is
    /// replayed and kept in `result.trajectory`: the start and every step the run took (under
    /// error control the steps it chose), as `nereis simulate --trajectory` writes them; a
    /// trajectory of more than `max_rows` rows (default 200,000) is refused with a ValueError
    /// before it is recorded. Ctrl-C (KeyboardInterrupt) stops the run within a time step (the
    /// replay within a cycle; checked every 20 ms) and propagates, as does an exception raised
    /// by any other Python signal handler.
    #[pyo3(signature = (trajectory = false, max_rows = DEFAULT_MAX_TRAJECTORY_ROWS))]
    fn simulate(
        &self,
        py: Python<'_>,
        trajectory: bool,
        max_rows: u64,
    ) -> PyResult<SimulationResult> {
        let scenario = &self.inner;
        let mut signals = Signals::new(py);
        let result = py.detach(|| -> PyResult<_> {
            let failed =
                |e: MetricsError| PyRuntimeError::new_err(format!("the simulation failed: {e}"));
            let outcome = scenario
                .run_with(|model, wave, options| {
                    let mut model = Interruptible {
                        inner: model,
                        signals: &mut signals,
                    };
                    run_to_steady(&mut model, wave, options)
                })
                .map_err(failed)?;
            let traj = if trajectory {
                Some(
                    record(scenario, &outcome, max_rows, &mut signals).map_err(|e| match e {
                        MetricsError::TrajectoryTooLong { .. } => PyValueError::new_err(format!(
                            "{e}: pass a larger max_rows to simulate(trajectory=True, max_rows=...)"
                        )),
                        e => failed(e),
                    })?,
                )
            } else {
                None
            };
            let last = outcome
                .state
                .last()
                .ok_or_else(|| PyRuntimeError::new_err("no cycle was simulated"))?;
            // Servo-driven scenarios measure the tracking in a second run (GIL-free too, but
            // not checked for signals).
            let json = simulate_report(scenario, &outcome, last)
                .map_err(|e| PyRuntimeError::new_err(format!("the servo tracking failed: {e}")))?;
            Ok((json, traj))
        });
        let (json, traj) = signals.finish(result, |e| e)?;
        let values = to_py(py, &json)?.cast_into::<PyDict>()?.unbind();
        let trajectory = traj
            .map(|t| t.into_py(py).and_then(|t| Py::new(py, t)))
            .transpose()?;
        Ok(SimulationResult { values, trajectory })
    }

    fn __repr__(&self) -> String {
        let json = serde_json::to_string(&self.inner).unwrap_or_default();
        format!("Scenario.from_dict({json})")
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }
}

/// The trajectory of a run, every time step (the numbers of `nereis simulate --trajectory`).
struct Recorded {
    time: Vec<f64>,
    pose: Vec<[f64; 3]>,
    links: Vec<f64>,
    n: usize,
}

impl Recorded {
    fn push(&mut self, r: &TrajectoryRow) {
        self.time.push(r.time_s);
        self.pose.push(r.pose);
        for [x, y] in &r.link_centres_m {
            self.links.push(*x);
            self.links.push(*y);
        }
    }

    fn into_py(self, py: Python<'_>) -> PyResult<Trajectory> {
        let steps = self.time.len();
        let pose: Vec<f64> = self.pose.into_iter().flatten().collect();
        let pose = Array2::from_shape_vec((steps, 3), pose).map_err(value_error)?;
        let links = Array3::from_shape_vec((steps, self.n, 2), self.links).map_err(value_error)?;
        Ok(Trajectory {
            time_s: Array1::from(self.time).into_pyarray(py).unbind(),
            pose: pose.into_pyarray(py).unbind(),
            link_centres_m: links.into_pyarray(py).unbind(),
        })
    }
}

/// Replays the run of `outcome` (the library's [`RunTrajectory`]: the start and every step of
/// the measured run; the models are deterministic) and keeps every row.
fn record(
    scenario: &Scenario,
    outcome: &nereis::metrics::Outcome,
    max_rows: u64,
    signals: &mut Signals,
) -> Result<Recorded, MetricsError> {
    let plan = RunTrajectory::plan(scenario, outcome, Sampling::Steps, max_rows)?;
    let n = scenario.robot.link_count();
    let total = usize::try_from(plan.len()).unwrap_or(usize::MAX);
    let mut rec = Recorded {
        time: Vec::with_capacity(total),
        pose: Vec::with_capacity(total),
        links: Vec::with_capacity(total.saturating_mul(n * 2)),
        n,
    };
    plan.rows(|r: &TrajectoryRow| -> Result<(), MetricsError> {
        signals.poll()?;
        rec.push(r);
        Ok(())
    })?;
    Ok(rec)
}

/// The start and every step of a run from rest (under error control the steps it chose),
/// placed as the scenario's `start` says: by default (`start.heading = "mean-axis"`) the mean
/// body axis over the first cycle along +x, so the central link's angle `pose[0, 2]` is not 0
/// (-0.555 rad for the 11-link forward gait, A 30 deg, on fine sand); with `"central-link"` the
/// central link starts at `start.pose`.
///
/// Attributes:
///     time_s: float64 array (T,), time (s).
///     pose: float64 array (T, 3), the central link's x (m), y (m) and heading theta (rad,
///         unwrapped), world frame.
///     link_centres_m: float64 array (T, N, 2), each link's centre (x, y) in m, world frame,
///         link 0 (the tail) first.
#[pyclass(module = "nereis", frozen, get_all)]
pub struct Trajectory {
    /// Time (s), shape (T,).
    pub time_s: Py<PyArray1<f64>>,
    /// Central link pose (x m, y m, theta rad), shape (T, 3).
    pub pose: Py<PyArray2<f64>>,
    /// Link centres (m), shape (T, N, 2), tail first.
    pub link_centres_m: Py<PyArray3<f64>>,
}

/// The steady (or, if the cap was hit, the last) cycle of `Scenario.simulate()` and the run's
/// state. Its attributes are the keys of `nereis simulate --json`, with the same values
/// (`to_dict()` gives that object), and `trajectory`.
///
/// Attributes:
///     stride_m: stride length S_L per cycle (m; > 0 along the wave, polychaete-like).
///     stride_body_lengths: S_L in body lengths.
///     velocity_m_per_s, velocity_m_per_h: mean velocity f S_L (m/s, m/h).
///     power_w: average mechanical power (W).
///     efficiency: k S_L / P with k = m N g / T (dimensionless, signed like S_L; weight times
///         stride over work per cycle, not a fraction: values above 1 are ordinary).
///     head_force_n: cycle-averaged environment force on the foremost link along the motion (N).
///     foremost_link: index of the foremost link (0-based).
///     heading_change_deg_per_cycle: heading change of the central link (deg per cycle).
///     lateral_m_per_cycle: lateral displacement (m per cycle, > 0 to the left).
///     displacement_m: [dx, dy] of the centre of mass over the cycle (m, world frame).
///     period_s: gait period (s).
///     steady: whether successive cycles agreed before the cap.
///     cycles: cycles simulated.
///     last_change: last cycle-to-cycle change in units of the tolerance (None after one cycle).
///     links, law, gait, model: the scenario's link count, substrate label, gait and model names.
///     accuracy: the integrator's work and settings (a dict; None for the quasi-static model).
///     coarse_fixed_step: whether a fixed step coarser than the laws need was set.
///     joint_peak_torque_n_m, joint_rms_torque_n_m (N m), joint_peak_speed_rad_per_s (rad/s),
///         joint_peak_power_w, joint_mean_power_w (W): per joint (paper's joint 1 first), over
///         the steady cycle (absent without a steady state).
///     commanded_amplitude_deg, realised_amplitude_deg, phase_lag_deg (deg),
///         torque_limited_fraction: per joint, servo-driven scenarios only.
///     trajectory: a `Trajectory` if `simulate(trajectory=True)`, else None.
#[pyclass(module = "nereis", frozen)]
pub struct SimulationResult {
    /// The object of `nereis simulate --json` ([`nereis::metrics::simulate_report`]).
    values: Py<PyDict>,
    /// The replayed run, if asked for.
    #[pyo3(get)]
    trajectory: Option<Py<Trajectory>>,
}

#[pymethods]
impl SimulationResult {
    /// A key of `nereis simulate --json` as an attribute.
    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        self.values.bind(py).get_item(name)?.ok_or_else(|| {
            PyAttributeError::new_err(format!(
                "'SimulationResult' object has no attribute '{name}'"
            ))
        })
    }

    /// The attribute names (the JSON keys, `trajectory`, the methods), for completion.
    fn __dir__(slf: &Bound<'_, Self>) -> PyResult<Vec<String>> {
        let py = slf.py();
        let mut names: Vec<String> = slf.get().values.bind(py).keys().extract()?;
        names.extend(["trajectory", "to_dict"].map(str::to_owned));
        Ok(names)
    }

    /// The object `nereis simulate --json` prints (same keys and values), as a new dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.values.bind(py).copy()
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let v = self.values.bind(py);
        let get = |k: &str| -> PyResult<String> {
            Ok(match v.get_item(k)? {
                Some(x) => x.repr()?.to_string(),
                None => "None".to_owned(),
            })
        };
        Ok(format!(
            "SimulationResult(stride_m={}, power_w={}, efficiency={}, steady={}, cycles={})",
            get("stride_m")?,
            get("power_w")?,
            get("efficiency")?,
            get("steady")?,
            get("cycles")?
        ))
    }
}
