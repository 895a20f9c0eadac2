//! Per-channel calibration: joint angle (rad) to servo pulse (us) and back.
//!
//! `pulse_us = neutral_us + direction * us_per_rad * angle_rad`, checked against the channel's
//! pulse limits `[min_us, max_us]`. An angle outside the limits is an error, or (with
//! [`LimitPolicy::Saturate`]) a saturation that is reported; it is never clipped silently.

/// Most joints one calibration holds (saturation reports are a 64-bit mask).
pub const MAX_JOINTS: usize = 64;

/// Why a calibration or a conversion failed.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A calibration parameter is unusable.
    #[error("calibration parameter {name} = {value} is invalid: {why}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is required.
        why: &'static str,
    },
    /// Two joints map to the same channel.
    #[error("joints {first} and {second} both map to channel {channel}")]
    DuplicateChannel {
        /// The channel.
        channel: u8,
        /// The first joint using it.
        first: usize,
        /// The second joint using it.
        second: usize,
    },
    /// More joints than [`MAX_JOINTS`], or none.
    #[error("a calibration needs 1..={max} joints, got {joints}")]
    JointCount {
        /// Joints given.
        joints: usize,
        /// The maximum.
        max: usize,
    },
    /// A slice has the wrong length.
    #[error("expected {expected} values (one per joint), got {actual}")]
    LengthMismatch {
        /// Joints in the calibration.
        expected: usize,
        /// Length given.
        actual: usize,
    },
    /// An angle is NaN or infinite.
    #[error("joint {joint}: angle {angle_rad} rad is not finite")]
    NotFinite {
        /// Joint index.
        joint: usize,
        /// The angle.
        angle_rad: f64,
    },
    /// An angle lies outside the channel's limits (with [`LimitPolicy::Reject`]).
    #[error("joint {joint}: angle {angle_rad} rad is outside its limits {min_rad}..={max_rad} rad")]
    AngleOutOfRange {
        /// Joint index.
        joint: usize,
        /// The angle.
        angle_rad: f64,
        /// Smallest reachable angle.
        min_rad: f64,
        /// Largest reachable angle.
        max_rad: f64,
    },
}

/// Which way a servo turns for a positive joint angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Direction {
    /// A positive angle lengthens the pulse (default).
    #[default]
    Forward,
    /// A positive angle shortens the pulse.
    Reversed,
}

impl Direction {
    /// `+1.0` or `-1.0`.
    pub const fn sign(self) -> f64 {
        match self {
            Self::Forward => 1.0,
            Self::Reversed => -1.0,
        }
    }
}

/// What to do with an angle outside a channel's limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum LimitPolicy {
    /// Return [`CalibrationError::AngleOutOfRange`] (default: nothing moves unexpectedly).
    #[default]
    Reject,
    /// Send the nearest limit and report the joint in [`Saturation`].
    Saturate,
}

/// The joints that were saturated while converting one frame.
///
/// # Example
/// ```
/// use protocol_pololu::calibration::Saturation;
/// let s = Saturation::NONE;
/// assert!(s.is_empty());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Saturation {
    mask: u64,
}

impl Saturation {
    /// No joint saturated.
    pub const NONE: Self = Self { mask: 0 };

    /// Whether no joint saturated.
    pub const fn is_empty(self) -> bool {
        self.mask == 0
    }

    /// Number of saturated joints.
    pub const fn count(self) -> u32 {
        self.mask.count_ones()
    }

    /// Whether `joint` saturated.
    pub const fn contains(self, joint: usize) -> bool {
        joint < 64 && self.mask & (1 << joint) != 0
    }

    /// The saturated joints, ascending.
    pub fn joints(self) -> impl Iterator<Item = usize> {
        (0..64).filter(move |&j| self.contains(j))
    }

    pub(crate) fn insert(&mut self, joint: usize) {
        if joint < 64 {
            self.mask |= 1 << joint;
        }
    }
}

/// One servo channel's calibration.
///
/// # Example
/// ```
/// use protocol_pololu::calibration::{ChannelCalibration, Direction};
/// let c = ChannelCalibration::new(1500.0, 600.0, Direction::Reversed, 1000.0, 2000.0).unwrap();
/// assert_eq!(c.pulse_us(0.5), 1200.0);
/// assert_eq!(c.angle_rad(1200.0), 0.5);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelCalibration {
    neutral_us: f64,
    us_per_rad: f64,
    direction: Direction,
    min_us: f64,
    max_us: f64,
}

