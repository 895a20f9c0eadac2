//! `/api/stream*`: one servo stream at a time, owned by the server.
//!
//! The stream runs on its own thread, paced in real time (to a serial port, or to a capture
//! file so a dry run can be stopped like a real one). Stop sets an atomic flag and unparks the
//! thread, which checks the flag before every frame, then sends the safe pose and closes the
//! port. A second start while a stream runs is refused (409), so two tabs cannot both write.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use nereis::gaits::{PaperGait, ShapeTrajectory};
use nereis::pololu::calibration::{Calibration, LimitPolicy};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use serde::Deserialize;

use super::AppState;
use super::http::{ApiError, parse_json};
use crate::scenario::ScenarioFile;

/// The protocol names (as `nereis stream --protocol`).
pub const PROTOCOLS: [&str; 4] = crate::stream::PROTOCOLS;

/// Where the bytes go.
#[derive(Clone, Debug, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Target {
    /// A capture file (raw bytes, exactly what a port would carry).
    Capture(String),
    /// A serial port (needs the `serialport` feature).
    Port(String),
}

impl Target {
    fn describe(&self) -> String {
        match self {
            Target::Capture(p) => format!("capture file {p}"),
            Target::Port(p) => format!("serial port {p}"),
        }
    }
}

/// The body of `POST /api/stream/start`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartRequest {
    /// The scenario whose `[robot] links` and `[gait]` are streamed.
    pub scenario: ScenarioFile,
    /// `{"capture": "FILE"}` or `{"port": "PATH"}`.
    pub target: Target,
    /// One of [`PROTOCOLS`] (default maestro-compact).
    #[serde(default = "default_protocol")]
    pub protocol: String,
    /// Device number for maestro-pololu (default 12).
    #[serde(default = "default_device")]
    pub device: u8,
    /// Serial baud rate (default 115200).
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// The calibration, with the keys of the calibration file (default hobby servos).
    #[serde(default)]
    pub calibration: CalibrationSpec,
    /// Frames per second (default 50).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Seconds to stream (default: until stopped).
    #[serde(default)]
    pub seconds: Option<f64>,
    /// The pose sent on stop, one angle per joint in degrees (default: every joint at 0).
    #[serde(default)]
    pub safe_pose_deg: Option<Vec<f64>>,
}

fn default_protocol() -> String {
    "maestro-compact".into()
}
fn default_device() -> u8 {
    12
}
fn default_baud() -> u32 {
    115_200
}
fn default_rate() -> f64 {
    50.0
}

/// The calibration, with the calibration file's keys (shared with `nereis stream`).
pub type CalibrationSpec = crate::stream::CalibrationFile;

fn calibration(
    spec: &CalibrationSpec,
    joints: usize,
) -> Result<(Calibration, LimitPolicy), String> {
    spec.build(joints).map_err(|m| format!("calibration.{m}"))
}

fn protocol(name: &str, device: u8) -> Result<FrameProtocol, String> {
    crate::stream::frame_protocol(name, device).ok_or_else(|| {
        format!(
            "protocol = {name:?}: expected one of {}",
            PROTOCOLS.join(", ")
        )
    })
}

/// Whether the next controller query is due at `now` (and schedules the one after).
fn now_due(next: &mut Instant, now: Instant) -> bool {
    if now < *next {
        return false;
    }
    *next = now + Duration::from_secs_f64(ERROR_POLL_S);
    true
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
    safe_pose_sent: bool,
}

