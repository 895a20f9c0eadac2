//! Frames: one set of joint angles turned into the bytes for one protocol, and a decoder that
//! turns such bytes (a capture) back into joint angles through a device model.

use crate::calibration::{Calibration, CalibrationError, LimitPolicy, Saturation, quantise};
use crate::device::maestro::{
    ChannelSettings, MaestroEvent, MaestroModel, MaestroModelKind, MaestroSettings,
};
use crate::device::ssc::{SscBoard, SscEvent, SscMode, SscModel, SscSettings};
use crate::error::EncodeError;
use crate::maestro::{
    Addressing, Framing, MAX_CHANNELS, MAX_DEVICE_NUMBER, MaestroCommand, code, write_header,
};
use crate::ssc::{SSC_DEVICE_ID, SSC_MAX_SERVO, SSC_START, SscCommand};
use crate::wire::{MAX_14BIT, Writer, split_14bit_low_first, split_high_first};

/// Which commands carry a frame.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameProtocol {
    /// One Maestro Set Multiple Targets per frame (Mini Maestro; channels consecutive in
    /// joint order): `3 + 2 n` bytes compact.
    MaestroMultipleTargets(Framing),
    /// One Maestro Set Target per joint, in joint order (every Maestro): `4 n` bytes compact.
    MaestroSetTarget(Framing),
    /// Old controllers in Pololu mode: one absolute-position command (4) per joint, in joint
    /// order, 0.5 us resolution: `6 n` bytes. The paper's Serial 16-Servo Controller.
    SscAbsolute,
}

impl FrameProtocol {
    /// Pulse units per microsecond: 4 (Maestro) or 2 (old controllers).
    pub const fn units_per_us(&self) -> f64 {
        match self {
            Self::SscAbsolute => 2.0,
            _ => 4.0,
        }
    }

    /// One pulse step in us: 0.25 (Maestro) or 0.5 (old controllers).
    pub const fn step_us(&self) -> f64 {
        1.0 / self.units_per_us()
    }

    /// Pulse range the protocol can carry, in us.
    const fn pulse_range_us(&self) -> (f64, f64) {
        match self {
            // 0 means "off"; the 14-bit maximum is 16383 quarter-us.
            Self::MaestroMultipleTargets(_) | Self::MaestroSetTarget(_) => {
                (0.25, MAX_14BIT as f64 / 4.0)
            }
            Self::SscAbsolute => (250.0, 2750.0),
        }
    }
}

impl FrameProtocol {
    /// The protocol names [`FromStr`](core::str::FromStr) accepts, one spelling each, in the
    /// order of [`FrameProtocol::named`]:
    ///
    /// | name | protocol |
    /// |---|---|
    /// | `maestro-compact` | Set Multiple Targets, compact framing (Mini Maestro 12/18/24) |
    /// | `maestro-pololu` | Set Multiple Targets, Pololu framing, device 12 (change it with [`with_device_number`](Self::with_device_number)) |
    /// | `maestro-set-target` | one Set Target per joint, compact framing (every Maestro) |
    /// | `ssc` | old controllers, Pololu mode, absolute positions (the paper's Serial 16-Servo Controller) |
    pub const NAMES: [&'static str; 4] = [
        "maestro-compact",
        "maestro-pololu",
        "maestro-set-target",
        "ssc",
    ];

    /// The protocols of [`NAMES`](Self::NAMES), in the same order.
    pub const fn named() -> [Self; 4] {
        [
            Self::MaestroMultipleTargets(Framing::COMPACT),
            Self::MaestroMultipleTargets(Framing::pololu(crate::maestro::DEFAULT_DEVICE_NUMBER)),
            Self::MaestroSetTarget(Framing::COMPACT),
            Self::SscAbsolute,
        ]
    }

