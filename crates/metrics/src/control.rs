//! `[control]` (closed-loop steering) and `[gait.cpg]` (the central pattern generator's
//! constants) of the scenario file (issue 16). The schema and its validation live here; the
//! closed loop itself is `nereis-control`, run by `nereis simulate`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::MetricsError;

/// Largest number of waypoints of `[control] waypoints`.
pub const MAX_WAYPOINTS: usize = 1000;
/// Largest |coordinate| of a waypoint (m).
pub const MAX_WAYPOINT_M: f64 = 1e4;

/// `[control] kind`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ControlKind {
    /// Hold `target_heading_deg` (PI on the filtered body-axis heading, acting on psi).
    #[default]
    Heading,
    /// Visit `waypoints` in order, each within `arrival_radius_m`.
    Waypoints,
}

/// `[control] turn_sense`: which way a positive offset psi turns the body at the largest
/// offsets (`nereis_control::TurnSense`). Optional: the closed loop measures the turn map
/// (`nereis_control::TurnMap::probe`) and checks a given sense against it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum TurnSenseName {
    /// `+psi` turns clockwise.
    #[default]
    Clockwise,
    /// `+psi` turns counter-clockwise.
    CounterClockwise,
}

fn default_kp() -> f64 {
    1.0
}
fn default_ki() -> f64 {
    0.2
}
fn default_rate() -> f64 {
    50.0
}
fn default_radius() -> f64 {
    0.05
}
fn default_max_offset() -> f64 {
    15.0
}
fn default_max_time() -> f64 {
    120.0
}

/// `[control]`: closed-loop steering of the scenario's gait (issue 16). With this section
/// `nereis simulate` runs the closed loop until the controller is done (the last waypoint
/// reached) or `max_time_s`, instead of the steady-state cycles.
///
/// ```toml
/// [control]
/// kind = "waypoints"            # or "heading" with target_heading_deg
/// waypoints = [[0.5, 0.0], [0.5, 0.5], [0.0, 0.5], [0.0, 0.0]]
/// arrival_radius_m = 0.05       # default 0.05
/// kp = 1.0                      # 1/s: heading rate per heading error (default 1)
/// ki = 0.2                      # 1/s^2 (default 0.2)
/// rate_hz = 50                  # controller rate (default 50)
/// max_offset_deg = 15           # |psi| clamp and the turn map's range (default 15)
/// max_time_s = 120              # default 120
/// # turn_sense = "clockwise"    # optional: checked against the measured turn map
/// ```
///
/// Before the run the turn map of the scenario's robot, substrate and gait is measured
/// (`nereis_control::TurnMap::probe` at its defaults, psi up to `max_offset_deg`: 25 short
/// open-loop runs of 3 cycles), and the heading controller inverts it: on fine sand the turn of
/// the turning gait reverses between small and large psi.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ControlSpec {
    /// `heading` or `waypoints` (default heading).
    #[serde(default)]
    pub kind: ControlKind,
    /// Proportional gain (1/s: rad/s of commanded heading rate per rad of heading error, 0 to
    /// 100; default 1).
    #[serde(default = "default_kp")]
    pub kp: f64,
    /// Integral gain (1/s^2, 0 to 100; default 0.2).
    #[serde(default = "default_ki")]
    pub ki: f64,
    /// Controller rate (Hz, from `1 / max_time_s` (one tick in the run) up to 1000; default 50).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Target heading (deg, CCW from +x; kind heading only, required there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_heading_deg: Option<f64>,
    /// Waypoints `[[x, y], ...]` (m, world frame; kind waypoints only, 1 to 1000).
    #[serde(
        default,
        skip_serializing_if = "Vec::is_empty",
        deserialize_with = "crate::fixed::vec_of_arrays"
    )]
    pub waypoints: Vec<[f64; 2]>,
    /// Arrival radius (m, above 0 up to 100; default 0.05).
    #[serde(default = "default_radius")]
    pub arrival_radius_m: f64,
    /// Clamp of the offset psi and the range of the measured turn map (deg, above 0 up to 90;
    /// default 15).
    #[serde(default = "default_max_offset")]
    pub max_offset_deg: f64,
    /// End of the run if not done (s, above 0 up to 1e5; default 120).
    #[serde(default = "default_max_time")]
    pub max_time_s: f64,
    /// Which way `+psi` turns at the largest offsets (optional; default: as measured). When
    /// given, the run stops with an error if the measured turn map says otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turn_sense: Option<TurnSenseName>,
}

impl Default for ControlSpec {
    fn default() -> Self {
        Self {
            kind: ControlKind::Heading,
            kp: default_kp(),
            ki: default_ki(),
            rate_hz: default_rate(),
            target_heading_deg: Some(0.0),
            waypoints: Vec::new(),
            arrival_radius_m: default_radius(),
            max_offset_deg: default_max_offset(),
            max_time_s: default_max_time(),
            turn_sense: None,
        }
    }
}

fn range(key: &str, x: f64, lo: f64, lo_open: bool, hi: f64) -> Result<(), MetricsError> {
    let ok = x.is_finite() && (if lo_open { x > lo } else { x >= lo }) && x <= hi;
    if ok {
        Ok(())
    } else {
        Err(MetricsError::OutOfRange {
            key: key.to_owned(),
            value: format!("{x}"),
            expected: format!(
                "a number {} {lo} and at most {hi}",
                if lo_open { "above" } else { "from" }
            ),
        })
    }
}

fn conflict(key: &str, message: &str) -> MetricsError {
    MetricsError::Conflict {
        key: key.to_owned(),
        message: message.to_owned(),
    }
}

