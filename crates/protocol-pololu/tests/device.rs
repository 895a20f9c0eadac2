//! The device models: behaviour the spec documents, resynchronisation after garbage, and no
//! panic on any byte stream.

use proptest::prelude::*;
use protocol_pololu::DecodeError;
use protocol_pololu::device::maestro::{
    Home, IgnoreReason, MaestroEvent, MaestroModel, MaestroModelKind, MaestroSettings,
};
use protocol_pololu::device::ssc::{SscBoard, SscEvent, SscMode, SscModel, SscSettings};
use protocol_pololu::maestro::{Framing, MaestroCommand, TargetBlock};
use protocol_pololu::mini_ssc::MiniSscCommand;
use protocol_pololu::reply::{MaestroError, Reply, ReplyKind, ScriptStatus};
use protocol_pololu::ssc::{ServoParameters, SscCommand};

fn mini24() -> MaestroModel {
    MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Mini24))
}

fn executed(e: &MaestroEvent) -> Option<MaestroCommand> {
    match e {
        MaestroEvent::Executed { command, .. } => Some(*command),
        _ => None,
    }
}

#[test]
fn maestro_tracks_targets_with_the_default_min_max_clamp() {
    let mut m = mini24();
    assert_eq!(m.target(0), Some(0), "servos are off at start-up");
    m.push_slice(&[0x84, 0x01, 0x58, 0x36], &mut |_| {}); // 7000
    m.push_slice(&[0x84, 0x02, 0x08, 0x27], &mut |_| {}); // 5000
    m.push_slice(&[0x84, 0x03, 0x7F, 0x7F], &mut |_| {}); // 16383 -> Max 8000
    m.push_slice(&[0x84, 0x04, 0x01, 0x00], &mut |_| {}); // 1 -> Min 3968
    assert_eq!(&m.targets()[..5], [0, 7000, 5000, 8000, 3968]);
    m.push_slice(
        &[0x9F, 0x03, 0x00, 0x20, 0x1F, 0x70, 0x2E, 0x40, 0x3E],
        &mut |_| {},
    );
    assert_eq!(&m.targets()[..3], [4000, 6000, 8000]);
    m.push_slice(&[0x84, 0x01, 0x00, 0x00], &mut |_| {});
    assert_eq!(m.target(1), Some(0), "target 0 turns pulses off");
    assert!(m.errors().is_empty());
}

#[test]
fn maestro_replies_as_documented() {
    let mut m = mini24();
    m.push_slice(&[0x84, 0x00, 0x70, 0x2E], &mut |_| {});
    let ev = m.push_collect(&[0xAA, 0x0C, 0x10, 0x00]); // Pololu form, Get Position ch 0
    let MaestroEvent::Executed {
        reply: Some(reply), ..
    } = ev[0]
    else {
        panic!("{ev:?}")
    };
    let mut buf = [0u8; 2];
    reply.encode(&mut buf).unwrap();
    assert_eq!(buf, [0x70, 0x17], "6000, low byte first");
    assert_eq!(
        ReplyKind::Position.decode(&buf).unwrap().0,
        Reply::Position(6000)
    );
    let ev = m.push_collect(&[0x93, 0xAE]);
    assert!(matches!(
        ev[0],
        MaestroEvent::Executed {
            reply: Some(Reply::MovingState(false)),
            ..
        }
    ));
    assert!(matches!(
        ev[1],
        MaestroEvent::Executed {
            reply: Some(Reply::ScriptStatus(ScriptStatus::Stopped)),
            ..
        }
    ));
    m.push_slice(&[0xA7, 0x00], &mut |_| {});
    let ev = m.push_collect(&[0xAE]);
    assert!(matches!(
        ev[0],
        MaestroEvent::Executed {
            reply: Some(Reply::ScriptStatus(ScriptStatus::Running)),
            ..
        }
    ));
    // Speed and acceleration are clamped as Pololu staff describe.
    m.push_slice(
        &[0x87, 0x05, 0x7F, 0x7F, 0x89, 0x05, 0x7F, 0x7F],
        &mut |_| {},
    );
    assert_eq!(m.speed(5), Some(10_000));
    assert_eq!(m.acceleration(5), Some(255));
    m.push_slice(&[0x8A, 0x60, 0x12, 0x40, 0x25], &mut |_| {});
    assert_eq!(m.pwm(), Some((2400, 4800)));
}

