//! Pololu Maestro commands (spec §4): compact protocol, Pololu protocol (with device number),
//! Mini SSC, and optional CRC-7.
//!
//! Multi-byte values are 14-bit, sent **low 7 bits first**. Positions are in quarter
//! microseconds (1500 us = 6000).

use core::fmt;

use crate::error::{DecodeError, EncodeError, check_decoded, check_range};
use crate::mini_ssc::{MINI_SSC_LEN, MINI_SSC_SYNC, MiniSscCommand};
use crate::reply::ReplyKind;
use crate::wire::{MAX_14BIT, Writer, crc7, join_14bit_low_first, split_14bit_low_first};

/// First byte of a Pololu-protocol packet, and the baud-rate indication byte.
pub const POLOLU_START: u8 = 0xAA;
/// The factory device number (12).
pub const DEFAULT_DEVICE_NUMBER: u8 = 12;
/// Largest device number (127).
pub const MAX_DEVICE_NUMBER: u8 = 127;
/// Number of channels of the largest Maestro (Mini Maestro 24); channel numbers are 0-23.
pub const MAX_CHANNELS: usize = 24;
/// Longest packet any command can encode to: Pololu form of Set Multiple Targets for 24
/// channels with CRC (`AA dev 1F n ch` + 48 + CRC).
pub const MAX_PACKET_LEN: usize = 5 + 2 * MAX_CHANNELS + 1;

/// Compact-protocol command bytes (spec §4.3). The Pololu form sends `code & 0x7F`.
pub mod code {
    /// Set Target.
    pub const SET_TARGET: u8 = 0x84;
    /// Set Multiple Targets (Mini Maestro only).
    pub const SET_MULTIPLE_TARGETS: u8 = 0x9F;
    /// Set Speed.
    pub const SET_SPEED: u8 = 0x87;
    /// Set Acceleration.
    pub const SET_ACCELERATION: u8 = 0x89;
    /// Set PWM (Mini Maestro only).
    pub const SET_PWM: u8 = 0x8A;
    /// Get Position.
    pub const GET_POSITION: u8 = 0x90;
    /// Get Moving State.
    pub const GET_MOVING_STATE: u8 = 0x93;
    /// Get Errors.
    pub const GET_ERRORS: u8 = 0xA1;
    /// Go Home.
    pub const GO_HOME: u8 = 0xA2;
    /// Stop Script.
    pub const STOP_SCRIPT: u8 = 0xA4;
    /// Restart Script at Subroutine.
    pub const RESTART_SCRIPT: u8 = 0xA7;
    /// Restart Script at Subroutine with Parameter.
    pub const RESTART_SCRIPT_WITH_PARAMETER: u8 = 0xA8;
    /// Get Script Status.
    pub const GET_SCRIPT_STATUS: u8 = 0xAE;
    /// Mini SSC Set Target (never in the Pololu form, never with CRC).
    pub const MINI_SSC: u8 = 0xFF;
}

/// Number of data bytes that follow a command byte, not counting a CRC byte.
///
/// `first_data` is the first data byte when it is known; it is needed only for Set Multiple
/// Targets (`2 + 2 n`). Returns `None` for an unknown command byte, or for Set Multiple Targets
/// while `first_data` is still unknown.
///
/// # Example
/// ```
/// use protocol_pololu::maestro::{code, data_len};
/// assert_eq!(data_len(code::SET_TARGET, None), Some(3));
/// assert_eq!(data_len(code::SET_MULTIPLE_TARGETS, Some(2)), Some(6));
/// assert_eq!(data_len(0x80, None), None);
/// ```
pub const fn data_len(command: u8, first_data: Option<u8>) -> Option<usize> {
    match command {
        code::SET_TARGET | code::SET_SPEED | code::SET_ACCELERATION => Some(3),
        code::SET_PWM => Some(4),
        code::GET_POSITION | code::RESTART_SCRIPT => Some(1),
        code::GET_MOVING_STATE
        | code::GET_ERRORS
        | code::GO_HOME
        | code::STOP_SCRIPT
        | code::GET_SCRIPT_STATUS => Some(0),
        code::RESTART_SCRIPT_WITH_PARAMETER => Some(3),
        code::MINI_SSC => Some(2),
        code::SET_MULTIPLE_TARGETS => match first_data {
            Some(n) => Some(2 + 2 * n as usize),
            None => None,
        },
        _ => None,
    }
}

