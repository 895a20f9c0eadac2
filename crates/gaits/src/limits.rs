//! Joint limits and checks against them.

use core::f64::consts::{FRAC_PI_2, TAU};

use crate::error::{finite, positive};
use crate::{GaitError, LimitKind, PaperGait, Serpenoid, ShapeTrajectory};

/// Largest number of sample times [`check_limits`] accepts (`(t_end - t_start) / dt`).
pub const MAX_LIMIT_SAMPLES: f64 = 1e9;

/// Limits of one joint: angle range (rad) and peak speed (rad/s). Infinite values mean
/// "no limit". Valid when no field is NaN, `angle_min <= angle_max` and `velocity_max >= 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct JointLimits {
    /// Lowest allowed angle (rad).
    pub angle_min: f64,
    /// Highest allowed angle (rad).
    pub angle_max: f64,
    /// Highest allowed speed `|phi'|` (rad/s).
    pub velocity_max: f64,
}

impl JointLimits {
    /// Limits `[-angle_max, angle_max]` (rad) and `|phi'| <= velocity_max` (rad/s).
    ///
    /// # Example
    /// ```
    /// let servo = gaits::JointLimits::symmetric(90f64.to_radians(), 6.0);
    /// assert_eq!(servo.angle_min, -servo.angle_max);
    /// ```
    pub fn symmetric(angle_max: f64, velocity_max: f64) -> Self {
        Self {
            angle_min: -angle_max,
            angle_max,
            velocity_max,
        }
    }

    /// No limits at all (infinite range and speed).
    pub fn unlimited() -> Self {
        Self::symmetric(f64::INFINITY, f64::INFINITY)
    }

    fn validate(&self, joint: usize) -> Result<(), GaitError> {
        let reason =
            if self.angle_min.is_nan() || self.angle_max.is_nan() || self.velocity_max.is_nan() {
                "a limit is NaN"
            } else if self.angle_min > self.angle_max {
                "angle_min > angle_max"
            } else if self.velocity_max < 0.0 {
                "velocity_max < 0"
            } else {
                return Ok(());
            };
        Err(GaitError::InvalidLimits { joint, reason })
    }

    /// The first limit `(angle, velocity)` breaks, in the order min angle, max angle, speed.
    fn violation(&self, angle: f64, velocity: f64) -> Option<(f64, f64, LimitKind)> {
        if angle < self.angle_min {
            Some((angle, self.angle_min, LimitKind::AngleBelowMin))
        } else if angle > self.angle_max {
            Some((angle, self.angle_max, LimitKind::AngleAboveMax))
        } else if velocity.abs() > self.velocity_max {
            Some((velocity, self.velocity_max, LimitKind::Velocity))
        } else {
            None
        }
    }
}

fn validate_all(limits: &[JointLimits], joints: usize) -> Result<(), GaitError> {
    if limits.len() != joints {
        return Err(GaitError::ParameterLength {
            name: "limits",
            expected: joints,
            found: limits.len(),
        });
    }
    limits
        .iter()
        .enumerate()
        .try_for_each(|(j, l)| l.validate(j))
}

