//! `nereis stream`: the scenario's gait to Pololu servo controllers (`nereis::pololu`).
//!
//! Joint `i` of the paper (1-based, between links `i` and `i + 1`) drives channel
//! `first_channel + i - 1` unless the calibration file says otherwise.

use std::path::{Path, PathBuf};

use nereis::gaits::PaperGait;
use nereis::pololu::calibration::{
    Calibration, ChannelCalibration, Direction, JointChannel, LimitPolicy,
};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::maestro::Framing;
use nereis::pololu::stream::{StreamConfig, StreamStats, record_capture};
use serde::Deserialize;

use crate::{CliError, scenario};

/// The arguments of `nereis stream`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("target").required(true).args(["port", "capture"])))]
pub struct StreamArgs {
    /// The scenario file (TOML); its [robot] links and [gait] are streamed.
    scenario: PathBuf,
    /// A serial port (e.g. /dev/ttyACM0); needs a build with `--features serialport`.
    #[arg(long, value_name = "PATH")]
    port: Option<String>,
    /// Dry run: write the exact bytes to this file, without real-time pacing.
    #[arg(long, value_name = "FILE")]
    capture: Option<PathBuf>,
    /// maestro-compact (Set Multiple Targets, Mini Maestro), maestro-pololu (the same with
    /// Pololu addressing, --device), maestro-set-target (one Set Target per joint, every
    /// Maestro) or ssc (absolute positions, the paper's Serial 16-Servo Controller).
    #[arg(long, default_value = "maestro-compact", value_name = "PROTOCOL")]
    protocol: String,
    /// Device number for maestro-pololu.
    #[arg(long, default_value_t = 12)]
    device: u8,
    /// Calibration file (TOML); default: hobby servos on channels 0.. (1500 us neutral,
    /// 2000/pi us per rad, 992-2000 us).
    #[arg(long, value_name = "FILE.toml")]
    calibration: Option<PathBuf>,
    /// Seconds of gait to send.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Frames per second.
    #[arg(long, default_value_t = 50.0)]
    rate: f64,
    /// Serial baud rate.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
}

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
            let file: CalibrationFile =
                toml::from_str(&text).map_err(|e| scenario::toml_error(p, &text, &e))?;
            (file, p.display().to_string())
        }
        None => (CalibrationFile::default(), "calibration".to_owned()),
    };
    file.build(joints)
        .map_err(|m| CliError::user(format!("{name}: {m}")))
}

/// The protocol names `stream` and `console` accept.
pub(crate) const PROTOCOLS: [&str; 4] = [
    "maestro-compact",
    "maestro-pololu",
    "maestro-set-target",
    "ssc",
];

/// The frame protocol called `name` (one of [`PROTOCOLS`], or `maestro` for `maestro-compact`).
pub(crate) fn frame_protocol(name: &str, device: u8) -> Option<FrameProtocol> {
    Some(match name {
        "maestro-compact" | "maestro" => FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
        "maestro-pololu" => FrameProtocol::MaestroMultipleTargets(Framing::pololu(device)),
        "maestro-set-target" => FrameProtocol::MaestroSetTarget(Framing::COMPACT),
        "ssc" => FrameProtocol::SscAbsolute,
        _ => return None,
    })
}

fn protocol(name: &str, device: u8) -> Result<FrameProtocol, CliError> {
    frame_protocol(name, device).ok_or_else(|| {
        CliError::user(format!(
            "--protocol {name}: expected {}",
            PROTOCOLS.join(", ")
        ))
    })
}

fn print_stats(s: &StreamStats) {
    println!(
        "sent {} frames, {} bytes; period mean {:.3} ms (nominal {:.3}); max lateness {:.3} ms; \
         {} overruns",
        s.frames,
        s.bytes,
        1e3 * s.mean_period_s,
        1e3 * s.nominal_period_s,
        1e3 * s.max_lateness_s,
        s.overruns,
    );
}

/// Runs `nereis stream`.
pub fn run(a: &StreamArgs) -> Result<(), CliError> {
    let (_, s) = scenario::load(&a.scenario)?;
    let links = s.robot.links;
    let gait = s
        .gait
        .gait(links)
        .map_err(|e| CliError::user(format!("{}: {e}", a.scenario.display())))?;
    let protocol = protocol(&a.protocol, a.device)?;
    let (cal, policy) = calibration(a.calibration.as_deref(), links - 1)?;
    let encoder = FrameEncoder::new(cal, protocol, policy)
        .map_err(|e| CliError::user(format!("--protocol {}: {e}", a.protocol)))?;
    let config = StreamConfig::new(a.rate, a.seconds)
        .map_err(|e| CliError::user(format!("--rate/--seconds: {e}")))?;
    let prelude = format!(
        "{} gait, {links} links, A = {} deg, f = {} Hz: {} frames of {} bytes at {} Hz ({})",
        nereis::metrics::gait_kind_name(s.gait.kind),
        s.gait.amplitude_deg,
        s.gait.frequency_hz,
        config.frames(),
        encoder.frame_len(),
        a.rate,
        a.protocol
    );
    if let Some(port) = &a.port {
        return to_port(port, a.baud, &gait, &encoder, &config, &prelude);
    }
    eprintln!("{prelude}");
    let Some(capture) = &a.capture else {
        return Err(CliError::user("give --port PATH or --capture FILE"));
    };
    let stats = record_capture(&gait, &encoder, &config, capture)
        .map_err(|e| CliError::run(format!("{}: {e}", capture.display()).replace('\n', " ")))?;
    print_stats(&stats);
    println!("dry run: capture written to {}", capture.display());
    Ok(())
}

#[cfg(feature = "serialport")]
fn to_port(
    port: &str,
    baud: u32,
    gait: &PaperGait,
    encoder: &FrameEncoder,
    config: &StreamConfig,
    prelude: &str,
) -> Result<(), CliError> {
    use std::io::Write;
    eprintln!("{prelude}");
    let fail = |e: &dyn std::fmt::Display| CliError::run(format!("{port}: {e}"));
    let mut serial = nereis::pololu::stream::open_serial_port(port, baud)
        .map_err(|e| CliError::user(format!("{port}: {e}")))?;
    if !matches!(encoder.protocol(), FrameProtocol::SscAbsolute) {
        // Baud-rate indication for a Maestro in "UART, detect baud rate" mode.
        serial
            .write_all(&[nereis::pololu::maestro::POLOLU_START])
            .map_err(|e| fail(&e))?;
    }
    let mut clock = nereis::pololu::stream::SystemClock::new();
    let stats = nereis::pololu::stream::stream(gait, encoder, config, &mut serial, &mut clock)
        .map_err(|e| fail(&e))?;
    print_stats(&stats);
    Ok(())
}

#[cfg(not(feature = "serialport"))]
fn to_port(
    port: &str,
    _baud: u32,
    _gait: &PaperGait,
    _encoder: &FrameEncoder,
    _config: &StreamConfig,
    _prelude: &str,
) -> Result<(), CliError> {
    Err(CliError::user(format!(
        "--port {port}: this nereis was built without serial ports; rebuild with \
         `--features serialport` (e.g. cargo install --path . --features serialport), or use \
         --capture FILE for a dry run"
    )))
}
