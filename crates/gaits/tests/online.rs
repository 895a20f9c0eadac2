//! Online commands ([`CommandedGait`]) and the CPG ([`Cpg`]): C2 continuity across commands,
//! the stated blend bound, phase continuity, convergence of the CPG to the travelling wave (6),
//! and joint-velocity limits of a CPG transition.

#![allow(clippy::needless_range_loop)]
mod common;

use std::f64::consts::TAU;

use approx::assert_relative_eq;
use common::{assert_derivatives, eval};
use gaits::*;
use proptest::prelude::*;

const N: usize = 11;

fn params(a_deg: f64, f: f64, psi_deg: f64) -> GaitParams {
    GaitParams {
        amplitude_rad: a_deg.to_radians(),
        frequency_hz: f,
        phase_lag_rad: one_wavelength_phase_lag(N),
        offset_rad: psi_deg.to_radians(),
    }
}

/// Values before (the source as it was) and after a command at `t` agree: angle, velocity and
/// acceleration continuous.
fn assert_continuous(before: &dyn ShapeTrajectory, after: &dyn ShapeTrajectory, t: f64, tol: f64) {
    let (p0, v0, a0) = eval(before, t);
    let (p1, v1, a1) = eval(after, t);
    for k in 0..p0.len() {
        assert!(
            (p0[k] - p1[k]).abs() <= tol,
            "angle {k}: {} vs {}",
            p0[k],
            p1[k]
        );
        assert!(
            (v0[k] - v1[k]).abs() <= tol,
            "velocity {k}: {} vs {}",
            v0[k],
            v1[k]
        );
        assert!(
            (a0[k] - a1[k]).abs() <= tol,
            "acceleration {k}: {} vs {}",
            a0[k],
            a1[k]
        );
    }
}

#[test]
fn a_commanded_gait_without_commands_is_the_paper_gait() {
    let g = CommandedGait::paper(GaitKind::Turning, N, params(30.0, 1.2, 7.0)).unwrap();
    let paper = PaperGait::new(GaitKind::Turning, N, params(30.0, 1.2, 7.0)).unwrap();
    for t in [0.0, 0.31, 2.7, 13.9] {
        let (p, v, a) = eval(&g, t);
        let (q, w, b) = eval(&paper, t);
        for k in 0..N - 1 {
            assert_relative_eq!(p[k], q[k], epsilon = 1e-12);
            assert_relative_eq!(v[k], w[k], epsilon = 1e-11);
            assert_relative_eq!(a[k], b[k], epsilon = 1e-10);
        }
    }
    assert_eq!(g.period(), None);
    assert_eq!(g.time_scale(), Some(1.0 / 1.2));
}

#[test]
fn commands_are_c2_at_the_change_and_at_the_window_end() {
    let mut g = CommandedGait::paper(GaitKind::Forward, N, params(30.0, 1.0, 0.0)).unwrap();
    // Forward -> in-place rotation with new frequency, amplitude and offset, then a second
    // command in the middle of the first blend (the quintic then starts from a moving state).
    let t1 = 1.37;
    let before = g.clone();
    g.set_params(t1, GaitKind::InPlaceRotation, params(20.0, 1.5, 10.0))
        .unwrap();
    assert_continuous(&before, &g, t1, 1e-9);
    let t2 = t1 + 0.4 * g.blend_s();
    let before = g.clone();
    g.set_params(t2, GaitKind::Turning, params(40.0, 0.8, -5.0))
        .unwrap();
    assert_continuous(&before, &g, t2, 1e-9);
    // Across the end of the second window, from both sides.
    let end = t2 + g.blend_s();
    for eps in [1e-6, 1e-8] {
        let (_, v_l, a_l) = eval(&g, end - eps);
        let (_, v_r, a_r) = eval(&g, end + eps);
        for k in 0..N - 1 {
            // |v(end+e) - v(end-e)| <= 2 e max|a|, max |a| < 100 rad/s² here.
            assert!((v_l[k] - v_r[k]).abs() <= 200.0 * eps + 1e-12);
            assert!((a_l[k] - a_r[k]).abs() <= 1e-3 + 1e5 * eps);
        }
    }
    // Analytic derivatives match central differences through both blends.
    let mut t = t2;
    while t < end + 0.1 {
        assert_derivatives(&g, t, 1e-5, 1e-6, 1e-4);
        t += 0.0371;
    }
}

