//! Streaming: end to end through a pipe into the device model, pacing on absolute deadlines
//! with a fake clock, cancellation, failures and the safe pose, controller polling, and the
//! capture-file round trip.
//!
//! The angle source is a travelling sine wave written here, `a_i(t) = A sin(2 pi f t + i
//! lag)`, so the tests compare what the device model decodes with a closed form.

use std::collections::VecDeque;
use std::io::Read;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use proptest::prelude::*;
use protocol_pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
use protocol_pololu::device::maestro::{
    MaestroEvent, MaestroModel, MaestroModelKind, MaestroSettings,
};
use protocol_pololu::frame::{CaptureDecoder, FrameEncoder, FrameProtocol};
use protocol_pololu::maestro::{Framing, MaestroCommand};
use protocol_pololu::reply::MaestroError;
use protocol_pololu::stream::{
    Action, Clock, Duplex, ManualClock, SafePose, StreamConfig, StreamEnd, StreamError, Streamer,
    SystemClock, WriteOnly, read_capture, record_capture, run,
};

const JOINTS: usize = 10;

/// The travelling wave of amplitude `amplitude_rad`, 1 Hz, 2 pi / 11 between joints.
fn wave(t: f64, amplitude_rad: f64, out: &mut [f64]) {
    for (i, a) in out.iter_mut().enumerate() {
        *a = amplitude_rad
            * (std::f64::consts::TAU * t + i as f64 * std::f64::consts::TAU / 11.0).sin();
    }
}

/// 30 degrees of amplitude: inside the hobby servo's limits.
fn source(t: f64, out: &mut [f64]) -> Result<(), std::convert::Infallible> {
    wave(t, 30f64.to_radians(), out);
    Ok(())
}

fn encoder(protocol: FrameProtocol) -> FrameEncoder {
    let cal = Calibration::uniform(JOINTS, 0, ChannelCalibration::hobby_servo()).unwrap();
    FrameEncoder::new(cal, protocol, LimitPolicy::Reject).unwrap()
}

type Source = fn(f64, &mut [f64]) -> Result<(), std::convert::Infallible>;

fn streamer(protocol: FrameProtocol, config: StreamConfig) -> Streamer<Source> {
    Streamer::new(
        source as Source,
        encoder(protocol),
        config,
        SafePose::Neutral,
    )
    .unwrap()
}

fn neutral_frame(enc: &FrameEncoder) -> Vec<u8> {
    let mut v = Vec::new();
    enc.encode_frame_vec(&[0.0; JOINTS], &mut v).unwrap();
    v
}

#[test]
fn streaming_through_a_pipe_reaches_the_device_model_within_one_step() {
    let protocol = FrameProtocol::MaestroMultipleTargets(Framing::COMPACT);
    let config = StreamConfig::new(500.0, 0.3).unwrap(); // 150 frames, 0.3 s
    let (mut reader, writer) = std::io::pipe().unwrap();
    let sender = std::thread::spawn(move || {
        let mut s = streamer(protocol, config);
        let mut t = WriteOnly(writer);
        let stats = run(&mut s, &mut t, &mut SystemClock::new(), &mut ());
        drop(t); // EOF for the reader
        stats
    });
    let mut maestro = MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Mini24));
    let mut frame = 0u64;
    let mut expected = vec![0.0; JOINTS];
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
                if frame < 150 {
                    source(config.time_of(frame), &mut expected).unwrap();
                } else {
                    expected.fill(0.0); // the safe pose
                }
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
    assert_eq!(frame, 151, "150 frames and the safe pose");
    assert_eq!(stats.frames, 150);
    assert_eq!(stats.bytes, 151 * 23);
    assert!(stats.safe_pose_sent);
    assert_eq!(stats.end, Some(StreamEnd::Finished));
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
    let config = StreamConfig::new(50.0, 600.0).unwrap(); // 10 minutes, 30000 frames
    let mut s = streamer(FrameProtocol::MaestroSetTarget(Framing::COMPACT), config);
    let mut clock = JitteryClock {
        now: Duration::from_secs(5),
        k: 0,
    };
    let stats = run(&mut s, &mut WriteOnly(std::io::sink()), &mut clock, &mut ()).unwrap();
    assert_eq!(stats.frames, 30_000);
    assert_eq!(stats.bytes, 30_001 * 40);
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
    let config = StreamConfig::new(40.0, 1.0).unwrap();
    let mut s = streamer(FrameProtocol::SscAbsolute, config);
    let mut out = Vec::new();
    let mut clock = ManualClock::default();
    let stats = run(&mut s, &mut WriteOnly(&mut out), &mut clock, &mut ()).unwrap();
    assert_eq!(stats.frames, 40);
    assert_eq!(out.len(), 41 * 60);
    assert_eq!(stats.mean_period_s, 0.025);
    assert_eq!(stats.min_period_s, 0.025);
    assert_eq!(stats.max_period_s, 0.025);
    assert_eq!(stats.max_lateness_s, 0.0);
    assert_eq!(clock.now(), config.deadline_of(39));
    assert!(out.ends_with(&neutral_frame(s.encoder())));
}

