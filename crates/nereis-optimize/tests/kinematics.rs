//! The marker metrics against `nereis-metrics`' centre-of-mass metrics, and their laws.

use approx::assert_abs_diff_eq;
use nereis::gaits::GaitKind;
use nereis::metrics::{GaitSpec, Law, Scenario};
use nereis_optimize::{
    MarkerTracks, OptimizeError, cycle_kinematics, measure_cycles, simulate_tracks,
};
use proptest::prelude::*;

fn turning() -> Scenario {
    let mut s = Scenario::new(
        Law::Viscous {
            c_t: 0.44,
            c_n: 0.22,
        },
        GaitSpec {
            kind: GaitKind::Turning.into(),
            offset_deg: 10.0,
            ..GaitSpec::default()
        },
    );
    s.simulation.max_cycles = 8;
    s.simulation.min_cycles = 8;
    s
}

/// With a marker on every link centre (identical links), the markers' centroid is the centre
/// of mass and the tail-to-head marker vector is the metrics crate's axis, so stride, lateral
/// displacement and axis agree with `CycleMeter`'s to rounding; the heading change (central
/// link there, whole-body rotation here) agrees in the steady cycle.
#[test]
fn all_link_markers_reproduce_the_centre_of_mass_metrics() {
    for s in [
        Scenario::new(
            Law::Viscous {
                c_t: 0.22,
                c_n: 0.44,
            },
            GaitSpec::default(),
        ),
        turning(),
    ] {
        let outcome = s.run().unwrap();
        let n = s.robot.links;
        let links: Vec<usize> = (0..n).collect();
        let (tracks, period, wave) = simulate_tracks(&s, &links, outcome.state.cycles).unwrap();
        let measured = measure_cycles(&tracks, period, wave, 0).unwrap();
        assert_eq!(measured.len(), outcome.state.cycles);
        for (k, m) in measured.iter().zip(&outcome.state.series) {
            assert_abs_diff_eq!(k.stride_m, m.stride_m, epsilon = 1e-12);
            assert_abs_diff_eq!(k.lateral_m, m.lateral_m, epsilon = 1e-12);
            assert_abs_diff_eq!(k.body_axis[0], m.body_axis[0], epsilon = 1e-12);
            assert_abs_diff_eq!(k.body_axis[1], m.body_axis[1], epsilon = 1e-12);
        }
        let (k, m) = (
            measured.last().unwrap(),
            outcome.state.series.last().unwrap(),
        );
        assert_abs_diff_eq!(k.heading_change_rad, m.heading_change_rad, epsilon = 1e-5);
    }
}

fn sample_tracks() -> MarkerTracks {
    // Two markers 0.3 m apart, the body moving +x at 0.1 m/s with a wobble, rotating slowly.
    let times: Vec<f64> = (0..=40).map(|k| k as f64 * 0.05).collect();
    let pos = |t: f64, along: f64| {
        let a = 0.2 * t;
        let c = [0.1 * t, 0.01 * (6.0 * t).sin()];
        [c[0] + along * a.cos(), c[1] + along * a.sin()]
    };
    MarkerTracks {
        links: vec![0, 8],
        xy: vec![
            times.iter().map(|&t| pos(t, -0.15)).collect(),
            times.iter().map(|&t| pos(t, 0.15)).collect(),
        ],
        times,
    }
}

#[test]
fn a_rigid_rotation_over_a_cycle_is_the_heading_change() {
    let k = cycle_kinematics(&sample_tracks(), 1.0, None, 0).unwrap();
    assert_abs_diff_eq!(k.heading_change_rad, 0.2, epsilon = 1e-12);
    // The centroid moves 0.1 m along x in one second (the wobble's 6 rad/s is not periodic
    // in 1 s: its part is 0.01 sin 6).
    assert_abs_diff_eq!(k.displacement_m[0], 0.1, epsilon = 1e-12);
    assert_abs_diff_eq!(k.displacement_m[1], 0.01 * 6f64.sin(), epsilon = 1e-12);
}

#[test]
fn unusable_tracks_are_typed_errors() {
    let mut one = sample_tracks();
    one.links = vec![3, 3];
    assert!(matches!(
        cycle_kinematics(&one, 1.0, None, 0),
        Err(OptimizeError::InvalidTracks(_))
    ));
    assert!(matches!(
        cycle_kinematics(&sample_tracks(), 1.0, None, 2),
        Err(OptimizeError::TooShort { .. })
    ));
    let mut ragged = sample_tracks();
    ragged.xy[1].pop();
    let e = cycle_kinematics(&ragged, 1.0, None, 0).unwrap_err();
    assert!(e.to_string().contains("samples"), "{e}");
}

proptest! {
    /// Stride, lateral displacement and heading change do not depend on the frame the camera
    /// reports in (a rigid motion of the whole record).
    #[test]
    fn metrics_are_invariant_under_a_rigid_motion(
        angle in -3.1f64..3.1, dx in -5.0f64..5.0, dy in -5.0f64..5.0,
    ) {
        let t = sample_tracks();
        let (c, s) = (angle.cos(), angle.sin());
        let mut moved = t.clone();
        for track in &mut moved.xy {
            for p in track.iter_mut() {
                *p = [c * p[0] - s * p[1] + dx, s * p[0] + c * p[1] + dy];
            }
        }
        let a = cycle_kinematics(&t, 1.0, None, 0).unwrap();
        let b = cycle_kinematics(&moved, 1.0, None, 0).unwrap();
        prop_assert!((a.stride_m - b.stride_m).abs() < 1e-12);
        prop_assert!((a.lateral_m - b.lateral_m).abs() < 1e-12);
        prop_assert!((a.heading_change_rad - b.heading_change_rad).abs() < 1e-12);
    }
}
