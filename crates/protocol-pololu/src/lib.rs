//! # protocol-pololu
//!
//! The bytes that drive Pololu servo controllers, and the means to stream a gait through them.
//! The paper's robot was driven by a Pololu Serial 16-Servo Controller receiving joint-angle
//! trajectories over RS-232; today the Pololu Maestro family plays that role. This crate
//! implements both byte for byte, following the workspace's protocol page (`docs/protocol.md`
//! in the repository, written from Pololu's Maestro User's Guide 0J40 and the old controllers'
//! guide; cited below as "spec §n", numbered as that page).
//!
//! * **Sans-IO encoding and decoding** ([`ssc`], [`mini_ssc`], [`maestro`], [`reply`]):
//!   encoders write into a caller's `&mut [u8]` and return the bytes used (or
//!   [`EncodeError::BufferTooSmall`]); `to_vec` is the allocating convenience. Decoders take
//!   `&[u8]` and return the value and the rest. Decoding uses checked arithmetic: no input
//!   can make it panic.
//! * **Device models** ([`device`]): state machines that read a byte stream the way the
//!   controllers do, resynchronise after garbage, report protocol errors the way the spec says
//!   the devices do, and track every channel's target. They are the test doubles.
//! * **Calibration** ([`calibration`]): `pulse_us = neutral_us + direction * us_per_rad *
//!   angle`, per channel, with limits; an angle outside them is an error or a reported
//!   saturation, never a silent clip.
//! * **Frames and streaming** ([`frame`], [`stream`]): joint angles (from any closure or
//!   [`stream::AngleSource`]) turned into frames without allocating per frame;
//!   [`stream::Streamer`] is a sans-IO, cancellable state machine (`poll(now)` answers
//!   write these bytes, query the controller, sleep until, or done) on absolute deadlines,
//!   with controller-reply polling (Maestro Get Errors), a safe pose at every end and
//!   statistics of the achieved period. [`stream::run`] drives it against a
//!   [`stream::Transport`] and a [`stream::Clock`]; [`stream::record_capture`] is the dry run
//!   into a file and [`stream::read_capture`] the decoder back to angles. A real serial port
//!   is behind the cargo feature `serialport` (no libudev needed). Protocol names parse with
//!   [`FromStr`](core::str::FromStr) ([`frame::FrameProtocol::NAMES`]).
//!
//! ## Conventions
//! * Bytes are hex. A *data byte* has bit 7 clear, a *command byte* has it set.
//! * Serial format: 8 data bits, no parity, 1 stop bit.
//! * **Two-byte values**: 7-bit groups, **high first on the old controllers**, **low first on
//!   the Maestro** (spec §1, the protocol's main trap).
//! * Pulse units: 0.5 us on the old controllers (absolute 500-5500 = 250-2750 us), 0.25 us
//!   ("quarter-us") on the Maestro (1500 us = 6000; target 0 = pulses off).
//! * Joint index `j` (0-based) is the paper's joint `j + 1`; angles are radians.
//!
//! ## Command table
//!
//! Old controllers, Pololu mode (spec §2; `80 01 cmd servo data...`, no replies):
//!
//! | bytes | name | encoder / decoder | reply |
//! |---|---|---|---|
//! | `80 01 00 s P` | set parameters (on, reverse, range 0-31) | [`ssc::SscCommand::SetParameters`] | none |
//! | `80 01 01 s S` | set speed 0-127 | [`ssc::SscCommand::SetSpeed`] | none |
//! | `80 01 02 s p` | position, 7-bit | [`ssc::SscCommand::SetPosition7Bit`] | none |
//! | `80 01 03 s p>>7 p&7F` | position, 8-bit | [`ssc::SscCommand::SetPosition8Bit`] | none |
//! | `80 01 04 s v>>7 v&7F` | position, absolute 500-5500 | [`ssc::SscCommand::SetPositionAbsolute`] | none |
//! | `80 01 05 s v>>7 v&7F` | set neutral 500-5500 | [`ssc::SscCommand::SetNeutral`] | none |
//! | `80 02 n` | set servo numbers 0-15 / `80 02 10` show | [`ssc::SscCommand::SetServoNumbers`], [`ssc::SscCommand::ShowServoNumbers`] | none |
//! | `FF s p` | Mini SSC II (jumper on) | [`mini_ssc::MiniSscCommand`] | none |
//!
//! All decode with [`ssc::SscCommand::decode`] / [`mini_ssc::MiniSscCommand::decode`].
//!
//! Maestro (spec §4), compact form shown; the Pololu form is `AA dev (cmd & 7F) data...`, and
//! with CRC on a CRC-7 byte follows ([`wire::crc7`]). Encoder: [`maestro::MaestroCommand`]
//! with a [`maestro::Framing`]; decoder: [`maestro::MaestroCommand::decode`]; replies:
//! [`reply::ReplyKind::decode`].
//!
//! | byte | name | variant | reply |
//! |---|---|---|---|
//! | `84 ch lo hi` | Set Target | [`SetTarget`](maestro::MaestroCommand::SetTarget) | none |
//! | `9F n ch (lo hi)*n` | Set Multiple Targets | [`SetMultipleTargets`](maestro::MaestroCommand::SetMultipleTargets), [`maestro::encode_multiple_targets`] | none |
//! | `87 ch lo hi` | Set Speed | [`SetSpeed`](maestro::MaestroCommand::SetSpeed) | none |
//! | `89 ch lo hi` | Set Acceleration | [`SetAcceleration`](maestro::MaestroCommand::SetAcceleration) | none |
//! | `8A on on period period` | Set PWM | [`SetPwm`](maestro::MaestroCommand::SetPwm) | none |
//! | `90 ch` | Get Position | [`GetPosition`](maestro::MaestroCommand::GetPosition) | 2 bytes, low first ([`reply::ReplyKind::Position`]) |
//! | `93` | Get Moving State | [`GetMovingState`](maestro::MaestroCommand::GetMovingState) | 1 byte ([`reply::ReplyKind::MovingState`]) |
//! | `A1` | Get Errors | [`GetErrors`](maestro::MaestroCommand::GetErrors) | 2 bytes, bits 0-7 then 8-15 ([`reply::ErrorSet`]) |
//! | `A2` | Go Home | [`GoHome`](maestro::MaestroCommand::GoHome) | none |
//! | `A4` | Stop Script | [`StopScript`](maestro::MaestroCommand::StopScript) | none |
//! | `A7 sub` | Restart Script at Subroutine | [`RestartScript`](maestro::MaestroCommand::RestartScript) | none |
//! | `A8 sub lo hi` | ... with Parameter | [`RestartScriptWithParameter`](maestro::MaestroCommand::RestartScriptWithParameter) | none |
//! | `AE` | Get Script Status | [`GetScriptStatus`](maestro::MaestroCommand::GetScriptStatus) | 1 byte, 0 = running ([`reply::ScriptStatus`]) |
//! | `FF addr value` | Mini SSC | [`MiniSsc`](maestro::MaestroCommand::MiniSsc) | none |
//! | `AA` | baud-rate indication | [`maestro::POLOLU_START`] | none |
//!
//! ## Example
//!
//! Exact bytes for the two generations, and the device model reading them back:
//!
//! ```
//! use protocol_pololu::device::maestro::{MaestroModel, MaestroModelKind, MaestroSettings};
//! use protocol_pololu::maestro::{Framing, MaestroCommand};
//! use protocol_pololu::ssc::SscCommand;
//!
//! // Old controller: servo 0 to 1500 us = 3000 half-us, high 7 bits first.
//! let old = SscCommand::SetPositionAbsolute { servo: 0, half_us: 3000 };
//! assert_eq!(old.to_vec()?, [0x80, 0x01, 0x04, 0x00, 0x17, 0x38]);
//!
//! // Maestro: channel 0 to 1500 us = 6000 quarter-us, low 7 bits first.
//! let new = MaestroCommand::SetTarget { channel: 0, target: 6000 };
//! let mut buf = [0u8; 8];
//! let n = new.encode(Framing::pololu(12), &mut buf)?;
//! assert_eq!(&buf[..n], [0xAA, 0x0C, 0x04, 0x00, 0x70, 0x2E]);
//!
//! // A Maestro that first receives garbage resynchronises on the packet.
//! let mut maestro = MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Mini12));
//! maestro.push_slice(&[0x12, 0x34], &mut |_| {});
//! maestro.push_slice(&buf[..n], &mut |_| {});
//! assert_eq!(maestro.target(0), Some(6000));
//! # Ok::<(), protocol_pololu::EncodeError>(())
//! ```
//!
//! Streaming is shown at [`stream::Streamer`] and [`stream::run`]; the `stream_gait` example of
//! the `nereis` package streams the 11-link robot's forward gait to a port or a capture file.
//!
//! ## Out of scope
//! * Maestro configuration over USB control transfers (Min/Max, home, neutral, range, device
//!   number and CRC settings are set with Pololu's Control Center); the models take them as
//!   [`device::maestro::MaestroSettings`].
//! * Maestro scripts (the model only tracks running/stopped) and speed/acceleration ramping
//!   in time (stored, not simulated).
//! * Sub-step firmware arithmetic of the old controllers' 7/8-bit positions and of their Mini
//!   SSC II pulse mapping, which are not documented (spec §7.4-7.5): the model uses the
//!   spec's derived formulas and says so.
//! * Reading replies with time-outs is the transport's business ([`stream::Duplex`] relies on
//!   the port's read time-out); the reply parser is sans-IO.
#![deny(missing_docs)]

pub mod calibration;
pub mod device;
mod error;
pub mod frame;
pub mod maestro;
pub mod mini_ssc;
pub mod reply;
pub mod ssc;
pub mod stream;
pub mod wire;

pub use error::{DecodeError, EncodeError};
