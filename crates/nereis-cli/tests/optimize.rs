//! `nereis optimize` and `nereis identify` end to end: the built binary on scenario files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nereis::metrics::{GaitSpec, Law, ModelKind, Scenario};
use nereis_optimize::{FitOptions, sample_tracks};

const BIN: &str = env!("CARGO_BIN_EXE_nereis");

fn scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/viscous-ratio2.toml")
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("optimize")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn nereis(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run nereis")
}

fn json(o: &Output) -> serde_json::Value {
    assert!(
        o.status.success(),
        "exit {:?}: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("one JSON object")
}

/// The library's scenario of tests/scenarios/viscous-ratio2.toml, written out independently.
fn library_scenario(amplitude_deg: f64) -> Scenario {
    let mut s = Scenario::new(
        Law::Viscous {
            c_t: 0.44,
            c_n: 0.22,
        },
        GaitSpec {
            amplitude_deg,
            ..GaitSpec::default()
        },
    );
    s.robot.links = 5;
    s.simulation.model = ModelKind::QuasiStatic;
    s.simulation.max_cycles = 10;
    s
}

/// The efficiency falls with A on the viscous law (model page §6 item 2), so the optimum over
/// [10, 50] deg is at 10 deg; its efficiency is the library's at that amplitude, and the
/// search beats (to 0.5 %) every point of an 81-point grid run through the library.
#[test]
fn optimize_json_reports_the_grid_optimum() {
    let s = scenario();
    let o = nereis(&[
        "optimize",
        s.to_str().unwrap(),
        "--objective",
        "efficiency",
        "--vary",
        "gait.amplitude_deg=10:50",
        "--evaluations",
        "40",
        "--json",
    ]);
    let v = json(&o);
    let a = v["best"]["gait.amplitude_deg"].as_f64().unwrap();
    let objective = v["objective"].as_f64().unwrap();
    assert!(v["evaluations"].as_u64().unwrap() <= 40);
    let grid = (0..81)
        .map(|i| {
            let m = library_scenario(10.0 + 0.5 * i as f64).run().unwrap();
            m.steady_metrics().unwrap().efficiency.abs()
        })
        .fold(0.0, f64::max);
    assert!(objective >= grid * (1.0 - 0.005), "{objective} vs {grid}");
    assert!(a < 11.0, "{a}");
    let at = library_scenario(a).run().unwrap();
    let eta = at.steady_metrics().unwrap().efficiency;
    approx::assert_relative_eq!(objective, eta.abs(), max_relative = 1e-9);
    approx::assert_relative_eq!(
        v["metrics"]["efficiency"].as_f64().unwrap(),
        eta,
        max_relative = 1e-9
    );
    assert!(v["metrics"]["power_w"].as_f64().unwrap() > 0.0);
}

/// Varying the tangential coefficient over [0.11, 0.44] kg/s (c_N = 0.22) crosses from
/// eel-like (backward, `S_L < 0`, below 0.22) to polychaete-like travel; at A = 30 deg the
/// eel-like end is the faster either way (model page §6 item 2). The speed objective is the
/// velocity along `--direction`: by default (with the wave) the search returns a forward
/// gait at the top of the box, with `--direction against-wave` a backward one at the bottom;
/// in both the objective is the velocity along the asked direction, as the library measures
/// it at the returned point.
#[test]
fn optimize_speed_follows_the_direction() {
    let s = scenario();
    let search = |extra: &[&str]| {
        let mut a = vec![
            "optimize",
            s.to_str().unwrap(),
            "--objective",
            "speed",
            "--vary",
            "substrate.tangential.c=0.11:0.44",
            "--evaluations",
            "20",
            "--json",
        ];
        a.extend(extra);
        json(&nereis(&a))
    };
    let velocity = |c_t: f64| {
        let mut sc = library_scenario(30.0);
        sc.substrate = Law::Viscous { c_t, c_n: 0.22 }.into();
        sc.run()
            .unwrap()
            .steady_metrics()
            .unwrap()
            .velocity_m_per_s()
    };
    // The box: the fastest travel either way is backwards.
    assert!(-velocity(0.11) > velocity(0.44) && velocity(0.44) > 0.0);
    for (extra, sign, end) in [
        (&[][..], 1.0, 0.44),
        (&["--direction", "with-wave"][..], 1.0, 0.44),
        (&["--direction", "against-wave"][..], -1.0, 0.11),
    ] {
        let v = search(extra);
        let c_t = v["best"]["substrate.tangential.c"].as_f64().unwrap();
        let objective = v["objective"].as_f64().unwrap();
        let name = if sign > 0.0 {
            "with-wave"
        } else {
            "against-wave"
        };
        assert_eq!(v["direction"], name, "{extra:?}");
        let at = velocity(c_t);
        assert!(sign * at > 0.0, "{extra:?}: {at} m/s at c_T = {c_t}");
        approx::assert_relative_eq!(objective, sign * at, max_relative = 1e-9);
        approx::assert_relative_eq!(
            v["metrics"]["velocity_m_per_s"].as_f64().unwrap(),
            at,
            max_relative = 1e-9
        );
        assert!(
            (c_t - end).abs() < 0.01,
            "{extra:?}: c_T = {c_t}, expected near {end}"
        );
    }
}

#[test]
fn optimize_history_resumes_to_the_same_answer() {
    let dir = scratch("resume");
    let history = dir.join("h.csv");
    let args = |resume: bool| {
        let mut a = vec![
            "optimize".to_owned(),
            scenario().display().to_string(),
            "--objective".into(),
            "speed".into(),
            "--vary".into(),
            "gait.amplitude_deg=10:50".into(),
            "--vary".into(),
            "gait.frequency_hz=0.5:1.5".into(),
            "--constraint".into(),
            "power_w<=0.01".into(),
            "--seed".into(),
            "5".into(),
            "--evaluations".into(),
            "40".into(),
            "--json".into(),
            "--history".into(),
            history.display().to_string(),
        ];
        if resume {
            a.push("--resume".into());
        }
        a
    };
    let run = |resume: bool| {
        let a = args(resume);
        json(&nereis(&a.iter().map(String::as_str).collect::<Vec<_>>()))
    };
    let first = run(false);
    assert!(first["metrics"]["power_w"].as_f64().unwrap() <= 0.01);
    let text = std::fs::read_to_string(&history).unwrap();
    assert!(text.starts_with("evaluation,stage,gait.amplitude_deg,gait.frequency_hz,objective,"));
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&history, lines[..lines.len() / 2].join("\n") + "\n").unwrap();
    let resumed = run(true);
    assert_eq!(first["best"], resumed["best"]);
    assert_eq!(first["objective"], resumed["objective"]);
}

