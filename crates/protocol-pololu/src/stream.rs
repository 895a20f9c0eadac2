//! Streaming joint angles to a controller: a sans-IO, cancellable state machine
//! ([`Streamer`]) and a small blocking driver ([`run`]) for any [`Transport`] and [`Clock`].
//!
//! # The state machine
//! [`Streamer::poll`] takes the time and answers what to do next ([`Action`]): write these
//! bytes, ask the controller this and read that many reply bytes, sleep until this deadline,
//! or done. It never reads a clock, sleeps or touches a port; the caller does, and reports
//! back: the next `poll(now)` after a [`Action::Write`] means the write ended at `now`;
//! [`Streamer::write_failed`] means it did not happen; [`Streamer::reply`] hands over the
//! reply to an [`Action::Query`] (or says none came).
//!
//! # Timing
//! Frame `k` is sampled at source time `t_k = start_time_s + k / frame_rate_hz` and due at
//! `origin + k / frame_rate_hz` (origin = the `now` of the first poll). Deadlines are computed
//! from `k`, never accumulated, so lateness of one frame does not shift the next ones and
//! timing does not drift over a long run; a late frame is sent at once (never skipped), and
//! counted in [`StreamStats::overruns`] when it is more than one period late.
//!
//! # Ending
//! Whatever ends the stream (the last frame, [`Streamer::cancel`], an angle outside the
//! calibration, a failing source, a failed write), the last bytes written are the **safe
//! pose** ([`SafePose`]: every joint at its neutral pulse, or given angles), encoded and
//! checked when the streamer is made so that it cannot fail at the end.
//! [`StreamStats::safe_pose_sent`] says whether it was written.
//!
//! # Angles
//! Angles come from an [`AngleSource`]: any closure `FnMut(time_s, &mut [f64]) -> Result<(),
//! E>` is one. A `gaits` trajectory is `|t, out| gait.angles(t, out)`.