struct Shared {
    stop: AtomicBool,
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

#[derive(Default)]
struct Inner {
    next_id: u64,
    current: Option<Running>,
}

/// The server's one stream.
#[derive(Default)]
pub struct Streamer {
    inner: Mutex<Inner>,
}

fn status_json(r: Option<&Running>) -> serde_json::Value {
    let Some(r) = r else {
        return serde_json::json!({ "state": "idle", "frames": 0, "errors": [] });
    };
    let p = r.shared.progress().clone();
    let achieved = match (p.first_write, p.last_write) {
        (Some(a), Some(b)) if p.frames > 1 && b > a => {
            (p.frames - 1) as f64 / (b - a).as_secs_f64()
        }
        _ => 0.0,
    };
    let elapsed = p.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
    let mut v = serde_json::json!({
        "id": r.id,
        "state": p.state,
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

impl Streamer {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The current (or last) stream's state.
    pub fn status(&self) -> serde_json::Value {
        status_json(self.lock().current.as_ref())
    }

    /// Stops the stream (if any), waits for the safe pose and the port to close, and returns
    /// the final state.
    pub fn stop_and_wait(&self) -> serde_json::Value {
        let handle = {
            let mut inner = self.lock();
            let Some(r) = inner.current.as_mut() else {
                return status_json(None);
            };
            r.shared.stop.store(true, Ordering::SeqCst);
            {
                let mut p = r.shared.progress();
                if p.state == "streaming" {
                    p.state = "stopping";
                }
            }
            if let Some(h) = &r.handle {
                h.thread().unpark();
            }
            r.handle.take()
        };
        if let Some(h) = handle
            && h.join().is_err()
        {
            let inner = self.lock();
            if let Some(r) = inner.current.as_ref() {
                let mut p = r.shared.progress();
                p.state = "failed";
                p.errors.push("the stream thread panicked".into());
            }
        }
        self.status()
    }

    fn start(&self, req: StartRequest) -> Result<serde_json::Value, ApiError> {
        // Validate everything before touching the port.
        let s = super::sim::checked_scenario(&req.scenario)?;
        let links = s.robot.links;
        let gait = s
            .gait
            .gait(links)
            .map_err(|e| ApiError::bad(format!("scenario: {e}")))?;
        let joints = gait.joint_count();
        let protocol = protocol(&req.protocol, req.device).map_err(ApiError::bad)?;
        let (cal, policy) = calibration(&req.calibration, joints).map_err(ApiError::bad)?;
        let encoder = FrameEncoder::new(cal, protocol, policy)
            .map_err(|e| ApiError::bad(format!("protocol = {:?}: {e}", req.protocol)))?;
        if !(req.rate_hz.is_finite() && req.rate_hz > 0.0 && req.rate_hz <= 1000.0) {
            return Err(ApiError::bad(format!(
                "rate_hz = {}: expected frames per second from 0 to 1000",
                req.rate_hz
            )));
        }
        if let Some(sec) = req.seconds
            && !(sec.is_finite() && sec > 0.0 && sec <= 1e6)
        {
            return Err(ApiError::bad(format!(
                "seconds = {sec}: expected a number from 0 to 1000000 (or leave it out: until \
                 stopped)"
            )));
        }
        if !(1_200..=2_000_000).contains(&req.baud) {
            return Err(ApiError::bad(format!(
                "baud = {}: expected 1200 to 2000000",
                req.baud
            )));
        }
        let safe: Vec<f64> = match &req.safe_pose_deg {
            None => vec![0.0; joints],
            Some(v) if v.len() != joints => {
                return Err(ApiError::bad(format!(
                    "safe_pose_deg: {} angles for {joints} joints",
                    v.len()
                )));
            }
            Some(v) => {
                if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                    return Err(ApiError::bad(format!(
                        "safe_pose_deg: {x} is not a finite angle"
                    )));
                }
                v.iter().map(|d| d.to_radians()).collect()
            }
        };
        let mut safe_frame = Vec::new();
        encoder
            .encode_frame_vec(&safe, &mut safe_frame)
            .map_err(|e| ApiError::bad(format!("safe_pose_deg: {e}")))?;
        // One cycle of the gait must encode (joint limits with limit = "reject").
        let period = gait.period().unwrap_or(1.0);
        let mut angles = vec![0.0; joints];
        let mut buf = vec![0u8; encoder.frame_len()];
        for k in 0..200 {
            let t = period * k as f64 / 200.0;
            gait.angles(t, &mut angles)
                .map_err(|e| ApiError::bad(format!("gait: {e}")))?;
            encoder.encode_frame(&angles, &mut buf).map_err(|e| {
                ApiError::bad(format!(
                    "the gait does not fit the calibration at t = {t:.3} s: {e} (lower the \
                     amplitude, widen the limits or set calibration.limit = \"saturate\")"
                ))
            })?;
        }

        let mut inner = self.lock();
        if let Some(r) = &inner.current
            && r.handle.as_ref().is_some_and(|h| !h.is_finished())
        {
            return Err(ApiError::new(
                StatusCode::CONFLICT,
                format!(
                    "a stream is already running (to {}); stop it first",
                    r.info["target"].as_str().unwrap_or("?")
                ),
            ));
        }
        if let Some(mut old) = inner.current.take()
            && let Some(h) = old.handle.take()
        {
            let _ = h.join();
        }
        let writer = open(&req.target, req.baud, &encoder)?;
        inner.next_id += 1;
        let id = inner.next_id;
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            progress: Mutex::new(Progress {
                state: "streaming",
                started: Some(Instant::now()),
                ..Progress::default()
            }),
        });
        let info = serde_json::json!({
            "target": req.target.describe(),
            "protocol": req.protocol,
            "rate_hz": req.rate_hz,
            "seconds": req.seconds,
            "joints": joints,
            "frame_bytes": encoder.frame_len(),
            "safe_pose_deg": safe.iter().map(|a| a.to_degrees()).collect::<Vec<_>>(),
            "gait": format!(
                "{} gait, {links} links, A = {} deg, f = {} Hz",
                nereis::metrics::gait_kind_name(s.gait.kind),
                s.gait.amplitude_deg,
                s.gait.frequency_hz
            ),
        });
        let job = Job {
            gait,
            encoder,
            writer,
            rate_hz: req.rate_hz,
            seconds: req.seconds,
            safe_frame,
            shared: shared.clone(),
        };
        let handle = std::thread::Builder::new()
            .name("nereis-stream".into())
            .spawn(move || job.run())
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
        Ok(status_json(inner.current.as_ref()))
    }
}

/// Where frames go: bytes out, and (for a Maestro on a serial port) its error register in.
pub trait Link: Write + Send {
    /// Reads and clears the controller's error flags (`None`: this target cannot answer).
    fn controller_errors(&mut self) -> Option<Result<Vec<String>, String>> {
        None
    }
}

impl Link for std::fs::File {}

type Writer = Box<dyn Link>;

/// Seconds between two Get Errors queries of a Maestro.
const ERROR_POLL_S: f64 = 1.0;

fn open(target: &Target, baud: u32, encoder: &FrameEncoder) -> Result<Writer, ApiError> {
    // A capture file takes the exact bytes; baud and protocol matter for ports only.
    match target {
        Target::Capture(path) => {
            if path.trim().is_empty() {
                return Err(ApiError::bad("target.capture: expected a file name"));
            }
            let path = std::path::Path::new(path);
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| {
                    ApiError::bad(format!("target.capture: {}: {e}", dir.display()))
                })?;
            }
            let file = std::fs::File::create(path)
                .map_err(|e| ApiError::bad(format!("target.capture: {}: {e}", path.display())))?;
            Ok(Box::new(file))
        }
        Target::Port(path) => open_port(path, baud, encoder),
    }
}

