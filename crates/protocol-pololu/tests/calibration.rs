//! Calibration and frames: closed forms, limits as typed errors or reported saturations, and
//! the encode/decode round trip within one quantisation step.

use approx::assert_relative_eq;
use proptest::prelude::*;
use protocol_pololu::calibration::{
    Calibration, CalibrationError, ChannelCalibration, Direction, JointChannel, LimitPolicy,
};
use protocol_pololu::frame::{CaptureDecoder, FrameEncoder, FrameError, FrameProtocol};
use protocol_pololu::maestro::Framing;

fn servo(direction: Direction) -> ChannelCalibration {
    // 1500 us neutral, 500 us per rad, 1000-2000 us: +-1 rad.
    ChannelCalibration::new(1500.0, 500.0, direction, 1000.0, 2000.0).unwrap()
}

#[test]
fn closed_form_pulses_and_limits() {
    let f = servo(Direction::Forward);
    let r = servo(Direction::Reversed);
    assert_relative_eq!(f.pulse_us(0.3), 1650.0);
    assert_relative_eq!(r.pulse_us(0.3), 1350.0);
    assert_eq!(f.limits_rad(), (-1.0, 1.0));
    assert_eq!(r.limits_rad(), (-1.0, 1.0));
    assert_relative_eq!(f.quantisation_rad(0.25), 0.0005);
    let hobby = ChannelCalibration::hobby_servo();
    assert_relative_eq!(hobby.pulse_us(core::f64::consts::FRAC_PI_2), 2500.0);
}

#[test]
fn invalid_calibrations_are_typed_errors() {
    let bad = |r: Result<ChannelCalibration, CalibrationError>, n: &str| match r {
        Err(CalibrationError::InvalidParameter { name, .. }) => assert_eq!(name, n),
        other => panic!("expected {n} invalid, got {other:?}"),
    };
    bad(
        ChannelCalibration::new(1500.0, 0.0, Direction::Forward, 1000.0, 2000.0),
        "us_per_rad",
    );
    bad(
        ChannelCalibration::new(1500.0, f64::NAN, Direction::Forward, 1000.0, 2000.0),
        "us_per_rad",
    );
    bad(
        ChannelCalibration::new(1500.0, 500.0, Direction::Forward, 2000.0, 1000.0),
        "max_us",
    );
    bad(
        ChannelCalibration::new(2500.0, 500.0, Direction::Forward, 1000.0, 2000.0),
        "neutral_us",
    );
    bad(
        ChannelCalibration::new(1500.0, 500.0, Direction::Forward, 0.0, 2000.0),
        "min_us",
    );
    let j = |channel| JointChannel {
        channel,
        calibration: servo(Direction::Forward),
    };
    assert_eq!(
        Calibration::new(vec![j(0), j(1), j(0)]),
        Err(CalibrationError::DuplicateChannel {
            channel: 0,
            first: 0,
            second: 2
        })
    );
    assert!(matches!(
        Calibration::new(vec![]),
        Err(CalibrationError::JointCount { .. })
    ));
    let scattered = Calibration::new(vec![j(0), j(2)]).unwrap();
    assert_eq!(scattered.consecutive_from(), None);
    assert_eq!(
        FrameEncoder::new(
            scattered,
            FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
            LimitPolicy::Reject
        ),
        Err(FrameError::NotConsecutive)
    );
    // The old controllers cannot send pulses below 250 us.
    let wide = ChannelCalibration::new(1500.0, 500.0, Direction::Forward, 100.0, 2000.0).unwrap();
    assert!(matches!(
        FrameEncoder::new(
            Calibration::uniform(1, 0, wide).unwrap(),
            FrameProtocol::SscAbsolute,
            LimitPolicy::Reject
        ),
        Err(FrameError::LimitsOutsideProtocol { joint: 0, .. })
    ));
    // Maestro channel 24 does not exist.
    assert!(matches!(
        FrameEncoder::new(
            Calibration::uniform(2, 23, wide).unwrap(),
            FrameProtocol::MaestroSetTarget(Framing::COMPACT),
            LimitPolicy::Reject
        ),
        Err(FrameError::ChannelOutOfRange {
            joint: 1,
            channel: 24,
            ..
        })
    ));
}

