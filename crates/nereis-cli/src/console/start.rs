//! The body of `POST /api/stream/start` and its checks, apart from the server and the target.
//!
//! Self-contained on purpose (it uses only `nereis`, `serde`, `thiserror` and the sibling
//! `request.rs`), so that the fuzz crate (`fuzz/fuzz_targets/console_stream_start.rs`)
//! compiles this very file with `#[path]` and feeds it arbitrary JSON, as `console_json` does
//! for `request.rs`. The calibration is a type parameter ([`CalibrationSpec`]): the console
//! reads the keys of `nereis stream`'s calibration file; the frames' source is an argument of
//! [`checked_cycle`] (the console passes the one `nereis stream` sends).

use nereis::gaits::ShapeTrajectory;
use nereis::metrics::{GaitName, Scenario};
use nereis::pololu::calibration::{Calibration, LimitPolicy};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::stream::StreamConfig;
use serde::Deserialize;

use super::request::{RequestError, checked_scenario};

/// Highest frame rate the console streams, Hz.
pub const MAX_RATE_HZ: f64 = 1000.0;
/// Lowest frame rate the console streams, Hz.
pub const MIN_RATE_HZ: f64 = 0.1;
/// Longest timed stream, s (one day; leave `seconds` out to stream until stopped).
pub const MAX_SECONDS: f64 = 86_400.0;
/// Longest capture file name, characters.
pub const MAX_NAME: usize = 128;
/// Samples of one cycle of the gait checked against the calibration before a stream starts.
pub const CYCLE_SAMPLES: usize = 200;

/// Where the bytes go.
#[derive(Clone, Debug, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Target {
    /// A capture file in the capture directory (raw bytes, exactly what a port would carry):
    /// a plain name (letters, digits, `.`, `_`, `-`; no path separators, not starting with a
    /// dot).
    Capture(String),
    /// A serial port (needs the `serialport` feature).
    Port(String),
}

/// The body of `POST /api/stream/start`, with the calibration read as `C`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartRequest<C> {
    /// The scenario whose `[robot] links` and `[gait]` are streamed, or with `control` its
    /// closed loop (as `nereis stream` sends them).
    pub scenario: Scenario,
    /// `{"capture": "NAME"}` or `{"port": "PATH"}`.
    pub target: Target,
    /// Replace an existing capture file of that name (default false: refused).
    #[serde(default)]
    pub overwrite: bool,
    /// One of `FrameProtocol::NAMES` (default maestro-compact).
    #[serde(default = "default_protocol")]
    pub protocol: String,
    /// Device number for maestro-pololu (default 12).
    #[serde(default = "default_device")]
    pub device: u8,
    /// Serial baud rate (default 115200).
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// The calibration (default: hobby servos).
    #[serde(default)]
    pub calibration: C,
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

/// A calibration as the request gives it.
pub trait CalibrationSpec {
    /// The calibration of `joints` joints; the message names the key (without `calibration.`).
    fn build_for(&self, joints: usize) -> Result<(Calibration, LimitPolicy), String>;
}

/// Why a start is refused (the server answers 400 with the message).
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The scenario, or the console's caps on it.
    #[error("{0}")]
    Scenario(RequestError),
    /// An unknown protocol.
    #[error("protocol: {0}")]
    Protocol(String),
    /// The calibration does not build.
    #[error("calibration.{0}")]
    Calibration(String),
    /// The protocol cannot carry the calibration's channels.
    #[error("protocol = {protocol:?}: {message}")]
    Encoder {
        /// The protocol given.
        protocol: String,
        /// Why.
        message: String,
    },
    /// A frame rate out of range.
    #[error("rate_hz = {0}: expected frames per second from {MIN_RATE_HZ} to {MAX_RATE_HZ}")]
    Rate(f64),
    /// A duration out of range.
    #[error(
        "seconds = {0}: expected a number above 0 and at most {MAX_SECONDS} (or leave it out: \
         until stopped)"
    )]
    Seconds(f64),
    /// The rate and the duration give no stream.
    #[error("rate_hz/seconds: {0}")]
    Config(String),
    /// A baud rate out of range.
    #[error("baud = {0}: expected 1200 to 2000000")]
    Baud(u32),
    /// A safe pose of the wrong length.
    #[error("safe_pose_deg: {given} angles for {joints} joints")]
    SafePoseLength {
        /// Angles given.
        given: usize,
        /// Joints of the robot.
        joints: usize,
    },
    /// A safe pose angle that is not finite.
    #[error("safe_pose_deg: {0} is not a finite angle")]
    SafePoseAngle(f64),
    /// The gait (or the closed loop's reach) does not encode with the calibration.
    #[error(
        "the gait does not fit the calibration {at}: {message} (lower the amplitude, widen the \
         limits or set calibration.limit = \"saturate\")"
    )]
    Misfit {
        /// Where (a time of the cycle, or the closed loop's reach).
        at: String,
        /// The encoder's message.
        message: String,
    },
    /// The frames' source failed.
    #[error("gait: {0}")]
    Gait(String),
    /// A capture name that is not a plain file name.
    #[error(
        "target.capture = {0:?}: expected a file name (1 to {MAX_NAME} letters, digits, '.', \
         '_' or '-', not starting with '.'; no path separators): captures are written only \
         into the console's capture directory"
    )]
    CaptureName(String),
}

