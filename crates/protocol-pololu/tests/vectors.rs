//! Every vector of the specification's `protocol-pololu-vectors.json` (copied into
//! `tests/data/vectors.json`) encodes to exactly its bytes and decodes back.

use protocol_pololu::DecodeError;
use protocol_pololu::device::maestro::{
    MaestroEvent, MaestroModel, MaestroModelKind, MaestroSettings,
};
use protocol_pololu::maestro::{
    Addressing, Framing, MaestroCommand, POLOLU_START, Packet, TargetBlock,
};
use protocol_pololu::mini_ssc::MiniSscCommand;
use protocol_pololu::reply::{ErrorSet, Reply, ReplyKind, ScriptStatus};
use protocol_pololu::ssc::{ServoParameters, SscCommand};
use protocol_pololu::wire::crc7;
use serde_json::Value;

const VECTORS: &str = include_str!("data/vectors.json");

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).expect("hex byte"))
        .collect()
}

fn u(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("missing integer {key} in {v}"))
}

fn u8_(v: &Value, key: &str) -> u8 {
    u8::try_from(u(v, key)).expect("fits u8")
}

fn u16_(v: &Value, key: &str) -> u16 {
    u16::try_from(u(v, key)).expect("fits u16")
}

fn targets(v: &Value) -> Vec<u16> {
    v["targets_qus"]
        .as_array()
        .expect("targets")
        .iter()
        .map(|t| u16::try_from(t.as_u64().expect("int")).expect("u16"))
        .collect()
}

/// Builds the Maestro command a vector describes, from its inputs alone.
fn maestro_command(command: &str, i: &Value) -> MaestroCommand {
    match command {
        "set_target" => MaestroCommand::SetTarget {
            channel: u8_(i, "channel"),
            target: u16_(i, "target_qus"),
        },
        "set_multiple_targets" => {
            let t = targets(i);
            assert_eq!(t.len() as u64, u(i, "count"));
            MaestroCommand::SetMultipleTargets(
                TargetBlock::new(u8_(i, "first_channel"), &t).expect("valid block"),
            )
        }
        "set_speed" => MaestroCommand::SetSpeed {
            channel: u8_(i, "channel"),
            speed: u16_(i, "speed"),
        },
        "set_acceleration" => MaestroCommand::SetAcceleration {
            channel: u8_(i, "channel"),
            acceleration: u16_(i, "acceleration"),
        },
        "set_pwm" => MaestroCommand::SetPwm {
            on_time: u16_(i, "on_time_48ths_us"),
            period: u16_(i, "period_48ths_us"),
        },
        "get_position" => MaestroCommand::GetPosition {
            channel: u8_(i, "channel"),
        },
        "get_moving_state" => MaestroCommand::GetMovingState,
        "get_errors" => MaestroCommand::GetErrors,
        "go_home" => MaestroCommand::GoHome,
        "stop_script" => MaestroCommand::StopScript,
        "restart_script_at_subroutine" => MaestroCommand::RestartScript {
            subroutine: u8_(i, "subroutine"),
        },
        "restart_script_at_subroutine_with_parameter" => {
            MaestroCommand::RestartScriptWithParameter {
                subroutine: u8_(i, "subroutine"),
                parameter: u16_(i, "parameter"),
            }
        }
        "get_script_status" => MaestroCommand::GetScriptStatus,
        other => panic!("unhandled Maestro command {other}"),
    }
}

fn check_maestro(command: &MaestroCommand, framing: Framing, bytes: &[u8]) {
    assert_eq!(command.to_vec(framing).unwrap(), bytes, "{command:?}");
    let mut buf = [0u8; 64];
    let n = command.encode(framing, &mut buf).unwrap();
    assert_eq!(&buf[..n], bytes);
    let (packet, rest) = MaestroCommand::decode(bytes, framing.crc).unwrap();
    let addressing = match command {
        MaestroCommand::MiniSsc(_) => Addressing::Compact,
        _ => framing.addressing,
    };
    assert_eq!(
        packet,
        Packet {
            command: *command,
            addressing
        }
    );
    assert!(rest.is_empty());
    // Every strictly shorter prefix is incomplete, never a different command.
    for cut in 0..bytes.len() {
        assert!(
            matches!(
                MaestroCommand::decode(&bytes[..cut], framing.crc),
                Err(DecodeError::Incomplete { .. })
            ),
            "prefix {cut} of {bytes:02X?}"
        );
    }
}