    /// The name of this protocol, if it has one (a Pololu framing with another device number
    /// than 12 is still `maestro-pololu`; CRC framings and Set Target with Pololu framing have
    /// no name).
    pub fn name(&self) -> Option<&'static str> {
        let plain = match *self {
            Self::MaestroMultipleTargets(Framing {
                addressing: Addressing::Pololu { .. },
                crc: false,
            }) => Self::named()[1],
            other => other,
        };
        Self::named()
            .iter()
            .position(|p| *p == plain)
            .map(|i| Self::NAMES[i])
    }

    /// The same protocol addressed to Pololu-protocol device `device` (0-127); compact
    /// framings and the old controllers are returned unchanged.
    pub const fn with_device_number(self, device: u8) -> Self {
        match self {
            Self::MaestroMultipleTargets(Framing {
                addressing: Addressing::Pololu { .. },
                crc,
            }) => Self::MaestroMultipleTargets(Framing::pololu(device).with_crc(crc)),
            Self::MaestroSetTarget(Framing {
                addressing: Addressing::Pololu { .. },
                crc,
            }) => Self::MaestroSetTarget(Framing::pololu(device).with_crc(crc)),
            other => other,
        }
    }
}

/// A protocol name that is not one of [`FrameProtocol::NAMES`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown protocol {name:?}: expected one of maestro-compact, maestro-pololu, \
     maestro-set-target, ssc"
)]
pub struct UnknownProtocol {
    /// The name given (cut to 64 characters).
    pub name: String,
}

impl core::str::FromStr for FrameProtocol {
    type Err = UnknownProtocol;

    /// Parses one of [`FrameProtocol::NAMES`] (exact, lower case).
    ///
    /// ```
    /// use protocol_pololu::frame::FrameProtocol;
    /// use protocol_pololu::maestro::Framing;
    /// let p: FrameProtocol = "maestro-pololu".parse().unwrap();
    /// assert_eq!(p, FrameProtocol::MaestroMultipleTargets(Framing::pololu(12)));
    /// assert_eq!(p.name(), Some("maestro-pololu"));
    /// assert!("maestro".parse::<FrameProtocol>().is_err());
    /// ```
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::NAMES
            .iter()
            .position(|n| *n == s)
            .map(|i| Self::named()[i])
            .ok_or_else(|| UnknownProtocol {
                name: s.chars().take(64).collect(),
            })
    }
}

impl core::fmt::Display for FrameProtocol {
    /// The [name](FrameProtocol::name), or the debug form for unnamed framings.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.name() {
            Some(n) => f.write_str(n),
            None => write!(f, "{self:?}"),
        }
    }
}

/// Why a frame encoder could not be made or could not encode.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The angles could not be converted.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// The bytes could not be encoded (e.g. the buffer is too small).
    #[error(transparent)]
    Encode(#[from] EncodeError),
    /// Set Multiple Targets needs consecutive ascending channels in joint order.
    #[error("Set Multiple Targets needs consecutive channels in joint order")]
    NotConsecutive,
    /// A joint's channel does not exist in the protocol.
    #[error("joint {joint}: channel {channel} is above the protocol's maximum {max}")]
    ChannelOutOfRange {
        /// Joint index.
        joint: usize,
        /// Its channel.
        channel: u8,
        /// Largest channel the protocol addresses.
        max: u8,
    },
    /// A joint's pulse limits exceed what the protocol can carry.
    #[error(
        "joint {joint}: limits {min_us}..={max_us} us exceed the protocol's {lo_us}..={hi_us} us"
    )]
    LimitsOutsideProtocol {
        /// Joint index.
        joint: usize,
        /// The joint's lower limit.
        min_us: f64,
        /// The joint's upper limit.
        max_us: f64,
        /// The protocol's lowest pulse.
        lo_us: f64,
        /// The protocol's highest pulse.
        hi_us: f64,
    },
    /// The Pololu-protocol device number is above 127.
    #[error("device number {device} is above 127")]
    DeviceNumber {
        /// The device number.
        device: u8,
    },
    /// The capture decoder needs all old-controller servos in one block of 16.
    #[error("servo numbers {first} and {other} are not in one block of 16")]
    ServosSpanBlocks {
        /// The first joint's servo number.
        first: u8,
        /// A servo number in another block.
        other: u8,
    },
}

/// The result of encoding one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameOutput {
    /// Bytes written.
    pub len: usize,
    /// Joints that were saturated (always empty with [`LimitPolicy::Reject`]).
    pub saturation: Saturation,
}

