//! Streaming a gait: sample it at a frame rate, encode each frame, write it to any
//! [`std::io::Write`], paced on absolute deadlines.
//!
//! Frame `k` is sampled at gait time `t_k = start_time_s + k / frame_rate_hz` and written as
//! soon as the clock reaches `origin + k / frame_rate_hz` (origin = the clock when streaming
//! starts). Deadlines are computed from `k`, never accumulated, so lateness of one frame does
//! not shift the next ones and timing does not drift over a long run; a frame that is late is
//! sent at once (never skipped), and counted in [`StreamStats::overruns`] when it is more than
//! one period late.
//!
//! Time is an argument: the pacing uses a [`Clock`], so tests run on a fake clock
//! ([`ManualClock`]) and a dry run records a capture without waiting.

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use gaits::{GaitError, ShapeTrajectory};

use crate::frame::{FrameEncoder, FrameError};

/// Where "now" comes from, and how to wait.
pub trait Clock {
    /// Time since a fixed origin of this clock's choosing (monotonic).
    fn now(&mut self) -> Duration;
    /// Returns once [`now`](Clock::now) has reached `deadline` (at once if it has already).
    fn sleep_until(&mut self, deadline: Duration);
}

/// The real, monotonic clock ([`Instant`]), sleeping with [`std::thread::sleep`].
#[derive(Debug, Clone, Copy)]
pub struct SystemClock {
    origin: Instant,
}

impl SystemClock {
    /// A clock whose origin is now.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SystemClock {
    fn now(&mut self) -> Duration {
        self.origin.elapsed()
    }

    fn sleep_until(&mut self, deadline: Duration) {
        loop {
            let now = self.origin.elapsed();
            match deadline.checked_sub(now) {
                Some(left) if !left.is_zero() => std::thread::sleep(left),
                _ => return,
            }
        }
    }
}

/// A fake clock: time moves only when told to, and `sleep_until` jumps straight to the
/// deadline. For tests and dry runs (recording a capture without waiting).
///
/// # Example
/// ```
/// use std::time::Duration;
/// use protocol_pololu::stream::{Clock, ManualClock};
/// let mut c = ManualClock::default();
/// c.sleep_until(Duration::from_millis(20));
/// c.advance(Duration::from_millis(1));
/// assert_eq!(c.now(), Duration::from_millis(21));
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ManualClock {
    now: Duration,
}

impl ManualClock {
    /// Moves time forward by `by`.
    pub fn advance(&mut self, by: Duration) {
        self.now = self.now.saturating_add(by);
    }
}

impl Clock for ManualClock {
    fn now(&mut self) -> Duration {
        self.now
    }

    fn sleep_until(&mut self, deadline: Duration) {
        self.now = self.now.max(deadline);
    }
}

/// Why streaming failed.
#[non_exhaustive]
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    /// Writing failed.
    #[error("write failed after {frames_sent} frames: {source}")]
    Io {
        /// Frames written completely before the failure.
        frames_sent: u64,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A frame could not be encoded (e.g. an angle outside its limits).
    #[error("frame {frame} (t = {time_s} s): {source}")]
    Frame {
        /// Frame index.
        frame: u64,
        /// Gait time of the frame, s.
        time_s: f64,
        /// What was wrong.
        #[source]
        source: FrameError,
    },
    /// The gait could not be evaluated.
    #[error("gait evaluation failed at t = {time_s} s: {source}")]
    Gait {
        /// Gait time, s.
        time_s: f64,
        /// The gait's error.
        #[source]
        source: GaitError,
    },
    /// The gait's joint count differs from the calibration's.
    #[error("the gait has {gait} joints but the calibration has {calibration}")]
    JointCountMismatch {
        /// Joints of the gait.
        gait: usize,
        /// Joints of the calibration.
        calibration: usize,
    },
    /// A stream setting is unusable.
    #[error("stream setting {name} = {value} is invalid: {why}")]
    InvalidConfig {
        /// Setting name.
        name: &'static str,
        /// The value.
        value: f64,
        /// What is required.
        why: &'static str,
    },
    /// Opening the serial port failed.
    #[cfg(feature = "serialport")]
    #[error("cannot open serial port {path}: {source}")]
    Port {
        /// The port's name.
        path: String,
        /// The serial port error.
        #[source]
        source: serialport::Error,
    },
}

