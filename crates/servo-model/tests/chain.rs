//! Servos on the actuated 11-link chain, commanded by the paper's forward gait.

use chain_dynamics::{Accuracy, ActuatedSimulation, ActuatedStart, Chain, Environment};
use gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use lie_se2::Pose;
use nereis_servo::{ServoActuation, ServoParams, ServoPreset, Supply};
use resistive_friction::{ContactLaw, Preset};

/// The benchmark robot (`benches/actuated.rs`): the 11-link prototype in `env`, HS-81 servos at
/// 4.8 V following the forward gait of amplitude `amplitude_deg` and frequency `frequency_hz`
/// (one wavelength), started on the gait's shape at rest.
fn hs81_model(
    env: &Environment,
    amplitude_deg: f64,
    frequency_hz: f64,
    accuracy: Accuracy,
) -> ActuatedSimulation<ServoActuation<PaperGait>> {
    let gait = PaperGait::forward_deg(
        11,
        amplitude_deg,
        frequency_hz,
        one_wavelength_phase_lag(11),
    )
    .unwrap();
    let start = ActuatedStart::on_gait(&gait, Pose::identity()).unwrap();
    let servos =
        ServoActuation::uniform(gait, ServoPreset::HitecHs81.params(Supply::V4_8)).unwrap();
    ActuatedSimulation::new(
        Chain::prototype_11_link(),
        env.clone(),
        servos,
        accuracy,
        Some(1.0 / frequency_hz),
        start,
    )
    .unwrap()
}

fn run(law: ContactLaw, params: ServoParams, amplitude_deg: f64) -> (f64, f64) {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, law).unwrap();
    let gait =
        PaperGait::forward_deg(11, amplitude_deg, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let start = ActuatedStart::on_gait(&gait, Pose::identity()).unwrap();
    let servos = ServoActuation::uniform(gait.clone(), params).unwrap();
    let mut sim = ActuatedSimulation::new(
        chain,
        env,
        servos,
        Accuracy::fixed_steps_per_cycle(2000),
        Some(1.0),
        start,
    )
    .unwrap();
    sim.advance_to(2.0).unwrap();
    // Cycle 2: the middle joint's peak-to-peak over half and the largest tracking error.
    let m = gait.joint_count();
    let (mut r, mut rd, mut rdd) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    let (mut lo, mut hi, mut err) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    while sim.time() < 3.0 {
        sim.step().unwrap();
        let a = sim.joint_angles()[5];
        lo = lo.min(a);
        hi = hi.max(a);
        gait.evaluate(sim.time(), &mut r, &mut rd, &mut rdd)
            .unwrap();
        err = err.max((a - r[5]).abs());
    }
    (0.5 * (hi - lo), err)
}

/// A servo far stronger and stiffer than the load needs follows the gait closely (the ideal
/// actuator's limit; its tracking error is about the back-EMF torque `tau_s phi' / w_0` over
/// `k_p`, 0.8 mrad here); a servo of a third of the torque the gait needs on multi-blade sand
/// at 50 deg (the prescribed model's peak, 0.147 N m at the middle joints, `nereis simulate
/// --torques`) does not reach the commanded amplitude (the paper's Section IV observation).
#[test]
fn strong_servos_track_and_weak_ones_fall_short() {
    let strong = ServoParams {
        kp: 2000.0,
        kd: 2.0,
        deadband_deg: 0.0,
        ..ServoParams::from_datasheet(50.0, 200.0)
    };
    let (amplitude, err) = run(ContactLaw::viscous(0.44, 0.22).unwrap(), strong, 30.0);
    let a = 30f64.to_radians();
    assert!((amplitude - a).abs() < 0.02 * a, "amplitude {amplitude}");
    assert!(err < 0.02 * a, "tracking error {err}");

    let weak = ServoParams::from_datasheet(
        0.05,
        ServoPreset::HitecHs81
            .params(Supply::V4_8)
            .no_load_speed_rad_per_s,
    );
    let (amplitude, _) = run(
        Preset::FineSandMultiBladeTransverse.contact_law(),
        weak,
        50.0,
    );
    assert!(
        amplitude < 0.9 * 50f64.to_radians(),
        "amplitude {amplitude}"
    );
}

