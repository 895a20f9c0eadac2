//! Laws of the paper's gaits (model page §4), the serpenoid, the ramp, schedules, sampling and
//! limits.

mod common;

use std::f64::consts::{PI, TAU};
use std::sync::Arc;

use approx::assert_relative_eq;
use common::{assert_derivatives, central_diff, eval};
use gaits::*;
use proptest::prelude::*;

/// The four kinds with the link count each accepts.
fn gait_strategy() -> impl Strategy<Value = PaperGait> {
    (
        0usize..4,
        1usize..8,
        0.0..1.2f64,
        0.1..3.0f64,
        -3.0..3.0f64,
        -0.5..0.5f64,
    )
        .prop_map(|(k, m, a, f, lag, psi)| {
            let kind = [
                GaitKind::Forward,
                GaitKind::Turning,
                GaitKind::InPlaceRotation,
                GaitKind::ParallelParking,
            ][k];
            // odd N = 2m + 1 for (7)-(8); any N = m + 2 for (6)
            let links = if kind.needs_odd_links() {
                2 * m + 1
            } else {
                m + 2
            };
            let psi = if kind == GaitKind::Forward { 0.0 } else { psi };
            let p = GaitParams {
                amplitude_rad: a,
                frequency_hz: f,
                phase_lag_rad: lag,
                offset_rad: psi,
            };
            PaperGait::new(kind, links, p).unwrap()
        })
}

/// model page §4 written out literally, 1-based joint index, one `sin` per joint.
fn model_md_angle(g: &PaperGait, i: usize, t: f64) -> f64 {
    let n = g.links() as f64;
    let p = g.params();
    let (a, w, lag, psi) = (
        p.amplitude_rad,
        TAU * p.frequency_hz,
        p.phase_lag_rad,
        p.offset_rad,
    );
    let i = i as f64;
    let m = (n - 1.0) / 2.0;
    match g.kind() {
        GaitKind::Forward | GaitKind::Turning => a * (w * t + (n - i) * lag).sin() + psi,
        GaitKind::InPlaceRotation if i <= m => a * (w * t + (i - m) * lag).sin() - psi,
        GaitKind::ParallelParking if i <= m => a * (w * t + (i - m) * lag).sin() + psi,
        _ => a * (w * t + (m + 1.0 - i) * lag).sin() + psi,
    }
}

/// Tolerances for the central-difference check of a sinusoid of amplitude `a`, angular
/// frequency `w`: 100 x the truncation error `h² a w³ / 6` (resp. `a w⁴`) plus round-off.
fn fd_tolerances(a: f64, w: f64, h: f64) -> (f64, f64) {
    let round = 1e-15 / h;
    (
        100.0 * h * h * a * w.powi(3) / 6.0 + 10.0 * round,
        100.0 * h * h * a * w.powi(4) / 6.0 + 10.0 * round * w,
    )
}

