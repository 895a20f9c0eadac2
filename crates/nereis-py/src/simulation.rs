//! `nereis.Simulation`: a run advanced step by step, whose gait can be changed between steps.

use nereis::dynamics::{
    ChainError, Environment, InitialVelocity, Locomotor, QuasiStatic, Simulation,
};
use nereis::gaits::PaperGait;
use nereis::metrics::{GaitName, GaitSpec, Heading, MetricsError, ModelKind, Scenario};
use nereis::se2::Pose;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::commanded::{Command, CommandedGait};
use crate::convert::{from_value, value_error};
use crate::interrupt::Signals;
use crate::scenario::PyScenario;

enum Model {
    Dynamic(Box<Simulation<CommandedGait>>),
    QuasiStatic(Box<QuasiStatic<CommandedGait>>),
}

impl Model {
    /// The scenario's model at `t = 0` under a commanded gait that starts as the scenario's
    /// gait: at rest, placed as `[start]` says, at the pose `Scenario::build` starts from (the
    /// one `Scenario.simulate()` and `nereis simulate` run; by default `heading = "mean-axis"`,
    /// the first cycle's mean body axis along `start.pose`'s angle).
    fn build(s: &Scenario) -> PyResult<Self> {
        let err = |e: MetricsError| value_error(format!("invalid scenario: {e}"));
        let chain = s.robot.chain().map_err(err)?;
        let env =
            Environment::per_link(&chain, s.laws().map_err(err)?.0).map_err(|e| err(e.into()))?;
        let gait = CommandedGait::new(s.gait.gait(s.robot.links).map_err(err)?)
            .map_err(|e| value_error(format!("invalid scenario: {e}")))?;
        let accuracy = s.simulation.accuracy().map_err(err)?;
        let pose = start_pose(s).map_err(err)?;
        Ok(match s.simulation.model {
            ModelKind::Dynamic => Model::Dynamic(Box::new(
                Simulation::new(chain, env, gait, accuracy, pose, InitialVelocity::Rest)
                    .map_err(|e| err(e.into()))?,
            )),
            ModelKind::QuasiStatic => Model::QuasiStatic(Box::new(
                QuasiStatic::new(chain, env, gait, accuracy, pose).map_err(|e| err(e.into()))?,
            )),
        })
    }

    fn loco(&self) -> &dyn Locomotor {
        match self {
            Model::Dynamic(m) => m.as_ref(),
            Model::QuasiStatic(m) => m.as_ref(),
        }
    }

    fn gait(&self) -> &CommandedGait {
        match self {
            Model::Dynamic(m) => m.gait(),
            Model::QuasiStatic(m) => m.gait(),
        }
    }

    fn step_by(&mut self, h: f64) -> Result<(), ChainError> {
        match self {
            Model::Dynamic(m) => m.step_by(h),
            Model::QuasiStatic(m) => m.step_by(h),
        }
    }
}

/// The central link's pose at `t = 0` of the scenario's own run (`Scenario::build`): `[start]`
/// as given for `heading = "central-link"`; for `"mean-axis"` (the default) turned so that the
/// first cycle's mean body axis is along the angle (a probe cycle, as `nereis simulate` runs).
fn start_pose(s: &Scenario) -> Result<Pose, MetricsError> {
    if s.start.heading == Heading::CentralLink {
        let [x, y, theta] = s.start.pose;
        return Ok(Pose::new(x, y, theta));
    }
    Ok(s.build()?.0.pose())
}

