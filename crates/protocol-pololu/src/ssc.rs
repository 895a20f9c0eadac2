//! First-generation Pololu serial servo controllers (Serial 8/16-Servo, Micro Serial Servo
//! Controller, USB 16-Servo), **Pololu mode** (spec §2).
//!
//! Packet: `80 01 command servo data1 [data2]`, or `80 02 n` to configure the servo numbers.
//! Two-byte values are sent **high 7 bits first** (the opposite of the Maestro). The
//! controllers never reply. Their Mini SSC II mode uses [`crate::mini_ssc`].

use crate::error::{DecodeError, EncodeError, check_decoded, check_range};
use crate::wire::{Writer, join_high_first, split_high_first};

/// Start byte of every Pololu-mode packet; the only byte with bit 7 set.
pub const SSC_START: u8 = 0x80;
/// Device id of the servo controllers, second byte of every servo command.
pub const SSC_DEVICE_ID: u8 = 0x01;
/// The byte that takes the device id's place in the "set servo numbers" packet.
pub const SSC_CONFIG_ID: u8 = 0x02;
/// Smallest absolute position or neutral, in 0.5 us units (250 us).
pub const SSC_MIN_HALF_US: u16 = 500;
/// Largest absolute position or neutral, in 0.5 us units (2750 us).
pub const SSC_MAX_HALF_US: u16 = 5500;
/// Default neutral, in 0.5 us units (1500 us).
pub const SSC_DEFAULT_NEUTRAL_HALF_US: u16 = 3000;
/// Largest servo number a packet can carry.
pub const SSC_MAX_SERVO: u8 = 0x7F;
/// Largest servo-number block ("set servo numbers" argument 0-15).
pub const SSC_MAX_BLOCK: u8 = 15;
/// The "set servo numbers" argument that changes nothing and blinks the current setting.
pub const SSC_SHOW_BLOCK: u8 = 16;
/// Longest Pololu-mode packet in bytes.
pub const SSC_MAX_PACKET_LEN: usize = 6;

/// The bit field of command 0, "set parameters".
///
/// Defaults (the controller's power-up state, [`ServoParameters::default`]): off, forward,
/// range 15.
///
/// # Example
/// ```
/// use protocol_pololu::ssc::ServoParameters;
/// let p = ServoParameters { on: true, reverse: false, range: 15 };
/// assert_eq!(p.to_byte().unwrap(), 0x4F);
/// assert_eq!(ServoParameters::from_byte(0x4F).unwrap(), p);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ServoParameters {
    /// Pulses generated (bit 6).
    pub on: bool,
    /// Direction reversed for the 7- and 8-bit position commands (bit 5).
    pub reverse: bool,
    /// Range 0-31 (bits 0-4): scales 7/8-bit positions; one step is `range` x 0.5 us; 0 keeps
    /// the servo at neutral.
    pub range: u8,
}

impl Default for ServoParameters {
    /// The power-up state: off, forward, range 15.
    fn default() -> Self {
        Self {
            on: false,
            reverse: false,
            range: 15,
        }
    }
}

impl ServoParameters {
    /// Packs the parameters: `(on << 6) | (reverse << 5) | range`.
    ///
    /// # Errors
    /// [`EncodeError::OutOfRange`] if `range > 31`.
    pub fn to_byte(&self) -> Result<u8, EncodeError> {
        check_range("range", self.range.into(), 0, 31)?;
        Ok((u8::from(self.on) << 6) | (u8::from(self.reverse) << 5) | self.range)
    }

    /// Unpacks a parameter byte.
    ///
    /// # Errors
    /// [`DecodeError::NotDataByte`] (offset 0) if bit 7 is set.
    pub fn from_byte(byte: u8) -> Result<Self, DecodeError> {
        if byte & 0x80 != 0 {
            return Err(DecodeError::NotDataByte { offset: 0, byte });
        }
        Ok(Self {
            on: byte & 0x40 != 0,
            reverse: byte & 0x20 != 0,
            range: byte & 0x1F,
        })
    }
}