/// The tracking report: a stiff, strong servo realises the commanded amplitude with a lag of
/// about `atan(omega tau_s / (w_0 k_p))` (the back-EMF damping over the stiffness: 0.03 deg here)
/// and is never torque limited; a weak one is limited part of the cycle and lags.
#[test]
fn tracking_report_of_strong_and_weak_servos() {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let start = ActuatedStart::on_gait(&gait, Pose::identity()).unwrap();
    let report = |params: ServoParams| {
        let env = Environment::uniform(&chain, Preset::FineSandMultiBladeTransverse.contact_law())
            .unwrap();
        let servos = ServoActuation::uniform(gait.clone(), params).unwrap();
        let mut sim = ActuatedSimulation::new(
            chain.clone(),
            env,
            servos,
            Accuracy::fixed_steps_per_cycle(1000),
            Some(1.0),
            start.clone(),
        )
        .unwrap();
        sim.advance_to(1.0).unwrap();
        nereis_servo::measure_cycle(&mut sim, 1.0).unwrap()
    };
    let strong = report(ServoParams {
        kp: 2000.0,
        kd: 0.0,
        deadband_deg: 0.0,
        ..ServoParams::from_datasheet(50.0, 200.0)
    });
    for k in 0..chain.joint_count() {
        approx::assert_relative_eq!(strong.commanded_amplitude_deg[k], 30.0, max_relative = 1e-4);
        approx::assert_relative_eq!(strong.realised_amplitude_deg[k], 30.0, max_relative = 1e-2);
        assert!(
            strong.phase_lag_deg[k] < 0.0 && strong.phase_lag_deg[k] > -0.2,
            "{strong:?}"
        );
        assert_eq!(strong.torque_limited_fraction[k], 0.0);
    }
    let weak = report(ServoParams::from_datasheet(0.03, 9.5));
    assert!(weak.torque_limited_fraction[5] > 0.1, "{weak:?}");
    assert!(weak.phase_lag_deg[5] < -2.0, "{weak:?}");
    assert!(weak.realised_amplitude_deg[5] < 27.0, "{weak:?}");
}

/// The work per cycle of the benchmark's cases (`benches/actuated.rs`: HS-81 servos at 4.8 V on
/// the forward gait A 30 deg, 1 Hz, default accuracy), cycle 3 after two from the start:
/// steps, Newton iterations and force evaluations, and the stride against a run at 4x the
/// steps (the converged reference). Prints them; asserts only that the default's stride is
/// within 1 % of the reference.
///
/// `cargo test -p nereis-servo --test chain -- --ignored --nocapture work_per_cycle`
#[test]
#[ignore = "a measurement (about a minute in debug); run it by name"]
fn work_per_cycle_of_the_benchmark_cases() {
    let chain = Chain::prototype_11_link();
    for (name, law) in [
        ("viscous", ContactLaw::viscous(0.44, 0.22).unwrap()),
        (
            "fine sand",
            Preset::FineSandSingleBladeTransverse.contact_law(),
        ),
    ] {
        let env = Environment::uniform(&chain, law).unwrap();
        let auto = Accuracy::default().steps_per_cycle_for(&env);
        let mut strides = Vec::new();
        for steps in [auto, 4 * auto] {
            let mut sim = hs81_model(&env, 30.0, 1.0, Accuracy::fixed_steps_per_cycle(steps));
            sim.advance_to(2.0).unwrap();
            let (before, c0) = (sim.run_stats(), sim.centre_of_mass());
            sim.advance_to(3.0).unwrap();
            let (after, c1) = (sim.run_stats(), sim.centre_of_mass());
            let stride = (c1 - c0).norm();
            println!(
                "{name}, {steps} steps a cycle: {} accepted, {} rejected, {} Newton iterations, \
                 {} force evaluations; distance {stride:.6e} m",
                after.steps_accepted - before.steps_accepted,
                after.steps_rejected - before.steps_rejected,
                after.newton_iterations - before.newton_iterations,
                after.force_evaluations - before.force_evaluations,
            );
            strides.push(stride);
        }
        let err = (strides[0] - strides[1]).abs() / strides[1];
        println!("{name}: distance of the default {err:.2e} off the 4x-steps run");
        assert!(err < 1e-2, "{name}: {err}");
    }
}

