//! A first-generation Pololu serial servo controller that reads bytes in Pololu mode or Mini
//! SSC II mode (spec §2-3): the test double for the paper's Serial 16-Servo Controller.

use crate::error::DecodeError;
use crate::mini_ssc::{MINI_SSC_LEN, MINI_SSC_SYNC, MiniSscCommand};
use crate::ssc::{
    SSC_CONFIG_ID, SSC_DEFAULT_NEUTRAL_HALF_US, SSC_DEVICE_ID, SSC_MAX_HALF_US, SSC_MAX_PACKET_LEN,
    SSC_MIN_HALF_US, SSC_START, ServoParameters, SscCommand,
};

/// Pulse width of the Mini SSC II hypothesis' neutral, in quarter-us (1500 us).
const MINI_SSC_NEUTRAL_QUS: i32 = 6000;
/// Quarter-us per Mini SSC step in the ~90 degree block (3.75 us; spec §7.5 hypothesis).
const MINI_SSC_STEP_QUS: i32 = 15;

/// Which board: it fixes how many servos one servo-number block holds.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SscBoard {
    /// Serial 8-Servo or Micro Serial Servo Controller: 8 servos.
    Servo8,
    /// Serial or USB 16-Servo Controller (the paper's): 16 servos.
    Servo16,
}

impl SscBoard {
    /// Number of servo outputs.
    pub const fn servos(self) -> usize {
        match self {
            Self::Servo8 => 8,
            Self::Servo16 => 16,
        }
    }
}

/// The mode jumper (spec §2.1): off = Pololu mode, on = Mini SSC II mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SscMode {
    /// Pololu mode: `80 01 ...` packets.
    Pololu,
    /// Mini SSC II mode: `FF servo position` frames.
    MiniSsc,
}

/// The controller's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SscSettings {
    /// The board.
    pub board: SscBoard,
    /// The mode jumper.
    pub mode: SscMode,
    /// Servo-number block, 0-15 (default 0): in Pololu mode the board answers to servo
    /// numbers `block * servos ..`; in Mini SSC II mode to `16 block .. 16 block + 15`.
    pub block: u8,
}

impl SscSettings {
    /// A board in `mode` with servo-number block 0.
    pub const fn new(board: SscBoard, mode: SscMode) -> Self {
        Self {
            board,
            mode,
            block: 0,
        }
    }
}

/// One servo's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ServoState {
    /// On/off, direction and range (power-up: off, forward, 15).
    pub parameters: ServoParameters,
    /// Slew speed 0-127 (0 = instant).
    pub speed: u8,
    /// Neutral in 0.5 us units (power-up 3000).
    pub neutral_half_us: u16,
    /// Commanded pulse width in quarter-us (power-up: the neutral).
    pub position_qus: u16,
}

impl ServoState {
    /// The pulse the servo receives, in quarter-us, or `None` while it is off.
    pub fn pulse_qus(&self) -> Option<u16> {
        self.parameters.on.then_some(self.position_qus)
    }
}

impl Default for ServoState {
    /// The power-up state.
    fn default() -> Self {
        Self {
            parameters: ServoParameters::default(),
            speed: 0,
            neutral_half_us: SSC_DEFAULT_NEUTRAL_HALF_US,
            position_qus: 2 * SSC_DEFAULT_NEUTRAL_HALF_US,
        }
    }
}

/// Why a well-formed packet had no effect.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SscIgnoreReason {
    /// A Pololu-mode packet for another kind of Pololu device (device id not 1 or 2).
    OtherDevice {
        /// The device id.
        id: u8,
    },
    /// A servo number outside this board's block.
    OtherServo {
        /// The servo number.
        servo: u8,
    },
}

/// What the controller did.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SscEvent {
    /// A Pololu-mode command was executed on output `servo_index` (if it names a servo).
    Executed {
        /// The command.
        command: SscCommand,
        /// The output it acted on, 0-based on this board.
        servo_index: Option<usize>,
    },
    /// A Mini SSC II frame was executed.
    MiniSsc {
        /// The frame.
        command: MiniSscCommand,
        /// The output it acted on.
        servo_index: usize,
        /// Whether the servo number selected the ~180 degree block (8-servo boards).
        wide: bool,
    },
    /// A packet had no effect.
    Ignored(SscIgnoreReason),
    /// Bytes the controller cannot accept: it lights the red LED (the board never replies).
    Fault(DecodeError),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Idle,
    Skip,
    Collecting,
}

