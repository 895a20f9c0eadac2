//! `nereis stream`: the whole gait is checked before the target is touched, captures are
//! capped and replace a file only when complete, every exit sends the safe pose, and (with
//! `--features serialport`) the real serial path through a pseudo-terminal pair with the
//! device model on the far side.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use nereis::gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};

const BIN: &str = env!("CARGO_BIN_EXE_nereis");

fn scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/viscous-ratio2.toml")
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("stream")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `nereis stream SCENARIO ARGS`, killed after `limit` (then the test fails).
fn stream(args: &[&str], limit: Duration) -> Output {
    let mut child = Command::new(BIN)
        .arg("stream")
        .arg(scenario())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let until = Instant::now() + limit;
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("nereis stream {args:?} ran longer than {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The 5-link scenario's gait (forward, A = 30 deg, f = 1 Hz, phase lag 2 pi / 5).
fn gait() -> PaperGait {
    PaperGait::forward_deg(5, 30.0, 1.0, one_wavelength_phase_lag(5)).unwrap()
}

/// Quarter-microseconds of the default calibration (1500 us + 2000/pi us per rad).
fn quarter_us(angle: f64) -> f64 {
    4.0 * (1500.0 + angle * 2000.0 / std::f64::consts::PI)
}

#[test]
fn a_gait_outside_the_calibration_leaves_an_existing_capture_alone() {
    let dir = scratch("calibration-fails");
    let capture = dir.join("gait.bin");
    std::fs::write(&capture, b"precious").unwrap();
    // The gait reaches 30 deg = 1833 us; the limit 1700 us is passed during the first cycle.
    let cal = dir.join("cal.toml");
    std::fs::write(&cal, "[default]\nmax_us = 1700.0\n").unwrap();
    let o = stream(
        &[
            "--capture",
            capture.to_str().unwrap(),
            "--calibration",
            cal.to_str().unwrap(),
            "--seconds",
            "2",
        ],
        Duration::from_secs(20),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("frame") && e.contains("nothing written"), "{e}");
    assert_eq!(std::fs::read(&capture).unwrap(), b"precious");
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        2,
        "no temporary file is left"
    );
}

#[test]
fn captures_are_capped_before_anything_is_written() {
    let dir = scratch("cap");
    let capture = dir.join("huge.bin");
    // Issue 15: this started writing 1e15 frames until the disk filled.
    let o = stream(
        &[
            "--capture",
            capture.to_str().unwrap(),
            "--rate",
            "1e6",
            "--seconds",
            "1e9",
        ],
        Duration::from_secs(20),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--max-bytes"), "{}", stderr(&o));
    assert!(!capture.exists());
    // 10 frames + the safe pose = 121 bytes: 120 is too few, 121 is enough.
    let args = |max: &'static str| {
        [
            "--capture",
            capture.to_str().unwrap(),
            "--rate",
            "10",
            "--seconds",
            "1",
            "--max-bytes",
            max,
        ]
        .map(str::to_owned)
    };
    let a = args("120");
    let o = stream(&a.each_ref().map(String::as_str), Duration::from_secs(20));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("121 bytes"), "{}", stderr(&o));
    let a = args("121");
    let o = stream(&a.each_ref().map(String::as_str), Duration::from_secs(20));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::metadata(&capture).unwrap().len(), 121);
}

#[test]
fn the_capture_ends_with_the_safe_pose_and_protocol_names_are_the_library_s() {
    let dir = scratch("names");
    let capture = dir.join("pololu.bin");
    let o = stream(
        &[
            "--capture",
            capture.to_str().unwrap(),
            "--protocol",
            "maestro-pololu",
            "--device",
            "7",
            "--rate",
            "10",
            "--seconds",
            "0.5",
        ],
        Duration::from_secs(20),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&capture).unwrap();
    // Set Multiple Targets with Pololu addressing: AA 07 1F 04 00, then 4 targets.
    assert_eq!(bytes.len(), 6 * 13);
    for frame in bytes.chunks(13) {
        assert_eq!(&frame[..5], &[0xAA, 7, 0x1F, 4, 0]);
    }
    let mut angles = [0.0; 4];
    for (k, frame) in bytes.chunks(13).enumerate() {
        if k < 5 {
            gait().angles(k as f64 / 10.0, &mut angles).unwrap();
        } else {
            angles = [0.0; 4];
        }
        for (t, a) in frame[5..].chunks(2).zip(angles) {
            let q = f64::from(u32::from(t[0]) | (u32::from(t[1]) << 7));
            assert!((q - quarter_us(a)).abs() <= 0.5 + 1e-9, "frame {k}");
        }
    }
    // One spelling each: the old example's alias is refused with the list of names.
    let o = stream(
        &[
            "--capture",
            capture.to_str().unwrap(),
            "--protocol",
            "maestro",
        ],
        Duration::from_secs(20),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("maestro-set-target"), "{}", stderr(&o));
}

#[cfg(feature = "serialport")]
mod serial {
    //! The real serial path: `nereis stream --port` on the slave side of a pseudo-terminal,
    //! the Maestro device model on the master side (answering Get Errors).

    use std::io::{Read, Write};
    use std::process::Child;

    use nereis::pololu::device::maestro::{
        MaestroEvent, MaestroModel, MaestroModelKind, MaestroSettings,
    };
    use nereis::pololu::maestro::MaestroCommand;
    use serialport::{SerialPort, TTYPort};

    use super::*;

    /// What the far side saw.
    #[derive(Debug, Default)]
    struct FarSide {
        /// Targets (quarter-us) of channels 0-3 after each Set Multiple Targets.
        frames: Vec<[u16; 4]>,
        get_errors: usize,
        baud_indications: usize,
        errors: usize,
    }