/// How a Maestro packet is addressed (spec §4.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Addressing {
    /// Compact protocol: the command byte alone; every Maestro on the line acts on it.
    #[default]
    Compact,
    /// Pololu protocol: `AA device (command & 0x7F)`; only the Maestro with this device
    /// number (0-127, factory default 12) acts.
    Pololu {
        /// Device number, 0-127.
        device: u8,
    },
}

/// Addressing plus the CRC-7 setting: everything needed to put a command on the wire.
///
/// # Example
/// ```
/// use protocol_pololu::maestro::{Framing, MaestroCommand};
/// let cmd = MaestroCommand::SetTarget { channel: 0, target: 6000 };
/// assert_eq!(cmd.to_vec(Framing::COMPACT).unwrap(), [0x84, 0x00, 0x70, 0x2E]);
/// assert_eq!(
///     cmd.to_vec(Framing::pololu(12).with_crc(true)).unwrap(),
///     [0xAA, 0x0C, 0x04, 0x00, 0x70, 0x2E, 0x22]
/// );
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Framing {
    /// Compact or Pololu form.
    pub addressing: Addressing,
    /// Append a CRC-7 byte (the Maestro's "Enable CRC" setting; default off).
    pub crc: bool,
}

impl Framing {
    /// Compact protocol without CRC: the factory setting, and the shortest packets.
    pub const COMPACT: Self = Self {
        addressing: Addressing::Compact,
        crc: false,
    };

    /// Pololu protocol for `device` (0-127), without CRC.
    pub const fn pololu(device: u8) -> Self {
        Self {
            addressing: Addressing::Pololu { device },
            crc: false,
        }
    }

    /// The same framing with CRC-7 on or off.
    pub const fn with_crc(self, crc: bool) -> Self {
        Self { crc, ..self }
    }

    /// Bytes the framing adds to a command's data: header (0 compact, 2 Pololu) + command
    /// byte + CRC.
    pub const fn overhead(&self) -> usize {
        let header = match self.addressing {
            Addressing::Compact => 0,
            Addressing::Pololu { .. } => 2,
        };
        header + 1 + self.crc as usize
    }

    fn validate(&self) -> Result<(), EncodeError> {
        if let Addressing::Pololu { device } = self.addressing {
            check_range("device", device.into(), 0, MAX_DEVICE_NUMBER.into())?;
        }
        Ok(())
    }
}

/// Targets for consecutive channels, as carried by Set Multiple Targets: 1-24 targets
/// starting at `first_channel`, all within channels 0-23. Fixed capacity, so it is `Copy`
/// and never allocates.
///
/// # Example
/// ```
/// use protocol_pololu::maestro::TargetBlock;
/// let block = TargetBlock::new(3, &[0, 6000]).unwrap();
/// assert_eq!(block.first_channel(), 3);
/// assert_eq!(block.targets(), [0, 6000]);
/// assert!(TargetBlock::new(23, &[6000, 6000]).is_err()); // would run past channel 23
/// ```
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct TargetBlock {
    first_channel: u8,
    len: u8,
    targets: [u16; MAX_CHANNELS],
}

impl TargetBlock {
    /// Makes a block of `targets` (quarter-us, 0-16383 each) for channels
    /// `first_channel ..= first_channel + targets.len() - 1`.
    ///
    /// # Errors
    /// [`EncodeError::OutOfRange`] if there are no targets or more than fit in channels 0-23
    /// from `first_channel`, or if a target exceeds 16383.
    pub fn new(first_channel: u8, targets: &[u16]) -> Result<Self, EncodeError> {
        check_block(first_channel, targets.len())?;
        let mut block = Self {
            first_channel,
            len: targets.len() as u8,
            targets: [0; MAX_CHANNELS],
        };
        for (slot, &t) in block.targets.iter_mut().zip(targets) {
            check_range("target", t.into(), 0, MAX_14BIT.into())?;
            *slot = t;
        }
        Ok(block)
    }