impl ChannelCalibration {
    /// A channel whose joint angle 0 is the pulse `neutral_us`, with `us_per_rad` (> 0)
    /// microseconds of pulse per radian, turning in `direction`, and pulses limited to
    /// `min_us..=max_us` (0 < min < max, neutral inside).
    ///
    /// # Errors
    /// [`CalibrationError::InvalidParameter`] if a value is not finite or breaks the ordering.
    pub fn new(
        neutral_us: f64,
        us_per_rad: f64,
        direction: Direction,
        min_us: f64,
        max_us: f64,
    ) -> Result<Self, CalibrationError> {
        let invalid = |name, value, why| CalibrationError::InvalidParameter { name, value, why };
        for (name, v) in [
            ("neutral_us", neutral_us),
            ("us_per_rad", us_per_rad),
            ("min_us", min_us),
            ("max_us", max_us),
        ] {
            if !v.is_finite() {
                return Err(invalid(name, v, "must be finite"));
            }
        }
        if us_per_rad <= 0.0 {
            return Err(invalid("us_per_rad", us_per_rad, "must be > 0"));
        }
        if min_us <= 0.0 {
            return Err(invalid(
                "min_us",
                min_us,
                "must be > 0 (a pulse of 0 means off)",
            ));
        }
        if max_us <= min_us {
            return Err(invalid("max_us", max_us, "must exceed min_us"));
        }
        if neutral_us < min_us || neutral_us > max_us {
            return Err(invalid(
                "neutral_us",
                neutral_us,
                "must lie in min_us..=max_us",
            ));
        }
        Ok(Self {
            neutral_us,
            us_per_rad,
            direction,
            min_us,
            max_us,
        })
    }

    /// A typical hobby servo on a Maestro with factory settings: neutral 1500 us,
    /// 2000/pi us per rad (1000 us per 90 degrees), forward, limits 992-2000 us (the Maestro's
    /// default Min/Max, so the device never clamps what this calibration allows).
    pub fn hobby_servo() -> Self {
        Self {
            neutral_us: 1500.0,
            us_per_rad: 2000.0 / core::f64::consts::PI,
            direction: Direction::Forward,
            min_us: 992.0,
            max_us: 2000.0,
        }
    }

    /// Pulse at joint angle 0, in us.
    pub fn neutral_us(&self) -> f64 {
        self.neutral_us
    }

    /// Microseconds of pulse per radian (> 0).
    pub fn us_per_rad(&self) -> f64 {
        self.us_per_rad
    }

    /// Turning direction.
    pub fn direction(&self) -> Direction {
        self.direction
    }

    /// Pulse limits `(min_us, max_us)`.
    pub fn limits_us(&self) -> (f64, f64) {
        (self.min_us, self.max_us)
    }

    /// Reachable joint angles `(min_rad, max_rad)`.
    pub fn limits_rad(&self) -> (f64, f64) {
        let a = self.angle_rad(self.min_us);
        let b = self.angle_rad(self.max_us);
        (a.min(b), a.max(b))
    }

    /// Pulse for `angle_rad`, in us, without limit checks.
    pub fn pulse_us(&self, angle_rad: f64) -> f64 {
        self.neutral_us + self.direction.sign() * self.us_per_rad * angle_rad
    }

    /// Joint angle for a pulse, in rad.
    pub fn angle_rad(&self, pulse_us: f64) -> f64 {
        (pulse_us - self.neutral_us) / (self.direction.sign() * self.us_per_rad)
    }

    /// Angle change of one pulse step of `step_us` (0.25 us on the Maestro, 0.5 us on the old
    /// controllers), in rad.
    pub fn quantisation_rad(&self, step_us: f64) -> f64 {
        step_us / self.us_per_rad
    }
}

/// One joint: its channel and calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointChannel {
    /// Output channel (Maestro channel or old-controller servo number).
    pub channel: u8,
    /// The channel's calibration.
    pub calibration: ChannelCalibration,
}

/// The map from joint index (0-based: joint i of the paper is index i - 1) to channel, with
/// each channel's calibration.
///
/// # Example
/// ```
/// use protocol_pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
/// let cal = Calibration::uniform(3, 0, ChannelCalibration::hobby_servo()).unwrap();
/// let mut qus = [0u16; 3];
/// let sat = cal.to_quarter_us(&[0.0, 0.1, -0.1], &mut qus, LimitPolicy::Reject).unwrap();
/// assert!(sat.is_empty());
/// assert_eq!(qus[0], 6000); // 1500 us
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    joints: Vec<JointChannel>,
    consecutive: bool,
}

impl Calibration {
    /// A calibration of `joints` (1-64 of them, distinct channels).
    ///
    /// # Errors
    /// [`CalibrationError::JointCount`] or [`CalibrationError::DuplicateChannel`].
    pub fn new(joints: Vec<JointChannel>) -> Result<Self, CalibrationError> {
        if joints.is_empty() || joints.len() > MAX_JOINTS {
            return Err(CalibrationError::JointCount {
                joints: joints.len(),
                max: MAX_JOINTS,
            });
        }
        for (i, a) in joints.iter().enumerate() {
            if let Some(j) = joints[..i].iter().position(|b| b.channel == a.channel) {
                return Err(CalibrationError::DuplicateChannel {
                    channel: a.channel,
                    first: j,
                    second: i,
                });
            }
        }
        let consecutive = joints
            .windows(2)
            .all(|w| u16::from(w[0].channel) + 1 == u16::from(w[1].channel));
        Ok(Self {
            joints,
            consecutive,
        })
    }