#[cfg(feature = "serialport")]
fn open_port(path: &str, baud: u32, encoder: &FrameEncoder) -> Result<Writer, ApiError> {
    let mut port = nereis::pololu::stream::open_serial_port(path, baud)
        .map_err(|e| ApiError::bad(format!("target.port: {path}: {e}")))?;
    if !matches!(encoder.protocol(), FrameProtocol::SscAbsolute) {
        // Baud-rate indication for a Maestro in "UART, detect baud rate" mode.
        port.write_all(&[nereis::pololu::maestro::POLOLU_START])
            .map_err(|e| ApiError::bad(format!("target.port: {path}: {e}")))?;
    }
    let query = get_errors_query(encoder).map_err(ApiError::bad)?;
    // A Get Errors reply comes within a few ms; never stall the frames for long waiting.
    port.set_timeout(Duration::from_millis(100))
        .map_err(|e| ApiError::bad(format!("target.port: {path}: {e}")))?;
    Ok(Box::new(SerialLink { port, query }))
}

/// The Get Errors command in the protocol's framing (`None` for the SSC, which cannot answer).
#[cfg_attr(not(feature = "serialport"), allow(dead_code))]
fn get_errors_query(encoder: &FrameEncoder) -> Result<Option<Vec<u8>>, String> {
    match encoder.protocol() {
        FrameProtocol::MaestroMultipleTargets(framing)
        | FrameProtocol::MaestroSetTarget(framing) => {
            let command = nereis::pololu::maestro::MaestroCommand::GetErrors;
            let mut buf = vec![0u8; command.encoded_len(framing)];
            command
                .encode(framing, &mut buf)
                .map_err(|e| format!("protocol: {e}"))?;
            Ok(Some(buf))
        }
        _ => Ok(None),
    }
}

/// A serial port; for a Maestro, Get Errors is sent now and then and its reply read.
#[cfg_attr(not(feature = "serialport"), allow(dead_code))]
struct SerialLink<P> {
    port: P,
    query: Option<Vec<u8>>,
}

impl<P: Write> Write for SerialLink<P> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.port.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.port.flush()
    }
}