impl ControlSpec {
    /// Checks every range and the kind's fields; errors name the dotted key.
    ///
    /// # Errors
    /// [`MetricsError::OutOfRange`], [`MetricsError::Conflict`].
    pub fn validate(&self) -> Result<(), MetricsError> {
        range("control.kp", self.kp, 0.0, false, 100.0)?;
        range("control.ki", self.ki, 0.0, false, 100.0)?;
        range("control.rate_hz", self.rate_hz, 0.0, true, 1000.0)?;
        range(
            "control.arrival_radius_m",
            self.arrival_radius_m,
            0.0,
            true,
            100.0,
        )?;
        range(
            "control.max_offset_deg",
            self.max_offset_deg,
            0.0,
            true,
            90.0,
        )?;
        range("control.max_time_s", self.max_time_s, 0.0, true, 1e5)?;
        // The controller acts once a tick: a rate below one tick in the whole run never acts.
        if self.rate_hz * self.max_time_s < 1.0 {
            return Err(MetricsError::OutOfRange {
                key: "control.rate_hz".to_owned(),
                value: format!("{}", self.rate_hz),
                expected: format!(
                    "at least one tick in the run: a rate of at least 1 / control.max_time_s = \
                     {} Hz",
                    1.0 / self.max_time_s
                ),
            });
        }
        match self.kind {
            ControlKind::Heading => {
                if !self.waypoints.is_empty() {
                    return Err(conflict(
                        "control.waypoints",
                        "not a parameter of kind = \"heading\" (only of kind = \"waypoints\")",
                    ));
                }
                let Some(h) = self.target_heading_deg else {
                    return Err(conflict(
                        "control.target_heading_deg",
                        "missing: kind = \"heading\" needs a target heading (deg)",
                    ));
                };
                range("control.target_heading_deg", h, -1e4, false, 1e4)?;
            }
            ControlKind::Waypoints => {
                if self.target_heading_deg.is_some() {
                    return Err(conflict(
                        "control.target_heading_deg",
                        "not a parameter of kind = \"waypoints\" (only of kind = \"heading\")",
                    ));
                }
                if self.waypoints.is_empty() || self.waypoints.len() > MAX_WAYPOINTS {
                    return Err(MetricsError::OutOfRange {
                        key: "control.waypoints".into(),
                        value: format!("{} points", self.waypoints.len()),
                        expected: format!("1 to {MAX_WAYPOINTS} points [x, y] (m)"),
                    });
                }
                for (i, [x, y]) in self.waypoints.iter().enumerate() {
                    for (c, v) in [("x", x), ("y", y)] {
                        range(
                            &format!("control.waypoints[{i}].{c}"),
                            *v,
                            -MAX_WAYPOINT_M,
                            false,
                            MAX_WAYPOINT_M,
                        )?;
                    }
                }
            }
        }
        Ok(())
    }
}

fn default_gain() -> f64 {
    20.0
}
fn default_substep() -> f64 {
    1e-3
}

/// `[gait.cpg]`: the constants of `[gait] kind = "cpg"` (the coupled-oscillator pattern
/// generator `gaits::Cpg`, whose steady state is the turning gait (6) with the `[gait]`
/// amplitude, frequency, phase lag and offset). All optional.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CpgSpec {
    /// Phase coupling weight between neighbours (1/s, above 0 up to 1e4; default 20).
    #[serde(default = "default_gain")]
    pub coupling_per_s: f64,
    /// Amplitude convergence gain (1/s, above 0 up to 1e4; default 20).
    #[serde(default = "default_gain")]
    pub amplitude_gain_per_s: f64,
    /// Offset convergence gain (1/s, above 0 up to 1e4; default 20).
    #[serde(default = "default_gain")]
    pub offset_gain_per_s: f64,
    /// Blend window of commands (s, above 0 up to 1e3; default half a period).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blend_s: Option<f64>,
    /// Largest RK4 sub-step (s, 1e-6 to 0.1; default 1e-3).
    #[serde(default = "default_substep")]
    pub max_substep_s: f64,
    /// Start at the steady state (the travelling wave from `t = 0`) instead of straight and at
    /// rest (default false).
    #[serde(default)]
    pub start_steady: bool,
}

impl Default for CpgSpec {
    fn default() -> Self {
        Self {
            coupling_per_s: default_gain(),
            amplitude_gain_per_s: default_gain(),
            offset_gain_per_s: default_gain(),
            blend_s: None,
            max_substep_s: default_substep(),
            start_steady: false,
        }
    }
}

impl CpgSpec {
    /// Checks every range; errors name the dotted key.
    ///
    /// # Errors
    /// [`MetricsError::OutOfRange`].
    pub fn validate(&self) -> Result<(), MetricsError> {
        range(
            "gait.cpg.coupling_per_s",
            self.coupling_per_s,
            0.0,
            true,
            1e4,
        )?;
        range(
            "gait.cpg.amplitude_gain_per_s",
            self.amplitude_gain_per_s,
            0.0,
            true,
            1e4,
        )?;
        range(
            "gait.cpg.offset_gain_per_s",
            self.offset_gain_per_s,
            0.0,
            true,
            1e4,
        )?;
        if let Some(b) = self.blend_s {
            range("gait.cpg.blend_s", b, 0.0, true, 1e3)?;
        }
        range(
            "gait.cpg.max_substep_s",
            self.max_substep_s,
            1e-6,
            false,
            0.1,
        )
    }

    /// The `gaits` constants.
    pub fn params(&self) -> gaits::CpgParams {
        gaits::CpgParams {
            coupling_per_s: self.coupling_per_s,
            amplitude_gain_per_s: self.amplitude_gain_per_s,
            offset_gain_per_s: self.offset_gain_per_s,
            max_substep_s: self.max_substep_s,
            blend_s: self.blend_s,
        }
    }
}