fn reply_of(command: &str, i: &Value) -> (ReplyKind, Reply) {
    match command {
        "get_position.response" => {
            let v = i
                .get("position_qus")
                .or_else(|| i.get("position_input"))
                .and_then(Value::as_u64)
                .expect("position");
            (ReplyKind::Position, Reply::Position(v as u16))
        }
        "get_moving_state.response" => (
            ReplyKind::MovingState,
            Reply::MovingState(i["moving"].as_bool().expect("bool")),
        ),
        "get_errors.response" => (
            ReplyKind::Errors,
            Reply::Errors(ErrorSet::from_bits(u16_(i, "errors"))),
        ),
        "get_script_status.response" => (
            ReplyKind::ScriptStatus,
            Reply::ScriptStatus(if i["running"].as_bool().expect("bool") {
                ScriptStatus::Running
            } else {
                ScriptStatus::Stopped
            }),
        ),
        other => panic!("unhandled reply {other}"),
    }
}

fn check_ssc(command: &str, i: &Value, bytes: &[u8]) {
    let servo = || u8_(i, "servo");
    if i.get("raw_data_bytes").is_some() {
        // The invalid vector: a 5-byte command 3 whose data byte has bit 7 set.
        assert_eq!(
            SscCommand::decode(bytes),
            Err(DecodeError::NotDataByte {
                offset: 4,
                byte: 0xFE
            })
        );
        return;
    }
    let cmd = match command {
        "set_parameters" => {
            assert_eq!(u(i, "device_id"), 1);
            SscCommand::SetParameters {
                servo: servo(),
                parameters: ServoParameters {
                    on: i["on"].as_bool().unwrap(),
                    reverse: i["reverse"].as_bool().unwrap(),
                    range: u8_(i, "range"),
                },
            }
        }
        "set_speed" => SscCommand::SetSpeed {
            servo: servo(),
            speed: u8_(i, "speed"),
        },
        "set_position_7bit" => SscCommand::SetPosition7Bit {
            servo: servo(),
            position: u8_(i, "position"),
        },
        "set_position_8bit" => SscCommand::SetPosition8Bit {
            servo: servo(),
            position: u8_(i, "position"),
        },
        "set_position_absolute" => {
            let half_us = u16_(i, "position_half_us");
            assert_eq!(f64::from(half_us) / 2.0, i["pulse_us"].as_f64().unwrap());
            SscCommand::SetPositionAbsolute {
                servo: servo(),
                half_us,
            }
        }
        "set_neutral" => SscCommand::SetNeutral {
            servo: servo(),
            half_us: u16_(i, "neutral_half_us"),
        },
        "set_servo_numbers" => SscCommand::SetServoNumbers {
            block: u8_(i, "setting"),
        },
        "show_servo_numbers" => {
            assert_eq!(u(i, "setting"), 16);
            SscCommand::ShowServoNumbers
        }
        other => panic!("unhandled old-controller command {other}"),
    };
    assert_eq!(cmd.to_vec().unwrap(), bytes, "{cmd:?}");
    assert_eq!(SscCommand::decode(bytes).unwrap(), (cmd, &[][..]));
}