proptest! {
    #[test]
    fn angles_match_model_md_formulas(g in gait_strategy(), t in -20.0..20.0f64) {
        let (p, v, acc) = eval(&g, t);
        let w = TAU * g.frequency_hz();
        for k in 0..g.joint_count() {
            let i = k + 1;
            let expected = model_md_angle(&g, i, t);
            prop_assert!((p[k] - expected).abs() < 1e-12, "slot {k}: {} vs {expected}", p[k]);
            // closed-form second derivative: -(2 pi f)^2 (phi - psi_i)
            let psi_i = g.as_serpenoid().offsets_rad()[k];
            prop_assert!((acc[k] + w * w * (expected - psi_i)).abs() < 1e-10 * (1.0 + w * w));
            prop_assert!(v[k].abs() <= g.max_abs_velocity() * (1.0 + 1e-12) + 1e-15);
            prop_assert!(p[k].abs() <= g.max_abs_angle() * (1.0 + 1e-12) + 1e-15);
        }
    }

    #[test]
    fn derivatives_match_central_differences(g in gait_strategy(), t in -10.0..10.0f64) {
        let h = 1e-5;
        let (tv, ta) = fd_tolerances(g.amplitude_rad(), TAU * g.frequency_hz(), h);
        assert_derivatives(&g, t, h, tv, ta);
        assert_derivatives(g.as_serpenoid(), t, h, tv, ta);
    }

    #[test]
    fn serpenoid_derivatives_match_central_differences(
        a in proptest::collection::vec(0.0..1.0f64, 1..12),
        seed in 0.0..6.0f64,
        f in 0.1..3.0f64,
        t in -10.0..10.0f64,
    ) {
        let n = a.len();
        let phases: Vec<f64> = (0..n).map(|k| seed * k as f64 - 2.0).collect();
        let offsets: Vec<f64> = (0..n).map(|k| 0.1 * (seed + k as f64).sin()).collect();
        let w = Serpenoid::new(f, &a, &phases, &offsets).unwrap();
        let h = 1e-5;
        let (tv, ta) = fd_tolerances(1.0, TAU * f, h);
        assert_derivatives(&w, t, h, tv, ta);
    }

    #[test]
    fn ramped_derivatives_match_central_differences(g in gait_strategy(), cycles in 0.5..3.0f64, u in -0.2..1.3f64) {
        let period = 1.0 / g.frequency_hz();
        let ramped = g.clone().with_ramp(cycles).unwrap();
        let t = u * cycles * period;
        let h = 1e-5;
        // Bound the third/fourth derivatives: (w + c/T_r)^k with c = 10 covering s''' <= 60/T_r^3.
        let w_eff = TAU * g.frequency_hz() + 10.0 / (cycles * period);
        let scale = g.max_abs_angle().max(1e-3);
        let (tv, ta) = fd_tolerances(scale, w_eff, h);
        assert_derivatives(&ramped, t, h, tv * 10.0, ta * 10.0);
    }

    #[test]
    fn periodic_with_period_one_over_f(g in gait_strategy(), t in -50.0..50.0f64) {
        let period = g.period().unwrap();
        prop_assert_eq!(period, 1.0 / g.frequency_hz());
        let (p0, v0, a0) = eval(&g, t);
        let (p1, v1, a1) = eval(&g, t + period);
        let w = TAU * g.frequency_hz();
        // phase rounding of t + T is ~ 1e-16 |f t|; scaled by A w^k
        let tol = 1e-11 * (1.0 + w * w);
        for k in 0..g.joint_count() {
            prop_assert!((p0[k] - p1[k]).abs() < tol);
            prop_assert!((v0[k] - v1[k]).abs() < tol);
            prop_assert!((a0[k] - a1[k]).abs() < tol);
        }
    }

    #[test]
    fn sign_of_phase_lag_sets_crest_direction(
        links in 5usize..16,
        frac in 0.2..0.95f64,
        positive in any::<bool>(),
        f in 0.3..2.0f64,
        psi in -0.3..0.3f64,
    ) {
        // |lag| < 2 pi / (N - 1): the body holds less than one wavelength per joint spacing, so
        // the discrete crest cannot alias.
        let lag = frac * TAU / (links as f64 - 1.0) * if positive { 1.0 } else { -1.0 };
        let g = PaperGait::turning_rad(links, 0.5, f, lag, psi).unwrap();
        let crest = |t: f64| {
            let (p, _, _) = eval(&g, t);
            (0..p.len()).max_by(|&a, &b| p[a].total_cmp(&p[b])).unwrap() as i64
        };
        let dt = 0.05 * lag.abs() / (TAU * f);
        let (mut up, mut down) = (0, 0);
        let mut last = crest(0.0);
        let mut t = 0.0;
        while t < 2.0 / f {
            t += dt;
            let c = crest(t);
            match c - last { 1 => up += 1, -1 => down += 1, _ => {} }
            last = c;
        }
        if positive {
            prop_assert!(up > 0 && down == 0, "up {up} down {down}");
            prop_assert_eq!(g.wave_direction(), Some(WaveDirection::TowardsLinkN));
        } else {
            prop_assert!(down > 0 && up == 0, "up {up} down {down}");
            prop_assert_eq!(g.wave_direction(), Some(WaveDirection::TowardsLink1));
        }
    }

    #[test]
    fn rotation_and_parking_differ_only_in_first_half_offset_sign(
        m in 1usize..8, a in 0.0..1.0f64, f in 0.1..3.0f64, lag in -3.0..3.0f64, psi in -0.5..0.5f64, t in -5.0..5.0f64,
    ) {
        let links = 2 * m + 1;
        let rot = PaperGait::in_place_rotation_rad(links, a, f, lag, psi).unwrap();
        let park = PaperGait::parallel_parking_rad(links, a, f, lag, psi).unwrap();
        let (pr, vr, ar) = eval(&rot, t);
        let (pp, vp, ap) = eval(&park, t);
        for k in 0..links - 1 {
            // slots 0..M-1 hold joints 1..M (the first half)
            let expected_gap = if k < m { -2.0 * psi } else { 0.0 };
            prop_assert!((pr[k] - pp[k] - expected_gap).abs() < 1e-12);
            prop_assert!((vr[k] - vp[k]).abs() < 1e-12 * (1.0 + f));
            prop_assert!((ar[k] - ap[k]).abs() < 1e-12 * (1.0 + f * f * 40.0));
        }
        prop_assert_eq!(rot.wave_direction(), None);
    }

    #[test]
    fn zero_offset_rotation_and_parking_are_mirror_waves_with_zero_mean(
        m in 1usize..8, a in 0.0..1.0f64, f in 0.1..3.0f64, lag in -3.0..3.0f64, t in -5.0..5.0f64,
    ) {
        let links = 2 * m + 1;
        for g in [
            PaperGait::in_place_rotation_rad(links, a, f, lag, 0.0).unwrap(),
            PaperGait::parallel_parking_rad(links, a, f, lag, 0.0).unwrap(),
        ] {
            let (p, _, _) = eval(&g, t);
            // joint i and joint N - i (slots k and N - 2 - k) mirror each other
            for k in 0..links - 1 {
                prop_assert!((p[k] - p[links - 2 - k]).abs() < 1e-12);
            }
            // mean over a period, by the exact equispaced rule for a first-order trig polynomial
            let samples = 16;
            let mut mean = vec![0.0; links - 1];
            for s in 0..samples {
                let (q, _, _) = eval(&g, t + s as f64 / (samples as f64 * f));
                for k in 0..links - 1 { mean[k] += q[k] / samples as f64; }
            }
            prop_assert!(mean.iter().all(|x| x.abs() < 1e-12), "{mean:?}");
        }
    }

    #[test]
    fn paper_gait_agrees_with_its_serpenoid(g in gait_strategy(), t in -100.0..100.0f64) {
        let s: Serpenoid = g.clone().into();
        let (p, v, a) = eval(&g, t);
        // evaluate the serpenoid's own definition with one sin per joint
        let w = TAU * s.frequency_hz();
        let (ph, _, _) = eval(&s, t);
        for k in 0..g.joint_count() {
            let theta = w * t + s.phases_rad()[k];
            let direct = s.amplitudes_rad()[k] * theta.sin() + s.offsets_rad()[k];
            prop_assert!((ph[k] - direct).abs() < 1e-11 * (1.0 + t.abs()));
            prop_assert!((p[k] - ph[k]).abs() == 0.0);
            prop_assert!((v[k] - w * s.amplitudes_rad()[k] * theta.cos()).abs() < 1e-11 * (1.0 + t.abs()) * w);
            prop_assert!((a[k] + w * w * s.amplitudes_rad()[k] * theta.sin()).abs() < 1e-11 * (1.0 + t.abs()) * w * w);
        }
    }
}