#[test]
fn maestro_protocol_errors_are_flagged_read_and_cleared() {
    let mut m = mini24();
    m.push_slice(&[0x84, 0x00, 0x70, 0x2E], &mut |_| {});
    // FF then FF: the spec's example of an interrupted packet.
    let ev = m.push_collect(&[0xFF, 0xFF, 0x00, 0x7F]);
    assert!(matches!(
        ev[0],
        MaestroEvent::Error {
            error: MaestroError::SerialProtocol,
            ..
        }
    ));
    assert_eq!(
        executed(&ev[1]),
        Some(MaestroCommand::MiniSsc(MiniSscCommand {
            address: 0,
            value: 127
        }))
    );
    assert!(m.red_led());
    // Get Errors returns bit 4 (reply 10 00) and clears the register.
    let ev = m.push_collect(&[0xA1]);
    let MaestroEvent::Executed {
        reply: Some(r @ Reply::Errors(set)),
        ..
    } = ev[0]
    else {
        panic!("{ev:?}")
    };
    assert!(set.contains(MaestroError::SerialProtocol));
    let mut buf = [0u8; 2];
    r.encode(&mut buf).unwrap();
    assert_eq!(buf, [0x10, 0x00]);
    assert!(!m.red_led());
    // An unknown command byte is a protocol error; its data bytes are skipped.
    let ev = m.push_collect(&[0x80, 0x01, 0x02, 0xA2]);
    assert!(matches!(
        ev[0],
        MaestroEvent::Error {
            error: MaestroError::SerialProtocol,
            cause: DecodeError::UnknownCommand { byte: 0x80 }
        }
    ));
    assert_eq!(executed(&ev[1]), Some(MaestroCommand::GoHome));
    assert_eq!(ev.len(), 2);
}

#[test]
fn maestro_error_sends_channels_home() {
    let mut s = MaestroSettings::factory(MaestroModelKind::Mini12);
    s.channels[0].home = Home::Target(5000);
    s.channels[1].home = Home::Ignore;
    let mut m = MaestroModel::new(s);
    assert_eq!(&m.targets()[..3], [5000, 0, 0]);
    m.push_slice(
        &[0x9F, 0x03, 0x00, 0x70, 0x2E, 0x70, 0x2E, 0x70, 0x2E],
        &mut |_| {},
    );
    assert_eq!(&m.targets()[..3], [6000, 6000, 6000]);
    m.push_slice(&[0x84, 0x00, 0x84], &mut |_| {}); // interrupted
    assert_eq!(&m.targets()[..3], [5000, 6000, 0]);
}

#[test]
fn maestro_crc_mode() {
    let mut s = MaestroSettings::factory(MaestroModelKind::Mini12);
    s.crc = true;
    let mut m = MaestroModel::new(s);
    let ev = m.push_collect(&[0x84, 0x00, 0x70, 0x2E, 0x2B]);
    assert_eq!(
        executed(&ev[0]),
        Some(MaestroCommand::SetTarget {
            channel: 0,
            target: 6000
        })
    );
    let ev = m.push_collect(&[0x84, 0x01, 0x70, 0x2E, 0x2A]);
    assert_eq!(
        ev,
        [MaestroEvent::Error {
            error: MaestroError::SerialCrc,
            cause: DecodeError::CrcMismatch {
                expected: protocol_pololu::wire::crc7(&[0x84, 0x01, 0x70, 0x2E]),
                found: 0x2A
            }
        }]
    );
    assert_eq!(m.target(1), Some(0), "the packet was ignored");
    assert!(m.errors().contains(MaestroError::SerialCrc));
    // Mini SSC never carries a CRC, even in CRC mode.
    let ev = m.push_collect(&[0xFF, 0x02, 0x7F]);
    assert!(executed(&ev[0]).is_some());
    assert_eq!(m.target(2), Some(6000));
}

