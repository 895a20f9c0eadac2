//! Joint torque and speed requirements of a cycle: what the actuators must deliver for a gait.

use serde::{Deserialize, Serialize};

/// Per-joint requirements over one gait cycle (joint 0 first, the paper's joint 1), from the
/// inverse dynamics of the model's motion at every step: what a servo must deliver for the gait
/// on its substrate.
///
/// Extremes are over the samples at the model's steps; means use the trapezoidal rule over the
/// same steps as the other cycle means of [`CycleMetrics`](crate::CycleMetrics).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointRequirements {
    /// The cycle's period `T` (s).
    pub period_s: f64,
    /// Peak `|tau_k|` (N m): what the stall torque must exceed.
    pub peak_torque_n_m: Vec<f64>,
    /// RMS torque `sqrt((1/T) int tau_k^2 dt)` (N m): the continuous-duty figure.
    pub rms_torque_n_m: Vec<f64>,
    /// Peak joint speed `|phi_k'|` (rad/s): what the no-load speed must exceed.
    pub peak_speed_rad_per_s: Vec<f64>,
    /// Peak mechanical power `|tau_k phi_k'|` (W).
    pub peak_power_w: Vec<f64>,
    /// Mean mechanical power `(1/T) int tau_k phi_k' dt` (W, signed: `> 0` is net work the
    /// actuator delivers). Their sum is the environment's dissipation plus the change of kinetic
    /// energy over the cycle, per period (the work-energy identity, model page §2).
    pub mean_power_w: Vec<f64>,
}

impl JointRequirements {
    /// Number of joints.
    pub fn joint_count(&self) -> usize {
        self.peak_torque_n_m.len()
    }
    /// `sum_k` of the signed mean power (W): the net mechanical power of all actuators.
    pub fn net_power_w(&self) -> f64 {
        self.mean_power_w.iter().sum()
    }
    /// The largest peak torque over the joints (N m; 0 without joints).
    pub fn max_peak_torque_n_m(&self) -> f64 {
        self.peak_torque_n_m.iter().copied().fold(0.0, f64::max)
    }
    /// The largest peak speed over the joints (rad/s; 0 without joints).
    pub fn max_peak_speed_rad_per_s(&self) -> f64 {
        self.peak_speed_rad_per_s
            .iter()
            .copied()
            .fold(0.0, f64::max)
    }
}

/// The per-joint integrals and extremes of the cycle being measured (buffers allocated once, so
/// sampling at every step allocates nothing). One pass per sample over the joints.
#[derive(Clone, Debug)]
pub(crate) struct JointAccumulators {
    /// Per joint: the newest sample's torque (N m) and rate (rad/s), the extremes, `int tau^2 dt`
    /// (N^2 m^2 s) and `int tau phi' dt` (J).
    joints: Vec<Joint>,
}

#[derive(Clone, Copy, Debug, Default)]
struct Joint {
    torque: f64,
    rate: f64,
    peak_torque: f64,
    peak_speed: f64,
    peak_power: f64,
    torque_sq: f64,
    work: f64,
}

impl JointAccumulators {
    pub(crate) fn new(joints: usize) -> Self {
        Self {
            joints: vec![Joint::default(); joints],
        }
    }

    /// Records a sample: with `step = Some(h)` the trapezoid of the step of `h` seconds from the
    /// previous sample is added; the extremes are updated either way.
    pub(crate) fn sample(&mut self, torques: &[f64], rates: &[f64], step: Option<f64>) {
        let half = 0.5 * step.unwrap_or(0.0);
        for ((j, &tau), &w) in self.joints.iter_mut().zip(torques).zip(rates) {
            let power = tau * w;
            j.peak_torque = j.peak_torque.max(tau.abs());
            j.peak_speed = j.peak_speed.max(w.abs());
            j.peak_power = j.peak_power.max(power.abs());
            j.torque_sq += half * (j.torque * j.torque + tau * tau);
            j.work += half * (j.torque * j.rate + power);
            j.torque = tau;
            j.rate = w;
        }
    }

    /// Records a sample at the end of a step of `h` seconds with Simpson's rule on the step's
    /// midpoint sample (`mid_torques`, `mid_rates`): the extremes include the midpoint's.
    pub(crate) fn sample_simpson(
        &mut self,
        mid_torques: &[f64],
        mid_rates: &[f64],
        torques: &[f64],
        rates: &[f64],
        h: f64,
    ) {
        let w = h / 6.0;
        for (j, (((&tau_m, &w_m), &tau), &rate)) in self
            .joints
            .iter_mut()
            .zip(mid_torques.iter().zip(mid_rates).zip(torques).zip(rates))
        {
            for (t, r) in [(tau_m, w_m), (tau, rate)] {
                j.peak_torque = j.peak_torque.max(t.abs());
                j.peak_speed = j.peak_speed.max(r.abs());
                j.peak_power = j.peak_power.max((t * r).abs());
            }
            j.torque_sq += w * (j.torque * j.torque + 4.0 * tau_m * tau_m + tau * tau);
            j.work += w * (j.torque * j.rate + 4.0 * tau_m * w_m + tau * rate);
            j.torque = tau;
            j.rate = rate;
        }
    }

    /// Starts a cycle at the newest sample: the extremes and integrals restart from it.
    pub(crate) fn restart(&mut self) {
        for j in &mut self.joints {
            *j = Joint {
                torque: j.torque,
                rate: j.rate,
                peak_torque: j.torque.abs(),
                peak_speed: j.rate.abs(),
                peak_power: (j.torque * j.rate).abs(),
                torque_sq: 0.0,
                work: 0.0,
            };
        }
    }

    /// The requirements of a cycle of `period` seconds accumulated since the last restart.
    pub(crate) fn requirements(&self, period: f64) -> JointRequirements {
        let field = |f: fn(&Joint) -> f64| self.joints.iter().map(f).collect();
        JointRequirements {
            period_s: period,
            peak_torque_n_m: field(|j| j.peak_torque),
            rms_torque_n_m: self
                .joints
                .iter()
                .map(|j| (j.torque_sq / period).max(0.0).sqrt())
                .collect(),
            peak_speed_rad_per_s: field(|j| j.peak_speed),
            peak_power_w: field(|j| j.peak_power),
            mean_power_w: self.joints.iter().map(|j| j.work / period).collect(),
        }
    }
}