/// Checks `trajectory` against per-joint `limits` (one per joint) at the times
/// `t_start + k dt` (`k = 0, 1, ...`) up to `t_end`, and at `t_end` itself, returning the
/// **first** violation in time (lowest joint slot first at equal times) as
/// [`GaitError::LimitViolation`]. Nothing is clipped.
///
/// What it guarantees: the limits hold at every sample time. Between samples, an angle can
/// exceed the sampled values by at most `dt² max|phi''| / 8` and a velocity by at most
/// `dt² max|phi'''| / 8` (the error bound of linear interpolation), so tighten the limits by
/// those margins for a guarantee over the whole interval. For a sinusoidal gait use the exact
/// check instead ([`Serpenoid::check_limits_exact`], [`PaperGait::check_limits_exact`]; the
/// bounds are `|phi| <= A + |psi|`, `|phi'| <= 2 pi f A`).
///
/// Allocates three buffers of `joint_count()` once.
///
/// # Errors
/// [`GaitError::ParameterLength`], [`GaitError::InvalidLimits`], [`GaitError::NonFinite`],
/// [`GaitError::NonPositive`] (for `dt`), [`GaitError::InvalidTimeRange`] if
/// `t_end < t_start` or the interval holds more than [`MAX_LIMIT_SAMPLES`] steps; errors of the
/// trajectory; and the violation found.
///
/// # Example
/// ```
/// use gaits::{GaitError, JointLimits, LimitKind, PaperGait, check_limits};
/// let gait = PaperGait::turning_deg(11, 30.0, 1.0, 0.57, 10.0)?;
/// let tight = vec![JointLimits::symmetric(35f64.to_radians(), 10.0); 10];
/// match check_limits(&gait, &tight, 0.0, 1.0, 1e-3) {
///     Err(GaitError::LimitViolation { kind, .. }) => assert_eq!(kind, LimitKind::AngleAboveMax),
///     other => panic!("expected a violation, got {other:?}"),
/// }
/// # Ok::<(), gaits::GaitError>(())
/// ```
pub fn check_limits<T: ShapeTrajectory + ?Sized>(
    trajectory: &T,
    limits: &[JointLimits],
    t_start: f64,
    t_end: f64,
    dt: f64,
) -> Result<(), GaitError> {
    let n = trajectory.joint_count();
    validate_all(limits, n)?;
    finite("t_start", t_start)?;
    finite("t_end", t_end)?;
    positive("dt", dt)?;
    let steps = ((t_end - t_start) / dt).floor();
    if !(0.0..=MAX_LIMIT_SAMPLES).contains(&steps) {
        return Err(GaitError::InvalidTimeRange {
            start: t_start,
            end: t_end,
        });
    }
    let (mut p, mut v, mut a) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let steps = steps as u64;
    let check = |t: f64, p: &mut [f64], v: &mut [f64], a: &mut [f64]| -> Result<(), GaitError> {
        trajectory.evaluate(t, p, v, a)?;
        for (joint, l) in limits.iter().enumerate() {
            if let Some((value, limit, kind)) = l.violation(p[joint], v[joint]) {
                return Err(GaitError::LimitViolation {
                    joint,
                    time: t,
                    value,
                    limit,
                    kind,
                });
            }
        }
        Ok(())
    };
    for k in 0..=steps {
        check(t_start + k as f64 * dt, &mut p, &mut v, &mut a)?;
    }
    if t_start + steps as f64 * dt < t_end {
        check(t_end, &mut p, &mut v, &mut a)?;
    }
    Ok(())
}

impl Serpenoid {
    /// Checks the wave against `limits` exactly, over all time: joint `k` spans exactly
    /// `[o_k - a_k, o_k + a_k]` and reaches speed `2 pi f a_k`. Reports the violation of the
    /// lowest joint slot (min angle, then max angle, then speed), with `time` the first instant
    /// in `[0, 1/f)` at which the offending extreme is attained.
    ///
    /// # Errors
    /// [`GaitError::ParameterLength`], [`GaitError::InvalidLimits`], or the violation.
    pub fn check_limits_exact(&self, limits: &[JointLimits]) -> Result<(), GaitError> {
        validate_all(limits, self.joint_count())?;
        let f = self.frequency_hz();
        // First t in [0, T) with 2 pi f t + p = target (mod 2 pi).
        let when = |target: f64, p: f64| (target - p).rem_euclid(TAU) / (TAU * f);
        for (joint, l) in limits.iter().enumerate() {
            let (a, p, o) = (
                self.amplitudes_rad()[joint],
                self.phases_rad()[joint],
                self.offsets_rad()[joint],
            );
            let (lo, hi, speed) = (o - a, o + a, TAU * f * a);
            let found = if lo < l.angle_min {
                Some((
                    when(3.0 * FRAC_PI_2, p),
                    lo,
                    l.angle_min,
                    LimitKind::AngleBelowMin,
                ))
            } else if hi > l.angle_max {
                Some((
                    when(FRAC_PI_2, p),
                    hi,
                    l.angle_max,
                    LimitKind::AngleAboveMax,
                ))
            } else if speed > l.velocity_max {
                Some((when(0.0, p), speed, l.velocity_max, LimitKind::Velocity))
            } else {
                None
            };
            if let Some((time, value, limit, kind)) = found {
                return Err(GaitError::LimitViolation {
                    joint,
                    time,
                    value,
                    limit,
                    kind,
                });
            }
        }
        Ok(())
    }
}

impl PaperGait {
    /// Exact check over all time (see [`Serpenoid::check_limits_exact`]); every joint spans
    /// `psi_i ± A` and reaches speed `2 pi f A`.
    ///
    /// # Errors
    /// As [`Serpenoid::check_limits_exact`].
    pub fn check_limits_exact(&self, limits: &[JointLimits]) -> Result<(), GaitError> {
        self.as_serpenoid().check_limits_exact(limits)
    }
}
