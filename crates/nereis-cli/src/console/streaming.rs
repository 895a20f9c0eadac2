//! `/api/stream*`: one servo stream at a time, owned by the server.
//!
//! The stream is `nereis::pololu::stream::Streamer` (the same state machine as `nereis
//! stream`), run on its own thread in real time, to a serial port or to a capture file (so a
//! dry run can be stopped like a real one). Its frames come from the source `nereis stream`
//! uses for the same scenario (`crate::control::frame_source`): the gait's trajectory (tables
//! and serpenoids too), a CPG, or with `control` the closed loop, the controller steering the
//! simulated robot tick by tick while the frames carry the steered gait's joint angles.
//!
//! * **Calibration checks before the target is touched**: one cycle of frames (1 / f for a
//!   CPG or a closed loop) must encode, and for a closed loop also every joint at
//!   `+-(A + control.max_offset_deg)`, the most the controller's offset can add (with
//!   `limit = "reject"`; a later frame that does not encode still ends the stream at the safe
//!   pose).
//! * **One state machine**: idle -> starting -> streaming -> stopping -> idle. A start is
//!   accepted only when idle (409 otherwise, also while the last stream is stopping), so two
//!   stream threads never run at once.
//! * **A stop in every state**: while streaming it ends the stream; while starting it is
//!   recorded, and the start that is opening the target runs its stream already stopped (the
//!   safe pose, no gait frame; or nothing when the start fails and no target was opened);
//!   while stopping it waits for that stop. Every stop answers once the stream has ended,
//!   with the state it led to (`stopped`, `finished`, `failed`, or `idle` when no stream ran).
//! * **Opens off the lock, with a time-out**: the target is opened on a helper thread while
//!   the state says "starting"; an open that does not return within [`OPEN_TIMEOUT`] is
//!   refused (a FIFO or a hung port cannot block other requests).
//! * **Capture files** only inside the capture directory (`--capture-dir`, default
//!   `out/console/`), named by the request without path separators; an existing file is
//!   replaced only with `"overwrite": true`, and only if it is a regular file.
//! * **The safe pose on every exit**: the streamer sends it at the end, on stop, on a
//!   calibration failure and on a failed source; a panic of the stream is caught and the safe
//!   pose written after it; SIGINT and SIGTERM stop the stream before the server exits. The
//!   status says whether it was sent (`safe_pose_sent`).

use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use nereis::metrics::{ControlKind, GaitName, Scenario};
use nereis::pololu::calibration::{Calibration, LimitPolicy};
use nereis::pololu::frame::FrameProtocol;
use nereis::pololu::stream::{
    Control, SafePose, StreamEnd, StreamStats, Streamer, Transport, WriteOnly, run,
};

use super::AppState;
use super::http::{ApiError, parse_json};
use crate::stream::{CancellableClock, Flag};

/// The protocol names (as `nereis stream --protocol`).
pub const PROTOCOLS: [&str; 4] = FrameProtocol::NAMES;

/// Longest wait for a capture file or a port to open.
pub const OPEN_TIMEOUT: Duration = Duration::from_secs(2);

use super::start::{StartError, Target, capture_name};

/// The body of `POST /api/stream/start` (`console/start.rs`), the calibration with the keys
/// of `nereis stream`'s calibration file.
pub type StartRequest = super::start::StartRequest<CalibrationSpec>;

/// The calibration, with the calibration file's keys (shared with `nereis stream`).
pub type CalibrationSpec = crate::stream::CalibrationFile;

impl super::start::CalibrationSpec for CalibrationSpec {
    fn build_for(&self, joints: usize) -> Result<(Calibration, LimitPolicy), String> {
        self.build(joints)
    }
}

/// A refused start as a 400, the scenario's messages as `POST /api/simulate` gives them.
fn start_error(e: StartError) -> ApiError {
    match e {
        StartError::Scenario(e) => super::sim::api_error(e),
        e => ApiError::bad(e.to_string()),
    }
}

/// The four states of the one stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Idle,
    Starting,
    Streaming,
    Stopping,
}

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Starting => "starting",
            Phase::Streaming => "streaming",
            Phase::Stopping => "stopping",
        }
    }
}