/// Longest stream accepted, in seconds (about 31 years: keeps every deadline representable).
pub const MAX_DURATION_S: f64 = 1.0e9;

/// What to stream.
///
/// # Example
/// ```
/// use protocol_pololu::stream::StreamConfig;
/// let c = StreamConfig::new(50.0, 2.0).unwrap();
/// assert_eq!(c.frames(), 100);
/// assert!(StreamConfig::new(0.0, 2.0).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamConfig {
    frame_rate_hz: f64,
    frames: u64,
    start_time_s: f64,
}

impl StreamConfig {
    /// `ceil(duration_s * frame_rate_hz)` frames at `frame_rate_hz` (> 0), starting at gait
    /// time 0. Typical rates: 50 Hz (one frame per 20 ms servo period).
    ///
    /// # Errors
    /// [`StreamError::InvalidConfig`] for a non-finite or non-positive rate, or a duration
    /// that is negative, not finite or above [`MAX_DURATION_S`].
    pub fn new(frame_rate_hz: f64, duration_s: f64) -> Result<Self, StreamError> {
        if !frame_rate_hz.is_finite() || frame_rate_hz <= 0.0 || frame_rate_hz > 1.0e6 {
            return Err(StreamError::InvalidConfig {
                name: "frame_rate_hz",
                value: frame_rate_hz,
                why: "must be finite, > 0 and at most 1e6",
            });
        }
        if !duration_s.is_finite() || !(0.0..=MAX_DURATION_S).contains(&duration_s) {
            return Err(StreamError::InvalidConfig {
                name: "duration_s",
                value: duration_s,
                why: "must be finite and in 0..=1e9",
            });
        }
        // Round away representation noise (e.g. 0.3 * 10.0 = 3.0000000000000004).
        let frames = (duration_s * frame_rate_hz * (1.0 - 1e-12)).ceil() as u64;
        Ok(Self {
            frame_rate_hz,
            frames,
            start_time_s: 0.0,
        })
    }

    /// The same stream starting at gait time `start_time_s` (finite, default 0).
    ///
    /// # Errors
    /// [`StreamError::InvalidConfig`] if `start_time_s` is not finite.
    pub fn starting_at(self, start_time_s: f64) -> Result<Self, StreamError> {
        if !start_time_s.is_finite() {
            return Err(StreamError::InvalidConfig {
                name: "start_time_s",
                value: start_time_s,
                why: "must be finite",
            });
        }
        Ok(Self {
            start_time_s,
            ..self
        })
    }

    /// Frame rate, Hz.
    pub fn frame_rate_hz(&self) -> f64 {
        self.frame_rate_hz
    }

    /// Nominal frame period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.frame_rate_hz
    }

    /// Number of frames.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Gait time of the first frame, s.
    pub fn start_time_s(&self) -> f64 {
        self.start_time_s
    }

    /// Gait time of frame `k`, s.
    pub fn time_of(&self, k: u64) -> f64 {
        self.start_time_s + k as f64 / self.frame_rate_hz
    }

    /// Deadline of frame `k` after the stream's origin.
    pub fn deadline_of(&self, k: u64) -> Duration {
        // k <= frames <= 1e9 * 1e6 < 2^53-ish, and k / rate <= MAX_DURATION_S + 1 period.
        Duration::try_from_secs_f64(k as f64 / self.frame_rate_hz).unwrap_or(Duration::MAX)
    }
}