/// One Pololu-mode command of the old controllers.
///
/// Servo numbers are 0-127 on the wire; a board acts only on the numbers of its block.
///
/// | cmd | variant | bytes |
/// |---|---|---|
/// | 0 | [`SetParameters`](Self::SetParameters) | `80 01 00 servo P` |
/// | 1 | [`SetSpeed`](Self::SetSpeed) | `80 01 01 servo S` |
/// | 2 | [`SetPosition7Bit`](Self::SetPosition7Bit) | `80 01 02 servo p` |
/// | 3 | [`SetPosition8Bit`](Self::SetPosition8Bit) | `80 01 03 servo p>>7 p&7F` |
/// | 4 | [`SetPositionAbsolute`](Self::SetPositionAbsolute) | `80 01 04 servo v>>7 v&7F` |
/// | 5 | [`SetNeutral`](Self::SetNeutral) | `80 01 05 servo v>>7 v&7F` |
/// | - | [`SetServoNumbers`](Self::SetServoNumbers) | `80 02 n` |
/// | - | [`ShowServoNumbers`](Self::ShowServoNumbers) | `80 02 10` |
///
/// # Example
/// ```
/// use protocol_pololu::ssc::SscCommand;
/// let cmd = SscCommand::SetPositionAbsolute { servo: 0, half_us: 3000 }; // 1500 us
/// let mut buf = [0u8; 8];
/// let n = cmd.encode(&mut buf).unwrap();
/// assert_eq!(&buf[..n], [0x80, 0x01, 0x04, 0x00, 0x17, 0x38]);
/// assert_eq!(SscCommand::decode(&buf[..n]).unwrap(), (cmd, &[][..]));
/// ```
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SscCommand {
    /// Command 0: on/off, direction and range.
    SetParameters {
        /// Servo number, 0-127.
        servo: u8,
        /// The parameter bits.
        parameters: ServoParameters,
    },
    /// Command 1: slew speed, 0-127; 0 = instant (default), otherwise `speed` x 50 us/s.
    SetSpeed {
        /// Servo number, 0-127.
        servo: u8,
        /// Speed, 0-127.
        speed: u8,
    },
    /// Command 2: 7-bit position 0-127 relative to neutral, scaled by range; turns the servo on.
    SetPosition7Bit {
        /// Servo number, 0-127.
        servo: u8,
        /// Position, 0-127 (63.5 = neutral).
        position: u8,
    },
    /// Command 3: 8-bit position 0-255 relative to neutral, scaled by range; turns the servo on.
    SetPosition8Bit {
        /// Servo number, 0-127.
        servo: u8,
        /// Position, 0-255 (127.5 = neutral).
        position: u8,
    },
    /// Command 4: absolute pulse width in 0.5 us units, 500-5500 (250-2750 us); range,
    /// neutral and direction do not apply; turns the servo on.
    SetPositionAbsolute {
        /// Servo number, 0-127.
        servo: u8,
        /// Pulse width in 0.5 us, 500-5500.
        half_us: u16,
    },
    /// Command 5: neutral in 0.5 us units, 500-5500 (default 3000); also moves the servo there.
    SetNeutral {
        /// Servo number, 0-127.
        servo: u8,
        /// Neutral pulse width in 0.5 us, 500-5500.
        half_us: u16,
    },
    /// `80 02 n`: answer to servo-number block `n` (0-15) after the next power cycle (stored
    /// in non-volatile memory). Have only one controller on the line when sending it.
    SetServoNumbers {
        /// Block, 0-15.
        block: u8,
    },
    /// `80 02 10`: change nothing, blink the current block on the green LED.
    ShowServoNumbers,
}