#[test]
fn maestro_addressing_and_board_limits() {
    let mut m = MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Micro6));
    // Another device number: skipped, no error.
    let ev = m.push_collect(&[0xAA, 0x01, 0x04, 0x00, 0x70, 0x2E]);
    assert_eq!(
        ev,
        [MaestroEvent::Ignored(IgnoreReason::OtherDevice {
            device: 1
        })]
    );
    // Channel 6 does not exist on a Micro Maestro 6.
    let ev = m.push_collect(&[0x84, 0x06, 0x70, 0x2E]);
    assert_eq!(
        ev,
        [MaestroEvent::Ignored(IgnoreReason::ChannelNotPresent {
            channel: 6
        })]
    );
    // Set Multiple Targets does not exist on the Micro Maestro: unknown command.
    let ev = m.push_collect(&[0x9F, 0x01, 0x00, 0x70, 0x2E]);
    assert!(matches!(
        ev[0],
        MaestroEvent::Error {
            error: MaestroError::SerialProtocol,
            ..
        }
    ));
    // Mini SSC offset 12: addresses 12-17 (spec §4.5 example).
    let mut s = MaestroSettings::factory(MaestroModelKind::Micro6);
    s.mini_ssc_offset = 12;
    let mut m = MaestroModel::new(s);
    m.push_slice(&[0xFF, 0x0C, 0x00, 0xFF, 0x11, 0xFE], &mut |_| {});
    // Default Min/Max clamp 4095 -> 4095 (inside 3968..8000) and 7905 (inside).
    assert_eq!(m.target(0), Some(4095));
    assert_eq!(m.target(5), Some(7905));
    let ev = m.push_collect(&[0xFF, 0x12, 0x7F]);
    assert_eq!(
        ev,
        [MaestroEvent::Ignored(IgnoreReason::AddressNotPresent {
            address: 0x12
        })]
    );
}

#[test]
fn old_controller_positions_follow_the_spec_model() {
    let mut m = SscModel::new(SscSettings::new(SscBoard::Servo16, SscMode::Pololu));
    assert_eq!(
        m.servo(0).unwrap().pulse_qus(),
        None,
        "servos are off at power-up"
    );
    // Spec §2.3 example: neutral 3000, range 15, 8-bit p = 4 -> 573.75 us forward.
    m.push_slice(
        &SscCommand::SetPosition8Bit {
            servo: 0,
            position: 4,
        }
        .to_vec()
        .unwrap(),
        &mut |_| {},
    );
    assert_eq!(m.servo(0).unwrap().pulse_qus(), Some(2295)); // 573.75 us
    // ... and 2426.25 us reversed.
    let reverse = SscCommand::SetParameters {
        servo: 0,
        parameters: ServoParameters {
            on: true,
            reverse: true,
            range: 15,
        },
    };
    m.push_slice(&reverse.to_vec().unwrap(), &mut |_| {});
    m.push_slice(&[0x80, 0x01, 0x03, 0x00, 0x00, 0x04], &mut |_| {});
    assert_eq!(m.servo(0).unwrap().pulse_qus(), Some(9705)); // 2426.25 us
    // 7-bit: one step is also range x 0.5 us; 63 is half a step below neutral.
    m.push_slice(&[0x80, 0x01, 0x02, 0x01, 0x3F], &mut |_| {});
    assert_eq!(m.servo(1).unwrap().pulse_qus(), Some(6000 - 15));
    // Set neutral also moves the servo there.
    m.push_slice(&[0x80, 0x01, 0x05, 0x05, 0x19, 0x00], &mut |_| {});
    assert_eq!(m.servo(5).unwrap().neutral_half_us, 3200);
    assert_eq!(m.servo(5).unwrap().pulse_qus(), Some(6400));
    // Turning a servo off stops its pulses.
    m.push_slice(&[0x80, 0x01, 0x00, 0x05, 0x00], &mut |_| {});
    assert_eq!(m.servo(5).unwrap().pulse_qus(), None);
    assert!(!m.red_led());
}