    /// The lowest channel.
    pub const fn first_channel(&self) -> u8 {
        self.first_channel
    }

    /// The targets, in quarter-us, for consecutive channels.
    pub fn targets(&self) -> &[u16] {
        &self.targets[..usize::from(self.len)]
    }
}

impl fmt::Debug for TargetBlock {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TargetBlock")
            .field("first_channel", &self.first_channel)
            .field("targets", &self.targets())
            .finish()
    }
}

fn check_block(first_channel: u8, count: usize) -> Result<(), EncodeError> {
    check_range(
        "first channel",
        first_channel.into(),
        0,
        MAX_CHANNELS as u32 - 1,
    )?;
    let room = MAX_CHANNELS as u32 - u32::from(first_channel);
    check_range("target count", count.min(255) as u32, 1, room)
}

/// One Maestro command (spec §4.3), independent of its framing.
///
/// Values are in the Maestro's units: targets in quarter-us (0 = stop pulses), speed in
/// (0.25 us)/(10 ms), acceleration in (0.25 us)/(10 ms)/(80 ms) at the default 20 ms period,
/// PWM times in 1/48 us. Every 14-bit field accepts 0-16383 on the wire; the device clamps
/// speed to 10000 and acceleration to 255.
///
/// # Example
/// ```
/// use protocol_pololu::maestro::{Framing, MaestroCommand, Packet};
/// let cmd = MaestroCommand::SetSpeed { channel: 5, speed: 140 };
/// let bytes = cmd.to_vec(Framing::COMPACT).unwrap();
/// assert_eq!(bytes, [0x87, 0x05, 0x0C, 0x01]);
/// let (packet, rest) = MaestroCommand::decode(&bytes, false).unwrap();
/// assert_eq!(packet, Packet { command: cmd, addressing: Default::default() });
/// assert!(rest.is_empty());
/// ```
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MaestroCommand {
    /// 0x84: target of one channel (quarter-us; 0 = pulses off).
    SetTarget {
        /// Channel, 0-23.
        channel: u8,
        /// Target, 0-16383 quarter-us.
        target: u16,
    },
    /// 0x9F: targets of consecutive channels (Mini Maestro only).
    SetMultipleTargets(TargetBlock),
    /// 0x87: speed limit (0 = unlimited).
    SetSpeed {
        /// Channel, 0-23.
        channel: u8,
        /// Speed, 0-16383 (the device clamps to 10000).
        speed: u16,
    },
    /// 0x89: acceleration limit (0 = unlimited).
    SetAcceleration {
        /// Channel, 0-23.
        channel: u8,
        /// Acceleration, 0-16383 (the device clamps to 255).
        acceleration: u16,
    },
    /// 0x8A: hardware PWM output (Mini Maestro only).
    SetPwm {
        /// On time, 0-16383 in 1/48 us.
        on_time: u16,
        /// Period, 0-16383 in 1/48 us.
        period: u16,
    },
    /// 0x90: ask for a channel's position; the reply is 2 bytes, see [`ReplyKind::Position`].
    GetPosition {
        /// Channel, 0-23.
        channel: u8,
    },
    /// 0x93: ask whether any servo is still ramping; 1-byte reply.
    GetMovingState,
    /// 0xA1: read and clear the error register; 2-byte reply.
    GetErrors,
    /// 0xA2: every channel to its home setting.
    GoHome,
    /// 0xA4: stop the script.
    StopScript,
    /// 0xA7: restart the script at a subroutine.
    RestartScript {
        /// Subroutine number, 0-127 (0-based, in definition order).
        subroutine: u8,
    },
    /// 0xA8: push a parameter and restart the script at a subroutine.
    RestartScriptWithParameter {
        /// Subroutine number, 0-127.
        subroutine: u8,
        /// Parameter, 0-16383.
        parameter: u16,
    },
    /// 0xAE: ask whether the script runs; 1-byte reply.
    GetScriptStatus,
    /// 0xFF: Mini SSC target (never addressed by device number, never with CRC).
    MiniSsc(MiniSscCommand),
}