/// Statistics of the achieved frame timing. Times are measured with the stream's [`Clock`]
/// when each frame's write returned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StreamStats {
    /// Frames written.
    pub frames: u64,
    /// Bytes written.
    pub bytes: u64,
    /// The nominal period, s.
    pub nominal_period_s: f64,
    /// Mean interval between successive frames, s (0 with fewer than 2 frames).
    pub mean_period_s: f64,
    /// Shortest interval, s.
    pub min_period_s: f64,
    /// Longest interval, s.
    pub max_period_s: f64,
    /// Standard deviation of the intervals, s.
    pub period_std_s: f64,
    /// Largest delay of a write's start after its deadline, s.
    pub max_lateness_s: f64,
    /// Frames whose write started more than one period after their deadline.
    pub overruns: u64,
    /// Frames in which at least one joint was saturated ([`crate::calibration::LimitPolicy::Saturate`]).
    pub saturated_frames: u64,
    /// Time from the origin to the end of the last write, s.
    pub elapsed_s: f64,
}

/// Welford accumulator for the frame intervals.
#[derive(Default)]
struct Intervals {
    n: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Intervals {
    fn add(&mut self, x: f64) {
        self.n += 1;
        if self.n == 1 {
            self.min = x;
            self.max = x;
        } else {
            self.min = self.min.min(x);
            self.max = self.max.max(x);
        }
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }
}

/// Streams `gait` through `encoder` to `writer`, paced by `clock` (see the module docs).
/// Allocates two buffers before the first frame and nothing per frame.
///
/// # Errors
/// [`StreamError::JointCountMismatch`]; [`StreamError::Gait`] if the gait fails;
/// [`StreamError::Frame`] if a frame cannot be encoded; [`StreamError::Io`] if writing fails.
///
/// # Example
/// ```
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// use protocol_pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
/// use protocol_pololu::frame::{FrameEncoder, FrameProtocol};
/// use protocol_pololu::maestro::Framing;
/// use protocol_pololu::stream::{ManualClock, StreamConfig, stream};
/// let gait = gaits::PaperGait::forward_deg(11, 30.0, 1.0, gaits::one_wavelength_phase_lag(11))?;
/// let cal = Calibration::uniform(10, 0, ChannelCalibration::hobby_servo())?;
/// let enc = FrameEncoder::new(
///     cal,
///     FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
///     LimitPolicy::Reject,
/// )?;
/// let mut bytes = Vec::new();
/// let stats = stream(&gait, &enc, &StreamConfig::new(50.0, 1.0)?, &mut bytes, &mut ManualClock::default())?;
/// assert_eq!(stats.frames, 50);
/// assert_eq!(bytes.len(), 50 * 23);
/// assert!((stats.mean_period_s - 0.02).abs() < 1e-9);
/// # Ok(())
/// # }
/// ```
pub fn stream<G, W, C>(
    gait: &G,
    encoder: &FrameEncoder,
    config: &StreamConfig,
    writer: &mut W,
    clock: &mut C,
) -> Result<StreamStats, StreamError>
where
    G: ShapeTrajectory + ?Sized,
    W: Write + ?Sized,
    C: Clock + ?Sized,
{
    let n = encoder.calibration().joint_count();
    if gait.joint_count() != n {
        return Err(StreamError::JointCountMismatch {
            gait: gait.joint_count(),
            calibration: n,
        });
    }
    let mut angles = vec![0.0; n];
    let mut buf = vec![0u8; encoder.frame_len()];
    let period = config.period_s();
    let mut stats = StreamStats {
        nominal_period_s: period,
        ..StreamStats::default()
    };
    let mut intervals = Intervals::default();
    let origin = clock.now();
    let mut previous_end: Option<Duration> = None;
    for k in 0..config.frames() {
        let time_s = config.time_of(k);
        gait.angles(time_s, &mut angles)
            .map_err(|source| StreamError::Gait { time_s, source })?;
        let out = encoder
            .encode_frame(&angles, &mut buf)
            .map_err(|source| StreamError::Frame {
                frame: k,
                time_s,
                source,
            })?;
        let deadline = origin.saturating_add(config.deadline_of(k));
        clock.sleep_until(deadline);
        let start = clock.now();
        writer
            .write_all(&buf[..out.len])
            .and_then(|()| writer.flush())
            .map_err(|source| StreamError::Io {
                frames_sent: stats.frames,
                source,
            })?;
        let end = clock.now();
        let lateness = start.saturating_sub(deadline).as_secs_f64();
        stats.max_lateness_s = stats.max_lateness_s.max(lateness);
        if lateness > period {
            stats.overruns += 1;
        }
        if !out.saturation.is_empty() {
            stats.saturated_frames += 1;
        }
        if let Some(prev) = previous_end {
            intervals.add(end.saturating_sub(prev).as_secs_f64());
        }
        previous_end = Some(end);
        stats.frames += 1;
        stats.bytes += out.len as u64;
        stats.elapsed_s = end.saturating_sub(origin).as_secs_f64();
    }
    if intervals.n > 0 {
        stats.mean_period_s = intervals.mean;
        stats.min_period_s = intervals.min;
        stats.max_period_s = intervals.max;
        stats.period_std_s = (intervals.m2 / intervals.n as f64).sqrt();
    }
    Ok(stats)
}

/// Dry run: streams `gait` into a capture file at `path` (raw bytes, exactly what a port
/// would carry; parent directories are created) without waiting, on a [`ManualClock`].
/// [`read_capture`] turns it back into joint angles.
///
/// # Errors
/// As [`stream`]; [`StreamError::Io`] if the file cannot be created or written.
pub fn record_capture<G: ShapeTrajectory + ?Sized>(
    gait: &G,
    encoder: &FrameEncoder,
    config: &StreamConfig,
    path: &Path,
) -> Result<StreamStats, StreamError> {
    let io = |source| StreamError::Io {
        frames_sent: 0,
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    let stats = stream(gait, encoder, config, &mut w, &mut ManualClock::default())?;
    w.flush().map_err(|source| StreamError::Io {
        frames_sent: stats.frames,
        source,
    })?;
    Ok(stats)
}

/// Reads a capture written by [`record_capture`] (or any recording of a port) and decodes it
/// into frames of joint angles (rad), one vector per frame.
///
/// # Errors
/// [`StreamError::Io`] if the file cannot be read; [`StreamError::Frame`] (frame 0) if the
/// calibration does not suit the protocol.
pub fn read_capture(path: &Path, encoder: &FrameEncoder) -> Result<Vec<Vec<f64>>, StreamError> {
    let bytes = std::fs::read(path).map_err(|source| StreamError::Io {
        frames_sent: 0,
        source,
    })?;
    crate::frame::CaptureDecoder::decode_all(
        encoder.calibration().clone(),
        encoder.protocol(),
        &bytes,
    )
    .map_err(|source| StreamError::Frame {
        frame: 0,
        time_s: 0.0,
        source,
    })
}

/// Opens a real serial port at 8-N-1, `baud_rate` bps, no flow control (feature
/// `serialport`). The port implements [`Write`], so it goes straight to [`stream`].
///
/// Maestro: in "UART, detect baud rate" mode send [`crate::maestro::POLOLU_START`] first; on
/// the USB Command Port the rate is irrelevant. Old controllers auto-detect about
/// 2000-40000 bps (spec §7.10).
///
/// # Errors
/// [`StreamError::Port`] if the port cannot be opened.
#[cfg(feature = "serialport")]
pub fn open_serial_port(
    path: &str,
    baud_rate: u32,
) -> Result<Box<dyn serialport::SerialPort>, StreamError> {
    serialport::new(path, baud_rate)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(Duration::from_secs(1))
        .open()
        .map_err(|source| StreamError::Port {
            path: path.to_owned(),
            source,
        })
}
