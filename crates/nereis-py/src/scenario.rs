//! `nereis.Scenario`, `nereis.SimulationResult`, `nereis.Trajectory`.

use std::path::PathBuf;

use nereis::dynamics::Locomotor;
use nereis::metrics::{CycleMeter, CycleMetrics, MetricsError, Outcome, Scenario, gait_kind_name};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{from_py, from_value, to_py, value_error};

/// Checks a scenario the way a run would (robot, law, gait, steady-state options, then the
/// whole model), with the library's own checks, so bad input fails when the scenario is made;
/// the message names the table at fault.
fn validated(scenario: Scenario, what: &str) -> PyResult<Scenario> {
    let fail = |key: &str, e: MetricsError| value_error(format!("{what}: key {key}: {e}"));
    scenario.robot.chain().map_err(|e| fail("robot", e))?;
    scenario.laws().map_err(|e| fail("substrate", e))?;
    scenario
        .gait
        .gait(scenario.robot.links)
        .map_err(|e| fail("gait", e))?;
    scenario.simulation.steady().validate().map_err(|e| match e {
        MetricsError::InvalidOption { name, .. } => fail(&format!("steady.{name}"), e),
        e => fail("steady", e),
    })?;
    // What is left fails only in combination (e.g. the quasi-static model with a law it does
    // not take).
    scenario.build().map_err(|e| fail("model", e))?;
    Ok(scenario)
}