/// What the stream thread reports.
#[derive(Clone, Debug, Default)]
struct Progress {
    state: &'static str,
    frames: u64,
    bytes: u64,
    overruns: u64,
    saturated_frames: u64,
    first_write: Option<Instant>,
    last_write: Option<Instant>,
    started: Option<Instant>,
    errors: Vec<String>,
    controller_errors: u64,
    controller_bits: u16,
    safe_pose_sent: bool,
}

struct Shared {
    stop: Arc<AtomicBool>,
    progress: Mutex<Progress>,
}

impl Shared {
    fn progress(&self) -> MutexGuard<'_, Progress> {
        self.progress.lock().unwrap_or_else(|e| e.into_inner())
    }
}

struct Running {
    id: u64,
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
    info: serde_json::Value,
}

struct Inner {
    phase: Phase,
    /// A stop arrived while starting: the start runs its stream already stopped.
    stop_requested: bool,
    next_id: u64,
    /// The running stream, or the last one (for its final status).
    current: Option<Running>,
}

/// A test's hook, run by a start while its state is "starting" (before the checks).
#[cfg(test)]
type StartingHook = Box<dyn FnOnce() + Send>;

/// The server's one stream.
pub struct StreamOwner {
    inner: Mutex<Inner>,
    /// Notified whenever the phase leaves "starting" or "stopping" (the stops waiting on them).
    changed: Condvar,
    capture_dir: PathBuf,
    #[cfg(test)]
    starting_hook: Mutex<Option<StartingHook>>,
}

fn status_json(phase: Phase, r: Option<&Running>) -> serde_json::Value {
    let Some(r) = r else {
        return serde_json::json!({ "state": phase.name(), "frames": 0, "errors": [] });
    };
    let p = r.shared.progress().clone();
    let achieved = match (p.first_write, p.last_write) {
        (Some(a), Some(b)) if p.frames > 1 && b > a => {
            (p.frames - 1) as f64 / (b - a).as_secs_f64()
        }
        _ => 0.0,
    };
    let elapsed = p.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
    // While starting or stopping, the state machine's phase is what the page must see.
    let state = match phase {
        Phase::Starting | Phase::Stopping => phase.name(),
        Phase::Idle | Phase::Streaming => p.state,
    };
    let mut v = serde_json::json!({
        "id": r.id,
        "state": state,
        "frames": p.frames,
        "bytes": p.bytes,
        "achieved_hz": achieved,
        "overruns": p.overruns,
        "saturated_frames": p.saturated_frames,
        "errors": p.errors,
        "controller_errors": p.controller_errors,
        "safe_pose_sent": p.safe_pose_sent,
        "elapsed_s": elapsed,
    });
    if let (Some(obj), Some(info)) = (v.as_object_mut(), r.info.as_object()) {
        for (k, x) in info {
            obj.insert(k.clone(), x.clone());
        }
    }
    v
}

/// Returns the phase to idle if a start fails before the stream runs.
struct StartGuard<'a> {
    owner: &'a StreamOwner,
    armed: bool,
}

impl Drop for StartGuard<'_> {
    fn drop(&mut self) {
        if self.armed {
            let mut inner = self.owner.lock();
            inner.phase = Phase::Idle;
            // Nothing was opened, nothing to stop: a stop waiting on this start answers idle.
            inner.stop_requested = false;
            self.owner.changed.notify_all();
        }
    }
}

impl StreamOwner {
    /// No stream yet; capture files go into `capture_dir`.
    pub fn new(capture_dir: PathBuf) -> Self {
        Self {
            inner: Mutex::new(Inner {
                phase: Phase::Idle,
                stop_requested: false,
                next_id: 0,
                current: None,
            }),
            changed: Condvar::new(),
            capture_dir,
            #[cfg(test)]
            starting_hook: Mutex::new(None),
        }
    }

