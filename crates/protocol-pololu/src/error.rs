//! Error types of the sans-IO encoders and decoders.

/// Why a command could not be encoded.
///
/// # Example
/// ```
/// use protocol_pololu::{EncodeError, maestro::{Framing, MaestroCommand}};
/// let cmd = MaestroCommand::SetTarget { channel: 0, target: 6000 };
/// let mut tiny = [0u8; 2];
/// assert_eq!(
///     cmd.encode(Framing::COMPACT, &mut tiny),
///     Err(EncodeError::BufferTooSmall { needed: 4, available: 2 })
/// );
/// ```
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum EncodeError {
    /// The caller's buffer is shorter than the packet.
    #[error("output buffer too small: the packet needs {needed} bytes, the buffer has {available}")]
    BufferTooSmall {
        /// Bytes the packet needs.
        needed: usize,
        /// Bytes the buffer has.
        available: usize,
    },
    /// A field is outside the range the protocol can carry.
    #[error("{field} = {value} is outside the valid range {min}..={max}")]
    OutOfRange {
        /// Name of the field (e.g. `"channel"`, `"target"`).
        field: &'static str,
        /// The rejected value.
        value: u32,
        /// Smallest valid value.
        min: u32,
        /// Largest valid value.
        max: u32,
    },
}

/// Why a byte sequence is not a valid packet or reply.
///
/// # Example
/// ```
/// use protocol_pololu::{DecodeError, ssc::SscCommand};
/// // Spec vector: data byte 0xFE is invalid in Pololu mode.
/// assert_eq!(
///     SscCommand::decode(&[0x80, 0x01, 0x03, 0x02, 0xFE]),
///     Err(DecodeError::NotDataByte { offset: 4, byte: 0xFE })
/// );
/// ```
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum DecodeError {
    /// The input ends before the packet does.
    #[error("input ends after {available} bytes but the packet needs {needed}")]
    Incomplete {
        /// Bytes the packet needs (as far as known from the bytes seen).
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// The first byte cannot start a packet of this protocol.
    #[error("byte {byte:#04x} cannot start a packet")]
    BadStart {
        /// The offending byte.
        byte: u8,
    },
    /// The command byte is not one the protocol defines.
    #[error("unknown command byte {byte:#04x}")]
    UnknownCommand {
        /// The offending byte, as it appeared on the wire.
        byte: u8,
    },
    /// A byte that must be a data byte (0x00-0x7F) has bit 7 set.
    #[error("byte {byte:#04x} at offset {offset} must be a data byte (bit 7 clear)")]
    NotDataByte {
        /// Offset of the byte in the packet.
        offset: usize,
        /// The offending byte.
        byte: u8,
    },
    /// A field is outside the range the protocol allows.
    #[error("{field} = {value} is outside the valid range {min}..={max}")]
    OutOfRange {
        /// Name of the field.
        field: &'static str,
        /// The rejected value.
        value: u32,
        /// Smallest valid value.
        min: u32,
        /// Largest valid value.
        max: u32,
    },
    /// The CRC-7 byte does not match the packet.
    #[error("CRC mismatch: the packet carries {found:#04x}, its bytes give {expected:#04x}")]
    CrcMismatch {
        /// CRC computed over the packet's bytes.
        expected: u8,
        /// CRC byte the packet carries.
        found: u8,
    },
    /// An old-controller packet names a device id other than 0x01 (servo command) or 0x02
    /// (servo-number configuration).
    #[error("device id {id:#04x} is not a servo controller (0x01) or its configuration (0x02)")]
    UnknownDevice {
        /// The device id byte.
        id: u8,
    },
    /// A reply byte has a value the reply cannot take.
    #[error("reply byte {byte:#04x} is not a valid {reply} reply")]
    InvalidReply {
        /// Which reply was being parsed.
        reply: &'static str,
        /// The offending byte.
        byte: u8,
    },
}

/// Checks that `value` lies in `min..=max`, for encoders.
pub(crate) fn check_range(
    field: &'static str,
    value: u32,
    min: u32,
    max: u32,
) -> Result<(), EncodeError> {
    if value < min || value > max {
        Err(EncodeError::OutOfRange {
            field,
            value,
            min,
            max,
        })
    } else {
        Ok(())
    }
}

/// Checks that `value` lies in `min..=max`, for decoders.
pub(crate) fn check_decoded(
    field: &'static str,
    value: u32,
    min: u32,
    max: u32,
) -> Result<(), DecodeError> {
    if value < min || value > max {
        Err(DecodeError::OutOfRange {
            field,
            value,
            min,
            max,
        })
    } else {
        Ok(())
    }
}