#[test]
fn optimize_rejects_bad_arguments_with_status_2() {
    let s = scenario();
    let s = s.to_str().unwrap();
    for (args, needle) in [
        (
            vec![
                "--objective",
                "fastest",
                "--vary",
                "gait.amplitude_deg=10:50",
            ],
            "cost-of-transport",
        ),
        (
            vec!["--objective", "speed", "--vary", "gait.amplitude_deg=50:10"],
            "min",
        ),
        (
            vec![
                "--objective",
                "speed",
                "--vary",
                "gait.amplitude_deg=10:50",
                "--constraint",
                "warp<=1",
            ],
            "power_w",
        ),
        (
            vec!["--objective", "speed", "--vary", "gait.kind=1:2"],
            "gait.kind",
        ),
        (
            vec![
                "--objective",
                "speed",
                "--vary",
                "gait.amplitude_deg=10:50",
                "--direction",
                "backwards",
            ],
            "against-wave",
        ),
    ] {
        let mut a = vec!["optimize", s];
        a.extend(args);
        let o = nereis(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "{a:?}: {e}");
    }
}

/// Synthetic run made by the library with c_T = 0.44 kg/s (three markers at 25 frames/s for
/// 5 s); the file starts from 0.3: the positions fit recovers 0.44 to 1e-6 (zero noise) and
/// writes one residual row per marker coordinate per frame; the metrics fit does as well.
#[test]
fn identify_recovers_the_tangential_coefficient_of_a_synthetic_run() {
    let dir = scratch("identify");
    let mut csv = String::from("time_s,link,x_m,y_m\n");
    let mut s = library_scenario(30.0);
    s.simulation.tolerance = FitOptions::default().tolerance;
    let times: Vec<f64> = (0..=125).map(|k| k as f64 / 25.0).collect();
    let tracks = sample_tracks(&s, &[0, 2, 4], &times).unwrap();
    for k in 0..tracks.times.len() {
        for (m, link) in tracks.links.iter().enumerate() {
            let p = tracks.xy[m][k];
            csv.push_str(&format!("{},{link},{},{}\n", tracks.times[k], p[0], p[1]));
        }
    }
    std::fs::write(dir.join("run.csv"), csv).unwrap();
    std::fs::copy(scenario(), dir.join("run.toml")).unwrap();
    let runs = r#"
[[fit]]
key = "substrate.tangential.c"
initial = 0.3
[[run]]
name = "A30"
scenario = "run.toml"
markers = "run.csv"
"#;
    std::fs::write(dir.join("runs.toml"), runs).unwrap();
    let residuals = dir.join("residuals.csv");
    let o = nereis(&[
        "identify",
        dir.join("runs.toml").to_str().unwrap(),
        "--json",
        "--residuals",
        residuals.to_str().unwrap(),
    ]);
    let v = json(&o);
    let p = &v["parameters"][0];
    assert_eq!(p["key"], "substrate.tangential.c");
    approx::assert_relative_eq!(p["estimate"].as_f64().unwrap(), 0.44, max_relative = 1e-6);
    assert_eq!(v["residual_kind"], "positions");
    // 126 frames x 3 markers x 2 coordinates; 1 parameter and 3 for the camera frame.
    assert_eq!(v["residuals"].as_array().unwrap().len(), 126 * 3 * 2);
    assert_eq!(v["dof"], 126 * 3 * 2 - 1 - 3);
    assert_eq!(v["residuals"][3]["link"], 2);
    assert_eq!(v["residuals"][3]["coordinate"], "y");
    assert_eq!(v["frames"].as_array().unwrap().len(), 1);
    let table = std::fs::read_to_string(&residuals).unwrap();
    assert!(
        table.starts_with("run,link,time_s,coordinate,measured_m,fitted_m,residual_m\nA30,0,0,x,")
    );
    assert_eq!(table.lines().count(), 1 + 126 * 3 * 2);

    std::fs::write(
        dir.join("metrics.toml"),
        format!("residuals = \"metrics\"\nskip_cycles = 1\nmetrics = [\"stride\", \"lateral\", \"heading\"]\n{runs}"),
    )
    .unwrap();
    let v = json(&nereis(&[
        "identify",
        dir.join("metrics.toml").to_str().unwrap(),
        "--json",
    ]));
    approx::assert_relative_eq!(
        v["parameters"][0]["estimate"].as_f64().unwrap(),
        0.44,
        max_relative = 1e-6
    );
    // Cycles 1 and 3 of 5, three metrics.
    assert_eq!(v["residuals"].as_array().unwrap().len(), 6);
    assert_eq!(v["residuals"][2]["metric"], "heading");

    std::fs::write(dir.join("bad.toml"), "[[fit]]\nkey = \"x\"\n").unwrap();
    let o = nereis(&["identify", dir.join("bad.toml").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::write(
        dir.join("bad-kind.toml"),
        format!("residuals = \"pixels\"\n{runs}"),
    )
    .unwrap();
    let o = nereis(&["identify", dir.join("bad-kind.toml").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("positions"));
}