#[test]
fn standing_and_mirror_waves_have_no_direction() {
    let lag = one_wavelength_phase_lag(11);
    assert_eq!(
        PaperGait::forward_rad(11, 0.5, 1.0, 0.0)
            .unwrap()
            .wave_direction(),
        None
    );
    assert_eq!(
        PaperGait::forward_rad(11, 0.5, 1.0, PI)
            .unwrap()
            .wave_direction(),
        None
    );
    // 2 pi - lag is the same wave as -lag
    assert_eq!(
        PaperGait::forward_rad(11, 0.5, 1.0, TAU - lag)
            .unwrap()
            .wave_direction(),
        Some(WaveDirection::TowardsLink1)
    );
    assert_eq!(
        PaperGait::parallel_parking_rad(11, 0.5, 1.0, lag, 0.1)
            .unwrap()
            .wave_direction(),
        None
    );
}

#[test]
fn degree_constructors_equal_radian_ones() {
    let lag = one_wavelength_phase_lag(11);
    let d = PaperGait::turning_deg(11, 30.0, 1.0, lag, 5.0).unwrap();
    let r = PaperGait::turning_rad(11, 30f64.to_radians(), 1.0, lag, 5f64.to_radians()).unwrap();
    assert_eq!(d, r);
    assert_eq!(
        PaperGait::forward_deg(7, 20.0, 2.0, 0.3).unwrap(),
        PaperGait::forward_rad(7, 20f64.to_radians(), 2.0, 0.3).unwrap()
    );
    assert_eq!(
        PaperGait::in_place_rotation_deg(7, 20.0, 2.0, 0.3, 4.0).unwrap(),
        PaperGait::new(
            GaitKind::InPlaceRotation,
            7,
            GaitParams::from_degrees(20.0, 2.0, 0.3f64.to_degrees(), 4.0)
        )
        .unwrap()
    );
    assert_eq!(
        PaperGait::parallel_parking_deg(7, 20.0, 2.0, 0.3, 4.0).unwrap(),
        PaperGait::parallel_parking_rad(7, 20f64.to_radians(), 2.0, 0.3, 4f64.to_radians())
            .unwrap()
    );
    assert_relative_eq!(one_wavelength_phase_lag(8), PI / 4.0);
}

#[test]
fn with_params_rebuilds_the_gait() {
    let g = PaperGait::turning_rad(9, 0.3, 1.0, 0.7, 0.1).unwrap();
    let g2 = g
        .with_amplitude_rad(0.5)
        .unwrap()
        .with_frequency_hz(2.0)
        .unwrap()
        .with_phase_lag_rad(-0.7)
        .unwrap()
        .with_offset_rad(0.2)
        .unwrap();
    assert_eq!(g2, PaperGait::turning_rad(9, 0.5, 2.0, -0.7, 0.2).unwrap());
    let fwd = PaperGait::forward_rad(9, 0.3, 1.0, 0.7).unwrap();
    assert_eq!(
        fwd.with_offset_rad(0.1),
        Err(GaitError::ForwardWithOffset { value: 0.1 })
    );
    assert_eq!(fwd.links(), 9);
    assert_eq!(fwd.kind(), GaitKind::Forward);
}

