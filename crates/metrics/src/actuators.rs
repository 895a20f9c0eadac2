//! `[actuators]`: how the joints are driven. `model = "ideal"` (the default) follows the gait
//! exactly (the prescribed-shape models); `model = "servo"` puts a hobby servo model
//! (`nereis-servo`) on every joint, commanded by the gait, on the actuated chain model of
//! `chain-dynamics` (the joint angles become state).
//!
//! ```toml
//! [actuators]
//! model = "servo"
//! servo = "hitec-hs-81"          # a preset, or a table:
//! # servo = { stall_torque_n_m = 0.25, no_load_speed_rad_per_s = 9.5, kp = 3.0, kd = 0.0, deadband_deg = 0.5 }
//! supply = "4.8V"                # for presets: "4.8V" (default) or "6.0V"
//! [[actuators.joint]]            # per-joint overrides (0-based joint index)
//! index = 5
//! servo = "futaba-s3003"
//! ```

use chain_dynamics::{Accuracy, ActuatedSimulation, ActuatedStart, Chain, ChainData, Environment};
use gaits::ShapeTrajectory;
use lie_se2::{Pose, Twist};
use nereis_servo::{ServoActuation, ServoParams, ServoPreset, Supply, Tracking};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::MetricsError;

/// Which actuator model drives the joints.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ActuatorModel {
    /// The joints follow the gait exactly (kinematic shape control, the paper's model).
    #[default]
    Ideal,
    /// A servo model per joint, commanded by the gait (the actuated chain model).
    Servo,
}

/// A servo: a preset's name (`hitec-hs-81`, `hitec-hs-311`, `futaba-s3003`) or its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(untagged)]
pub enum ServoSpec {
    /// A preset by name, at the section's `supply`.
    Preset(String),
    /// Explicit parameters.
    Params(ServoParams),
}

impl ServoSpec {
    /// The parameters, a preset's at `supply`.
    ///
    /// # Errors
    /// [`MetricsError::Conflict`] (key `key`) for an unknown preset or a bad parameter, with
    /// what is allowed.
    pub fn params(&self, supply: Supply, key: &str) -> Result<ServoParams, MetricsError> {
        let conflict = |e: nereis_servo::ServoError| MetricsError::Conflict {
            key: key.to_owned(),
            message: e.to_string(),
        };
        let params = match self {
            Self::Preset(name) => ServoPreset::from_name(name)
                .map_err(conflict)?
                .params(supply),
            Self::Params(p) => *p,
        };
        params.validate().map_err(conflict)?;
        Ok(params)
    }
}

/// A per-joint override of the servo.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JointServo {
    /// 0-based joint index (joint `index` joins links `index` and `index + 1`).
    pub index: usize,
    /// The servo of this joint.
    pub servo: ServoSpec,
}

/// The `[actuators]` section (default: ideal actuators).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ActuatorsSpec {
    /// `"ideal"` (default) or `"servo"`.
    #[serde(default)]
    pub model: ActuatorModel,
    /// The servo of every joint (needed for `model = "servo"`).
    #[serde(default)]
    pub servo: Option<ServoSpec>,
    /// The supply voltage of preset figures (default `"4.8V"`).
    #[serde(default)]
    pub supply: Supply,
    /// Per-joint overrides.
    #[serde(default)]
    pub joint: Vec<JointServo>,
}

impl ActuatorsSpec {
    /// Whether the joints are servo driven.
    pub fn is_servo(&self) -> bool {
        self.model == ActuatorModel::Servo
    }