/// A start request that passed every check that needs no target and no source.
#[derive(Debug)]
pub struct CheckedStart {
    /// The scenario, checked ([`checked_scenario`]).
    pub scenario: Scenario,
    /// The protocol, with the device number.
    pub protocol: FrameProtocol,
    /// The encoder of the calibration.
    pub encoder: FrameEncoder,
    /// The rate and the duration.
    pub config: StreamConfig,
    /// The safe pose, rad, one angle per joint.
    pub safe_rad: Vec<f64>,
    /// Joints of the robot (links - 1).
    pub joints: usize,
    /// One cycle of the gait, s (1 / f for a CPG or a closed loop).
    pub period_s: f64,
}

/// Whether `name` is a plain file name for the capture directory.
pub fn capture_name(name: &str) -> Result<&str, StartError> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(name)
    } else {
        Err(StartError::CaptureName(name.chars().take(40).collect()))
    }
}

/// Checks a start request before anything is opened: the scenario (as `POST /api/simulate`
/// checks it), the protocol, the calibration, the rate, the duration, the baud rate, the safe
/// pose, a capture name, and for a closed loop every joint at `+-(A +
/// control.max_offset_deg)` against the calibration.
pub fn checked_start<C: CalibrationSpec>(
    req: &StartRequest<C>,
) -> Result<CheckedStart, StartError> {
    let s = checked_scenario(&req.scenario).map_err(StartError::Scenario)?;
    let joints = s.robot.link_count() - 1;
    let protocol = req
        .protocol
        .parse::<FrameProtocol>()
        .map_err(|e| StartError::Protocol(e.to_string()))?;
    let protocol = protocol.with_device_number(req.device);
    let (cal, policy) = req
        .calibration
        .build_for(joints)
        .map_err(StartError::Calibration)?;
    let encoder = FrameEncoder::new(cal, protocol, policy).map_err(|e| StartError::Encoder {
        protocol: req.protocol.clone(),
        message: e.to_string(),
    })?;
    if !(req.rate_hz.is_finite() && (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&req.rate_hz)) {
        return Err(StartError::Rate(req.rate_hz));
    }
    let config = match req.seconds {
        Some(sec) if !(sec.is_finite() && sec > 0.0 && sec <= MAX_SECONDS) => {
            return Err(StartError::Seconds(sec));
        }
        Some(sec) => StreamConfig::new(req.rate_hz, sec),
        None => StreamConfig::until_cancelled(req.rate_hz),
    }
    .map_err(|e| StartError::Config(e.to_string()))?;
    if !(1_200..=2_000_000).contains(&req.baud) {
        return Err(StartError::Baud(req.baud));
    }
    let safe_rad: Vec<f64> = match &req.safe_pose_deg {
        None => vec![0.0; joints],
        Some(v) if v.len() != joints => {
            return Err(StartError::SafePoseLength {
                given: v.len(),
                joints,
            });
        }
        Some(v) => {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(StartError::SafePoseAngle(*x));
            }
            v.iter().map(|d| d.to_radians()).collect()
        }
    };
    if let Target::Capture(name) = &req.target {
        capture_name(name)?;
    }
    // A closed loop adds its offset to the amplitude: every joint at +-(A +
    // control.max_offset_deg) must encode.
    if let Some(c) = &s.control {
        let reach = (s.gait.amplitude_deg + c.max_offset_deg).to_radians();
        let mut angles = vec![0.0; joints];
        let mut buf = vec![0u8; encoder.frame_len()];
        for sign in [1.0, -1.0] {
            angles.fill(sign * reach);
            encoder
                .encode_frame(&angles, &mut buf)
                .map_err(|e| StartError::Misfit {
                    at: format!(
                        "at the closed loop's reach, every joint at {:+.1} deg (A = {} deg plus \
                         control.max_offset_deg = {} deg)",
                        sign * reach.to_degrees(),
                        s.gait.amplitude_deg,
                        c.max_offset_deg
                    ),
                    message: e.to_string(),
                })?;
        }
    }
    let period_s = match s.gait.kind {
        GaitName::Cpg => None,
        _ => s
            .gait
            .trajectory(s.robot.link_count())
            .ok()
            .and_then(|g| g.period()),
    }
    .unwrap_or(1.0 / s.gait.frequency_hz);
    Ok(CheckedStart {
        scenario: s,
        protocol,
        encoder,
        config,
        safe_rad,
        joints,
        period_s,
    })
}

/// Checks that one cycle of the frames' `source` ([`CYCLE_SAMPLES`] times over
/// `period_s`) encodes with the calibration (joint limits with `limit = "reject"`); a later
/// frame that does not still ends the stream at the safe pose.
pub fn checked_cycle<F>(c: &CheckedStart, source: &mut F) -> Result<(), StartError>
where
    F: FnMut(f64, &mut [f64]) -> Result<(), String> + ?Sized,
{
    let mut angles = vec![0.0; c.joints];
    let mut buf = vec![0u8; c.encoder.frame_len()];
    for k in 0..CYCLE_SAMPLES {
        let t = c.period_s * k as f64 / CYCLE_SAMPLES as f64;
        source(t, &mut angles).map_err(StartError::Gait)?;
        c.encoder
            .encode_frame(&angles, &mut buf)
            .map_err(|e| StartError::Misfit {
                at: format!("at t = {t:.3} s"),
                message: e.to_string(),
            })?;
    }
    Ok(())
}