#[test]
fn bad_parameters_give_typed_errors() {
    assert_eq!(
        PaperGait::forward_rad(1, 0.5, 1.0, 0.5),
        Err(GaitError::TooFewLinks { links: 1 })
    );
    assert_eq!(
        PaperGait::forward_rad(0, 0.5, 1.0, 0.5),
        Err(GaitError::TooFewLinks { links: 0 })
    );
    assert!(PaperGait::forward_rad(2, 0.5, 1.0, 0.5).is_ok());
    assert!(PaperGait::forward_rad(8, 0.5, 1.0, 0.5).is_ok());
    assert_eq!(
        PaperGait::in_place_rotation_rad(8, 0.5, 1.0, 0.5, 0.1),
        Err(GaitError::EvenLinks {
            links: 8,
            kind: GaitKind::InPlaceRotation
        })
    );
    assert_eq!(
        PaperGait::parallel_parking_rad(10, 0.5, 1.0, 0.5, 0.1),
        Err(GaitError::EvenLinks {
            links: 10,
            kind: GaitKind::ParallelParking
        })
    );
    assert_eq!(
        PaperGait::parallel_parking_rad(2, 0.5, 1.0, 0.5, 0.1),
        Err(GaitError::EvenLinks {
            links: 2,
            kind: GaitKind::ParallelParking
        })
    );
    assert_eq!(
        PaperGait::forward_rad(5, 0.5, 0.0, 0.5),
        Err(GaitError::NonPositiveFrequency { value: 0.0 })
    );
    assert_eq!(
        PaperGait::forward_rad(5, 0.5, -1.0, 0.5),
        Err(GaitError::NonPositiveFrequency { value: -1.0 })
    );
    assert!(matches!(
        PaperGait::forward_rad(5, f64::NAN, 1.0, 0.5),
        Err(GaitError::NonFinite {
            name: "amplitude_rad",
            ..
        })
    ));
    assert!(matches!(
        PaperGait::forward_rad(5, 0.5, f64::INFINITY, 0.5),
        Err(GaitError::NonFinite { .. })
    ));
    assert!(matches!(
        PaperGait::forward_rad(5, 0.5, f64::NAN, 0.5),
        Err(GaitError::NonFinite { .. })
    ));
    assert!(matches!(
        PaperGait::turning_rad(5, 0.5, 1.0, f64::NAN, 0.1),
        Err(GaitError::NonFinite {
            name: "phase_lag_rad",
            ..
        })
    ));
    assert!(matches!(
        PaperGait::turning_rad(5, 0.5, 1.0, 0.5, f64::NEG_INFINITY),
        Err(GaitError::NonFinite {
            name: "offset_rad",
            ..
        })
    ));
    assert_eq!(
        PaperGait::forward_rad(5, -0.1, 1.0, 0.5),
        Err(GaitError::NegativeAmplitude { value: -0.1 })
    );
    assert_eq!(
        PaperGait::new(
            GaitKind::Forward,
            5,
            GaitParams {
                amplitude_rad: 0.1,
                frequency_hz: 1.0,
                phase_lag_rad: 0.1,
                offset_rad: 0.2
            }
        ),
        Err(GaitError::ForwardWithOffset { value: 0.2 })
    );
    assert!(matches!(
        Serpenoid::new(1.0, &[0.1, 0.2], &[0.0], &[0.0, 0.0]),
        Err(GaitError::ParameterLength {
            name: "phases_rad",
            expected: 2,
            found: 1
        })
    ));
    assert!(matches!(
        Serpenoid::new(1.0, &[], &[], &[]),
        Err(GaitError::TooFewLinks { .. })
    ));
}

#[test]
fn wrong_buffers_and_nan_time_are_errors_not_panics() {
    let g = PaperGait::forward_deg(11, 30.0, 1.0, 0.57).unwrap();
    let (mut p, mut v, mut a) = ([0.0; 10], [0.0; 10], [0.0; 10]);
    let mut short = [0.0; 9];
    assert_eq!(
        g.evaluate(0.0, &mut short, &mut v, &mut a),
        Err(GaitError::BufferLength {
            expected: 10,
            found: 9
        })
    );
    assert_eq!(
        g.evaluate(0.0, &mut p, &mut v, &mut short),
        Err(GaitError::BufferLength {
            expected: 10,
            found: 9
        })
    );
    assert_eq!(
        g.angles(0.0, &mut short),
        Err(GaitError::BufferLength {
            expected: 10,
            found: 9
        })
    );
    assert!(matches!(
        g.evaluate(f64::NAN, &mut p, &mut v, &mut a),
        Err(GaitError::NonFinite { name: "t", .. })
    ));
    assert!(matches!(
        g.angles(f64::INFINITY, &mut p),
        Err(GaitError::NonFinite { name: "t", .. })
    ));
    let ramped = g.clone().with_ramp(1.0).unwrap();
    assert!(matches!(
        ramped.angles(f64::NAN, &mut p),
        Err(GaitError::NonFinite { .. })
    ));
    assert_eq!(
        ramped.evaluate(0.0, &mut p, &mut short, &mut a),
        Err(GaitError::BufferLength {
            expected: 10,
            found: 9
        })
    );
}