#[test]
fn every_vector_encodes_to_its_bytes_and_decodes_back() {
    let vectors: Vec<Value> = serde_json::from_str(VECTORS).expect("valid JSON");
    assert_eq!(vectors.len(), 86, "the spec's vector count");
    let mut checked = 0;
    for v in &vectors {
        let protocol = v["protocol"].as_str().unwrap();
        let command = v["command"].as_str().unwrap();
        let inputs = &v["inputs"];
        let bytes = hex(v["bytes_hex"].as_str().unwrap());
        match (protocol, command) {
            ("pololu-ssc-pololu-mode", c) => check_ssc(c, inputs, &bytes),
            ("pololu-ssc-minissc", _) | ("maestro-minissc", _) => {
                let address = inputs
                    .get("servo")
                    .or_else(|| inputs.get("address"))
                    .and_then(Value::as_u64)
                    .unwrap() as u8;
                let value = inputs
                    .get("position")
                    .or_else(|| inputs.get("value"))
                    .and_then(Value::as_u64)
                    .unwrap();
                if v.get("expect").is_some() {
                    assert_eq!(value, 255);
                    assert!(matches!(
                        MiniSscCommand::decode(&bytes),
                        Err(DecodeError::OutOfRange { value: 255, .. })
                    ));
                    assert!(
                        MiniSscCommand {
                            address,
                            value: 255
                        }
                        .to_vec()
                        .is_err()
                    );
                } else {
                    let m = MiniSscCommand {
                        address,
                        value: value as u8,
                    };
                    assert_eq!(m.to_vec().unwrap(), bytes);
                    assert_eq!(MiniSscCommand::decode(&bytes).unwrap(), (m, &[][..]));
                    if protocol == "maestro-minissc" {
                        check_maestro(&MaestroCommand::MiniSsc(m), Framing::COMPACT, &bytes);
                        check_maestro_minissc_target(inputs, m);
                    }
                }
            }
            ("maestro-compact", "baud_rate_indication") => {
                assert_eq!(bytes, [POLOLU_START]);
                // Decodes back as the baud-rate indication when a command follows it.
                let mut m = MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Mini12));
                let events = m.push_collect(&[bytes[0], 0xA2]);
                assert_eq!(events[0], MaestroEvent::BaudRateIndication);
                assert!(matches!(
                    events[1],
                    MaestroEvent::Executed {
                        command: MaestroCommand::GoHome,
                        ..
                    }
                ));
                assert!(m.errors().is_empty());
            }
            ("maestro-compact", c) if c.ends_with(".response") => {
                let (kind, reply) = reply_of(c, inputs);
                assert_eq!(kind.decode(&bytes).unwrap(), (reply, &[][..]));
                let mut buf = [0u8; 2];
                let n = reply.encode(&mut buf).unwrap();
                assert_eq!(&buf[..n], bytes);
            }
            ("maestro-compact", c) => {
                check_maestro(&maestro_command(c, inputs), Framing::COMPACT, &bytes);
            }
            ("maestro-pololu", c) => {
                let framing = Framing::pololu(u8_(inputs, "device"));
                check_maestro(&maestro_command(c, inputs), framing, &bytes);
            }
            ("maestro-crc7", "crc7") => {
                let msg = hex(inputs["message_hex"].as_str().unwrap());
                assert_eq!(u64::from(crc7(&msg)), u(inputs, "crc"));
                assert_eq!([msg.as_slice(), &[crc7(&msg)]].concat(), bytes);
            }
            ("maestro-crc7", "append_crc") => {
                let (body, crc) = bytes.split_at(bytes.len() - 1);
                assert_eq!(u64::from(crc[0]), u(inputs, "crc"));
                assert_eq!(crc7(body), crc[0]);
                // The body is a packet; decoding with CRC on must accept it and re-encode it
                // with the same CRC byte.
                let (packet, _) = MaestroCommand::decode(&bytes, true).unwrap();
                let framing = Framing {
                    addressing: packet.addressing,
                    crc: true,
                };
                check_maestro(&packet.command, framing, &bytes);
            }
            other => panic!("unhandled vector {other:?}"),
        }
        checked += 1;
    }
    assert_eq!(checked, vectors.len());
}

/// The Maestro Mini SSC vectors state the resulting target under default settings.
fn check_maestro_minissc_target(inputs: &Value, m: MiniSscCommand) {
    let mut settings = MaestroSettings::factory(MaestroModelKind::Mini12);
    if let Some(offset) = inputs.get("mini_ssc_offset").and_then(Value::as_u64) {
        settings.mini_ssc_offset = offset as u8;
    }
    // Open Min/Max so the model reports the mapped value itself.
    for c in &mut settings.channels {
        c.min = 1;
        c.max = 16383;
    }
    let mut model = MaestroModel::new(settings);
    model.push_slice(&m.to_vec().unwrap(), &mut |_| {});
    let channel = inputs
        .get("channel")
        .and_then(Value::as_u64)
        .unwrap_or(u64::from(m.address)) as usize;
    if let Some(expected) = inputs.get("resulting_target_qus").and_then(Value::as_u64) {
        assert_eq!(u64::from(model.target(channel).unwrap()), expected);
    }
    if inputs.get("mini_ssc_offset").is_some() {
        assert_eq!(model.target(channel), Some(6000));
    }
}