/// A decoded packet: the command and how it was addressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Packet {
    /// The command.
    pub command: MaestroCommand,
    /// Compact or Pololu form (Mini SSC packets decode as [`Addressing::Compact`]).
    pub addressing: Addressing,
}

impl MaestroCommand {
    /// The compact-protocol command byte.
    ///
    /// # Example
    /// ```
    /// use protocol_pololu::maestro::MaestroCommand;
    /// assert_eq!(MaestroCommand::GoHome.code(), 0xA2);
    /// ```
    pub const fn code(&self) -> u8 {
        match self {
            Self::SetTarget { .. } => code::SET_TARGET,
            Self::SetMultipleTargets(_) => code::SET_MULTIPLE_TARGETS,
            Self::SetSpeed { .. } => code::SET_SPEED,
            Self::SetAcceleration { .. } => code::SET_ACCELERATION,
            Self::SetPwm { .. } => code::SET_PWM,
            Self::GetPosition { .. } => code::GET_POSITION,
            Self::GetMovingState => code::GET_MOVING_STATE,
            Self::GetErrors => code::GET_ERRORS,
            Self::GoHome => code::GO_HOME,
            Self::StopScript => code::STOP_SCRIPT,
            Self::RestartScript { .. } => code::RESTART_SCRIPT,
            Self::RestartScriptWithParameter { .. } => code::RESTART_SCRIPT_WITH_PARAMETER,
            Self::GetScriptStatus => code::GET_SCRIPT_STATUS,
            Self::MiniSsc(_) => code::MINI_SSC,
        }
    }

    /// The reply the device sends to this command, if any.
    ///
    /// # Example
    /// ```
    /// use protocol_pololu::{maestro::MaestroCommand, reply::ReplyKind};
    /// assert_eq!(MaestroCommand::GetErrors.reply_kind(), Some(ReplyKind::Errors));
    /// assert_eq!(MaestroCommand::GoHome.reply_kind(), None);
    /// ```
    pub const fn reply_kind(&self) -> Option<ReplyKind> {
        match self {
            Self::GetPosition { .. } => Some(ReplyKind::Position),
            Self::GetMovingState => Some(ReplyKind::MovingState),
            Self::GetErrors => Some(ReplyKind::Errors),
            Self::GetScriptStatus => Some(ReplyKind::ScriptStatus),
            _ => None,
        }
    }

    fn payload_len(&self) -> usize {
        match self {
            Self::SetMultipleTargets(block) => 2 + 2 * block.targets().len(),
            other => data_len(other.code(), None).unwrap_or(0),
        }
    }

    /// Encoded length in bytes under `framing`.
    ///
    /// # Example
    /// ```
    /// use protocol_pololu::maestro::{Framing, MaestroCommand};
    /// let cmd = MaestroCommand::SetTarget { channel: 0, target: 6000 };
    /// assert_eq!(cmd.encoded_len(Framing::COMPACT), 4);
    /// assert_eq!(cmd.encoded_len(Framing::pololu(12).with_crc(true)), 7);
    /// ```
    pub fn encoded_len(&self, framing: Framing) -> usize {
        match self {
            Self::MiniSsc(_) => MINI_SSC_LEN,
            _ => framing.overhead() + self.payload_len(),
        }
    }

