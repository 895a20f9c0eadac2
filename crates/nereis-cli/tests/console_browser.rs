//! End-to-end test of `nereis console` in a real headless browser: Debian's chromium driven by
//! chromedriver through the WebDriver client `fantoccini`. Opens the page, moves the amplitude
//! slider, sees the stride read-out change, streams to a capture file, stops, checks that the
//! capture decodes to the gait, and leaves a screenshot in `out/console-e2e.png`; then turns
//! the waypoint follower on, clicks the plot, sees the waypoint added and the closed loop's path
//! drawn (`out/console-loop-e2e.png`).
//!
//! Without chromium and chromedriver the test fails under CI (`CI` set) and is skipped with a
//! notice elsewhere.

use std::io::{BufRead, BufReader};
use std::net::{TcpListener, TcpStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{ClientBuilder, Locator};
use nereis::gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use nereis::pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::maestro::Framing;

const BIN: &str = env!("CARGO_BIN_EXE_nereis");

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// chromedriver in a process group of its own, with the browsers it starts: the whole group
/// is ended when dropped, so a failed test leaves no browser behind.
struct Group(Child);

impl Drop for Group {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", "--", &format!("-{}", self.0.id())])
            .status();
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn find(names: &[&str]) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path).chain([PathBuf::from("/usr/lib/chromium")]) {
        for n in names {
            let p = dir.join(n);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

fn start_console(capture_dir: &Path) -> (Killed, String) {
    let mut child = Command::new(BIN)
        .args(["console", "--listen", "127.0.0.1:0", "--capture-dir"])
        .arg(capture_dir)
        .stdout(Stdio::piped())
        .spawn()
        .expect("run nereis console");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .trim()
        .strip_prefix("nereis console: ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_owned();
    (Killed(child), url)
}

fn start_chromedriver(driver: &Path) -> (Group, u16) {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = Command::new(driver)
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .expect("run chromedriver");
    let child = Group(child);
    let until = Instant::now() + Duration::from_secs(20);
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < until,
            "chromedriver did not listen on {port}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    (child, port)
}

/// Waits for `f`; on time-out saves `out/console-e2e-failure.png` and fails with the page's
/// error boxes.
async fn wait_until<F, Fut>(c: &fantoccini::Client, what: &str, seconds: u64, mut f: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let until = Instant::now() + Duration::from_secs(seconds);
    while !f().await {
        if Instant::now() > until {
            let out =
                Path::new(env!("CARGO_MANIFEST_DIR")).join("../../out/console-e2e-failure.png");
            if let Ok(png) = c.screenshot().await {
                let _ = std::fs::write(&out, png);
            }
            let errors = c
                .execute(
                    "return [document.getElementById('error').textContent, \
                     document.getElementById('stream-errors').textContent, \
                     document.getElementById('stream-message').textContent, \
                     document.getElementById('stream-state').textContent]",
                    vec![],
                )
                .await;
            panic!(
                "timed out waiting for {what}; page errors and stream state: {errors:?}; \
                 screenshot {}",
                out.display()
            );
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn text(c: &fantoccini::Client, id: &str) -> String {
    c.find(Locator::Id(id)).await.unwrap().text().await.unwrap()
}

async fn data(c: &fantoccini::Client, key: &str) -> String {
    c.execute(&format!("return document.body.dataset.{key} || ''"), vec![])
        .await
        .unwrap()
        .as_str()
        .unwrap_or_default()
        .to_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn console_in_a_headless_browser() {
    let (Some(chromium), Some(driver)) = (
        find(&["chromium", "chromium-browser"]),
        find(&["chromedriver"]),
    ) else {
        let message = "chromium and chromedriver are not installed (Debian: apt-get install \
                       chromium chromium-driver; .ci/run installs them)";
        if std::env::var_os("CI").is_some() {
            panic!("{message}");
        }
        eprintln!("console_browser: SKIPPED: {message}");
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = root.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR")).join("console-browser");
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap();
    let capture = scratch.join("capture.bin");

    let (_console, url) = start_console(&scratch);
    let (_driver, port) = start_chromedriver(&driver);
    let profile = scratch.join("profile");
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        serde_json::json!({
            "binary": chromium,
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--disable-dev-shm-usage", "--window-size=1440,1000", "--hide-scrollbars",
                format!("--user-data-dir={}", profile.display()),
            ],
        }),
    );
    let connector = hyper_util::client::legacy::connect::HttpConnector::new();
    let c = ClientBuilder::new(connector)
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{port}"))
        .await
        .expect("a WebDriver session");

    c.goto(&url).await.unwrap();
    wait_until(&c, "the first simulation", 60, || async {
        data(&c, "simSeq").await == "1"
    })
    .await;
    let stride_before = text(&c, "stride").await;
    assert!(stride_before.ends_with("mm"), "{stride_before}");
    assert!(text(&c, "speed").await.ends_with("m/h"));

    // Move the amplitude slider with the keyboard: 20 steps of 0.5 deg, 30 -> 40 deg.
    let slider = c.find(Locator::Id("amplitude")).await.unwrap();
    c.execute("document.getElementById('amplitude').focus()", vec![])
        .await
        .unwrap();
    let before: f64 = slider
        .prop("value")
        .await
        .unwrap()
        .unwrap()
        .parse()
        .unwrap();
    for _ in 0..20 {
        slider.send_keys("\u{E014}").await.unwrap(); // ArrowRight
    }
    let amplitude: f64 = c
        .find(Locator::Id("amplitude-num"))
        .await
        .unwrap()
        .prop("value")
        .await
        .unwrap()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(
        amplitude,
        before + 10.0,
        "the slider did not move by 20 steps"
    );
    wait_until(&c, "the stride read-out to change", 60, || async {
        text(&c, "stride").await != stride_before
    })
    .await;
    // Only the last value is simulated (debounced); wait until no request is pending (the
    // page's own flag: a fixed wait of 400 ms was too short on a loaded machine, where a
    // debounced request then answered after the wait).
    wait_until(&c, "the page to be idle", 60, || async {
        data(&c, "simPending").await == "0"
    })
    .await;
    let seq = data(&c, "simSeq").await;
    let stride_after = text(&c, "stride").await;
    assert_ne!(stride_after, stride_before);

    // Stream the current gait to a capture file (a name in the capture directory), then stop.
    let note = text(&c, "port-note").await;
    assert!(note.contains(scratch.to_str().unwrap()), "{note}");
    let path = c.find(Locator::Id("target-path")).await.unwrap();
    path.clear().await.unwrap();
    path.send_keys("capture.bin").await.unwrap();
    c.find(Locator::Id("stream-start"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_until(&c, "the stream to run", 20, || async {
        data(&c, "streamState").await == "streaming"
            && text(&c, "stream-frames").await.parse::<u64>().unwrap_or(0) >= 20
    })
    .await;
    c.find(Locator::Id("stream-stop"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_until(&c, "the stream to stop", 20, || async {
        data(&c, "streamState").await == "stopped"
    })
    .await;
    assert!(text(&c, "stream-state").await.contains("safe pose sent"));
    let rate = text(&c, "stream-rate").await;
    assert!(rate.contains("Hz of 50 Hz"), "{rate}");
    // Let the animation run a little, then keep a picture for people.
    tokio::time::sleep(Duration::from_millis(700)).await;
    let png = c.screenshot().await.unwrap();
    std::fs::write(out.join("console-e2e.png"), &png).unwrap();
    assert_eq!(
        data(&c, "simSeq").await,
        seq,
        "no simulation after the last change"
    );

    // Steering: a cheap model for debug builds (viscous c_T = 4 c_N, quasi-static, where +psi
    // turns counter-clockwise), the waypoint follower on, then a click on the plot
    // adds a waypoint and the page draws the closed loop's path to it.
    c.execute(
        "const set = (id, v) => { const e = document.getElementById(id); e.value = v; \
         e.dispatchEvent(new Event('input')); e.dispatchEvent(new Event('change')); }; \
         set('model', 'quasi-static'); set('substrate-mode', 'laws'); \
         set('t-c', 0.88); set('n-c', 0.22); set('turn-sense', 'counter-clockwise'); \
         set('max-time', 20); set('arrival-radius', 0.02); set('control-kind', 'waypoints');",
        vec![],
    )
    .await
    .unwrap();
    assert_eq!(data(&c, "waypoints").await, "0");
    let seq: u64 = data(&c, "simSeq").await.parse().unwrap();
    // The element's centre: (0.2, 0) m in the frame drawn before any closed-loop run.
    c.find(Locator::Id("body"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_until(&c, "a waypoint from the click", 10, || async {
        data(&c, "waypoints").await == "1"
    })
    .await;
    let typed = c
        .find(Locator::Id("waypoints"))
        .await
        .unwrap()
        .prop("value")
        .await
        .unwrap()
        .unwrap();
    let xy: Vec<f64> = typed
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    assert!(
        (xy[0] - 0.2).abs() < 0.02 && xy[1].abs() < 0.02,
        "the click at the plot's centre gave {typed:?}"
    );
    wait_until(&c, "the closed loop's path", 60, || async {
        data(&c, "simSeq").await.parse::<u64>().unwrap_or(0) > seq
            && data(&c, "pathPoints").await.parse::<u64>().unwrap_or(0) > 1
    })
    .await;
    let length = text(&c, "path-length").await;
    assert!(length.ends_with(" m") && length != "0.000 m", "{length}");
    assert!(text(&c, "final-position").await.starts_with('('));
    assert_ne!(text(&c, "reached").await, "–");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let png = c.screenshot().await.unwrap();
    std::fs::write(out.join("console-loop-e2e.png"), &png).unwrap();
    c.close().await.unwrap();

    // The capture holds the gait at the slider's amplitude (default 50 Hz, maestro-compact,
    // hobby servos), then the neutral pose.
    let cal = Calibration::uniform(10, 0, ChannelCalibration::hobby_servo()).unwrap();
    let enc = FrameEncoder::new(
        cal,
        FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
        LimitPolicy::Reject,
    )
    .unwrap();
    let frames = nereis::pololu::stream::read_capture(&capture, &enc).unwrap();
    assert!(frames.len() >= 21, "{} frames", frames.len());
    let phase: f64 = one_wavelength_phase_lag(11);
    let gait = PaperGait::forward_deg(11, amplitude, 1.0, phase).unwrap();
    let (neutral, gait_frames) = frames.split_last().unwrap();
    let mut expect = vec![0.0; 10];
    for (k, f) in gait_frames.iter().enumerate() {
        gait.angles(k as f64 / 50.0, &mut expect).unwrap();
        for (j, (a, e)) in f.iter().zip(&expect).enumerate() {
            // The page sends phi_lag rounded to 4 decimals; the servo units are 1/4 us.
            assert!((a - e).abs() < 3e-3, "frame {k} joint {j}: {a} vs {e}");
        }
    }
    assert!(neutral.iter().all(|a| a.abs() < 2e-3), "{neutral:?}");
}
