//! Streaming: end to end through a pipe into the device model, pacing on absolute deadlines
//! with a fake clock, and the capture-file round trip.

use std::io::Read;
use std::time::Duration;

use gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use protocol_pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
use protocol_pololu::device::maestro::{
    MaestroEvent, MaestroModel, MaestroModelKind, MaestroSettings,
};
use protocol_pololu::frame::{FrameEncoder, FrameProtocol};
use protocol_pololu::maestro::{Framing, MaestroCommand};
use protocol_pololu::stream::{
    Clock, ManualClock, StreamConfig, StreamError, SystemClock, read_capture, record_capture,
    stream,
};

fn forward_gait() -> PaperGait {
    PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap()
}

fn encoder(protocol: FrameProtocol) -> FrameEncoder {
    let cal = Calibration::uniform(10, 0, ChannelCalibration::hobby_servo()).unwrap();
    FrameEncoder::new(cal, protocol, LimitPolicy::Reject).unwrap()
}

#[test]
fn streaming_through_a_pipe_reaches_the_device_model_within_one_step() {
    let protocol = FrameProtocol::MaestroMultipleTargets(Framing::COMPACT);
    let enc = encoder(protocol);
    let config = StreamConfig::new(500.0, 0.3).unwrap(); // 150 frames, 0.3 s
    let (mut reader, mut writer) = std::io::pipe().unwrap();
    let sender = {
        let enc = enc.clone();
        std::thread::spawn(move || {
            let stats = stream(
                &forward_gait(),
                &enc,
                &config,
                &mut writer,
                &mut SystemClock::new(),
            );
            drop(writer); // EOF for the reader
            stats
        })
    };
    let gait = forward_gait();
    let mut maestro = MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Mini24));
    let mut frame = 0u64;
    let mut expected = vec![0.0; 10];
    let mut worst = 0.0f64;
    let mut buf = [0u8; 256];
    loop {
        let n = reader.read(&mut buf).unwrap();
        if n == 0 {
            break;
        }
        for &byte in &buf[..n] {
            // Byte by byte, so the tracked targets are read right after each frame.
            let mut completed = false;
            maestro.push(byte, &mut |e| match e {
                MaestroEvent::Executed {
                    command: MaestroCommand::SetMultipleTargets(block),
                    ..
                } => {
                    assert_eq!(block.first_channel(), 0);
                    completed = true;
                }
                other => panic!("unexpected event {other:?}"),
            });
            if completed {
                gait.angles(config.time_of(frame), &mut expected).unwrap();
                for (ch, &want) in expected.iter().enumerate() {
                    let qus = maestro.target(ch).unwrap();
                    let got = ChannelCalibration::hobby_servo().angle_rad(f64::from(qus) / 4.0);
                    worst = worst.max((got - want).abs());
                }
                frame += 1;
            }
        }
    }
    let stats = sender.join().unwrap().unwrap();
    assert_eq!(frame, 150);
    assert_eq!(stats.frames, 150);
    assert_eq!(stats.bytes, 150 * 23);
    let step = ChannelCalibration::hobby_servo().quantisation_rad(0.25);
    assert!(
        worst <= step,
        "worst error {worst} rad exceeds one step {step} rad"
    );
    assert!(worst > 0.0, "quantisation is visible");
    assert!(maestro.errors().is_empty());
    // Pacing held roughly on a shared machine (deadlines are absolute, so the mean is exact
    // up to the last frame's lateness).
    assert!((stats.mean_period_s - 0.002).abs() < 0.002, "{stats:?}");
}

/// A clock that wakes up late by a varying amount on every sleep, like a loaded OS.
struct JitteryClock {
    now: Duration,
    k: u64,
}

impl Clock for JitteryClock {
    fn now(&mut self) -> Duration {
        self.now
    }

    fn sleep_until(&mut self, deadline: Duration) {
        self.k += 1;
        let late = Duration::from_micros((self.k * 7919) % 3000); // 0-3 ms
        self.now = self.now.max(deadline) + late;
    }
}

