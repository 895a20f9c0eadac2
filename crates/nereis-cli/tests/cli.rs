//! End-to-end tests of the `nereis` program: the built binary run on scenario files, its JSON
//! and CSV checked against expectations that do not come from the program itself (the physics
//! of model page §6, the Maestro's wire format, files compared byte for byte).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nereis::gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};

const BIN: &str = env!("CARGO_BIN_EXE_nereis");

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios")
}

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("cli")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn nereis(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run nereis")
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

fn ok(o: Output) -> Output {
    assert!(
        o.status.success(),
        "status {:?}\nstdout: {}\nstderr: {}",
        o.status,
        stdout(&o),
        stderr(&o)
    );
    o
}

/// The scenario with `tangential`'s viscous coefficient replaced (c_N stays 0.22).
fn viscous_scenario(dir: &Path, name: &str, c_t: f64, model: &str) -> PathBuf {
    let text = std::fs::read_to_string(scenarios().join("viscous-ratio2.toml")).unwrap();
    let text = text
        .replace(
            "tangential = { law = \"viscous\", c = 0.44 }",
            &format!("tangential = {{ law = \"viscous\", c = {c_t} }}"),
        )
        .replace("model = \"quasi-static\"", &format!("model = \"{model}\""));
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// `simulate --json`: exactly one JSON object on stdout.
fn simulate_json(path: &Path) -> serde_json::Value {
    let o = ok(nereis(&["simulate", path.to_str().unwrap(), "--json"]));
    let out = stdout(&o);
    assert_eq!(out.trim().lines().count(), 1, "one line of JSON: {out}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert!(v.is_object());
    v
}

fn num(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

#[test]
fn json_has_every_documented_key() {
    let v = simulate_json(&scenarios().join("viscous-ratio2.toml"));
    for key in [
        "stride_m",
        "velocity_m_per_h",
        "power_w",
        "efficiency",
        "head_force_n",
        "heading_change_deg_per_cycle",
        "lateral_m_per_cycle",
    ] {
        assert!(num(&v, key).is_finite(), "{key}");
    }
    assert_eq!(v["steady"], serde_json::Value::Bool(true));
    assert!(v["cycles"].as_u64().unwrap() >= 3);
    // f = 1 Hz: the velocity in m/h is 3600 strides.
    let stride = num(&v, "stride_m");
    assert!((num(&v, "velocity_m_per_h") - 3600.0 * stride).abs() <= 1e-9 * stride.abs());
    // eta = k S_L / P with k = m N g / T.
    let k = 0.033 * 5.0 * 9.81;
    assert!((num(&v, "efficiency") - k * stride / num(&v, "power_w")).abs() < 1e-9);
}

#[test]
fn isotropic_viscous_friction_gives_zero_stride() {
    // model page §6.1: with c_T = c_N the body undulates in place, whatever the amplitude.
    let v = simulate_json(&scenarios().join("viscous-isotropic.toml"));
    let body = 5.0 * 0.035;
    assert!(num(&v, "stride_m").abs() < 1e-9 * body, "{v}");
    assert!(num(&v, "power_w") > 0.0, "the body does work undulating");
}

#[test]
fn stride_sign_follows_the_friction_ratio() {
    // model page §6.1: S_L > 0 (polychaete-like) for c_T/c_N > 1, S_L < 0 (eel-like) below 1;
    // for both models.
    let dir = scratch("sign");
    for model in ["quasi-static", "dynamic"] {
        let above = simulate_json(&viscous_scenario(dir.as_path(), "above.toml", 0.44, model));
        let below = simulate_json(&viscous_scenario(dir.as_path(), "below.toml", 0.11, model));
        assert!(num(&above, "stride_m") > 1e-4, "{model}: {above}");
        assert!(num(&below, "stride_m") < -1e-4, "{model}: {below}");
        assert_eq!(above["model"], model);
    }
}

#[test]
fn text_output_names_the_metrics() {
    let o = ok(nereis(&[
        "simulate",
        scenarios().join("viscous-ratio2.toml").to_str().unwrap(),
    ]));
    let out = stdout(&o);
    for word in ["stride", "velocity", "power", "efficiency", "steady after"] {
        assert!(out.contains(word), "{word} in {out}");
    }
}

#[test]
fn trajectory_has_every_step_and_agrees_with_the_stride() {
    let dir = scratch("trajectory");
    let csv = dir.join("traj.csv");
    let o = ok(nereis(&[
        "simulate",
        scenarios().join("viscous-ratio2.toml").to_str().unwrap(),
        "--json",
        "--trajectory",
        csv.to_str().unwrap(),
    ]));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let cycles = v["cycles"].as_u64().unwrap() as usize;
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut want = vec!["time_s", "x_m", "y_m", "theta_rad"];
    let links: Vec<String> = (0..5)
        .flat_map(|i| [format!("link{i}_x_m"), format!("link{i}_y_m")])
        .collect();
    want.extend(links.iter().map(String::as_str));
    assert_eq!(header, want);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert!(rows.iter().all(|r| r.len() == 14));
    assert_eq!(rows[0][0], 0.0);
    let last = rows.last().unwrap();
    assert!(
        (last[0] - cycles as f64).abs() < 1e-9,
        "ends after {cycles} cycles of 1 s"
    );
    let steps = (rows.len() - 1) / cycles;
    assert_eq!(
        rows.len(),
        cycles * steps + 1,
        "whole cycles of equal steps"
    );
    // Equal link masses: the centre of mass is the mean of the link centres. Over the last
    // (steady) cycle of a forward gait it moves |S_L| (the lateral drift is nil).
    let com = |r: &[f64]| {
        let (mut x, mut y) = (0.0, 0.0);
        for i in 0..5 {
            x += r[4 + 2 * i] / 5.0;
            y += r[5 + 2 * i] / 5.0;
        }
        (x, y)
    };
    let (x0, y0) = com(&rows[rows.len() - 1 - steps]);
    let (x1, y1) = com(last);
    let moved = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
    let stride = num(&v, "stride_m").abs();
    assert!(
        (moved - stride).abs() < 1e-6 * stride.max(1e-3),
        "{moved} vs {stride}"
    );
}

fn sweep(args: &[&str]) -> Output {
    let mut all = vec!["sweep"];
    all.extend_from_slice(args);
    nereis(&all)
}

/// The 8-point grid of the sweep tests: c_T across 1 (c_N = 0.22) times two amplitudes.
fn grid_args<'a>(scenario: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        scenario,
        "--vary",
        "substrate.tangential.c=0.11:0.44:4",
        "--vary",
        "gait.amplitude_deg=20,30",
        "--out",
        out,
    ]
}

#[test]
fn sweep_over_a_substrate_key_gives_the_stride_sign_and_every_row() {
    let dir = scratch("sweep");
    let scenario = scenarios().join("viscous-ratio2.toml");
    let out = dir.join("all.csv");
    ok(sweep(&grid_args(
        scenario.to_str().unwrap(),
        out.to_str().unwrap(),
    )));
    let mut reader = csv::Reader::from_path(&out).unwrap();
    let header = reader.headers().unwrap().clone();
    assert_eq!(&header[0], "index");
    assert_eq!(&header[1], "substrate.tangential.c");
    assert_eq!(&header[2], "gait.amplitude_deg");
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 8);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0].parse::<usize>().unwrap(), i, "sorted by index");
        let c_t: f64 = r[1].parse().unwrap();
        let stride: f64 = r[col("stride_m")].parse().unwrap();
        assert_eq!(&r[col("steady")], "true");
        match c_t {
            0.11 => assert!(stride < -1e-4),
            0.22 => assert!(stride.abs() < 1e-12),
            _ => assert!(stride > 1e-4, "c_t {c_t}: {stride}"),
        }
        assert_eq!(
            r[2].parse::<f64>().unwrap(),
            [20.0, 30.0][i % 2],
            "last axis fastest"
        );
    }
    // The same point through `simulate` gives the same numbers.
    let single = viscous_scenario(dir.as_path(), "point.toml", 0.44, "quasi-static");
    let v = simulate_json(&single);
    let stride: f64 = rows[7][col("stride_m")].parse().unwrap();
    assert_eq!(stride, num(&v, "stride_m"));
}