impl<P: std::io::Read + Write + Send> Link for SerialLink<P> {
    fn controller_errors(&mut self) -> Option<Result<Vec<String>, String>> {
        use nereis::pololu::reply::{Reply, ReplyKind};
        let query = self.query.as_ref()?;
        let mut ask = || {
            self.port.write_all(query).map_err(|e| e.to_string())?;
            self.port.flush().map_err(|e| e.to_string())?;
            let mut reply = [0u8; 2];
            self.port
                .read_exact(&mut reply)
                .map_err(|e| format!("no answer to Get Errors: {e}"))?;
            match ReplyKind::Errors.decode(&reply) {
                Ok((Reply::Errors(set), _)) => Ok(set.iter().map(|e| e.to_string()).collect()),
                Ok(_) => Ok(Vec::new()),
                Err(e) => Err(e.to_string()),
            }
        };
        let answer = ask();
        if answer.is_err() {
            // A controller that does not answer is not asked again (each wait delays frames).
            self.query = None;
        }
        Some(answer)
    }
}

#[cfg(not(feature = "serialport"))]
fn open_port(path: &str, _baud: u32, _encoder: &FrameEncoder) -> Result<Writer, ApiError> {
    Err(ApiError::bad(format!(
        "target.port {path:?}: this nereis was built without serial ports; rebuild with \
         `--features serialport`, or stream to a capture file"
    )))
}

struct Job {
    gait: PaperGait,
    encoder: FrameEncoder,
    writer: Writer,
    rate_hz: f64,
    seconds: Option<f64>,
    safe_frame: Vec<u8>,
    shared: Arc<Shared>,
}

impl Job {
    fn stopped(&self) -> bool {
        self.shared.stop.load(Ordering::SeqCst)
    }

    /// Sleeps until `deadline` or a stop (the stop request unparks this thread).
    fn wait_until(&self, deadline: Instant) {
        loop {
            if self.stopped() {
                return;
            }
            let now = Instant::now();
            if now >= deadline {
                return;
            }
            std::thread::park_timeout(deadline - now);
        }
    }

    /// Asks the controller for its errors and records new ones (each change once).
    fn poll_controller(&mut self, last: &mut Vec<String>) {
        let Some(answer) = self.writer.controller_errors() else {
            return;
        };
        let now = match answer {
            Ok(errors) => errors
                .into_iter()
                .map(|e| format!("controller: {e}"))
                .collect(),
            Err(e) => vec![format!("controller: {e}")],
        };
        if !now.is_empty() && now != *last {
            let mut p = self.shared.progress();
            p.errors.extend(now.iter().cloned());
            p.controller_errors += now.len() as u64;
        }
        *last = now;
    }

    fn run(mut self) {
        let period = 1.0 / self.rate_hz;
        let frames = self
            .seconds
            .map(|s| (s * self.rate_hz).round().max(1.0) as u64);
        let joints = self.encoder.calibration().joint_count();
        let mut angles = vec![0.0; joints];
        let mut buf = vec![0u8; self.encoder.frame_len()];
        let origin = Instant::now();
        let mut failure: Option<String> = None;
        let mut k: u64 = 0;
        let mut next_poll = origin;
        let mut last_errors: Vec<String> = Vec::new();
        while frames.is_none_or(|n| k < n) {
            let deadline = origin + Duration::from_secs_f64(k as f64 * period);
            self.wait_until(deadline);
            if self.stopped() {
                break;
            }
            let t = k as f64 * period;
            if let Err(e) = self.gait.angles(t, &mut angles) {
                failure = Some(format!("gait at t = {t:.3} s: {e}"));
                break;
            }
            let out = match self.encoder.encode_frame(&angles, &mut buf) {
                Ok(out) => out,
                Err(e) => {
                    failure = Some(format!("frame {k} at t = {t:.3} s: {e}"));
                    break;
                }
            };
            let start = Instant::now();
            if let Err(e) = self
                .writer
                .write_all(&buf[..out.len])
                .and_then(|()| self.writer.flush())
            {
                failure = Some(format!("write of frame {k}: {e}"));
                break;
            }
            let end = Instant::now();
            {
                let mut p = self.shared.progress();
                p.frames += 1;
                p.bytes += out.len as u64;
                if start.saturating_duration_since(deadline).as_secs_f64() > period {
                    p.overruns += 1;
                }
                if !out.saturation.is_empty() {
                    p.saturated_frames += 1;
                }
                p.first_write.get_or_insert(end);
                p.last_write = Some(end);
            }
            k += 1;
            if now_due(&mut next_poll, end) {
                self.poll_controller(&mut last_errors);
            }
        }
        if failure.is_none() {
            self.poll_controller(&mut last_errors);
        }
        // The safe pose, whatever ended the stream (unless the port itself failed).
        let safe = self
            .writer
            .write_all(&self.safe_frame)
            .and_then(|()| self.writer.flush());
        let mut p = self.shared.progress();
        match safe {
            Ok(()) => {
                p.safe_pose_sent = true;
                p.bytes += self.safe_frame.len() as u64;
            }
            Err(e) => p.errors.push(format!("safe pose not sent: {e}")),
        }
        p.state = match failure {
            Some(m) => {
                p.errors.push(m);
                "failed"
            }
            None if self.stopped() => "stopped",
            None => "finished",
        };
        drop(p);
        drop(self.writer);
    }
}

