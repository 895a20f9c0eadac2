//! Which files the command may read and write (issue 28): outputs that are inputs (compared by
//! device and inode), FIFOs as inputs or outputs, a failed write that must keep the old file,
//! signals during a capture, and a standard output that fails (a closed pipe, a full disk).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_nereis");

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios")
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("files")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A copy of the 5-link viscous scenario (4 joints) in `dir`.
fn scenario_in(dir: &Path) -> PathBuf {
    let s = dir.join("s.toml");
    std::fs::copy(scenarios().join("viscous-ratio2.toml"), &s).unwrap();
    s
}

fn text(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Waits for `child` at most `limit`, then kills it and fails (the command blocked).
fn finish(mut child: Child, what: &str, limit: Duration) -> Output {
    let until = Instant::now() + limit;
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} ran longer than {limit:?} (it blocked)");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

/// Runs `nereis ARGS` (failing if it takes more than 30 s).
fn nereis(args: &[&str]) -> Output {
    let child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    finish(child, &format!("nereis {args:?}"), Duration::from_secs(30))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `nereis ARGS` exits 2 with one line naming every fragment.
fn refused(args: &[&str], fragments: &[&str]) {
    let o = nereis(args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "nereis {args:?}: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "nereis {args:?}: {e}");
    for f in fragments {
        assert!(e.contains(f), "nereis {args:?}: `{f}` not in {e}");
    }
}

fn mkfifo(path: &Path) {
    assert!(Command::new("mkfifo").arg(path).status().unwrap().success());
}

fn is_fifo(path: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_fifo())
}

/// The files in `dir` whose names start with `.` (the command's temporary files).
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect()
}

/// Issue 28 (2): `stream --capture` renamed its temporary file over a FIFO (as root, over
/// `/dev/ttyACM0` too). A target that is not a regular file, or is a symbolic link, is refused
/// and left as it was.
#[test]
fn a_capture_never_replaces_a_fifo_or_a_link() {
    let dir = scratch("capture-fifo");
    let s = scenario_in(&dir);
    let fifo = dir.join("ttyACM0");
    mkfifo(&fifo);
    refused(
        &[
            "stream",
            text(&s),
            "--capture",
            text(&fifo),
            "--seconds",
            "1",
        ],
        &["--capture", "ttyACM0", "not a regular file"],
    );
    assert!(is_fifo(&fifo), "the FIFO was replaced");
    // A link to the FIFO: refused as a link, neither it nor the FIFO replaced.
    let link = dir.join("link.bin");
    std::os::unix::fs::symlink(&fifo, &link).unwrap();
    refused(
        &[
            "stream",
            text(&s),
            "--capture",
            text(&link),
            "--seconds",
            "1",
        ],
        &["link.bin", "symbolic link"],
    );
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(is_fifo(&fifo), "the FIFO was replaced");
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
}

/// Issue 28 (5): `simulate s.toml --trajectory s.toml` (or through a link to it) replaced the
/// scenario with the CSV, and `sweep --out` given a hard link to the scenario did the same.
/// Every output of every command is compared with every input by device and inode.
#[test]
fn an_output_is_never_one_of_the_inputs() {
    let dir = scratch("same-file");
    let s = scenario_in(&dir);
    let before = std::fs::read(&s).unwrap();
    let soft = dir.join("soft.toml");
    std::os::unix::fs::symlink(&s, &soft).unwrap();
    let hard = dir.join("hard.csv");
    std::fs::hard_link(&s, &hard).unwrap();
    let (s, soft, hard) = (text(&s), text(&soft), text(&hard));
    let named = ["is the scenario file", "device and inode"];
    refused(&["simulate", s, "--trajectory", s], &named);
    refused(&["simulate", soft, "--trajectory", s], &named);
    refused(&["simulate", s, "--trajectory", hard], &named);
    refused(
        &["sweep", s, "--vary", "gait.amplitude_deg=20", "--out", hard],
        &named,
    );
    refused(&["stream", s, "--capture", hard, "--seconds", "1"], &named);
    refused(
        &[
            "optimize",
            s,
            "--objective",
            "efficiency",
            "--vary",
            "gait.amplitude_deg=10:50",
            "--history",
            hard,
        ],
        &named,
    );
    // The calibration is an input of `stream` too.
    let cal = dir.join("cal.toml");
    std::fs::write(&cal, "[default]\nmax_us = 2000.0\n").unwrap();
    refused(
        &[
            "stream",
            s,
            "--calibration",
            text(&cal),
            "--capture",
            text(&cal),
        ],
        &["is the calibration file"],
    );
    // And the marker files of `identify`.
    let markers = dir.join("run.csv");
    std::fs::write(&markers, "time_s,link,x_m,y_m\n0,0,0,0\n0.04,0,0.001,0\n").unwrap();
    std::fs::write(
        dir.join("runs.toml"),
        "[[fit]]\nkey = \"substrate.tangential.c\"\ninitial = 0.3\n\
         [[run]]\nscenario = \"s.toml\"\nmarkers = \"run.csv\"\n",
    )
    .unwrap();
    let runs = dir.join("runs.toml");
    refused(
        &["identify", text(&runs), "--residuals", text(&markers)],
        &["is the marker file", "run.csv"],
    );
    refused(
        &["identify", text(&runs), "--residuals", text(&runs)],
        &["is the identify file"],
    );
    assert_eq!(
        std::fs::read(s).unwrap(),
        before,
        "the scenario was overwritten"
    );
    assert!(
        std::fs::read_to_string(&markers)
            .unwrap()
            .starts_with("time_s,link")
    );
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
}

/// Issue 28 (17): a FIFO as the scenario, the calibration or `--trajectory` blocked forever
/// (opening a FIFO waits for the other end). Non-regular files are refused at once.
#[test]
fn fifos_are_refused_without_blocking() {
    let dir = scratch("fifo-inputs");
    let s = scenario_in(&dir);
    let fifo = dir.join("pipe");
    mkfifo(&fifo);
    let s = text(&s);
    let f = text(&fifo);
    refused(&["simulate", f], &["pipe", "not a regular file"]);
    refused(
        &["simulate", s, "--trajectory", f],
        &["--trajectory", "not a regular file"],
    );
    refused(
        &[
            "stream",
            s,
            "--calibration",
            f,
            "--capture",
            text(&dir.join("c.bin")),
        ],
        &["pipe", "not a regular file"],
    );
    refused(
        &[
            "sweep",
            f,
            "--vary",
            "gait.amplitude_deg=20",
            "--out",
            text(&dir.join("o.csv")),
        ],
        &["pipe", "not a regular file"],
    );
    assert!(is_fifo(&fifo));
    assert!(!dir.join("c.bin").exists() && !dir.join("o.csv").exists());
}

/// Issue 28 (17): `--trajectory` truncated the old file first, so a full disk lost it. The
/// file size limit (`ulimit -f`, with SIGXFSZ ignored so that writes fail with EFBIG) stands in
/// for the full disk: the command fails, the old file is as it was and no temporary is left.
#[test]
fn a_failed_trajectory_write_keeps_the_old_file() {
    let dir = scratch("full-disk");
    let s = scenario_in(&dir);
    let out = dir.join("out.csv");
    std::fs::write(&out, "the old trajectory\n").unwrap();
    // 2 blocks of 512 bytes: the 5-link trajectory (several cycles of 32 steps, 14 numbers a
    // row) is far longer.
    let o = Command::new("sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 2 && exec \"$0\" \"$@\"")
        .arg(BIN)
        .args(["simulate", text(&s), "--trajectory", text(&out)])
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("out.csv"), "{e}");
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        "the old trajectory\n"
    );
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
    // Without the limit the same command replaces it.
    let o = nereis(&["simulate", text(&s), "--trajectory", text(&out)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = std::fs::read_to_string(&out).unwrap();
    assert!(
        csv.starts_with("time_s,x_m,y_m,theta_rad,link0_x_m"),
        "{csv:.80}"
    );
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
}

/// The neutral safe pose of the default calibration on 4 joints from channel 0, as Set
/// Multiple Targets (0x9F, count, first channel, then each target's quarter-microseconds
/// 4 * 1500 = 6000 in two 7-bit bytes).
fn safe_pose_frame() -> Vec<u8> {
    let target = 4 * 1500u16;
    let mut frame = vec![0x9F, 4, 0];
    for _ in 0..4 {
        frame.push((target & 0x7F) as u8);
        frame.push((target >> 7) as u8);
    }
    frame
}

/// Issue 28 (10): SIGINT or SIGTERM during `--capture` killed the command and left a
/// temporary file of megabytes that did not end at the safe pose. A signal now ends the
/// capture at the safe pose; the capture is renamed into place, the exit status is 1 and
/// no temporary is left.
#[test]
fn a_signal_during_a_capture_ends_it_at_the_safe_pose() {
    let safe = safe_pose_frame();
    assert_eq!(
        safe,
        [0x9F, 4, 0, 0x70, 0x2E, 0x70, 0x2E, 0x70, 0x2E, 0x70, 0x2E]
    );
    for signal in ["INT", "TERM"] {
        let dir = scratch(&format!("signal-{signal}"));
        let s = scenario_in(&dir);
        let capture = dir.join("gait.bin");
        std::fs::write(&capture, b"an old capture").unwrap();
        // 2e6 frames of 11 bytes (22 MB): seconds to write, interrupted well before the end.
        let child = Command::new(BIN)
            .args(["stream", text(&s), "--capture", text(&capture)])
            .args([
                "--seconds",
                "2000",
                "--rate",
                "1000",
                "--max-bytes",
                "100000000",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Wait until the temporary file holds frames, then interrupt.
        let until = Instant::now() + Duration::from_secs(60);
        loop {
            let writing = std::fs::read_dir(&dir).unwrap().any(|e| {
                let e = e.unwrap();
                e.file_name().to_string_lossy().starts_with(".gait.bin")
                    && e.metadata().is_ok_and(|m| m.len() > 10_000)
            });
            if writing {
                break;
            }
            assert!(Instant::now() < until, "no temporary file appeared");
            std::thread::sleep(Duration::from_millis(2));
        }
        let killed = Command::new("kill")
            .args(["-s", signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let o = finish(child, "the interrupted capture", Duration::from_secs(30));
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "SIG{signal}: {e}");
        assert!(e.contains("interrupted") && e.contains("safe pose"), "{e}");
        let bytes = std::fs::read(&capture).unwrap();
        assert_eq!(bytes.len() % 11, 0, "SIG{signal}: {} bytes", bytes.len());
        assert!(
            bytes.len() > 10_000 && bytes.len() < 2_000_001 * 11,
            "{}",
            bytes.len()
        );
        assert_eq!(&bytes[bytes.len() - 11..], &safe[..], "SIG{signal}");
        // Only the last frame is the safe pose: the capture was cut short, not finished.
        let frames = bytes.len() / 11;
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            out.contains(&format!("sent {} frames", frames - 1)),
            "{out}"
        );
        assert!(
            temporaries(&dir).is_empty(),
            "SIG{signal}: {:?}",
            temporaries(&dir)
        );
    }
}

/// The commands whose results go to standard output.
fn printing_commands(s: &str) -> Vec<Vec<String>> {
    [
        vec!["schema"],
        vec!["presets"],
        vec!["presets", "--json"],
        vec!["simulate", s],
        vec!["simulate", s, "--json"],
    ]
    .into_iter()
    .map(|a| a.into_iter().map(str::to_owned).collect())
    .collect()
}

/// Issue 28 (11): `nereis schema | head -c 10` and `nereis presets --json > /dev/full`
/// panicked (exit 101). A closed pipe ends quietly (exit 141, nothing on stderr); a full disk
/// is a one-line error and exit 1.
#[test]
fn standard_output_errors_do_not_panic() {
    let dir = scratch("stdout");
    let s = scenario_in(&dir);
    for args in printing_commands(text(&s)) {
        // A pipe whose reading end is closed before the command starts.
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let child = Command::new(BIN)
            .args(&args)
            .stdout(writer)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let o = finish(child, &format!("nereis {args:?}"), Duration::from_secs(30));
        let e = stderr(&o);
        assert_eq!(
            o.status.code(),
            Some(141),
            "nereis {args:?} | (closed): {e}"
        );
        assert!(e.is_empty(), "nereis {args:?} | (closed): {e}");

        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let child = Command::new(BIN)
            .args(&args)
            .stdout(full)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let o = finish(child, &format!("nereis {args:?}"), Duration::from_secs(30));
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "nereis {args:?} > /dev/full: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(e.contains("cannot write to standard output"), "{e}");
        assert!(!e.contains("panicked"), "{e}");
    }
}