use std::io::{Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use crate::frame::{FrameEncoder, FrameError, FrameProtocol};
use crate::maestro::MaestroCommand;
use crate::reply::{ErrorSet, Reply, ReplyKind};

/// A boxed error of an [`AngleSource`].
pub type SourceError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Where the joint angles come from: `angles(t, out)` fills `out` (one angle per joint, rad)
/// for source time `t` (s). Implemented by every closure
/// `FnMut(f64, &mut [f64]) -> Result<(), E>` whose error converts into a [`SourceError`].
pub trait AngleSource {
    /// Fills `out` with the joint angles (rad) at time `time_s` (s).
    ///
    /// # Errors
    /// Whatever the source cannot evaluate; the stream ends (with the safe pose).
    fn angles(&mut self, time_s: f64, out: &mut [f64]) -> Result<(), SourceError>;
}

impl<F, E> AngleSource for F
where
    F: FnMut(f64, &mut [f64]) -> Result<(), E>,
    E: Into<SourceError>,
{
    fn angles(&mut self, time_s: f64, out: &mut [f64]) -> Result<(), SourceError> {
        self(time_s, out).map_err(Into::into)
    }
}

/// Where "now" comes from, and how to wait.
pub trait Clock {
    /// Time since a fixed origin of this clock's choosing (monotonic).
    fn now(&mut self) -> Duration;
    /// Waits until [`now`](Clock::now) reaches `deadline` (at once if it has already). It may
    /// return earlier (e.g. to let a cancellation through): [`run`] polls again.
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

/// Why streaming failed, or could not start.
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
        /// Source time of the frame, s.
        time_s: f64,
        /// What was wrong.
        #[source]
        source: FrameError,
    },
    /// The angle source failed.
    #[error("the angle source failed at t = {time_s} s: {source}")]
    Source {
        /// Source time, s.
        time_s: f64,
        /// The source's error.
        #[source]
        source: SourceError,
    },
    /// The safe pose cannot be encoded with this calibration.
    #[error("the safe pose cannot be sent: {source}")]
    SafePose {
        /// What was wrong.
        #[source]
        source: FrameError,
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
/// Lowest frame rate accepted, Hz (one frame every 1000 s).
pub const MIN_FRAME_RATE_HZ: f64 = 1.0e-3;
/// Highest frame rate accepted, Hz.
pub const MAX_FRAME_RATE_HZ: f64 = 1.0e6;

/// What to stream: a frame rate, a number of frames (or until cancelled) and a start time.
///
/// # Example
/// ```
/// use protocol_pololu::stream::StreamConfig;
/// let c = StreamConfig::new(50.0, 2.0).unwrap();
/// assert_eq!(c.frames(), Some(100));
/// assert!(StreamConfig::new(0.0, 2.0).is_err());
/// assert!(StreamConfig::until_cancelled(1e-300).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamConfig {
    frame_rate_hz: f64,
    frames: Option<u64>,
    start_time_s: f64,
}

fn check_rate(frame_rate_hz: f64) -> Result<(), StreamError> {
    if frame_rate_hz.is_finite() && (MIN_FRAME_RATE_HZ..=MAX_FRAME_RATE_HZ).contains(&frame_rate_hz)
    {
        Ok(())
    } else {
        Err(StreamError::InvalidConfig {
            name: "frame_rate_hz",
            value: frame_rate_hz,
            why: "must be finite and from 1e-3 to 1e6 frames per second",
        })
    }
}

impl StreamConfig {
    /// `ceil(duration_s * frame_rate_hz)` frames at `frame_rate_hz`, starting at source time
    /// 0. Typical rates: 50 Hz (one frame per 20 ms servo period).
    ///
    /// # Errors
    /// [`StreamError::InvalidConfig`] for a rate outside [`MIN_FRAME_RATE_HZ`] to
    /// [`MAX_FRAME_RATE_HZ`] or not finite, or a duration that is negative, not finite or
    /// above [`MAX_DURATION_S`].
    pub fn new(frame_rate_hz: f64, duration_s: f64) -> Result<Self, StreamError> {
        check_rate(frame_rate_hz)?;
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
            frames: Some(frames),
            start_time_s: 0.0,
        })
    }

    /// Frames at `frame_rate_hz` until [`Streamer::cancel`] (or [`MAX_DURATION_S`]).
    ///
    /// # Errors
    /// [`StreamError::InvalidConfig`] for a rate as in [`StreamConfig::new`].
    pub fn until_cancelled(frame_rate_hz: f64) -> Result<Self, StreamError> {
        check_rate(frame_rate_hz)?;
        Ok(Self {
            frame_rate_hz,
            frames: None,
            start_time_s: 0.0,
        })
    }

    /// The same stream starting at source time `start_time_s` (finite, default 0).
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

    /// Number of frames (`None`: until cancelled).
    pub fn frames(&self) -> Option<u64> {
        self.frames
    }

    /// Most frames this stream can send: [`frames`](Self::frames), or [`MAX_DURATION_S`] of
    /// frames when it runs until cancelled.
    pub fn max_frames(&self) -> u64 {
        self.frames
            .unwrap_or((MAX_DURATION_S * self.frame_rate_hz).ceil() as u64)
    }

    /// Source time of the first frame, s.
    pub fn start_time_s(&self) -> f64 {
        self.start_time_s
    }

    /// Source time of frame `k`, s.
    pub fn time_of(&self, k: u64) -> f64 {
        self.start_time_s + k as f64 / self.frame_rate_hz
    }

    /// Deadline of frame `k` after the stream's origin (saturating at [`Duration::MAX`]).
    pub fn deadline_of(&self, k: u64) -> Duration {
        Duration::try_from_secs_f64(k as f64 / self.frame_rate_hz).unwrap_or(Duration::MAX)
    }
}

/// The pose sent last, whatever ends the stream.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum SafePose {
    /// Every joint at angle 0 (its neutral pulse).
    #[default]
    Neutral,
    /// These angles (rad, one per joint).
    Angles(Vec<f64>),
}

/// Why the stream ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamEnd {
    /// Every frame was sent.
    Finished,
    /// [`Streamer::cancel`] was called.
    Cancelled,
    /// An error ended it (see [`Streamer::take_error`]).
    Failed,
}