/// `GET /api/stream`.
pub async fn status(State(state): State<Arc<AppState>>) -> Json<serde_json::Value> {
    Json(state.stream.status())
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

/// `POST /api/stream/stop`: immediate; answers once the safe pose is sent and the port closed.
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
    use std::collections::VecDeque;
    use std::io::Read;

    use super::*;

    /// A controller on a fake port: records what is written, answers from a queue.
    #[derive(Default)]
    struct FakePort {
        written: Arc<Mutex<Vec<u8>>>,
        replies: VecDeque<u8>,
    }

    impl Read for FakePort {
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

    impl Write for FakePort {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.written.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn encoder() -> FrameEncoder {
        let (cal, policy) = CalibrationSpec::default().build(10).unwrap();
        FrameEncoder::new(
            cal,
            FrameProtocol::MaestroMultipleTargets(nereis::pololu::maestro::Framing::COMPACT),
            policy,
        )
        .unwrap()
    }

    #[test]
    fn get_errors_is_asked_and_decoded_and_a_silent_controller_is_left_alone() {
        let enc = encoder();
        let query = get_errors_query(&enc).unwrap();
        assert_eq!(query.as_deref(), Some(&[0xA1][..]));
        let port = FakePort {
            replies: VecDeque::from([0x02, 0x00]),
            ..FakePort::default()
        };
        let written = port.written.clone();
        let mut link = SerialLink { port, query };
        let errors = link.controller_errors().unwrap().unwrap();
        assert_eq!(errors.len(), 1, "{errors:?}");
        assert_eq!(*written.lock().unwrap(), vec![0xA1]);
        // No reply: an error once, then no more questions.
        assert!(link.controller_errors().unwrap().is_err());
        assert!(link.controller_errors().is_none());
        let ssc = FrameEncoder::new(
            enc.calibration().clone(),
            FrameProtocol::SscAbsolute,
            LimitPolicy::Reject,
        )
        .unwrap();
        assert_eq!(get_errors_query(&ssc).unwrap(), None);
    }

    #[test]
    fn the_stream_shows_controller_errors_and_ends_at_the_safe_pose() {
        let enc = encoder();
        let port = FakePort {
            replies: VecDeque::from([0x00, 0x00, 0x10, 0x00]),
            ..FakePort::default()
        };
        let written = port.written.clone();
        let query = get_errors_query(&enc).unwrap();
        let mut safe_frame = Vec::new();
        enc.encode_frame_vec(&[0.0; 10], &mut safe_frame).unwrap();
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            progress: Mutex::new(Progress {
                state: "streaming",
                ..Progress::default()
            }),
        });
        let frame_len = enc.frame_len();
        let job = Job {
            gait: PaperGait::forward_deg(
                11,
                30.0,
                1.0,
                nereis::gaits::one_wavelength_phase_lag(11),
            )
            .unwrap(),
            encoder: enc,
            writer: Box::new(SerialLink { port, query }),
            rate_hz: 100.0,
            seconds: Some(0.05),
            safe_frame: safe_frame.clone(),
            shared: shared.clone(),
        };
        job.run();
        let p = shared.progress().clone();
        assert_eq!(p.state, "finished");
        assert_eq!(p.frames, 5);
        assert!(p.safe_pose_sent);
        // The first query (no errors) after frame 1, the last one before the safe pose.
        assert_eq!(p.controller_errors, 1, "{:?}", p.errors);
        assert!(p.errors[0].starts_with("controller: "), "{:?}", p.errors);
        let bytes = written.lock().unwrap().clone();
        assert_eq!(bytes.len(), 5 * frame_len + 2 + frame_len);
        assert!(bytes.ends_with(&safe_frame));
    }
}
