//! `[control]` and `[gait] kind = "cpg"` of the scenario: parsing, defaults, typed errors.

use nereis_metrics::{ControlKind, GaitName, MetricsError, Scenario, TurnSenseName};

fn parse(json: &str) -> Result<Scenario, String> {
    serde_json::from_str::<Scenario>(json).map_err(|e| e.to_string())
}

const BASE: &str = r#""substrate": {"preset": "fine-sand-single-blade-transverse"}"#;

#[test]
fn a_waypoint_scenario_parses_with_defaults_and_round_trips() {
    let s = parse(&format!(
        r#"{{ {BASE}, "gait": {{"kind": "forward", "amplitude_deg": 30}},
             "control": {{"kind": "waypoints", "waypoints": [[0.5, 0], [0.5, 0.5]]}} }}"#
    ))
    .unwrap();
    s.validate().unwrap();
    let c = s.control.as_ref().unwrap();
    assert_eq!(c.kind, ControlKind::Waypoints);
    assert_eq!(c.waypoints, vec![[0.5, 0.0], [0.5, 0.5]]);
    assert_eq!((c.kp, c.ki, c.rate_hz), (1.0, 0.2, 50.0));
    assert_eq!(
        (c.arrival_radius_m, c.max_offset_deg, c.max_time_s),
        (0.05, 15.0, 120.0)
    );
    assert_eq!(c.turn_sense, None);
    let text = serde_json::to_string(&s).unwrap();
    assert_eq!(parse(&text).unwrap(), s);
    let given = parse(&format!(
        r#"{{ {BASE}, "gait": {{"kind": "forward", "amplitude_deg": 30}},
             "control": {{"kind": "heading", "target_heading_deg": 0,
                          "turn_sense": "counter-clockwise"}} }}"#
    ))
    .unwrap();
    assert_eq!(
        given.control.unwrap().turn_sense,
        Some(TurnSenseName::CounterClockwise)
    );
}

#[test]
fn a_cpg_gait_parses_and_needs_a_control_section() {
    let with = parse(&format!(
        r#"{{ {BASE}, "gait": {{"kind": "cpg", "amplitude_deg": 30, "phase_lag": "2pi/N",
               "cpg": {{"coupling_per_s": 10, "blend_s": 2}}}},
             "control": {{"kind": "heading", "target_heading_deg": 45}} }}"#
    ))
    .unwrap();
    with.validate().unwrap();
    assert_eq!(with.gait.kind, GaitName::Cpg);
    assert_eq!(with.gait.cpg.coupling_per_s, 10.0);
    assert_eq!(with.gait.cpg.blend_s, Some(2.0));
    assert_eq!(with.gait.cpg.amplitude_gain_per_s, 20.0);
    let text = serde_json::to_string(&with).unwrap();
    assert_eq!(parse(&text).unwrap(), with);
    let without = parse(&format!(
        r#"{{ {BASE}, "gait": {{"kind": "cpg", "amplitude_deg": 30}} }}"#
    ))
    .unwrap();
    let e = without.validate().unwrap_err();
    assert!(
        matches!(&e, MetricsError::Conflict { key, .. } if key == "gait.kind"),
        "{e}"
    );
    assert!(e.to_string().contains("[control]"), "{e}");
    // Open loop, the CPG has no steady-state cycles.
    assert!(without.gait.trajectory(11).is_err());
    // [gait.cpg] belongs to kind cpg only.
    let e = parse(&format!(
        r#"{{ {BASE}, "gait": {{"kind": "forward", "amplitude_deg": 30, "cpg": {{}}}} }}"#
    ))
    .unwrap_err();
    assert!(e.contains("gait.cpg: not a parameter"), "{e}");
}

