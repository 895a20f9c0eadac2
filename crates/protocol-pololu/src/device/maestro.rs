//! A Maestro that reads bytes the way the firmware does (spec §4): the test double for
//! everything that talks to a Maestro.

use crate::error::DecodeError;
use crate::maestro::{
    Addressing, DEFAULT_DEVICE_NUMBER, MAX_CHANNELS, MaestroCommand, POLOLU_START, code, data_len,
};
use crate::mini_ssc::MINI_SSC_SYNC;
use crate::reply::{ErrorSet, MaestroError, Reply, ScriptStatus};

/// Largest speed the device keeps; larger values are clamped (spec §4.3, forum 22238).
pub const MAX_SPEED: u16 = 10_000;
/// Largest acceleration the device keeps; larger values are clamped.
pub const MAX_ACCELERATION: u16 = 255;

/// Which Maestro is modelled: it fixes the channel count and whether Set Multiple Targets
/// and Set PWM exist.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MaestroModelKind {
    /// Micro Maestro 6: channels 0-5, no Set Multiple Targets, no PWM.
    Micro6,
    /// Mini Maestro 12: channels 0-11.
    Mini12,
    /// Mini Maestro 18: channels 0-17.
    Mini18,
    /// Mini Maestro 24: channels 0-23.
    Mini24,
}

impl MaestroModelKind {
    /// Number of channels.
    pub const fn channels(self) -> usize {
        match self {
            Self::Micro6 => 6,
            Self::Mini12 => 12,
            Self::Mini18 => 18,
            Self::Mini24 => 24,
        }
    }

    /// Whether the firmware knows this compact command byte.
    pub const fn knows(self, command: u8) -> bool {
        match command {
            code::SET_MULTIPLE_TARGETS | code::SET_PWM => !matches!(self, Self::Micro6),
            c => data_len(c, None).is_some(),
        }
    }
}

/// What a channel does at start-up, on Go Home and after an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Home {
    /// Stop pulses (target 0): the factory setting.
    #[default]
    Off,
    /// Keep the current target.
    Ignore,
    /// Go to this target (quarter-us).
    Target(u16),
}

/// One channel's settings (factory defaults from spec §4.1 via [`ChannelSettings::default`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelSettings {
    /// Smallest target in quarter-us (default 3968 = 992 us).
    pub min: u16,
    /// Largest target in quarter-us (default 8000 = 2000 us).
    pub max: u16,
    /// 8-bit neutral for Mini SSC in quarter-us (default 6000 = 1500 us).
    pub neutral: u16,
    /// 8-bit range byte r (1-50, default 15): Mini SSC value v gives `neutral + (v - 127) r`.
    pub range: u8,
    /// Home behaviour (default [`Home::Off`]).
    pub home: Home,
}

impl Default for ChannelSettings {
    /// The factory settings: 992-2000 us, neutral 1500 us, range 476.25 us, home off.
    fn default() -> Self {
        Self {
            min: 3968,
            max: 8000,
            neutral: 6000,
            range: 15,
            home: Home::Off,
        }
    }
}

/// The device's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MaestroSettings {
    /// The modelled board.
    pub kind: MaestroModelKind,
    /// Device number for the Pololu protocol, 0-127 (default 12).
    pub device_number: u8,
    /// CRC-7 required on compact and Pololu packets (default off).
    pub crc: bool,
    /// Mini SSC offset: address = channel + offset (default 0).
    pub mini_ssc_offset: u8,
    /// Per-channel settings; only the first [`MaestroModelKind::channels`] are used.
    pub channels: [ChannelSettings; MAX_CHANNELS],
}

impl MaestroSettings {
    /// Factory settings for `kind`: device 12, no CRC, offset 0, default channels.
    ///
    /// # Example
    /// ```
    /// use protocol_pololu::device::maestro::{MaestroModelKind, MaestroSettings};
    /// let s = MaestroSettings::factory(MaestroModelKind::Mini12);
    /// assert_eq!(s.device_number, 12);
    /// ```
    pub fn factory(kind: MaestroModelKind) -> Self {
        Self {
            kind,
            device_number: DEFAULT_DEVICE_NUMBER,
            crc: false,
            mini_ssc_offset: 0,
            channels: [ChannelSettings::default(); MAX_CHANNELS],
        }
    }
}

/// Why a well-formed packet had no effect.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IgnoreReason {
    /// A Pololu-protocol packet for another device number.
    OtherDevice {
        /// The device number in the packet.
        device: u8,
    },
    /// The channel does not exist on this board.
    ChannelNotPresent {
        /// The requested channel.
        channel: u8,
    },
    /// A Mini SSC address outside `offset .. offset + channels`.
    AddressNotPresent {
        /// The requested address.
        address: u8,
    },
    /// A well-framed packet with a field the protocol does not allow (e.g. channel 100).
    Invalid(DecodeError),
}