/// A simulation of a scenario's robot, advanced by the caller in chunks of any length, whose
/// gait commands can be changed between chunks (a Python controller or an RL loop at its own
/// rate, with no Python callback inside the integrator).
///
/// `Simulation(scenario)` starts at t = 0 s from rest where the scenario's own run starts
/// (`Scenario.simulate()`, `nereis simulate`): `start.pose` is `[x_m, y_m, theta_rad]` (default
/// the origin and 0), and with `start.heading = "mean-axis"` (the default) the body is placed
/// so that its mean body axis over the first cycle points along theta (the central link's angle
/// `pose()[2]` is then not theta: -0.555 rad for the 11-link forward gait, A 30 deg, on fine
/// sand); with
/// `"central-link"` the central link is at `start.pose`. Paper gaits only (forward, turning,
/// rotation, parking).
/// `set_amplitude(deg)`, `set_frequency(hz)`, `set_phase_lag(rad)`, `set_offset(deg)`,
/// `set_kind(name)` check their value with the scenario file's checks (`ValueError` with its
/// message, naming the `gait.` key) and take effect at the next `advance`: the new gait starts in phase with the old
/// one and is blended in over `blend_s` seconds (default: half the new period; 0 switches at
/// once) so that the joint angles, velocities and accelerations stay continuous.
///
/// The time step is the scenario's period divided by its steps per cycle, scaled with the
/// current frequency. Units: time s, positions m, angles rad, forces N, torques N m, power W.
#[pyclass(name = "Simulation", module = "nereis")]
pub struct PySimulation {
    model: Model,
    /// Steps per cycle of the gait.
    steps_per_cycle: f64,
    pending: Command,
    blend_s: Option<f64>,
    torques: Vec<f64>,
    /// The gait after the pending commands, as a scenario's `[gait]` (what the setters check).
    target: GaitSpec,
    /// Links of the robot.
    links: usize,
}

/// `gait` (a paper gait the simulation runs) as a scenario's `[gait]` table: the scenario's
/// table `base` with the kind and parameters of `gait` (a serpenoid as the turning or forward
/// gait it is, the phase lag in rad, no ramp).
fn spec_of(base: &GaitSpec, gait: &PaperGait) -> GaitSpec {
    let p = gait.params();
    GaitSpec {
        kind: GaitName::from(gait.kind()),
        amplitude_deg: p.amplitude_rad.to_degrees(),
        frequency_hz: p.frequency_hz,
        phase_lag_rad: Some(p.phase_lag_rad),
        phase_lag: None,
        offset_deg: p.offset_rad.to_degrees(),
        ramp_s: None,
        ..base.clone()
    }
}

impl PySimulation {
    /// Checks `change` of the gait after the pending commands with the scenario file's checks
    /// ([`GaitSpec::validate`], the one path for both), and keeps it. The forward gait's zero
    /// offset, a combination of two setters, is checked when the commands are applied.
    fn set(&mut self, change: impl FnOnce(&mut GaitSpec)) -> PyResult<()> {
        let mut target = self.target.clone();
        change(&mut target);
        let mut ranges = target.clone();
        if ranges.kind == GaitName::Forward {
            ranges.kind = GaitName::Turning;
        }
        ranges
            .validate(self.links)
            .map_err(|e| value_error(format!("gait command: {e}")))?;
        self.target = target;
        Ok(())
    }