#[test]
fn after_the_blend_it_is_the_new_serpenoid_with_a_continuous_phase() {
    let mut g = CommandedGait::paper(GaitKind::Forward, N, params(30.0, 1.0, 0.0)).unwrap();
    let tc = 0.8;
    g.set_params(tc, GaitKind::Turning, params(25.0, 2.0, 8.0))
        .unwrap();
    let after = tc + g.blend_s() + 0.01;
    // Periodic with the new period 0.5 s, amplitude 25 deg about the offset 8 deg.
    let (p, _, _) = eval(&g, after);
    let (q, _, _) = eval(&g, after + 0.5 * 7.0);
    for k in 0..N - 1 {
        assert_relative_eq!(p[k], q[k], epsilon = 1e-11);
    }
    // Phase from the independent quadrature of the blended frequency: the frequency is the
    // quintic smoothstep from 1 to 2 Hz over the window, so theta(after) - theta(tc) is
    // 2 pi (1 w + 1 * w / 2 + 2 (after - tc - w)) (the smoothstep's mean is 1/2).
    let w = g.blend_s();
    let dtheta = TAU * (w + 0.5 * w + 2.0 * (after - tc - w));
    let theta_tc = TAU * 1.0 * tc;
    let lag = one_wavelength_phase_lag(N);
    for k in 0..N - 1 {
        let phase = (N - 1 - k) as f64 * lag;
        let expected = 25f64.to_radians() * (theta_tc + dtheta + phase).sin() + 8f64.to_radians();
        assert_relative_eq!(p[k], expected, epsilon = 1e-11);
    }
}

#[test]
fn the_acceleration_stays_under_the_stated_blend_bound() {
    for (kind, to) in [
        (GaitKind::Turning, params(20.0, 1.5, 10.0)),
        (GaitKind::InPlaceRotation, params(45.0, 0.7, -12.0)),
        (GaitKind::ParallelParking, params(30.0, 1.0, 15.0)),
    ] {
        let from_params = params(30.0, 1.0, 0.0);
        let mut g = CommandedGait::paper(GaitKind::Forward, N, from_params).unwrap();
        let from = WaveCommand::paper(GaitKind::Forward, N, from_params).unwrap();
        let target = WaveCommand::paper(kind, N, to).unwrap();
        let tc = 2.0;
        g.set_params(tc, kind, to).unwrap();
        let w = g.blend_s();
        let mut peak = [0.0f64; N - 1];
        for i in 0..=4000 {
            let (_, _, a) = eval(&g, tc + w * i as f64 / 4000.0);
            for k in 0..N - 1 {
                peak[k] = peak[k].max(a[k].abs());
            }
        }
        for (k, p) in peak.iter().enumerate() {
            let bound = CommandedGait::acceleration_bound(&from, &target, w, k);
            assert!(*p <= bound, "{kind}: joint {k}: peak {p} > bound {bound}");
        }
    }
}