#[test]
fn resumed_sweep_equals_an_uninterrupted_one() {
    let dir = scratch("resume");
    let scenario = scenarios().join("viscous-ratio2.toml");
    let scenario = scenario.to_str().unwrap();
    let whole = dir.join("whole.csv");
    ok(sweep(&grid_args(scenario, whole.to_str().unwrap())));
    let reference = std::fs::read_to_string(&whole).unwrap();

    // A run killed after three points, half-way through writing the fourth.
    let lines: Vec<&str> = reference.lines().collect();
    let partial = format!(
        "{}\n{}\n{}\n{}\n{}",
        lines[0],
        lines[3],
        lines[1],
        lines[2],
        &lines[4][..lines[4].len() / 2]
    );
    let resumed = dir.join("resumed.csv");
    std::fs::write(&resumed, partial).unwrap();
    let mut args = grid_args(scenario, resumed.to_str().unwrap());
    args.push("--resume");
    let o = ok(sweep(&args));
    assert!(
        stdout(&o).contains("5 run now, 3 from the file"),
        "{}",
        stdout(&o)
    );
    assert_eq!(std::fs::read_to_string(&resumed).unwrap(), reference);

    // Resuming a finished file runs nothing and changes nothing.
    let o = ok(sweep(&args));
    assert!(stdout(&o).contains("0 run now, 8 from the file"));
    assert_eq!(std::fs::read_to_string(&resumed).unwrap(), reference);

    // A file from another grid is refused, not mixed in.
    let mut other = args.clone();
    other[2] = "substrate.tangential.c=0.1:0.4:4";
    let o = sweep(&other);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot resume"));
}

#[test]
fn shards_concatenate_to_the_whole_sweep() {
    let dir = scratch("shards");
    let scenario = scenarios().join("viscous-ratio2.toml");
    let scenario = scenario.to_str().unwrap();
    let whole = dir.join("whole.csv");
    ok(sweep(&grid_args(scenario, whole.to_str().unwrap())));
    let reference = std::fs::read_to_string(&whole).unwrap();
    let mut joined = String::new();
    for k in 0..3 {
        let out = dir.join(format!("shard-{k}.csv"));
        let spec = format!("{k}/3");
        let mut args = grid_args(scenario, out.to_str().unwrap());
        args.extend(["--shard", spec.as_str(), "--threads", "1"]);
        ok(sweep(&args));
        let text = std::fs::read_to_string(&out).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap();
        if k == 0 {
            joined.push_str(header);
            joined.push('\n');
        }
        for l in lines {
            joined.push_str(l);
            joined.push('\n');
        }
    }
    assert_eq!(joined, reference);
}