/// The benchmark cases (HS-81 servos, 4.8 V, forward gait A 30 deg, f 1 Hz, 11 links) under
/// error control: per cycle (t = 2 s to 3 s) the accepted and rejected steps, Newton
/// iterations and force evaluations, and the distance the centre of mass moves, against a
/// run at 100x the tolerance's accuracy (tolerance / 100) and the default fixed steps.
///
/// `cargo test -p nereis-servo --release --test chain -- --ignored --nocapture error_controlled_work`
#[test]
#[ignore = "a measurement (minutes in debug); run it by name, in release"]
fn error_controlled_work_per_cycle_of_the_benchmark_cases() {
    let chain = Chain::prototype_11_link();
    let tolerances: Vec<f64> = std::env::var("NEREIS_TOLERANCES")
        .map(|s| {
            s.split(',')
                .filter(|t| !t.is_empty())
                .map(|t| t.parse().unwrap())
                .collect()
        })
        .unwrap_or_else(|_| vec![1e-4, 1e-6]);
    for (name, law) in [
        ("viscous", ContactLaw::viscous(0.44, 0.22).unwrap()),
        (
            "fine sand",
            Preset::FineSandSingleBladeTransverse.contact_law(),
        ),
    ] {
        let env = Environment::uniform(&chain, law).unwrap();
        let run = |accuracy: Accuracy| {
            let mut sim = hs81_model(&env, 30.0, 1.0, accuracy);
            sim.advance_to(2.0).unwrap();
            let (before, c0) = (sim.run_stats(), sim.centre_of_mass());
            sim.advance_to(3.0).unwrap();
            let (after, c1) = (sim.run_stats(), sim.centre_of_mass());
            let stride = (c1 - c0).norm();
            let angles = sim.joint_angles().to_vec();
            println!(
                "{name}, {accuracy:?}: {} accepted, {} rejected, {} Newton iterations, \
                 {} force evaluations; distance {stride:.6e} m",
                after.steps_accepted - before.steps_accepted,
                after.steps_rejected - before.steps_rejected,
                after.newton_iterations - before.newton_iterations,
                after.force_evaluations - before.force_evaluations,
            );
            (stride, angles)
        };
        let fixed = run(Accuracy::default());
        for &tol in &tolerances {
            let a = run(Accuracy::with_tolerance(tol));
            let b = run(Accuracy::with_tolerance(tol / 100.0));
            let shape =
                a.1.iter()
                    .zip(&b.1)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max);
            println!(
                "{name}, tolerance {tol:e}: distance {:.2e} relative off the run at tol / 100 \
                 (the default fixed steps: {:.2e}), joint angles at 3 s {shape:.2e} rad off",
                (a.0 - b.0).abs() / b.0,
                (fixed.0 - b.0).abs() / b.0,
            );
        }
    }
}

/// One cycle (t = 0 to 1 s, with the model's construction) of a benchmark case at the default
/// accuracy, for instruction counts under callgrind: viscous, or fine sand with
/// `NEREIS_SAND=1`; under error control at the tolerance `NEREIS_TOLERANCE` if set; prints the
/// run's work record.
///
/// `NEREIS_SAND=1 valgrind --tool=callgrind target/release/deps/chain-HASH --ignored --exact
/// one_cycle_for_instruction_counts --nocapture --test-threads 1`
#[test]
#[ignore = "a probe for callgrind; run it by name, in release"]
fn one_cycle_for_instruction_counts() {
    let chain = Chain::prototype_11_link();
    let law = if std::env::var_os("NEREIS_SAND").is_some() {
        Preset::FineSandSingleBladeTransverse.contact_law()
    } else {
        ContactLaw::viscous(0.44, 0.22).unwrap()
    };
    let env = Environment::uniform(&chain, law).unwrap();
    let accuracy = match std::env::var("NEREIS_TOLERANCE") {
        Ok(t) => Accuracy::with_tolerance(t.parse().unwrap()),
        Err(_) => Accuracy::default(),
    };
    let mut sim = hs81_model(&env, 30.0, 1.0, accuracy);
    sim.advance_to(1.0).unwrap();
    println!("{:?}", sim.run_stats());
}