#[test]
fn trait_objects_and_smart_pointers_forward() {
    let g = PaperGait::turning_deg(7, 25.0, 1.5, 0.8, 3.0).unwrap();
    let expected = eval(&g, 0.37);
    let boxed: Box<dyn ShapeTrajectory + Send + Sync> = Box::new(g.clone());
    let arc: Arc<dyn ShapeTrajectory> = Arc::new(g.clone());
    let by_ref: &dyn ShapeTrajectory = &&g;
    for t in [
        &*boxed as &dyn ShapeTrajectory,
        &*arc,
        by_ref,
        &Box::new(g.clone()),
        &Arc::new(g.clone()),
    ] {
        assert_eq!(eval(t, 0.37), expected);
        assert_eq!(t.joint_count(), 6);
        assert_eq!(t.period(), Some(1.0 / 1.5));
    }
}

#[test]
fn ramp_starts_straight_and_at_rest_and_reaches_the_full_gait() {
    let g = PaperGait::turning_deg(11, 30.0, 1.25, one_wavelength_phase_lag(11), 10.0).unwrap();
    let cycles = 3.0;
    let ramped = g.clone().with_ramp(cycles).unwrap();
    assert_eq!(ramped.period(), None);
    assert_relative_eq!(ramped.duration_s(), cycles / 1.25);
    for t in [-1.0, -1e-9, 0.0] {
        let (p, v, a) = eval(&ramped, t);
        assert!(p.iter().chain(&v).chain(&a).all(|&x| x == 0.0), "t = {t}");
    }
    // shortly after the start, angle ~ s(t) phi_g(0) with s ~ 10 u^3: third order in t
    let eps = 1e-3;
    let (p, v, _) = eval(&ramped, eps);
    let u = eps / ramped.duration_s();
    assert!(
        p.iter()
            .all(|x| x.abs() <= 10.0 * u.powi(3) * g.max_abs_angle() * 1.01)
    );
    assert!(v.iter().all(|x| x.abs()
        <= 40.0 * u * u / ramped.duration_s() * g.max_abs_angle()
            + 10.0 * u.powi(3) * g.max_abs_velocity()));
    // after `cycles` periods it is the gait itself, exactly
    let end = ramped.duration_s();
    for t in [end, end + 1e-9, 7.3, 100.0] {
        assert_eq!(eval(&ramped, t), eval(&g, t), "t = {t}");
    }
    // halfway through, the scale is exactly 1/2 (quintic smoothstep symmetry)
    let (s, _, _) = ramped.scale(ramped.duration_s() / 2.0);
    assert_relative_eq!(s, 0.5, epsilon = 1e-15);
    // C2 across the end of the ramp
    let te = ramped.duration_s();
    let (p0, v0, a0) = eval(&ramped, te - 1e-9);
    let (p1, v1, a1) = eval(&ramped, te + 1e-9);
    for k in 0..10 {
        assert!(
            (p0[k] - p1[k]).abs() < 1e-7
                && (v0[k] - v1[k]).abs() < 1e-6
                && (a0[k] - a1[k]).abs() < 1e-5
        );
    }
    assert!(matches!(
        g.clone().with_ramp(0.0),
        Err(GaitError::NonPositive { .. })
    ));
    assert!(matches!(
        g.clone().with_ramp(f64::NAN),
        Err(GaitError::NonFinite { .. })
    ));
    assert!(matches!(
        Ramped::over_cycles(g.clone().with_ramp(1.0).unwrap(), 1.0),
        Err(GaitError::NotPeriodic { .. })
    ));
    assert!(Ramped::over_seconds(g, 2.0).is_ok());
}

fn test_schedule() -> Schedule {
    let lag = one_wavelength_phase_lag(11);
    let forward = PaperGait::forward_deg(11, 30.0, 1.0, lag).unwrap();
    let turning = PaperGait::turning_deg(11, 30.0, 1.0, lag, 10.0).unwrap();
    let rotation = PaperGait::in_place_rotation_deg(11, 25.0, 1.5, lag, 15.0).unwrap();
    let parking = PaperGait::parallel_parking_deg(11, 20.0, 0.5, -lag, 10.0).unwrap();
    Schedule::new(forward, SegmentDuration::Cycles(3.0))
        .unwrap()
        .then(turning, SegmentDuration::Cycles(2.0))
        .unwrap()
        .then_with_blend(rotation, SegmentDuration::Seconds(1.5), Blend::Seconds(0.2))
        .unwrap()
        .then_with_blend(parking, SegmentDuration::Cycles(1.0), Blend::Cycles(1.0))
        .unwrap()
}

