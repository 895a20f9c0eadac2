//! Property tests of the metrics over amplitude, frequency, odd N and phi_lag > 0 (viscous law,
//! dynamic model, to a tight steady state).

use gaits::GaitKind;
use nereis_metrics::{CycleMetrics, GaitSpec, Law, Robot, Scenario, SimulationSpec, SteadyOptions};
use proptest::prelude::*;

fn tight() -> SteadyOptions {
    SteadyOptions {
        cycle_rtol: 1e-7,
        atol_stride: 1e-10,
        atol_power: 1e-12,
        atol_force: 1e-12,
        atol_heading: 1e-10,
        ..SteadyOptions::default()
    }
}

fn steady(links: usize, law: Law, gait: GaitSpec) -> (CycleMetrics, f64) {
    steady_from(links, law, gait, 0.0)
}

/// Steady metrics of cycles starting at `start` (s) past a whole number of periods: the mirror
/// image of a gait is, in general, a time-shifted copy of the flipped gait, and the cycle windows
/// (and the time grid) must be shifted to match for the two discrete runs to be mirror images.
fn steady_from(links: usize, law: Law, gait: GaitSpec, start: f64) -> (CycleMetrics, f64) {
    let s = Scenario {
        robot: Robot {
            links,
            ..Robot::default()
        },
        substrate: law.into(),
        gait,
        simulation: SimulationSpec::default().with_steady(tight()),
        ..Scenario::default()
    };
    let body_length = s.robot.links as f64 * s.robot.length_m;
    let (mut model, wave) = s.build().expect("the scenario builds");
    model.advance_to(start).expect("the run starts");
    let state = nereis_metrics::run_to_steady(model.as_mut(), wave, &s.simulation.steady())
        .expect("the scenario runs");
    (
        *state
            .steady_metrics()
            .expect("viscous runs reach the steady state"),
        body_length,
    )
}

/// The time `delta` in `[0, T)` with `flipped(t) = mirror(t - delta)` up to whole periods, for a
/// gait (6) whose mirror image (links relabelled from the other end) is
/// `-A sin(2 pi f t + k lag) - psi` on joint `k`, while the flipped gait is
/// `A sin(2 pi f t + (N - k) lag') + psi'`.
fn mirror_shift(f: f64, extra_phase: f64) -> f64 {
    let period = 1.0 / f;
    (extra_phase / (std::f64::consts::TAU * f)).rem_euclid(period)
}

fn forward(a: f64, f: f64, lag: f64) -> GaitSpec {
    GaitSpec {
        amplitude_deg: a,
        frequency_hz: f,
        phase_lag_rad: Some(lag),
        ..GaitSpec::paper(GaitKind::Forward, a)
    }
}

fn odd_links() -> impl Strategy<Value = usize> {
    prop::sample::select(vec![5usize, 7, 9, 11])
}

