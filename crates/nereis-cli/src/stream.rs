//! `nereis stream`: the scenario's gait to Pololu servo controllers (`nereis::pololu`).
//!
//! Joint `i` of the paper (1-based, between links `i` and `i + 1`) drives channel
//! `first_channel + i - 1` unless the calibration file says otherwise.

use std::path::{Path, PathBuf};

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nereis::pololu::calibration::{
    Calibration, ChannelCalibration, Direction, JointChannel, LimitPolicy,
};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::stream::{
    AngleSource, Clock, Control, ManualClock, SafePose, SourceError, StreamConfig, StreamEnd,
    StreamStats, Streamer, Transport,
};
use serde::Deserialize;

use crate::{CliError, scenario};

/// The arguments of `nereis stream`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("target").required(true).args(["port", "capture"])))]
pub struct StreamArgs {
    /// The scenario file (TOML); its [robot] links and [gait] are streamed, or with [control] the
    /// closed loop (the controller steering the simulated robot, as `nereis simulate` runs it).
    scenario: PathBuf,
    /// A serial port (e.g. /dev/ttyACM0); needs a build with `--features serialport`.
    #[arg(long, value_name = "PATH")]
    port: Option<String>,
    /// Dry run: write the exact bytes to this file, without real-time pacing (written to a
    /// temporary file next to it and renamed when it ends with the safe pose; not a FIFO,
    /// device, link or input file).
    #[arg(long, value_name = "FILE")]
    capture: Option<PathBuf>,
    /// maestro-compact (Set Multiple Targets, Mini Maestro), maestro-pololu (the same with
    /// Pololu addressing, --device), maestro-set-target (one Set Target per joint, every
    /// Maestro) or ssc (absolute positions, the paper's Serial 16-Servo Controller).
    #[arg(long, default_value = "maestro-compact", value_name = "PROTOCOL")]
    protocol: FrameProtocol,
    /// Device number for maestro-pololu.
    #[arg(long, default_value_t = 12)]
    device: u8,
    /// Calibration file (TOML); default: hobby servos on channels 0.. (1500 us neutral,
    /// 2000/pi us per rad, 992-2000 us).
    #[arg(long, value_name = "FILE.toml")]
    calibration: Option<PathBuf>,
    /// Seconds of gait to send (to a port: at most 86400).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Frames per second (0.001 to 1e6).
    #[arg(long, default_value_t = 50.0)]
    rate: f64,
    /// Serial baud rate.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Largest capture file, bytes (frames and the safe pose).
    #[arg(long, default_value_t = DEFAULT_MAX_BYTES, value_name = "N")]
    max_bytes: u64,
}

/// Default of `--max-bytes`: 64 MiB (a 50 Hz Set Multiple Targets stream of 10 joints for
/// about 32 hours).
pub const DEFAULT_MAX_BYTES: u64 = 64 << 20;

/// Longest real-time stream to a port, seconds (one day).
pub const MAX_PORT_SECONDS: f64 = 86_400.0;

/// Calibration values of one channel; unset ones fall back to `[default]`, then to the hobby
/// servo.
#[derive(Clone, Copy, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ChannelSection {
    neutral_us: Option<f64>,
    us_per_rad: Option<f64>,
    direction: Option<DirectionName>,
    min_us: Option<f64>,
    max_us: Option<f64>,
}

#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(rename_all = "lowercase")]
enum DirectionName {
    Forward,
    Reversed,
}

#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointSection {
    /// 1-based joint number.
    joint: usize,
    /// Channel (default `first_channel + joint - 1`).
    channel: Option<u8>,
    neutral_us: Option<f64>,
    us_per_rad: Option<f64>,
    direction: Option<DirectionName>,
    min_us: Option<f64>,
    max_us: Option<f64>,
}

impl JointSection {
    fn values(&self) -> ChannelSection {
        ChannelSection {
            neutral_us: self.neutral_us,
            us_per_rad: self.us_per_rad,
            direction: self.direction,
            min_us: self.min_us,
            max_us: self.max_us,
        }
    }
}

#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CalibrationFile {
    #[serde(default)]
    first_channel: u8,
    #[serde(default)]
    limit: Option<LimitName>,
    #[serde(default)]
    default: ChannelSection,
    #[serde(default)]
    joint: Vec<JointSection>,
}

#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(rename_all = "lowercase")]
enum LimitName {
    Reject,
    Saturate,
}