#[test]
fn schedule_is_c2_across_every_switch_and_blend_end() {
    let s = test_schedule();
    assert_eq!(s.segment_count(), 4);
    assert_relative_eq!(s.duration_s(), 3.0 + 2.0 + 1.5 + 2.0);
    let switches = [3.0, 5.0, 6.5];
    let ends = [3.5, 5.2, 8.5];
    let eps = 1e-11;
    for t in switches.iter().chain(&ends) {
        let (p0, v0, a0) = eval(&s, t - eps);
        let (p1, v1, a1) = eval(&s, t + eps);
        for k in 0..10 {
            // jumps bounded by 2 eps sup|next derivative|, with sup|phi'''| < 1e5 here
            assert!((p0[k] - p1[k]).abs() < 1e-9, "angle jump at {t}");
            assert!((v0[k] - v1[k]).abs() < 1e-8, "velocity jump at {t}");
            assert!(
                (a0[k] - a1[k]).abs() < 1e-5,
                "acceleration jump at {t}: {} {}",
                a0[k],
                a1[k]
            );
        }
    }
    // An unblended switch would jump: the turning offset alone is 10 deg.
    let lag = one_wavelength_phase_lag(11);
    let fwd = PaperGait::forward_deg(11, 30.0, 1.0, lag).unwrap();
    let turn = PaperGait::turning_deg(11, 30.0, 1.0, lag, 10.0).unwrap();
    assert_eq!(
        eval(&s, 3.0).0,
        eval(&fwd, 3.0).0,
        "blend starts on the outgoing gait"
    );
    assert_eq!(
        eval(&s, 3.5),
        eval(&turn, 0.5),
        "blend ends on the incoming gait (local time)"
    );
    assert_eq!(eval(&s, 1.2), eval(&fwd, 1.2));
    assert_eq!(s.segment_index(-1.0), 0);
    assert_eq!(s.segment_index(5.0), 2);
    assert_eq!(s.segment_index(100.0), 3);
    assert_eq!(s.blend_s(1), Some(0.5));
    assert_eq!(s.segment_start_s(3), Some(6.5));
    assert_eq!(s.period(), None);
}

#[test]
fn schedule_derivatives_match_central_differences_in_and_out_of_blends() {
    let s = test_schedule();
    let h = 1e-5;
    // sup|phi'''| (blend with w = 0.2 s: b''' ~ 60/w^3 times a jump of ~1 rad) ~ 1e4; x h^2/6 ~ 2e-7
    for t in [
        0.3, 3.01, 3.25, 3.49, 4.2, 5.05, 5.1, 5.19, 6.0, 6.6, 7.3, 8.4, 10.0,
    ] {
        assert_derivatives(&s, t, h, 1e-5, 1e-4);
    }
}

#[test]
fn schedule_rejects_bad_segments() {
    let g5 = PaperGait::forward_deg(5, 30.0, 1.0, 0.5).unwrap();
    let g7 = PaperGait::forward_deg(7, 30.0, 1.0, 0.5).unwrap();
    let s = Schedule::new(g5.clone(), SegmentDuration::Cycles(1.0)).unwrap();
    assert!(matches!(
        s.then(g7, SegmentDuration::Cycles(1.0)),
        Err(GaitError::JointCountMismatch {
            segment: 1,
            expected: 4,
            found: 6
        })
    ));
    assert!(matches!(
        Schedule::new(g5.clone(), SegmentDuration::Cycles(0.0)),
        Err(GaitError::NonPositive { .. })
    ));
    assert!(matches!(
        Schedule::new(g5.clone(), SegmentDuration::Seconds(-1.0)),
        Err(GaitError::NonPositive { .. })
    ));
    assert!(matches!(
        Schedule::new(g5.clone(), SegmentDuration::Seconds(f64::NAN)),
        Err(GaitError::NonFinite { .. })
    ));
    let s = Schedule::new(g5.clone(), SegmentDuration::Cycles(1.0)).unwrap();
    assert!(matches!(
        s.then(g5.clone(), SegmentDuration::Seconds(0.3)),
        Err(GaitError::BlendTooLong { segment: 1, .. })
    ));
    let ramped = g5.clone().with_ramp(1.0).unwrap();
    let s = Schedule::new(g5.clone(), SegmentDuration::Cycles(1.0)).unwrap();
    assert!(matches!(
        s.then(ramped.clone(), SegmentDuration::Seconds(3.0)),
        Err(GaitError::NotPeriodic { .. })
    ));
    assert!(matches!(
        Schedule::new(ramped, SegmentDuration::Cycles(1.0)),
        Err(GaitError::NotPeriodic { .. })
    ));
    let big = PaperGait::forward_deg(MAX_SCHEDULE_JOINTS + 2, 30.0, 1.0, 0.5).unwrap();
    assert!(matches!(
        Schedule::new(big, SegmentDuration::Cycles(1.0)),
        Err(GaitError::TooManyJoints { .. })
    ));
    let s = Schedule::new(g5, SegmentDuration::Cycles(1.0)).unwrap();
    let mut short = [0.0; 3];
    assert!(matches!(
        s.angles(0.1, &mut short),
        Err(GaitError::BufferLength {
            expected: 4,
            found: 3
        })
    ));
}

