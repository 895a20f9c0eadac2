//! Property tests: encode then decode is the identity over the whole valid range of every
//! command and reply; decoders never panic; out-of-range fields are rejected.

use proptest::prelude::*;
use protocol_pololu::maestro::{
    Addressing, Framing, MAX_CHANNELS, MaestroCommand, Packet, TargetBlock, encode_multiple_targets,
};
use protocol_pololu::mini_ssc::MiniSscCommand;
use protocol_pololu::reply::{ErrorSet, Reply, ReplyKind, ScriptStatus};
use protocol_pololu::ssc::{ServoParameters, SscCommand};
use protocol_pololu::wire::{crc7, join_14bit_low_first};
use protocol_pololu::{DecodeError, EncodeError};

fn v14() -> impl Strategy<Value = u16> {
    0u16..=16383
}

fn channel() -> impl Strategy<Value = u8> {
    0u8..MAX_CHANNELS as u8
}

fn block() -> impl Strategy<Value = TargetBlock> {
    channel()
        .prop_flat_map(|first| {
            let room = MAX_CHANNELS - usize::from(first);
            (Just(first), prop::collection::vec(v14(), 1..=room))
        })
        .prop_map(|(first, t)| TargetBlock::new(first, &t).unwrap())
}

fn mini_ssc() -> impl Strategy<Value = MiniSscCommand> {
    (0u8..=254, 0u8..=254).prop_map(|(address, value)| MiniSscCommand { address, value })
}

fn maestro_command() -> impl Strategy<Value = MaestroCommand> {
    prop_oneof![
        (channel(), v14())
            .prop_map(|(channel, target)| MaestroCommand::SetTarget { channel, target }),
        block().prop_map(MaestroCommand::SetMultipleTargets),
        (channel(), v14()).prop_map(|(channel, speed)| MaestroCommand::SetSpeed { channel, speed }),
        (channel(), v14()).prop_map(|(channel, acceleration)| MaestroCommand::SetAcceleration {
            channel,
            acceleration
        }),
        (v14(), v14()).prop_map(|(on_time, period)| MaestroCommand::SetPwm { on_time, period }),
        channel().prop_map(|channel| MaestroCommand::GetPosition { channel }),
        Just(MaestroCommand::GetMovingState),
        Just(MaestroCommand::GetErrors),
        Just(MaestroCommand::GoHome),
        Just(MaestroCommand::StopScript),
        (0u8..=127).prop_map(|subroutine| MaestroCommand::RestartScript { subroutine }),
        (0u8..=127, v14()).prop_map(|(subroutine, parameter)| {
            MaestroCommand::RestartScriptWithParameter {
                subroutine,
                parameter,
            }
        }),
        Just(MaestroCommand::GetScriptStatus),
        mini_ssc().prop_map(MaestroCommand::MiniSsc),
    ]
}

fn framing() -> impl Strategy<Value = Framing> {
    (prop::option::of(0u8..=127), any::<bool>()).prop_map(|(device, crc)| Framing {
        addressing: device.map_or(Addressing::Compact, |device| Addressing::Pololu { device }),
        crc,
    })
}

fn ssc_command() -> impl Strategy<Value = SscCommand> {
    let servo = 0u8..=127;
    let half = 500u16..=5500;
    prop_oneof![
        (servo.clone(), any::<bool>(), any::<bool>(), 0u8..=31).prop_map(
            |(servo, on, reverse, range)| SscCommand::SetParameters {
                servo,
                parameters: ServoParameters { on, reverse, range }
            }
        ),
        (servo.clone(), 0u8..=127).prop_map(|(servo, speed)| SscCommand::SetSpeed { servo, speed }),
        (servo.clone(), 0u8..=127)
            .prop_map(|(servo, position)| SscCommand::SetPosition7Bit { servo, position }),
        (servo.clone(), any::<u8>())
            .prop_map(|(servo, position)| SscCommand::SetPosition8Bit { servo, position }),
        (servo.clone(), half.clone())
            .prop_map(|(servo, half_us)| SscCommand::SetPositionAbsolute { servo, half_us }),
        (servo, half).prop_map(|(servo, half_us)| SscCommand::SetNeutral { servo, half_us }),
        (0u8..=15).prop_map(|block| SscCommand::SetServoNumbers { block }),
        Just(SscCommand::ShowServoNumbers),
    ]
}

fn reply() -> impl Strategy<Value = Reply> {
    prop_oneof![
        any::<u16>().prop_map(Reply::Position),
        any::<bool>().prop_map(Reply::MovingState),
        any::<u16>().prop_map(|b| Reply::Errors(ErrorSet::from_bits(b))),
        prop_oneof![Just(ScriptStatus::Running), Just(ScriptStatus::Stopped)]
            .prop_map(Reply::ScriptStatus),
    ]
}