/// What the device did with a packet or a stray byte.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MaestroEvent {
    /// A command was executed; `reply` is what the device sends back, if anything.
    Executed {
        /// The command.
        command: MaestroCommand,
        /// How it was addressed.
        addressing: Addressing,
        /// The reply bytes' meaning ([`Reply::encode`] gives the bytes).
        reply: Option<Reply>,
    },
    /// A packet was understood but had no effect.
    Ignored(IgnoreReason),
    /// The device flagged an error bit (and sent its channels home).
    Error {
        /// The error bit set.
        error: MaestroError,
        /// What was wrong with the bytes.
        cause: DecodeError,
    },
    /// A lone 0xAA followed by a command byte: taken as the baud-rate indication, no error.
    BaudRateIndication,
}

/// Longest packet the framer holds: `AA dev 1F n ch` + 127 pairs + CRC.
const BUF_LEN: usize = 5 + 2 * 127 + 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Waiting for a command byte.
    Idle,
    /// Discarding data bytes until the next command byte.
    Skip,
    /// Inside a packet.
    Collecting,
}

/// A Maestro that reads a byte stream, acts on it, and tracks each channel's target.
///
/// Behaviour (spec §4; choices where the documentation is silent are marked *model*):
/// * A command byte inside a packet (except bytes 0x80-0xFE inside a Mini SSC packet) sets
///   the serial protocol error and starts a new packet; so does an unknown command byte,
///   whose data bytes are then skipped.
/// * With CRC on, a wrong CRC byte sets the CRC error and the packet is ignored.
/// * Every error sends the channels home (spec §4.3, Get Errors); Get Errors reads and clears
///   the register.
/// * Pololu-protocol packets for another device number are skipped. *Model:* a 0xAA followed
///   by a command byte is a baud-rate indication (spec §7.12), and data bytes outside a packet
///   are skipped silently.
/// * *Model:* targets are clamped to the channel's Min/Max (spec §7.8); target 0 turns the
///   channel off. Speed and acceleration are stored (clamped to 10000 / 255) but ramping is
///   not simulated, so the position equals the target and Get Moving State answers 0.
///   Commands for channels the board does not have are ignored.
///
/// # Example
/// ```
/// use protocol_pololu::device::maestro::{MaestroModel, MaestroModelKind, MaestroSettings};
/// use protocol_pololu::reply::MaestroError;
/// let mut m = MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Mini12));
/// // Garbage, then Set Target ch 2 -> 1500 us.
/// m.push_slice(&[0x80, 0x12, 0x84, 0x02, 0x70, 0x2E], &mut |_| {});
/// assert_eq!(m.target(2), Some(6000));
/// assert!(m.errors().contains(MaestroError::SerialProtocol)); // 0x80 is no command
/// ```
#[derive(Debug, Clone)]
pub struct MaestroModel {
    settings: MaestroSettings,
    state: State,
    buf: [u8; BUF_LEN],
    len: usize,
    targets: [u16; MAX_CHANNELS],
    speeds: [u16; MAX_CHANNELS],
    accelerations: [u16; MAX_CHANNELS],
    pwm: Option<(u16, u16)>,
    errors: ErrorSet,
    script: ScriptStatus,
    skipped: u64,
}

impl MaestroModel {
    /// A device at power-up: every channel at its home setting, no errors, script stopped.
    pub fn new(settings: MaestroSettings) -> Self {
        let mut m = Self {
            settings,
            state: State::Idle,
            buf: [0; BUF_LEN],
            len: 0,
            targets: [0; MAX_CHANNELS],
            speeds: [0; MAX_CHANNELS],
            accelerations: [0; MAX_CHANNELS],
            pwm: None,
            errors: ErrorSet::EMPTY,
            script: ScriptStatus::Stopped,
            skipped: 0,
        };
        m.go_home();
        m
    }

    /// The settings it was made with.
    pub fn settings(&self) -> &MaestroSettings {
        &self.settings
    }

    /// The current target of `channel` in quarter-us (0 = off), or `None` if the board has no
    /// such channel.
    pub fn target(&self, channel: usize) -> Option<u16> {
        self.targets().get(channel).copied()
    }

    /// Targets of all the board's channels, in quarter-us.
    pub fn targets(&self) -> &[u16] {
        &self.targets[..self.settings.kind.channels()]
    }

    /// Speed limit of `channel` as stored (after clamping).
    pub fn speed(&self, channel: usize) -> Option<u16> {
        self.speeds[..self.settings.kind.channels()]
            .get(channel)
            .copied()
    }