/// `|a - b| <= 1e-5 |b| + atol`: the tight steady tolerance leaves differences near 1e-7.
fn close(a: f64, b: f64, atol: f64) -> bool {
    (a - b).abs() <= 1e-5 * b.abs() + atol
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, ..ProptestConfig::default() })]

    /// Viscous c_T = c_N: no net stride, whatever the gait (model page §6 item 1).
    #[test]
    fn isotropic_viscous_gives_zero_stride(a in 10.0..50.0f64, f in 0.5..1.5f64, n in odd_links(),
                                           lag in 0.2..1.5f64, c in 0.05..1.0f64) {
        let (m, bl) = steady(n, Law::Viscous { c_t: c, c_n: c }, forward(a, f, lag));
        prop_assert!(m.stride_body_lengths.abs() < 1e-6, "S_L = {} BL", m.stride_body_lengths);
        prop_assert!(m.distance_m() < 1e-6 * bl);
    }

    /// c_T/c_N > 1 gives S_L > 0 (polychaete-like), c_T/c_N < 1 gives S_L < 0 (eel-like).
    #[test]
    fn direction_reverses_across_ratio_one(a in 10.0..50.0f64, f in 0.5..1.5f64, n in odd_links(),
                                            lag in 0.2..1.5f64, r in 1.2..4.0f64) {
        let (above, _) = steady(n, Law::Viscous { c_t: 0.22 * r, c_n: 0.22 }, forward(a, f, lag));
        let (below, _) = steady(n, Law::Viscous { c_t: 0.22, c_n: 0.22 * r }, forward(a, f, lag));
        prop_assert!(above.stride_m > 0.0, "ratio {r}: S_L = {}", above.stride_m);
        prop_assert!(below.stride_m < 0.0, "ratio 1/{r}: S_L = {}", below.stride_m);
    }

    /// Flipping phi_lag gives the mirror-image motion (links relabelled from the other end): the
    /// chain travels the other way along its body, S_L (relative to the wave) and P unchanged.
    #[test]
    fn flipping_phase_lag_mirrors_the_motion(a in 10.0..50.0f64, f in 0.5..1.5f64, n in odd_links(),
                                             lag in 0.2..1.5f64, r in prop::sample::select(vec![0.3, 0.6, 1.7, 3.0])) {
        let law = Law::Viscous { c_t: 0.22 * r, c_n: 0.22 };
        let (pos, bl) = steady(n, law.clone(), forward(a, f, lag));
        // Mirror: -A sin(wt + k lag) = A sin(wt + k lag + pi); flipped: A sin(wt + k lag - N lag).
        // flipped(t) = mirror(t - delta) with w delta = -(N lag + pi) (mod 2 pi).
        let delta = mirror_shift(f, n as f64 * lag + std::f64::consts::PI);
        let (neg, _) = steady_from(n, law, forward(a, f, -lag), delta);
        let along = |m: &CycleMetrics| m.displacement_m[0] * m.body_axis[0] + m.displacement_m[1] * m.body_axis[1];
        prop_assert!(along(&pos) * along(&neg) < 0.0, "d.e: {} vs {}", along(&pos), along(&neg));
        prop_assert!(close(neg.stride_m, pos.stride_m, 1e-9 * bl), "S_L {} vs {}", neg.stride_m, pos.stride_m);
        prop_assert!(close(neg.distance_m(), pos.distance_m(), 1e-9 * bl));
        prop_assert!(close(neg.power_w, pos.power_w, 1e-12), "P {} vs {}", neg.power_w, pos.power_w);
        prop_assert_ne!(neg.foremost_link, pos.foremost_link);
    }

    /// Flipping psi of a turning gait mirrors the motion: heading change and lateral
    /// displacement flip sign, S_L and P are unchanged.
    #[test]
    fn flipping_offset_mirrors_the_turn(a in 10.0..50.0f64, f in 0.5..1.5f64, n in odd_links(),
                                        lag in 0.2..1.5f64, psi in 2.0..10.0f64) {
        let law = Law::Viscous { c_t: 0.44, c_n: 0.22 };
        let turn = |psi| GaitSpec { kind: GaitKind::Turning.into(), offset_deg: psi, ..forward(a, f, lag) };
        let (left, bl) = steady(n, law.clone(), turn(psi));
        // Mirror of +psi: -A sin(wt + (N-k) lag) - psi = (the -psi gait)(t + T/2).
        let (right, _) = steady_from(n, law, turn(-psi), mirror_shift(f, std::f64::consts::PI));
        prop_assert!(left.heading_change_rad.abs() > 1e-6, "the gait turns: {}", left.heading_change_rad);
        prop_assert!(close(right.heading_change_rad, -left.heading_change_rad, 1e-10));
        prop_assert!(close(right.lateral_m, -left.lateral_m, 1e-9 * bl), "lateral {} vs {}", right.lateral_m, left.lateral_m);
        prop_assert!(close(right.stride_m, left.stride_m, 1e-9 * bl));
        prop_assert!(close(right.power_w, left.power_w, 1e-12));
    }
}