proptest! {
    #[test]
    fn maestro_encode_then_decode_is_identity(cmd in maestro_command(), framing in framing(),
                                              tail in prop::collection::vec(any::<u8>(), 0..4)) {
        let bytes = cmd.to_vec(framing).unwrap();
        prop_assert_eq!(bytes.len(), cmd.encoded_len(framing));
        // Framing facts, checked independently of the decoder.
        match cmd {
            MaestroCommand::MiniSsc(_) => prop_assert_eq!(bytes[0], 0xFF),
            _ => {
                match framing.addressing {
                    Addressing::Compact => prop_assert_eq!(bytes[0], cmd.code()),
                    Addressing::Pololu { device } => {
                        prop_assert_eq!(&bytes[..3], &[0xAA, device, cmd.code() & 0x7F][..]);
                    }
                }
                prop_assert!(bytes[1..].iter().all(|b| b & 0x80 == 0));
                if framing.crc {
                    let (last, body) = bytes.split_last().unwrap();
                    prop_assert_eq!(*last, crc7(body));
                }
            }
        }
        let mut with_tail = bytes.clone();
        with_tail.extend_from_slice(&tail);
        let (packet, rest) = MaestroCommand::decode(&with_tail, framing.crc).unwrap();
        let addressing = if matches!(cmd, MaestroCommand::MiniSsc(_)) {
            Addressing::Compact
        } else {
            framing.addressing
        };
        prop_assert_eq!(packet, Packet { command: cmd, addressing });
        prop_assert_eq!(rest, &tail[..]);
    }

    #[test]
    fn set_target_bytes_follow_the_low_first_rule(ch in channel(), t in v14()) {
        let b = MaestroCommand::SetTarget { channel: ch, target: t }.to_vec(Framing::COMPACT).unwrap();
        prop_assert_eq!(b[2] as u16 + 128 * b[3] as u16, t);
        prop_assert_eq!(join_14bit_low_first(b[2], b[3]), t);
    }

    #[test]
    fn multiple_targets_slice_encoder_matches_the_enum(block in block(), framing in framing()) {
        let mut a = [0u8; 64];
        let n = encode_multiple_targets(framing, block.first_channel(), block.targets(), &mut a).unwrap();
        let b = MaestroCommand::SetMultipleTargets(block).to_vec(framing).unwrap();
        prop_assert_eq!(&a[..n], &b[..]);
    }

    #[test]
    fn maestro_encode_reports_short_buffers(cmd in maestro_command(), framing in framing()) {
        let need = cmd.encoded_len(framing);
        let mut buf = vec![0u8; need - 1];
        prop_assert_eq!(
            cmd.encode(framing, &mut buf),
            Err(EncodeError::BufferTooSmall { needed: need, available: need - 1 })
        );
    }

    #[test]
    fn ssc_encode_then_decode_is_identity(cmd in ssc_command(),
                                          tail in prop::collection::vec(any::<u8>(), 0..4)) {
        let mut bytes = cmd.to_vec().unwrap();
        prop_assert_eq!(bytes[0], 0x80);
        prop_assert!(bytes[1..].iter().all(|b| b & 0x80 == 0));
        if let SscCommand::SetPositionAbsolute { half_us, .. } = cmd {
            // High 7 bits first (the old controllers' order).
            prop_assert_eq!(bytes[4] as u16 * 128 + bytes[5] as u16, half_us);
        }
        let n = bytes.len();
        bytes.extend_from_slice(&tail);
        let (decoded, rest) = SscCommand::decode(&bytes).unwrap();
        prop_assert_eq!(decoded, cmd);
        prop_assert_eq!(rest, &bytes[n..]);
    }

    #[test]
    fn mini_ssc_encode_then_decode_is_identity(cmd in mini_ssc()) {
        let bytes = cmd.to_vec().unwrap();
        prop_assert_eq!(&bytes[..], &[0xFF, cmd.address, cmd.value][..]);
        prop_assert_eq!(MiniSscCommand::decode(&bytes).unwrap(), (cmd, &[][..]));
    }

    #[test]
    fn reply_encode_then_decode_is_identity(r in reply()) {
        let mut buf = [0u8; 2];
        let n = r.encode(&mut buf).unwrap();
        prop_assert_eq!(n, r.kind().len());
        prop_assert_eq!(r.kind().decode(&buf[..n]).unwrap(), (r, &[][..]));
    }

    #[test]
    fn decoders_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..80), crc in any::<bool>()) {
        let _ = MaestroCommand::decode(&bytes, crc);
        let _ = SscCommand::decode(&bytes);
        let _ = MiniSscCommand::decode(&bytes);
        for kind in [ReplyKind::Position, ReplyKind::MovingState, ReplyKind::Errors, ReplyKind::ScriptStatus] {
            if let Ok((_, rest)) = kind.decode(&bytes) {
                prop_assert_eq!(rest.len(), bytes.len() - kind.len());
            }
        }
    }

    #[test]
    fn a_corrupted_crc_is_detected(cmd in maestro_command(), device in 0u8..=127, flip in 0u8..7) {
        // Mini SSC packets carry no CRC: test a command that does instead.
        let cmd = if let MaestroCommand::MiniSsc(_) = cmd { MaestroCommand::GoHome } else { cmd };
        let mut bytes = cmd.to_vec(Framing::pololu(device).with_crc(true)).unwrap();
        *bytes.last_mut().unwrap() ^= 1 << flip;
        let is_crc_mismatch = matches!(
            MaestroCommand::decode(&bytes, true),
            Err(DecodeError::CrcMismatch { .. })
        );
        prop_assert!(is_crc_mismatch);
    }
}