    fn validate(&self) -> Result<(), EncodeError> {
        let channel = |c: u8| check_range("channel", c.into(), 0, MAX_CHANNELS as u32 - 1);
        let v14 = |field, v: u16| check_range(field, v.into(), 0, MAX_14BIT.into());
        match *self {
            Self::SetTarget { channel: c, target } => {
                channel(c)?;
                v14("target", target)
            }
            Self::SetSpeed { channel: c, speed } => {
                channel(c)?;
                v14("speed", speed)
            }
            Self::SetAcceleration {
                channel: c,
                acceleration,
            } => {
                channel(c)?;
                v14("acceleration", acceleration)
            }
            Self::SetPwm { on_time, period } => {
                v14("on time", on_time)?;
                v14("period", period)
            }
            Self::GetPosition { channel: c } => channel(c),
            Self::RestartScript { subroutine } => {
                check_range("subroutine", subroutine.into(), 0, 127)
            }
            Self::RestartScriptWithParameter {
                subroutine,
                parameter,
            } => {
                check_range("subroutine", subroutine.into(), 0, 127)?;
                v14("parameter", parameter)
            }
            // A TargetBlock is valid by construction; a MiniSscCommand checks itself.
            _ => Ok(()),
        }
    }

    /// Encodes into `buf` under `framing`, returning the bytes used.
    ///
    /// Mini SSC commands ignore `framing` (they are never addressed and never carry a CRC).
    ///
    /// # Errors
    /// [`EncodeError::OutOfRange`] for a channel above 23, a 14-bit value above 16383, a
    /// subroutine above 127, a device number above 127 or a Mini SSC field of 255;
    /// [`EncodeError::BufferTooSmall`] if `buf` is shorter than
    /// [`encoded_len`](Self::encoded_len).
    pub fn encode(&self, framing: Framing, buf: &mut [u8]) -> Result<usize, EncodeError> {
        if let Self::MiniSsc(m) = self {
            return m.encode(buf);
        }
        framing.validate()?;
        self.validate()?;
        let mut w = Writer::new(buf, self.encoded_len(framing))?;
        write_header(&mut w, framing.addressing, self.code());
        match *self {
            Self::SetTarget { channel, target: v }
            | Self::SetSpeed { channel, speed: v }
            | Self::SetAcceleration {
                channel,
                acceleration: v,
            } => {
                w.push(channel);
                w.push2(split_14bit_low_first(v));
            }
            Self::SetMultipleTargets(block) => {
                w.push(block.len);
                w.push(block.first_channel);
                for &t in block.targets() {
                    w.push2(split_14bit_low_first(t));
                }
            }
            Self::SetPwm { on_time, period } => {
                w.push2(split_14bit_low_first(on_time));
                w.push2(split_14bit_low_first(period));
            }
            Self::GetPosition { channel } => w.push(channel),
            Self::RestartScript { subroutine } => w.push(subroutine),
            Self::RestartScriptWithParameter {
                subroutine,
                parameter,
            } => {
                w.push(subroutine);
                w.push2(split_14bit_low_first(parameter));
            }
            Self::GetMovingState
            | Self::GetErrors
            | Self::GoHome
            | Self::StopScript
            | Self::GetScriptStatus
            | Self::MiniSsc(_) => {}
        }
        if framing.crc {
            w.push_crc();
        }
        Ok(w.finish())
    }

    /// Encodes into a new vector.
    ///
    /// # Errors
    /// As [`MaestroCommand::encode`].
    pub fn to_vec(&self, framing: Framing) -> Result<Vec<u8>, EncodeError> {
        let mut v = vec![0; self.encoded_len(framing)];
        self.encode(framing, &mut v)?;
        Ok(v)
    }