#[test]
fn out_of_limit_angles_are_errors_or_reported_saturations_never_silent() {
    let cal = Calibration::uniform(3, 0, servo(Direction::Reversed)).unwrap();
    let mut qus = [0u16; 3];
    let angles = [0.0, 1.5, -0.5];
    assert_eq!(
        cal.to_quarter_us(&angles, &mut qus, LimitPolicy::Reject),
        Err(CalibrationError::AngleOutOfRange {
            joint: 1,
            angle_rad: 1.5,
            min_rad: -1.0,
            max_rad: 1.0
        })
    );
    let sat = cal
        .to_quarter_us(&angles, &mut qus, LimitPolicy::Saturate)
        .unwrap();
    assert_eq!(sat.count(), 1);
    assert!(sat.contains(1));
    assert_eq!(sat.joints().collect::<Vec<_>>(), [1]);
    // Reversed: +1.5 rad saturates at the short end, 1000 us; -0.5 rad -> 1750 us.
    assert_eq!(qus, [6000, 4000, 7000]);
    assert!(matches!(
        cal.to_quarter_us(&[0.0, f64::NAN, 0.0], &mut qus, LimitPolicy::Saturate),
        Err(CalibrationError::NotFinite { joint: 1, .. })
    ));
    assert_eq!(
        cal.to_quarter_us(&[0.0; 2], &mut qus, LimitPolicy::Reject),
        Err(CalibrationError::LengthMismatch {
            expected: 3,
            actual: 2
        })
    );
    // Frames report saturation too.
    let enc = FrameEncoder::new(cal, FrameProtocol::SscAbsolute, LimitPolicy::Saturate).unwrap();
    let mut buf = [0u8; 18];
    let out = enc.encode_frame(&angles, &mut buf).unwrap();
    assert!(out.saturation.contains(1));
    // Servo 1 at 1000 us = 2000 half-us = 0x0F 0x50 (high first).
    assert_eq!(&buf[6..12], [0x80, 0x01, 0x04, 0x01, 0x0F, 0x50]);
}

#[test]
fn frame_bytes_match_hand_assembled_commands() {
    let cal = Calibration::uniform(2, 4, servo(Direction::Forward)).unwrap();
    let angles = [0.2, -0.4]; // 1600 us = 6400, 1300 us = 5200
    let set = FrameEncoder::new(
        cal.clone(),
        FrameProtocol::MaestroSetTarget(Framing::pololu(12).with_crc(true)),
        LimitPolicy::Reject,
    )
    .unwrap();
    let mut got = Vec::new();
    set.encode_frame_vec(&angles, &mut got).unwrap();
    let mut want = Vec::new();
    for (ch, t) in [(4u8, 6400u16), (5, 5200)] {
        let body = [0xAA, 12, 0x04, ch, (t & 0x7F) as u8, (t >> 7) as u8];
        want.extend_from_slice(&body);
        want.push(protocol_pololu::wire::crc7(&body));
    }
    assert_eq!(got, want);
    assert_eq!(got.len(), set.frame_len());
    let mut small = [0u8; 3];
    assert!(matches!(
        set.encode_frame(&angles, &mut small),
        Err(FrameError::Encode(
            protocol_pololu::EncodeError::BufferTooSmall { .. }
        ))
    ));
}

fn protocols() -> impl Strategy<Value = FrameProtocol> {
    prop_oneof![
        Just(FrameProtocol::MaestroMultipleTargets(Framing::COMPACT)),
        Just(FrameProtocol::MaestroMultipleTargets(
            Framing::pololu(12).with_crc(true)
        )),
        Just(FrameProtocol::MaestroSetTarget(Framing::COMPACT)),
        Just(FrameProtocol::MaestroSetTarget(
            Framing::pololu(3).with_crc(true)
        )),
        Just(FrameProtocol::SscAbsolute),
    ]
}

proptest! {
    /// Frames decoded by the device model give back the angles within half a pulse step
    /// (rounding to nearest), the step being 0.25 us (Maestro) or 0.5 us (old controllers).
    #[test]
    fn frames_round_trip_within_one_quantisation_step(
        protocol in protocols(),
        frames in prop::collection::vec(prop::collection::vec(-1.0f64..=1.0, 5), 1..5),
        reversed in any::<bool>(),
    ) {
        let dir = if reversed { Direction::Reversed } else { Direction::Forward };
        let cal = Calibration::uniform(5, 2, servo(dir)).unwrap();
        let enc = FrameEncoder::new(cal.clone(), protocol, LimitPolicy::Reject).unwrap();
        let mut bytes = Vec::new();
        for f in &frames {
            enc.encode_frame_vec(f, &mut bytes).unwrap();
        }
        prop_assert_eq!(bytes.len(), frames.len() * enc.frame_len());
        let decoded = CaptureDecoder::decode_all(cal, protocol, &bytes).unwrap();
        prop_assert_eq!(decoded.len(), frames.len());
        let half_step_rad = 0.5 * protocol.step_us() / 500.0;
        for (a, b) in frames.iter().zip(&decoded) {
            for (x, y) in a.iter().zip(b) {
                prop_assert!((x - y).abs() <= half_step_rad * (1.0 + 1e-9), "{} vs {}", x, y);
            }
        }
    }
}