/// Turns joint angles into the bytes of one frame. Allocates nothing per frame.
///
/// # Example
/// ```
/// use protocol_pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
/// use protocol_pololu::frame::{FrameEncoder, FrameProtocol};
/// use protocol_pololu::maestro::Framing;
/// let cal = Calibration::uniform(2, 3, ChannelCalibration::hobby_servo()).unwrap();
/// let enc = FrameEncoder::new(
///     cal,
///     FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
///     LimitPolicy::Reject,
/// )
/// .unwrap();
/// let mut buf = [0u8; 16];
/// let out = enc.encode_frame(&[0.0, 0.0], &mut buf).unwrap();
/// // ch 3 and 4 -> 1500 us
/// assert_eq!(&buf[..out.len], [0x9F, 0x02, 0x03, 0x70, 0x2E, 0x70, 0x2E]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FrameEncoder {
    calibration: Calibration,
    protocol: FrameProtocol,
    policy: LimitPolicy,
}

impl FrameEncoder {
    /// An encoder for `calibration` over `protocol`, handling out-of-limit angles by `policy`.
    ///
    /// # Errors
    /// [`FrameError::NotConsecutive`], [`FrameError::ChannelOutOfRange`] (Maestro channels
    /// 0-23, servo numbers 0-127), [`FrameError::LimitsOutsideProtocol`] (Maestro pulses up
    /// to 4095.75 us, old controllers 250-2750 us), [`FrameError::DeviceNumber`].
    pub fn new(
        calibration: Calibration,
        protocol: FrameProtocol,
        policy: LimitPolicy,
    ) -> Result<Self, FrameError> {
        let max_channel = match protocol {
            FrameProtocol::MaestroMultipleTargets(f) | FrameProtocol::MaestroSetTarget(f) => {
                if let Addressing::Pololu { device } = f.addressing
                    && device > MAX_DEVICE_NUMBER
                {
                    return Err(FrameError::DeviceNumber { device });
                }
                (MAX_CHANNELS - 1) as u8
            }
            FrameProtocol::SscAbsolute => SSC_MAX_SERVO,
        };
        if matches!(protocol, FrameProtocol::MaestroMultipleTargets(_))
            && calibration.consecutive_from().is_none()
        {
            return Err(FrameError::NotConsecutive);
        }
        let (lo_us, hi_us) = protocol.pulse_range_us();
        for (joint, j) in calibration.joints().iter().enumerate() {
            if j.channel > max_channel {
                return Err(FrameError::ChannelOutOfRange {
                    joint,
                    channel: j.channel,
                    max: max_channel,
                });
            }
            let (min_us, max_us) = j.calibration.limits_us();
            if min_us < lo_us || max_us > hi_us {
                return Err(FrameError::LimitsOutsideProtocol {
                    joint,
                    min_us,
                    max_us,
                    lo_us,
                    hi_us,
                });
            }
        }
        Ok(Self {
            calibration,
            protocol,
            policy,
        })
    }

    /// The calibration.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// The protocol.
    pub fn protocol(&self) -> FrameProtocol {
        self.protocol
    }

    /// The limit policy.
    pub fn policy(&self) -> LimitPolicy {
        self.policy
    }

    /// Bytes of every frame (frames have a fixed length).
    pub fn frame_len(&self) -> usize {
        let n = self.calibration.joint_count();
        match self.protocol {
            FrameProtocol::MaestroMultipleTargets(f) => f.overhead() + 2 + 2 * n,
            FrameProtocol::MaestroSetTarget(f) => n * (f.overhead() + 3),
            FrameProtocol::SscAbsolute => 6 * n,
        }
    }