#[test]
fn out_of_range_fields_are_typed_errors() {
    let oor = |r: Result<Vec<u8>, EncodeError>, f: &str| match r {
        Err(EncodeError::OutOfRange { field, .. }) => assert_eq!(field, f),
        other => panic!("expected {f} out of range, got {other:?}"),
    };
    oor(
        MaestroCommand::SetTarget {
            channel: 24,
            target: 0,
        }
        .to_vec(Framing::COMPACT),
        "channel",
    );
    oor(
        MaestroCommand::SetTarget {
            channel: 0,
            target: 16384,
        }
        .to_vec(Framing::COMPACT),
        "target",
    );
    // The PWM period 16384 that maestro-arduino documents cannot be sent (spec §7.9).
    oor(
        MaestroCommand::SetPwm {
            on_time: 0,
            period: 16384,
        }
        .to_vec(Framing::COMPACT),
        "period",
    );
    oor(
        MaestroCommand::GoHome.to_vec(Framing::pololu(128)),
        "device",
    );
    oor(
        SscCommand::SetPositionAbsolute {
            servo: 0,
            half_us: 499,
        }
        .to_vec(),
        "position",
    );
    oor(
        SscCommand::SetPositionAbsolute {
            servo: 0,
            half_us: 5501,
        }
        .to_vec(),
        "position",
    );
    oor(
        SscCommand::SetParameters {
            servo: 0,
            parameters: ServoParameters {
                on: true,
                reverse: false,
                range: 32,
            },
        }
        .to_vec(),
        "range",
    );
    oor(
        SscCommand::SetSpeed {
            servo: 128,
            speed: 0,
        }
        .to_vec(),
        "servo",
    );
    oor(SscCommand::SetServoNumbers { block: 16 }.to_vec(), "block");
    assert!(TargetBlock::new(0, &[]).is_err());
    assert!(TargetBlock::new(0, &[6000; 25]).is_err());
    // Decoding: channel 24 and an over-long block are rejected, not mis-parsed.
    assert!(matches!(
        MaestroCommand::decode(&[0x84, 24, 0x70, 0x2E], false),
        Err(DecodeError::OutOfRange {
            field: "channel",
            ..
        })
    ));
    assert!(matches!(
        MaestroCommand::decode(&[0x9F, 0, 0], false),
        Err(DecodeError::OutOfRange {
            field: "target count",
            ..
        })
    ));
    assert_eq!(
        MaestroCommand::decode(&[0x80], false),
        Err(DecodeError::UnknownCommand { byte: 0x80 })
    );
    assert_eq!(
        MaestroCommand::decode(&[0xAA, 0x0C, 0x7F, 0, 0], false),
        Err(DecodeError::UnknownCommand { byte: 0x7F })
    );
    // A packet cut by a new command byte reports the interrupting byte.
    assert_eq!(
        MaestroCommand::decode(&[0x84, 0x00, 0xA1], false),
        Err(DecodeError::NotDataByte {
            offset: 2,
            byte: 0xA1
        })
    );
    assert_eq!(
        SscCommand::decode(&[0x80, 0x01, 0x04, 0x00, 0x00, 0x00]),
        Err(DecodeError::OutOfRange {
            field: "position",
            value: 0,
            min: 500,
            max: 5500
        })
    );
    assert_eq!(
        SscCommand::decode(&[0x80, 0x03, 0x00]),
        Err(DecodeError::UnknownDevice { id: 3 })
    );
    assert_eq!(
        SscCommand::decode(&[0x80, 0x01, 0x06, 0x00, 0x00]),
        Err(DecodeError::UnknownCommand { byte: 6 })
    );
    assert!(matches!(
        ReplyKind::MovingState.decode(&[2]),
        Err(DecodeError::InvalidReply { byte: 2, .. })
    ));
}
