//! The Mini SSC frame `FF address value`, understood by the old controllers in Mini SSC II mode
//! (spec §3) and by every Maestro (spec §4.5).

use crate::error::{DecodeError, EncodeError, check_decoded, check_range};

/// The Mini SSC sync byte; it may only be the first byte of a frame.
pub const MINI_SSC_SYNC: u8 = 0xFF;

/// Length of a Mini SSC frame in bytes.
pub const MINI_SSC_LEN: usize = 3;

/// Largest address or value a Mini SSC frame can carry (0xFE; 0xFF is the sync byte).
pub const MINI_SSC_MAX: u8 = 0xFE;

/// One Mini SSC command: move the servo at `address` to the 8-bit position `value`.
///
/// * `address`: 0-254. On the old controllers it is the servo number (0-7 about 90 degrees,
///   8-15 the same servos with about 180 degrees, shifted by 16 per servo-number block); on the
///   Maestro it is channel + Mini SSC offset.
/// * `value`: 0-254, 127 = neutral.
///
/// # Example
/// ```
/// use protocol_pololu::mini_ssc::MiniSscCommand;
/// let cmd = MiniSscCommand { address: 5, value: 200 };
/// assert_eq!(cmd.to_vec().unwrap(), [0xFF, 0x05, 0xC8]);
/// assert_eq!(MiniSscCommand::decode(&[0xFF, 0x05, 0xC8, 0xA2]).unwrap(), (cmd, &[0xA2][..]));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MiniSscCommand {
    /// Servo number or Maestro address, 0-254.
    pub address: u8,
    /// Position, 0-254 (127 = neutral).
    pub value: u8,
}

impl MiniSscCommand {
    /// Checks the address and value ranges.
    fn validate(&self) -> Result<(), EncodeError> {
        check_range("address", self.address.into(), 0, MINI_SSC_MAX.into())?;
        check_range("value", self.value.into(), 0, MINI_SSC_MAX.into())
    }

    /// Encodes into `buf`, returning the bytes used (always 3).
    ///
    /// # Errors
    /// [`EncodeError::OutOfRange`] if `address` or `value` is 255, [`EncodeError::BufferTooSmall`]
    /// if `buf` is shorter than 3 bytes.
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, EncodeError> {
        self.validate()?;
        let mut w = crate::wire::Writer::new(buf, MINI_SSC_LEN)?;
        w.push(MINI_SSC_SYNC);
        w.push(self.address);
        w.push(self.value);
        Ok(w.finish())
    }

    /// Encodes into a new vector.
    ///
    /// # Errors
    /// As [`MiniSscCommand::encode`].
    pub fn to_vec(&self) -> Result<Vec<u8>, EncodeError> {
        let mut v = vec![0; MINI_SSC_LEN];
        self.encode(&mut v)?;
        Ok(v)
    }

    /// Decodes one frame from the start of `bytes`, returning it and the bytes after it.
    ///
    /// # Errors
    /// [`DecodeError::BadStart`] if the first byte is not 0xFF, [`DecodeError::Incomplete`] if
    /// fewer than 3 bytes are given, [`DecodeError::OutOfRange`] if the address or value is 0xFF.
    pub fn decode(bytes: &[u8]) -> Result<(Self, &[u8]), DecodeError> {
        match bytes.first() {
            None => {
                return Err(DecodeError::Incomplete {
                    needed: MINI_SSC_LEN,
                    available: 0,
                });
            }
            Some(&b) if b != MINI_SSC_SYNC => return Err(DecodeError::BadStart { byte: b }),
            Some(_) => {}
        }
        // A second sync byte interrupts the frame, even before the frame is complete.
        if let Some(&address) = bytes.get(1) {
            check_decoded("address", address.into(), 0, MINI_SSC_MAX.into())?;
        }
        let (frame, rest) =
            bytes
                .split_first_chunk::<MINI_SSC_LEN>()
                .ok_or(DecodeError::Incomplete {
                    needed: MINI_SSC_LEN,
                    available: bytes.len(),
                })?;
        check_decoded("value", frame[2].into(), 0, MINI_SSC_MAX.into())?;
        Ok((
            Self {
                address: frame[1],
                value: frame[2],
            },
            rest,
        ))
    }
}