#[test]
fn commands_in_the_past_and_bad_commands_are_typed_errors() {
    let mut g = CommandedGait::paper(GaitKind::Forward, N, params(30.0, 1.0, 0.0)).unwrap();
    g.set_params(2.0, GaitKind::Turning, params(30.0, 1.0, 5.0))
        .unwrap();
    let e = g
        .set_params(1.0, GaitKind::Turning, params(30.0, 1.0, 5.0))
        .unwrap_err();
    assert_eq!(
        e,
        GaitError::CommandInPast {
            time: 1.0,
            last: 2.0
        }
    );
    let e = g
        .set_params(3.0, GaitKind::Turning, params(30.0, -1.0, 5.0))
        .unwrap_err();
    assert!(matches!(e, GaitError::NonPositiveFrequency { .. }), "{e}");
    // The failed command changed nothing.
    assert_eq!(g.target().frequency_hz(), 1.0);
    let short = WaveCommand::paper(GaitKind::Forward, 5, params(30.0, 1.0, 0.0)).unwrap();
    assert!(matches!(
        g.command(3.0, &short),
        Err(GaitError::ParameterLength { .. })
    ));
    let mut even = CommandedGait::paper(GaitKind::Forward, 8, params(30.0, 1.0, 0.0)).unwrap();
    assert!(matches!(
        even.set_params(1.0, GaitKind::InPlaceRotation, params(30.0, 1.0, 5.0)),
        Err(GaitError::EvenLinks { .. })
    ));
    assert!(g.set_blend_s(0.0).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    /// Any sequence of table commands at increasing times keeps angle, velocity and acceleration
    /// continuous at each command (to 1e-9) and the analytic derivatives right.
    #[test]
    fn random_command_sequences_are_c2(
        cmds in prop::collection::vec(
            (0.01..1.5f64, 0.2..3.0f64, prop::collection::vec((0.0..1.0f64, -6.0..6.0f64, -0.5..0.5f64), 4)),
            1..6),
        blend in 0.05..1.0f64,
    ) {
        let mut g = CommandedGait::new(WaveCommand::table(1.0, &[0.3; 4], &[0.0, 1.0, 2.0, 3.0], &[0.0; 4]).unwrap())
            .with_blend_s(blend).unwrap();
        let mut t = 0.0;
        for (dt, f, joints) in cmds {
            t += dt;
            let a: Vec<f64> = joints.iter().map(|j| j.0).collect();
            let p: Vec<f64> = joints.iter().map(|j| j.1).collect();
            let o: Vec<f64> = joints.iter().map(|j| j.2).collect();
            let before = g.clone();
            g.command(t, &WaveCommand::table(f, &a, &p, &o).unwrap()).unwrap();
            let (p0, v0, a0) = eval(&before, t);
            let (p1, v1, a1) = eval(&g, t);
            for k in 0..4 {
                prop_assert!((p0[k] - p1[k]).abs() <= 1e-9);
                prop_assert!((v0[k] - v1[k]).abs() <= 1e-9);
                prop_assert!((a0[k] - a1[k]).abs() <= 1e-9 * (1.0 + a0[k].abs()));
            }
            assert_derivatives(&g, t + 0.3 * blend, 1e-6, 1e-5, 1e-2);
        }
    }
}

// ---- the CPG ----

fn forward_command() -> WaveCommand {
    WaveCommand::paper(GaitKind::Forward, N, params(30.0, 1.0, 0.0)).unwrap()
}

/// Advances `cpg` in control ticks of `tick` s to `t_end`.
fn run(cpg: &mut Cpg, tick: f64, t_end: f64) {
    let mut t = cpg.anchor_s();
    while t < t_end - 1e-12 {
        t = (t + tick).min(t_end);
        cpg.advance_to(t).unwrap();
    }
}

#[test]
fn the_cpg_started_at_its_steady_state_is_the_travelling_wave() {
    let mut cpg = Cpg::new(forward_command(), CpgParams::default())
        .unwrap()
        .at_steady_state();
    let paper = PaperGait::forward_deg(N, 30.0, 1.0, one_wavelength_phase_lag(N)).unwrap();
    run(&mut cpg, 0.02, 3.0);
    for t in [3.0, 3.013, 3.41] {
        let (p, v, a) = eval(&cpg, t);
        let (q, w, b) = eval(&paper, t);
        for k in 0..N - 1 {
            assert_relative_eq!(p[k], q[k], epsilon = 1e-9);
            assert_relative_eq!(v[k], w[k], epsilon = 1e-8);
            assert_relative_eq!(a[k], b[k], epsilon = 1e-7);
        }
    }
}

#[test]
fn the_cpg_converges_from_rest_and_scattered_phases_to_the_travelling_wave() {
    let scattered: Vec<f64> = (0..N - 1)
        .map(|k| (k as f64 * 2.399).rem_euclid(TAU))
        .collect();
    let mut cpg = Cpg::new(forward_command(), CpgParams::default())
        .unwrap()
        .with_phases(&scattered)
        .unwrap();
    run(&mut cpg, 0.02, 40.0);
    // The common phase c: the wave (6) is A sin(2 pi f t + (N - i) lag + c).
    let lag = one_wavelength_phase_lag(N);
    let theta0 = cpg.phases_at_anchor().next().unwrap();
    let c = theta0 - (TAU * 40.0 + (N - 1) as f64 * lag);
    let a = 30f64.to_radians();
    for t in [40.0, 40.25, 40.77] {
        let (p, _, _) = eval(&cpg, t);
        for (k, pk) in p.iter().enumerate() {
            let i = k + 1;
            let expected = a * (TAU * t + (N - i) as f64 * lag + c).sin();
            assert!(
                (pk - expected).abs() <= 1e-9,
                "joint {i} t {t}: {pk} vs {expected}"
            );
        }
    }
}

#[test]
fn the_cpg_derivatives_are_those_of_its_angles_and_commands_are_c2() {
    let mut cpg = Cpg::new(forward_command(), CpgParams::default()).unwrap();
    run(&mut cpg, 0.02, 1.5);
    let before = cpg.clone();
    let turning =
        WaveCommand::paper(GaitKind::InPlaceRotation, N, params(20.0, 1.4, 10.0)).unwrap();
    cpg.command(1.5, &turning).unwrap();
    assert_continuous(&before, &cpg, 1.5, 1e-9);
    for t in [1.52, 1.9, 2.6] {
        assert_derivatives(&cpg, t, 1e-5, 1e-6, 1e-4);
    }
    let fresh = Cpg::new(forward_command(), CpgParams::default()).unwrap();
    for t in [0.1, 0.77] {
        assert_derivatives(&fresh, t, 1e-5, 1e-6, 1e-4);
    }
    assert!(cpg.advance_to(1.0).is_err());
    assert_eq!(cpg.time_scale(), Some(1.0 / 1.4));
}

/// Joint-velocity limit of the forward -> turning -> parking transition (A 30 deg, f 1 Hz,
/// 11 links, default constants, commands blended over [`TRANSITION_BLEND_S`]): the no-load speed
/// of a common hobby servo, 60 deg in 0.16 s = 6.54 rad/s (the steady gait needs
/// `2 pi f A` = 3.29 rad/s).
const TRANSITION_SPEED_LIMIT: f64 = (60.0 * std::f64::consts::PI / 180.0) / 0.16;
/// The blend window of the transition test (s): 2 periods.
const TRANSITION_BLEND_S: f64 = 2.0;

#[test]
fn forward_turning_parking_stays_under_the_stated_speed_limit() {
    let slow_blend = CpgParams {
        blend_s: Some(TRANSITION_BLEND_S),
        ..CpgParams::default()
    };
    let mut cpg = Cpg::new(forward_command(), slow_blend).unwrap();
    let turning = WaveCommand::paper(GaitKind::Turning, N, params(30.0, 1.0, 10.0)).unwrap();
    let parking =
        WaveCommand::paper(GaitKind::ParallelParking, N, params(30.0, 1.0, 10.0)).unwrap();
    let mut peak = 0.0f64;
    let tick = 0.02;
    let mut t: f64 = 0.0;
    while t < 12.0 {
        if (t - 3.0).abs() < 1e-9 {
            cpg.command(t, &turning).unwrap();
        }
        if (t - 7.0).abs() < 1e-9 {
            cpg.command(t, &parking).unwrap();
        }
        for j in 0..10 {
            let (_, v, _) = eval(&cpg, t + tick * j as f64 / 10.0);
            peak = peak.max(v.iter().fold(0.0, |m, x| m.max(x.abs())));
        }
        t = ((t + tick) * 1e9).round() / 1e9;
        cpg.advance_to(t).unwrap();
    }
    eprintln!("peak joint speed {peak} rad/s, limit {TRANSITION_SPEED_LIMIT}");
    assert!(peak <= TRANSITION_SPEED_LIMIT, "peak {peak}");
}

/// A command that moves only the offset (the phases stay put, so evaluation takes their sines by
/// angle addition) is, during its blend and after, the closed form from rest:
/// `phi_k = A sin(2 pi f t + p_k) + psi0 + (psi1 - psi0) s(u)` with the quintic smoothstep `s`,
/// and its rate and acceleration are that form's derivatives.
#[test]
fn an_offset_command_is_the_closed_form_blend_during_and_after_its_window() {
    let (a, f, psi0, psi1) = (
        30f64.to_radians(),
        1.3,
        4f64.to_radians(),
        -9f64.to_radians(),
    );
    let start = params(30.0, f, 4.0);
    let mut g = CommandedGait::paper(GaitKind::Turning, N, start).unwrap();
    let (t_c, w) = (2.37, g.blend_s());
    g.set_params(t_c, GaitKind::Turning, params(30.0, f, -9.0))
        .unwrap();
    let lag = one_wavelength_phase_lag(N);
    for t in [
        t_c,
        t_c + 0.13 * w,
        t_c + 0.5 * w,
        t_c + 0.91 * w,
        t_c + w,
        t_c + 3.7,
    ] {
        let (p, v, acc) = eval(&g, t);
        let (s, ds, dds) = smoothstep5(t, t_c, w);
        let omega = TAU * f;
        for k in 0..N - 1 {
            let theta = omega * t + (N - 1 - k) as f64 * lag;
            let expected = a * theta.sin() + psi0 + (psi1 - psi0) * s;
            let rate = a * omega * theta.cos() + (psi1 - psi0) * ds;
            let accel = -a * omega * omega * theta.sin() + (psi1 - psi0) * dds;
            assert_relative_eq!(p[k], expected, epsilon = 1e-12);
            assert_relative_eq!(v[k], rate, epsilon = 1e-11);
            assert_relative_eq!(acc[k], accel, epsilon = 1e-10);
        }
        let mut only = vec![0.0; N - 1];
        g.angles(t, &mut only).unwrap();
        for k in 0..N - 1 {
            assert_eq!(only[k], p[k], "angles() and evaluate() agree exactly");
        }
    }
}