    /// Where capture files go.
    pub fn capture_dir(&self) -> &Path {
        &self.capture_dir
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Waits for the next change of phase (out of "starting" or "stopping").
    fn wait<'a>(&self, inner: MutexGuard<'a, Inner>) -> MutexGuard<'a, Inner> {
        self.changed.wait(inner).unwrap_or_else(|e| e.into_inner())
    }

    /// A stream that ended by itself leaves the phase "streaming": back to idle.
    fn reap(inner: &mut Inner) {
        if inner.phase == Phase::Streaming
            && let Some(r) = inner.current.as_mut()
            && r.handle.as_ref().is_none_or(|h| h.is_finished())
        {
            if let Some(h) = r.handle.take() {
                let _ = h.join();
            }
            inner.phase = Phase::Idle;
        }
    }

    /// The current (or last) stream's state.
    pub fn status(&self) -> serde_json::Value {
        let mut inner = self.lock();
        Self::reap(&mut inner);
        status_json(inner.phase, inner.current.as_ref())
    }

    /// Stops the stream (in any state), waits for the safe pose and the port to close, and
    /// returns the final state: while streaming, the stream is stopped; while starting, the
    /// stop is recorded and the start runs its stream already stopped (or fails, opening
    /// nothing); while stopping, this waits for that stop to end.
    pub fn stop_and_wait(&self) -> serde_json::Value {
        let mut inner = self.lock();
        loop {
            Self::reap(&mut inner);
            match inner.phase {
                Phase::Idle => return status_json(Phase::Idle, inner.current.as_ref()),
                Phase::Streaming => break,
                Phase::Starting => {
                    inner.stop_requested = true;
                    inner = self.wait(inner);
                }
                Phase::Stopping => inner = self.wait(inner),
            }
        }
        let handle = Self::begin_stop(&mut inner);
        drop(inner);
        self.finish_stop(handle)
    }

    /// Raises the running stream's stop flag and enters "stopping"; the stream thread's
    /// handle, to join off the lock.
    fn begin_stop(inner: &mut Inner) -> Option<JoinHandle<()>> {
        inner.phase = Phase::Stopping;
        let r = inner.current.as_mut()?;
        r.shared.stop.store(true, Ordering::SeqCst);
        let handle = r.handle.take();
        if let Some(h) = &handle {
            h.thread().unpark();
        }
        handle
    }

    /// Joins the stopped stream thread (safe pose sent, target closed), returns to idle and
    /// wakes the stops waiting; the final state.
    fn finish_stop(&self, handle: Option<JoinHandle<()>>) -> serde_json::Value {
        if let Some(h) = handle
            && h.join().is_err()
        {
            // The thread catches panics of the stream itself; this is a panic of the catch.
            let inner = self.lock();
            if let Some(r) = inner.current.as_ref() {
                let mut p = r.shared.progress();
                p.state = "failed";
                p.errors.push("the stream thread panicked".into());
            }
        }
        let mut inner = self.lock();
        inner.phase = Phase::Idle;
        self.changed.notify_all();
        status_json(Phase::Idle, inner.current.as_ref())
    }

    fn start(&self, req: StartRequest) -> Result<serde_json::Value, ApiError> {
        {
            let mut inner = self.lock();
            Self::reap(&mut inner);
            if inner.phase != Phase::Idle {
                let what = inner
                    .current
                    .as_ref()
                    .and_then(|r| r.info["target"].as_str().map(str::to_owned))
                    .unwrap_or_else(|| "?".into());
                return Err(ApiError::new(
                    StatusCode::CONFLICT,
                    format!(
                        "a stream is already running (state {}, to {what}); stop it first",
                        inner.phase.name()
                    ),
                ));
            }
            inner.phase = Phase::Starting;
            inner.stop_requested = false;
        }
        let mut guard = StartGuard {
            owner: self,
            armed: true,
        };
        #[cfg(test)]
        {
            let hook = self
                .starting_hook
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .take();
            if let Some(hook) = hook {
                hook();
            }
        }
        let prepared = prepare(&req)?;
        let (transport, description) = open_with_timeout(&req, &self.capture_dir, &prepared)?;
        let mut inner = self.lock();
        inner.next_id += 1;
        let id = inner.next_id;
        // A stop that arrived while starting: the stream sends the safe pose and no frame.
        let stopped = inner.stop_requested;
        inner.stop_requested = false;
        let shared = Arc::new(Shared {
            stop: Arc::new(AtomicBool::new(stopped)),
            progress: Mutex::new(Progress {
                state: "streaming",
                started: Some(Instant::now()),
                ..Progress::default()
            }),
        });
        let mut info = prepared.info.clone();
        info["target"] = description.into();
        let thread_shared = shared.clone();
        let mut streamer = prepared.streamer;
        if matches!(req.target, Target::Port(_)) {
            // A Maestro on a port is asked for its errors (captures hold the frames only).
            streamer = streamer.poll_errors_every(ERROR_POLL);
        }
        let handle = std::thread::Builder::new()
            .name("nereis-stream".into())
            .spawn(move || stream_thread(streamer, transport, &thread_shared))
            .map_err(|e| {
                ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    format!("cannot start the stream thread: {e}"),
                )
            })?;
        inner.current = Some(Running {
            id,
            shared,
            handle: Some(handle),
            info,
        });
        guard.armed = false;
        if stopped {
            // Stopped while starting: end it here; the stops waiting wake to its final state.
            let handle = Self::begin_stop(&mut inner);
            drop(inner);
            return Ok(self.finish_stop(handle));
        }
        inner.phase = Phase::Streaming;
        self.changed.notify_all();
        Ok(status_json(inner.phase, inner.current.as_ref()))
    }

    #[cfg(test)]
    fn force_phase(&self, phase: Phase) {
        self.lock().phase = phase;
    }

    /// Runs `hook` in the next start, while its state is "starting".
    #[cfg(test)]
    fn on_starting(&self, hook: impl FnOnce() + Send + 'static) {
        *self.starting_hook.lock().unwrap_or_else(|e| e.into_inner()) = Some(Box::new(hook));
    }

    /// Whether a stop is waiting for the start in progress.
    #[cfg(test)]
    fn stop_pending(&self) -> bool {
        self.lock().stop_requested
    }
}