fn channel(base: &ChannelCalibration, over: &ChannelSection) -> Result<ChannelCalibration, String> {
    let (min, max) = base.limits_us();
    ChannelCalibration::new(
        over.neutral_us.unwrap_or(base.neutral_us()),
        over.us_per_rad.unwrap_or(base.us_per_rad()),
        match over.direction {
            Some(DirectionName::Forward) => Direction::Forward,
            Some(DirectionName::Reversed) => Direction::Reversed,
            None => base.direction(),
        },
        over.min_us.unwrap_or(min),
        over.max_us.unwrap_or(max),
    )
    .map_err(|e| e.to_string())
}

impl CalibrationFile {
    /// The calibration of `joints` joints this file describes. Messages name the key
    /// (`default`, `first_channel`, `joint = N`, `joint N`) without the file; callers prefix it.
    pub(crate) fn build(&self, joints: usize) -> Result<(Calibration, LimitPolicy), String> {
        let default = channel(&ChannelCalibration::hobby_servo(), &self.default)
            .map_err(|m| format!("default: {m}"))?;
        let mut list = Vec::with_capacity(joints);
        for j in 0..joints {
            let channel = u8::try_from(usize::from(self.first_channel) + j)
                .map_err(|_| format!("first_channel + {joints} joints passes channel 255"))?;
            list.push(JointChannel {
                channel,
                calibration: default,
            });
        }
        for j in &self.joint {
            if !(1..=joints).contains(&j.joint) {
                return Err(format!(
                    "joint = {}: expected a joint number from 1 to {joints}",
                    j.joint
                ));
            }
            let slot = &mut list[j.joint - 1];
            if let Some(c) = j.channel {
                slot.channel = c;
            }
            slot.calibration =
                channel(&default, &j.values()).map_err(|m| format!("joint {}: {m}", j.joint))?;
        }
        let policy = match self.limit {
            Some(LimitName::Saturate) => LimitPolicy::Saturate,
            _ => LimitPolicy::Reject,
        };
        let cal = Calibration::new(list).map_err(|e| e.to_string())?;
        Ok((cal, policy))
    }
}

fn calibration(path: Option<&Path>, joints: usize) -> Result<(Calibration, LimitPolicy), CliError> {
    let (file, name) = match path {
        Some(p) => {
            let text = scenario::read_text(p)?;
            let file: CalibrationFile = scenario::parse(p, &text)?;
            (file, p.display().to_string())
        }
        None => (CalibrationFile::default(), "calibration".to_owned()),
    };
    file.build(joints)
        .map_err(|m| CliError::user(format!("{name}: {m}")))
}

fn print_stats(s: &StreamStats) -> Result<(), CliError> {
    outln!(
        "sent {} frames, {} bytes; period mean {:.3} ms (nominal {:.3}); max lateness {:.3} ms; \
         {} overruns; safe pose {}",
        s.frames,
        s.bytes,
        1e3 * s.mean_period_s,
        1e3 * s.nominal_period_s,
        1e3 * s.max_lateness_s,
        s.overruns,
        if s.safe_pose_sent { "sent" } else { "NOT sent" },
    )
}

/// A real-time clock whose sleeps end early once `cancel` is set (the setter unparks the
/// sleeping thread, or the sleep wakes within 50 ms), so a stop is never a period late.
#[derive(Debug)]
pub(crate) struct CancellableClock {
    origin: Instant,
    cancel: Arc<AtomicBool>,
}

impl CancellableClock {
    /// A clock whose origin is now, woken by `cancel`.
    pub(crate) fn new(cancel: Arc<AtomicBool>) -> Self {
        Self {
            origin: Instant::now(),
            cancel,
        }
    }
}

impl Clock for CancellableClock {
    fn now(&mut self) -> Duration {
        self.origin.elapsed()
    }

    fn sleep_until(&mut self, deadline: Duration) {
        while !self.cancel.load(Ordering::SeqCst) {
            let Some(left) = deadline.checked_sub(self.origin.elapsed()) else {
                return;
            };
            if left.is_zero() {
                return;
            }
            std::thread::park_timeout(left.min(Duration::from_millis(50)));
        }
    }
}

/// Asks `streamer` to cancel when the flag is set.
pub(crate) struct Flag<'a>(pub(crate) &'a AtomicBool);