/// An old Pololu serial servo controller that reads a byte stream and tracks each servo.
///
/// Behaviour (spec §2-3; *model* marks choices where the documentation is silent):
/// * Pololu mode: a packet starts at 0x80; a byte with bit 7 set inside a packet, an unknown
///   command or an absolute position outside 500-5500 is a fault (red LED) and the packet
///   is dropped; 0x80 inside a packet also starts a new one. Packets with another device id
///   and servo numbers outside the board's block are ignored, so boards can share a line.
/// * The 7/8-bit positions map through the spec's derived model (§2.3):
///   `pulse = neutral + s (p - c) range` half-us, c = 63.5 / 127.5, s = -1 if reversed;
///   *model:* kept in 250-2750 us.
/// * Mini SSC II mode: `FF servo position`; a second 0xFF restarts the frame (a fault).
///   *Model* (spec §7.5 hypothesis): 1500 us +- 3.75 us per step around 127, twice that in the
///   180 degree block (servo numbers +8 on the 8-servo boards).
/// * *Model:* "set servo numbers" is stored for the next power cycle ([`Self::stored_block`]);
///   which faults are fatal is not documented, so the model keeps going after every fault.
///
/// # Example
/// ```
/// use protocol_pololu::device::ssc::{SscBoard, SscMode, SscModel, SscSettings};
/// let mut m = SscModel::new(SscSettings::new(SscBoard::Servo16, SscMode::Pololu));
/// m.push_slice(&[0x80, 0x01, 0x04, 0x03, 0x17, 0x38], &mut |_| {}); // servo 3 -> 1500 us
/// assert_eq!(m.servo(3).unwrap().pulse_qus(), Some(6000));
/// assert!(!m.red_led());
/// ```
#[derive(Debug, Clone)]
pub struct SscModel {
    settings: SscSettings,
    state: State,
    buf: [u8; SSC_MAX_PACKET_LEN],
    len: usize,
    servos: [ServoState; 16],
    faults: u64,
    stored_block: Option<u8>,
}

impl SscModel {
    /// A controller at power-up.
    pub fn new(settings: SscSettings) -> Self {
        Self {
            settings,
            state: State::Idle,
            buf: [0; SSC_MAX_PACKET_LEN],
            len: 0,
            servos: [ServoState::default(); 16],
            faults: 0,
            stored_block: None,
        }
    }

    /// The settings it was made with.
    pub fn settings(&self) -> &SscSettings {
        &self.settings
    }

    /// Output `index`'s state (0-based on this board), or `None` past the last output.
    pub fn servo(&self, index: usize) -> Option<&ServoState> {
        self.servos[..self.settings.board.servos()].get(index)
    }

    /// Whether the red (error) LED is lit.
    pub fn red_led(&self) -> bool {
        self.faults > 0
    }

    /// Faults so far.
    pub fn faults(&self) -> u64 {
        self.faults
    }

    /// The block a "set servo numbers" packet stored for the next power cycle.
    pub fn stored_block(&self) -> Option<u8> {
        self.stored_block
    }

    /// Feeds every byte of `bytes`, passing each event to `sink`.
    pub fn push_slice(&mut self, bytes: &[u8], sink: &mut impl FnMut(SscEvent)) {
        for &b in bytes {
            self.push(b, sink);
        }
    }

    /// Feeds `bytes` and returns the events (a convenience that allocates).
    pub fn push_collect(&mut self, bytes: &[u8]) -> Vec<SscEvent> {
        let mut events = Vec::new();
        self.push_slice(bytes, &mut |e| events.push(e));
        events
    }

    /// Feeds one byte; at most two events go to `sink`.
    pub fn push(&mut self, byte: u8, sink: &mut impl FnMut(SscEvent)) {
        match self.settings.mode {
            SscMode::Pololu => self.push_pololu(byte, sink),
            SscMode::MiniSsc => self.push_mini_ssc(byte, sink),
        }
    }

    fn fault(&mut self, cause: DecodeError, sink: &mut impl FnMut(SscEvent)) {
        self.faults = self.faults.saturating_add(1);
        sink(SscEvent::Fault(cause));
    }

    fn begin(&mut self, byte: u8) {
        self.buf[0] = byte;
        self.len = 1;
        self.state = State::Collecting;
    }

    fn append(&mut self, byte: u8) -> bool {
        match self.buf.get_mut(self.len) {
            Some(slot) => {
                *slot = byte;
                self.len += 1;
                true
            }
            None => {
                self.state = State::Skip;
                false
            }
        }
    }

    fn push_pololu(&mut self, byte: u8, sink: &mut impl FnMut(SscEvent)) {
        if self.state != State::Collecting {
            if byte == SSC_START {
                self.begin(byte);
            } else if byte & 0x80 != 0 {
                self.state = State::Skip;
                self.fault(DecodeError::BadStart { byte }, sink);
            }
            return;
        }
        if byte & 0x80 != 0 {
            let offset = self.len;
            self.fault(DecodeError::NotDataByte { offset, byte }, sink);
            if byte == SSC_START {
                self.begin(byte);
            } else {
                self.state = State::Skip;
            }
            return;
        }
        if !self.append(byte) {
            return;
        }
        let id = self.buf[1];
        if self.len == 2 {
            if id != SSC_DEVICE_ID && id != SSC_CONFIG_ID {
                self.state = State::Skip;
                sink(SscEvent::Ignored(SscIgnoreReason::OtherDevice { id }));
            }
            return;
        }
        let needed = if id == SSC_CONFIG_ID {
            3
        } else {
            match self.buf[2] {
                0..=2 => 5,
                3..=5 => 6,
                byte => {
                    self.state = State::Skip;
                    self.fault(DecodeError::UnknownCommand { byte }, sink);
                    return;
                }
            }
        };
        if self.len < needed {
            return;
        }
        self.state = State::Idle;
        let len = self.len;
        match SscCommand::decode(&self.buf[..len]) {
            Ok((command, _)) => self.execute(command, sink),
            Err(cause) => self.fault(cause, sink),
        }
    }