#[test]
fn old_controller_faults_and_blocks() {
    let mut m = SscModel::new(SscSettings::new(SscBoard::Servo8, SscMode::Pololu));
    // The spec's invalid vector: 0xFE inside a packet is a fault.
    let ev = m.push_collect(&[0x80, 0x01, 0x03, 0x02, 0xFE]);
    assert_eq!(
        ev,
        [SscEvent::Fault(DecodeError::NotDataByte {
            offset: 4,
            byte: 0xFE
        })]
    );
    assert!(m.red_led());
    // An 8-servo board in block 0 ignores servo 8; a Pololu packet of another device too.
    let ev = m.push_collect(&[0x80, 0x01, 0x04, 0x08, 0x17, 0x38, 0x80, 0x07, 0x04]);
    assert_eq!(
        ev[0],
        SscEvent::Ignored(protocol_pololu::device::ssc::SscIgnoreReason::OtherServo { servo: 8 })
    );
    assert_eq!(
        ev[1],
        SscEvent::Ignored(protocol_pololu::device::ssc::SscIgnoreReason::OtherDevice { id: 7 })
    );
    // Absolute 0 is invalid ("the absolute position range is 500-5500").
    let ev = m.push_collect(&[0x80, 0x01, 0x04, 0x00, 0x00, 0x00]);
    assert!(matches!(
        ev[0],
        SscEvent::Fault(DecodeError::OutOfRange { .. })
    ));
    // Set servo numbers is stored for the next power cycle.
    m.push_slice(&[0x80, 0x02, 0x01], &mut |_| {});
    assert_eq!(m.stored_block(), Some(1));
    assert_eq!(m.settings().block, 0);
}

#[test]
fn old_controller_mini_ssc_mode() {
    let mut m = SscModel::new(SscSettings::new(SscBoard::Servo8, SscMode::MiniSsc));
    let ev = m.push_collect(&[0xFF, 0x00, 0xFE, 0xFF, 0x08, 0xFE]);
    assert!(matches!(
        ev[0],
        SscEvent::MiniSsc {
            servo_index: 0,
            wide: false,
            ..
        }
    ));
    assert!(matches!(
        ev[1],
        SscEvent::MiniSsc {
            servo_index: 0,
            wide: true,
            ..
        }
    ));
    // The spec's hypothesis: 180-degree block = twice the 3.75 us step: 1500 + 127 * 7.5 us.
    assert_eq!(m.servo(0).unwrap().pulse_qus(), Some(6000 + 127 * 30));
    // Pololu-mode packets mean nothing in Mini SSC mode.
    let ev = m.push_collect(&[0x80, 0x01, 0x04, 0x00, 0x17, 0x38]);
    assert!(ev.is_empty());
}

fn any_kind() -> impl Strategy<Value = MaestroModelKind> {
    prop_oneof![
        Just(MaestroModelKind::Micro6),
        Just(MaestroModelKind::Mini12),
        Just(MaestroModelKind::Mini18),
        Just(MaestroModelKind::Mini24),
    ]
}

/// Commands a Mini Maestro 24 with factory settings executes.
fn executable() -> impl Strategy<Value = MaestroCommand> {
    prop_oneof![
        (0u8..24, 0u16..=16383)
            .prop_map(|(channel, target)| MaestroCommand::SetTarget { channel, target }),
        (0u8..24, prop::collection::vec(0u16..=16383, 1..4)).prop_filter_map(
            "fits",
            |(first, t)| TargetBlock::new(first, &t)
                .ok()
                .map(MaestroCommand::SetMultipleTargets)
        ),
        (0u8..24).prop_map(|channel| MaestroCommand::GetPosition { channel }),
        Just(MaestroCommand::GetErrors),
        Just(MaestroCommand::GoHome),
        (0u8..24, 0u8..=254).prop_map(|(address, value)| MaestroCommand::MiniSsc(MiniSscCommand {
            address,
            value
        })),
    ]
}