    /// Encodes one frame of joint angles (rad, one per joint) into `buf`.
    ///
    /// # Errors
    /// [`FrameError::Calibration`] for a wrong number of angles, a non-finite angle or (with
    /// [`LimitPolicy::Reject`]) an angle outside its limits; [`FrameError::Encode`] with
    /// [`EncodeError::BufferTooSmall`] if `buf` is shorter than [`frame_len`](Self::frame_len).
    /// On error the contents of `buf` are unspecified.
    pub fn encode_frame(&self, angles: &[f64], buf: &mut [u8]) -> Result<FrameOutput, FrameError> {
        let n = self.calibration.joint_count();
        if angles.len() != n {
            return Err(CalibrationError::LengthMismatch {
                expected: n,
                actual: angles.len(),
            }
            .into());
        }
        let units = self.protocol.units_per_us();
        let mut saturation = Saturation::NONE;
        let mut unit = |joint: usize, angle: f64| -> Result<u16, FrameError> {
            let (p, s) = self.calibration.pulse_us(joint, angle, self.policy)?;
            if s {
                saturation.insert(joint);
            }
            Ok(quantise(p, units))
        };
        let mut w = Writer::new(buf, self.frame_len())?;
        let joints = self.calibration.joints();
        match self.protocol {
            FrameProtocol::MaestroMultipleTargets(f) => {
                write_header(&mut w, f.addressing, code::SET_MULTIPLE_TARGETS);
                w.push(n as u8);
                w.push(joints[0].channel);
                for (j, &a) in angles.iter().enumerate() {
                    w.push2(split_14bit_low_first(unit(j, a)?));
                }
                if f.crc {
                    w.push_crc();
                }
            }
            FrameProtocol::MaestroSetTarget(f) => {
                for (j, (&a, jc)) in angles.iter().zip(joints).enumerate() {
                    let start = w.position();
                    write_header(&mut w, f.addressing, code::SET_TARGET);
                    w.push(jc.channel);
                    w.push2(split_14bit_low_first(unit(j, a)?));
                    if f.crc {
                        w.push_crc_from(start);
                    }
                }
            }
            FrameProtocol::SscAbsolute => {
                for (j, (&a, jc)) in angles.iter().zip(joints).enumerate() {
                    w.push(SSC_START);
                    w.push(SSC_DEVICE_ID);
                    w.push(4);
                    w.push(jc.channel);
                    w.push2(split_high_first(unit(j, a)?));
                }
            }
        }
        Ok(FrameOutput {
            len: w.finish(),
            saturation,
        })
    }

    /// Appends one frame to `out` (a convenience; grows `out` only when it lacks capacity).
    ///
    /// # Errors
    /// As [`FrameEncoder::encode_frame`]; on error `out` is left as it was.
    pub fn encode_frame_vec(
        &self,
        angles: &[f64],
        out: &mut Vec<u8>,
    ) -> Result<Saturation, FrameError> {
        let start = out.len();
        out.resize(start + self.frame_len(), 0);
        match self.encode_frame(angles, &mut out[start..]) {
            Ok(o) => Ok(o.saturation),
            Err(e) => {
                out.truncate(start);
                Err(e)
            }
        }
    }
}

enum Model {
    Maestro(Box<MaestroModel>),
    Ssc { model: Box<SscModel>, base: u8 },
}

/// Turns a byte stream (a capture, or what a port carried) back into frames of joint angles,
/// by feeding it to a device model and reading the targets each time the last joint's channel
/// is written. The round trip of [`FrameEncoder`] up to one quantisation step.
///
/// # Example
/// ```
/// use protocol_pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
/// use protocol_pololu::frame::{CaptureDecoder, FrameEncoder, FrameProtocol};
/// let cal = Calibration::uniform(2, 0, ChannelCalibration::hobby_servo()).unwrap();
/// let enc = FrameEncoder::new(cal.clone(), FrameProtocol::SscAbsolute, LimitPolicy::Reject).unwrap();
/// let mut bytes = Vec::new();
/// enc.encode_frame_vec(&[0.1, -0.2], &mut bytes).unwrap();
/// let frames = CaptureDecoder::decode_all(cal, FrameProtocol::SscAbsolute, &bytes).unwrap();
/// assert_eq!(frames.len(), 1);
/// assert!((frames[0][0] - 0.1).abs() < 0.5 / ChannelCalibration::hobby_servo().us_per_rad());
/// ```
pub struct CaptureDecoder {
    calibration: Calibration,
    protocol: FrameProtocol,
    model: Model,
    units: Vec<u16>,
    angles: Vec<f64>,
    faults: u64,
}

impl core::fmt::Debug for CaptureDecoder {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("CaptureDecoder")
            .field("protocol", &self.protocol)
            .field("joints", &self.calibration.joint_count())
            .field("faults", &self.faults)
            .finish_non_exhaustive()
    }
}

