//! `nereis simulate` with `[control]`: the closed loop's report, and the errors of the schema.

use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_nereis");

fn nereis(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run nereis")
}

/// A fresh directory for one test.
fn tempdir(test: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("nereis-control-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(dir: &std::path::Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_owned()
}

const VISCOUS4: &str = r#"
[substrate]
tangential = { law = "viscous", c = 0.88 }
normal     = { law = "viscous", c = 0.22 }
[simulation]
model = "quasi-static"
"#;

#[test]
fn a_waypoint_scenario_reports_reached_time_path_and_position() {
    let dir = tempdir("square");
    let file = write(
        &dir,
        "square.toml",
        &format!(
            r#"{VISCOUS4}
[gait]
kind = "forward"
amplitude_deg = 30.0
[control]
kind = "waypoints"
waypoints = [[0.5, 0.0], [0.5, 0.5], [0.0, 0.5], [0.0, 0.0]]
turn_sense = "counter-clockwise"
max_time_s = 200.0
"#
        ),
    );
    let csv = dir.join("path.csv");
    let out = nereis(&[
        "simulate",
        &file,
        "--json",
        "--trajectory",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["reached"], true, "{v}");
    assert_eq!(v["waypoints_reached"], 4);
    let t = v["time_s"].as_f64().unwrap();
    assert!(t > 10.0 && t < 200.0, "{v}");
    let [x, y] = [
        v["final_position_m"][0].as_f64().unwrap(),
        v["final_position_m"][1].as_f64().unwrap(),
    ];
    assert!(x.hypot(y) <= 0.05, "{v}");
    assert!(v["path_length_m"].as_f64().unwrap() >= 1.6, "{v}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with(
        "time_s,com_x_m,com_y_m,heading_deg,body_axis_deg,phi1_rad,phi2_rad,phi3_rad,phi4_rad,\
         phi5_rad,phi6_rad,phi7_rad,phi8_rad,phi9_rad,phi10_rad\n"
    ));
    // One row per 50 Hz tick, the last at the end time.
    assert_eq!(
        text.lines().count() as u64 - 1,
        v["ticks"].as_u64().unwrap() + 1
    );

    // The text report lists the arrival times to the 10 ms of the 50 Hz ticks, not as `{:?}`
    // floats (it printed `34.300000000000004`).
    let out = nereis(&["simulate", &file]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.starts_with("waypoints reached"))
        .expect("a waypoints line");
    let inside = line
        .split_once("(at [")
        .unwrap()
        .1
        .split_once("] s)")
        .unwrap()
        .0;
    let times: Vec<&str> = inside.split(", ").collect();
    assert_eq!(times.len(), 4, "{line}");
    for t in times {
        let (_, decimals) = t.split_once('.').unwrap_or((t, ""));
        assert!(decimals.len() <= 2, "{line}");
        assert!(t.parse::<f64>().unwrap() > 0.0, "{line}");
    }
}

/// `nereis stream` of a scenario with `[control]` streams its closed loop: every frame carries
/// the joint angles that `nereis simulate --trajectory` records at the same control tick (the
/// controller steering the simulated robot, run by the library's `run` there and tick by tick
/// inside the stream here), through the default calibration (1500 us + 2000/pi us per rad), to a
/// quarter-microsecond; and the angles are the steered gait's, not the open-loop one's.
#[test]
fn stream_sends_the_closed_loop_that_simulate_runs() {
    let dir = tempdir("stream");
    let file = write(
        &dir,
        "heading.toml",
        &format!(
            r#"{VISCOUS4}
[robot]
links = 5
[gait]
kind = "forward"
amplitude_deg = 30.0
[control]
kind = "heading"
target_heading_deg = 45.0
max_offset_deg = 10.0
max_time_s = 4.0
"#
        ),
    );
    let csv = dir.join("path.csv");
    let out = nereis(&["simulate", &file, "--trajectory", csv.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let capture = dir.join("loop.bin");
    let out = nereis(&[
        "stream",
        &file,
        "--capture",
        capture.to_str().unwrap(),
        "--seconds",
        "4",
        "--rate",
        "50",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let bytes = std::fs::read(&capture).unwrap();
    // 200 frames and the safe pose, each Set Multiple Targets of 4 joints: 3 + 2 * 4 bytes.
    assert_eq!(bytes.len(), 201 * 11);
    let mut last_second = [0.0; 4];
    for (k, frame) in bytes.chunks(11).take(200).enumerate() {
        let row = &rows[k];
        assert!(
            (row[0] - k as f64 / 50.0).abs() < 1e-9,
            "row {k} at {}",
            row[0]
        );
        for (j, t) in frame[3..].chunks(2).enumerate() {
            let quarter_us = f64::from(u32::from(t[0]) | (u32::from(t[1]) << 7));
            let want = 4.0 * (1500.0 + row[5 + j] * 2000.0 / std::f64::consts::PI);
            assert!(
                (quarter_us - want).abs() <= 0.5 + 1e-6,
                "frame {k}, joint {}: {quarter_us} vs {want}",
                j + 1
            );
            if k >= 150 {
                last_second[j] += row[5 + j] / 50.0;
            }
        }
    }
    // Steering towards +45 deg holds the offset psi where the measured turn map turns fastest
    // (this 5-link robot's turn peaks at 7.5 deg and falls to 10 deg): the joints' mean over the
    // last second is far from the open-loop forward gait's 0.
    for (j, mean) in last_second.iter().enumerate() {
        assert!(
            mean.to_degrees().abs() > 5.0,
            "joint {}: mean {mean} rad",
            j + 1
        );
    }
}

#[test]
fn a_cpg_heading_scenario_runs_to_max_time() {
    let dir = tempdir("cpg");
    let file = write(
        &dir,
        "cpg.toml",
        &format!(
            r#"{VISCOUS4}
[gait]
kind = "cpg"
amplitude_deg = 30.0
[gait.cpg]
blend_s = 1.0
[control]
kind = "heading"
kp = 0.5
ki = 0.03
target_heading_deg = 45.0
max_time_s = 30.0
turn_sense = "counter-clockwise"
"#
        ),
    );
    let out = nereis(&["simulate", &file, "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["reached"], false);
    assert_eq!(v["time_s"].as_f64().unwrap(), 30.0);
    let h = v["final_heading_deg"].as_f64().unwrap();
    assert!((h - 45.0).abs() < 2.0, "{v}");
}

#[test]
fn schema_mistakes_are_user_errors() {
    let dir = tempdir("schema");
    for (name, body, needle) in [
        (
            "open.toml",
            "[gait]\nkind = \"cpg\"\namplitude_deg = 30.0\n",
            "[control]",
        ),
        (
            "nohead.toml",
            "[gait]\namplitude_deg = 30.0\n[control]\nkind = \"heading\"\n",
            "control.target_heading_deg",
        ),
        (
            "rate.toml",
            "[gait]\namplitude_deg = 30.0\n[control]\ntarget_heading_deg = 0\nrate_hz = -5\n",
            "control.rate_hz",
        ),
    ] {
        let file = write(&dir, name, &format!("{VISCOUS4}\n{body}"));
        let out = nereis(&["simulate", &file]);
        assert_eq!(out.status.code(), Some(2), "{name}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{name}: {err}");
    }
}

/// The turn map is measured before a closed-loop run, and a `turn_sense` that disagrees with it
/// is refused (exit 2) with the measured table: this 5-link robot under viscous friction
/// (`c_T / c_N = 4`) turns clockwise for `+psi`, unlike the 11-link one.
#[test]
fn a_turn_sense_that_disagrees_with_the_measured_map_is_refused() {
    let dir = tempdir("sense");
    let file = write(
        &dir,
        "heading.toml",
        &format!(
            r#"{VISCOUS4}
[robot]
links = 5
[gait]
kind = "forward"
amplitude_deg = 30.0
[control]
kind = "heading"
target_heading_deg = 45.0
max_offset_deg = 10.0
max_time_s = 1.0
turn_sense = "counter-clockwise"
"#
        ),
    );
    let out = nereis(&["simulate", &file]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(
            "control.turn_sense = \"counter-clockwise\" disagrees with the measured turn map"
        ) && err.contains("(+0.641 deg per cycle) is at psi -7.50 deg"),
        "{err}"
    );
}