/// Statistics of the stream. Times are the `now` given to [`Streamer::poll`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StreamStats {
    /// Frames written (the safe pose not counted).
    pub frames: u64,
    /// Bytes written (preamble, frames, queries and the safe pose).
    pub bytes: u64,
    /// The nominal period, s.
    pub nominal_period_s: f64,
    /// Mean interval between the ends of successive frames, s (0 with fewer than 2 frames).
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
    /// Time from the origin to the end of the last frame's write, s.
    pub elapsed_s: f64,
    /// Controller queries answered.
    pub replies: u64,
    /// Controller queries that got no (or a malformed) answer; polling stops after the first.
    pub missed_replies: u64,
    /// Every error flag the controller reported (union over all replies).
    pub controller_errors: ErrorSet,
    /// The flags of the last reply.
    pub last_controller_errors: ErrorSet,
    /// Whether the safe pose was written.
    pub safe_pose_sent: bool,
    /// Why the stream ended (`None` while it runs).
    pub end: Option<StreamEnd>,
}

/// What the caller does next (from [`Streamer::poll`]).
#[derive(Debug, PartialEq, Eq)]
pub enum Action<'a> {
    /// Write these bytes (all of them, then flush), then poll again.
    Write(&'a [u8]),
    /// Write `bytes`, read exactly `reply_len` bytes back and give them to
    /// [`Streamer::reply`] (or `None` if they did not come), then poll again.
    Query {
        /// The query.
        bytes: &'a [u8],
        /// Bytes of the answer.
        reply_len: usize,
    },
    /// Nothing to do before this time (relative to the caller's clock, like `now`).
    SleepUntil(Duration),
    /// The stream is over: see [`Streamer::stats`] and [`Streamer::take_error`].
    Done,
}

/// Welford accumulator for the frame intervals.
#[derive(Debug, Default, Clone, Copy)]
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

#[derive(Debug, Clone, Copy, PartialEq)]
enum Pending {
    None,
    Preamble,
    Frame {
        deadline: Duration,
        start: Duration,
        len: usize,
        saturated: bool,
    },
    Query,
    Safe,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Preamble,
    Running,
    /// The final controller query (if polling), then the safe pose.
    FinalQuery,
    Safe,
    Done,
}

/// What [`Streamer::poll`] answers, without the borrow.
enum Next {
    Done,
    Preamble,
    Frame(usize),
    Safe,
    Sleep(Duration),
    Query,
}

/// The controller query the streamer sends now and then.
#[derive(Debug, Clone, PartialEq)]
struct Polling {
    query: Vec<u8>,
    every: Duration,
    next: Duration,
}

/// The sans-IO streamer (see the module docs). Allocates its buffers when made and nothing
/// per frame.
///
/// # Example
/// ```
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// use std::time::Duration;
/// use protocol_pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
/// use protocol_pololu::frame::{FrameEncoder, FrameProtocol};
/// use protocol_pololu::stream::{Action, SafePose, StreamConfig, Streamer};
/// let cal = Calibration::uniform(2, 0, ChannelCalibration::hobby_servo())?;
/// let enc = FrameEncoder::new(cal, "maestro-compact".parse()?, LimitPolicy::Reject)?;
/// let source = |t: f64, out: &mut [f64]| -> Result<(), std::convert::Infallible> {
///     out.fill(0.1 * t);
///     Ok(())
/// };
/// let mut s = Streamer::new(source, enc, StreamConfig::new(10.0, 0.2)?, SafePose::Neutral)?;
/// let mut now = Duration::ZERO;
/// let mut written = Vec::new();
/// loop {
///     match s.poll(now) {
///         Action::Write(b) => written.extend_from_slice(b),
///         Action::SleepUntil(t) => now = t,
///         Action::Query { .. } => unreachable!("no polling configured"),
///         Action::Done => break,
///     }
/// }
/// // Two frames of 7 bytes (t = 0 and 0.1 s), then the safe pose.
/// assert_eq!(written.len(), 3 * 7);
/// assert!(s.stats().safe_pose_sent);
/// assert_eq!(now, Duration::from_millis(100));
/// # Ok(())
/// # }
/// ```
pub struct Streamer<S> {
    source: S,
    encoder: FrameEncoder,
    config: StreamConfig,
    preamble: Vec<u8>,
    safe_frame: Vec<u8>,
    buf: Vec<u8>,
    angles: Vec<f64>,
    polling: Option<Polling>,
    phase: Phase,
    pending: Pending,
    origin: Option<Duration>,
    previous_end: Option<Duration>,
    k: u64,
    cancelled: bool,
    error: Option<StreamError>,
    stats: StreamStats,
    intervals: Intervals,
}