/// Reference runs for changes to the actuated model's solver that are not bit-identical: the
/// benchmark robot (HS-81 servos, forward gait A 30 deg, f 1 Hz, 11 links) from the gait's start
/// over one cycle (0 to 1 s) under the viscous, Coulomb box and fine-sand laws, at the default
/// fixed steps, 4x those, and under error control at 1e-4 (`NEREIS_TOLERANCES` to change);
/// prints the centre of mass at 1 s, the heading and the joint angles to 17 digits, and the
/// run's work, for comparing two builds line by line. `NEREIS_NEWTON_TOLERANCE` sets the
/// Newton tolerance of every run (e.g. 1e-13: the step's BDF2 solution to rounding, against
/// which two builds' differences at the default 1e-9 can be judged); `NEREIS_GAIT=A,f` another
/// gait amplitude (deg) and frequency (Hz).
///
/// `cargo test -p nereis-servo --release --test chain -- --ignored --nocapture reference_runs`
#[test]
#[ignore = "a measurement for comparing builds; run it by name, in release"]
fn reference_runs_for_solver_changes() {
    let chain = Chain::prototype_11_link();
    let tolerances: Vec<f64> = std::env::var("NEREIS_TOLERANCES")
        .map(|s| {
            s.split(',')
                .filter(|t| !t.is_empty())
                .map(|t| t.parse().unwrap())
                .collect()
        })
        .unwrap_or_else(|_| vec![1e-4]);
    let (amplitude, frequency) = std::env::var("NEREIS_GAIT")
        .map(|s| {
            let (a, f) = s.split_once(',').unwrap();
            (a.parse().unwrap(), f.parse().unwrap())
        })
        .unwrap_or((30.0, 1.0));
    let newton_tolerance: Option<f64> = std::env::var("NEREIS_NEWTON_TOLERANCE")
        .ok()
        .map(|t| t.parse().unwrap());
    for (name, law) in [
        ("viscous", ContactLaw::viscous(0.44, 0.22).unwrap()),
        ("coulomb", ContactLaw::coulomb_box(0.44, 0.22).unwrap()),
        (
            "fine sand",
            Preset::FineSandSingleBladeTransverse.contact_law(),
        ),
    ] {
        let env = Environment::uniform(&chain, law).unwrap();
        let auto = Accuracy::default().steps_per_cycle_for(&env);
        let mut accuracies = vec![
            Accuracy::fixed_steps_per_cycle(auto),
            Accuracy::fixed_steps_per_cycle(4 * auto),
        ];
        accuracies.extend(tolerances.iter().map(|&t| Accuracy::with_tolerance(t)));
        for mut accuracy in accuracies {
            if let Some(t) = newton_tolerance {
                accuracy.newton_tolerance = t;
            }
            let mut sim = hs81_model(&env, amplitude, frequency, accuracy);
            sim.advance_to(1.0).unwrap();
            let s = sim.run_stats();
            let c = sim.centre_of_mass();
            println!(
                "{name} | steps {:?} tol {:?} | com {:.17e} {:.17e} heading {:.17e} | angles {:?} \
                 | {} accepted, {} rejected, {} Newton, {} evaluations",
                accuracy.steps_per_cycle,
                accuracy.tolerance,
                c.x,
                c.y,
                sim.heading(),
                sim.joint_angles(),
                s.steps_accepted,
                s.steps_rejected,
                s.newton_iterations,
                s.force_evaluations,
            );
        }
    }
}
