//! The scenario schema: start heading, per-link robots, serpenoid and table gaits against the
//! paper's gaits, validation bounds, the frictionless case.

use approx::assert_relative_eq;
use gaits::{GaitKind, PaperGait, ShapeTrajectory};
use nereis_metrics::{
    CycleMetrics, GaitName, GaitSpec, LinkSpec, MetricsError, ModelKind, Robot, Scenario,
    Substrate, Travel,
};
use std::f64::consts::{PI, TAU};

fn steady(s: &Scenario) -> CycleMetrics {
    *s.run().unwrap().steady_metrics().unwrap()
}

fn viscous_qs(links: usize, gait: GaitSpec) -> Scenario {
    let mut s = Scenario::new(Substrate::viscous(0.44, 0.22), gait);
    s.robot.links = links;
    s.simulation.model = ModelKind::QuasiStatic;
    s
}

/// model page §8's body axis at the default start (`heading = "mean-axis"`, pose 0): the
/// forward gait moves along +x. Measured: 0.22 deg (viscous c_T = 2 c_N) and 0.21 deg (fine
/// sand) off +x at the steady cycle; bound 0.5 deg. With the central link placed instead, the
/// same runs move at 36.2 and 31.6 deg to x (the defect this fixes).
#[test]
fn default_start_crawls_along_plus_x() {
    for sub in [
        Substrate::viscous(0.44, 0.22),
        Substrate::preset("fine-sand-single-blade-transverse"),
    ] {
        let s = Scenario::new(sub.clone(), GaitSpec::default());
        let m = steady(&s);
        let angle = m.displacement_m[1].atan2(m.displacement_m[0]).to_degrees();
        println!("{}: direction of motion {angle} deg", sub.label());
        assert!(angle.abs() < 0.5, "{}: {angle} deg", sub.label());
        // build() then run_to_steady places the body the same way.
        let (mut model, wave) = s.build().unwrap();
        let st =
            nereis_metrics::run_to_steady(model.as_mut(), wave, &s.simulation.steady()).unwrap();
        let d = st.steady_metrics().unwrap().displacement_m;
        assert_relative_eq!(
            d[0],
            m.displacement_m[0],
            epsilon = 1e-9,
            max_relative = 1e-9
        );
        assert_relative_eq!(
            d[1],
            m.displacement_m[1],
            epsilon = 1e-9,
            max_relative = 1e-9
        );
        let mut central = s.clone();
        central.start.heading = nereis_metrics::Heading::CentralLink;
        let c = steady(&central);
        let angle = c.displacement_m[1].atan2(c.displacement_m[0]).to_degrees();
        println!("{}: central-link start {angle} deg", sub.label());
        assert!(angle.abs() > 10.0);
    }
}

/// `[[robot.link]]` with identical entries is the `[robot]` robot: the same chain, so the same
/// numbers to rounding.
#[test]
fn identical_per_link_entries_equal_the_uniform_robot() {
    let uniform = viscous_qs(5, GaitSpec::default());
    let mut listed = uniform.clone();
    listed.robot = Robot::per_link(vec![LinkSpec::plate(0.035, 0.022, 0.033); 5]);
    assert_eq!(listed.robot.links, 5);
    let (a, b) = (steady(&uniform), steady(&listed));
    assert_relative_eq!(a.stride_m, b.stride_m, epsilon = 1e-15);
    assert_relative_eq!(a.power_w, b.power_w, max_relative = 1e-12);
    // The TOML-like JSON form parses into the per-link robot and round-trips.
    let json = serde_json::to_value(&listed).unwrap();
    assert!(json["robot"]["link"].as_array().unwrap().len() == 5);
    assert!(json["robot"].get("links").is_none());
    let back: Scenario = serde_json::from_value(json).unwrap();
    assert_eq!(back, listed);
    // Heavier links at the head change the run (the list is used, not ignored).
    let mut heavy = listed.clone();
    heavy.robot.link[4].mass_kg = 0.1;
    heavy.simulation.model = ModelKind::Dynamic;
    let mut light = listed.clone();
    light.simulation.model = ModelKind::Dynamic;
    assert!((steady(&heavy).stride_m - steady(&light).stride_m).abs() > 1e-6);
    // A per-link substrate override: isotropic viscous on every link gives no stride.
    let mut iso = listed.clone();
    for l in &mut iso.robot.link {
        l.substrate = Some(Substrate::viscous(0.3, 0.3));
    }
    assert!(steady(&iso).stride_m.abs() < 1e-12);
}