/// The joint angles streamed (a boxed closure is an `AngleSource`): the source `nereis stream`
/// sends for the same scenario (`crate::control::frame_source`).
type Source = crate::control::FrameSource;
type Link = Box<dyn Transport + Send>;

/// A checked request: the streamer, ready to run.
struct Prepared {
    streamer: Streamer<Source>,
    info: serde_json::Value,
}

/// Validates everything before the target is touched (`console/start.rs`): the request, then
/// one cycle of the frames `nereis stream` sends for the scenario against the calibration.
fn prepare(req: &StartRequest) -> Result<Prepared, ApiError> {
    let checked = super::start::checked_start(req).map_err(start_error)?;
    let s = &checked.scenario;
    let scenario_error = |e: String| ApiError::bad(format!("scenario: {e}"));
    let mut source = crate::control::frame_source(s).map_err(scenario_error)?;
    super::start::checked_cycle(&checked, &mut source).map_err(start_error)?;
    // The stream starts afresh (the check above ran a source of its own).
    let source = crate::control::frame_source(s).map_err(scenario_error)?;
    let info = serde_json::json!({
        "protocol": checked.protocol.to_string(),
        "rate_hz": req.rate_hz,
        "seconds": req.seconds,
        "joints": checked.joints,
        "frame_bytes": checked.encoder.frame_len(),
        "safe_pose_deg": checked.safe_rad.iter().map(|a| a.to_degrees()).collect::<Vec<_>>(),
        "gait": describe(s),
        "closed_loop": s.control.is_some(),
    });
    let streamer = Streamer::new(
        source,
        checked.encoder,
        checked.config,
        SafePose::Angles(checked.safe_rad),
    )
    .map_err(|e| ApiError::bad(format!("safe_pose_deg: {e}")))?;
    Ok(Prepared { streamer, info })
}

/// What is streamed, in a few words.
fn describe(s: &Scenario) -> String {
    let links = s.robot.link_count();
    let gait = match s.gait.kind {
        GaitName::Table => format!(
            "table gait, {links} links, A up to {} deg, f = {} Hz",
            s.gait.summary_amplitude_deg(),
            s.gait.frequency_hz
        ),
        kind => format!(
            "{} gait, {links} links, A = {} deg, f = {} Hz",
            nereis::metrics::gait_kind_name(kind),
            s.gait.amplitude_deg,
            s.gait.frequency_hz
        ),
    };
    match &s.control {
        None => gait,
        Some(c) => match c.kind {
            ControlKind::Waypoints => format!(
                "closed loop to {} waypoint{} on the {gait}",
                c.waypoints.len(),
                if c.waypoints.len() == 1 { "" } else { "s" }
            ),
            ControlKind::Heading => format!(
                "closed loop holding {} deg on the {gait}",
                c.target_heading_deg.unwrap_or(0.0)
            ),
        },
    }
}