impl CaptureDecoder {
    /// A decoder for frames made by a [`FrameEncoder`] with this calibration and protocol.
    ///
    /// The Maestro model is a Mini Maestro 24 with Min/Max opened to the full 14-bit range
    /// (so it reports what was sent, not what a device would clamp to).
    ///
    /// # Errors
    /// As [`FrameEncoder::new`]; [`FrameError::ServosSpanBlocks`] for old-controller servo
    /// numbers in more than one block of 16.
    pub fn new(calibration: Calibration, protocol: FrameProtocol) -> Result<Self, FrameError> {
        let checked = FrameEncoder::new(calibration, protocol, LimitPolicy::Reject)?;
        let calibration = checked.calibration;
        let model = match protocol {
            FrameProtocol::MaestroMultipleTargets(f) | FrameProtocol::MaestroSetTarget(f) => {
                let mut s = MaestroSettings::factory(MaestroModelKind::Mini24);
                s.crc = f.crc;
                if let Addressing::Pololu { device } = f.addressing {
                    s.device_number = device;
                }
                s.channels = [ChannelSettings {
                    min: 0,
                    max: MAX_14BIT,
                    ..ChannelSettings::default()
                }; MAX_CHANNELS];
                Model::Maestro(Box::new(MaestroModel::new(s)))
            }
            FrameProtocol::SscAbsolute => {
                let first = calibration.joints()[0].channel;
                if let Some(other) = calibration
                    .joints()
                    .iter()
                    .map(|j| j.channel)
                    .find(|&c| c / 16 != first / 16)
                {
                    return Err(FrameError::ServosSpanBlocks { first, other });
                }
                let mut s = SscSettings::new(SscBoard::Servo16, SscMode::Pololu);
                s.block = first / 16;
                Model::Ssc {
                    model: Box::new(SscModel::new(s)),
                    base: s.block * 16,
                }
            }
        };
        let n = calibration.joint_count();
        Ok(Self {
            calibration,
            protocol,
            model,
            units: vec![0; n],
            angles: vec![0.0; n],
            faults: 0,
        })
    }

    /// Protocol errors or faults the device model reported so far.
    pub fn faults(&self) -> u64 {
        self.faults
    }

    /// Feeds bytes; `on_frame` receives the joint angles (rad) of each completed frame.
    pub fn push_slice(&mut self, bytes: &[u8], on_frame: &mut impl FnMut(&[f64])) {
        let Some(last) = self.calibration.joints().last().map(|j| j.channel) else {
            return;
        };
        let units_per_us = self.protocol.units_per_us();
        for &b in bytes {
            let mut complete = false;
            let mut faults = 0u64;
            match &mut self.model {
                Model::Maestro(m) => {
                    m.push(b, &mut |e| match e {
                        MaestroEvent::Executed { command, .. } => match command {
                            MaestroCommand::SetTarget { channel, .. } => {
                                complete |= channel == last;
                            }
                            MaestroCommand::SetMultipleTargets(block) => {
                                let first = block.first_channel();
                                complete |= last >= first
                                    && usize::from(last - first) < block.targets().len();
                            }
                            _ => {}
                        },
                        MaestroEvent::Error { .. } => faults += 1,
                        _ => {}
                    });
                    if complete {
                        for (u, j) in self.units.iter_mut().zip(self.calibration.joints()) {
                            *u = m.target(usize::from(j.channel)).unwrap_or(0);
                        }
                    }
                }
                Model::Ssc { model, base } => {
                    let base = *base;
                    model.push(b, &mut |e| match e {
                        SscEvent::Executed {
                            command: SscCommand::SetPositionAbsolute { servo, .. },
                            ..
                        } => complete |= servo == last,
                        SscEvent::Fault(_) => faults += 1,
                        _ => {}
                    });
                    if complete {
                        for (u, j) in self.units.iter_mut().zip(self.calibration.joints()) {
                            let index = usize::from(j.channel - base);
                            // Half-us units: the model tracks quarter-us.
                            *u = model.servo(index).map_or(0, |s| s.position_qus / 2);
                        }
                    }
                }
            }
            self.faults = self.faults.saturating_add(faults);
            if complete
                && self
                    .calibration
                    .angles_from_units(&self.units, units_per_us, &mut self.angles)
                    .is_ok()
            {
                on_frame(&self.angles);
            }
        }
    }

    /// Decodes a whole capture into frames of joint angles (a convenience that allocates).
    ///
    /// # Errors
    /// As [`CaptureDecoder::new`].
    pub fn decode_all(
        calibration: Calibration,
        protocol: FrameProtocol,
        bytes: &[u8],
    ) -> Result<Vec<Vec<f64>>, FrameError> {
        let mut d = Self::new(calibration, protocol)?;
        let mut frames = Vec::new();
        d.push_slice(bytes, &mut |a| frames.push(a.to_vec()));
        Ok(frames)
    }
}
