//! Streams the forward gait (6) of the 11-link robot (A = 30 deg, f = 1 Hz, one wavelength
//! along the body) to Pololu servo controllers.
//!
//! ```text
//! cargo run --example stream_gait                      # dry run: out/stream_gait/capture.bin
//! cargo run --example stream_gait -- --capture my.bin --seconds 5
//! cargo run --features serialport --example stream_gait -- --port /dev/ttyACM0
//! ```
//!
//! Options: `--port PATH` (real port, needs `--features serialport`), `--baud N` (default
//! 115200), `--capture PATH`, `--seconds S` (default 10), `--rate HZ` (default 50),
//! `--amplitude DEG` (default 30), `--protocol NAME` with the names of `nereis stream
//! --protocol` (`FrameProtocol::NAMES`: maestro-compact, the default, Mini Maestro Set
//! Multiple Targets; maestro-pololu, the same with Pololu addressing, device 12;
//! maestro-set-target; ssc, the paper's Serial 16-Servo Controller, absolute positions).
//! Joint i of the paper drives channel i - 1.
//!
//! The dry run checks every frame, records the exact bytes without waiting (the gait, then
//! the neutral safe pose), then decodes the capture back into joint angles and prints the
//! largest difference from the gait (within half a pulse step).

use std::path::PathBuf;
use std::process::ExitCode;

use nereis::gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use nereis::pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::stream::{
    AngleSource, SafePose, StreamConfig, StreamStats, Streamer, read_capture, record_capture,
};

const LINKS: usize = 11;

struct Options {
    port: Option<String>,
    baud: u32,
    capture: PathBuf,
    seconds: f64,
    rate_hz: f64,
    amplitude_deg: f64,
    protocol: FrameProtocol,
}

fn parse() -> Result<Options, String> {
    let mut o = Options {
        port: None,
        baud: 115_200,
        capture: PathBuf::from("out/stream_gait/capture.bin"),
        seconds: 10.0,
        rate_hz: 50.0,
        amplitude_deg: 30.0,
        protocol: "maestro-compact".parse().map_err(|e| format!("{e}"))?,
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        let number = |s: String| s.parse::<f64>().map_err(|e| format!("{flag}: {e}"));
        match flag.as_str() {
            "--port" => o.port = Some(value()?),
            "--baud" => o.baud = value()?.parse().map_err(|e| format!("--baud: {e}"))?,
            "--capture" => o.capture = PathBuf::from(value()?),
            "--seconds" => o.seconds = number(value()?)?,
            "--rate" => o.rate_hz = number(value()?)?,
            "--amplitude" => o.amplitude_deg = number(value()?)?,
            "--protocol" => {
                o.protocol = value()?.parse().map_err(|e| format!("--protocol: {e}"))?;
            }
            "-h" | "--help" => {
                return Err(
                    "usage: stream_gait [--port PATH] [--baud N] [--capture PATH] \
                            [--seconds S] [--rate HZ] [--amplitude DEG] \
                            [--protocol maestro-compact|maestro-pololu|maestro-set-target|ssc]"
                        .into(),
                );
            }
            other => return Err(format!("unknown argument {other} (try --help)")),
        }
    }
    Ok(o)
}

fn print_stats(s: &StreamStats) {
    println!(
        "sent {} frames, {} bytes; period mean {:.3} ms (nominal {:.3}), min {:.3}, max {:.3}, \
         std {:.3} ms; max lateness {:.3} ms; {} overruns",
        s.frames,
        s.bytes,
        1e3 * s.mean_period_s,
        1e3 * s.nominal_period_s,
        1e3 * s.min_period_s,
        1e3 * s.max_period_s,
        1e3 * s.period_std_s,
        1e3 * s.max_lateness_s,
        s.overruns,
    );
}

fn run(o: &Options) -> Result<(), Box<dyn std::error::Error>> {
    let gait =
        PaperGait::forward_deg(LINKS, o.amplitude_deg, 1.0, one_wavelength_phase_lag(LINKS))?;
    let calibration = Calibration::uniform(LINKS - 1, 0, ChannelCalibration::hobby_servo())?;
    let encoder = FrameEncoder::new(calibration, o.protocol, LimitPolicy::Reject)?;
    let config = StreamConfig::new(o.rate_hz, o.seconds)?;
    println!(
        "forward gait, {LINKS} links, A = {} deg, f = 1 Hz: {} frames of {} bytes at {} Hz ({})",
        o.amplitude_deg,
        config.frames().unwrap_or_default(),
        encoder.frame_len(),
        o.rate_hz,
        o.protocol
    );
    let source = {
        let gait = gait.clone();
        move |t: f64, out: &mut [f64]| gait.angles(t, out)
    };
    let mut streamer = Streamer::new(source, encoder.clone(), config, SafePose::Neutral)?;
    if let Some(port) = &o.port {
        return stream_to_port(port, o.baud, streamer);
    }
    if let Some(dir) = o.capture.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let stats = record_capture(&mut streamer, &o.capture, 1 << 30)?;
    print_stats(&stats);
    println!("dry run: capture written to {}", o.capture.display());
    let frames = read_capture(&o.capture, &encoder)?;
    let mut want = vec![0.0; LINKS - 1];
    let mut worst = 0.0f64;
    // The last frame is the safe pose.
    for (k, got) in frames
        .iter()
        .take(frames.len().saturating_sub(1))
        .enumerate()
    {
        gait.angles(config.time_of(k as u64), &mut want)?;
        for (a, b) in got.iter().zip(&want) {
            worst = worst.max((a - b).abs());
        }
    }
    let step = ChannelCalibration::hobby_servo().quantisation_rad(o.protocol.step_us());
    println!(
        "round trip: {} frames and the safe pose decoded, largest angle error {:.2e} rad (one pulse step = {:.2e} rad)",
        frames.len().saturating_sub(1),
        worst,
        step
    );
    Ok(())
}

#[cfg(feature = "serialport")]
fn stream_to_port<S: AngleSource>(
    port: &str,
    baud: u32,
    mut streamer: Streamer<S>,
) -> Result<(), Box<dyn std::error::Error>> {
    use nereis::pololu::stream::{Duplex, SystemClock, run};
    streamer.check_all()?;
    let serial = nereis::pololu::stream::open_serial_port(port, baud)?;
    if !matches!(streamer.encoder().protocol(), FrameProtocol::SscAbsolute) {
        // Baud-rate indication for a Maestro in "UART, detect baud rate" mode.
        streamer = streamer
            .with_preamble(&[nereis::pololu::maestro::POLOLU_START])
            .poll_errors_every(std::time::Duration::from_secs(1));
    }
    let stats = run(
        &mut streamer,
        &mut Duplex(serial),
        &mut SystemClock::new(),
        &mut (),
    )?;
    print_stats(&stats);
    Ok(())
}

#[cfg(not(feature = "serialport"))]
fn stream_to_port<S: AngleSource>(
    port: &str,
    _baud: u32,
    _streamer: Streamer<S>,
) -> Result<(), Box<dyn std::error::Error>> {
    Err(format!(
        "streaming to the port {port} needs the serial port support: rebuild with \
         `cargo run --features serialport --example stream_gait -- --port {port}` \
         (or omit --port for a dry run into a capture file)"
    )
    .into())
}

fn main() -> ExitCode {
    let options = match parse() {
        Ok(o) => o,
        Err(msg) => {
            eprintln!("{msg}");
            return ExitCode::from(2);
        }
    };
    match run(&options) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
