//! Byte-level helpers shared by every protocol: 7-bit value packing and the Maestro's CRC-7.

use crate::error::EncodeError;

/// Largest value a Maestro 14-bit field can carry (`0x3FFF`).
pub const MAX_14BIT: u16 = 0x3FFF;

/// The CRC-7 generator as the Maestro processes it, least significant bit first (spec §4.6).
pub const CRC7_POLYNOMIAL: u8 = 0x91;

/// Splits a 14-bit value into the Maestro's `[low 7 bits, high 7 bits]` (spec §4.2).
///
/// Bits above 13 are discarded; callers range-check first.
///
/// # Example
/// ```
/// assert_eq!(protocol_pololu::wire::split_14bit_low_first(6000), [0x70, 0x2E]);
/// ```
#[inline]
pub const fn split_14bit_low_first(value: u16) -> [u8; 2] {
    [(value & 0x7F) as u8, ((value >> 7) & 0x7F) as u8]
}

/// Joins the Maestro's `low, high` 7-bit groups into a value (0-16383).
///
/// Bit 7 of either byte is ignored; callers check data bytes first.
///
/// # Example
/// ```
/// assert_eq!(protocol_pololu::wire::join_14bit_low_first(0x70, 0x2E), 6000);
/// ```
#[inline]
pub const fn join_14bit_low_first(low: u8, high: u8) -> u16 {
    (low & 0x7F) as u16 | (((high & 0x7F) as u16) << 7)
}

/// Splits a value into the old controllers' `[upper bits, low 7 bits]` (high part **first**,
/// spec §2.2 command 4).
///
/// # Example
/// ```
/// assert_eq!(protocol_pololu::wire::split_high_first(3000), [0x17, 0x38]);
/// ```
#[inline]
pub const fn split_high_first(value: u16) -> [u8; 2] {
    [((value >> 7) & 0x7F) as u8, (value & 0x7F) as u8]
}

/// Joins the old controllers' `high, low` 7-bit groups into a value.
///
/// # Example
/// ```
/// assert_eq!(protocol_pololu::wire::join_high_first(0x17, 0x38), 3000);
/// ```
#[inline]
pub const fn join_high_first(high: u8, low: u8) -> u16 {
    (((high & 0x7F) as u16) << 7) | (low & 0x7F) as u16
}

const fn crc7_step(mut crc: u8) -> u8 {
    let mut bit = 0;
    while bit < 8 {
        if crc & 1 != 0 {
            crc ^= CRC7_POLYNOMIAL;
        }
        crc >>= 1;
        bit += 1;
    }
    crc
}

const fn crc7_table() -> [u8; 256] {
    let mut table = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        table[i] = crc7_step(i as u8);
        i += 1;
    }
    table
}

/// `CRC7_TABLE[x]` is the register after the eight shift steps that follow `crc ^= byte`, when
/// `crc ^ byte == x`.
static CRC7_TABLE: [u8; 256] = crc7_table();

/// Continues a CRC-7 computation over more bytes (start from `0`).
#[inline]
pub fn crc7_update(mut crc: u8, bytes: &[u8]) -> u8 {
    for &b in bytes {
        crc = CRC7_TABLE[usize::from(crc ^ b)];
    }
    crc
}

/// The Maestro's CRC-7 of a packet (spec §4.6): polynomial 0x91, least significant bit first,
/// initial value 0. The result is always below 0x80.
///
/// # Example
/// ```
/// use protocol_pololu::wire::crc7;
/// assert_eq!(crc7(&[0x83, 0x01]), 0x17);
/// assert_eq!(crc7(&[0xAA, 0x0C, 0x04, 0x00, 0x70, 0x2E]), 0x22);
/// ```
#[inline]
pub fn crc7(bytes: &[u8]) -> u8 {
    crc7_update(0, bytes)
}

/// A cursor over a slice whose length was checked by the caller. Writes past the end are
/// dropped (never panic); `finish` reports whether exactly the expected bytes were written.
pub(crate) struct Writer<'a> {
    out: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    /// Takes the first `needed` bytes of `buf`, or reports that `buf` is too short.
    #[inline]
    pub(crate) fn new(buf: &'a mut [u8], needed: usize) -> Result<Self, EncodeError> {
        let available = buf.len();
        match buf.get_mut(..needed) {
            Some(out) => Ok(Self { out, pos: 0 }),
            None => Err(EncodeError::BufferTooSmall { needed, available }),
        }
    }

    #[inline]
    pub(crate) fn push(&mut self, byte: u8) {
        if let Some(slot) = self.out.get_mut(self.pos) {
            *slot = byte;
        }
        self.pos += 1;
    }

    #[inline]
    pub(crate) fn push2(&mut self, bytes: [u8; 2]) {
        self.push(bytes[0]);
        self.push(bytes[1]);
    }

    /// Appends the CRC-7 of everything written so far.
    #[inline]
    pub(crate) fn push_crc(&mut self) {
        let end = self.pos.min(self.out.len());
        let crc = crc7(&self.out[..end]);
        self.push(crc);
    }

    /// Appends the CRC-7 of the bytes written since `start`.
    #[inline]
    pub(crate) fn push_crc_from(&mut self, start: usize) {
        let end = self.pos.min(self.out.len());
        let crc = crc7(self.out.get(start..end).unwrap_or(&[]));
        self.push(crc);
    }

    /// Bytes written so far.
    #[inline]
    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    /// Bytes written.
    #[inline]
    pub(crate) fn finish(self) -> usize {
        debug_assert_eq!(self.pos, self.out.len(), "encoded length mismatch");
        self.pos
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-serial reference, written straight from the spec's pseudo-code.
    fn crc7_reference(bytes: &[u8]) -> u8 {
        let mut crc: u8 = 0;
        for &b in bytes {
            crc ^= b;
            for _ in 0..8 {
                if crc & 1 == 1 {
                    crc ^= 0x91;
                }
                crc >>= 1;
            }
        }
        crc
    }

    #[test]
    fn table_crc_matches_bit_serial_reference() {
        let mut data = Vec::new();
        for i in 0..600u32 {
            data.push((i.wrapping_mul(2_654_435_761) >> 13) as u8);
            assert_eq!(crc7(&data), crc7_reference(&data));
            assert!(crc7(&data) < 0x80);
        }
    }

    #[test]
    fn packing_is_invertible_over_all_14_bit_values() {
        for v in 0..=MAX_14BIT {
            let [lo, hi] = split_14bit_low_first(v);
            assert!(lo < 0x80 && hi < 0x80);
            assert_eq!(u16::from(lo) + 128 * u16::from(hi), v);
            assert_eq!(join_14bit_low_first(lo, hi), v);
            let [h, l] = split_high_first(v);
            assert_eq!(join_high_first(h, l), v);
            assert_eq!([h, l], [hi, lo]);
        }
    }
}
