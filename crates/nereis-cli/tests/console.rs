//! Endpoint tests of `nereis console`: the built binary serves on 127.0.0.1:0 and a tiny
//! HTTP/1.1 client over `std::net` talks to it, with good and bad input for every endpoint.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nereis::gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use nereis::pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::maestro::Framing;
use serde_json::{Value, json};

const BIN: &str = env!("CARGO_BIN_EXE_nereis");

/// A console server, killed when dropped.
struct Server {
    child: Child,
    addr: String,
    /// The access token it printed (with --allow-remote).
    token: Option<String>,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A console on a free loopback port; capture files go to a scratch directory unless
/// `args` names one.
fn start(args: &[&str]) -> Server {
    let default_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("console/default-captures");
    let mut command = Command::new(BIN);
    command.arg("console").args(["--listen", "127.0.0.1:0"]);
    if !args.contains(&"--capture-dir") {
        command.arg("--capture-dir").arg(&default_dir);
    }
    let mut child = command
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("run nereis console");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .trim()
        .strip_prefix("nereis console: http://")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"));
    let (addr, token) = match url.split_once("/?token=") {
        Some((a, t)) => (a.to_owned(), Some(t.to_owned())),
        None => (
            url.strip_suffix('/')
                .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
                .to_owned(),
            None,
        ),
    };
    Server { child, addr, token }
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("console")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct Reply {
    status: u16,
    headers: String,
    body: String,
}

impl Reply {
    fn json(&self) -> Value {
        serde_json::from_str(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {:?}", self.body))
    }
    fn error(&self) -> String {
        self.json()["error"].as_str().unwrap_or_default().to_owned()
    }
}

/// One request on a fresh connection (`Connection: close`).
fn request(s: &Server, method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]) -> Reply {
    let mut tcp = TcpStream::connect(&s.addr).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
        head.push_str(&format!("Host: {}\r\n", s.addr));
    }
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    tcp.write_all(head.as_bytes()).unwrap();
    tcp.write_all(body).unwrap();
    let mut raw = Vec::new();
    tcp.read_to_end(&mut raw).unwrap();
    let text = String::from_utf8(raw).unwrap();
    let (headers, body) = text.split_once("\r\n\r\n").expect("a head and a body");
    assert!(
        !headers
            .to_ascii_lowercase()
            .contains("transfer-encoding: chunked"),
        "chunked answers are not expected: {headers}"
    );
    let status = headers
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("a status");
    Reply {
        status,
        headers: headers.to_owned(),
        body: body.to_owned(),
    }
}

fn get(s: &Server, path: &str) -> Reply {
    request(s, "GET", path, &[], b"")
}

fn post(s: &Server, path: &str, body: &Value) -> Reply {
    request(
        s,
        "POST",
        path,
        &[("Content-Type", "application/json")],
        body.to_string().as_bytes(),
    )
}

/// A fast scenario: viscous, quasi-static, forward gait.
fn viscous(amplitude_deg: f64) -> Value {
    json!({
        "robot": { "links": 11 },
        "substrate": {
            "tangential": { "law": "viscous", "c": 0.44 },
            "normal": { "law": "viscous", "c": 0.22 }
        },
        "gait": { "kind": "forward", "amplitude_deg": amplitude_deg, "frequency_hz": 1.0 },
        "simulation": { "model": "quasi-static" }
    })
}

fn simulate(s: &Server, scenario: Value) -> Reply {
    post(s, "/api/simulate", &json!({ "scenario": scenario }))
}

#[test]
fn serves_the_embedded_page_without_network_references() {
    let s = start(&[]);
    let page = get(&s, "/");
    assert_eq!(page.status, 200);
    assert!(page.headers.contains("text/html"));
    for id in [
        "amplitude",
        "stride",
        "speed",
        "power",
        "heading",
        "stream-start",
        "stream-stop",
    ] {
        assert!(page.body.contains(&format!("id=\"{id}\"")), "no #{id}");
    }
    assert!(
        page.body
            .contains(r#"<script type="module" src="/app.js">"#)
    );
    let js = get(&s, "/app.js");
    assert_eq!(js.status, 200);
    assert!(js.headers.contains("text/javascript"));
    assert!(js.body.contains("/api/simulate"));
    let css = get(&s, "/style.css");
    assert_eq!(css.status, 200);
    assert!(css.headers.contains("text/css"));
    for asset in [&page.body, &js.body, &css.body] {
        assert!(
            !asset.contains("http://") && !asset.contains("https://") && !asset.contains("//cdn"),
            "an asset refers to the network"
        );
    }
    let missing = get(&s, "/nope");
    assert_eq!(missing.status, 404);
    assert!(missing.error().contains("no such"));
}

#[test]
fn info_lists_presets_protocols_and_the_initial_scenario() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/forward-fine-sand.toml");
    let s = start(&[file.to_str().unwrap(), "--port", "/dev/ttyTEST"]);
    let r = get(&s, "/api/info");
    assert_eq!(r.status, 200);
    let v = r.json();
    let presets: Vec<&str> = v["presets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap())
        .collect();
    assert!(presets.contains(&"fine-sand-single-blade-transverse"));
    assert_eq!(v["protocols"][0], "maestro-compact");
    assert_eq!(v["port"], "/dev/ttyTEST");
    assert!(v["scenario"]["gait"]["amplitude_deg"].is_number());
    // The phase lag is resolved to radians for the page ("2pi/N" or the default).
    let lag = v["scenario"]["gait"]["phase_lag_rad"].as_f64().unwrap();
    assert!((lag - one_wavelength_phase_lag(11)).abs() < 1e-12, "{lag}");
    assert!(v["scenario"]["gait"].get("phase_lag").is_none());
    assert_eq!(v["serialport"], cfg!(feature = "serialport"));
}

#[test]
fn bad_scenario_file_and_non_loopback_listen_are_refused() {
    let out = Command::new(BIN)
        .args(["console", "--listen", "0.0.0.0:0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--allow-remote"));
    let dir = scratch("bad-file");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[gait]\namplitude_deg = 30\n").unwrap();
    let out = Command::new(BIN)
        .args(["console", bad.to_str().unwrap(), "--listen", "127.0.0.1:0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("substrate"));
}

#[test]
fn allow_remote_listens_with_a_warning() {
    let mut child = Command::new(BIN)
        .args(["console", "--listen", "0.0.0.0:0", "--allow-remote"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stderr.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        line.contains("warning") && line.contains("not on loopback"),
        "{line}"
    );
}

#[test]
fn foreign_host_headers_are_refused() {
    let s = start(&[]);
    let r = request(&s, "GET", "/api/info", &[("Host", "evil.example:80")], b"");
    assert_eq!(r.status, 403);
    assert!(
        r.error().contains("allowed: 127.0.0.1, localhost, [::1]"),
        "{}",
        r.error()
    );
    let r = request(&s, "GET", "/api/info", &[("Host", "localhost:1234")], b"");
    assert_eq!(r.status, 200);
}

#[test]
fn simulate_returns_metrics_animation_frames_and_joint_angles() {
    let s = start(&[]);
    let r = post(
        &s,
        "/api/simulate",
        &json!({ "scenario": viscous(30.0), "view": { "cycles": 2, "frames_per_cycle": 10, "joint_samples": 16 } }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let v = r.json();
    // Viscous, c_T > c_N: the body moves along the wave (model page §6), stride > 0.
    let stride = v["metrics"]["stride_m"].as_f64().unwrap();
    assert!(stride > 0.0, "{stride}");
    assert!(v["steady"].as_bool().unwrap());
    assert_eq!(v["links"], 11);
    let poses = v["frames"]["poses"].as_array().unwrap();
    assert_eq!(poses.len(), 2 * 10 + 1);
    assert_eq!(poses[0].as_array().unwrap().len(), 3 * 11);
    let t = v["frames"]["times_s"].as_array().unwrap();
    assert!((t.last().unwrap().as_f64().unwrap() - 2.0).abs() < 1e-9);
    let angles = v["joints"]["angles_deg"].as_array().unwrap();
    assert_eq!(angles.len(), 17);
    // The joint angles are the gait's: joint 1 at t = 0 is A sin(0) = 0 for the forward gait.
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut expect = vec![0.0; 10];
    let t3 = v["joints"]["times_s"][3].as_f64().unwrap();
    gait.angles(t3, &mut expect).unwrap();
    for (j, e) in expect.iter().enumerate() {
        let got = angles[3][j].as_f64().unwrap();
        assert!(
            (got - e.to_degrees()).abs() < 1e-9,
            "joint {j}: {got} vs {e}"
        );
    }
    // A larger amplitude changes the stride.
    let r2 = simulate(&s, viscous(45.0));
    assert_eq!(r2.status, 200, "{}", r2.body);
    let stride2 = r2.json()["metrics"]["stride_m"].as_f64().unwrap();
    assert!(
        (stride2 - stride).abs() > 1e-4 * stride.abs(),
        "{stride} {stride2}"
    );
}

#[test]
fn simulate_the_paper_preset_with_the_dynamic_model() {
    let s = start(&[]);
    let r = simulate(
        &s,
        json!({
            "substrate": { "preset": "fine-sand-single-blade-transverse" },
            "gait": { "kind": "forward", "amplitude_deg": 30.0 },
        }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let v = r.json();
    assert_eq!(v["model"], "dynamic");
    assert!(
        v["metrics"]["velocity_m_per_h"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
}

#[test]
fn simulate_rejects_bad_input_with_a_message() {
    let s = start(&[]);
    let cases: Vec<(Value, &str)> = vec![
        (json!({ "scenario": viscous(500.0) }), "gait.amplitude_deg"),
        (
            json!({ "scenario": { "gait": { "amplitude_deg": 30.0 } } }),
            "substrate",
        ),
        (
            json!({ "scenario": viscous(30.0), "view": { "cycles": 0 } }),
            "view.cycles",
        ),
        (
            json!({ "scenario": viscous(30.0), "view": { "frames_per_cycle": 100000 } }),
            "view.frames_per_cycle",
        ),
        (json!({ "scenario": viscous(30.0), "extra": 1 }), "extra"),
    ];
    for (body, key) in cases {
        let r = post(&s, "/api/simulate", &body);
        assert_eq!(r.status, 400, "{body}: {}", r.body);
        assert!(r.error().contains(key), "{key}: {}", r.error());
    }
    let mut v = viscous(30.0);
    v["robot"]["lenght_m"] = json!(0.03);
    let r = simulate(&s, v);
    assert_eq!(r.status, 400);
    assert!(r.error().contains("lenght_m"), "{}", r.error());
    let mut v = viscous(30.0);
    v["robot"]["links"] = json!(500);
    let r = simulate(&s, v);
    assert_eq!(r.status, 400);
    assert!(r.error().contains("robot.links"), "{}", r.error());
    let mut v = viscous(30.0);
    v["substrate"]["normal"] = json!({ "law": "viscous", "c": -1.0 });
    let r = simulate(&s, v);
    assert_eq!(r.status, 400);
    assert!(r.error().contains("substrate.normal.c"), "{}", r.error());
    let mut v = viscous(30.0);
    v["gait"]["kind"] = json!("rotation");
    v["robot"]["links"] = json!(10);
    let r = simulate(&s, v);
    assert_eq!(r.status, 400);
    assert!(r.error().contains("odd"), "{}", r.error());
    let mut v = viscous(30.0);
    v["gait"]["frequency_hz"] = json!("fast");
    assert_eq!(simulate(&s, v).status, 400);
    // Not JSON, the wrong type, too large.
    let r = request(
        &s,
        "POST",
        "/api/simulate",
        &[("Content-Type", "application/json")],
        b"{not json",
    );
    assert_eq!(r.status, 400);
    assert!(r.error().contains("invalid request"));
    let r = request(
        &s,
        "POST",
        "/api/simulate",
        &[("Content-Type", "text/plain")],
        br#"{"scenario": {}}"#,
    );
    assert_eq!(r.status, 415);
    let big = format!(r#"{{"scenario": {{}}, "pad": "{}"}}"#, "x".repeat(200_000));
    let r = request(
        &s,
        "POST",
        "/api/simulate",
        &[("Content-Type", "application/json")],
        big.as_bytes(),
    );
    assert_eq!(r.status, 413);
    let r = get(&s, "/api/simulate");
    assert_eq!(r.status, 405);
    // And the server still works.
    assert_eq!(simulate(&s, viscous(30.0)).status, 200);
}

#[test]
fn simulate_has_a_time_cap_and_the_server_stays_responsive() {
    let s = start(&["--sim-timeout", "0.2"]);
    let mut v = json!({
        "robot": { "links": 65 },
        "substrate": { "preset": "fine-sand-single-blade-transverse" },
        "gait": { "amplitude_deg": 30.0 },
        "simulation": { "max_cycles": 200, "min_cycles": 200, "steps_per_cycle": 20000 },
    });
    let started = Instant::now();
    let r = simulate(&s, v.clone());
    let waited = started.elapsed();
    assert_eq!(r.status, 422, "{}", r.body);
    assert!(r.error().contains("longer than"), "{}", r.error());
    // Measured by the client too (not only the server's own figure below): the cap plus
    // 10 %, plus 0.3 s for the request itself. On main the cap was checked between cycles
    // and one cycle of this robot takes seconds.
    assert!(
        waited < Duration::from_secs_f64(0.2 * 1.1 + 0.3),
        "answered after {waited:?}"
    );
    // Issue 15: the cap is checked inside cycles, so it is overrun by at most 10 %.
    let stopped: f64 = r
        .error()
        .split("stopped after ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no time in {}", r.error()));
    assert!(stopped <= 0.2 * 1.1, "stopped after {stopped} s");
    v["robot"]["links"] = json!(11);
    assert_eq!(get(&s, "/api/info").status, 200);
    assert_eq!(simulate(&s, viscous(20.0)).status, 200);
}

#[test]
fn a_light_simulation_is_not_queued_behind_two_heavy_ones() {
    let s = start(&["--sim-timeout", "3"]);
    let heavy = json!({
        "robot": { "links": 65 },
        "substrate": { "preset": "fine-sand-single-blade-transverse" },
        "gait": { "amplitude_deg": 30.0 },
        "simulation": { "max_cycles": 200, "min_cycles": 200, "steps_per_cycle": 20000 },
    });
    let order = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for name in ["heavy 1", "heavy 2"] {
            let (s, heavy, order) = (&s, heavy.clone(), &order);
            scope.spawn(move || {
                assert_eq!(simulate(s, heavy).status, 422);
                order.lock().unwrap().push(name);
            });
        }
        std::thread::sleep(Duration::from_millis(300));
        assert_eq!(simulate(&s, viscous(20.0)).status, 200);
        order.lock().unwrap().push("light");
    });
    // On main the light request waited for a heavy one's slot (the whole cap).
    assert_eq!(order.into_inner().unwrap()[0], "light");
}

/// Issue 15: a dropped request kept computing for about 7 s. With one simulation slot, a heavy
/// request (under a 10 s cap) whose connection is closed after 0.5 s must stop within one step
/// and free the slot: a light request sent next answers within 3 s of its own time alone,
/// not after the heavy one's cap (about 9.5 s more).
#[test]
fn a_dropped_simulation_stops_and_frees_its_slot() {
    let s = start(&["--sim-slots", "1", "--sim-timeout", "10"]);
    let began = Instant::now();
    assert_eq!(simulate(&s, viscous(20.0)).status, 200);
    let alone = began.elapsed();
    let heavy = json!({ "scenario": {
        "robot": { "links": 65 },
        "substrate": { "preset": "fine-sand-single-blade-transverse" },
        "gait": { "amplitude_deg": 30.0 },
        "simulation": { "max_cycles": 200, "min_cycles": 200, "steps_per_cycle": 20000 },
    }})
    .to_string();
    let mut tcp = TcpStream::connect(&s.addr).unwrap();
    write!(
        tcp,
        "POST /api/simulate HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\n\r\n{heavy}",
        s.addr,
        heavy.len()
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    drop(tcp);
    let began = Instant::now();
    let r = simulate(&s, viscous(20.0));
    let waited = began.elapsed();
    assert_eq!(r.status, 200, "{}", r.body);
    assert!(
        waited < alone + Duration::from_secs(3),
        "the light request took {waited:?} (alone {alone:?}): the dropped one kept its slot"
    );
}

/// `--sim-slots` is checked.
#[test]
fn sim_slots_out_of_range_is_refused() {
    let o = Command::new(BIN)
        .args(["console", "--listen", "127.0.0.1:0", "--sim-slots", "0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--sim-slots 0: expected"));
}

#[test]
fn parallel_simulations_all_answer() {
    let s = start(&[]);
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..6)
            .map(|k| {
                let s = &s;
                scope.spawn(move || simulate(s, viscous(10.0 + 5.0 * k as f64)).status)
            })
            .collect();
        for h in handles {
            assert_eq!(h.join().unwrap(), 200);
        }
    });
}

fn encoder() -> FrameEncoder {
    let cal = Calibration::uniform(10, 0, ChannelCalibration::hobby_servo()).unwrap();
    FrameEncoder::new(
        cal,
        FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
        LimitPolicy::Reject,
    )
    .unwrap()
}

fn wait_for_state(s: &Server, want: &str) -> Value {
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let v = get(s, "/api/stream").json();
        if v["state"] == want {
            return v;
        }
        assert!(
            Instant::now() < until,
            "state {} never became {want}",
            v["state"]
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Checks that a capture holds the gait's frames at `rate` Hz from t = 0, then `safe`.
fn check_capture(path: &Path, amplitude_deg: f64, rate: f64, safe: &[f64]) -> usize {
    let frames = nereis::pololu::stream::read_capture(path, &encoder()).unwrap();
    assert!(frames.len() >= 2, "{} frames", frames.len());
    let gait =
        PaperGait::forward_deg(11, amplitude_deg, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let mut expect = vec![0.0; 10];
    let (last, gait_frames) = frames.split_last().unwrap();
    for (k, f) in gait_frames.iter().enumerate() {
        gait.angles(k as f64 / rate, &mut expect).unwrap();
        for (j, (a, e)) in f.iter().zip(&expect).enumerate() {
            assert!((a - e).abs() < 2e-3, "frame {k} joint {j}: {a} vs {e}");
        }
    }
    for (a, e) in last.iter().zip(safe) {
        assert!((a - e).abs() < 2e-3, "safe pose: {a} vs {e}");
    }
    gait_frames.len()
}

#[test]
fn stream_to_a_capture_file_start_conflict_stop_and_decode() {
    let dir = scratch("stream");
    let s = start(&["--capture-dir", dir.join("sub").to_str().unwrap()]);
    let capture = dir.join("sub/gait.bin");
    assert_eq!(get(&s, "/api/stream").json()["state"], "idle");
    let mut scenario = viscous(25.0);
    scenario["gait"]["phase_lag"] = json!("2pi/N");
    let body = json!({
        "scenario": scenario,
        "target": { "capture": "gait.bin" },
        "rate_hz": 50.0,
    });
    let r = post(&s, "/api/stream/start", &body);
    assert_eq!(r.status, 200, "{}", r.body);
    assert_eq!(r.json()["state"], "streaming");
    // A second writer (another tab) is refused while the first runs.
    let other = dir.join("sub/other.bin");
    let mut second = body.clone();
    second["target"] = json!({ "capture": "other.bin" });
    let r = post(&s, "/api/stream/start", &second);
    assert_eq!(r.status, 409, "{}", r.body);
    assert!(r.error().contains("already running"));
    assert!(!other.exists());
    std::thread::sleep(Duration::from_millis(300));
    let v = get(&s, "/api/stream").json();
    assert_eq!(v["state"], "streaming");
    assert!(v["frames"].as_u64().unwrap() >= 5, "{v}");
    let r = post(&s, "/api/stream/stop", &json!({}));
    assert_eq!(r.status, 200);
    let v = r.json();
    assert_eq!(v["state"], "stopped", "{v}");
    assert_eq!(v["safe_pose_sent"], true);
    let rate = v["achieved_hz"].as_f64().unwrap();
    assert!((25.0..=75.0).contains(&rate), "achieved {rate} Hz");
    let n = check_capture(&capture, 25.0, 50.0, &[0.0; 10]);
    assert_eq!(n as u64, v["frames"].as_u64().unwrap());
    // Stop again: harmless, the same final state.
    assert_eq!(
        post(&s, "/api/stream/stop", &json!({})).json()["state"],
        "stopped"
    );
}

#[test]
fn stream_with_a_duration_finishes_at_a_chosen_safe_pose() {
    let dir = scratch("duration");
    let s = start(&["--capture-dir", dir.to_str().unwrap()]);
    let capture = dir.join("gait.bin");
    let safe: Vec<f64> = (0..10).map(|j| f64::from(j) - 4.5).collect();
    let r = post(
        &s,
        "/api/stream/start",
        &json!({
            "scenario": viscous(20.0),
            "target": { "capture": "gait.bin" },
            "rate_hz": 100.0,
            "seconds": 0.2,
            "safe_pose_deg": safe,
            "calibration": { "first_channel": 0, "limit": "reject", "default": { "neutral_us": 1500.0 } },
        }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let v = wait_for_state(&s, "finished");
    assert_eq!(v["frames"], 20);
    assert_eq!(v["safe_pose_sent"], true);
    let safe_rad: Vec<f64> = safe.iter().map(|d| d.to_radians()).collect();
    assert_eq!(check_capture(&capture, 20.0, 100.0, &safe_rad), 20);
    // A new stream may start once the last one finished (replacing the file on request).
    let r = post(
        &s,
        "/api/stream/start",
        &json!({ "scenario": viscous(20.0), "target": { "capture": "gait.bin" }, "seconds": 0.05, "overwrite": true }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    wait_for_state(&s, "finished");
}

#[test]
fn stream_start_rejects_bad_input() {
    let dir = scratch("stream-bad");
    let s = start(&["--capture-dir", dir.to_str().unwrap()]);
    let capture = dir.join("x.bin");
    let base = json!({ "scenario": viscous(20.0), "target": { "capture": "x.bin" } });
    let with = |key: &str, value: Value| {
        let mut b = base.clone();
        b[key] = value;
        b
    };
    let cases: Vec<(Value, &str)> = vec![
        (with("protocol", json!("modbus")), "protocol"),
        (with("rate_hz", json!(0.0)), "rate_hz"),
        // Issue 15: a rate of 1e-300 Hz was accepted and panicked the stream thread.
        (with("rate_hz", json!(1e-300)), "rate_hz"),
        (with("rate_hz", json!(5000.0)), "rate_hz"),
        (with("seconds", json!(-1.0)), "seconds"),
        (with("seconds", json!(1e7)), "seconds"),
        (with("baud", json!(5)), "baud"),
        (with("safe_pose_deg", json!([0.0, 1.0])), "safe_pose_deg"),
        (
            with("safe_pose_deg", json!(vec![500.0; 10])),
            "safe_pose_deg",
        ),
        (with("target", json!({ "capture": "" })), "target.capture"),
        (with("target", json!({ "pipe": "x" })), "pipe"),
        (with("calibration", json!({ "nuetral": 1 })), "nuetral"),
        (
            with("calibration", json!({ "joint": [{ "joint": 11 }] })),
            "calibration.joint",
        ),
        (
            with(
                "calibration",
                json!({ "default": { "min_us": 1400.0, "max_us": 1600.0 } }),
            ),
            "does not fit the calibration",
        ),
        (with("scenario", viscous(400.0)), "gait.amplitude_deg"),
        (with("extra", json!(true)), "extra"),
    ];
    for (body, key) in cases {
        let r = post(&s, "/api/stream/start", &body);
        assert_eq!(r.status, 400, "{body}: {}", r.body);
        assert!(r.error().contains(key), "{key}: {}", r.error());
    }
    assert!(
        !capture.exists(),
        "a refused start must not create the capture"
    );
    if !cfg!(feature = "serialport") {
        let r = post(
            &s,
            "/api/stream/start",
            &with("target", json!({ "port": "/dev/ttyNONE" })),
        );
        assert_eq!(r.status, 400);
        assert!(r.error().contains("--features serialport"), "{}", r.error());
    }
    let r = request(
        &s,
        "POST",
        "/api/stream/stop",
        &[("Content-Type", "text/plain")],
        b"",
    );
    assert_eq!(r.status, 415);
    let r = request(
        &s,
        "POST",
        "/api/stream/stop",
        &[("Content-Type", "application/json")],
        b"[1]",
    );
    assert_eq!(r.status, 400);
    assert_eq!(get(&s, "/api/stream").json()["state"], "idle");
}

// ---- Issue 15: hardening -----------------------------------------------------------------

fn start_body(name: &str) -> Value {
    json!({ "scenario": viscous(20.0), "target": { "capture": name }, "rate_hz": 50.0 })
}

#[test]
fn captures_stay_inside_the_capture_directory_and_never_replace_files_unasked() {
    let dir = scratch("capture-dir");
    let captures = dir.join("captures");
    let s = start(&["--capture-dir", captures.to_str().unwrap()]);
    let outside = dir.join("escape.bin");
    for name in [
        "../escape.bin",
        outside.to_str().unwrap(),
        "sub/x.bin",
        "..",
        ".hidden",
    ] {
        let r = post(&s, "/api/stream/start", &start_body(name));
        assert_eq!(r.status, 400, "{name}: {}", r.body);
        assert!(r.error().contains("target.capture"), "{}", r.error());
        assert!(r.error().contains("capture directory"), "{}", r.error());
    }
    assert!(
        !outside.exists(),
        "a path outside the capture directory was written"
    );
    assert!(!captures.join("sub").exists());
    // An existing file is kept unless the request says to replace it.
    std::fs::create_dir_all(&captures).unwrap();
    std::fs::write(captures.join("keep.bin"), b"precious").unwrap();
    let r = post(&s, "/api/stream/start", &start_body("keep.bin"));
    assert_eq!(r.status, 409, "{}", r.body);
    assert!(r.error().contains("overwrite"), "{}", r.error());
    assert_eq!(
        std::fs::read(captures.join("keep.bin")).unwrap(),
        b"precious"
    );
    assert_eq!(get(&s, "/api/stream").json()["state"], "idle");
    let mut body = start_body("keep.bin");
    body["overwrite"] = json!(true);
    body["seconds"] = json!(0.1);
    let r = post(&s, "/api/stream/start", &body);
    assert_eq!(r.status, 200, "{}", r.body);
    let v = wait_for_state(&s, "finished");
    assert_eq!(v["frames"], 5);
    // 5 frames and the safe pose, 23 bytes each.
    assert_eq!(
        std::fs::metadata(captures.join("keep.bin")).unwrap().len(),
        6 * 23
    );
    let info = get(&s, "/api/info").json();
    assert_eq!(info["capture_dir"], captures.to_str().unwrap());
}

#[cfg(unix)]
#[test]
fn a_fifo_as_capture_target_does_not_hang_the_server() {
    let dir = scratch("fifo");
    let s = start(&["--capture-dir", dir.to_str().unwrap()]);
    let fifo = dir.join("fifo.bin");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let t0 = Instant::now();
    let mut body = start_body("fifo.bin");
    body["overwrite"] = json!(true);
    let r = post(&s, "/api/stream/start", &body);
    assert_eq!(r.status, 400, "{}", r.body);
    assert!(r.error().contains("not a regular file"), "{}", r.error());
    assert!(t0.elapsed() < Duration::from_secs(3), "{:?}", t0.elapsed());
    let r = post(&s, "/api/stream/start", &start_body("fifo.bin"));
    assert_eq!(r.status, 409, "{}", r.body);
    // The server still answers, and nothing is streaming.
    let v = get(&s, "/api/stream").json();
    assert_eq!(v["state"], "idle", "{v}");
}

#[cfg(unix)]
#[test]
fn sigterm_and_sigint_stop_the_stream_at_the_safe_pose() {
    for signal in ["-TERM", "-INT"] {
        let dir = scratch(&format!("signal{signal}"));
        let mut s = start(&["--capture-dir", dir.to_str().unwrap()]);
        let safe: Vec<f64> = (0..10).map(|j| 2.0 * f64::from(j) - 9.0).collect();
        let mut body = start_body("gait.bin");
        body["safe_pose_deg"] = json!(safe);
        let r = post(&s, "/api/stream/start", &body);
        assert_eq!(r.status, 200, "{}", r.body);
        let until = Instant::now() + Duration::from_secs(20);
        while get(&s, "/api/stream").json()["frames"]
            .as_u64()
            .unwrap_or(0)
            < 5
        {
            assert!(Instant::now() < until, "no frames");
            std::thread::sleep(Duration::from_millis(20));
        }
        let killed = Command::new("kill")
            .args([signal, &s.child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let until = Instant::now() + Duration::from_secs(10);
        let status = loop {
            if let Some(status) = s.child.try_wait().unwrap() {
                break status;
            }
            assert!(Instant::now() < until, "{signal}: the console did not exit");
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(status.success(), "{signal}: {status:?}");
        let safe_rad: Vec<f64> = safe.iter().map(|d| d.to_radians()).collect();
        let n = check_capture(&dir.join("gait.bin"), 20.0, 50.0, &safe_rad);
        assert!(n >= 5, "{signal}: {n} frames");
    }
}

#[test]
fn remote_use_needs_the_token_and_the_host_check_stays_on() {
    let token = "0123456789abcdef-token";
    let s = start(&[
        "--allow-remote",
        "--token",
        token,
        "--allow-host",
        "robot.local",
    ]);
    assert_eq!(
        s.token.as_deref(),
        Some(token),
        "the address carries the token"
    );
    let r = get(&s, "/api/info");
    assert_eq!(r.status, 401, "{}", r.body);
    assert!(r.error().contains("token"), "{}", r.error());
    let bearer = format!("Bearer {token}");
    let r = request(&s, "GET", "/api/info", &[("Authorization", &bearer)], b"");
    assert_eq!(r.status, 200, "{}", r.body);
    let wrong = format!("Bearer {token}x");
    let r = request(&s, "GET", "/api/info", &[("Authorization", &wrong)], b"");
    assert_eq!(r.status, 401);
    // The printed address sets a cookie, which the page's own requests then carry.
    let r = get(&s, &format!("/?token={token}"));
    assert_eq!(r.status, 200);
    let headers = r.headers.to_ascii_lowercase();
    assert!(
        headers.contains(&format!("set-cookie: nereis_token={token}")),
        "{headers}"
    );
    let cookie = format!("nereis_token={token}");
    let r = request(&s, "GET", "/api/stream", &[("Cookie", &cookie)], b"");
    assert_eq!(r.status, 200);
    // A start without the token is refused before anything is opened.
    let r = post(&s, "/api/stream/start", &start_body("x.bin"));
    assert_eq!(r.status, 401);
    // The Host check: listed names pass (with the token), others do not.
    let r = request(
        &s,
        "GET",
        "/api/info",
        &[("Host", "robot.local:8317"), ("Authorization", &bearer)],
        b"",
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let r = request(
        &s,
        "GET",
        "/api/info",
        &[("Host", "evil.example"), ("Authorization", &bearer)],
        b"",
    );
    assert_eq!(r.status, 403);
    assert!(r.error().contains("robot.local"), "{}", r.error());
    // Without --token a random one is made and printed.
    let s = start(&["--allow-remote"]);
    let t = s.token.clone().expect("a printed token");
    assert_eq!(t.len(), 32, "{t}");
    assert_eq!(get(&s, "/api/info").status, 401);
    let r = request(
        &s,
        "GET",
        "/api/info",
        &[("Authorization", &format!("Bearer {t}"))],
        b"",
    );
    assert_eq!(r.status, 200);
}

#[test]
fn idle_and_slow_connections_are_closed_after_the_read_timeout() {
    let s = start(&["--read-timeout", "1"]);
    let mut idle: Vec<TcpStream> = (0..200)
        .map(|_| TcpStream::connect(&s.addr).unwrap())
        .collect();
    // Some send half a request head, some a head and half a body.
    for (k, c) in idle.iter_mut().enumerate() {
        match k % 3 {
            1 => c
                .write_all(b"GET /api/info HTTP/1.1\r\nHost: 127.")
                .unwrap(),
            2 => c
                .write_all(
                    format!(
                        "POST /api/stream/stop HTTP/1.1\r\nHost: {}\r\nContent-Type: \
                         application/json\r\nContent-Length: 100\r\n\r\n{{",
                        s.addr
                    )
                    .as_bytes(),
                )
                .unwrap(),
            _ => {}
        }
    }
    std::thread::sleep(Duration::from_millis(2500));
    for (k, c) in idle.iter_mut().enumerate() {
        c.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
        let mut buf = Vec::new();
        // Closed by the server: EOF (possibly after a 408 answer) or a reset, never a
        // time-out here.
        let r = c.read_to_end(&mut buf);
        assert!(
            r.as_ref().map_or_else(
                |e| e.kind() == std::io::ErrorKind::ConnectionReset,
                |_| true
            ),
            "connection {k} still open: {r:?}"
        );
    }
    // The server still answers.
    assert_eq!(get(&s, "/api/info").status, 200);
    // A body that stops coming is answered 408 after the time-out.
    let mut c = TcpStream::connect(&s.addr).unwrap();
    c.write_all(
        format!(
            "POST /api/stream/stop HTTP/1.1\r\nHost: {}\r\nContent-Type: \
             application/json\r\nContent-Length: 100\r\n\r\n{{",
            s.addr
        )
        .as_bytes(),
    )
    .unwrap();
    c.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut head = [0u8; 12];
    c.read_exact(&mut head).unwrap();
    assert_eq!(&head, b"HTTP/1.1 408");
}

// ---- Issue 16: the closed loop -----------------------------------------------------------

/// A cheap closed loop for debug builds: the 11-link robot on viscous `c_T = 4 c_N`, quasi-static
/// (where +psi turns counter-clockwise), the forward gait steered to two waypoints (both reached,
/// at 1.5 and 5.52 s).
const LOOP_TOML: &str = r#"
[substrate]
tangential = { law = "viscous", c = 0.88 }
normal     = { law = "viscous", c = 0.22 }
[simulation]
model = "quasi-static"
[gait]
kind = "forward"
amplitude_deg = 30.0
phase_lag = "2pi/N"
[control]
kind = "waypoints"
waypoints = [[0.1, 0.0], [0.2, 0.1]]
arrival_radius_m = 0.02
turn_sense = "counter-clockwise"
max_time_s = 60.0
"#;

fn write_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn nereis_cli(args: &[&str]) -> std::process::Output {
    let out = Command::new(BIN).args(args).output().expect("run nereis");
    assert!(
        out.status.success(),
        "nereis {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The page's round trip: the start file's scenario as `/api/info` gives it, posted back.
fn info_scenario(s: &Server) -> Value {
    let r = get(s, "/api/info");
    assert_eq!(r.status, 200, "{}", r.body);
    r.json()["scenario"].clone()
}

/// The console runs the closed loop of a scenario with `control` as `nereis simulate` does: the
/// same `reached`, `time_s`, `path_length_m` and `final_position_m` as `simulate --json`, and a
/// path whose every point is the centre of mass `simulate --trajectory` records at that tick.
#[test]
fn a_waypoint_run_returns_the_path_that_nereis_simulate_reports() {
    let dir = scratch("loop-path");
    let file = write_file(&dir, "loop.toml", LOOP_TOML);
    let csv = dir.join("path.csv");
    let out = nereis_cli(&[
        "simulate",
        file.to_str().unwrap(),
        "--json",
        "--trajectory",
        csv.to_str().unwrap(),
    ]);
    let want: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(want["reached"], true, "{want}");
    let rows: Vec<Vec<f64>> = std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();

    let s = start(&[file.to_str().unwrap()]);
    let scenario = info_scenario(&s);
    assert_eq!(
        scenario["control"]["waypoints"],
        json!([[0.1, 0.0], [0.2, 0.1]])
    );
    let r = post(
        &s,
        "/api/simulate",
        &json!({ "scenario": scenario, "view": { "path_points": 20000 } }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let v = r.json();
    assert_eq!(v["closed_loop"], true);
    for key in [
        "reached",
        "time_s",
        "path_length_m",
        "final_position_m",
        "ticks",
    ] {
        assert_eq!(
            v[key], want[key],
            "{key}: console {} vs simulate {}",
            v[key], want[key]
        );
    }
    assert_eq!(v["waypoints"], json!([[0.1, 0.0], [0.2, 0.1]]));
    let times = v["path"]["times_s"].as_array().unwrap();
    let path = v["path"]["com_m"].as_array().unwrap();
    assert_eq!(v["path"]["every_ticks"], 1);
    assert_eq!(path.len(), rows.len(), "one point per control tick");
    for (k, (row, (t, p))) in rows.iter().zip(times.iter().zip(path)).enumerate() {
        assert_eq!(t.as_f64().unwrap(), row[0], "tick {k}");
        assert_eq!(p[0].as_f64().unwrap(), row[1], "tick {k} x");
        assert_eq!(p[1].as_f64().unwrap(), row[2], "tick {k} y");
    }
    // The last point is where the run ended; the body is sent for drawing.
    assert_eq!(path.last().unwrap(), &want["final_position_m"]);
    assert_eq!(v["body"].as_array().unwrap().len(), 3 * 11);

    // Fewer points: every k-th tick from the first, and the last one.
    let r = post(
        &s,
        "/api/simulate",
        &json!({ "scenario": scenario, "view": { "path_points": 10 } }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let v = r.json();
    let every = v["path"]["every_ticks"].as_u64().unwrap() as usize;
    // max_time_s 60 s at 50 Hz: 3001 ticks at most, 10 points: every 301st.
    assert_eq!(every, 301);
    let few = v["path"]["com_m"].as_array().unwrap();
    let last = rows.len() - 1;
    let expect: Vec<usize> = (0..=last)
        .step_by(every)
        .chain((!last.is_multiple_of(every)).then_some(last))
        .collect();
    assert_eq!(few.len(), expect.len());
    for (p, &k) in few.iter().zip(&expect) {
        assert_eq!(p[0].as_f64().unwrap(), rows[k][1], "tick {k}");
    }
}

/// Bad closed-loop requests get a 400 whose message names the key and says what is allowed.
#[test]
fn bad_waypoints_and_run_limits_get_a_400_saying_what_is_allowed() {
    let dir = scratch("loop-bad");
    let file = write_file(&dir, "loop.toml", LOOP_TOML);
    let s = start(&[file.to_str().unwrap()]);
    let base = info_scenario(&s);
    let with = |f: &dyn Fn(&mut Value)| {
        let mut sc = base.clone();
        f(&mut sc);
        simulate(&s, sc)
    };
    type Edit = Box<dyn Fn(&mut Value)>;
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|v| v["control"]["waypoints"] = json!([])),
            "control.waypoints: 0 points; expected 1 to 64 points",
        ),
        (
            Box::new(|v| {
                v["control"]["waypoints"] =
                    json!((0..65).map(|k| [0.01 * k as f64, 0.0]).collect::<Vec<_>>())
            }),
            "control.waypoints: 65 points; expected 1 to 64 points",
        ),
        (
            Box::new(|v| v["control"]["waypoints"][1] = json!([0.1, 1e300])),
            "control.waypoints[1].y = 1e300: expected a finite number of metres from -100 to 100",
        ),
        (
            Box::new(|v| v["control"]["waypoints"][0] = json!([-250.0, 0.0])),
            "control.waypoints[0].x = -250: expected a finite number of metres from -100 to 100",
        ),
        (
            Box::new(|v| v["control"]["waypoints"][0] = json!([0.1])),
            "invalid request",
        ),
        (
            Box::new(|v| v["control"]["max_time_s"] = json!(601.0)),
            "control.max_time_s = 601: expected seconds above 0 and at most 600",
        ),
        (
            Box::new(|v| v["control"]["max_time_s"] = json!(0.0)),
            "control.max_time_s = 0: expected seconds above 0 and at most 600",
        ),
        (
            Box::new(|v| {
                v["control"]["max_time_s"] = json!(500.0);
                v["control"]["rate_hz"] = json!(1000.0);
            }),
            "expected at most 100000 control ticks",
        ),
        (
            Box::new(
                |v| v["gait"] = json!({ "kind": "table", "amplitudes_deg": [20, 20, 20, 20], "phases_rad": [0, 1, 2, 3] }),
            ),
            "gait.kind: \"table\" cannot be steered",
        ),
        (
            Box::new(|v| v["gait"]["ramp_s"] = json!(1.0)),
            "gait.ramp_s: not supported with control",
        ),
        (
            Box::new(|v| v["control"]["rate_hz"] = json!(0.5)),
            "control.rate_hz: 0.5: expected ticks per second from 1 to 1000",
        ),
        (
            Box::new(|v| v["control"]["arrival_radius_m"] = json!(-1.0)),
            "control.arrival_radius_m",
        ),
    ];
    for (k, (edit, message)) in cases.iter().enumerate() {
        let r = with(&**edit);
        assert_eq!(r.status, 400, "case {k}: {}", r.body);
        assert!(
            r.error().contains(message),
            "case {k}: {:?} lacks {message:?}",
            r.error()
        );
    }
    let r = post(
        &s,
        "/api/simulate",
        &json!({ "scenario": base, "view": { "path_points": 1 } }),
    );
    assert_eq!(r.status, 400);
    assert!(
        r.error()
            .contains("view.path_points = 1: expected a whole number from 2 to 20000"),
        "{}",
        r.error()
    );
}

/// Streams `scenario` from the console to `name` in the capture directory for `seconds` at
/// `rate` Hz and returns the capture's bytes.
fn console_capture(
    s: &Server,
    dir: &Path,
    name: &str,
    scenario: &Value,
    seconds: f64,
    rate: f64,
) -> Vec<u8> {
    let r = post(
        s,
        "/api/stream/start",
        &json!({
            "scenario": scenario,
            "target": { "capture": name },
            "rate_hz": rate,
            "seconds": seconds,
            "calibration": { "limit": "saturate" },
        }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let v = wait_for_state(s, "finished");
    assert_eq!(v["safe_pose_sent"], true, "{v}");
    std::fs::read(dir.join(name)).unwrap()
}

/// The console streams a scenario with `control` as `nereis stream` does: the same bytes, frame
/// for frame (the closed loop steering the simulated robot, tick by tick), and not the open-loop
/// gait's.
#[test]
fn a_streamed_closed_loop_sends_the_frames_nereis_stream_sends() {
    let dir = scratch("loop-stream");
    let heading = r#"
[robot]
links = 5
[substrate]
tangential = { law = "viscous", c = 0.88 }
normal     = { law = "viscous", c = 0.22 }
[simulation]
model = "quasi-static"
[gait]
kind = "forward"
amplitude_deg = 30.0
[control]
kind = "heading"
target_heading_deg = 90.0
max_offset_deg = 10.0
max_time_s = 10.0
"#;
    let file = write_file(&dir, "heading.toml", heading);
    let open = write_file(
        &dir,
        "open.toml",
        heading.split("[control]").next().unwrap(),
    );
    let calibration = write_file(&dir, "cal.toml", "limit = \"saturate\"\n");
    let cli = |scenario: &Path, out: &str| {
        let capture = dir.join(out);
        nereis_cli(&[
            "stream",
            scenario.to_str().unwrap(),
            "--capture",
            capture.to_str().unwrap(),
            "--seconds",
            "1.5",
            "--rate",
            "20",
            "--calibration",
            calibration.to_str().unwrap(),
        ]);
        std::fs::read(capture).unwrap()
    };
    let want = cli(&file, "cli-loop.bin");
    let open_loop = cli(&open, "cli-open.bin");
    // 30 frames and the safe pose, Set Multiple Targets of 4 joints: 3 + 2 * 4 bytes each.
    assert_eq!(want.len(), 31 * 11);
    assert_ne!(want, open_loop, "the closed loop must steer within 1.5 s");

    let captures = dir.join("captures");
    let s = start(&[
        file.to_str().unwrap(),
        "--capture-dir",
        captures.to_str().unwrap(),
    ]);
    let scenario = info_scenario(&s);
    let got = console_capture(&s, &captures, "loop.bin", &scenario, 1.5, 20.0);
    assert_eq!(got.len(), want.len());
    for (k, (a, b)) in got.chunks(11).zip(want.chunks(11)).enumerate() {
        assert_eq!(a, b, "frame {k}");
    }
    let status = get(&s, "/api/stream").json();
    assert_eq!(status["closed_loop"], true, "{status}");
    assert!(
        status["gait"]
            .as_str()
            .unwrap()
            .contains("closed loop holding 90 deg"),
        "{status}"
    );
}

/// A closed loop whose reach (amplitude plus the largest offset) leaves the calibration's limits
/// is refused before anything is written, with a message that says so.
#[test]
fn a_closed_loop_beyond_the_calibration_is_refused_at_start() {
    let dir = scratch("loop-reach");
    let file = write_file(&dir, "loop.toml", LOOP_TOML);
    let s = start(&[
        file.to_str().unwrap(),
        "--capture-dir",
        dir.join("c").to_str().unwrap(),
    ]);
    let mut scenario = info_scenario(&s);
    scenario["gait"]["amplitude_deg"] = json!(40.0);
    let r = post(
        &s,
        "/api/stream/start",
        &json!({ "scenario": scenario, "target": { "capture": "x.bin" }, "seconds": 1.0 }),
    );
    assert_eq!(r.status, 400, "{}", r.body);
    assert!(
        r.error()
            .contains("every joint at +55.0 deg (A = 40 deg plus control.max_offset_deg = 15 deg)"),
        "{}",
        r.error()
    );
    assert!(!dir.join("c/x.bin").exists());
}

// ---- Carried-over defects ------------------------------------------------------------------

/// A serpenoid or table start file: `/api/info` gives the page a scenario it can send back
/// (the server put `phase_lag_rad` into every gait, which those kinds refuse).
#[test]
fn serpenoid_and_table_start_files_come_back_as_scenarios_the_server_takes() {
    let dir = scratch("start-kinds");
    let common = r#"
[robot]
links = 5
[substrate]
tangential = { law = "viscous", c = 0.88 }
normal     = { law = "viscous", c = 0.22 }
[simulation]
model = "quasi-static"
max_cycles = 3
"#;
    for (name, gait) in [
        (
            "serpenoid.toml",
            "[gait]\nkind = \"serpenoid\"\namplitude_deg = 25.0\nwavelengths = 1.5\n",
        ),
        (
            "table.toml",
            "[gait]\nkind = \"table\"\namplitudes_deg = [20.0, 22.0, 24.0, 26.0]\nphases_rad = [3.0, 2.0, 1.0, 0.0]\n",
        ),
    ] {
        let file = write_file(&dir, name, &format!("{common}{gait}"));
        let s = start(&[file.to_str().unwrap()]);
        let scenario = info_scenario(&s);
        assert!(
            scenario["gait"].get("phase_lag_rad").is_none(),
            "{name}: {scenario}"
        );
        let r = simulate(&s, scenario);
        assert_eq!(r.status, 200, "{name}: {}", r.body);
    }
}

/// The page takes the gait kinds from the server (the library's one spelling each, every one of
/// which the server accepts) and no longer maps the old spellings.
#[test]
fn the_page_uses_the_library_gait_spellings_only() {
    let s = start(&[]);
    let js = get(&s, "/app.js").body;
    for old in ["in-place-rotation", "parallel-parking"] {
        assert!(!js.contains(old), "app.js still knows {old:?}");
    }
    let kinds = get(&s, "/api/info").json()["gait_kinds"].clone();
    assert_eq!(
        kinds,
        json!([
            "forward",
            "turning",
            "rotation",
            "parking",
            "serpenoid",
            "table",
            "cpg"
        ])
    );
    for kind in kinds.as_array().unwrap() {
        let mut v = viscous(20.0);
        v["gait"]["kind"] = kind.clone();
        let r = simulate(&s, v);
        // Accepted as a kind: any refusal is about that kind's parameters, not its name.
        assert!(!r.body.contains("unknown variant"), "{kind}: {}", r.body);
    }
}

/// A table gait streams (it errored: the stream asked for one of the paper's gaits); the capture
/// holds `phi_i = A_i sin(2 pi f t + c_i) + d_i` computed here from the table.
#[test]
fn a_table_gait_streams_its_own_angles() {
    let dir = scratch("table-stream");
    let s = start(&["--capture-dir", dir.to_str().unwrap()]);
    let mut scenario = viscous(0.0);
    let (amps, phases, offsets): ([f64; 10], [f64; 10], [f64; 10]) = (
        [20.0, 21.0, 22.0, 23.0, 24.0, 25.0, 26.0, 27.0, 28.0, 30.0],
        [5.7, 5.1, 4.5, 3.9, 3.4, 2.8, 2.2, 1.7, 1.1, 0.5],
        [5.0, -5.0, 5.0, -5.0, 5.0, -5.0, 5.0, -5.0, 5.0, -5.0],
    );
    scenario["gait"] = json!({
        "kind": "table", "frequency_hz": 1.5,
        "amplitudes_deg": amps, "phases_rad": phases, "offsets_deg": offsets,
    });
    let r = post(
        &s,
        "/api/stream/start",
        &json!({ "scenario": scenario, "target": { "capture": "table.bin" }, "rate_hz": 100.0, "seconds": 0.2 }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    wait_for_state(&s, "finished");
    let frames = nereis::pololu::stream::read_capture(&dir.join("table.bin"), &encoder()).unwrap();
    assert_eq!(frames.len(), 21);
    for (k, f) in frames[..20].iter().enumerate() {
        let t = k as f64 / 100.0;
        for j in 0..10 {
            let want = amps[j].to_radians() * (std::f64::consts::TAU * 1.5 * t + phases[j]).sin()
                + offsets[j].to_radians();
            // The servo units are a quarter of a microsecond at 2000/pi us per rad.
            assert!(
                (f[j] - want).abs() < 2e-3,
                "frame {k} joint {j}: {} vs {want}",
                f[j]
            );
        }
    }
    assert!(frames[20].iter().all(|a| a.abs() < 2e-3));
}

/// An error-controlled dynamic scenario: 5 links on Coulomb friction (a set-valued law, so the
/// cycle means' quadrature control and the switch cuts are at work), a tolerance. Started
/// with the central link's heading: with the default `mean-axis` start `nereis simulate` rotates
/// its results where the console rotates the start pose (equal to rounding, which under error
/// control moves the metrics by about 1e-6 relative).
const TOLERANCE_TOML: &str = r#"
[robot]
links = 5
[substrate]
tangential = { law = "coulomb", mu = 0.22 }
normal     = { law = "coulomb", mu = 0.66 }
[gait]
kind = "forward"
amplitude_deg = 30.0
phase_lag = "2pi/N"
[simulation]
model = "dynamic"
tolerance = 1e-4
max_cycles = 4
[start]
heading = "central-link"
"#;

/// The console's steady-state cycles are `nereis simulate`'s, under error control too: the
/// model's own steps and its run record reach the cycle meter through the console's time cap
/// (it used to step the meter by nominal steps and hide the run record, which turned off the
/// cycle means' quadrature control: different metrics from the same scenario).
#[test]
fn an_error_controlled_run_gives_the_metrics_nereis_simulate_reports() {
    let dir = scratch("tolerance");
    let file = write_file(&dir, "tolerance.toml", TOLERANCE_TOML);
    let out = Command::new(BIN)
        .args(["simulate", file.to_str().unwrap(), "--json"])
        .output()
        .expect("run nereis");
    let want: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "simulate --json: {e}: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    assert_eq!(want["accuracy"]["tolerance"], 1e-4, "{want}");

    let s = start(&[file.to_str().unwrap()]);
    let scenario = info_scenario(&s);
    let r = post(
        &s,
        "/api/simulate",
        &json!({ "scenario": scenario, "view": { "cycles": 1, "frames_per_cycle": 4 } }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let v = r.json();
    assert_eq!(v["cycles"], want["cycles"], "{v}");
    for key in [
        "stride_m",
        "power_w",
        "head_force_n",
        "heading_change_deg_per_cycle",
        "lateral_m_per_cycle",
        "displacement_m",
    ] {
        assert_eq!(
            v["metrics"][key], want[key],
            "{key}: console {} vs simulate {}",
            v["metrics"][key], want[key]
        );
    }
}

/// The console's time-capped model forwards the relaxation time, so a body coasting on a barely
/// viscous substrate (issue 28, 7) runs the cycles `nereis simulate` runs (to the cap, not
/// steady) rather than stopping as "steady" after the first cycles agree. Without the
/// forwarding the console stopped after 3 cycles where the command ran 8.
#[test]
fn a_coasting_body_runs_the_cycles_nereis_simulate_runs() {
    let dir = scratch("coasting");
    let file = write_file(
        &dir,
        "coasting.toml",
        r#"
[robot]
links = 5
[substrate]
tangential = { law = "viscous", c = 1e-6 }
normal     = { law = "viscous", c = 1e-6 }
[gait]
amplitude_deg = 30.0
[simulation]
max_cycles = 8
"#,
    );
    let out = Command::new(BIN)
        .args(["simulate", file.to_str().unwrap(), "--json"])
        .output()
        .expect("run nereis");
    let want: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "simulate --json: {e}: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    assert_eq!(want["slow_relaxation"], json!(true), "{want}");
    assert_eq!(want["cycles"], json!(8), "{want}");

    let s = start(&[file.to_str().unwrap()]);
    let scenario = info_scenario(&s);
    let r = post(
        &s,
        "/api/simulate",
        &json!({ "scenario": scenario, "view": { "cycles": 1, "frames_per_cycle": 4 } }),
    );
    assert_eq!(r.status, 200, "{}", r.body);
    let v = r.json();
    assert_eq!(v["cycles"], want["cycles"], "{v}");
    assert_eq!(v["steady"], json!(false), "{v}");
    // The same run to the last rounding (the stride of a coasting body is 4.6 mm here).
    let (got, stride) = (v["metrics"]["stride_m"].as_f64(), want["stride_m"].as_f64());
    let (got, stride) = (got.unwrap(), stride.unwrap());
    assert!(
        (got - stride).abs() <= 1e-9 * stride.abs(),
        "{got} vs {stride}"
    );
}

// ---- Issue 28: a Stop that stops, one Host ------------------------------------------------

/// Issue 28, 1, over HTTP: a start and a stop sent together, twenty times (the issue's probe,
/// which saw `"state":"starting"` and a stream running on in 19 of 20). A stop answers with the
/// state it led to, never "starting", "streaming" or "stopping"; a stop that answers this
/// start's id stopped it (the stream not running, its capture ending at the safe pose). (A stop
/// that lands before the start answers the last stream's end and the start then runs: stopped
/// again, not counted.) The window itself is
/// reproduced deterministically by the unit test
/// `a_stop_while_starting_ends_at_the_safe_pose_before_any_frame` (console/streaming.rs).
#[test]
fn a_stop_sent_with_a_start_always_ends_the_stream() {
    let dir = scratch("stop-with-start");
    let s = start(&["--capture-dir", dir.to_str().unwrap()]);
    let mut stopped = 0;
    for trial in 0..20 {
        let name = format!("race-{trial}.bin");
        let (started, answer) = std::thread::scope(|scope| {
            let starter = scope.spawn(|| post(&s, "/api/stream/start", &start_body(&name)));
            let stopper = scope.spawn(|| {
                // From together to a few ms later: on the start, starting or streaming.
                std::thread::sleep(Duration::from_millis(trial % 4));
                post(&s, "/api/stream/stop", &json!({}))
            });
            (starter.join().unwrap(), stopper.join().unwrap())
        });
        assert_eq!(started.status, 200, "{}", started.body);
        assert_eq!(answer.status, 200, "{}", answer.body);
        let v = answer.json();
        let state = v["state"].as_str().unwrap_or_default().to_owned();
        assert!(
            ["stopped", "idle"].contains(&state.as_str()),
            "trial {trial}: the stop answered {state:?}: {v}"
        );
        if v["id"] == started.json()["id"] {
            // The stop landed on this start (starting or streaming): it ended it.
            stopped += 1;
            assert_eq!(state, "stopped", "{v}");
            assert_eq!(v["safe_pose_sent"], true, "{v}");
            let now = get(&s, "/api/stream").json();
            assert_eq!(now["state"], "stopped", "trial {trial}: {now}");
            let frames =
                nereis::pololu::stream::read_capture(&dir.join(&name), &encoder()).unwrap();
            let last = frames.last().expect("the safe pose");
            assert!(last.iter().all(|a| a.abs() < 2e-3), "{last:?}");
        } else {
            // The stop came before the start (it answered the last stream's end): stop again.
            let v = post(&s, "/api/stream/stop", &json!({})).json();
            assert_eq!(v["state"], "stopped", "{v}");
        }
    }
    assert!(stopped > 0, "no stop landed on a start");
}

/// Issue 28, 17: two `Host` headers, an absolute-form target naming another host than the
/// `Host` header, and a `Host` that is not ASCII text are refused with a 400 saying so (before,
/// the first `Host` was checked and the rest served); the console's own address in both is
/// served.
#[test]
fn duplicate_hosts_and_absolute_targets_naming_another_host_are_refused() {
    let s = start(&[]);
    let addr = s.addr.clone();
    let two = |a: &str, b: &str| request(&s, "GET", "/api/info", &[("Host", a), ("Host", b)], b"");
    for r in [
        two(&addr, "evil.example"),
        two("evil.example", &addr),
        two(&addr, &addr),
    ] {
        assert_eq!(r.status, 400, "{}", r.body);
        assert!(
            r.error().contains("more than one Host header"),
            "{}",
            r.error()
        );
    }
    for target in [
        "http://evil.example/api/info".to_owned(),
        "http://evil.example:80/api/info".to_owned(),
        format!("http://user@{addr}/api/info"),
    ] {
        let r = request(&s, "GET", &target, &[], b"");
        assert_eq!(r.status, 400, "{target}: {}", r.body);
        assert!(
            r.error().contains("the request target names host") && r.error().contains(&addr),
            "{}",
            r.error()
        );
    }
    let r = request(
        &s,
        "POST",
        "http://evil.example/api/stream/stop",
        &[("Content-Type", "application/json")],
        b"{}",
    );
    assert_eq!(r.status, 400, "{}", r.body);
    let r = request(
        &s,
        "GET",
        "/api/info",
        &[("Host", "\u{e9}vil.example")],
        b"",
    );
    assert_eq!(r.status, 400, "{}", r.body);
    assert!(r.error().contains("not plain ASCII"), "{}", r.error());
    // The console's own address, in the target and the header, is served.
    let r = request(&s, "GET", &format!("http://{addr}/api/info"), &[], b"");
    assert_eq!(r.status, 200, "{}", r.body);
    assert_eq!(get(&s, "/api/info").status, 200);
}