    fn execute(&mut self, command: SscCommand, sink: &mut impl FnMut(SscEvent)) {
        let count = self.settings.board.servos();
        let mut servo_index = None;
        if let Some(servo) = command.servo() {
            let base = usize::from(self.settings.block) * count;
            let index = usize::from(servo).checked_sub(base).filter(|&i| i < count);
            let Some(index) = index else {
                sink(SscEvent::Ignored(SscIgnoreReason::OtherServo { servo }));
                return;
            };
            servo_index = Some(index);
            let s = &mut self.servos[index];
            match command {
                SscCommand::SetParameters { parameters, .. } => s.parameters = parameters,
                SscCommand::SetSpeed { speed, .. } => s.speed = speed,
                SscCommand::SetPosition7Bit { position, .. } => {
                    // 2 (p - 63.5) = 2p - 127, in quarter-us: neutral_qus + s (2p - 127) range.
                    s.position_qus = scaled(s, 2 * i32::from(position) - 127);
                    s.parameters.on = true;
                }
                SscCommand::SetPosition8Bit { position, .. } => {
                    s.position_qus = scaled(s, 2 * i32::from(position) - 255);
                    s.parameters.on = true;
                }
                SscCommand::SetPositionAbsolute { half_us, .. } => {
                    s.position_qus = 2 * half_us;
                    s.parameters.on = true;
                }
                SscCommand::SetNeutral { half_us, .. } => {
                    s.neutral_half_us = half_us;
                    s.position_qus = 2 * half_us;
                    s.parameters.on = true;
                }
                _ => {}
            }
        } else if let SscCommand::SetServoNumbers { block } = command {
            self.stored_block = Some(block);
        }
        sink(SscEvent::Executed {
            command,
            servo_index,
        });
    }

    fn push_mini_ssc(&mut self, byte: u8, sink: &mut impl FnMut(SscEvent)) {
        if self.state != State::Collecting {
            if byte == MINI_SSC_SYNC {
                self.begin(byte);
            }
            return;
        }
        if byte == MINI_SSC_SYNC {
            let field = if self.len == 1 { "address" } else { "value" };
            self.fault(
                DecodeError::OutOfRange {
                    field,
                    value: 0xFF,
                    min: 0,
                    max: 0xFE,
                },
                sink,
            );
            self.begin(byte);
            return;
        }
        if !self.append(byte) || self.len < MINI_SSC_LEN {
            return;
        }
        self.state = State::Idle;
        let command = MiniSscCommand {
            address: self.buf[1],
            value: self.buf[2],
        };
        let base = 16 * usize::from(self.settings.block);
        let rel = usize::from(command.address)
            .checked_sub(base)
            .filter(|&r| r < 16);
        let Some(rel) = rel else {
            sink(SscEvent::Ignored(SscIgnoreReason::OtherServo {
                servo: command.address,
            }));
            return;
        };
        let (servo_index, wide) = match self.settings.board {
            SscBoard::Servo8 => (rel % 8, rel >= 8),
            SscBoard::Servo16 => (rel, false),
        };
        let step = if wide {
            2 * MINI_SSC_STEP_QUS
        } else {
            MINI_SSC_STEP_QUS
        };
        let q = MINI_SSC_NEUTRAL_QUS + (i32::from(command.value) - 127) * step;
        let s = &mut self.servos[servo_index];
        s.position_qus = clamp_output(q);
        s.parameters.on = true;
        sink(SscEvent::MiniSsc {
            command,
            servo_index,
            wide,
        });
    }
}

/// `neutral + s * twice_offset * range / 2` half-us, as quarter-us, kept in the output range.
fn scaled(s: &ServoState, twice_offset: i32) -> u16 {
    let sign = if s.parameters.reverse { -1 } else { 1 };
    let q = 2 * i32::from(s.neutral_half_us)
        + sign * twice_offset * i32::from(s.parameters.range & 0x1F);
    clamp_output(q)
}

fn clamp_output(q: i32) -> u16 {
    let lo = 2 * i32::from(SSC_MIN_HALF_US);
    let hi = 2 * i32::from(SSC_MAX_HALF_US);
    u16::try_from(q.clamp(lo, hi)).unwrap_or(0)
}