    /// The servo parameters of each of `joints` joints.
    ///
    /// # Errors
    /// [`MetricsError::Conflict`] for a servo model without `servo` (and not every joint
    /// overridden), an unknown preset, a bad parameter or an override of a joint that does not
    /// exist.
    pub fn servo_params(&self, joints: usize) -> Result<Vec<ServoParams>, MetricsError> {
        let mut out: Vec<Option<ServoParams>> = match &self.servo {
            Some(s) => vec![Some(s.params(self.supply, "actuators.servo")?); joints],
            None => vec![None; joints],
        };
        for (n, j) in self.joint.iter().enumerate() {
            let key = format!("actuators.joint[{n}]");
            let slot = out.get_mut(j.index).ok_or_else(|| MetricsError::Conflict {
                key: format!("{key}.index"),
                message: format!(
                    "joint {} does not exist: the robot has joints 0 to {}",
                    j.index,
                    joints.saturating_sub(1)
                ),
            })?;
            *slot = Some(j.servo.params(self.supply, &format!("{key}.servo"))?);
        }
        out.into_iter()
            .enumerate()
            .map(|(k, p)| {
                p.ok_or_else(|| MetricsError::Conflict {
                    key: "actuators.servo".into(),
                    message: format!(
                        "model = \"servo\" needs a servo for joint {k}: set actuators.servo (a preset \
                         name: hitec-hs-81, hitec-hs-311, futaba-s3003, or a table of parameters) \
                         or an [[actuators.joint]] override"
                    ),
                })
            })
            .collect()
    }
}

/// The actuated model of a servo-driven scenario: servos with `params` following `gait`, the
/// chain started in the gait's shape at `t = 0` at `pose`, at rest or with zero momentum.
///
/// # Errors
/// Any error of the gait, the servos or the model's construction.
pub fn servo_model<G: ShapeTrajectory>(
    chain: Chain,
    env: Environment,
    gait: G,
    params: &[ServoParams],
    accuracy: Accuracy,
    pose: Pose,
    zero_momentum: bool,
) -> Result<ActuatedSimulation<ServoActuation<G>>, MetricsError> {
    let m = chain.joint_count();
    let (mut r, mut rd, mut rdd) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    gait.evaluate(0.0, &mut r, &mut rd, &mut rdd)?;
    let body_velocity = if zero_momentum {
        let mut data = ChainData::new(&chain);
        data.set_shape(&chain, &r, &rd, &rdd)?;
        let xi = data
            .locked_inertia()
            .cholesky()
            .map(|c| -c.solve(&data.shape_momentum()))
            .unwrap_or_default();
        Twist::new(xi.x, xi.y, xi.z)
    } else {
        Twist::new(0.0, 0.0, 0.0)
    };
    let period = gait.period();
    let servos = ServoActuation::new(gait, params).map_err(|e| MetricsError::Conflict {
        key: "actuators".into(),
        message: e.to_string(),
    })?;
    let start = ActuatedStart {
        pose,
        body_velocity,
        joint_angles: r,
        joint_rates: rd,
    };
    Ok(ActuatedSimulation::new(
        chain, env, servos, accuracy, period, start,
    )?)
}

/// Per-joint servo tracking over the steady cycle of a servo-driven scenario (commanded and
/// realised amplitude, phase lag, torque-limited fraction; see [`Tracking`]): the scenario's
/// model run to the steady state of its `[simulation]` settings, then one more cycle measured.
/// A run that hits the cycle cap is measured all the same, as the metrics of such a run are
/// the last cycle's: [`Scenario::run`](crate::Scenario::run)'s `steady` says which it was.
///
/// # Errors
/// [`MetricsError::Conflict`] if the scenario is not servo driven; [`MetricsError::NoPeriod`]
/// for an aperiodic gait; any error of the run.
pub fn servo_tracking(scenario: &crate::Scenario) -> Result<Tracking, MetricsError> {
    if !scenario.actuators.is_servo() {
        return Err(MetricsError::Conflict {
            key: "actuators.model".into(),
            message: "servo tracking needs model = \"servo\"".into(),
        });
    }
    let mut model = scenario.servo_model()?;
    let period = model.period().ok_or(MetricsError::NoPeriod)?;
    let wave = scenario.gait.wave_direction(scenario.robot.link_count())?;
    // Steady or not (the caller reports which, from its own run): hitting the cap is a
    // warning, not an error.
    crate::run_to_steady(&mut model, wave, &scenario.simulation.steady())?;
    Ok(nereis_servo::measure_cycle(&mut model, period)?)
}