#[test]
fn the_state_machine_sleeps_to_absolute_deadlines_and_cancels_to_the_safe_pose() {
    let config = StreamConfig::until_cancelled(50.0).unwrap();
    let mut s = streamer(
        FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
        config,
    );
    let origin = Duration::from_secs(3);
    // Frame 0 at once, then a sleep to origin + 20 ms.
    assert!(matches!(s.poll(origin), Action::Write(b) if b.len() == 23));
    assert_eq!(
        s.poll(origin + Duration::from_millis(1)),
        Action::SleepUntil(origin + Duration::from_millis(20))
    );
    // Woken 7 ms late: frame 1 goes now, and frame 2 is still due at 40 ms.
    assert!(matches!(
        s.poll(origin + Duration::from_millis(27)),
        Action::Write(_)
    ));
    assert_eq!(
        s.poll(origin + Duration::from_millis(28)),
        Action::SleepUntil(origin + Duration::from_millis(40))
    );
    s.cancel();
    let safe = neutral_frame(s.encoder());
    assert_eq!(
        s.poll(origin + Duration::from_millis(29)),
        Action::Write(&safe[..])
    );
    assert_eq!(s.poll(origin + Duration::from_millis(30)), Action::Done);
    assert_eq!(s.poll(origin + Duration::from_millis(31)), Action::Done);
    let stats = s.stats();
    assert_eq!(stats.frames, 2);
    assert_eq!(stats.end, Some(StreamEnd::Cancelled));
    assert!(stats.safe_pose_sent);
    assert!((stats.max_lateness_s - 0.007).abs() < 1e-12);
    assert!(s.take_error().is_none());
}

#[test]
fn a_cancel_flag_ends_a_real_time_stream_at_the_safe_pose() {
    let config = StreamConfig::until_cancelled(100.0).unwrap();
    let mut s = streamer(
        FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
        config,
    );
    let flag = AtomicBool::new(false);
    let mut out = Vec::new();
    std::thread::scope(|scope| {
        scope.spawn(|| {
            std::thread::sleep(Duration::from_millis(100));
            flag.store(true, std::sync::atomic::Ordering::SeqCst);
        });
        let stats = run(
            &mut s,
            &mut WriteOnly(&mut out),
            &mut SystemClock::new(),
            &mut &flag,
        )
        .unwrap();
        assert_eq!(stats.end, Some(StreamEnd::Cancelled));
        assert!(stats.frames >= 2, "{stats:?}");
        assert_eq!(out.len() as u64, (stats.frames + 1) * 23);
    });
    assert!(out.ends_with(&neutral_frame(s.encoder())));
}

#[test]
fn a_frame_outside_the_limits_ends_the_stream_at_the_safe_pose() {
    // 80 degrees of amplitude exceeds the hobby servo's 992-2000 us: a typed error at the
    // first frame that leaves the limits, and the safe pose after the frames sent so far.
    let big = |t: f64, out: &mut [f64]| -> Result<(), std::convert::Infallible> {
        wave(t, 80f64.to_radians(), out);
        Ok(())
    };
    let config = StreamConfig::new(50.0, 1.0).unwrap();
    let enc = encoder(FrameProtocol::SscAbsolute);
    let safe = SafePose::Angles(vec![0.1; JOINTS]);
    let mut s = Streamer::new(big, enc.clone(), config, safe).unwrap();
    let mut out = Vec::new();
    let failure = run(
        &mut s,
        &mut WriteOnly(&mut out),
        &mut ManualClock::default(),
        &mut (),
    )
    .unwrap_err();
    let StreamError::Frame { frame, .. } = failure.error else {
        panic!("{failure}");
    };
    assert!(failure.stats.safe_pose_sent, "{failure}");
    assert!(failure.to_string().contains("safe pose sent"), "{failure}");
    assert_eq!(failure.stats.end, Some(StreamEnd::Failed));
    assert_eq!(failure.stats.frames, frame);
    assert_eq!(out.len(), (frame as usize + 1) * 60);
    let mut pose = Vec::new();
    enc.encode_frame_vec(&[0.1; JOINTS], &mut pose).unwrap();
    assert!(out.ends_with(&pose));
    // The same gait saturated on request: every frame sent, saturations counted.
    let cal = Calibration::uniform(JOINTS, 0, ChannelCalibration::hobby_servo()).unwrap();
    let sat = FrameEncoder::new(cal, FrameProtocol::SscAbsolute, LimitPolicy::Saturate).unwrap();
    let mut s = Streamer::new(big, sat, config, SafePose::Neutral).unwrap();
    let stats = run(
        &mut s,
        &mut WriteOnly(std::io::sink()),
        &mut ManualClock::default(),
        &mut (),
    )
    .unwrap();
    assert_eq!(stats.frames, 50);
    assert!(stats.saturated_frames > 0);
    // A safe pose outside the limits is refused when the streamer is made.
    let err = Streamer::new(
        big,
        enc.clone(),
        config,
        SafePose::Angles(vec![2.0; JOINTS]),
    )
    .unwrap_err();
    assert!(matches!(err, StreamError::SafePose { .. }), "{err}");
    let err = Streamer::new(big, enc, config, SafePose::Angles(vec![0.0; 3])).unwrap_err();
    assert!(matches!(err, StreamError::SafePose { .. }), "{err}");
}