    /// Decodes one packet (compact, Pololu or Mini SSC form, told apart by the first byte)
    /// from the start of `bytes`, returning it and the bytes after it. `crc` says whether
    /// compact and Pololu packets carry a CRC-7 byte (Mini SSC packets never do).
    ///
    /// Data bytes are checked as far as they are present before completeness, so a packet
    /// interrupted by a new command byte reports [`DecodeError::NotDataByte`].
    ///
    /// # Errors
    /// [`DecodeError::BadStart`] if the first byte is a data byte;
    /// [`DecodeError::UnknownCommand`] for a command byte the Maestro does not define (in the
    /// Pololu form: the byte as sent, with bit 7 clear); [`DecodeError::NotDataByte`];
    /// [`DecodeError::Incomplete`]; [`DecodeError::CrcMismatch`]; [`DecodeError::OutOfRange`]
    /// for a channel above 23 or a target block that is empty or runs past channel 23.
    ///
    /// # Example
    /// ```
    /// use protocol_pololu::{DecodeError, maestro::MaestroCommand};
    /// assert_eq!(
    ///     MaestroCommand::decode(&[0x84, 0x00, 0x70, 0x2E, 0x2A], true),
    ///     Err(DecodeError::CrcMismatch { expected: 0x2B, found: 0x2A })
    /// );
    /// ```
    pub fn decode(bytes: &[u8], crc: bool) -> Result<(Packet, &[u8]), DecodeError> {
        let first = *bytes.first().ok_or(DecodeError::Incomplete {
            needed: 1,
            available: 0,
        })?;
        if first == MINI_SSC_SYNC {
            let (m, rest) = MiniSscCommand::decode(bytes)?;
            return Ok((
                Packet {
                    command: Self::MiniSsc(m),
                    addressing: Addressing::Compact,
                },
                rest,
            ));
        }
        if first & 0x80 == 0 {
            return Err(DecodeError::BadStart { byte: first });
        }
        let (addressing, header, code) = if first == POLOLU_START {
            for (offset, &b) in bytes.iter().enumerate().take(3).skip(1) {
                if b & 0x80 != 0 {
                    return Err(DecodeError::NotDataByte { offset, byte: b });
                }
            }
            match (bytes.get(1), bytes.get(2)) {
                (Some(&device), Some(&c)) => {
                    if c | 0x80 == code::MINI_SSC {
                        return Err(DecodeError::UnknownCommand { byte: c });
                    }
                    (Addressing::Pololu { device }, 2, c | 0x80)
                }
                _ => {
                    return Err(DecodeError::Incomplete {
                        needed: 3,
                        available: bytes.len(),
                    });
                }
            }
        } else {
            (Addressing::Compact, 0, first)
        };
        let wire_code = if header == 0 { code } else { code & 0x7F };
        let data_start = header + 1;
        let payload = match data_len(code, None) {
            Some(n) => n,
            None if code == code::SET_MULTIPLE_TARGETS => match bytes.get(data_start) {
                Some(&n) if n & 0x80 == 0 => 2 + 2 * usize::from(n),
                Some(&n) => {
                    return Err(DecodeError::NotDataByte {
                        offset: data_start,
                        byte: n,
                    });
                }
                None => {
                    return Err(DecodeError::Incomplete {
                        needed: data_start + 2,
                        available: bytes.len(),
                    });
                }
            },
            None => return Err(DecodeError::UnknownCommand { byte: wire_code }),
        };
        let total = data_start + payload + usize::from(crc);
        for (offset, &b) in bytes.iter().enumerate().take(total).skip(data_start) {
            if b & 0x80 != 0 {
                return Err(DecodeError::NotDataByte { offset, byte: b });
            }
        }
        if bytes.len() < total {
            return Err(DecodeError::Incomplete {
                needed: total,
                available: bytes.len(),
            });
        }
        let (packet, rest) = bytes.split_at(total);
        if crc {
            let (&found, body) = packet.split_last().ok_or(DecodeError::Incomplete {
                needed: total,
                available: 0,
            })?;
            let expected = crc7(body);
            if expected != found {
                return Err(DecodeError::CrcMismatch { expected, found });
            }
        }
        let d = &packet[data_start..data_start + payload];
        let command = parse_payload(code, d)?;
        Ok((
            Packet {
                command,
                addressing,
            },
            rest,
        ))
    }
}

/// Writes `AA device (code & 0x7F)` or the compact command byte.
#[inline]
pub(crate) fn write_header(w: &mut Writer<'_>, addressing: Addressing, code: u8) {
    match addressing {
        Addressing::Compact => w.push(code),
        Addressing::Pololu { device } => {
            w.push(POLOLU_START);
            w.push(device);
            w.push(code & 0x7F);
        }
    }
}

/// The 14-bit value at `d[i], d[i + 1]` (0 if absent; callers checked the length).
fn v14_at(d: &[u8], i: usize) -> u16 {
    match (d.get(i), d.get(i + 1)) {
        (Some(&lo), Some(&hi)) => join_14bit_low_first(lo, hi),
        _ => 0,
    }
}