#[test]
fn sampler_frame_times_come_from_the_index() {
    let g = PaperGait::turning_deg(11, 30.0, 1.0, 0.57, 5.0).unwrap();
    let rate = 60.0;
    let mut sampler = Sampler::new(&g, rate, 2.5).unwrap();
    let mut phi = [0.0; 10];
    for k in 0..100u64 {
        let t = sampler.next_frame(&mut phi).unwrap();
        assert_eq!(t, 2.5 + k as f64 / rate);
        assert_eq!(phi.to_vec(), eval(&g, t).0);
    }
    // far into a run: no accumulated drift
    sampler.seek(3_600 * 60 * 10);
    let t = sampler.next_frame(&mut phi).unwrap();
    assert_eq!(t, 2.5 + 36_000.0);
    let (mut v, mut a) = ([0.0; 10], [0.0; 10]);
    let t = sampler.next_state(&mut phi, &mut v, &mut a).unwrap();
    assert_eq!((phi.to_vec(), v.to_vec(), a.to_vec()), eval(&g, t));
    // a failed call does not advance the counter
    let k = sampler.next_index();
    assert!(sampler.next_frame(&mut [0.0; 3]).is_err());
    assert_eq!(sampler.next_index(), k);
    let frames = sample_frames(&g, 10.0, 0.0, 25).unwrap();
    assert_eq!(frames.len(), 25);
    assert_eq!(frames[24].time_s, 2.4);
    assert_eq!(frames[24].angles_rad, eval(&g, 2.4).0);
    assert!(matches!(
        Sampler::new(&g, 0.0, 0.0),
        Err(GaitError::NonPositive { .. })
    ));
    assert!(matches!(
        Sampler::new(&g, 10.0, f64::NAN),
        Err(GaitError::NonFinite { .. })
    ));
}