#[test]
fn a_failing_source_and_a_failing_port_are_reported() {
    #[derive(Debug, thiserror::Error)]
    #[error("no angles after 0.1 s")]
    struct Exhausted;
    let short = |t: f64, out: &mut [f64]| {
        if t > 0.1 {
            return Err(Exhausted);
        }
        out.fill(0.0);
        Ok(())
    };
    let config = StreamConfig::new(50.0, 1.0).unwrap();
    let enc = encoder(FrameProtocol::SscAbsolute);
    let mut s = Streamer::new(short, enc.clone(), config, SafePose::Neutral).unwrap();
    let f = run(
        &mut s,
        &mut WriteOnly(std::io::sink()),
        &mut ManualClock::default(),
        &mut (),
    )
    .unwrap_err();
    assert!(matches!(f.error, StreamError::Source { .. }), "{f}");
    assert!(f.to_string().contains("no angles after 0.1 s"), "{f}");
    assert_eq!(f.stats.frames, 6); // t = 0, 0.02, ..., 0.1
    assert!(f.stats.safe_pose_sent);

    // A port that fails after 100 bytes: the frame fails, the safe pose too (not sent).
    struct Breaks(usize);
    impl std::io::Write for Breaks {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.0 < b.len() {
                return Err(std::io::ErrorKind::BrokenPipe.into());
            }
            self.0 -= b.len();
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let mut s = streamer(FrameProtocol::SscAbsolute, config);
    let f = run(
        &mut s,
        &mut WriteOnly(Breaks(100)),
        &mut ManualClock::default(),
        &mut (),
    )
    .unwrap_err();
    assert!(
        matches!(f.error, StreamError::Io { frames_sent: 1, .. }),
        "{f}"
    );
    assert!(!f.stats.safe_pose_sent);
    assert!(f.to_string().contains("safe pose not sent"), "{f}");
    // A port that fails for one frame but takes the safe pose.
    let mut s = streamer(FrameProtocol::SscAbsolute, config);
    let mut clock = ManualClock::default();
    let safe = neutral_frame(s.encoder());
    assert!(matches!(s.poll(clock.now()), Action::Write(_)));
    s.write_failed(std::io::ErrorKind::TimedOut.into());
    clock.advance(Duration::from_millis(1));
    assert_eq!(s.poll(clock.now()), Action::Write(&safe[..]));
    assert_eq!(s.poll(clock.now()), Action::Done);
    assert!(s.stats().safe_pose_sent);
    assert_eq!(s.stats().frames, 0);
    assert!(matches!(s.take_error(), Some(StreamError::Io { .. })));
}

/// A Maestro on a fake port: records what is written, answers from a queue (time-out when
/// empty).
#[derive(Default)]
struct FakeMaestro {
    written: Vec<u8>,
    replies: VecDeque<u8>,
}

impl std::io::Read for FakeMaestro {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.replies.len());
        if n == 0 {
            return Err(std::io::ErrorKind::TimedOut.into());
        }
        for b in buf.iter_mut().take(n) {
            *b = self.replies.pop_front().unwrap_or_default();
        }
        Ok(n)
    }
}