impl Control for Flag<'_> {
    fn cancelled(&mut self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// Sets `flag` (and unparks `thread`) on SIGINT or SIGTERM, from a small background thread.
/// The signals no longer end the process: the stream ends at its safe pose instead.
pub(crate) fn cancel_on_signals(flag: Arc<AtomicBool>, thread: std::thread::Thread) {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build();
    let Ok(runtime) = runtime else {
        return;
    };
    // Register the handlers before returning, so no signal is missed after this call.
    let signals = runtime.block_on(async { Signals::new() });
    std::thread::spawn(move || {
        runtime.block_on(async move {
            signals.recv().await;
        });
        flag.store(true, Ordering::SeqCst);
        thread.unpark();
    });
}

/// SIGINT and SIGTERM (SIGINT only where there is no SIGTERM).
pub(crate) struct Signals {
    #[cfg(unix)]
    term: Option<tokio::signal::unix::Signal>,
    #[cfg(unix)]
    int: Option<tokio::signal::unix::Signal>,
}

impl Signals {
    /// Registers the handlers (inside a tokio runtime).
    pub(crate) fn new() -> Self {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{SignalKind, signal};
            Self {
                term: signal(SignalKind::terminate()).ok(),
                int: signal(SignalKind::interrupt()).ok(),
            }
        }
        #[cfg(not(unix))]
        Self {}
    }

    /// Waits for the first of them.
    pub(crate) async fn recv(mut self) {
        #[cfg(unix)]
        {
            let term = async {
                match self.term.as_mut() {
                    Some(s) => {
                        s.recv().await;
                    }
                    None => std::future::pending().await,
                }
            };
            let int = async {
                match self.int.as_mut() {
                    Some(s) => {
                        s.recv().await;
                    }
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                () = term => {}
                () = int => {}
            }
        }
        #[cfg(not(unix))]
        {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

/// A frame source of any kind (a gait, a closed loop).
type BoxedSource = Box<dyn FnMut(f64, &mut [f64]) -> Result<(), SourceError> + Send>;

/// Runs `nereis stream`.
pub fn run(a: &StreamArgs) -> Result<(), CliError> {
    let (_, s) = scenario::load(&a.scenario)?;
    let links = s.robot.links;
    let user = |e: &dyn std::fmt::Display| CliError::user(format!("{}: {e}", a.scenario.display()));
    // A scenario with [control] streams its closed loop (the controller steering the simulated
    // robot, as `nereis simulate` runs it); any other its gait.
    // A table gait streams its trajectory, a CPG its pattern generator (the console's stream
    // uses the same source).
    let mut source = crate::control::frame_source(&s).map_err(|e| user(&e))?;
    let source: BoxedSource = Box::new(move |t, out| source(t, out).map_err(SourceError::from));
    let protocol = a.protocol.with_device_number(a.device);
    let (cal, policy) = calibration(a.calibration.as_deref(), links - 1)?;
    if let Some(capture) = &a.capture {
        // Checked before anything runs (and again when the capture is renamed into place).
        crate::files::check_output("--capture", capture, &inputs(a))?;
    }
    let encoder = FrameEncoder::new(cal, protocol, policy)
        .map_err(|e| CliError::user(format!("--protocol {}: {e}", a.protocol)))?;
    let config = StreamConfig::new(a.rate, a.seconds)
        .map_err(|e| CliError::user(format!("--rate/--seconds: {e}")))?;
    if a.port.is_some() && a.seconds > MAX_PORT_SECONDS {
        return Err(CliError::user(format!(
            "--seconds {}: a stream to a port lasts at most {MAX_PORT_SECONDS} s (one day)",
            a.seconds
        )));
    }
    let frame_len = encoder.frame_len() as u64;
    let frames = config.frames().unwrap_or_default();
    let bytes = frames.saturating_add(1).saturating_mul(frame_len);
    if a.capture.is_some() && bytes > a.max_bytes {
        return Err(CliError::user(format!(
            "--rate {} --seconds {}: the capture would hold {frames} frames of {frame_len} \
             bytes and the safe pose, {bytes} bytes, over --max-bytes {}; lower --seconds or \
             --rate, or raise --max-bytes",
            a.rate, a.seconds, a.max_bytes
        )));
    }
    let prelude = format!(
        "{} gait, {links} links, A = {} deg, f = {} Hz: {frames} frames of {frame_len} bytes \
         at {} Hz ({protocol})",
        nereis::metrics::gait_kind_name(s.gait.kind),
        s.gait.amplitude_deg,
        s.gait.frequency_hz,
        a.rate,
    );
    let mut streamer = Streamer::new(source, encoder, config, SafePose::Neutral)
        .map_err(|e| CliError::user(format!("calibration: {e}")))?;
    if let Some(port) = &a.port {
        // Every frame is checked against the calibration before the port is opened.
        streamer
            .check_all()
            .map_err(|e| CliError::user(format!("{}: {e}", a.scenario.display())))?;
        return to_port(port, a.baud, streamer, &prelude);
    }
    eprintln!("{prelude}");
    let Some(capture) = &a.capture else {
        return Err(CliError::user("give --port PATH or --capture FILE"));
    };
    let inputs = inputs(a);
    // Every frame is checked before the file is touched.
    streamer
        .check_all()
        .map_err(|e| CliError::user(format!("{}: {e}; nothing written", a.scenario.display())))?;
    let stats = record(&mut streamer, capture, &inputs)?;
    print_stats(&stats)?;
    if stats.end == Some(StreamEnd::Cancelled) {
        return Err(CliError::run(format!(
            "{}: interrupted after {} frames; the capture ends with the safe pose",
            capture.display(),
            stats.frames
        )));
    }
    outln!("dry run: capture written to {}", capture.display())?;
    Ok(())
}

/// The files `nereis stream` reads (no output may be one of them).
fn inputs(a: &StreamArgs) -> Vec<crate::files::Input<'_>> {
    let mut inputs = vec![("the scenario file", a.scenario.as_path())];
    if let Some(c) = &a.calibration {
        inputs.push(("the calibration file", c.as_path()));
    }
    inputs
}

/// A write-only transport without a flush per frame (the file is synced once, at the end).
struct Unflushed<W>(W);

impl<W: std::io::Write> Transport for Unflushed<W> {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.0.write_all(bytes)
    }
}

/// The dry run: the stream, unpaced, into a temporary file next to `capture` that is renamed
/// onto it when the stream has ended with the safe pose, whole or cut short by SIGINT or
/// SIGTERM (which end it at the next frame); on an error the temporary is removed and an
/// existing `capture` is as it was.
fn record<S: AngleSource>(
    streamer: &mut Streamer<S>,
    capture: &Path,
    inputs: &[crate::files::Input<'_>],
) -> Result<StreamStats, CliError> {
    let failed = |e: &dyn std::fmt::Display| {
        CliError::run(format!("{}: {e}; nothing written", capture.display()).replace('\n', " "))
    };
    // The handlers are in place before the temporary file exists, so a signal never leaves
    // one behind.
    let cancel = Arc::new(AtomicBool::new(false));
    cancel_on_signals(cancel.clone(), std::thread::current());
    let mut out = crate::files::Replacement::create("--capture", capture, inputs)?;
    let mut w = std::io::BufWriter::new(out.file());
    let stats = nereis::pololu::stream::run(
        streamer,
        &mut Unflushed(&mut w),
        &mut ManualClock::default(),
        &mut Flag(&cancel),
    )
    .map_err(|f| failed(&f))?;
    std::io::Write::flush(&mut w).map_err(|e| failed(&e))?;
    drop(w);
    out.commit()?;
    Ok(stats)
}

#[cfg(feature = "serialport")]
fn to_port<S: AngleSource>(
    port: &str,
    baud: u32,
    mut streamer: Streamer<S>,
    prelude: &str,
) -> Result<(), CliError> {
    use nereis::pololu::stream::{Duplex, run};
    eprintln!("{prelude}");
    let serial = nereis::pololu::stream::open_serial_port(port, baud)
        .map_err(|e| CliError::user(format!("{port}: {e}")))?;
    if !matches!(streamer.encoder().protocol(), FrameProtocol::SscAbsolute) {
        // Baud-rate indication for a Maestro in "UART, detect baud rate" mode; its errors
        // are asked once a second.
        streamer = streamer
            .with_preamble(&[nereis::pololu::maestro::POLOLU_START])
            .poll_errors_every(Duration::from_secs(1));
    }
    let cancel = Arc::new(AtomicBool::new(false));
    cancel_on_signals(cancel.clone(), std::thread::current());
    let mut clock = CancellableClock::new(cancel.clone());
    let result = run(
        &mut streamer,
        &mut Duplex(serial),
        &mut clock,
        &mut Flag(&cancel),
    );
    let stats = match result {
        Ok(stats) => stats,
        Err(f) => {
            print_stats(&f.stats)?;
            return Err(CliError::run(format!("{port}: {f}")));
        }
    };
    print_stats(&stats)?;
    if !stats.controller_errors.is_empty() {
        let names: Vec<String> = stats
            .controller_errors
            .iter()
            .map(|e| e.to_string())
            .collect();
        eprintln!(
            "nereis: warning: the controller reported: {}",
            names.join(", ")
        );
    }
    if stats.end == Some(StreamEnd::Cancelled) {
        return Err(CliError::run(format!(
            "{port}: interrupted after {} frames; the safe pose was sent",
            stats.frames
        )));
    }
    Ok(())
}

#[cfg(not(feature = "serialport"))]
fn to_port<S: AngleSource>(
    port: &str,
    _baud: u32,
    _streamer: Streamer<S>,
    _prelude: &str,
) -> Result<(), CliError> {
    Err(CliError::user(format!(
        "--port {port}: this nereis was built without serial ports; rebuild with \
         `--features serialport` (e.g. cargo install --locked --path crates/nereis-cli \
         --features serialport), or use --capture FILE for a dry run"
    )))
}
