//! `nereis simulate --verify` and the `accuracy` object of `--json`, against the built binary.
//!
//! What makes these tests able to fail: a deliberately coarse fixed step (4 steps per cycle on
//! a viscous 5-link robot) must be reported as far off (and flagged as coarser than the laws'
//! choice), error control at 1e-6 must be reported within 0.3 % (or the metric's absolute floor), and the reported difference
//! must be the tighter run's value minus this run's, for a tighter run that is an independent
//! simulation with 10x the steps.

use std::path::PathBuf;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_nereis");

fn scenario(name: &str, simulation: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("verify");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(
        &path,
        format!(
            "[robot]\nlinks = 5\n\n[substrate]\ntangential = {{ law = \"viscous\", c = 0.44 }}\n\
             normal = {{ law = \"viscous\", c = 0.22 }}\n\n[gait]\nkind = \"forward\"\n\
             amplitude_deg = 30.0\n\n[simulation]\nmax_cycles = 30\n{simulation}\n"
        ),
    )
    .unwrap();
    path
}

fn simulate(path: &PathBuf, args: &[&str]) -> (serde_json::Value, String) {
    let out = Command::new(BIN)
        .arg("simulate")
        .arg(path)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let value = serde_json::from_str(stdout.trim()).unwrap_or(serde_json::Value::Null);
    (value, String::from_utf8(out.stderr).unwrap())
}

/// The largest reported difference of a `simulate --json --verify` object in units of issue
/// 13's allowance: 0.3 % of the reference value, or the metric's absolute floor (model page §8:
/// 1e-5 body lengths, 1e-4 rad, 1e-6 W, 1e-6 N) when that is larger: the criterion of the
/// sampled grid test (`nereis_metrics::MetricDifferences::worst_ratio`). The body length is the
/// run's stride over its stride in body lengths.
fn worst_ratio(run: &serde_json::Value) -> f64 {
    let num = |v: &serde_json::Value, key: &str| {
        v[key]
            .as_f64()
            .unwrap_or_else(|| panic!("no number at {key}: {v}"))
    };
    let body_length = num(run, "stride_m") / num(run, "stride_body_lengths");
    assert!(
        body_length.is_finite() && body_length > 0.0,
        "{body_length}"
    );
    let len = 1e-5 * body_length;
    let d = &run["verify"]["differences"];
    let r = &run["verify"]["reference"];
    [
        (num(d, "stride_m"), num(r, "stride_m"), len),
        (num(d, "lateral_m"), num(r, "lateral_m_per_cycle"), len),
        (num(d, "power_w"), num(r, "power_w"), 1e-6),
        (num(d, "head_force_n"), num(r, "head_force_n"), 1e-6),
        (
            num(d, "heading_change_rad"),
            num(r, "heading_change_deg_per_cycle").to_radians(),
            1e-4,
        ),
    ]
    .into_iter()
    .map(|(diff, reference, floor): (f64, f64, f64)| {
        diff.abs() / (3e-3 * reference.abs()).max(floor)
    })
    .fold(0.0, f64::max)
}

#[test]
fn verify_reports_error_control_within_and_a_coarse_step_outside_the_tolerance() {
    // Error control at 1e-6: every metric within 0.3 % (or its floor) of the 10x tighter run.
    let (good, _) = simulate(
        &scenario("tolerance.toml", "tolerance = 1e-6"),
        &["--json", "--verify"],
    );
    let v = &good["verify"];
    assert_eq!(v["factor"], 10.0);
    assert_eq!(v["steady"], true);
    let ratio = worst_ratio(&good);
    assert!(
        ratio <= 1.0,
        "tolerance 1e-6 reported {ratio:.2} x the allowance"
    );
    // The command reports the same ratio (issue 27: a metric near zero is measured against its
    // floor, so `max_error` alone could read a sub-micrometre lateral difference as 10 %).
    let reported = v["allowance_ratio"].as_f64().unwrap();
    approx::assert_relative_eq!(reported, ratio, max_relative = 1e-12);
    let per_metric = &v["allowance_ratios"];
    for key in ["stride", "lateral", "power", "head_force", "heading_change"] {
        let r = per_metric[key].as_f64().unwrap();
        assert!(r <= reported, "{key}: {r} above the worst {reported}");
    }
    assert_eq!(good["accuracy"]["tolerance"], 1e-6);
    assert_eq!(v["accuracy"]["tolerance"], 1e-7);
    let steps = good["accuracy"]["steps_accepted"].as_u64().unwrap();
    let ref_steps = v["accuracy"]["steps_accepted"].as_u64().unwrap();
    assert!(
        steps > 0 && ref_steps > steps,
        "{steps} vs {ref_steps} steps"
    );

    // Four fixed steps per cycle: far off, and flagged as coarser than the laws' choice.
    let (bad, stderr) = simulate(
        &scenario("coarse.toml", "steps_per_cycle = 4"),
        &["--json", "--verify"],
    );
    let ratio = worst_ratio(&bad);
    assert!(
        ratio > 1.0,
        "4 steps per cycle reported only {ratio:.2} x the allowance"
    );
    approx::assert_relative_eq!(
        bad["verify"]["allowance_ratio"].as_f64().unwrap(),
        ratio,
        max_relative = 1e-12
    );
    assert_eq!(bad["coarse_fixed_step"], true);
    assert!(stderr.contains("coarser"), "{stderr}");
}

#[test]
fn verify_of_the_fixed_step_default_reruns_at_ten_times_the_steps() {
    let (run, _) = simulate(&scenario("default.toml", ""), &["--json", "--verify"]);
    let v = &run["verify"];
    // The reported difference is the tighter run's stride minus this run's.
    let stride = run["stride_m"].as_f64().unwrap();
    let reference = v["reference"]["stride_m"].as_f64().unwrap();
    let diff = v["differences"]["stride_m"].as_f64().unwrap();
    approx::assert_relative_eq!(diff, reference - stride, epsilon = 1e-15);
    let steps = run["accuracy"]["steps_accepted"].as_u64().unwrap();
    let ref_steps = v["accuracy"]["steps_accepted"].as_u64().unwrap();
    assert_eq!(ref_steps, 10 * steps, "fixed steps: exactly 10x as many");
    assert_eq!(run["coarse_fixed_step"], false);
    assert!(v["max_error"].as_f64().unwrap().is_finite());
}

#[test]
fn verify_prints_a_line_in_text_mode() {
    let out = Command::new(BIN)
        .arg("simulate")
        .arg(scenario("text.toml", ""))
        .arg("--verify")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("verified against 10x tighter accuracy") && text.contains("of its allowance"),
        "{text}"
    );
}