impl std::io::Write for FakeMaestro {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.written.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn get_errors_is_polled_decoded_and_a_silent_controller_is_left_alone() {
    let protocol = FrameProtocol::MaestroMultipleTargets(Framing::COMPACT);
    let config = StreamConfig::new(100.0, 2.5).unwrap(); // 250 frames
    let mut s = streamer(protocol, config)
        .with_preamble(&[0xAA])
        .poll_errors_every(Duration::from_secs(1));
    // Replies: no errors (after frame 0, t = 0), Serial Overrun = bit 1 (after frame 100,
    // t = 1 s), nothing after frame 200 (t = 2 s).
    let mut port = Duplex(FakeMaestro {
        replies: VecDeque::from([0x00, 0x00, 0x02, 0x00]),
        ..FakeMaestro::default()
    });
    let stats = run(&mut s, &mut port, &mut ManualClock::default(), &mut ()).unwrap();
    assert_eq!(stats.replies, 2);
    assert_eq!(stats.missed_replies, 1, "the third query times out");
    assert!(
        stats
            .controller_errors
            .contains(MaestroError::SerialOverrun)
    );
    assert_eq!(stats.controller_errors.bits(), 0x0002);
    let w = &port.0.written;
    // Preamble, frame 0, query, ..., frame 100, query, ..., frame 200, query (unanswered:
    // no more queries, not even the final one), ..., frame 249, safe pose.
    let queries = w.iter().filter(|&&b| b == 0xA1).count();
    assert_eq!(queries, 3);
    assert_eq!(w.len(), 1 + 251 * 23 + 3);
    assert_eq!(w[0], 0xAA);
    assert_eq!(w[1 + 23], 0xA1, "the first query follows frame 0");
    assert_eq!(w[1 + 101 * 23 + 1], 0xA1, "the second follows frame 100");
    assert!(w.ends_with(&neutral_frame(s.encoder())));
    // Every frame still decodes to the wave (the queries are whole commands in between).
    let frames =
        CaptureDecoder::decode_all(s.encoder().calibration().clone(), protocol, &w[1..]).unwrap();
    assert_eq!(frames.len(), 251);
    // The old controllers never answer: no query is ever sent.
    let mut s = streamer(FrameProtocol::SscAbsolute, config).poll_errors_every(Duration::ZERO);
    let mut port = Duplex(FakeMaestro::default());
    let stats = run(&mut s, &mut port, &mut ManualClock::default(), &mut ()).unwrap();
    assert_eq!(stats.replies + stats.missed_replies, 0);
    assert_eq!(port.0.written.len(), 251 * 60);
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "protocol-pololu-test-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn capture_file_round_trip() {
    let dir = scratch("capture");
    let path = dir.join("capture.bin");
    let protocol = FrameProtocol::MaestroMultipleTargets(Framing::pololu(12).with_crc(true));
    let config = StreamConfig::new(50.0, 2.0)
        .unwrap()
        .starting_at(0.25)
        .unwrap();
    let mut s = streamer(protocol, config);
    let stats = record_capture(&mut s, &path, u64::MAX).unwrap();
    assert_eq!(stats.frames, 100);
    assert_eq!(std::fs::metadata(&path).unwrap().len(), 101 * 26);
    let frames = read_capture(&path, s.encoder()).unwrap();
    assert_eq!(frames.len(), 101);
    let mut want = vec![0.0; JOINTS];
    let half_step = 0.5 * ChannelCalibration::hobby_servo().quantisation_rad(0.25);
    for (k, got) in frames.iter().enumerate() {
        if k < 100 {
            source(config.time_of(k as u64), &mut want).unwrap();
        } else {
            want.fill(0.0);
        }
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() <= half_step * (1.0 + 1e-9));
        }
    }
    // No temporary file is left behind.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_capture_that_fails_or_is_too_large_leaves_an_existing_file_alone() {
    let dir = scratch("keep");
    let path = dir.join("keep.bin");
    std::fs::write(&path, b"precious").unwrap();
    // The frame at t = 0.5 s leaves the limits: found before the file is touched.
    let late = |t: f64, out: &mut [f64]| -> Result<(), std::convert::Infallible> {
        out.fill(if t >= 0.5 { 3.0 } else { 0.0 });
        Ok(())
    };
    let config = StreamConfig::new(10.0, 1.0).unwrap();
    let enc = encoder(FrameProtocol::SscAbsolute);
    let mut s = Streamer::new(late, enc.clone(), config, SafePose::Neutral).unwrap();
    let err = record_capture(&mut s, &path, u64::MAX).unwrap_err();
    assert!(matches!(err, StreamError::Frame { frame: 5, .. }), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), b"precious");
    // Over the byte cap: refused before writing.
    let mut s = streamer(FrameProtocol::SscAbsolute, config);
    let err = record_capture(&mut s, &path, 10 * 60).unwrap_err();
    assert!(
        matches!(err, StreamError::InvalidConfig { name: "max_bytes", value, .. } if value == 660.0),
        "{err}"
    );
    assert_eq!(std::fs::read(&path).unwrap(), b"precious");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    // Within the cap: replaced.
    let mut s = streamer(FrameProtocol::SscAbsolute, config);
    record_capture(&mut s, &path, 11 * 60).unwrap();
    assert_eq!(std::fs::metadata(&path).unwrap().len(), 660);
    // A stream until cancelled cannot be recorded (it has no end to check).
    let mut s = streamer(
        FrameProtocol::SscAbsolute,
        StreamConfig::until_cancelled(10.0).unwrap(),
    );
    assert!(record_capture(&mut s, &path, u64::MAX).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn configs_are_validated() {
    assert!(StreamConfig::new(f64::NAN, 1.0).is_err());
    assert!(StreamConfig::new(50.0, -1.0).is_err());
    assert!(StreamConfig::new(1e-300, 1.0).is_err());
    assert!(StreamConfig::until_cancelled(1e-300).is_err());
    assert!(StreamConfig::new(2e6, 1.0).is_err());
    assert!(StreamConfig::new(50.0, 2e9).is_err());
    assert_eq!(StreamConfig::new(10.0, 0.3).unwrap().frames(), Some(3));
    assert_eq!(StreamConfig::until_cancelled(10.0).unwrap().frames(), None);
}

#[test]
fn protocol_names_have_one_spelling_each() {
    use protocol_pololu::frame::UnknownProtocol;
    // maestro-pololu is Set Multiple Targets with Pololu addressing (device 12), as in the
    // command line; the old example parsed it as Set Target.
    let p: FrameProtocol = "maestro-pololu".parse().unwrap();
    assert_eq!(
        p,
        FrameProtocol::MaestroMultipleTargets(Framing::pololu(12))
    );
    let mut buf = Vec::new();
    encoder(p)
        .encode_frame_vec(&[0.0; JOINTS], &mut buf)
        .unwrap();
    assert_eq!(&buf[..5], &[0xAA, 12, 0x1F, 10, 0]);
    assert_eq!(
        p.with_device_number(5),
        FrameProtocol::MaestroMultipleTargets(Framing::pololu(5))
    );
    assert_eq!(p.with_device_number(5).name(), Some("maestro-pololu"));
    for name in FrameProtocol::NAMES {
        let p: FrameProtocol = name.parse().unwrap();
        assert_eq!(p.name(), Some(name));
        assert_eq!(p.to_string(), name);
    }
    for bad in ["maestro", "Maestro-Compact", "ssc ", "", "set-target"] {
        let err: UnknownProtocol = bad.parse::<FrameProtocol>().unwrap_err();
        assert!(err.to_string().contains("maestro-compact"), "{err}");
    }
    assert_eq!(
        FrameProtocol::MaestroMultipleTargets(Framing::COMPACT.with_crc(true)).name(),
        None
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Cancelling after any number of frames writes exactly those frames and then the safe
    /// pose; every write starts at or after its own deadline `k / rate`.
    #[test]
    fn cancel_after_any_frame_ends_with_the_safe_pose(
        rate in 1.0f64..2000.0,
        cancel_after in 0u64..200,
        late_us in 0u64..5000,
    ) {
        let config = StreamConfig::until_cancelled(rate).unwrap();
        let mut s = streamer(FrameProtocol::MaestroSetTarget(Framing::COMPACT), config);
        let mut clock = ManualClock::default();
        let mut out = Vec::new();
        let mut writes = 0u64;
        loop {
            if writes == cancel_after {
                s.cancel();
            }
            let now = clock.now();
            match s.poll(now) {
                Action::Write(b) => {
                    if writes < cancel_after {
                        prop_assert!(now >= config.deadline_of(writes));
                    }
                    out.extend_from_slice(b);
                    writes += 1;
                    clock.advance(Duration::from_micros(late_us));
                }
                Action::SleepUntil(t) => {
                    prop_assert!(t > now);
                    clock.sleep_until(t);
                }
                Action::Query { .. } => prop_assert!(false, "no polling configured"),
                Action::Done => break,
            }
        }
        prop_assert_eq!(s.stats().frames, cancel_after);
        prop_assert_eq!(out.len() as u64, (cancel_after + 1) * 40);
        prop_assert!(out.ends_with(&neutral_frame(s.encoder())));
        prop_assert_eq!(s.stats().end, Some(StreamEnd::Cancelled));
    }
}
