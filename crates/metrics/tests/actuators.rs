//! `[actuators]` in scenario files: parsing, typed errors, and servo-driven runs.

use nereis_metrics::{ActuatorModel, MetricsError, Scenario, servo_tracking};

fn scenario(actuators: &str) -> Result<Scenario, toml::de::Error> {
    toml::from_str(&format!(
        r#"
[robot]
links = 5
length_m = 0.035
width_m = 0.022
mass_kg = 0.033

[substrate]
tangential = {{ law = "viscous", c = 0.44 }}
normal     = {{ law = "viscous", c = 0.22 }}

[gait]
kind = "forward"
amplitude_deg = 30.0
frequency_hz = 1.0
phase_lag = "2pi/N"

[simulation]
steps_per_cycle = 400
max_cycles = 40

{actuators}
"#
    ))
}

#[test]
fn presets_tables_and_overrides_parse() {
    let s = scenario(
        r#"
[actuators]
model = "servo"
servo = "hitec-hs-311"
supply = "6.0V"
[[actuators.joint]]
index = 2
servo = { stall_torque_n_m = 0.5, no_load_speed_rad_per_s = 8.0, kp = 6.0 }
"#,
    )
    .unwrap();
    assert_eq!(s.actuators.model, ActuatorModel::Servo);
    let p = s.actuators.servo_params(4).unwrap();
    // HS-311 at 6.0 V: 3.7 kg cm, 0.15 s per 60 deg.
    approx::assert_relative_eq!(p[0].stall_torque_n_m, 3.7 * 0.0980665, max_relative = 1e-12);
    approx::assert_relative_eq!(p[2].stall_torque_n_m, 0.5);
    approx::assert_relative_eq!(p[2].deadband_deg, 0.5, max_relative = 1e-12);
    // The default is ideal actuators.
    assert_eq!(scenario("").unwrap().actuators.model, ActuatorModel::Ideal);
}

#[test]
fn bad_actuator_settings_are_typed_errors_that_say_what_is_allowed() {
    let unknown = scenario("[actuators]\nmodel = \"servo\"\nservo = \"mg996r\"\n").unwrap();
    let e = unknown.run().unwrap_err();
    assert!(matches!(e, MetricsError::Conflict { .. }), "{e}");
    assert!(e.to_string().contains("hitec-hs-81"), "{e}");
    let missing = scenario("[actuators]\nmodel = \"servo\"\n").unwrap();
    let e = missing.run().unwrap_err().to_string();
    assert!(e.contains("actuators.servo") && e.contains("preset"), "{e}");
    let joint = scenario(
        "[actuators]\nmodel = \"servo\"\nservo = \"hitec-hs-81\"\n[[actuators.joint]]\nindex = 9\nservo = \"hitec-hs-81\"\n",
    )
    .unwrap();
    let e = joint.run().unwrap_err().to_string();
    assert!(e.contains("joint 9") && e.contains("0 to 3"), "{e}");
    let negative = scenario(
        "[actuators]\nmodel = \"servo\"\nservo = { stall_torque_n_m = -1.0, no_load_speed_rad_per_s = 8.0, kp = 6.0 }\n",
    )
    .unwrap();
    let e = negative.run().unwrap_err().to_string();
    assert!(e.contains("stall_torque_n_m") && e.contains("> 0"), "{e}");
    assert!(scenario("[actuators]\nmodel = \"hydraulic\"\n").is_err());
}

/// A strong, stiff servo reproduces the ideal actuators' stride (the gait followed to about a
/// milliradian); a servo of about half the peak torque the middle joints need (5.6e-4 N m,
/// `nereis simulate --torques` on this robot) cannot follow the commanded wave: it saturates, lags, and the robot strides a fraction of the ideal.
#[test]
fn servo_runs_against_the_ideal_actuators() {
    let ideal = scenario("").unwrap().run().unwrap();
    let ideal = ideal.steady_metrics().unwrap();
    let strong = scenario(
        "[actuators]\nmodel = \"servo\"\nservo = { stall_torque_n_m = 50.0, no_load_speed_rad_per_s = 200.0, kp = 2000.0, deadband_deg = 0.0 }\n",
    )
    .unwrap();
    let run = strong.run().unwrap();
    let m = run.steady_metrics().unwrap();
    approx::assert_relative_eq!(m.stride_m, ideal.stride_m, max_relative = 2e-2);
    let t = servo_tracking(&strong).unwrap();
    assert_eq!(t.realised_amplitude_deg.len(), 4);
    assert!(t.torque_limited_fraction.iter().all(|f| *f == 0.0));

    let weak = scenario(
        "[actuators]\nmodel = \"servo\"\nservo = { stall_torque_n_m = 3e-4, no_load_speed_rad_per_s = 9.5, kp = 0.01 }\n",
    )
    .unwrap();
    let t = servo_tracking(&weak).unwrap();
    // The most loaded joint saturates most of the cycle and lags far behind its command, and
    // the body covers a fraction of the ideal stride.
    let (k, worst) = t
        .torque_limited_fraction
        .iter()
        .enumerate()
        .fold((0, 0.0), |a, (k, f)| if *f > a.1 { (k, *f) } else { a });
    assert!(worst > 0.5, "{t:?}");
    assert!(t.phase_lag_deg[k] < -30.0, "{t:?}");
    let m = weak.run().unwrap();
    let stride = m.steady_metrics().unwrap().stride_m;
    assert!(
        stride.abs() < 0.5 * ideal.stride_m,
        "stride {stride} ideal {}",
        ideal.stride_m
    );
}

/// Issue 28 (#14): a servo-driven run that hits the cycle cap is reported as not steady, with
/// its tracking measured, as the ideal actuators' run is; not an error.
#[test]
fn a_servo_run_that_hits_the_cap_is_not_steady_not_an_error() {
    let capped = |actuators: &str| {
        let mut s = scenario(actuators).unwrap();
        s.simulation.max_cycles = 3;
        s.simulation.consecutive = 2;
        // Agreement to 1e-15 and no absolute slack: the cap is hit whatever the transient.
        s.simulation.cycle_rtol = 1e-15;
        s.simulation.atol_stride = 0.0;
        s.simulation.atol_power = 0.0;
        s.simulation.atol_force = 0.0;
        s.simulation.atol_heading = 0.0;
        s
    };
    let ideal = capped("").run().unwrap();
    assert!(!ideal.state.steady);
    let servo = capped(
        "[actuators]\nmodel = \"servo\"\nservo = { stall_torque_n_m = 50.0, no_load_speed_rad_per_s = 200.0, kp = 2000.0, deadband_deg = 0.0 }\n",
    );
    let run = servo.run().unwrap();
    assert!(!run.state.steady);
    assert_eq!(run.state.cycles, 3);
    let t = servo_tracking(&servo).unwrap();
    assert_eq!(t.realised_amplitude_deg.len(), 4);
    // The object `simulate --json` prints, tracking included.
    let last = run.state.last().unwrap();
    let v = nereis_metrics::simulate_report(&servo, &run, last).unwrap();
    assert_eq!(v["steady"], serde_json::json!(false));
    assert_eq!(
        v["realised_amplitude_deg"].as_array().map(Vec::len),
        Some(4)
    );
}