impl<S> core::fmt::Debug for Streamer<S> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Streamer")
            .field("encoder", &self.encoder)
            .field("config", &self.config)
            .field("phase", &self.phase)
            .field("next_frame", &self.k)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl<S: AngleSource> Streamer<S> {
    /// A streamer of `source` through `encoder`, paced by `config`, ending at `safe`.
    ///
    /// # Errors
    /// [`StreamError::SafePose`] if the safe pose has the wrong length or leaves the
    /// calibration's limits (it is encoded once, here).
    pub fn new(
        source: S,
        encoder: FrameEncoder,
        config: StreamConfig,
        safe: SafePose,
    ) -> Result<Self, StreamError> {
        let n = encoder.calibration().joint_count();
        let pose = match safe {
            SafePose::Neutral => vec![0.0; n],
            SafePose::Angles(a) => a,
        };
        let mut safe_frame = Vec::with_capacity(encoder.frame_len());
        encoder
            .encode_frame_vec(&pose, &mut safe_frame)
            .map_err(|source| StreamError::SafePose { source })?;
        Ok(Self {
            source,
            buf: vec![0u8; encoder.frame_len()],
            angles: vec![0.0; n],
            encoder,
            config,
            preamble: Vec::new(),
            safe_frame,
            polling: None,
            phase: Phase::Preamble,
            pending: Pending::None,
            origin: None,
            previous_end: None,
            k: 0,
            cancelled: false,
            error: None,
            stats: StreamStats {
                nominal_period_s: config.period_s(),
                ..StreamStats::default()
            },
            intervals: Intervals::default(),
        })
    }

    /// Bytes written once before the first frame (e.g. [`crate::maestro::POLOLU_START`], the
    /// baud-rate indication of a Maestro in "UART, detect baud rate" mode).
    pub fn with_preamble(mut self, bytes: &[u8]) -> Self {
        self.preamble = bytes.to_vec();
        self
    }

    /// Asks a Maestro for its error flags (Get Errors, 2-byte reply) every `every`, and once
    /// more before the safe pose; the flags land in [`StreamStats::controller_errors`]. A
    /// controller that does not answer is not asked again. No effect for the old
    /// controllers, which never answer.
    pub fn poll_errors_every(mut self, every: Duration) -> Self {
        if let FrameProtocol::MaestroMultipleTargets(f) | FrameProtocol::MaestroSetTarget(f) =
            self.encoder.protocol()
        {
            let command = MaestroCommand::GetErrors;
            let mut query = vec![0u8; command.encoded_len(f)];
            if command.encode(f, &mut query).is_ok() {
                self.polling = Some(Polling {
                    query,
                    every,
                    next: Duration::ZERO,
                });
            }
        }
        self
    }

    /// The encoder.
    pub fn encoder(&self) -> &FrameEncoder {
        &self.encoder
    }

    /// The configuration.
    pub fn config(&self) -> &StreamConfig {
        &self.config
    }

    /// The bytes of the safe pose.
    pub fn safe_frame(&self) -> &[u8] {
        &self.safe_frame
    }

    /// Statistics so far.
    pub fn stats(&self) -> &StreamStats {
        &self.stats
    }

    /// Whether the stream is over.
    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// The error that ended the stream, once (`None` if it did not fail).
    pub fn take_error(&mut self) -> Option<StreamError> {
        self.error.take()
    }

    /// Ends the stream at the next poll: the safe pose is the next write (after the final
    /// controller query when polling).
    pub fn cancel(&mut self) {
        self.cancelled = true;
    }

    /// The last [`Action::Write`] or [`Action::Query`] failed: the stream ends (a failed
    /// frame still tries the safe pose; a failed safe pose is recorded as not sent).
    pub fn write_failed(&mut self, error: std::io::Error) {
        let pending = std::mem::replace(&mut self.pending, Pending::None);
        let fail = |s: &mut Self, e| {
            if s.error.is_none() {
                s.error = Some(StreamError::Io {
                    frames_sent: s.stats.frames,
                    source: e,
                });
            }
            s.stats.end = Some(StreamEnd::Failed);
        };
        match pending {
            Pending::Safe => {
                fail(self, error);
                self.phase = Phase::Done;
            }
            Pending::Query => {
                // The port failed: no final query, straight to the safe pose.
                self.polling = None;
                fail(self, error);
                self.phase = Phase::Safe;
            }
            _ => {
                fail(self, error);
                self.polling = None;
                self.phase = Phase::Safe;
            }
        }
    }

    /// The answer to the last [`Action::Query`] (`None`: it did not come in time).
    pub fn reply(&mut self, answer: Option<&[u8]>) {
        if self.pending != Pending::Query {
            return;
        }
        self.pending = Pending::None;
        if let Some(p) = &self.polling {
            self.stats.bytes += p.query.len() as u64;
        }
        match answer.map(|b| ReplyKind::Errors.decode(b)) {
            Some(Ok((Reply::Errors(set), _))) => {
                self.stats.replies += 1;
                self.stats.last_controller_errors = set;
                self.stats.controller_errors =
                    ErrorSet::from_bits(self.stats.controller_errors.bits() | set.bits());
            }
            _ => {
                self.stats.missed_replies += 1;
                self.polling = None;
            }
        }
    }

    fn fail(&mut self, error: StreamError) {
        self.error = Some(error);
        self.stats.end = Some(StreamEnd::Failed);
        self.phase = Phase::FinalQuery;
    }

    fn finish(&mut self, now: Duration) {
        match std::mem::replace(&mut self.pending, Pending::None) {
            Pending::None => {}
            Pending::Preamble => self.stats.bytes += self.preamble.len() as u64,
            Pending::Frame {
                deadline,
                start,
                len,
                saturated,
            } => {
                let period = self.config.period_s();
                let lateness = start.saturating_sub(deadline).as_secs_f64();
                self.stats.max_lateness_s = self.stats.max_lateness_s.max(lateness);
                if lateness > period {
                    self.stats.overruns += 1;
                }
                if saturated {
                    self.stats.saturated_frames += 1;
                }
                if let Some(prev) = self.previous_end {
                    self.intervals.add(now.saturating_sub(prev).as_secs_f64());
                    self.stats.mean_period_s = self.intervals.mean;
                    self.stats.min_period_s = self.intervals.min;
                    self.stats.max_period_s = self.intervals.max;
                    self.stats.period_std_s = (self.intervals.m2 / self.intervals.n as f64).sqrt();
                }
                self.previous_end = Some(now);
                self.stats.frames += 1;
                self.stats.bytes += len as u64;
                let origin = self.origin.unwrap_or_default();
                self.stats.elapsed_s = now.saturating_sub(origin).as_secs_f64();
            }
            // A query without a reply call: no answer.
            Pending::Query => {
                self.pending = Pending::Query;
                self.reply(None);
            }
            Pending::Safe => {
                self.stats.safe_pose_sent = true;
                self.stats.bytes += self.safe_frame.len() as u64;
                self.phase = Phase::Done;
            }
        }
    }

    /// What to do at time `now` (the caller's clock; see the module docs).
    pub fn poll(&mut self, now: Duration) -> Action<'_> {
        match self.step(now) {
            Next::Done => Action::Done,
            Next::Preamble => Action::Write(&self.preamble),
            Next::Frame(len) => Action::Write(&self.buf[..len]),
            Next::Safe => Action::Write(&self.safe_frame),
            Next::Sleep(t) => Action::SleepUntil(t),
            Next::Query => Action::Query {
                bytes: self.polling.as_ref().map_or(&[][..], |p| &p.query),
                reply_len: ReplyKind::Errors.len(),
            },
        }
    }

    fn step(&mut self, now: Duration) -> Next {
        self.finish(now);
        let origin = *self.origin.get_or_insert(now);
        loop {
            match self.phase {
                Phase::Done => return Next::Done,
                Phase::Preamble => {
                    self.phase = Phase::Running;
                    if !self.preamble.is_empty() {
                        self.pending = Pending::Preamble;
                        return Next::Preamble;
                    }
                }
                Phase::FinalQuery => {
                    self.phase = Phase::Safe;
                    if self.polling.is_some() {
                        self.pending = Pending::Query;
                        return Next::Query;
                    }
                }
                Phase::Safe => {
                    self.pending = Pending::Safe;
                    return Next::Safe;
                }
                Phase::Running => {
                    if self.cancelled {
                        self.stats.end = Some(StreamEnd::Cancelled);
                        self.phase = Phase::FinalQuery;
                        continue;
                    }
                    if self.k >= self.config.max_frames() {
                        self.stats.end = Some(StreamEnd::Finished);
                        self.phase = Phase::FinalQuery;
                        continue;
                    }
                    let deadline = origin.saturating_add(self.config.deadline_of(self.k));
                    if now < deadline {
                        if let Some(p) = &mut self.polling
                            && self.k > 0
                            && now >= p.next
                        {
                            p.next = now.saturating_add(p.every);
                            self.pending = Pending::Query;
                            return Next::Query;
                        }
                        return Next::Sleep(deadline);
                    }
                    let time_s = self.config.time_of(self.k);
                    if let Err(source) = self.source.angles(time_s, &mut self.angles) {
                        self.fail(StreamError::Source { time_s, source });
                        continue;
                    }
                    match self.encoder.encode_frame(&self.angles, &mut self.buf) {
                        Ok(out) => {
                            self.pending = Pending::Frame {
                                deadline,
                                start: now,
                                len: out.len,
                                saturated: !out.saturation.is_empty(),
                            };
                            self.k += 1;
                            return Next::Frame(out.len);
                        }
                        Err(source) => {
                            let frame = self.k;
                            self.fail(StreamError::Frame {
                                frame,
                                time_s,
                                source,
                            });
                        }
                    }
                }
            }
        }
    }

    /// Checks every frame of the stream without writing or waiting (a dry pass over the
    /// source and the calibration), so that a stream can be refused before a port or file
    /// is opened. Returns the bytes the stream will write (preamble, frames, safe pose;
    /// queries not counted). Consumes nothing: the streamer is unchanged.
    ///
    /// # Errors
    /// [`StreamError::InvalidConfig`] for a stream that runs until cancelled (it has no end
    /// to check); the first [`StreamError::Source`] or [`StreamError::Frame`].
    pub fn check_all(&mut self) -> Result<u64, StreamError> {
        let Some(frames) = self.config.frames() else {
            return Err(StreamError::InvalidConfig {
                name: "frames",
                value: f64::INFINITY,
                why: "a stream until cancelled cannot be checked in advance",
            });
        };
        for k in 0..frames {
            let time_s = self.config.time_of(k);
            self.source
                .angles(time_s, &mut self.angles)
                .map_err(|source| StreamError::Source { time_s, source })?;
            self.encoder
                .encode_frame(&self.angles, &mut self.buf)
                .map_err(|source| StreamError::Frame {
                    frame: k,
                    time_s,
                    source,
                })?;
        }
        Ok(self.preamble.len() as u64
            + frames * self.encoder.frame_len() as u64
            + self.safe_frame.len() as u64)
    }
}

