//! The Maestro's replies (spec §4.3): raw 8-bit bytes, no framing, no CRC. The host must know
//! which query it sent, so parsing starts from a [`ReplyKind`].

use core::fmt;

use crate::error::{DecodeError, EncodeError};
use crate::wire::Writer;

/// Which reply to expect, from the query that was sent
/// ([`MaestroCommand::reply_kind`](crate::maestro::MaestroCommand::reply_kind)).
///
/// # Example
/// ```
/// use protocol_pololu::reply::{Reply, ReplyKind};
/// let (reply, rest) = ReplyKind::Position.decode(&[0x70, 0x17]).unwrap();
/// assert_eq!(reply, Reply::Position(6000));
/// assert!(rest.is_empty());
/// ```
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ReplyKind {
    /// Reply to Get Position: 2 bytes, low byte first.
    Position,
    /// Reply to Get Moving State: 1 byte, 0 or 1.
    MovingState,
    /// Reply to Get Errors: 2 bytes, error bits 0-7 then 8-15.
    Errors,
    /// Reply to Get Script Status: 1 byte, 0 = running, 1 = stopped.
    ScriptStatus,
}

impl ReplyKind {
    /// Length of the reply in bytes.
    ///
    /// # Example
    /// ```
    /// assert_eq!(protocol_pololu::reply::ReplyKind::Errors.len(), 2);
    /// ```
    #[allow(clippy::len_without_is_empty)]
    pub const fn len(self) -> usize {
        match self {
            Self::Position | Self::Errors => 2,
            Self::MovingState | Self::ScriptStatus => 1,
        }
    }

    const fn name(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::MovingState => "moving state",
            Self::Errors => "errors",
            Self::ScriptStatus => "script status",
        }
    }

    /// Parses this reply from the start of `bytes`, returning it and the bytes after it.
    ///
    /// # Errors
    /// [`DecodeError::Incomplete`] if `bytes` is shorter than [`len`](Self::len);
    /// [`DecodeError::InvalidReply`] for a moving-state or script-status byte other than 0
    /// or 1. Position and error replies accept every byte value (error bits 9-15 are kept as
    /// reserved bits, see [`ErrorSet::reserved`]).
    pub fn decode(self, bytes: &[u8]) -> Result<(Reply, &[u8]), DecodeError> {
        let n = self.len();
        if bytes.len() < n {
            return Err(DecodeError::Incomplete {
                needed: n,
                available: bytes.len(),
            });
        }
        let (r, rest) = bytes.split_at(n);
        let word = || u16::from(r[0]) | (u16::from(r.get(1).copied().unwrap_or(0)) << 8);
        let flag = |zero: Reply, one: Reply| match r[0] {
            0 => Ok(zero),
            1 => Ok(one),
            byte => Err(DecodeError::InvalidReply {
                reply: self.name(),
                byte,
            }),
        };
        let reply = match self {
            Self::Position => Reply::Position(word()),
            Self::Errors => Reply::Errors(ErrorSet::from_bits(word())),
            Self::MovingState => flag(Reply::MovingState(false), Reply::MovingState(true))?,
            Self::ScriptStatus => flag(
                Reply::ScriptStatus(ScriptStatus::Running),
                Reply::ScriptStatus(ScriptStatus::Stopped),
            )?,
        };
        Ok((reply, rest))
    }
}

/// Whether the Maestro's script is running (note the wire inversion: 0 = running).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScriptStatus {
    /// The script runs (reply byte 0x00).
    Running,
    /// The script is stopped (reply byte 0x01).
    Stopped,
}

/// A parsed reply.
///
/// # Example
/// ```
/// use protocol_pololu::reply::{ErrorSet, MaestroError, Reply, ReplyKind};
/// let (reply, _) = ReplyKind::Errors.decode(&[0x81, 0x00]).unwrap();
/// let Reply::Errors(set) = reply else { unreachable!() };
/// assert!(set.contains(MaestroError::SerialSignal));
/// assert!(set.contains(MaestroError::ScriptCallStack));
/// assert_eq!(set.iter().count(), 2);
/// let mut buf = [0u8; 2];
/// assert_eq!(reply.encode(&mut buf), Ok(2));
/// assert_eq!(buf, [0x81, 0x00]);
/// ```
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reply {
    /// Current pulse width in quarter-us (servo), 0-1023 (input) or the output level.
    Position(u16),
    /// `true` if some servo is still being ramped by a speed or acceleration limit.
    MovingState(bool),
    /// The error register (reading it cleared it).
    Errors(ErrorSet),
    /// The script's state.
    ScriptStatus(ScriptStatus),
}