/// Opens the capture file `name` in `dir`: a new file, or (with `overwrite`) an existing
/// regular file truncated.
fn open_capture(dir: &Path, name: &str, overwrite: bool) -> Result<std::fs::File, ApiError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| ApiError::bad(format!("capture directory {}: {e}", dir.display())))?;
    let path = dir.join(name);
    let mut options = std::fs::OpenOptions::new();
    options.write(true);
    match std::fs::symlink_metadata(&path) {
        Ok(meta) if !overwrite => {
            let _ = meta;
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                format!(
                    "target.capture = {name:?}: the file exists in the capture directory; send \
                     \"overwrite\": true to replace it, or choose another name"
                ),
            ));
        }
        Ok(meta) if !meta.file_type().is_file() => {
            return Err(ApiError::bad(format!(
                "target.capture = {name:?}: not a regular file (a link, a FIFO or a device), \
                 not replaced"
            )));
        }
        Ok(_) => {
            options.truncate(true);
        }
        Err(_) => {
            options.create_new(true);
        }
    }
    #[cfg(unix)]
    {
        // Never block on a FIFO put there between the check and the open.
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(NONBLOCK);
    }
    options
        .open(&path)
        .map_err(|e| ApiError::bad(format!("target.capture = {name:?}: {e}")))
}

/// `O_NONBLOCK` on Linux (every architecture Rust supports there but alpha/mips/sparc/parisc,
/// where the console is not built) and the BSDs/macOS.
#[cfg(unix)]
const NONBLOCK: i32 = if cfg!(any(target_os = "linux", target_os = "android")) {
    0o4000
} else {
    0x0004
};

/// Opens the target on a helper thread, waiting at most [`OPEN_TIMEOUT`].
fn open_with_timeout(
    req: &StartRequest,
    capture_dir: &Path,
    prepared: &Prepared,
) -> Result<(Link, String), ApiError> {
    let target = req.target.clone();
    let dir = capture_dir.to_path_buf();
    let overwrite = req.overwrite;
    let baud = req.baud;
    let protocol = prepared.streamer.encoder().protocol();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("nereis-open".into())
        .spawn(move || {
            let opened = match &target {
                Target::Capture(name) => capture_name(name).map_err(start_error).and_then(|name| {
                    let file = open_capture(&dir, name, overwrite)?;
                    let link: Link = Box::new(WriteOnly(file));
                    Ok((link, format!("capture file {}", dir.join(name).display())))
                }),
                Target::Port(path) => open_port(path, baud, protocol)
                    .map(|link| (link, format!("serial port {path}"))),
            };
            let _ = tx.send(opened);
        })
        .map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("cannot open the target: {e}"),
            )
        })?;
    match rx.recv_timeout(OPEN_TIMEOUT) {
        Ok(opened) => opened,
        Err(_) => Err(ApiError::new(
            StatusCode::GATEWAY_TIMEOUT,
            format!(
                "the target did not open within {} s (a FIFO without a reader, or a port that \
                 does not answer)",
                OPEN_TIMEOUT.as_secs_f64()
            ),
        )),
    }
}

#[cfg(feature = "serialport")]
fn open_port(path: &str, baud: u32, _protocol: FrameProtocol) -> Result<Link, ApiError> {
    let port = nereis::pololu::stream::open_serial_port(path, baud)
        .map_err(|e| ApiError::bad(format!("target.port: {path}: {e}")))?;
    Ok(Box::new(nereis::pololu::stream::Duplex(port)))
}

#[cfg(not(feature = "serialport"))]
fn open_port(path: &str, _baud: u32, _protocol: FrameProtocol) -> Result<Link, ApiError> {
    Err(ApiError::bad(format!(
        "target.port {path:?}: this nereis was built without serial ports; rebuild with \
         `--features serialport`, or stream to a capture file"
    )))
}

/// Time between two Get Errors queries of a Maestro on a port (no effect on the old
/// controllers, which never answer).
const ERROR_POLL: Duration = Duration::from_secs(1);

/// Progress into the shared status, cancellation from the stop flag.
struct Report<'a> {
    shared: &'a Shared,
    flag: Flag<'a>,
    last_frames: u64,
}

impl Control for Report<'_> {
    fn cancelled(&mut self) -> bool {
        self.flag.cancelled()
    }

    fn progress(&mut self, stats: &StreamStats) {
        let now = Instant::now();
        let mut p = self.shared.progress();
        if stats.frames > self.last_frames {
            p.first_write.get_or_insert(now);
            p.last_write = Some(now);
            self.last_frames = stats.frames;
        }
        record(&mut p, stats);
    }
}