/// What the blocking driver writes to and reads replies from.
pub trait Transport {
    /// Writes all of `bytes` and flushes.
    ///
    /// # Errors
    /// The I/O error; the stream ends.
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()>;
    /// Reads exactly `buf.len()` reply bytes. The default cannot read
    /// ([`std::io::ErrorKind::Unsupported`]).
    ///
    /// # Errors
    /// The I/O error (a time-out: no reply).
    fn receive(&mut self, buf: &mut [u8]) -> std::io::Result<()> {
        let _ = buf;
        Err(std::io::ErrorKind::Unsupported.into())
    }
}

/// A write-only [`Transport`] (a file, a pipe, a `Vec<u8>`).
#[derive(Debug)]
pub struct WriteOnly<W>(pub W);

impl<W: Write> Transport for WriteOnly<W> {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.0.write_all(bytes)?;
        self.0.flush()
    }
}

/// A [`Transport`] that also reads replies (a serial port, whose read time-out bounds the
/// wait for a reply).
#[derive(Debug)]
pub struct Duplex<P>(pub P);

impl<P: Read + Write> Transport for Duplex<P> {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.0.write_all(bytes)?;
        self.0.flush()
    }
    fn receive(&mut self, buf: &mut [u8]) -> std::io::Result<()> {
        self.0.read_exact(buf)
    }
}