proptest! {
    #[test]
    fn maestro_model_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..600),
                                  kind in any_kind(), crc in any::<bool>(), device in 0u8..=127) {
        let mut s = MaestroSettings::factory(kind);
        s.crc = crc;
        s.device_number = device;
        let mut m = MaestroModel::new(s);
        let mut n = 0usize;
        m.push_slice(&bytes, &mut |_| n += 1);
        prop_assert!(n <= 2 * bytes.len());
        prop_assert_eq!(m.targets().len(), kind.channels());
    }

    #[test]
    fn ssc_model_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..600),
                              mini in any::<bool>(), eight in any::<bool>()) {
        let board = if eight { SscBoard::Servo8 } else { SscBoard::Servo16 };
        let mode = if mini { SscMode::MiniSsc } else { SscMode::Pololu };
        let mut m = SscModel::new(SscSettings::new(board, mode));
        m.push_slice(&bytes, &mut |_| {});
        for i in 0..board.servos() {
            let q = m.servo(i).unwrap().position_qus;
            prop_assert!((1000..=11000).contains(&q), "pulse {} outside 250-2750 us", q);
        }
    }

    /// Garbage without 0xFF (which opens a Mini SSC frame that legitimately swallows the next
    /// two bytes, spec §4.7): the very next valid command is executed.
    #[test]
    fn maestro_resynchronises_on_the_next_valid_command(
        garbage in prop::collection::vec(0u8..=0xFE, 0..64),
        cmd in executable(), crc in any::<bool>(), pololu in any::<bool>())
    {
        let mut s = MaestroSettings::factory(MaestroModelKind::Mini24);
        s.crc = crc;
        let mut m = MaestroModel::new(s);
        m.push_slice(&garbage, &mut |_| {});
        let framing = if pololu { Framing::pololu(12) } else { Framing::COMPACT }.with_crc(crc);
        let ev = m.push_collect(&cmd.to_vec(framing).unwrap());
        let last = ev.last().and_then(executed);
        prop_assert_eq!(last, Some(cmd), "events {:?}", ev);
        if let MaestroCommand::SetTarget { channel, target } = cmd {
            let expected = if target == 0 { 0 } else { target.clamp(3968, 8000) };
            prop_assert_eq!(m.target(channel.into()), Some(expected));
        }
    }

    /// With any garbage at all, a stray 0xFF swallows at most the next two bytes (spec §4.7),
    /// so a command sent three times is executed by the last copy at the latest.
    #[test]
    fn maestro_resynchronises_within_three_copies(
        garbage in prop::collection::vec(any::<u8>(), 0..64), cmd in executable())
    {
        let mut m = mini24();
        m.push_slice(&garbage, &mut |_| {});
        let bytes = cmd.to_vec(Framing::COMPACT).unwrap();
        m.push_slice(&bytes, &mut |_| {});
        m.push_slice(&bytes, &mut |_| {});
        let ev = m.push_collect(&bytes);
        prop_assert_eq!(ev.last().and_then(executed), Some(cmd), "events {:?}", ev);
    }

    #[test]
    fn ssc_model_resynchronises_on_the_next_valid_command(
        garbage in prop::collection::vec(any::<u8>(), 0..64),
        servo in 0u8..16, half_us in 500u16..=5500)
    {
        let mut m = SscModel::new(SscSettings::new(SscBoard::Servo16, SscMode::Pololu));
        m.push_slice(&garbage, &mut |_| {});
        let cmd = SscCommand::SetPositionAbsolute { servo, half_us };
        let ev = m.push_collect(&cmd.to_vec().unwrap());
        let ok = matches!(ev.last(), Some(SscEvent::Executed { command, .. }) if *command == cmd);
        prop_assert!(ok, "events {:?}", ev);
        prop_assert_eq!(m.servo(servo.into()).unwrap().pulse_qus(), Some(2 * half_us));
    }
}