impl Reply {
    /// Which reply this is.
    pub const fn kind(&self) -> ReplyKind {
        match self {
            Self::Position(_) => ReplyKind::Position,
            Self::MovingState(_) => ReplyKind::MovingState,
            Self::Errors(_) => ReplyKind::Errors,
            Self::ScriptStatus(_) => ReplyKind::ScriptStatus,
        }
    }

    /// Encodes the reply as the device sends it (used by the device model), returning the
    /// bytes used.
    ///
    /// # Errors
    /// [`EncodeError::BufferTooSmall`] if `buf` is shorter than the reply.
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, EncodeError> {
        let mut w = Writer::new(buf, self.kind().len())?;
        match *self {
            Self::Position(v) => w.push2(v.to_le_bytes()),
            Self::Errors(e) => w.push2(e.bits().to_le_bytes()),
            Self::MovingState(m) => w.push(u8::from(m)),
            Self::ScriptStatus(s) => w.push(u8::from(s == ScriptStatus::Stopped)),
        }
        Ok(w.finish())
    }
}

/// One bit of the Maestro's error register (spec §4.3, Get Errors).
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MaestroError {
    /// Bit 0: a stop bit was missing (usually a baud-rate mismatch).
    SerialSignal,
    /// Bit 1: the UART's hardware buffer overran.
    SerialOverrun,
    /// Bit 2: the firmware's receive buffer was full; a byte was lost.
    SerialRxBufferFull,
    /// Bit 3: CRC mode is on and a packet's CRC byte was wrong; the packet was ignored.
    SerialCrc,
    /// Bit 4: a malformed packet (unknown command byte, or a packet cut by a new command byte).
    SerialProtocol,
    /// Bit 5: the serial timeout expired.
    SerialTimeout,
    /// Bit 6: the script's data stack over- or underflowed.
    ScriptStack,
    /// Bit 7: the script's call stack over- or underflowed.
    ScriptCallStack,
    /// Bit 8: the script's program counter went out of bounds.
    ScriptProgramCounter,
}

impl MaestroError {
    /// Every defined error, in bit order.
    pub const ALL: [Self; 9] = [
        Self::SerialSignal,
        Self::SerialOverrun,
        Self::SerialRxBufferFull,
        Self::SerialCrc,
        Self::SerialProtocol,
        Self::SerialTimeout,
        Self::ScriptStack,
        Self::ScriptCallStack,
        Self::ScriptProgramCounter,
    ];

    /// The bit number, 0-8.
    pub const fn bit(self) -> u8 {
        match self {
            Self::SerialSignal => 0,
            Self::SerialOverrun => 1,
            Self::SerialRxBufferFull => 2,
            Self::SerialCrc => 3,
            Self::SerialProtocol => 4,
            Self::SerialTimeout => 5,
            Self::ScriptStack => 6,
            Self::ScriptCallStack => 7,
            Self::ScriptProgramCounter => 8,
        }
    }
}

impl fmt::Display for MaestroError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Self::SerialSignal => "serial signal error",
            Self::SerialOverrun => "serial overrun error",
            Self::SerialRxBufferFull => "serial RX buffer full",
            Self::SerialCrc => "serial CRC error",
            Self::SerialProtocol => "serial protocol error",
            Self::SerialTimeout => "serial timeout error",
            Self::ScriptStack => "script stack error",
            Self::ScriptCallStack => "script call stack error",
            Self::ScriptProgramCounter => "script program counter error",
        };
        f.write_str(s)
    }
}

/// The error register as a typed set: defined bits 0-8 plus any reserved bits 9-15 the device
/// sent, kept so nothing is lost.
///
/// # Example
/// ```
/// use protocol_pololu::reply::{ErrorSet, MaestroError};
/// let mut set = ErrorSet::EMPTY;
/// set.insert(MaestroError::SerialProtocol);
/// assert_eq!(set.bits(), 0x0010);
/// assert!(!set.is_empty());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ErrorSet(u16);

impl ErrorSet {
    /// No error.
    pub const EMPTY: Self = Self(0);

    /// The set with exactly these register bits.
    pub const fn from_bits(bits: u16) -> Self {
        Self(bits)
    }

    /// The register bits.
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// Whether no bit is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether `error` is in the set.
    pub const fn contains(self, error: MaestroError) -> bool {
        self.0 & (1 << error.bit()) != 0
    }

    /// Adds `error`.
    pub fn insert(&mut self, error: MaestroError) {
        self.0 |= 1 << error.bit();
    }

    /// Reserved bits 9-15 that were set (not defined by the documentation).
    pub const fn reserved(self) -> u16 {
        self.0 & 0xFE00
    }

    /// The defined errors in the set, in bit order.
    pub fn iter(self) -> impl Iterator<Item = MaestroError> {
        MaestroError::ALL
            .into_iter()
            .filter(move |&e| self.contains(e))
    }
}