fn channel_at(d: &[u8]) -> Result<u8, DecodeError> {
    let c = d.first().copied().unwrap_or(0);
    check_decoded("channel", c.into(), 0, MAX_CHANNELS as u32 - 1)?;
    Ok(c)
}

/// Parses the data bytes of a known command (length already checked, data bytes checked).
fn parse_payload(code: u8, d: &[u8]) -> Result<MaestroCommand, DecodeError> {
    use MaestroCommand as C;
    let byte0 = d.first().copied().unwrap_or(0);
    Ok(match code {
        code::SET_TARGET => C::SetTarget {
            channel: channel_at(d)?,
            target: v14_at(d, 1),
        },
        code::SET_SPEED => C::SetSpeed {
            channel: channel_at(d)?,
            speed: v14_at(d, 1),
        },
        code::SET_ACCELERATION => C::SetAcceleration {
            channel: channel_at(d)?,
            acceleration: v14_at(d, 1),
        },
        code::SET_PWM => C::SetPwm {
            on_time: v14_at(d, 0),
            period: v14_at(d, 2),
        },
        code::GET_POSITION => C::GetPosition {
            channel: channel_at(d)?,
        },
        code::GET_MOVING_STATE => C::GetMovingState,
        code::GET_ERRORS => C::GetErrors,
        code::GO_HOME => C::GoHome,
        code::STOP_SCRIPT => C::StopScript,
        code::RESTART_SCRIPT => C::RestartScript { subroutine: byte0 },
        code::RESTART_SCRIPT_WITH_PARAMETER => C::RestartScriptWithParameter {
            subroutine: byte0,
            parameter: v14_at(d, 1),
        },
        code::GET_SCRIPT_STATUS => C::GetScriptStatus,
        _ => {
            // Set Multiple Targets: n, first channel, n targets.
            let n = usize::from(byte0);
            let first = d.get(1).copied().unwrap_or(0);
            check_decoded("first channel", first.into(), 0, MAX_CHANNELS as u32 - 1)?;
            let room = MAX_CHANNELS as u32 - u32::from(first);
            check_decoded("target count", n as u32, 1, room)?;
            let mut targets = [0u16; MAX_CHANNELS];
            for (k, t) in targets.iter_mut().take(n).enumerate() {
                *t = v14_at(d, 2 + 2 * k);
            }
            C::SetMultipleTargets(TargetBlock {
                first_channel: first,
                len: n as u8,
                targets,
            })
        }
    })
}

/// Encodes Set Multiple Targets straight from a slice, without building a [`TargetBlock`]:
/// the hot-path form for streaming frames.
///
/// # Errors
/// As [`TargetBlock::new`] and [`MaestroCommand::encode`].
///
/// # Example
/// ```
/// use protocol_pololu::maestro::{Framing, encode_multiple_targets};
/// let mut buf = [0u8; 16];
/// let n = encode_multiple_targets(Framing::COMPACT, 0, &[4000, 6000, 8000], &mut buf).unwrap();
/// assert_eq!(&buf[..n], [0x9F, 0x03, 0x00, 0x20, 0x1F, 0x70, 0x2E, 0x40, 0x3E]);
/// ```
pub fn encode_multiple_targets(
    framing: Framing,
    first_channel: u8,
    targets: &[u16],
    buf: &mut [u8],
) -> Result<usize, EncodeError> {
    framing.validate()?;
    check_block(first_channel, targets.len())?;
    let mut w = Writer::new(buf, framing.overhead() + 2 + 2 * targets.len())?;
    write_header(&mut w, framing.addressing, code::SET_MULTIPLE_TARGETS);
    w.push(targets.len() as u8);
    w.push(first_channel);
    for &t in targets {
        check_range("target", t.into(), 0, MAX_14BIT.into())?;
        w.push2(split_14bit_low_first(t));
    }
    if framing.crc {
        w.push_crc();
    }
    Ok(w.finish())
}