fn record(p: &mut Progress, stats: &StreamStats) {
    p.frames = stats.frames;
    p.bytes = stats.bytes;
    p.overruns = stats.overruns;
    p.saturated_frames = stats.saturated_frames;
    p.safe_pose_sent = stats.safe_pose_sent;
    let bits = stats.controller_errors.bits();
    if bits != p.controller_bits {
        let new = nereis::pololu::reply::ErrorSet::from_bits(bits & !p.controller_bits);
        for e in new.iter() {
            p.errors.push(format!("controller: {e}"));
            p.controller_errors += 1;
        }
        p.controller_bits = bits;
    }
}

/// The stream thread: runs the streamer; catches a panic and still writes the safe pose.
fn stream_thread(mut streamer: Streamer<Source>, mut link: Link, shared: &Shared) {
    let safe_frame = streamer.safe_frame().to_vec();
    let mut clock = CancellableClock::new(shared.stop.clone());
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
        let mut report = Report {
            shared,
            flag: Flag(&shared.stop),
            last_frames: 0,
        };
        run(&mut streamer, &mut link, &mut clock, &mut report)
    }));
    let mut p = shared.progress();
    match result {
        Ok(Ok(stats)) => {
            record(&mut p, &stats);
            p.state = match stats.end {
                Some(StreamEnd::Cancelled) => "stopped",
                _ => "finished",
            };
        }
        Ok(Err(failure)) => {
            record(&mut p, &failure.stats);
            p.errors.push(failure.error.to_string().replace('\n', " "));
            if !failure.stats.safe_pose_sent {
                p.errors.push("the safe pose was not sent".into());
            }
            p.state = "failed";
        }
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            // The statistics up to the poll that panicked.
            record(&mut p, streamer.stats());
            p.errors.push(format!("the stream panicked: {why}"));
            match link.send(&safe_frame) {
                Ok(()) => {
                    p.safe_pose_sent = true;
                    p.bytes += safe_frame.len() as u64;
                }
                Err(e) => p.errors.push(format!("the safe pose was not sent: {e}")),
            }
            p.state = "failed";
        }
    }
    drop(p);
    drop(link);
}

/// `GET /api/stream`.
pub async fn status(State(state): State<Arc<AppState>>) -> Json<serde_json::Value> {
    let s = state.clone();
    match tokio::task::spawn_blocking(move || s.stream.status()).await {
        Ok(v) => Json(v),
        Err(e) => Json(serde_json::json!({ "state": "unknown", "errors": [e.to_string()] })),
    }
}

/// `POST /api/stream/start`.
pub async fn start(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Json<serde_json::Value>, ApiError> {
    let req: StartRequest = parse_json(&headers, &body)?;
    tokio::task::spawn_blocking(move || state.stream.start(req))
        .await
        .map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("the start failed: {e}"),
            )
        })?
        .map(Json)
}