    /// `joint_count` joints on channels `first_channel ..`, all with `calibration`.
    ///
    /// # Errors
    /// As [`Calibration::new`]; also [`CalibrationError::JointCount`] if the channels would
    /// pass 255.
    pub fn uniform(
        joint_count: usize,
        first_channel: u8,
        calibration: ChannelCalibration,
    ) -> Result<Self, CalibrationError> {
        if joint_count == 0
            || joint_count > MAX_JOINTS
            || usize::from(first_channel) + joint_count > 256
        {
            return Err(CalibrationError::JointCount {
                joints: joint_count,
                max: MAX_JOINTS.min(256 - usize::from(first_channel)),
            });
        }
        Self::new(
            (0..joint_count)
                .map(|j| JointChannel {
                    channel: first_channel + j as u8,
                    calibration,
                })
                .collect(),
        )
    }

    /// Number of joints.
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// The joints, in joint order.
    pub fn joints(&self) -> &[JointChannel] {
        &self.joints
    }

    /// The first channel if the channels are consecutive and ascending in joint order (so one
    /// Set Multiple Targets command carries a whole frame).
    pub fn consecutive_from(&self) -> Option<u8> {
        self.consecutive.then(|| self.joints[0].channel)
    }

    /// Pulse in us for `angle_rad` on `joint`, applying `policy`; the flag says whether it
    /// saturated.
    ///
    /// # Errors
    /// [`CalibrationError::NotFinite`], [`CalibrationError::AngleOutOfRange`] (with
    /// [`LimitPolicy::Reject`]), [`CalibrationError::LengthMismatch`] if `joint` does not exist.
    pub fn pulse_us(
        &self,
        joint: usize,
        angle_rad: f64,
        policy: LimitPolicy,
    ) -> Result<(f64, bool), CalibrationError> {
        let c = &self
            .joints
            .get(joint)
            .ok_or(CalibrationError::LengthMismatch {
                expected: self.joints.len(),
                actual: joint.saturating_add(1),
            })?
            .calibration;
        if !angle_rad.is_finite() {
            return Err(CalibrationError::NotFinite { joint, angle_rad });
        }
        let p = c.pulse_us(angle_rad);
        if p >= c.min_us && p <= c.max_us {
            return Ok((p, false));
        }
        match policy {
            LimitPolicy::Saturate => Ok((p.clamp(c.min_us, c.max_us), true)),
            LimitPolicy::Reject => {
                let (min_rad, max_rad) = c.limits_rad();
                Err(CalibrationError::AngleOutOfRange {
                    joint,
                    angle_rad,
                    min_rad,
                    max_rad,
                })
            }
        }
    }

    /// Converts a frame of joint angles (rad) to pulses quantised to `1 / units_per_us` us
    /// (4 for the Maestro's quarter-us, 2 for the old controllers' half-us), rounding to
    /// nearest. `out` and `angles` must both have one entry per joint. Allocates nothing.
    ///
    /// # Errors
    /// [`CalibrationError::LengthMismatch`], [`CalibrationError::NotFinite`],
    /// [`CalibrationError::AngleOutOfRange`].
    pub fn to_units(
        &self,
        angles: &[f64],
        units_per_us: f64,
        out: &mut [u16],
        policy: LimitPolicy,
    ) -> Result<Saturation, CalibrationError> {
        self.check_len(angles.len())?;
        self.check_len(out.len())?;
        let mut sat = Saturation::NONE;
        for (j, (&a, o)) in angles.iter().zip(out.iter_mut()).enumerate() {
            let (p, s) = self.pulse_us(j, a, policy)?;
            if s {
                sat.insert(j);
            }
            *o = quantise(p, units_per_us);
        }
        Ok(sat)
    }

    /// [`to_units`](Self::to_units) in the Maestro's quarter-us.
    ///
    /// # Errors
    /// As [`Calibration::to_units`].
    pub fn to_quarter_us(
        &self,
        angles: &[f64],
        out: &mut [u16],
        policy: LimitPolicy,
    ) -> Result<Saturation, CalibrationError> {
        self.to_units(angles, 4.0, out, policy)
    }

    /// Joint angles (rad) from pulses in `1 / units_per_us` us: the inverse of
    /// [`to_units`](Self::to_units) up to one quantisation step.
    ///
    /// # Errors
    /// [`CalibrationError::LengthMismatch`].
    pub fn angles_from_units(
        &self,
        units: &[u16],
        units_per_us: f64,
        angles: &mut [f64],
    ) -> Result<(), CalibrationError> {
        self.check_len(units.len())?;
        self.check_len(angles.len())?;
        for ((j, &u), a) in self.joints.iter().zip(units).zip(angles.iter_mut()) {
            *a = j.calibration.angle_rad(f64::from(u) / units_per_us);
        }
        Ok(())
    }

    fn check_len(&self, actual: usize) -> Result<(), CalibrationError> {
        if actual == self.joints.len() {
            Ok(())
        } else {
            Err(CalibrationError::LengthMismatch {
                expected: self.joints.len(),
                actual,
            })
        }
    }
}

/// Rounds a pulse (us) to the nearest unit; the pulse is finite and positive (checked by the
/// calibration), and the cast saturates at the `u16` range.
#[inline]
pub(crate) fn quantise(pulse_us: f64, units_per_us: f64) -> u16 {
    (pulse_us * units_per_us).round() as u16
}
