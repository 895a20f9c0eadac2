//! The JSON object of one run (`nereis simulate --json`), in one place for every front end:
//! the command, its console and the Python bindings name the metrics the same way.

use serde_json::{Value, json};

use crate::{CycleMetrics, JointRequirements, MetricsError, Outcome, Scenario, gait_kind_name};

/// The steady cycle's metrics as the JSON object `nereis simulate --json` starts with (also the
/// console's `metrics` object): `stride_m` (m per cycle), `stride_body_lengths`,
/// `velocity_m_per_s`, `velocity_m_per_h`, `power_w` (W), `efficiency` (`k S_L / P`, `k = m N g / T`;
/// dimensionless, not a fraction: above 1 is ordinary),
/// `head_force_n` (N), `foremost_link` (0-based), `heading_change_deg_per_cycle`,
/// `lateral_m_per_cycle` (m), `displacement_m` (`[dx, dy]`, m, world frame) and `period_s` (s).
///
/// # Example
/// ```
/// use nereis_metrics::{ModelKind, Robot, Scenario, Substrate, metrics_json};
/// # fn main() -> Result<(), nereis_metrics::MetricsError> {
/// let mut s = Scenario::default(); // forward gait, A = 30 deg, f = 1 Hz
/// s.substrate = Substrate::viscous(0.44, 0.22); // kg/s
/// s.robot = Robot::uniform(5, 0.035, 0.022, 0.033);
/// s.simulation.model = ModelKind::QuasiStatic;
/// let outcome = s.run()?;
/// let m = outcome.steady_metrics()?;
/// let value = metrics_json(m);
/// assert_eq!(value["stride_m"].as_f64(), Some(m.stride_m));
/// # Ok(())
/// # }
/// ```
pub fn metrics_json(m: &CycleMetrics) -> Value {
    json!({
        "stride_m": m.stride_m,
        "stride_body_lengths": m.stride_body_lengths,
        "velocity_m_per_s": m.velocity_m_per_s(),
        "velocity_m_per_h": m.velocity_m_per_h(),
        "power_w": m.power_w,
        "efficiency": m.efficiency,
        "head_force_n": m.head_force_n,
        "foremost_link": m.foremost_link,
        "heading_change_deg_per_cycle": m.heading_change_deg(),
        "lateral_m_per_cycle": m.lateral_m,
        "displacement_m": m.displacement_m,
        "period_s": m.period_s,
    })
}

/// The whole object `nereis simulate --json` prints (without `--verify`): [`metrics_json`] of
/// `m` (the steady, or the last, cycle of `o`), then the run's state and settings: `steady`,
/// `cycles`, `last_change` (in units of the tolerance; `null` after one cycle), `links`, `law`
/// (the substrate's label), `gait`, `model`, `accuracy` (the integrator's report; `null` for the
/// quasi-static model), `coarse_fixed_step`, `relaxation_time_s` (the momentum relaxation time,
/// s; `null` without inertia or resistance) and `slow_relaxation` (the start's transient cannot
/// die out within the cycle cap: a warning, see [`SteadyState`](crate::SteadyState)); when the
/// run measured the joints (a steady
/// state), [`joint_requirements_json`]'s arrays.
pub fn simulate_json(s: &Scenario, o: &Outcome, m: &CycleMetrics) -> Value {
    let mut value = metrics_json(m);
    let run = json!({
        "steady": o.state.steady,
        "cycles": o.state.cycles,
        "last_change": if o.state.last_change.is_finite() {
            json!(o.state.last_change)
        } else {
            Value::Null
        },
        "links": s.robot.link_count(),
        "law": s.substrate.label(),
        "gait": gait_kind_name(s.gait.kind),
        "model": s.simulation.model.name(),
        "accuracy": o.accuracy,
        "coarse_fixed_step": o.state.coarse_fixed_step,
        "relaxation_time_s": o.state.relaxation_time_s,
        "slow_relaxation": o.state.slow_relaxation,
    });
    if let (Some(out), Value::Object(extra)) = (value.as_object_mut(), run) {
        out.extend(extra);
    }
    if let (Some(out), Some(j)) = (value.as_object_mut(), &o.state.joints)
        && let Value::Object(extra) = joint_requirements_json(j)
    {
        out.extend(extra);
    }
    value
}

/// [`simulate_json`] and, for a servo-driven scenario (`[actuators] model = "servo"`),
/// [`servo_tracking_json`] of [`servo_tracking`](crate::servo_tracking) (which runs the model
/// again): the object `nereis simulate --json` prints.
///
/// # Errors
/// Those of [`servo_tracking`](crate::servo_tracking).
pub fn simulate_report(s: &Scenario, o: &Outcome, m: &CycleMetrics) -> Result<Value, MetricsError> {
    let mut value = simulate_json(s, o, m);
    if s.actuators.is_servo() {
        let t = crate::servo_tracking(s)?;
        if let (Some(out), Value::Object(extra)) = (value.as_object_mut(), servo_tracking_json(&t))
        {
            out.extend(extra);
        }
    }
    Ok(value)
}

/// The joint requirements of the steady cycle under the names of `nereis simulate --json`
/// (arrays, one entry per joint, joint 1 of the paper first): `joint_peak_torque_n_m`,
/// `joint_rms_torque_n_m` (N m), `joint_peak_speed_rad_per_s` (rad/s), `joint_peak_power_w`,
/// `joint_mean_power_w` (W).
pub fn joint_requirements_json(j: &JointRequirements) -> Value {
    json!({
        "joint_peak_torque_n_m": j.peak_torque_n_m,
        "joint_rms_torque_n_m": j.rms_torque_n_m,
        "joint_peak_speed_rad_per_s": j.peak_speed_rad_per_s,
        "joint_peak_power_w": j.peak_power_w,
        "joint_mean_power_w": j.mean_power_w,
    })
}

/// How servo-driven joints followed their commands, under the names of `nereis simulate
/// --json` (arrays, one entry per joint): `commanded_amplitude_deg`, `realised_amplitude_deg`,
/// `phase_lag_deg` (deg) and `torque_limited_fraction` (of the cycle).
pub fn servo_tracking_json(t: &nereis_servo::Tracking) -> Value {
    json!({
        "commanded_amplitude_deg": t.commanded_amplitude_deg,
        "realised_amplitude_deg": t.realised_amplitude_deg,
        "phase_lag_deg": t.phase_lag_deg,
        "torque_limited_fraction": t.torque_limited_fraction,
    })
}