/// `POST /api/stream/stop`: in any state; answers once the safe pose is sent and the port
/// closed (a stream still starting is stopped before its first frame), with the state the stop
/// led to.
pub async fn stop(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Json<serde_json::Value>, ApiError> {
    // An empty JSON object is expected (the content type guards against cross-site posts).
    let _: serde_json::Map<String, serde_json::Value> =
        parse_json(&headers, if body.is_empty() { b"{}" } else { &body })?;
    tokio::task::spawn_blocking(move || state.stream.stop_and_wait())
        .await
        .map(Json)
        .map_err(|e| {
            ApiError::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("the stop failed: {e}"),
            )
        })
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use nereis::pololu::frame::FrameEncoder;
    use nereis::pololu::stream::StreamConfig;

    use super::super::start::MAX_NAME;
    use super::*;

    fn request(name: &str) -> StartRequest {
        serde_json::from_value(serde_json::json!({
            "scenario": {
                "robot": { "links": 11 },
                "substrate": { "preset": "fine-sand-single-blade-transverse" },
                "gait": { "kind": "forward", "amplitude_deg": 20.0, "frequency_hz": 1.0 },
            },
            "target": { "capture": name },
            "rate_hz": 200.0,
        }))
        .unwrap()
    }

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("nereis-console-unit-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn a_start_while_starting_or_stopping_is_refused() {
        let dir = scratch("phases");
        let owner = StreamOwner::new(dir.clone());
        for phase in [Phase::Starting, Phase::Stopping] {
            owner.force_phase(phase);
            let e = owner.start(request("x.bin")).unwrap_err();
            assert_eq!(e.status, StatusCode::CONFLICT, "{}", e.message);
            assert!(e.message.contains(phase.name()), "{}", e.message);
        }
        assert!(!dir.join("x.bin").exists());
        owner.force_phase(Phase::Idle);
        owner.start(request("x.bin")).unwrap();
        assert_eq!(owner.status()["state"], "streaming");
        let e = owner.start(request("y.bin")).unwrap_err();
        assert_eq!(e.status, StatusCode::CONFLICT);
        let v = owner.stop_and_wait();
        assert_eq!(v["state"], "stopped", "{v}");
        assert_eq!(v["safe_pose_sent"], true);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The frames a capture holds, decoded with the request's encoder (10 joints,
    /// maestro-compact, hobby servos).
    fn frames_of(path: &Path) -> Vec<Vec<f64>> {
        let (cal, policy) = CalibrationSpec::default().build(10).unwrap();
        let protocol: FrameProtocol = "maestro-compact".parse().unwrap();
        let enc = FrameEncoder::new(cal, protocol.with_device_number(12), policy).unwrap();
        nereis::pololu::stream::read_capture(path, &enc).unwrap()
    }

    /// Issue 28, 1: a stop that arrives while the start is in its "starting" window (held
    /// there by the hook, after the state says "starting" and before the checks and the
    /// open) used to answer "starting" and leave the stream running. Now the stop waits and
    /// the stream ends at once: its capture holds the safe pose and no gait frame, both answers
    /// say "stopped", and the owner is idle. Twenty trials, each with the stop registered
    /// before the start goes on (or, on the old code, answered).
    #[test]
    fn a_stop_while_starting_ends_at_the_safe_pose_before_any_frame() {
        let dir = scratch("stop-starting");
        let owner = Arc::new(StreamOwner::new(dir.clone()));
        for trial in 0..20 {
            let (entered_tx, entered_rx) = std::sync::mpsc::channel();
            let (release_tx, release_rx) = std::sync::mpsc::channel::<()>();
            owner.on_starting(move || {
                let _ = entered_tx.send(());
                let _ = release_rx.recv_timeout(Duration::from_secs(10));
            });
            let name = format!("trial-{trial}.bin");
            let starter = {
                let (o, name) = (owner.clone(), name.clone());
                std::thread::spawn(move || o.start(request(&name)))
            };
            entered_rx.recv_timeout(Duration::from_secs(10)).unwrap();
            assert_eq!(owner.status()["state"], "starting");
            let stopper = {
                let o = owner.clone();
                std::thread::spawn(move || o.stop_and_wait())
            };
            let until = Instant::now() + Duration::from_secs(10);
            while !owner.stop_pending() && !stopper.is_finished() {
                assert!(
                    Instant::now() < until,
                    "the stop neither waited nor answered"
                );
                std::thread::sleep(Duration::from_millis(1));
            }
            release_tx.send(()).unwrap();
            let stopped = stopper.join().unwrap();
            assert_eq!(stopped["state"], "stopped", "trial {trial}: {stopped}");
            assert_eq!(stopped["safe_pose_sent"], true, "{stopped}");
            assert_eq!(stopped["frames"], 0, "{stopped}");
            let started = starter.join().unwrap().unwrap();
            assert_eq!(started["state"], "stopped", "{started}");
            assert_eq!(started["id"], stopped["id"]);
            assert_eq!(owner.lock().phase, Phase::Idle);
            let frames = frames_of(&dir.join(&name));
            assert_eq!(frames.len(), 1, "trial {trial}: the safe pose only");
            assert!(frames[0].iter().all(|a| a.abs() < 2e-3), "{:?}", frames[0]);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A stop while starting whose start then fails (the capture exists, no overwrite):
    /// nothing was opened, the stop answers idle (not "starting"), the file is untouched.
    #[test]
    fn a_stop_while_a_start_fails_answers_idle() {
        let dir = scratch("stop-failed-start");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("kept.bin"), b"keep").unwrap();
        let owner = Arc::new(StreamOwner::new(dir.clone()));
        let (entered_tx, entered_rx) = std::sync::mpsc::channel();
        let (release_tx, release_rx) = std::sync::mpsc::channel::<()>();
        owner.on_starting(move || {
            let _ = entered_tx.send(());
            let _ = release_rx.recv_timeout(Duration::from_secs(10));
        });
        let starter = {
            let o = owner.clone();
            std::thread::spawn(move || o.start(request("kept.bin")))
        };
        entered_rx.recv_timeout(Duration::from_secs(10)).unwrap();
        let stopper = {
            let o = owner.clone();
            std::thread::spawn(move || o.stop_and_wait())
        };
        let until = Instant::now() + Duration::from_secs(10);
        while !owner.stop_pending() && !stopper.is_finished() {
            assert!(Instant::now() < until);
            std::thread::sleep(Duration::from_millis(1));
        }
        release_tx.send(()).unwrap();
        let e = starter.join().unwrap().unwrap_err();
        assert_eq!(e.status, StatusCode::CONFLICT, "{}", e.message);
        let v = stopper.join().unwrap();
        assert_eq!(v["state"], "idle", "{v}");
        assert_eq!(std::fs::read(dir.join("kept.bin")).unwrap(), b"keep");
        // The owner takes the next start.
        owner.start(request("next.bin")).unwrap();
        assert_eq!(owner.stop_and_wait()["state"], "stopped");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A stop while another stop is under way waits for it and answers its final state.
    #[test]
    fn a_stop_while_stopping_waits_for_the_end() {
        let dir = scratch("stop-stopping");
        let owner = StreamOwner::new(dir.clone());
        owner.start(request("x.bin")).unwrap();
        let handle = StreamOwner::begin_stop(&mut owner.lock());
        std::thread::scope(|s| {
            let second = s.spawn(|| owner.stop_and_wait());
            std::thread::sleep(Duration::from_millis(20));
            assert!(!second.is_finished(), "answered while stopping");
            let first = owner.finish_stop(handle);
            assert_eq!(first["state"], "stopped", "{first}");
            let v = second.join().unwrap();
            assert_eq!(v["state"], "stopped", "{v}");
            assert_eq!(v["safe_pose_sent"], true);
        });
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A source that panics at t = 0.05 s.
    fn panicking() -> Source {
        Box::new(|t: f64, out: &mut [f64]| {
            assert!(t < 0.05, "the source broke");
            out.fill(0.0);
            Ok(())
        })
    }

    /// Records everything written.
    #[derive(Clone, Default)]
    struct Recorder(Arc<Mutex<Vec<u8>>>);

    impl Write for Recorder {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_panic_in_the_stream_is_caught_and_still_ends_at_the_safe_pose() {
        let (cal, policy) = CalibrationSpec::default().build(4).unwrap();
        let enc = FrameEncoder::new(cal, FrameProtocol::SscAbsolute, policy).unwrap();
        let safe = vec![0.2, -0.2, 0.1, 0.0];
        let mut safe_frame = Vec::new();
        enc.encode_frame_vec(&safe, &mut safe_frame).unwrap();
        let config = StreamConfig::until_cancelled(100.0).unwrap();
        let streamer =
            Streamer::new(panicking(), enc.clone(), config, SafePose::Angles(safe)).unwrap();
        let rec = Recorder::default();
        let shared = Shared {
            stop: Arc::new(AtomicBool::new(false)),
            progress: Mutex::new(Progress::default()),
        };
        stream_thread(streamer, Box::new(WriteOnly(rec.clone())), &shared);
        let p = shared.progress().clone();
        assert_eq!(p.state, "failed");
        assert!(p.safe_pose_sent);
        assert!(
            p.errors.iter().any(|e| e.contains("the source broke")),
            "{:?}",
            p.errors
        );
        let bytes = rec.0.lock().unwrap().clone();
        assert_eq!(p.frames, 5, "t = 0 .. 0.04 s");
        assert_eq!(bytes.len(), 6 * enc.frame_len());
        assert!(bytes.ends_with(&safe_frame));
    }

    #[test]
    fn capture_names_are_plain_file_names() {
        for bad in [
            "../x.bin",
            "a/b.bin",
            "/etc/passwd",
            ".hidden",
            "",
            "a\\b",
            "x\0y",
            "..",
        ] {
            assert!(capture_name(bad).is_err(), "{bad:?}");
        }
        assert!(capture_name(&"a".repeat(MAX_NAME + 1)).is_err());
        for good in ["gait.bin", "run-2_b.cap", "x"] {
            assert_eq!(capture_name(good).unwrap(), good);
        }
    }
}