impl<T: Transport + ?Sized> Transport for &mut T {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        (**self).send(bytes)
    }
    fn receive(&mut self, buf: &mut [u8]) -> std::io::Result<()> {
        (**self).receive(buf)
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        (**self).send(bytes)
    }
    fn receive(&mut self, buf: &mut [u8]) -> std::io::Result<()> {
        (**self).receive(buf)
    }
}

/// What [`run`] asks between actions: whether to cancel, and where to report progress.
pub trait Control {
    /// Whether the stream should end now (checked before every poll).
    fn cancelled(&mut self) -> bool {
        false
    }
    /// Called after every write, before every sleep and at the end with the statistics so
    /// far (a write is counted at the poll after it).
    fn progress(&mut self, stats: &StreamStats) {
        let _ = stats;
    }
}

/// No cancellation, no progress.
impl Control for () {}

/// Cancelled once the flag is set.
impl Control for &std::sync::atomic::AtomicBool {
    fn cancelled(&mut self) -> bool {
        self.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// A failed stream: the error and the statistics (whether the safe pose was sent).
#[derive(Debug, thiserror::Error)]
#[error("{error} ({})", if .stats.safe_pose_sent { "safe pose sent" } else { "safe pose not sent" })]
pub struct StreamFailure {
    /// What ended the stream.
    #[source]
    pub error: StreamError,
    /// Statistics up to the failure (boxed: keeps the `Result` small).
    pub stats: Box<StreamStats>,
}

/// Runs `streamer` to its end against `transport`, paced by `clock`, asking `control` to
/// cancel before every step. The blocking driver of the state machine.
///
/// # Errors
/// [`StreamFailure`] when the stream ended with an error (after trying the safe pose).
///
/// # Example
/// ```
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// use protocol_pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
/// use protocol_pololu::frame::FrameEncoder;
/// use protocol_pololu::stream::{ManualClock, SafePose, StreamConfig, Streamer, WriteOnly, run};
/// let cal = Calibration::uniform(10, 0, ChannelCalibration::hobby_servo())?;
/// let enc = FrameEncoder::new(cal, "maestro-compact".parse()?, LimitPolicy::Reject)?;
/// let wave = |t: f64, out: &mut [f64]| -> Result<(), std::convert::Infallible> {
///     for (i, a) in out.iter_mut().enumerate() {
///         *a = 0.5 * (std::f64::consts::TAU * t + 0.6 * i as f64).sin();
///     }
///     Ok(())
/// };
/// let mut s = Streamer::new(wave, enc, StreamConfig::new(50.0, 1.0)?, SafePose::Neutral)?;
/// let mut bytes = Vec::new();
/// let stats = run(&mut s, &mut WriteOnly(&mut bytes), &mut ManualClock::default(), &mut ())?;
/// assert_eq!(stats.frames, 50);
/// assert_eq!(bytes.len(), 51 * 23); // 50 frames and the safe pose
/// assert!((stats.mean_period_s - 0.02).abs() < 1e-9);
/// # Ok(())
/// # }
/// ```
pub fn run<S, T, C, K>(
    streamer: &mut Streamer<S>,
    transport: &mut T,
    clock: &mut C,
    control: &mut K,
) -> Result<StreamStats, StreamFailure>
where
    S: AngleSource,
    T: Transport + ?Sized,
    C: Clock + ?Sized,
    K: Control + ?Sized,
{
    let mut reply = [0u8; 8];
    loop {
        if control.cancelled() {
            streamer.cancel();
        }
        let now = clock.now();
        match streamer.poll(now) {
            Action::Write(bytes) => {
                if let Err(e) = transport.send(bytes) {
                    streamer.write_failed(e);
                }
                control.progress(streamer.stats());
            }
            Action::Query { bytes, reply_len } => {
                let n = reply_len.min(reply.len());
                match transport.send(bytes) {
                    Err(e) => streamer.write_failed(e),
                    Ok(()) => {
                        let got = transport.receive(&mut reply[..n]).is_ok();
                        streamer.reply(got.then_some(&reply[..n]));
                    }
                }
            }
            Action::SleepUntil(deadline) => {
                // The last write is accounted now (at this poll): report it before waiting.
                control.progress(streamer.stats());
                clock.sleep_until(deadline);
            }
            Action::Done => break,
        }
    }
    control.progress(streamer.stats());
    let stats = *streamer.stats();
    match streamer.take_error() {
        Some(error) => Err(StreamFailure {
            error,
            stats: Box::new(stats),
        }),
        None => Ok(stats),
    }
}

/// Dry run: checks every frame ([`Streamer::check_all`]), refuses a capture over
/// `max_bytes`, then writes the stream unpaced (on a [`ManualClock`]) into a new temporary
/// file next to `path` and renames it onto `path` only when the whole stream (safe pose
/// included) was written. An existing file at `path` is kept until then, and kept as it was
/// if anything fails. Parent directories are not created.
///
/// # Errors
/// As [`Streamer::check_all`]; [`StreamError::InvalidConfig`] (`max_bytes`) for a capture
/// that would be larger; [`StreamFailure`]'s error if writing fails, and
/// [`StreamError::Io`] if the file cannot be made or renamed.
pub fn record_capture<S: AngleSource>(
    streamer: &mut Streamer<S>,
    path: &Path,
    max_bytes: u64,
) -> Result<StreamStats, StreamError> {
    let bytes = streamer.check_all()?;
    if bytes > max_bytes {
        return Err(StreamError::InvalidConfig {
            name: "max_bytes",
            value: bytes as f64,
            why: "the capture would be larger than the byte cap",
        });
    }
    let io = |source| StreamError::Io {
        frames_sent: 0,
        source,
    };
    let (tmp, file) = temporary_next_to(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    let result = run(
        streamer,
        &mut WriteOnly(&mut w),
        &mut ManualClock::default(),
        &mut (),
    );
    let finished = match result {
        Ok(stats) => w
            .into_inner()
            .map_err(|e| e.into_error())
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&tmp, path))
            .map(|()| stats)
            .map_err(|source| StreamError::Io {
                frames_sent: stats.frames,
                source,
            }),
        Err(f) => Err(f.error),
    };
    if finished.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    finished
}

/// A new file `.NAME.PID.N.tmp` in `path`'s directory, created exclusively.
fn temporary_next_to(path: &Path) -> std::io::Result<(std::path::PathBuf, std::fs::File)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"))?;
    let dir = path.parent().unwrap_or(Path::new(""));
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}.{n}.tmp", std::process::id()));
        let tmp = dir.join(tmp_name);
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(e),
        }
    }
}

/// Reads a capture (raw bytes, as a port would carry them) and decodes it into frames of
/// joint angles (rad), one vector per frame (the safe pose is the last frame).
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

/// Opens a real serial port at 8-N-1, `baud_rate` bps, no flow control, with a 100 ms read
/// and write time-out (feature `serialport`). Wrap it in [`Duplex`] for [`run`].
///
/// Maestro: in "UART, detect baud rate" mode send [`crate::maestro::POLOLU_START`] first
/// ([`Streamer::with_preamble`]); on the USB Command Port the rate is irrelevant. Old
/// controllers auto-detect about 2000-40000 bps (spec §7.10).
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
        .timeout(Duration::from_millis(100))
        .open()
        .map_err(|source| StreamError::Port {
            path: path.to_owned(),
            source,
        })
}