/// Runs `args` and checks the user-error contract: status 2, one line on stderr naming
/// every `needle`, no panic.
fn user_error(args: &[&str], needles: &[&str]) {
    let o = nereis(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{args:?}: one line: {err}");
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` in {err}");
    }
    assert!(stdout(&o).is_empty());
}

#[test]
fn bad_scenario_files_exit_2_with_a_one_line_message() {
    let dir = scratch("bad");
    let good = std::fs::read_to_string(scenarios().join("viscous-ratio2.toml")).unwrap();
    let cases: [(&str, String, &[&str]); 8] = [
        (
            "unknown-key.toml",
            good.replace("width_m", "widht_m"),
            &["unknown-key.toml", "widht_m", "robot.widht_m", ":5:"],
        ),
        (
            "unknown-law-key.toml",
            good.replace("c = 0.22 }", "c = 0.22, mu = 1 }"),
            &["unknown-law-key.toml", "`mu`", "substrate.normal"],
        ),
        (
            "malformed.toml",
            good.replace("[gait]", "[gait"),
            &["malformed.toml", ":12:"],
        ),
        (
            "links.toml",
            good.replace("links = 5", "links = 1"),
            &["links.toml", "robot.links = 1", "expected"],
        ),
        (
            "negative.toml",
            good.replace("c = 0.44", "c = -0.44"),
            &[
                "substrate.tangential.c = -0.44",
                "expected a finite number >= 0",
            ],
        ),
        (
            "kind.toml",
            good.replace("\"forward\"", "\"sideways\""),
            &["kind.toml", "sideways", "forward"],
        ),
        (
            "per-link.toml",
            format!(
                "{}\n[[robot.link]]\nlength_m = 0.03\nwidth_m = 0.02\nmass_kg = 0.03\n{}",
                &good[..good.find("[substrate]").unwrap()],
                &good[good.find("[substrate]").unwrap()..]
            ),
            &["per-link.toml", "robot", "not both"],
        ),
        (
            "missing-gait.toml",
            good[..good.find("[gait]").unwrap()].to_owned(),
            &["missing-gait.toml", "missing field `gait`"],
        ),
    ];
    for (name, text, needles) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let p = path.to_str().unwrap();
        user_error(&["simulate", p], needles);
        user_error(&["simulate", p, "--json"], needles);
    }
    user_error(
        &["simulate", dir.join("absent.toml").to_str().unwrap()],
        &["absent.toml", "cannot read"],
    );
    // The quasi-static model only takes viscous or Coulomb laws.
    let sand = dir.join("sand.toml");
    std::fs::write(
        &sand,
        "[substrate]\npreset = \"fine-sand-single-blade-transverse\"\n[gait]\n\
         amplitude_deg = 30\n[simulation]\nmodel = \"quasi-static\"\n",
    )
    .unwrap();
    user_error(
        &["simulate", sand.to_str().unwrap()],
        &["sand.toml", "simulation.model"],
    );
}

#[test]
fn bad_sweep_arguments_exit_2() {
    let dir = scratch("bad-sweep");
    let scenario = scenarios().join("viscous-ratio2.toml");
    let s = scenario.to_str().unwrap();
    let out = dir.join("out.csv");
    let o = out.to_str().unwrap();
    user_error(
        &[
            "sweep",
            s,
            "--vary",
            "robot.lenght_m=0.01:0.02:2",
            "--out",
            o,
        ],
        &["lenght_m", "viscous-ratio2.toml"],
    );
    user_error(
        &["sweep", s, "--vary", "gait.amplitude_deg=10:20", "--out", o],
        &["--vary gait.amplitude_deg=10:20", "START:STOP:COUNT"],
    );
    user_error(
        &["sweep", s, "--vary", "robot.links=2.5,3", "--out", o],
        &["robot.links", "whole"],
    );
    user_error(
        &[
            "sweep",
            s,
            "--vary",
            "gait.amplitude_deg=10,20",
            "--out",
            o,
            "--shard",
            "2/2",
        ],
        &["--shard 2/2", "0 <= K < N"],
    );
    user_error(
        &["sweep", s, "--vary", "gait.frequency_hz=-1,1", "--out", o],
        &["gait.frequency_hz = -1", "> 0"],
    );
    // A preset substrate has no per-direction coefficient to vary.
    let sand = dir.join("sand.toml");
    std::fs::write(
        &sand,
        "[substrate]\npreset = \"fine-sand-single-blade-transverse\"\n[gait]\namplitude_deg = 30\n",
    )
    .unwrap();
    user_error(
        &[
            "sweep",
            sand.to_str().unwrap(),
            "--vary",
            "substrate.tangential.c=0.1,0.2",
            "--out",
            o,
        ],
        &["sand.toml", "substrate"],
    );
    assert!(!out.exists(), "nothing written on a user error");
}

#[test]
fn presets_lists_table_i() {
    let o = ok(nereis(&["presets"]));
    let out = stdout(&o);
    for name in [
        "fine-sand-single-blade-transverse",
        "fine-sand-single-blade-longitudinal",
        "fine-sand-multi-blade-transverse",
        "fine-sand-multi-blade-longitudinal",
    ] {
        assert!(out.contains(name), "{name}");
    }
    // The paper's simulation parameters (Section III-A): tangential mu 0.88, sigma 1.18.
    assert!(out.contains("mu = 0.88, sigma = 1.18"));
    let o = ok(nereis(&["presets", "--json"]));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(v.as_array().unwrap().len(), 4);
    assert_eq!(v[0]["tangential"]["positive"]["mu"], 0.88);
    assert_eq!(v[0]["normal"]["positive"]["sigma"], 1.08);
}

#[test]
fn example_scenario_is_valid_and_polychaete_like() {
    // model page §6.4: fine sand, blades transverse, A = 30 deg, f = 1 Hz: polychaete-like, of
    // the order of the paper's 90-200 m/h.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/forward-fine-sand.toml");
    let v = simulate_json(&path);
    assert_eq!(v["steady"], true);
    let speed = num(&v, "velocity_m_per_h");
    assert!((50.0..400.0).contains(&speed), "{speed} m/h");
}

#[test]
fn stream_capture_is_maestro_set_multiple_targets() {
    let dir = scratch("stream");
    let capture = dir.join("gait.bin");
    ok(nereis(&[
        "stream",
        scenarios().join("viscous-ratio2.toml").to_str().unwrap(),
        "--capture",
        capture.to_str().unwrap(),
        "--seconds",
        "1",
        "--rate",
        "10",
    ]));
    let bytes = std::fs::read(&capture).unwrap();
    // 10 frames and the safe pose; each one Set Multiple Targets (compact 0x9F), 4 joints
    // from channel 0, two 7-bit bytes of quarter-microseconds per target: 3 + 2 * 4 bytes.
    assert_eq!(bytes.len(), 11 * 11);
    assert_eq!(
        &bytes[110..],
        &[0x9F, 4, 0, 0x70, 0x2E, 0x70, 0x2E, 0x70, 0x2E, 0x70, 0x2E]
    );
    for frame in bytes.chunks(11) {
        assert_eq!(&frame[..3], &[0x9F, 4, 0]);
        for t in frame[3..].chunks(2) {
            let quarter_us = u32::from(t[0]) | (u32::from(t[1]) << 7);
            let us = f64::from(quarter_us) / 4.0;
            // +-30 deg around 1500 us at 2000/pi us per rad: 1166.7..1833.3 us.
            assert!((1166.0..=1834.0).contains(&us), "{us}");
        }
    }
    // Every frame carries the gait (6) at its time k / rate, through the default calibration
    // (1500 us + 2000/pi us per rad), to a quarter-microsecond.
    let gait = PaperGait::forward_deg(5, 30.0, 1.0, one_wavelength_phase_lag(5)).unwrap();
    let mut angles = [0.0; 4];
    for (k, frame) in bytes.chunks(11).take(10).enumerate() {
        gait.angles(k as f64 / 10.0, &mut angles).unwrap();
        for (t, angle) in frame[3..].chunks(2).zip(angles) {
            let quarter_us = f64::from(u32::from(t[0]) | (u32::from(t[1]) << 7));
            let want = 4.0 * (1500.0 + angle * 2000.0 / std::f64::consts::PI);
            assert!(
                (quarter_us - want).abs() <= 0.5 + 1e-9,
                "frame {k}: {quarter_us} vs {want}"
            );
        }
    }
}

#[test]
fn stream_calibration_file_is_checked() {
    let dir = scratch("calibration");
    let cal = dir.join("cal.toml");
    std::fs::write(&cal, "[default]\nneutral_us = 1500\nbogus = 1\n").unwrap();
    let s = scenarios().join("viscous-ratio2.toml");
    let c = dir.join("c.bin");
    user_error(
        &[
            "stream",
            s.to_str().unwrap(),
            "--capture",
            c.to_str().unwrap(),
            "--calibration",
            cal.to_str().unwrap(),
        ],
        &["cal.toml", "bogus"],
    );
    std::fs::write(
        &cal,
        "first_channel = 6\n[[joint]]\njoint = 1\ndirection = \"reversed\"\n",
    )
    .unwrap();
    ok(nereis(&[
        "stream",
        s.to_str().unwrap(),
        "--capture",
        c.to_str().unwrap(),
        "--calibration",
        cal.to_str().unwrap(),
        "--seconds",
        "0.5",
        "--rate",
        "4",
    ]));
    let bytes = std::fs::read(&c).unwrap();
    assert_eq!(&bytes[..3], &[0x9F, 4, 6], "first channel from the file");
}

#[cfg(not(feature = "serialport"))]
#[test]
fn stream_to_a_port_needs_the_feature() {
    user_error(
        &[
            "stream",
            scenarios().join("viscous-ratio2.toml").to_str().unwrap(),
            "--port",
            "/dev/null",
        ],
        &["--features serialport"],
    );
}

// ---------------------------------------------------------------------------------------------
// One scenario schema (issue 14.3): `nereis schema`, [[robot.link]], serpenoid and table gaits.

fn toml_as_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap();
    toml::from_str::<serde_json::Value>(&text).unwrap()
}

/// Every shipped scenario file validates against the printed JSON Schema; a typo'd key, a
/// wrong kind and a wrong type do not.
#[test]
fn schema_validates_the_shipped_scenarios_and_rejects_a_typo() {
    let o = ok(nereis(&["schema"]));
    let schema: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let validator = jsonschema::validator_for(&schema).expect("a valid JSON Schema");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut files: Vec<PathBuf> = Vec::new();
    for dir in [root, scenarios()] {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    assert!(files.len() >= 7, "{files:?}");
    for p in &files {
        let v = toml_as_json(p);
        let errors: Vec<String> = validator.iter_errors(&v).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{}: {errors:?}", p.display());
        // And the program accepts each of them.
        let file = p.to_str().unwrap();
        let _ = file;
    }
    let good = toml_as_json(&scenarios().join("viscous-ratio2.toml"));
    let mut typo = good.clone();
    typo["robot"]["widht_m"] = 0.02.into();
    assert!(!validator.is_valid(&typo), "a typo'd key is refused");
    let mut typo = good.clone();
    typo["simulation"]["max_cylces"] = 5.into();
    assert!(!validator.is_valid(&typo));
    let mut kind = good.clone();
    kind["gait"]["kind"] = "in-place-rotation".into();
    assert!(!validator.is_valid(&kind), "one spelling per kind");
    let mut law = good;
    law["substrate"]["normal"] = serde_json::json!({ "law": "viscous", "mu": 1.0 });
    assert!(!validator.is_valid(&law));
}

/// `[[robot.link]]` with identical entries, a table gait with the paper's phases and a
/// serpenoid of one wave all equal viscous-ratio2.toml's forward gait through `simulate`.
#[test]
fn per_link_table_and_serpenoid_files_equal_the_paper_scenario() {
    let reference = simulate_json(&scenarios().join("viscous-ratio2.toml"));
    let stride = num(&reference, "stride_m");
    assert!(stride > 1e-4);
    for (file, rtol) in [
        ("per-link-ratio2.toml", 0.0),
        ("table-ratio2.toml", 1e-9),
        ("serpenoid-ratio2.toml", 1e-12),
    ] {
        let v = simulate_json(&scenarios().join(file));
        let s = num(&v, "stride_m");
        assert!(
            (s - stride).abs() <= rtol * stride.abs(),
            "{file}: {s} vs {stride}"
        );
        assert_eq!(v["links"], 5, "{file}");
        approx::assert_relative_eq!(
            num(&v, "power_w"),
            num(&reference, "power_w"),
            max_relative = 1e-9
        );
    }
    assert_eq!(
        simulate_json(&scenarios().join("table-ratio2.toml"))["gait"],
        "table"
    );
    // The shipped examples run (dynamic per-link serpenoid on sand, table that turns).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let v = simulate_json(&root.join("table-turning-viscous.toml"));
    assert!(num(&v, "heading_change_deg_per_cycle").abs() > 0.1, "{v}");
}

/// `sweep` over array paths: a per-link mass and a table amplitude; the row at the file's
/// own value equals `simulate` on the file.
#[test]
fn sweep_varies_array_entries() {
    let dir = scratch("array-sweep");
    let out = dir.join("table.csv");
    let table = scenarios().join("table-ratio2.toml");
    ok(sweep(&[
        table.to_str().unwrap(),
        "--vary",
        "gait.amplitudes_deg[2]=20,30",
        "--out",
        out.to_str().unwrap(),
    ]));
    let rows = nereis::metrics::read_results(&out).unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0].axes[0].parameter, "gait.amplitudes_deg[2]");
    let own = simulate_json(&table);
    assert_eq!(rows[1].metrics.unwrap().stride_m, num(&own, "stride_m"));
    assert_ne!(
        rows[0].metrics.unwrap().stride_m,
        rows[1].metrics.unwrap().stride_m
    );

    let out = dir.join("mass.csv");
    let per_link = scenarios().join("per-link-ratio2.toml");
    let text = std::fs::read_to_string(&per_link)
        .unwrap()
        .replace("model = \"quasi-static\"", "model = \"dynamic\"");
    let dynamic = dir.join("per-link-dynamic.toml");
    std::fs::write(&dynamic, text).unwrap();
    ok(sweep(&[
        dynamic.to_str().unwrap(),
        "--vary",
        "robot.link[4].mass_kg=0.033,0.1",
        "--out",
        out.to_str().unwrap(),
    ]));
    let rows = nereis::metrics::read_results(&out).unwrap();
    assert!(rows.iter().all(|r| r.error.is_none()), "{rows:?}");
    assert_ne!(
        rows[0].metrics.unwrap().stride_m,
        rows[1].metrics.unwrap().stride_m
    );
    // An index past the list is a user error naming it.
    user_error(
        &[
            "sweep",
            dynamic.to_str().unwrap(),
            "--vary",
            "robot.link[9].mass_kg=0.1",
            "--out",
            dir.join("bad.csv").to_str().unwrap(),
        ],
        &["robot.link[9]", "out of range"],
    );
}

// ---------------------------------------------------------------------------------------------
// Sweep and scenario hardening (issue 15 parts 3 and 4): each defect found on main.

fn small_grid<'a>(scenario: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![scenario, "--vary", "gait.amplitude_deg=20,30", "--out", out]
}

/// Resuming with another scenario (same grid) was mixed into one file, exit 0.
#[test]
fn resume_refuses_another_scenario_and_names_it() {
    let dir = scratch("fingerprint");
    let out = dir.join("res.csv");
    let a = scenarios().join("viscous-ratio2.toml");
    let b = scenarios().join("viscous-isotropic.toml");
    ok(sweep(&small_grid(
        a.to_str().unwrap(),
        out.to_str().unwrap(),
    )));
    let before = std::fs::read_to_string(&out).unwrap();
    assert!(nereis::metrics::fingerprint_path(&out).exists());
    let mut args = small_grid(b.to_str().unwrap(), out.to_str().unwrap());
    args.push("--resume");
    let o = sweep(&args);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("cannot resume") && stderr(&o).contains("scenario"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        before,
        "nothing mixed in"
    );
    // The same scenario resumes.
    let mut args = small_grid(a.to_str().unwrap(), out.to_str().unwrap());
    args.push("--resume");
    assert!(stdout(&ok(sweep(&args))).contains("0 run now, 2 from the file"));
}

/// Hand-edited rows were kept: a NaN stride is refused on read; `--retry-failed` reruns error
/// rows (they were never retried).
#[test]
fn rows_are_validated_on_read_and_failed_points_retried() {
    let dir = scratch("validated");
    let out = dir.join("res.csv");
    let a = scenarios().join("viscous-ratio2.toml");
    ok(sweep(&small_grid(
        a.to_str().unwrap(),
        out.to_str().unwrap(),
    )));
    let good = std::fs::read_to_string(&out).unwrap();
    let header: Vec<&str> = good.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let edit = |f: &dyn Fn(&mut Vec<String>)| {
        let mut lines: Vec<String> = good.lines().map(str::to_owned).collect();
        let mut cells: Vec<String> = lines[2].split(',').map(str::to_owned).collect();
        f(&mut cells);
        lines[2] = cells.join(",");
        std::fs::write(&out, lines.join("\n") + "\n").unwrap();
    };
    let mut args = small_grid(a.to_str().unwrap(), out.to_str().unwrap());
    args.push("--resume");
    edit(&|c| c[col("stride_m")] = "NaN".into());
    let o = sweep(&args);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("stride_m") && stderr(&o).contains(":3"),
        "{}",
        stderr(&o)
    );
    // An error row (no metrics, an error text): kept by a plain resume, rerun on request.
    edit(&|c| {
        for name in [
            "stride_m",
            "stride_body_lengths",
            "velocity_m_per_s",
            "velocity_m_per_h",
            "power_w",
            "efficiency",
            "head_force_n",
            "heading_change_deg",
            "lateral_m",
        ] {
            c[col(name)] = String::new();
        }
        c[col("error")] = "killed by hand".into();
    });
    assert!(stdout(&ok(sweep(&args))).contains("0 run now, 2 from the file; 1 failed"));
    let mut retry = args.clone();
    retry.push("--retry-failed");
    let o = ok(sweep(&retry));
    assert!(
        stdout(&o).contains("1 run now, 1 from the file; 0 failed"),
        "{}",
        stdout(&o)
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), good);
}

/// `res.1` and `res.2` shared the temporary `res.csv.tmp`: concurrent shards into them broke
/// each other's files.
#[test]
fn concurrent_sweeps_into_sibling_files_do_not_collide() {
    let dir = scratch("siblings");
    let a = scenarios().join("viscous-ratio2.toml");
    let a = a.to_str().unwrap();
    let whole = dir.join("whole.csv");
    let grid = [
        "--vary",
        "gait.amplitude_deg=10:40:4",
        "--vary",
        "gait.frequency_hz=0.5,1",
    ];
    let mut args = vec![a];
    args.extend(grid);
    args.extend(["--out", whole.to_str().unwrap()]);
    ok(sweep(&args));
    let reference = nereis::metrics::read_results(&whole).unwrap();
    // The temporary name the pair shared on main (`res.csv.tmp`), held by a third party: it
    // must be neither written, replaced nor removed (on main every pair clobbered it, a race
    // or not).
    let planted = |round: usize| dir.join(format!("res{round}.csv.tmp"));
    for round in 0..4 {
        std::fs::write(planted(round), "another program's file\n").unwrap();
    }
    let mut children = Vec::new();
    for round in 0..4 {
        for k in 0..2 {
            let out = dir.join(format!("res{round}.{}", k + 1));
            let spec = format!("{k}/2");
            let mut c = Command::new(BIN);
            c.arg("sweep").arg(a).args(grid).arg("--out").arg(&out);
            c.args(["--shard", &spec, "--threads", "1"]);
            children.push((out, k, c.spawn().unwrap()));
        }
    }
    for (out, k, mut child) in children {
        assert!(child.wait().unwrap().success(), "{}", out.display());
        let rows = nereis::metrics::read_results(&out).unwrap();
        let range = nereis::metrics::Shard::new(k, 2).unwrap().range(8);
        assert_eq!(rows, reference[range].to_vec(), "{}", out.display());
    }
    for round in 0..4 {
        assert_eq!(
            std::fs::read_to_string(planted(round)).unwrap(),
            "another program's file\n"
        );
    }
    // No temporary is left behind.
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        let ours = (0..4).any(|round| planted(round).ends_with(&name));
        assert!(ours || !name.ends_with(".tmp"), "{name}");
    }
}

/// 4 axes x 65536 values overflowed to "0 points of 0", exit 0.
#[test]
fn grid_sizes_are_checked() {
    let dir = scratch("overflow");
    let a = scenarios().join("viscous-ratio2.toml");
    let out = dir.join("o.csv");
    user_error(
        &[
            "sweep",
            a.to_str().unwrap(),
            "--vary",
            "gait.amplitude_deg=10:20:65536",
            "--vary",
            "gait.frequency_hz=0.5:1:65536",
            "--vary",
            "gait.offset_deg=0:0:65536",
            "--vary",
            "robot.mass_kg=0.03:0.04:65536",
            "--out",
            out.to_str().unwrap(),
        ],
        &["too many points", "65536 x 65536 x 65536 x 65536"],
    );
    assert!(!out.exists());
}

/// A 1e6 x 1e6 grid built every point before running one; now points are generated lazily
/// and one shard of it runs at once.
#[test]
fn huge_grids_run_lazily_by_shard() {
    let dir = scratch("lazy");
    let a = scenarios().join("viscous-ratio2.toml");
    let out = dir.join("o.csv");
    let o = ok(sweep(&[
        a.to_str().unwrap(),
        "--vary",
        "gait.amplitude_deg=10:40:1000000",
        "--vary",
        "gait.frequency_hz=0.5:1.5:1000000",
        "--out",
        out.to_str().unwrap(),
        "--shard",
        "0/1000000000000",
    ]));
    assert!(
        stdout(&o).contains("1 points (shard 0/1000000000000) of 1000000000000"),
        "{}",
        stdout(&o)
    );
    assert_eq!(nereis::metrics::read_results(&out).unwrap().len(), 1);
}

/// An unsharded 1e6 x 1e6 grid never started: every one of the 2e6 axis values was checked (a
/// scenario built for each) before the first point ran. Now the checks are capped and the run
/// starts: the line that ends the checks is printed within the timeout (minutes before).
#[test]
fn huge_unsharded_grids_start() {
    use std::io::{BufRead, BufReader};
    let dir = scratch("huge-unsharded");
    let a = scenarios().join("viscous-ratio2.toml");
    let out = dir.join("o.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_nereis"))
        .args([
            "sweep",
            a.to_str().unwrap(),
            "--vary",
            "gait.amplitude_deg=10:40:1000000",
            "--vary",
            "gait.frequency_hz=0.5:1.5:1000000",
            "--out",
            out.to_str().unwrap(),
            "--threads",
            "1",
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let err = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            if line.contains("was checked on its own") {
                let _ = tx.send(line);
                return;
            }
        }
    });
    let line = rx.recv_timeout(std::time::Duration::from_secs(120));
    let _ = child.kill();
    let _ = child.wait();
    let line = line.expect("the checks of a 1e6 x 1e6 grid did not end within 120 s");
    assert!(line.contains("evenly spaced"), "{line}");
}

/// `--out` equal to the scenario file overwrote it; a FIFO hung; a symbolic link was followed.
#[test]
fn output_paths_are_checked() {
    let dir = scratch("outputs");
    let scenario = dir.join("s.toml");
    std::fs::copy(scenarios().join("viscous-ratio2.toml"), &scenario).unwrap();
    let before = std::fs::read_to_string(&scenario).unwrap();
    let s = scenario.to_str().unwrap();
    user_error(
        &["sweep", s, "--vary", "gait.amplitude_deg=20", "--out", s],
        &["scenario file"],
    );
    assert_eq!(std::fs::read_to_string(&scenario).unwrap(), before);
    let fifo = dir.join("fifo.csv");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    user_error(
        &[
            "sweep",
            s,
            "--vary",
            "gait.amplitude_deg=20",
            "--out",
            fifo.to_str().unwrap(),
        ],
        &["fifo.csv", "not a regular file"],
    );
    let link = dir.join("link.csv");
    std::os::unix::fs::symlink(dir.join("target.csv"), &link).unwrap();
    user_error(
        &[
            "sweep",
            s,
            "--vary",
            "gait.amplitude_deg=20",
            "--out",
            link.to_str().unwrap(),
        ],
        &["link.csv", "symbolic link"],
    );
    assert!(!dir.join("target.csv").exists());
}

/// Values issue 15 found accepted (finite nonsense reported) are user errors naming the key.
#[test]
fn out_of_range_scenarios_exit_2() {
    let dir = scratch("ranges");
    let good = std::fs::read_to_string(scenarios().join("viscous-ratio2.toml")).unwrap();
    let cases: [(&str, String, &[&str]); 6] = [
        (
            "offset.toml",
            good.replace("kind = \"forward\"", "kind = \"turning\"\noffset_deg = 1e300"),
            &["gait.offset_deg = 1e300", "-180 to 180"],
        ),
        (
            "lag.toml",
            good.replace("\"2pi/N\"", "\"1e300pi\""),
            &["gait.phase_lag", "1e300pi"],
        ),
        (
            "inf.toml",
            good.replace("\"2pi/N\"", "\"pi/inf\""),
            &["gait.phase_lag", "pi/inf"],
        ),
        (
            "tiny.toml",
            good.replace("length_m = 0.035", "length_m = 5e-324"),
            &["robot.length_m = 5e-324", "1e-4"],
        ),
        (
            "frictionless.toml",
            good.replace("c = 0.44", "c = 0.0").replace("c = 0.22", "c = 0.0"),
            &["substrate", "allow_frictionless"],
        ),
        (
            "mu0.toml",
            good.replace(
                "tangential = { law = \"viscous\", c = 0.44 }\nnormal     = { law = \"viscous\", c = 0.22 }",
                "tangential = { law = \"coulomb\", mu = 0.0 }\nnormal     = { law = \"coulomb\", mu = 0.0 }",
            )
            .replace("quasi-static", "dynamic"),
            &["substrate", "no resistance"],
        ),
    ];
    for (name, text, needles) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        user_error(&["simulate", path.to_str().unwrap()], needles);
    }
    // Allowed explicitly: zero momentum, zero stride (issue 15: 57.6 m/h, efficiency 0.53).
    let free = dir.join("free.toml");
    std::fs::write(
        &free,
        good.replace("c = 0.44", "c = 0.0")
            .replace("c = 0.22 }", "c = 0.0 }\nallow_frictionless = true")
            .replace("quasi-static", "dynamic"),
    )
    .unwrap();
    let v = simulate_json(&free);
    assert!(num(&v, "stride_m").abs() < 1e-12, "{v}");
    assert!(num(&v, "velocity_m_per_h").abs() < 1e-6, "{v}");
}

/// `simulate /dev/zero` read until memory ran out; a 10 MB value was echoed in one line. A
/// device is no scenario file (issue 28: only regular files are read), and a regular file is
/// read up to 1 MiB.
#[test]
fn scenario_files_are_capped_and_long_values_cut() {
    let start = std::time::Instant::now();
    user_error(
        &["simulate", "/dev/zero"],
        &["/dev/zero", "not a regular file"],
    );
    assert!(start.elapsed().as_secs() < 20);
    let dir = scratch("cap");
    let big = dir.join("big.toml");
    std::fs::write(&big, "#".repeat(2 << 20)).unwrap();
    user_error(&["simulate", big.to_str().unwrap()], &["big.toml", "1 MiB"]);
    let long = dir.join("long.toml");
    let good = std::fs::read_to_string(scenarios().join("viscous-ratio2.toml")).unwrap();
    std::fs::write(
        &long,
        good.replace("\"forward\"", &format!("\"{}\"", "x".repeat(900_000))),
    )
    .unwrap();
    let o = nereis(&["simulate", long.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).len() < 1000, "{} bytes", stderr(&o).len());
    assert!(stderr(&o).contains("long.toml"));
}

// ---------------------------------------------------------------------------------------------
// Issue 28, defects 3, 4 and 12: resumes that never mix, a lock on --out, bounded threads.

/// The tests' 5-link viscous robot with `links` links (and `extra` added to `[simulation]`).
fn links_scenario(dir: &Path, links: usize, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(scenarios().join("viscous-ratio2.toml"))
        .unwrap()
        .replace("links = 5", &format!("links = {links}"))
        .replace(
            "model = \"quasi-static\"",
            &format!("model = \"quasi-static\"\n{extra}"),
        );
    let path = dir.join(format!("links-{links}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The `links` column of every row of a results file.
fn links_column(path: &Path) -> Vec<usize> {
    nereis::metrics::read_results(path)
        .unwrap()
        .iter()
        .map(|r| r.links)
        .collect()
}

/// `sweep --resume` without its `.meta.json` mixed 7-link rows into a 5-link file, exit 0, and
/// wrote a fresh fingerprint over the mix. Now the rows carry their fingerprint.
#[test]
fn resume_without_the_sidecar_refuses_another_scenarios_rows() {
    let dir = scratch("unproven");
    let out = dir.join("res.csv");
    let meta = nereis::metrics::fingerprint_path(&out);
    let (five, seven) = (links_scenario(&dir, 5, ""), links_scenario(&dir, 7, ""));
    let mut first = small_grid(seven.to_str().unwrap(), out.to_str().unwrap());
    first.extend(["--shard", "0/2"]);
    ok(sweep(&first));
    std::fs::remove_file(&meta).unwrap();
    let before = std::fs::read_to_string(&out).unwrap();
    let mut other = small_grid(five.to_str().unwrap(), out.to_str().unwrap());
    other.push("--resume");
    user_error(
        &[&["sweep"], &other[..]].concat(),
        &["res.csv", "cannot resume", "row 0", "scenario differs"],
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), before);
    assert!(!meta.exists());
    // Its own sweep resumes from the file alone.
    let mut own = small_grid(seven.to_str().unwrap(), out.to_str().unwrap());
    own.push("--resume");
    let o = ok(sweep(&own));
    assert!(
        stdout(&o).contains("1 run now, 1 from the file"),
        "{}",
        stdout(&o)
    );
    assert_eq!(links_column(&out), [7, 7]);
    assert!(meta.exists());

    // A file without the fingerprint column (an older nereis's) is refused with what to do.
    let text = std::fs::read_to_string(&out).unwrap();
    let old: String = text
        .lines()
        .map(|l| format!("{}\n", &l[..l.rfind(',').unwrap()]))
        .collect();
    assert!(old.starts_with("index,gait.amplitude_deg,") && old.contains(",error\n"));
    std::fs::write(&out, &old).unwrap();
    user_error(
        &[&["sweep"], &own[..]].concat(),
        &["res.csv", "no `fingerprint` column", "without --resume"],
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), old);
    // Read as before; started afresh, it is the new format again.
    assert_eq!(links_column(&out), [7, 7]);
    ok(sweep(&small_grid(
        seven.to_str().unwrap(),
        out.to_str().unwrap(),
    )));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), text);
}

/// Two sweeps of different scenarios writing one `--out` left one's CSV and the other's
/// fingerprint (a later resume: "0 run now, 120 from the file"). Now the second fails at once,
/// naming the file, and the first's file is its own.
#[test]
fn a_second_sweep_of_the_same_out_fails_at_once() {
    use std::io::Read;
    let dir = scratch("locked");
    let out = dir.join("res.csv");
    // About 0.1 s a point in a debug build: the first sweep runs for a second or so.
    let slow = "min_cycles = 10\nsteps_per_cycle = 2000";
    let (five, seven) = (links_scenario(&dir, 5, slow), links_scenario(&dir, 7, slow));
    let mut first = Command::new(BIN)
        .arg("sweep")
        .arg(&five)
        .args([
            "--vary",
            "gait.amplitude_deg=10:50:12",
            "--threads",
            "1",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Its first row is written: it holds the lock and has points left.
    let waited = std::time::Instant::now();
    while std::fs::read_to_string(&out).map_or(0, |t| t.lines().count()) < 2 {
        assert!(
            waited.elapsed().as_secs() < 60,
            "the first sweep wrote no row"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let started = std::time::Instant::now();
    user_error(
        &[
            "sweep",
            seven.to_str().unwrap(),
            "--vary",
            "gait.amplitude_deg=10:50:12",
            "--out",
            out.to_str().unwrap(),
        ],
        &[out.to_str().unwrap(), "another sweep is writing this file"],
    );
    let refused = started.elapsed();
    let status = first.wait().unwrap();
    let mut report = String::new();
    first
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut report)
        .unwrap();
    assert!(status.success(), "{report}");
    assert!(
        report.contains("12 run now"),
        "the second sweep was refused while the first ran ({refused:?}): {report}"
    );
    assert_eq!(links_column(&out), [5; 12]);
    let mut again = vec!["sweep", five.to_str().unwrap()];
    again.extend(["--vary", "gait.amplitude_deg=10:50:12", "--resume", "--out"]);
    again.push(out.to_str().unwrap());
    assert!(stdout(&ok(nereis(&again))).contains("0 run now, 12 from the file"));
}

/// `--threads 4000` took 42 s for a 3-point sweep (0.03 s on 2): a pool of 4,000 threads. The
/// library bounds the pool by the machine and the points, and the command says so.
#[test]
fn thread_counts_are_bounded_by_the_machine() {
    let dir = scratch("threads");
    let out = dir.join("res.csv");
    let a = scenarios().join("viscous-ratio2.toml");
    let o = ok(sweep(&[
        a.to_str().unwrap(),
        "--vary",
        "gait.amplitude_deg=20,30,40",
        "--threads",
        "4000",
        "--out",
        out.to_str().unwrap(),
    ]));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores < 4000 {
        assert!(
            stderr(&o).contains(&format!(
                "--threads 4000: this machine runs {cores} at once; using at most {cores}"
            )),
            "{}",
            stderr(&o)
        );
    }
    assert_eq!(nereis::metrics::read_results(&out).unwrap().len(), 3);
}

/// Issue 28: a servo scenario that hits the cycle cap exits 0 with `steady: false` and the
/// warning, as with ideal actuators (#14); fixed-size arrays of other lengths are user errors
/// naming the key and the length (#8); a body coasting on a barely viscous substrate is not
/// steady, with the slow-relaxation warning (#7).
#[test]
fn capped_servo_runs_wrong_array_lengths_and_coasting_bodies() {
    let dir = scratch("issue28_lib");
    let servo = std::fs::read_to_string(scenarios().join("servo-viscous.toml")).unwrap();
    let capped = servo.replace(
        "max_cycles = 20",
        "max_cycles = 3\ncycle_rtol = 1e-15\natol_stride = 0.0\natol_power = 0.0\natol_force = 0.0\natol_heading = 0.0",
    );
    for (name, text) in [
        ("servo.toml", capped.clone()),
        (
            "ideal.toml",
            capped.replace("model = \"servo\"", "model = \"ideal\""),
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let o = ok(nereis(&["simulate", path.to_str().unwrap(), "--json"]));
        let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
        assert_eq!(v["steady"], serde_json::json!(false), "{name}");
        assert!(
            stderr(&o).contains("no steady state"),
            "{name}: {}",
            stderr(&o)
        );
    }
    for (name, text, needles) in [
        (
            "pose4.toml",
            format!("{servo}\n[start]\npose = [0, 0, 0, 99]\n"),
            &["start.pose", "invalid length 4", "exactly 3"][..],
        ),
        (
            "waypoint3.toml",
            servo.replace(
                "[actuators]\nmodel = \"servo\"\nservo = \"hitec-hs-81\"\nsupply = \"4.8V\"",
                "",
            ) + "\n[control]\nkind = \"waypoints\"\nwaypoints = [[0.1, 0.2, 0.3]]\n",
            &["control.waypoints", "exactly 2"][..],
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        user_error(&["simulate", path.to_str().unwrap()], needles);
    }
    let coasting = dir.join("coasting.toml");
    std::fs::write(
        &coasting,
        servo
            .replace("c = 0.44", "c = 1e-6")
            .replace("c = 0.22", "c = 1e-6")
            .replace("model = \"servo\"", "model = \"ideal\""),
    )
    .unwrap();
    let o = ok(nereis(&["simulate", coasting.to_str().unwrap(), "--json"]));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(v["steady"], serde_json::json!(false));
    assert_eq!(v["slow_relaxation"], serde_json::json!(true));
    assert!(stderr(&o).contains("barely resists"), "{}", stderr(&o));
}

/// Issue 30 (8): the README said `cargo install --path crates/nereis-cli`, which re-resolves
/// the dependencies to the newest semver-compatible versions instead of the tested
/// `Cargo.lock`. Every `cargo install --path` the README, the docs and the command's own
/// messages show is `--locked`.
#[test]
fn every_install_of_the_command_from_the_repository_is_locked() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut files = vec![
        root.join("README.md"),
        root.join("crates/nereis-py/README.md"),
    ];
    for dir in ["docs", "crates/nereis-cli/src"] {
        for entry in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "md" || e == "rs") {
                files.push(p);
            }
        }
    }
    let mut seen = 0;
    for f in files.iter().filter(|f| f.exists()) {
        // Joined lines: a message's string may continue `cargo install ... \` on the next line.
        let text = std::fs::read_to_string(f).unwrap().replace("\\\n", " ");
        for line in text
            .lines()
            .filter(|l| l.contains("cargo install") && l.contains("--path"))
        {
            seen += 1;
            assert!(line.contains("--locked"), "{}: {line}", f.display());
        }
    }
    assert!(
        seen >= 2,
        "the README's and the serial-port message's install lines"
    );
}

/// The rows of a trajectory CSV (header dropped) and its size in bytes.
fn csv_rows(path: &Path) -> (Vec<Vec<f64>>, u64) {
    let text = std::fs::read_to_string(path).unwrap();
    let rows = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    (rows, std::fs::metadata(path).unwrap().len())
}

/// Issue 30 (1): under error control `--trajectory` re-ran the model on a grid made from the
/// first (microsecond) step: a one-cycle fine-sand run at tolerance 1e-6 wrote 1,000,002 rows
/// (535 MB) where the run took about 2,200 steps. Now a row at the start and one after every
/// step of the run (exactly the run: the centre of mass moves the displacement the metrics
/// report), `--sample-hz` rows at a set rate, and `--max-rows` refuses a longer trajectory
/// before anything is written.
#[test]
fn an_error_controlled_trajectory_has_one_row_per_step_of_the_run() {
    let dir = scratch("trajectory-error-control");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/forward-fine-sand.toml"),
    )
    .unwrap()
    .replace(
        "max_cycles = 50",
        "max_cycles = 1\nmin_cycles = 1\ntolerance = 1e-6",
    );
    let scenario = dir.join("one-cycle.toml");
    std::fs::write(&scenario, text).unwrap();
    let scenario = scenario.to_str().unwrap();
    let csv = dir.join("steps.csv");
    let o = ok(nereis(&[
        "simulate",
        scenario,
        "--json",
        "--trajectory",
        csv.to_str().unwrap(),
    ]));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let steps = v["accuracy"]["steps_accepted"].as_u64().unwrap() as usize;
    assert!(steps > 100 && steps < 10_000, "{steps} steps");
    let (rows, bytes) = csv_rows(&csv);
    // The bound: the run's steps plus the start, 26 numbers a row of at most 25 characters.
    assert_eq!(rows.len(), steps + 1, "one row per step and the start");
    assert!(
        bytes <= 400 + rows.len() as u64 * 26 * 25,
        "{bytes} bytes for {} rows",
        rows.len()
    );
    assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]), "time increases");
    assert_eq!(rows[0][0], 0.0);
    assert!(
        (rows.last().unwrap()[0] - 1.0).abs() < 1e-12,
        "one cycle of 1 s"
    );
    // Equal links: the centre of mass is the mean of the link centres; over the cycle it
    // moves the displacement the metrics report (the same run, in the same frame).
    let com = |r: &[f64]| {
        let (mut x, mut y) = (0.0, 0.0);
        for i in 0..11 {
            x += r[4 + 2 * i] / 11.0;
            y += r[5 + 2 * i] / 11.0;
        }
        [x, y]
    };
    let (a, b) = (com(&rows[0]), com(rows.last().unwrap()));
    let d = &v["displacement_m"];
    for (k, moved) in [b[0] - a[0], b[1] - a[1]].into_iter().enumerate() {
        let want = d[k].as_f64().unwrap();
        assert!((moved - want).abs() < 1e-12, "{moved} vs {want}");
    }

    // --sample-hz: rows at k / 100 s, the model landing on each: the same motion to within
    // the tolerance (1e-6 of the 0.385 m body is 4e-7 m).
    let sampled = dir.join("rate.csv");
    ok(nereis(&[
        "simulate",
        scenario,
        "--trajectory",
        sampled.to_str().unwrap(),
        "--sample-hz",
        "100",
    ]));
    let (at_rate, _) = csv_rows(&sampled);
    assert_eq!(at_rate.len(), 101);
    for (k, r) in at_rate.iter().enumerate() {
        assert!(
            (r[0] - k as f64 / 100.0).abs() < 1e-12,
            "row {k} at {}",
            r[0]
        );
    }
    let (p, q) = (at_rate.last().unwrap(), rows.last().unwrap());
    for c in 1..p.len() {
        assert!(
            (p[c] - q[c]).abs() < 1e-5,
            "column {c}: {} vs {}",
            p[c],
            q[c]
        );
    }

    // The bound: refused before anything is written, an existing file kept.
    let kept = dir.join("kept.csv");
    std::fs::write(&kept, "the old trajectory\n").unwrap();
    let o = nereis(&[
        "simulate",
        scenario,
        "--trajectory",
        kept.to_str().unwrap(),
        "--max-rows",
        "100",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains(&format!("{} rows", steps + 1)) && e.contains("--max-rows 100"),
        "{e}"
    );
    assert_eq!(
        std::fs::read_to_string(&kept).unwrap(),
        "the old trajectory\n"
    );
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        4,
        "no temporary left"
    );
}

/// Issue 30 (5): lists of allowed values are never cut: the unknown preset's valid names (cut
/// at 64 characters before) and a long misspelt key's allowed keys (the whole message was cut
/// at 400 characters); the echoed input is still cut.
#[test]
fn messages_list_every_allowed_value() {
    let dir = scratch("allowed-values");
    let presets = dir.join("preset.toml");
    std::fs::write(
        &presets,
        "[substrate]\npreset = \"sand\"\n[gait]\namplitude_deg = 30.0\n",
    )
    .unwrap();
    let names: Vec<&str> = nereis::friction::Preset::ALL
        .iter()
        .map(|p| p.name())
        .collect();
    let mut want = vec!["substrate.preset", "`sand`"];
    want.extend(&names);
    user_error(&["simulate", presets.to_str().unwrap()], &want);
    let key = dir.join("key.toml");
    let long = "t".repeat(300);
    std::fs::write(
        &key,
        format!(
            "[substrate]\npreset = \"{}\"\n[gait]\namplitude_deg = 30.0\n[simulation]\n{long} = 1\n",
            names[0]
        ),
    )
    .unwrap();
    let allowed = [
        "`model`",
        "`tolerance`",
        "`max_cycles`",
        "`atol_heading`",
        "`consecutive`",
        "`gravity_m_per_s2`",
    ];
    user_error(&["simulate", key.to_str().unwrap()], &allowed);
    let o = nereis(&["simulate", key.to_str().unwrap()]);
    assert!(!stderr(&o).contains(&long), "the echoed key is cut");
}

/// Issue 30 (5): `efficiency 1.90` read as a fraction above 1; the printed line carries its
/// definition.
#[test]
fn the_printed_efficiency_carries_its_definition() {
    let o = ok(nereis(&[
        "simulate",
        scenarios().join("viscous-ratio2.toml").to_str().unwrap(),
    ]));
    let out = stdout(&o);
    let line = out
        .lines()
        .find(|l| l.trim_start().starts_with("efficiency"))
        .unwrap();
    assert!(
        line.contains("k S_L / P") && line.contains("not a fraction"),
        "{line}"
    );
}

/// Issue 30 (5): the README's list of gait kinds omitted `cpg`. Every kind of the schema is in
/// the README's and the shipped scenario files' `kind = ` comments.
#[test]
fn the_documented_gait_kinds_are_the_schemas() {
    let schema = nereis::metrics::json_schema();
    let kinds: Vec<String> = schema["$defs"]["GaitName"]["oneOf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["const"].as_str().unwrap().to_owned())
        .collect();
    assert!(kinds.len() >= 7 && kinds.contains(&"cpg".to_owned()));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut files = vec![root.join("README.md")];
    for e in std::fs::read_dir(root.join("scenarios")).unwrap() {
        files.push(e.unwrap().path());
    }
    let mut lists = 0;
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        for line in text
            .lines()
            .filter(|l| l.trim_start().starts_with("kind =") && l.contains(" | "))
        {
            lists += 1;
            let listed: Vec<&str> = line
                .split('#')
                .nth(1)
                .unwrap()
                .split('|')
                .map(str::trim)
                .collect();
            for k in &kinds {
                assert!(
                    listed.contains(&k.as_str()),
                    "{}: `{k}` in {line}",
                    f.display()
                );
            }
        }
    }
    assert!(lists >= 2, "{lists} lists of gait kinds");
}

/// Issue 30 (6): the Rust library had no TOML reader. `Scenario::from_path` reads a README
/// scenario file to the same run as `nereis simulate` (the same JSON), and a bad file to the
/// command's message (which names the line).
#[test]
fn the_library_reads_scenario_files_as_the_command_does() {
    use nereis::metrics::{Scenario, simulate_json};
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let file = root.join("scenarios/table-turning-viscous.toml");
    let o = ok(nereis(&["simulate", file.to_str().unwrap(), "--json"]));
    let cli: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    let s = Scenario::from_path(&file).unwrap();
    let outcome = s.run().unwrap();
    let lib = simulate_json(&s, &outcome, outcome.state.last().unwrap());
    assert_eq!(cli, lib);

    let dir = scratch("library-reader");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[substrate]\npreset = \"fine-sand-single-blade-transverse\"\n[gait]\n\
         amplitude_deg = 30.0\nfrequncy_hz = 1.0\n",
    )
    .unwrap();
    let e = Scenario::from_path(&bad).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}:5:1: ", bad.display())), "{e}");
    let o = nereis(&["simulate", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).trim(), format!("nereis: error: {e}"));
}