    /// Acceleration limit of `channel` as stored (after clamping).
    pub fn acceleration(&self, channel: usize) -> Option<u16> {
        self.accelerations[..self.settings.kind.channels()]
            .get(channel)
            .copied()
    }

    /// The last Set PWM `(on time, period)` in 1/48 us.
    pub fn pwm(&self) -> Option<(u16, u16)> {
        self.pwm
    }

    /// The error register, without clearing it.
    pub fn errors(&self) -> ErrorSet {
        self.errors
    }

    /// Whether the red LED is lit (some error bit is set).
    pub fn red_led(&self) -> bool {
        !self.errors.is_empty()
    }

    /// Whether the device waits for a new packet (not inside one).
    pub fn is_between_packets(&self) -> bool {
        self.state != State::Collecting
    }

    /// Data bytes skipped outside packets so far.
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped
    }

    /// Feeds every byte of `bytes`, passing each event to `sink`.
    pub fn push_slice(&mut self, bytes: &[u8], sink: &mut impl FnMut(MaestroEvent)) {
        for &b in bytes {
            self.push(b, sink);
        }
    }

    /// Feeds `bytes` and returns the events (a convenience that allocates).
    pub fn push_collect(&mut self, bytes: &[u8]) -> Vec<MaestroEvent> {
        let mut events = Vec::new();
        self.push_slice(bytes, &mut |e| events.push(e));
        events
    }

    /// Feeds one byte. Events (at most two: an error for an interrupted packet, then the
    /// result of a new one-byte command) go to `sink`.
    pub fn push(&mut self, byte: u8, sink: &mut impl FnMut(MaestroEvent)) {
        match self.state {
            State::Idle | State::Skip => {
                if byte & 0x80 == 0 {
                    self.skipped = self.skipped.saturating_add(1);
                } else {
                    self.start(byte, sink);
                }
            }
            State::Collecting => {
                let in_mini_ssc = self.buf[0] == MINI_SSC_SYNC;
                if byte & 0x80 != 0 && !(in_mini_ssc && byte != MINI_SSC_SYNC) {
                    if self.buf[0] == POLOLU_START && self.len == 1 {
                        sink(MaestroEvent::BaudRateIndication);
                    } else {
                        let cause = if in_mini_ssc {
                            DecodeError::OutOfRange {
                                field: if self.len == 1 { "address" } else { "value" },
                                value: byte.into(),
                                min: 0,
                                max: 0xFE,
                            }
                        } else {
                            DecodeError::NotDataByte {
                                offset: self.len,
                                byte,
                            }
                        };
                        self.error(MaestroError::SerialProtocol, cause, sink);
                    }
                    self.start(byte, sink);
                    return;
                }
                if let Some(slot) = self.buf.get_mut(self.len) {
                    *slot = byte;
                    self.len += 1;
                } else {
                    // Cannot happen: packets are at most BUF_LEN bytes. Resynchronise anyway.
                    self.state = State::Skip;
                    return;
                }
                self.progress(sink);
            }
        }
    }

    fn start(&mut self, byte: u8, sink: &mut impl FnMut(MaestroEvent)) {
        self.buf[0] = byte;
        self.len = 1;
        if byte == POLOLU_START || byte == MINI_SSC_SYNC {
            self.state = State::Collecting;
        } else if self.settings.kind.knows(byte) {
            self.state = State::Collecting;
            self.progress(sink);
        } else {
            self.state = State::Skip;
            self.error(
                MaestroError::SerialProtocol,
                DecodeError::UnknownCommand { byte },
                sink,
            );
        }
    }

    /// Called after each byte of a packet: decides whether the packet is complete.
    fn progress(&mut self, sink: &mut impl FnMut(MaestroEvent)) {
        let (header, code) = if self.buf[0] == POLOLU_START {
            if self.len < 3 {
                if self.len == 2 && self.buf[1] != self.settings.device_number {
                    self.state = State::Skip;
                    sink(MaestroEvent::Ignored(IgnoreReason::OtherDevice {
                        device: self.buf[1],
                    }));
                }
                return;
            }
            let c = self.buf[2] | 0x80;
            if self.len == 3 && (c == code::MINI_SSC || !self.settings.kind.knows(c)) {
                self.state = State::Skip;
                self.error(
                    MaestroError::SerialProtocol,
                    DecodeError::UnknownCommand { byte: self.buf[2] },
                    sink,
                );
                return;
            }
            (2, c)
        } else {
            (0, self.buf[0])
        };
        let is_mini = code == code::MINI_SSC;
        let first_data = if self.len > header + 1 {
            Some(self.buf[header + 1])
        } else {
            None
        };
        let Some(payload) = data_len(code, first_data) else {
            return; // Set Multiple Targets before its count byte
        };
        let crc = self.settings.crc && !is_mini;
        let total = header + 1 + payload + usize::from(crc);
        if self.len < total {
            return;
        }
        self.state = State::Idle;
        let len = self.len;
        match MaestroCommand::decode(&self.buf[..len], crc) {
            Ok((packet, _)) => self.execute(packet.command, packet.addressing, sink),
            Err(cause @ DecodeError::CrcMismatch { .. }) => {
                self.error(MaestroError::SerialCrc, cause, sink);
            }
            Err(cause @ DecodeError::OutOfRange { .. }) => {
                sink(MaestroEvent::Ignored(IgnoreReason::Invalid(cause)));
            }
            Err(cause) => self.error(MaestroError::SerialProtocol, cause, sink),
        }
    }

    fn error(
        &mut self,
        error: MaestroError,
        cause: DecodeError,
        sink: &mut impl FnMut(MaestroEvent),
    ) {
        self.errors.insert(error);
        self.go_home();
        sink(MaestroEvent::Error { error, cause });
    }

    fn go_home(&mut self) {
        let n = self.settings.kind.channels();
        for (t, s) in self.targets.iter_mut().zip(&self.settings.channels).take(n) {
            match s.home {
                Home::Off => *t = 0,
                Home::Ignore => {}
                Home::Target(v) => *t = v.clamp(s.min, s.max.max(s.min)),
            }
        }
    }

    fn set_target(&mut self, channel: usize, target: u16) {
        if let (Some(t), Some(s)) = (
            self.targets.get_mut(channel),
            self.settings.channels.get(channel),
        ) {
            *t = if target == 0 {
                0
            } else {
                target.clamp(s.min, s.max.max(s.min))
            };
        }
    }

    fn execute(
        &mut self,
        command: MaestroCommand,
        addressing: Addressing,
        sink: &mut impl FnMut(MaestroEvent),
    ) {
        use MaestroCommand as C;
        let n = self.settings.kind.channels();
        let missing = |channel: u8| {
            (usize::from(channel) >= n).then_some(MaestroEvent::Ignored(
                IgnoreReason::ChannelNotPresent { channel },
            ))
        };
        let channel_of = match command {
            C::SetTarget { channel, .. }
            | C::SetSpeed { channel, .. }
            | C::SetAcceleration { channel, .. }
            | C::GetPosition { channel } => Some(channel),
            C::SetMultipleTargets(block) => {
                let last = usize::from(block.first_channel()) + block.targets().len() - 1;
                Some(u8::try_from(last).unwrap_or(u8::MAX))
            }
            _ => None,
        };
        if let Some(ignored) = channel_of.and_then(missing) {
            sink(ignored);
            return;
        }
        let mut reply = None;
        match command {
            C::SetTarget { channel, target } => self.set_target(channel.into(), target),
            C::SetMultipleTargets(block) => {
                let first = usize::from(block.first_channel());
                for (k, &t) in block.targets().iter().enumerate() {
                    self.set_target(first + k, t);
                }
            }
            C::SetSpeed { channel, speed } => {
                self.speeds[usize::from(channel)] = speed.min(MAX_SPEED);
            }
            C::SetAcceleration {
                channel,
                acceleration,
            } => self.accelerations[usize::from(channel)] = acceleration.min(MAX_ACCELERATION),
            C::SetPwm { on_time, period } => self.pwm = Some((on_time, period)),
            C::GetPosition { channel } => {
                reply = Some(Reply::Position(self.targets[usize::from(channel)]));
            }
            C::GetMovingState => reply = Some(Reply::MovingState(false)),
            C::GetErrors => {
                reply = Some(Reply::Errors(self.errors));
                self.errors = ErrorSet::EMPTY;
            }
            C::GoHome => self.go_home(),
            C::StopScript => self.script = ScriptStatus::Stopped,
            C::RestartScript { .. } | C::RestartScriptWithParameter { .. } => {
                self.script = ScriptStatus::Running;
            }
            C::GetScriptStatus => reply = Some(Reply::ScriptStatus(self.script)),
            C::MiniSsc(m) => {
                let channel = m
                    .address
                    .checked_sub(self.settings.mini_ssc_offset)
                    .map(usize::from)
                    .filter(|&c| c < n);
                let Some(channel) = channel else {
                    sink(MaestroEvent::Ignored(IgnoreReason::AddressNotPresent {
                        address: m.address,
                    }));
                    return;
                };
                let s = self.settings.channels[channel];
                let t = i32::from(s.neutral) + (i32::from(m.value) - 127) * i32::from(s.range);
                let t = t.clamp(i32::from(s.min), i32::from(s.max.max(s.min)));
                self.targets[channel] = u16::try_from(t).unwrap_or(s.min);
            }
        }
        sink(MaestroEvent::Executed {
            command,
            addressing,
            reply,
        });
    }
}