impl SscCommand {
    /// Encoded length in bytes: 5 for commands 0-2, 6 for 3-5, 3 for the servo-number packets.
    ///
    /// # Example
    /// ```
    /// use protocol_pololu::ssc::SscCommand;
    /// assert_eq!(SscCommand::SetSpeed { servo: 0, speed: 0 }.encoded_len(), 5);
    /// ```
    pub const fn encoded_len(&self) -> usize {
        match self {
            Self::SetParameters { .. } | Self::SetSpeed { .. } | Self::SetPosition7Bit { .. } => 5,
            Self::SetPosition8Bit { .. }
            | Self::SetPositionAbsolute { .. }
            | Self::SetNeutral { .. } => 6,
            Self::SetServoNumbers { .. } | Self::ShowServoNumbers => 3,
        }
    }

    /// The servo number the command addresses, if any.
    pub const fn servo(&self) -> Option<u8> {
        match *self {
            Self::SetParameters { servo, .. }
            | Self::SetSpeed { servo, .. }
            | Self::SetPosition7Bit { servo, .. }
            | Self::SetPosition8Bit { servo, .. }
            | Self::SetPositionAbsolute { servo, .. }
            | Self::SetNeutral { servo, .. } => Some(servo),
            Self::SetServoNumbers { .. } | Self::ShowServoNumbers => None,
        }
    }

    /// Encodes into `buf`, returning the bytes used.
    ///
    /// # Errors
    /// [`EncodeError::OutOfRange`] for a servo number above 127, a range above 31, a speed or
    /// 7-bit position above 127, an absolute position or neutral outside 500-5500, or a block
    /// above 15; [`EncodeError::BufferTooSmall`] if `buf` is shorter than
    /// [`encoded_len`](Self::encoded_len).
    pub fn encode(&self, buf: &mut [u8]) -> Result<usize, EncodeError> {
        if let Some(servo) = self.servo() {
            check_range("servo", servo.into(), 0, SSC_MAX_SERVO.into())?;
        }
        // (command number, servo, data bytes, how many data bytes)
        let (cmd, servo, data, len): (u8, u8, [u8; 2], usize) = match *self {
            Self::SetParameters { servo, parameters } => (0, servo, [parameters.to_byte()?, 0], 1),
            Self::SetSpeed { servo, speed } => {
                check_range("speed", speed.into(), 0, 127)?;
                (1, servo, [speed, 0], 1)
            }
            Self::SetPosition7Bit { servo, position } => {
                check_range("position", position.into(), 0, 127)?;
                (2, servo, [position, 0], 1)
            }
            Self::SetPosition8Bit { servo, position } => {
                (3, servo, [position >> 7, position & 0x7F], 2)
            }
            Self::SetPositionAbsolute { servo, half_us } => {
                check_half_us("position", half_us)?;
                (4, servo, split_high_first(half_us), 2)
            }
            Self::SetNeutral { servo, half_us } => {
                check_half_us("neutral", half_us)?;
                (5, servo, split_high_first(half_us), 2)
            }
            Self::SetServoNumbers { block } => {
                check_range("block", block.into(), 0, SSC_MAX_BLOCK.into())?;
                return encode_config(buf, block);
            }
            Self::ShowServoNumbers => return encode_config(buf, SSC_SHOW_BLOCK),
        };
        let mut w = Writer::new(buf, self.encoded_len())?;
        w.push(SSC_START);
        w.push(SSC_DEVICE_ID);
        w.push(cmd);
        w.push(servo);
        for &d in data.iter().take(len) {
            w.push(d);
        }
        Ok(w.finish())
    }

    /// Encodes into a new vector.
    ///
    /// # Errors
    /// As [`SscCommand::encode`].
    pub fn to_vec(&self) -> Result<Vec<u8>, EncodeError> {
        let mut v = vec![0; self.encoded_len()];
        self.encode(&mut v)?;
        Ok(v)
    }