#[test]
fn pacing_uses_absolute_deadlines_so_jitter_does_not_accumulate() {
    let enc = encoder(FrameProtocol::MaestroSetTarget(Framing::COMPACT));
    let config = StreamConfig::new(50.0, 600.0).unwrap(); // 10 minutes, 30000 frames
    let mut clock = JitteryClock {
        now: Duration::from_secs(5),
        k: 0,
    };
    let mut sink = std::io::sink();
    let stats = stream(&forward_gait(), &enc, &config, &mut sink, &mut clock).unwrap();
    assert_eq!(stats.frames, 30_000);
    assert_eq!(stats.bytes, 30_000 * 40);
    // Each wake-up is up to 3 ms late, but never relative to the previous frame: the last
    // frame ends within 3 ms of its own deadline (599.98 s), not 30000 x 1.5 ms later.
    assert!(stats.elapsed_s < 599.98 + 0.003, "{}", stats.elapsed_s);
    assert!(stats.max_lateness_s < 0.003);
    assert!((stats.mean_period_s - 0.02).abs() < 1e-6);
    assert!(stats.min_period_s > 0.017 && stats.max_period_s < 0.023);
    assert!(stats.period_std_s > 1e-4 && stats.period_std_s < 3e-3);
    assert_eq!(stats.overruns, 0);
}

#[test]
fn a_fake_clock_gives_exact_statistics() {
    let enc = encoder(FrameProtocol::SscAbsolute);
    let config = StreamConfig::new(40.0, 1.0).unwrap();
    let mut out = Vec::new();
    let mut clock = ManualClock::default();
    let stats = stream(&forward_gait(), &enc, &config, &mut out, &mut clock).unwrap();
    assert_eq!(stats.frames, 40);
    assert_eq!(out.len(), 40 * 60);
    assert_eq!(stats.mean_period_s, 0.025);
    assert_eq!(stats.min_period_s, 0.025);
    assert_eq!(stats.max_period_s, 0.025);
    assert_eq!(stats.max_lateness_s, 0.0);
    assert_eq!(clock.now(), config.deadline_of(39));
}

#[test]
fn capture_file_round_trip() {
    let dir = std::env::temp_dir().join(format!("protocol-pololu-test-{}", std::process::id()));
    let path = dir.join("nested").join("capture.bin");
    let enc = encoder(FrameProtocol::MaestroMultipleTargets(
        Framing::pololu(12).with_crc(true),
    ));
    let config = StreamConfig::new(50.0, 2.0)
        .unwrap()
        .starting_at(0.25)
        .unwrap();
    let stats = record_capture(&forward_gait(), &enc, &config, &path).unwrap();
    assert_eq!(stats.frames, 100);
    assert_eq!(std::fs::metadata(&path).unwrap().len(), 100 * 26);
    let frames = read_capture(&path, &enc).unwrap();
    assert_eq!(frames.len(), 100);
    let gait = forward_gait();
    let mut want = vec![0.0; 10];
    let half_step = 0.5 * ChannelCalibration::hobby_servo().quantisation_rad(0.25);
    for (k, got) in frames.iter().enumerate() {
        gait.angles(config.time_of(k as u64), &mut want).unwrap();
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() <= half_step * (1.0 + 1e-9));
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mismatches_and_limits_are_reported() {
    let cal = Calibration::uniform(4, 0, ChannelCalibration::hobby_servo()).unwrap();
    let enc = FrameEncoder::new(cal, FrameProtocol::SscAbsolute, LimitPolicy::Reject).unwrap();
    let config = StreamConfig::new(50.0, 0.1).unwrap();
    let err = stream(
        &forward_gait(),
        &enc,
        &config,
        &mut std::io::sink(),
        &mut ManualClock::default(),
    )
    .unwrap_err();
    assert!(matches!(
        err,
        StreamError::JointCountMismatch {
            gait: 10,
            calibration: 4
        }
    ));
    // 80 degrees of amplitude exceeds the hobby servo's 992-2000 us: a typed error at the
    // first frame that leaves the limits, or a reported saturation on request.
    let big = PaperGait::forward_deg(11, 80.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let err = stream(
        &big,
        &encoder(FrameProtocol::SscAbsolute),
        &config,
        &mut std::io::sink(),
        &mut ManualClock::default(),
    )
    .unwrap_err();
    assert!(matches!(err, StreamError::Frame { .. }), "{err}");
    let cal = Calibration::uniform(10, 0, ChannelCalibration::hobby_servo()).unwrap();
    let sat = FrameEncoder::new(cal, FrameProtocol::SscAbsolute, LimitPolicy::Saturate).unwrap();
    let stats = stream(
        &big,
        &sat,
        &config,
        &mut std::io::sink(),
        &mut ManualClock::default(),
    )
    .unwrap();
    assert!(stats.saturated_frames > 0);
    assert!(StreamConfig::new(f64::NAN, 1.0).is_err());
    assert!(StreamConfig::new(50.0, -1.0).is_err());
    assert_eq!(StreamConfig::new(10.0, 0.3).unwrap().frames(), 3);
}