    fn apply_pending(&mut self) -> PyResult<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        self.target
            .validate(self.links)
            .map_err(|e| value_error(format!("gait command: {e}")))?;
        let gait = self.model.gait();
        let f_new = self
            .pending
            .frequency_hz
            .unwrap_or(gait.current().frequency_hz());
        let blend = self.blend_s.unwrap_or(0.5 / f_new);
        let t = self.model.loco().time();
        gait.command(t, &self.pending, blend)
            .map_err(|e| value_error(format!("gait command: {e}")))?;
        self.pending = Command::default();
        Ok(())
    }

    fn link_rows(&self, f: impl Fn(usize) -> Option<[f64; 2]>) -> PyResult<Array2<f64>> {
        let n = self.model.loco().chain().link_count();
        let mut out = Array2::<f64>::zeros((n, 2));
        for i in 0..n {
            let v = f(i).ok_or_else(|| value_error(format!("no link {i}")))?;
            out[[i, 0]] = v[0];
            out[[i, 1]] = v[1];
        }
        Ok(out)
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    fn new(scenario: &PyScenario) -> PyResult<Self> {
        let model = Model::build(&scenario.inner)?;
        let loco = model.loco();
        let period = loco.period().unwrap_or(f64::NAN);
        let steps_per_cycle = (period / loco.nominal_step()).round();
        let links = loco.chain().link_count();
        let torques = vec![0.0; loco.chain().joint_count()];
        let target = spec_of(&scenario.inner.gait, &model.gait().current());
        Ok(Self {
            model,
            steps_per_cycle,
            pending: Command::default(),
            blend_s: None,
            torques,
            target,
            links,
        })
    }

    /// Advances by `duration_s` seconds (>= 0) in equal steps no longer than the nominal step,
    /// landing exactly on the end, with the GIL released. Pending gait commands start first.
    /// Ctrl-C (KeyboardInterrupt) stops it between two steps (checked every 20 ms) and
    /// propagates; the simulation stays at the last step it took (`time_s`).
    fn advance(&mut self, py: Python<'_>, duration_s: f64) -> PyResult<()> {
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(value_error(format!(
                "duration_s = {duration_s}: expected a finite number >= 0"
            )));
        }
        self.apply_pending()?;
        if duration_s == 0.0 {
            return Ok(());
        }
        let f = self.model.gait().current().frequency_hz();
        let h_max = 1.0 / (f * self.steps_per_cycle);
        let n = (duration_s / h_max - 1e-9).ceil().max(1.0);
        let h = duration_s / n;
        let model = &mut self.model;
        let mut signals = Signals::new(py);
        let result = py.detach(|| -> Result<(), ChainError> {
            for _ in 0..n as u64 {
                signals.poll()?;
                model.step_by(h)?;
            }
            Ok(())
        });
        signals.finish(result, |e| {
            pyo3::exceptions::PyRuntimeError::new_err(format!("simulation: {e}"))
        })
    }

    /// Sets the amplitude A (deg, 0 to 180, as the scenario's `gait.amplitude_deg`) from the
    /// next `advance`. Raises `ValueError` with the scenario file's message otherwise.
    fn set_amplitude(&mut self, amplitude_deg: f64) -> PyResult<()> {
        self.set(|g| g.amplitude_deg = amplitude_deg)?;
        self.pending.amplitude_rad = Some(amplitude_deg.to_radians());
        Ok(())
    }

    /// Sets the frequency f (Hz, 1e-6 to 100, as `gait.frequency_hz`) from the next `advance`.
    fn set_frequency(&mut self, frequency_hz: f64) -> PyResult<()> {
        self.set(|g| g.frequency_hz = frequency_hz)?;
        self.pending.frequency_hz = Some(frequency_hz);
        Ok(())
    }

    /// Sets the phase lag (rad, |lag| up to 2 pi, as `gait.phase_lag_rad`) from the next
    /// `advance`.
    fn set_phase_lag(&mut self, phase_lag_rad: f64) -> PyResult<()> {
        self.set(|g| g.phase_lag_rad = Some(phase_lag_rad))?;
        self.pending.phase_lag_rad = Some(phase_lag_rad);
        Ok(())
    }

    /// Sets the offset psi (deg, -180 to 180, as `gait.offset_deg`) from the next `advance`.
    /// The forward gait needs 0 (use kind "turning"): that combination is refused by the
    /// `advance` that would apply it, so the kind may be set before or after the offset.
    fn set_offset(&mut self, offset_deg: f64) -> PyResult<()> {
        self.set(|g| g.offset_deg = offset_deg)?;
        self.pending.offset_rad = Some(offset_deg.to_radians());
        Ok(())
    }

    /// Sets the gait kind (`forward`, `turning`, `rotation`, `parking`: the paper's gaits
    /// among the names of a scenario's `gait.kind`; also `in-place-rotation`,
    /// `parallel-parking`) from the next `advance`. Rotation and parking need an odd number of
    /// links, as in a scenario file.
    fn set_kind(&mut self, kind: &str) -> PyResult<()> {
        let name = match kind {
            "in-place-rotation" => GaitName::Rotation,
            "parallel-parking" => GaitName::Parking,
            _ => from_value::<GaitName>(serde_json::Value::from(kind), "kind")?,
        };
        let Some(paper) = name.paper_kind() else {
            return Err(value_error(format!(
                "kind = {kind:?}: a Simulation runs the paper's gaits: forward, turning, \
                 rotation or parking"
            )));
        };
        self.set(|g| g.kind = name)?;
        self.pending.kind = Some(paper);
        Ok(())
    }

    /// The blend window of later commands (s, >= 0; None: half the new gait's period).
    #[getter]
    fn get_blend_s(&self) -> Option<f64> {
        self.blend_s
    }

    #[setter]
    fn set_blend_s(&mut self, blend_s: Option<f64>) -> PyResult<()> {
        if let Some(b) = blend_s
            && !(b.is_finite() && b >= 0.0)
        {
            return Err(value_error(format!(
                "blend_s = {b}: expected a finite number >= 0 or None"
            )));
        }
        self.blend_s = blend_s;
        Ok(())
    }

    /// Current time (s).
    #[getter]
    fn time_s(&self) -> f64 {
        self.model.loco().time()
    }

    /// The current gait's parameters (after the last applied command) as a dict: `kind`,
    /// `amplitude_deg`, `frequency_hz`, `phase_lag_rad`, `offset_deg`.
    fn gait<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let g = self.model.gait().current();
        let d = pyo3::types::PyDict::new(py);
        d.set_item("kind", nereis::metrics::gait_kind_name(g.kind()))?;
        d.set_item("amplitude_deg", g.amplitude_rad().to_degrees())?;
        d.set_item("frequency_hz", g.frequency_hz())?;
        d.set_item("phase_lag_rad", g.phase_lag_rad())?;
        d.set_item("offset_deg", g.offset_rad().to_degrees())?;
        Ok(d)
    }

    /// The central link's pose `[x_m, y_m, theta_rad]` (heading unwrapped), shape (3,).
    fn pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let l = self.model.loco();
        let p = l.pose();
        PyArray1::from_vec(py, vec![p.x(), p.y(), l.heading()])
    }

    /// The centre of mass `[x_m, y_m]`, shape (2,).
    fn centre_of_mass<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let c = self.model.loco().centre_of_mass();
        PyArray1::from_vec(py, vec![c.x, c.y])
    }

    /// Each link's centre (m, world frame), tail first, shape (N, 2).
    fn link_centres<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let l = self.model.loco();
        let rows = self.link_rows(|i| {
            l.link_pose(i).map(|p| {
                let c = p.translation();
                [c.x, c.y]
            })
        })?;
        Ok(rows.into_pyarray(py))
    }

    /// Each link's centre velocity (m/s, world frame), shape (N, 2).
    fn link_velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let l = self.model.loco();
        let rows = self.link_rows(|i| l.link_velocity(i).map(|v| [v.x, v.y]))?;
        Ok(rows.into_pyarray(py))
    }

    /// The environment force on each link (N, world frame), shape (N, 2).
    fn link_forces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let l = self.model.loco();
        let rows = self.link_rows(|i| l.link_force(i).map(|v| [v.x, v.y]))?;
        Ok(rows.into_pyarray(py))
    }

    /// Joint angles (rad), shape (N - 1,), joint 1 (at the tail) first.
    fn joint_angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.model.loco().data().joint_angles())
    }

    /// Joint angular velocities (rad/s), shape (N - 1,).
    fn joint_rates<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.model.loco().data().joint_rates())
    }

    /// Joint torques (N m) the shape motion needs now, shape (N - 1,).
    fn joint_torques<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.model
            .loco()
            .joint_torques(&mut self.torques)
            .map_err(value_error)?;
        Ok(PyArray1::from_slice(py, &self.torques))
    }

    /// Instantaneous mechanical power `sum_i |tau_i phi_i'|` (W), the integrand of the
    /// metrics' average power.
    fn power_w(&mut self) -> PyResult<f64> {
        let l = self.model.loco();
        l.joint_torques(&mut self.torques).map_err(value_error)?;
        Ok(self
            .torques
            .iter()
            .zip(l.data().joint_rates())
            .map(|(t, w)| (t * w).abs())
            .sum())
    }
}