    /// Decodes one packet from the start of `bytes`, returning it and the bytes after it.
    ///
    /// Data bytes are checked as far as they are present before completeness, so a packet cut
    /// short by a new start byte reports [`DecodeError::NotDataByte`].
    ///
    /// # Errors
    /// [`DecodeError::BadStart`] unless the first byte is 0x80; [`DecodeError::NotDataByte`]
    /// for a later byte with bit 7 set; [`DecodeError::UnknownDevice`] for a device id other
    /// than 1 or 2; [`DecodeError::UnknownCommand`] for a command above 5;
    /// [`DecodeError::OutOfRange`] for an absolute position or neutral outside 500-5500, an
    /// 8-bit position whose high byte is above 1, or a block above 16;
    /// [`DecodeError::Incomplete`] if the packet is cut short.
    pub fn decode(bytes: &[u8]) -> Result<(Self, &[u8]), DecodeError> {
        let first = *bytes.first().ok_or(DecodeError::Incomplete {
            needed: 3,
            available: 0,
        })?;
        if first != SSC_START {
            return Err(DecodeError::BadStart { byte: first });
        }
        let needed = match (bytes.get(1), bytes.get(2)) {
            (Some(&SSC_CONFIG_ID), _) => 3,
            (Some(&SSC_DEVICE_ID), Some(&cmd)) => match cmd {
                0..=2 => 5,
                3..=5 => 6,
                _ => 3, // reported below, once the byte is known to be a data byte
            },
            _ => 3,
        };
        for (offset, &byte) in bytes.iter().enumerate().take(needed).skip(1) {
            if byte & 0x80 != 0 {
                return Err(DecodeError::NotDataByte { offset, byte });
            }
        }
        if let Some(&id) = bytes.get(1)
            && id != SSC_DEVICE_ID
            && id != SSC_CONFIG_ID
        {
            return Err(DecodeError::UnknownDevice { id });
        }
        if let (Some(&SSC_DEVICE_ID), Some(&cmd)) = (bytes.get(1), bytes.get(2))
            && cmd > 5
        {
            return Err(DecodeError::UnknownCommand { byte: cmd });
        }
        if bytes.len() < needed {
            return Err(DecodeError::Incomplete {
                needed,
                available: bytes.len(),
            });
        }
        let (packet, rest) = bytes.split_at(needed);
        let cmd = match packet[1] {
            SSC_CONFIG_ID => {
                let n = packet[2];
                check_decoded("block", n.into(), 0, SSC_SHOW_BLOCK.into())?;
                if n == SSC_SHOW_BLOCK {
                    Self::ShowServoNumbers
                } else {
                    Self::SetServoNumbers { block: n }
                }
            }
            _ => {
                let servo = packet[3];
                match packet[2] {
                    0 => Self::SetParameters {
                        servo,
                        parameters: ServoParameters::from_byte(packet[4])?,
                    },
                    1 => Self::SetSpeed {
                        servo,
                        speed: packet[4],
                    },
                    2 => Self::SetPosition7Bit {
                        servo,
                        position: packet[4],
                    },
                    3 => {
                        check_decoded("8-bit position high byte", packet[4].into(), 0, 1)?;
                        Self::SetPosition8Bit {
                            servo,
                            position: (packet[4] << 7) | packet[5],
                        }
                    }
                    4 => Self::SetPositionAbsolute {
                        servo,
                        half_us: decode_half_us("position", packet[4], packet[5])?,
                    },
                    _ => Self::SetNeutral {
                        servo,
                        half_us: decode_half_us("neutral", packet[4], packet[5])?,
                    },
                }
            }
        };
        Ok((cmd, rest))
    }
}

fn encode_config(buf: &mut [u8], n: u8) -> Result<usize, EncodeError> {
    let mut w = Writer::new(buf, 3)?;
    w.push(SSC_START);
    w.push(SSC_CONFIG_ID);
    w.push(n);
    Ok(w.finish())
}

fn check_half_us(field: &'static str, v: u16) -> Result<(), EncodeError> {
    check_range(
        field,
        v.into(),
        SSC_MIN_HALF_US.into(),
        SSC_MAX_HALF_US.into(),
    )
}

fn decode_half_us(field: &'static str, high: u8, low: u8) -> Result<u16, DecodeError> {
    let v = join_high_first(high, low);
    check_decoded(
        field,
        v.into(),
        SSC_MIN_HALF_US.into(),
        SSC_MAX_HALF_US.into(),
    )?;
    Ok(v)
}