/// A table with `c_i = (N - i) phi_lag`, `A_i = A`, `d_i = 0` is (6): the same joint angles at
/// every time, and the same run.
#[test]
fn table_with_the_paper_phases_is_the_forward_gait() {
    let n = 7;
    let lag = TAU / n as f64;
    let phases: Vec<f64> = (1..n).map(|i| (n - i) as f64 * lag).collect();
    let table = GaitSpec::table(1.0, vec![30.0; n - 1], phases, vec![0.0; n - 1]);
    let paper = PaperGait::forward_deg(n, 30.0, 1.0, lag).unwrap();
    let traj = table.trajectory(n).unwrap();
    let (mut a, mut b) = (vec![0.0; n - 1], vec![0.0; n - 1]);
    for k in 0..50 {
        let t = 0.037 * k as f64;
        traj.angles(t, &mut a).unwrap();
        paper.angles(t, &mut b).unwrap();
        for i in 0..n - 1 {
            // The paper's formula, written out: A sin(2 pi f t + (N - i) lag), i = slot + 1.
            let direct = 30f64.to_radians() * (TAU * t + (n - (i + 1)) as f64 * lag).sin();
            assert_relative_eq!(a[i], direct, epsilon = 1e-12);
            assert_relative_eq!(b[i], direct, epsilon = 1e-12);
        }
    }
    let t = steady(&viscous_qs(n, table.clone()));
    let f = steady(&viscous_qs(n, GaitSpec::default()));
    assert!(f.stride_m > 1e-4);
    assert_relative_eq!(t.stride_m, f.stride_m, max_relative = 1e-9);
    assert_relative_eq!(t.power_w, f.power_w, max_relative = 1e-9);
    assert_eq!(
        table.wave_direction(n).unwrap(),
        Some(gaits::WaveDirection::TowardsLinkN)
    );
}

/// A serpenoid of one body wave is (6) with `phi_lag = +-2 pi / N` (the formulas coincide),
/// with an offset the turning gait.
#[test]
fn serpenoid_of_one_wave_is_the_paper_gait() {
    let n = 9;
    for (dir, sign) in [(Travel::TailToHead, 1.0), (Travel::HeadToTail, -1.0)] {
        let serp = GaitSpec::serpenoid(25.0, 1.0, 1.0, dir);
        let paper = GaitSpec {
            phase_lag_rad: Some(sign * TAU / n as f64),
            ..GaitSpec::paper(GaitKind::Forward, 25.0)
        };
        let (a, b) = (steady(&viscous_qs(n, serp)), steady(&viscous_qs(n, paper)));
        assert_relative_eq!(a.stride_m, b.stride_m, max_relative = 1e-12);
        // Polychaete-like both ways (S_L > 0 along the wave); the body goes the other way.
        assert!(a.stride_m > 1e-4);
        let along = a.displacement_m[0] * a.body_axis[0] + a.displacement_m[1] * a.body_axis[1];
        assert_eq!(
            along > 0.0,
            sign > 0.0,
            "towards link N for a tail-to-head wave"
        );
    }
    let mut turn = GaitSpec::serpenoid(25.0, 1.0, 1.0, Travel::TailToHead);
    turn.offset_deg = 5.0;
    let paper = GaitSpec {
        offset_deg: 5.0,
        ..GaitSpec::paper(GaitKind::Turning, 25.0)
    };
    let (a, b) = (steady(&viscous_qs(n, turn)), steady(&viscous_qs(n, paper)));
    assert_relative_eq!(
        a.heading_change_rad,
        b.heading_change_rad,
        max_relative = 1e-12
    );
    assert!(a.heading_change_rad.abs() > 1e-4);
}

/// A smooth start reaches the same steady cycle (viscous: one limit cycle).
#[test]
fn ramped_start_reaches_the_same_steady_cycle() {
    let plain = viscous_qs(7, GaitSpec::default());
    let mut ramped = plain.clone();
    ramped.gait.ramp_s = Some(1.5);
    let (a, b) = (steady(&plain), steady(&ramped));
    assert_relative_eq!(a.stride_m, b.stride_m, max_relative = 1e-5);
    assert_relative_eq!(a.power_w, b.power_w, max_relative = 1e-5);
    assert!(ramped.run().unwrap().state.series[0].power_w < a.power_w);
}

fn expect_err(s: &Scenario, key: &str) -> String {
    let e = s.validate().unwrap_err().to_string();
    assert!(e.contains(key), "`{key}` in {e}");
    e
}