#[test]
fn limit_check_reports_the_first_crossing_from_the_closed_form() {
    let (a, f, lag, psi) = (0.5, 1.0, 0.9, 0.1);
    let g = PaperGait::turning_rad(7, a, f, lag, psi).unwrap();
    let cap = 0.5; // below A + |psi| = 0.6
    let limits = vec![
        JointLimits {
            angle_min: -10.0,
            angle_max: cap,
            velocity_max: f64::INFINITY
        };
        6
    ];
    // Closed form: joint i exceeds the cap when sin(2 pi f t + (N - i) lag) > (cap - psi) / A.
    let r = ((cap - psi) / a).asin();
    let w = TAU * f;
    let (mut t_star, mut joint_star) = (f64::INFINITY, 0);
    for k in 0..6 {
        let phase = (7 - (k + 1)) as f64 * lag;
        let inside = ((phase - r).rem_euclid(TAU)) < PI - 2.0 * r;
        let tk = if inside {
            0.0
        } else {
            (r - phase).rem_euclid(TAU) / w
        };
        if tk < t_star {
            t_star = tk;
            joint_star = k;
        }
    }
    let dt = 1e-4;
    match check_limits(&g, &limits, 0.0, 2.0, dt) {
        Err(GaitError::LimitViolation {
            joint,
            time,
            value,
            limit,
            kind,
        }) => {
            assert_eq!(kind, LimitKind::AngleAboveMax);
            assert_eq!(joint, joint_star);
            assert!(
                time >= t_star && time < t_star + dt + 1e-12,
                "{time} vs {t_star}"
            );
            assert!(value > cap);
            assert_eq!(limit, cap);
        }
        other => panic!("expected a violation, got {other:?}"),
    }
    // Exact check agrees on which joint and (up to sampling) when the peak is attained.
    assert!(matches!(
        g.check_limits_exact(&limits),
        Err(GaitError::LimitViolation {
            kind: LimitKind::AngleAboveMax,
            ..
        })
    ));
    // At the analytic bound A + |psi| and 2 pi f A nothing is violated.
    let ok =
        vec![JointLimits::symmetric(g.max_abs_angle() + 1e-12, g.max_abs_velocity() + 1e-12); 6];
    assert_eq!(check_limits(&g, &ok, 0.0, 3.0, 1e-3), Ok(()));
    assert_eq!(g.check_limits_exact(&ok), Ok(()));
    // Velocity limit just under 2 pi f A.
    let slow = vec![JointLimits::symmetric(1.0, 0.99 * g.max_abs_velocity()); 6];
    assert!(matches!(
        check_limits(&g, &slow, 0.0, 1.0, 1e-3),
        Err(GaitError::LimitViolation {
            kind: LimitKind::Velocity,
            ..
        })
    ));
    match g.check_limits_exact(&slow) {
        Err(GaitError::LimitViolation {
            joint: 0,
            time,
            value,
            kind: LimitKind::Velocity,
            ..
        }) => {
            assert_relative_eq!(value, g.max_abs_velocity());
            let (_, v, _) = eval(&g, time);
            assert_relative_eq!(v[0], g.max_abs_velocity(), max_relative = 1e-12);
        }
        other => panic!("{other:?}"),
    }
    // Lower limit, exact time of the minimum.
    let high_floor = vec![
        JointLimits {
            angle_min: -0.3,
            angle_max: 1.0,
            velocity_max: 100.0
        };
        6
    ];
    match g.check_limits_exact(&high_floor) {
        Err(GaitError::LimitViolation {
            joint: 0,
            time,
            value,
            kind: LimitKind::AngleBelowMin,
            ..
        }) => {
            assert_relative_eq!(value, psi - a);
            assert_relative_eq!(eval(&g, time).0[0], psi - a, epsilon = 1e-12);
            assert!((0.0..1.0 / f).contains(&time));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn limit_check_rejects_bad_input() {
    let g = PaperGait::forward_rad(5, 0.5, 1.0, 0.5).unwrap();
    let good = vec![JointLimits::unlimited(); 4];
    assert!(matches!(
        check_limits(&g, &good[..3], 0.0, 1.0, 0.1),
        Err(GaitError::ParameterLength { name: "limits", .. })
    ));
    let mut bad = good.clone();
    bad[2].angle_min = 1.0;
    bad[2].angle_max = 0.0;
    assert!(matches!(
        check_limits(&g, &bad, 0.0, 1.0, 0.1),
        Err(GaitError::InvalidLimits { joint: 2, .. })
    ));
    bad[2] = JointLimits::symmetric(1.0, f64::NAN);
    assert!(matches!(
        g.check_limits_exact(&bad),
        Err(GaitError::InvalidLimits { joint: 2, .. })
    ));
    bad[2] = JointLimits::symmetric(1.0, -1.0);
    assert!(matches!(
        check_limits(&g, &bad, 0.0, 1.0, 0.1),
        Err(GaitError::InvalidLimits { joint: 2, .. })
    ));
    assert!(matches!(
        check_limits(&g, &good, 1.0, 0.0, 0.1),
        Err(GaitError::InvalidTimeRange { .. })
    ));
    assert!(matches!(
        check_limits(&g, &good, 0.0, 1e300, 1e-3),
        Err(GaitError::InvalidTimeRange { .. })
    ));
    assert!(matches!(
        check_limits(&g, &good, 0.0, 1.0, 0.0),
        Err(GaitError::NonPositive { name: "dt", .. })
    ));
    assert!(matches!(
        check_limits(&g, &good, f64::NAN, 1.0, 0.1),
        Err(GaitError::NonFinite { .. })
    ));
    assert_eq!(check_limits(&g, &good, 0.0, 0.0, 0.1), Ok(()));
}

#[test]
fn central_diff_helper_is_exact_on_quadratics() {
    // The helper itself can fail: on g(t) = t^2 its error is round-off only.
    let d = central_diff(|t, out| out[0] = t * t, 1.5, 1e-3, 1);
    assert_relative_eq!(d[0], 3.0, epsilon = 1e-9);
}

#[cfg(feature = "serde")]
#[test]
fn serde_round_trip_rebuilds_and_validates() {
    let g = PaperGait::turning_deg(11, 30.0, 1.0, 0.57, 5.0).unwrap();
    let json = serde_json::to_string(&g).unwrap();
    let back: PaperGait = serde_json::from_str(&json).unwrap();
    assert_eq!(back, g);
    let bad = json.replace("\"links\":11", "\"links\":1");
    assert!(serde_json::from_str::<PaperGait>(&bad).is_err());
}

/// The serpenoid serialises as its definition and is validated when read back; gait kinds have
/// one spelling (serde, `name`, `FromStr`).
#[cfg(feature = "serde")]
#[test]
fn serpenoid_serde_and_one_spelling_per_kind() {
    use gaits::{GaitKind, Serpenoid};
    let w = Serpenoid::new(2.0, &[0.5, 0.4], &[0.0, 1.0], &[0.0, 0.1]).unwrap();
    let json = serde_json::to_string(&w).unwrap();
    assert_eq!(
        json,
        r#"{"frequency_hz":2.0,"amplitudes_rad":[0.5,0.4],"phases_rad":[0.0,1.0],"offsets_rad":[0.0,0.1]}"#
    );
    assert_eq!(serde_json::from_str::<Serpenoid>(&json).unwrap(), w);
    let bad =
        r#"{"frequency_hz":-1.0,"amplitudes_rad":[0.5],"phases_rad":[0.0],"offsets_rad":[0.0]}"#;
    assert!(serde_json::from_str::<Serpenoid>(bad).is_err());
    for k in GaitKind::ALL {
        let text = serde_json::to_string(&k).unwrap();
        assert_eq!(text, format!("\"{}\"", k.name()));
        assert_eq!(k.name().parse::<GaitKind>().unwrap(), k);
    }
    assert_eq!(GaitKind::InPlaceRotation.name(), "rotation");
    assert!("InPlaceRotation".parse::<GaitKind>().is_err());
}