/// A scenario: the robot, the contact law, the gait, the model and the steady-state options
/// of one run (`nereis.metrics.Scenario` of the Rust library).
///
/// Units: lengths m, masses kg, viscous coefficients kg/s, Coulomb coefficients
/// dimensionless, amplitude and offset deg (`amplitude_deg`, `offset_deg`), frequency Hz,
/// phase lag rad (`phase_lag_rad`). Every key but `gait` has a default: the paper's 11-link
/// prototype (35 mm x 22 mm, 33 g links), viscous 0.22 kg/s both ways, the dynamic model,
/// steps per cycle chosen from the law, steady state within rtol = 1e-3 after 3 to 40 cycles.
///
/// Make one with `Scenario.from_file(path)` (TOML) or `Scenario.from_dict(d)`; unknown keys and
/// out-of-range values raise `ValueError` naming the key.
///
/// Example:
///     s = nereis.Scenario.from_dict({"law": {"kind": "viscous", "c_t": 0.44, "c_n": 0.22},
///                                    "gait": {"amplitude_deg": 30.0}})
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
    /// Reads a TOML scenario file (the library's schema; unknown keys are errors).
    ///
    /// Raises `ValueError` naming the file and the key for malformed, unknown or out-of-range
    /// values, and `OSError` if the file cannot be read.
    #[staticmethod]
    fn from_file(path: PathBuf) -> PyResult<Self> {
        let what = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|e| {
            pyo3::exceptions::PyOSError::new_err(format!("{what}: cannot read the file: {e}"))
        })?;
        let value: serde_json::Value = toml::from_str(&text)
            .map_err(|e| value_error(format!("{what}: {}", e.to_string().trim_end())))?;
        let inner = validated(from_value(value, &what)?, &what)?;
        Ok(Self { inner })
    }

    /// A scenario from a dict with the keys of a scenario file (nested dicts for `robot`,
    /// `law`, `gait`, `steady`). Raises `ValueError` naming the key for bad input.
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
    /// replayed and every time step is kept in `result.trajectory`.
    #[pyo3(signature = (trajectory = false))]
    fn simulate(&self, py: Python<'_>, trajectory: bool) -> PyResult<SimulationResult> {
        let scenario = self.inner.clone();
        let (outcome, traj) = py
            .detach(move || -> Result<_, MetricsError> {
                let outcome = scenario.run()?;
                let traj = if trajectory {
                    Some(record(&scenario, outcome.state.cycles)?)
                } else {
                    None
                };
                Ok((outcome, traj))
            })
            .map_err(|e| {
                pyo3::exceptions::PyRuntimeError::new_err(format!("the simulation failed: {e}"))
            })?;
        let last =
            outcome.state.last().copied().ok_or_else(|| {
                pyo3::exceptions::PyRuntimeError::new_err("no cycle was simulated")
            })?;
        let trajectory = traj
            .map(|t| t.into_py(py).and_then(|t| Py::new(py, t)))
            .transpose()?;
        Ok(SimulationResult::new(
            &self.inner,
            &outcome,
            &last,
            trajectory,
        ))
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
    fn sample(&mut self, model: &dyn Locomotor) -> Result<(), MetricsError> {
        let pose = model.pose();
        self.time.push(model.time());
        self.pose.push([pose.x(), pose.y(), model.heading()]);
        for i in 0..self.n {
            let p = model
                .link_pose(i)
                .ok_or(MetricsError::InvalidOption {
                    name: "link",
                    value: i as f64,
                })?
                .translation();
            self.links.push(p.x);
            self.links.push(p.y);
        }
        Ok(())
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

/// Replays `cycles` cycles of `scenario` from rest on the metrics' step grid (the models are
/// deterministic, so this is the run that was measured) and keeps every step.
fn record(scenario: &Scenario, cycles: usize) -> Result<Recorded, MetricsError> {
    let (mut model, wave) = scenario.build()?;
    let steps = CycleMeter::new(model.as_ref(), wave)?.steps_per_cycle();
    let period = model.period().ok_or(MetricsError::InvalidOption {
        name: "period",
        value: f64::NAN,
    })?;
    let h = period / steps as f64;
    let n = model.chain().link_count();
    let total = cycles * steps + 1;
    let mut rec = Recorded {
        time: Vec::with_capacity(total),
        pose: Vec::with_capacity(total),
        links: Vec::with_capacity(total * n * 2),
        n,
    };
    rec.sample(model.as_ref())?;
    for _ in 0..cycles {
        let t0 = model.time();
        for j in 1..=steps {
            model.advance_to(t0 + j as f64 * h)?;
            rec.sample(model.as_ref())?;
        }
    }
    Ok(rec)
}

/// Every time step of a run from rest (the central link starts at the origin, heading 0).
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

/// The steady (or, if the cap was hit, the last) cycle of `Scenario.simulate()`. Attribute
/// names are the keys of `nereis simulate --json`; `to_dict()` gives that object.
///
/// Attributes:
///     stride_m: stride length S_L per cycle (m; > 0 along the wave, polychaete-like).
///     stride_body_lengths: S_L in body lengths.
///     velocity_m_per_s, velocity_m_per_h: mean velocity f S_L (m/s, m/h).
///     power_w: average mechanical power (W).
///     efficiency: k S_L / P with k = m N g / T (dimensionless, signed like S_L).
///     head_force_n: cycle-averaged environment force on the foremost link along the motion (N).
///     foremost_link: index of the foremost link (0-based).
///     heading_change_deg_per_cycle: heading change of the central link (deg per cycle).
///     lateral_m_per_cycle: lateral displacement (m per cycle, > 0 to the left).
///     displacement_m: (dx, dy) of the centre of mass over the cycle (m, world frame).
///     period_s: gait period (s).
///     steady: whether successive cycles agreed before the cap.
///     cycles: cycles simulated.
///     last_change: last cycle-to-cycle change in units of the tolerance (None if one cycle).
///     links, law, gait, model: the scenario's link count, law label, gait and model names.
///     trajectory: a `Trajectory` if `simulate(trajectory=True)`, else None.
#[pyclass(module = "nereis", frozen, get_all)]
pub struct SimulationResult {
    /// m.
    pub stride_m: f64,
    /// Body lengths.
    pub stride_body_lengths: f64,
    /// m/s.
    pub velocity_m_per_s: f64,
    /// m/h.
    pub velocity_m_per_h: f64,
    /// W.
    pub power_w: f64,
    /// Dimensionless.
    pub efficiency: f64,
    /// N.
    pub head_force_n: f64,
    /// 0-based link index.
    pub foremost_link: usize,
    /// deg per cycle.
    pub heading_change_deg_per_cycle: f64,
    /// m per cycle.
    pub lateral_m_per_cycle: f64,
    /// m, world frame.
    pub displacement_m: (f64, f64),
    /// s.
    pub period_s: f64,
    /// Steady state reached.
    pub steady: bool,
    /// Cycles simulated.
    pub cycles: usize,
    /// In units of the tolerance; `None` if infinite.
    pub last_change: Option<f64>,
    /// Link count.
    pub links: usize,
    /// Law label.
    pub law: String,
    /// Gait name.
    pub gait: String,
    /// Model name.
    pub model: String,
    /// The replayed run, if asked for.
    pub trajectory: Option<Py<Trajectory>>,
}

impl SimulationResult {
    fn new(
        s: &Scenario,
        o: &Outcome,
        m: &CycleMetrics,
        trajectory: Option<Py<Trajectory>>,
    ) -> Self {
        Self {
            stride_m: m.stride_m,
            stride_body_lengths: m.stride_body_lengths,
            velocity_m_per_s: m.velocity_m_per_s(),
            velocity_m_per_h: m.velocity_m_per_h(),
            power_w: m.power_w,
            efficiency: m.efficiency,
            head_force_n: m.head_force_n,
            foremost_link: m.foremost_link,
            heading_change_deg_per_cycle: m.heading_change_deg(),
            lateral_m_per_cycle: m.lateral_m,
            displacement_m: (m.displacement_m[0], m.displacement_m[1]),
            period_s: m.period_s,
            steady: o.state.steady,
            cycles: o.state.cycles,
            last_change: o
                .state
                .last_change
                .is_finite()
                .then_some(o.state.last_change),
            links: s.robot.links,
            law: s.substrate.label().to_owned(),
            gait: gait_kind_name(s.gait.kind).to_owned(),
            model: s.simulation.model.name().to_owned(),
            trajectory,
        }
    }
}

#[pymethods]
impl SimulationResult {
    /// The metrics as the dict `nereis simulate --json` prints (same keys and values).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("stride_m", self.stride_m)?;
        d.set_item("stride_body_lengths", self.stride_body_lengths)?;
        d.set_item("velocity_m_per_s", self.velocity_m_per_s)?;
        d.set_item("velocity_m_per_h", self.velocity_m_per_h)?;
        d.set_item("power_w", self.power_w)?;
        d.set_item("efficiency", self.efficiency)?;
        d.set_item("head_force_n", self.head_force_n)?;
        d.set_item("foremost_link", self.foremost_link)?;
        d.set_item(
            "heading_change_deg_per_cycle",
            self.heading_change_deg_per_cycle,
        )?;
        d.set_item("lateral_m_per_cycle", self.lateral_m_per_cycle)?;
        d.set_item(
            "displacement_m",
            vec![self.displacement_m.0, self.displacement_m.1],
        )?;
        d.set_item("period_s", self.period_s)?;
        d.set_item("steady", self.steady)?;
        d.set_item("cycles", self.cycles)?;
        d.set_item("last_change", self.last_change)?;
        d.set_item("links", self.links)?;
        d.set_item("law", &self.law)?;
        d.set_item("gait", &self.gait)?;
        d.set_item("model", &self.model)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "SimulationResult(stride_m={}, power_w={}, efficiency={}, steady={}, cycles={})",
            self.stride_m, self.power_w, self.efficiency, self.steady, self.cycles
        )
    }
}