    /// A pseudo-terminal pair whose master side is not inherited by the `nereis` child (the
    /// serialport crate opens it without close-on-exec; an inherited copy would keep it
    /// open after the test closes its own).
    fn pair() -> (TTYPort, TTYPort) {
        use std::os::fd::AsRawFd;
        let (master, slave) = TTYPort::pair().unwrap();
        for fd in [master.as_raw_fd(), slave.as_raw_fd()] {
            nix::fcntl::fcntl(
                fd,
                nix::fcntl::FcntlArg::F_SETFD(nix::fcntl::FdFlag::FD_CLOEXEC),
            )
            .unwrap();
        }
        (master, slave)
    }

    fn spawn(port: &str, seconds: &str) -> Child {
        Command::new(BIN)
            .arg("stream")
            .arg(scenario())
            .args(["--port", port, "--rate", "50", "--seconds", seconds])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }

    /// Reads the master side into the device model until `stop(&far)` or EOF/EIO, answering
    /// replies.
    fn serve(
        master: &mut TTYPort,
        child: &mut Child,
        mut stop: impl FnMut(&FarSide) -> bool,
    ) -> FarSide {
        master.set_timeout(Duration::from_millis(50)).unwrap();
        let mut model = MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Mini12));
        let mut far = FarSide::default();
        let mut buf = [0u8; 256];
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            assert!(Instant::now() < until, "the stream never ended");
            if stop(&far) {
                return far;
            }
            let n = match master.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                    if child.try_wait().unwrap().is_some() {
                        break;
                    }
                    continue;
                }
                Err(_) => break, // EIO: the slave side closed
            };
            for &b in &buf[..n] {
                let mut answer = None;
                let mut frame = false;
                model.push(b, &mut |e| match e {
                    MaestroEvent::Executed { command, reply, .. } => {
                        if let MaestroCommand::SetMultipleTargets(_) = command {
                            frame = true;
                        }
                        if let MaestroCommand::GetErrors = command {
                            far.get_errors += 1;
                        }
                        answer = reply;
                    }
                    MaestroEvent::BaudRateIndication => far.baud_indications += 1,
                    MaestroEvent::Error { .. } => far.errors += 1,
                    _ => {}
                });
                if frame {
                    far.frames
                        .push([0, 1, 2, 3].map(|c| model.target(c).unwrap_or(0)));
                }
                if let Some(reply) = answer {
                    let mut out = [0u8; 4];
                    let len = reply.encode(&mut out).unwrap();
                    master.write_all(&out[..len]).unwrap();
                }
            }
        }
        far
    }

    fn check_gait(far: &FarSide, gait_frames: usize) {
        let mut angles = [0.0; 4];
        for (k, targets) in far.frames.iter().take(gait_frames).enumerate() {
            gait().angles(k as f64 / 50.0, &mut angles).unwrap();
            for (t, a) in targets.iter().zip(angles) {
                assert!(
                    (f64::from(*t) - quarter_us(a)).abs() <= 0.5 + 1e-9,
                    "frame {k}: {t} vs {}",
                    quarter_us(a)
                );
            }
        }
    }

    const NEUTRAL: [u16; 4] = [6000; 4];

    #[test]
    fn frames_reach_the_device_model_and_the_stream_ends_at_the_safe_pose() {
        let (mut master, slave) = pair();
        let name = slave.name().unwrap();
        let mut child = spawn(&name, "0.5");
        let far = serve(&mut master, &mut child, |_| false);
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
        assert_eq!(far.frames.len(), 26, "25 frames and the safe pose: {far:?}");
        check_gait(&far, 25);
        assert_eq!(far.frames.last(), Some(&NEUTRAL));
        assert_eq!(far.baud_indications, 1);
        // Asked after frame 0 and once more before the safe pose, both answered.
        assert_eq!(far.get_errors, 2, "{far:?}");
        assert_eq!(far.errors, 0);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("sent 25 frames") && text.contains("safe pose sent"),
            "{text}"
        );
        drop(slave);
    }

    #[test]
    fn sigterm_ends_a_port_stream_at_the_safe_pose() {
        let (mut master, slave) = pair();
        let name = slave.name().unwrap();
        let mut child = spawn(&name, "60");
        let mut signalled = false;
        let pid = child.id().to_string();
        let far = serve(&mut master, &mut child, |far| {
            if far.frames.len() >= 10 && !signalled {
                let ok = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
                assert!(ok.success());
                signalled = true;
            }
            false
        });
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
        assert!(stderr(&out).contains("interrupted"), "{}", stderr(&out));
        assert!(far.frames.len() >= 11, "{far:?}");
        check_gait(&far, far.frames.len() - 1);
        assert_eq!(far.frames.last(), Some(&NEUTRAL));
        drop(slave);
    }

    #[test]
    fn the_far_end_closing_mid_stream_is_a_clear_error_within_a_second() {
        let (mut master, slave) = pair();
        let name = slave.name().unwrap();
        let mut child = spawn(&name, "60");
        let far = serve(&mut master, &mut child, |far| far.frames.len() >= 10);
        assert!(far.frames.len() >= 10);
        let closed = Instant::now();
        drop(slave);
        drop(master);
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(
                closed.elapsed() < Duration::from_secs(5),
                "nereis stream hangs after the far end closed"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        let took = closed.elapsed();
        let out = child.wait_with_output().unwrap();
        assert_eq!(status.code(), Some(1), "{}", stderr(&out));
        assert!(took < Duration::from_secs(1), "took {took:?}");
        let e = stderr(&out);
        assert!(e.contains(&name) && e.contains("write failed"), "{e}");
        assert!(e.contains("safe pose not sent"), "{e}");
    }
}