/// Physical ranges: each value issue 15 found accepted is rejected with the key named.
#[test]
fn out_of_range_values_are_rejected() {
    let base = viscous_qs(5, GaitSpec::default());
    let mut s = base.clone();
    s.gait.kind = GaitName::Turning;
    s.gait.offset_deg = 1e300;
    expect_err(&s, "gait.offset_deg = 1e300");
    let mut s = base.clone();
    s.gait.phase_lag = Some("1e300pi".into());
    expect_err(&s, "gait.phase_lag");
    s.gait.phase_lag = Some("pi/inf".into());
    expect_err(&s, "gait.phase_lag");
    assert_eq!(nereis_metrics::parse_phase_lag("pi/inf", 5), None);
    assert_relative_eq!(
        nereis_metrics::parse_phase_lag("2pi/N", 5).unwrap(),
        TAU / 5.0
    );
    assert_relative_eq!(
        nereis_metrics::parse_phase_lag("-pi/4", 5).unwrap(),
        -PI / 4.0
    );
    let mut s = base.clone();
    s.robot.length_m = 5e-324;
    expect_err(&s, "robot.length_m");
    let mut s = base.clone();
    s.robot.mass_kg = 1e-9;
    expect_err(&s, "robot.mass_kg");
    let mut s = base.clone();
    s.gait.amplitude_deg = 200.0;
    expect_err(&s, "gait.amplitude_deg");
    let mut s = base.clone();
    s.gait.phase_lag_rad = Some(7.0);
    expect_err(&s, "gait.phase_lag_rad");
    let mut s = base.clone();
    s.gait = GaitSpec::table(1.0, vec![10.0; 3], vec![0.0; 4], vec![]);
    expect_err(&s, "gait.amplitudes_deg");
    // A long value is cut in the message.
    let mut s = base.clone();
    s.substrate = Substrate::preset("x".repeat(10_000_000));
    let e = expect_err(&s, "substrate.preset");
    assert!(e.len() < 1000, "{} bytes", e.len());
}

/// Issue 30 (5): the unknown-preset message was cut at 64 characters, the list of valid names
/// with it ("valid names are: fine-sand-single-bl... (185 bytes)"). Every valid name is in
/// the message; the echoed name is still cut when long.
#[test]
fn an_unknown_preset_lists_every_valid_name() {
    let mut s = viscous_qs(5, GaitSpec::default());
    for given in ["sand".to_owned(), "y".repeat(5_000)] {
        s.substrate = Substrate::preset(given.clone());
        let e = expect_err(&s, "substrate.preset");
        for p in resistive_friction::Preset::ALL {
            assert!(e.contains(p.name()), "{} in {e}", p.name());
        }
        assert!(e.len() < 600, "{} bytes: {e}", e.len());
    }
}

/// No resistance at all is refused, unless allowed: then the body starts with zero momentum
/// and its centre of mass stays put (issue 15: it reported 57.6 m/h).
#[test]
fn frictionless_substrates_need_consent_and_give_no_stride() {
    let mut s = Scenario::new(Substrate::viscous(0.0, 0.0), GaitSpec::default());
    s.robot.links = 5;
    let e = expect_err(&s, "substrate");
    assert!(e.contains("allow_frictionless"), "{e}");
    let mut c = s.clone();
    c.substrate = Substrate::coulomb_box(0.0, 0.0);
    expect_err(&c, "allow_frictionless");
    s.substrate.allow_frictionless = true;
    s.simulation.max_cycles = 4;
    let o = s.run().unwrap();
    for m in &o.state.series {
        assert!(m.distance_m() < 1e-12, "{:?}", m.displacement_m);
        assert!(m.stride_m.abs() < 1e-12);
    }
    // A law with resistance in one direction only is a valid substrate.
    let mut one = s.clone();
    one.substrate = Substrate::viscous(0.0, 0.22);
    one.validate().unwrap();
}

/// The TOML/JSON form: kinds spelled one way, keys that do not belong to the kind rejected.
#[test]
fn gait_keys_belong_to_their_kind() {
    let parse = |gait: &str| {
        serde_json::from_str::<Scenario>(&format!(
            r#"{{"substrate": {{"preset": "fine-sand-single-blade-transverse"}}, "gait": {gait}}}"#
        ))
    };
    let g = parse(r#"{"kind": "rotation", "amplitude_deg": 20, "offset_deg": 5}"#).unwrap();
    assert_eq!(g.gait.kind, GaitName::Rotation);
    assert_eq!(
        serde_json::to_value(&g).unwrap()["gait"]["kind"],
        "rotation"
    );
    for bad in [
        r#"{"kind": "in-place-rotation", "amplitude_deg": 20}"#,
        r#"{"kind": "InPlaceRotation", "amplitude_deg": 20}"#,
    ] {
        assert!(parse(bad).is_err(), "{bad}");
    }
    let e = parse(r#"{"kind": "forward", "amplitude_deg": 20, "wavelengths": 2}"#).unwrap_err();
    assert!(e.to_string().contains("gait.wavelengths"), "{e}");
    let e = parse(r#"{"kind": "table", "amplitude_deg": 20}"#).unwrap_err();
    assert!(e.to_string().contains("amplitude_deg"), "{e}");
    let e = parse(r#"{"kind": "serpenoid"}"#).unwrap_err();
    assert!(e.to_string().contains("amplitude_deg"), "{e}");
    assert_eq!(gaits::GaitKind::InPlaceRotation.name(), "rotation");
    assert_eq!(
        nereis_metrics::gait_kind_name(GaitKind::ParallelParking),
        "parking"
    );
    assert!(matches!(
        "in-place-rotation".parse::<GaitKind>(),
        Err(gaits::GaitError::UnknownKind { .. })
    ));
    let _ = MetricsError::NoPeriod;
}