#[test]
fn bad_control_settings_are_typed_errors_naming_the_key() {
    for (control, key) in [
        (r#"{"kind": "heading"}"#, "control.target_heading_deg"),
        (r#"{"kind": "waypoints"}"#, "control.waypoints"),
        (
            r#"{"kind": "waypoints", "waypoints": [[1, 2]], "target_heading_deg": 3}"#,
            "control.target_heading_deg",
        ),
        (
            r#"{"kind": "heading", "target_heading_deg": 0, "waypoints": [[1, 2]]}"#,
            "control.waypoints",
        ),
        (
            r#"{"target_heading_deg": 0, "rate_hz": 0}"#,
            "control.rate_hz",
        ),
        // Below one tick in the whole run (issue 28): 1e-300 Hz, and 0.9 ticks in 90 s.
        (
            r#"{"target_heading_deg": 0, "rate_hz": 1e-300}"#,
            "control.rate_hz",
        ),
        (
            r#"{"target_heading_deg": 0, "rate_hz": 0.01, "max_time_s": 90}"#,
            "control.rate_hz",
        ),
        (
            r#"{"target_heading_deg": 0, "max_offset_deg": 120}"#,
            "control.max_offset_deg",
        ),
        (r#"{"target_heading_deg": 0, "kp": -1}"#, "control.kp"),
        (
            r#"{"target_heading_deg": 0, "arrival_radius_m": 0}"#,
            "control.arrival_radius_m",
        ),
        (
            r#"{"target_heading_deg": 0, "max_time_s": 1e9}"#,
            "control.max_time_s",
        ),
        (
            r#"{"kind": "waypoints", "waypoints": [[1, 1e9]]}"#,
            "control.waypoints[0].y",
        ),
    ] {
        let s = parse(&format!(
            r#"{{ {BASE}, "gait": {{"amplitude_deg": 30}}, "control": {control} }}"#
        ))
        .unwrap();
        let e = s.validate().unwrap_err();
        let named = match &e {
            MetricsError::OutOfRange { key: k, .. } | MetricsError::Conflict { key: k, .. } => {
                k.clone()
            }
            other => panic!("{control}: unexpected {other}"),
        };
        assert_eq!(named, key, "{control}: {e}");
    }
    // Unknown keys are refused.
    let e = parse(&format!(
        r#"{{ {BASE}, "gait": {{"amplitude_deg": 30}}, "control": {{"gain": 1}} }}"#
    ))
    .unwrap_err();
    assert!(e.contains("unknown field `gain`"), "{e}");
}

#[test]
fn a_rate_of_one_tick_per_run_is_the_least_allowed() {
    let at = |rate: f64, time: f64| {
        parse(&format!(
            r#"{{ {BASE}, "gait": {{"amplitude_deg": 30}}, "control": {{"target_heading_deg": 0, "rate_hz": {rate}, "max_time_s": {time}}} }}"#
        ))
        .unwrap()
        .validate()
    };
    // 0.5 Hz for 2 s: one tick, the boundary; 0.4 Hz: 0.8 of a tick.
    at(0.5, 2.0).unwrap();
    let e = at(0.4, 2.0).unwrap_err().to_string();
    assert!(e.contains("control.rate_hz") && e.contains("0.5 Hz"), "{e}");
}

/// Issue 28 (#8): every fixed-size array of the schema refuses another length, from TOML as
/// from JSON (serde's `[T; N]` leaves the rest of the array to the format, and toml did not
/// check it), with the length expected.
#[test]
fn fixed_size_arrays_refuse_other_lengths_from_toml_and_json() {
    let toml_of = |body: &str| {
        toml::from_str::<Scenario>(&format!(
            "[substrate]\npreset = \"fine-sand-single-blade-transverse\"\n[gait]\namplitude_deg = 30\n{body}"
        ))
        .map_err(|e| e.to_string())
    };
    let huge = format!(
        "[{}]",
        std::iter::repeat_n("0", 100_000)
            .collect::<Vec<_>>()
            .join(",")
    );
    let waypoints =
        |points: &str| format!("[control]\nkind = \"waypoints\"\nwaypoints = {points}\n");
    for (body, expected) in [
        ("[start]\npose = [0, 0, 0, 99]\n".to_owned(), "exactly 3"),
        (format!("[start]\npose = {huge}\n"), "exactly 3"),
        ("[start]\npose = [0, 0]\n".to_owned(), "exactly 3"),
        (waypoints("[[0.1, 0.2, 0.3]]"), "exactly 2"),
        (waypoints("[[0.5, 0.0], [0.1]]"), "exactly 2"),
    ] {
        let e = toml_of(&body).unwrap_err();
        assert!(e.contains("invalid length") && e.contains(expected), "{e}");
    }
    // The JSON reader refuses them too, with the same words.
    for (json, expected) in [
        (r#""start": {"pose": [0, 0, 0, 99]}"#, "exactly 3"),
        (
            r#""control": {"kind": "waypoints", "waypoints": [[0.1, 0.2, 0.3]]}"#,
            "exactly 2",
        ),
    ] {
        let e = parse(&format!(
            r#"{{ {BASE}, "gait": {{"amplitude_deg": 30}}, {json} }}"#
        ))
        .unwrap_err();
        assert!(e.contains("invalid length") && e.contains(expected), "{e}");
    }
    // The right lengths still read.
    let s = toml_of(&format!(
        "[start]\npose = [0.1, 0.2, 0.3]\n{}",
        waypoints("[[0.5, 0.0], [0.5, 0.5]]")
    ))
    .unwrap();
    assert_eq!(s.start.pose, [0.1, 0.2, 0.3]);
    assert_eq!(s.control.unwrap().waypoints, vec![[0.5, 0.0], [0.5, 0.5]]);
}
