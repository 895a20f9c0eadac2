//! Laws of the group SE(2): axioms, exp/log, adjoint, duality, conversions. Each law is
//! checked against an independent formulation (3x3 homogeneous matrices, nalgebra's
//! `Isometry2` and matrix exponential, central differences), never against this crate's own
//! output.

mod common;

use std::f64::consts::{FRAC_PI_2, PI};

use approx::assert_relative_eq;
use common::{EDGE_ANGLES, FD_TOL, H, angle, derivative, pose, twist, twist_within, wrench};
use lie_se2::{Pose, Se2Error, Twist, Wrench};
use nalgebra::{Isometry2, Matrix3, Vector2, Vector3};
use proptest::prelude::*;

/// Round-off budget for compositions of a few poses with `|t| < 5` m.
const TOL: f64 = 1e-12;

proptest! {
    #[test]
    fn composition_is_associative(a in pose(), b in pose(), c in pose()) {
        assert_relative_eq!((a * b) * c, a * (b * c), epsilon = TOL);
    }

    #[test]
    fn identity_is_neutral(a in pose()) {
        assert_relative_eq!(a * Pose::identity(), a, epsilon = 0.0);
        assert_relative_eq!(Pose::identity() * a, a, epsilon = 0.0);
    }

    #[test]
    fn inverse_is_two_sided(a in pose()) {
        assert_relative_eq!(a * a.inverse(), Pose::identity(), epsilon = TOL);
        assert_relative_eq!(a.inverse() * a, Pose::identity(), epsilon = TOL);
    }

    #[test]
    fn compose_and_inverse_match_homogeneous_matrices(a in pose(), b in pose()) {
        assert_relative_eq!((a * b).to_matrix(), a.to_matrix() * b.to_matrix(), epsilon = TOL);
        let inv = a.to_matrix().try_inverse().expect("rigid transforms are invertible");
        assert_relative_eq!(a.inverse().to_matrix(), inv, epsilon = TOL);
    }

    #[test]
    fn compose_matches_nalgebra_isometry(a in pose(), b in pose(), p in (-5.0..5.0f64, -5.0..5.0f64)) {
        let (ia, ib): (Isometry2<f64>, Isometry2<f64>) = (a.into(), b.into());
        assert_relative_eq!(a * b, Pose::from(ia * ib), epsilon = TOL);
        let p = Vector2::new(p.0, p.1);
        assert_relative_eq!(a.act_point(p), (ia * nalgebra::Point2::from(p)).coords, epsilon = TOL);
        assert_relative_eq!(a.act_vector(p), ia * p, epsilon = TOL);
    }

    #[test]
    fn action_matches_homogeneous_coordinates(a in pose(), p in (-5.0..5.0f64, -5.0..5.0f64)) {
        let m = a.to_matrix();
        let point = m * Vector3::new(p.0, p.1, 1.0);
        let vector = m * Vector3::new(p.0, p.1, 0.0);
        assert_relative_eq!(a.act_point(Vector2::new(p.0, p.1)), point.xy(), epsilon = TOL);
        assert_relative_eq!(a.act_vector(Vector2::new(p.0, p.1)), vector.xy(), epsilon = TOL);
    }

    #[test]
    fn exp_of_log_is_identity_map(a in pose()) {
        assert_relative_eq!(Pose::exp(&a.log()), a, epsilon = TOL);
    }

    #[test]
    fn log_of_exp_is_identity_map_below_half_turn(xi in twist_within(PI - 1e-9)) {
        assert_relative_eq!(Pose::exp(&xi).log(), xi, epsilon = TOL);
    }

    #[test]
    fn exp_matches_matrix_exponential(xi in twist_within(2.0 * PI)) {
        assert_relative_eq!(Pose::exp(&xi).to_matrix(), xi.hat().exp(), epsilon = 1e-11);
    }

    #[test]
    fn theta_is_in_half_open_range(a in pose()) {
        let t = a.theta();
        prop_assert!(t > -PI && t <= PI, "theta = {t}");
        assert_relative_eq!(Pose::new(a.x(), a.y(), t), a, epsilon = TOL);
    }

    #[test]
    fn exp_is_a_one_parameter_subgroup(xi in twist_within(2.0 * PI), s in -2.0..2.0f64, t in -2.0..2.0f64) {
        assert_relative_eq!(Pose::exp(&(xi * s)) * Pose::exp(&(xi * t)), Pose::exp(&(xi * (s + t))), epsilon = 1e-11);
    }

    #[test]
    fn derivative_of_exp_is_left_and_right_translated_hat(xi in twist_within(2.0 * PI), t in -1.0..1.0f64) {
        // d/dt exp(t xi) = exp(t xi) hat(xi) = hat(xi) exp(t xi).
        let fd = derivative(|s| Pose::exp(&(xi * s)).to_matrix(), t, H);
        let g = Pose::exp(&(xi * t)).to_matrix();
        assert_relative_eq!(fd, g * xi.hat(), epsilon = FD_TOL * 10.0);
        assert_relative_eq!(fd, xi.hat() * g, epsilon = FD_TOL * 10.0);
    }

    #[test]
    fn adjoint_is_a_homomorphism(a in pose(), b in pose()) {
        assert_relative_eq!((a * b).adjoint(), a.adjoint() * b.adjoint(), epsilon = 1e-11);
        assert_relative_eq!(a.inverse().adjoint(), a.adjoint().try_inverse().unwrap(), epsilon = 1e-11);
    }

    #[test]
    fn adjoint_conjugates_hat(a in pose(), xi in twist()) {
        let m = a.to_matrix();
        let conj = m * xi.hat() * m.try_inverse().unwrap();
        assert_relative_eq!((a.adjoint() * xi.to_vector()), Twist::vee(&conj).to_vector(), epsilon = 1e-11);
        assert_relative_eq!(a.transform_twist(&xi).hat(), conj, epsilon = 1e-11);
    }

    #[test]
    fn exp_is_equivariant_under_conjugation(a in pose(), xi in twist()) {
        // exp(Ad_g xi) = g exp(xi) g^-1.
        assert_relative_eq!(Pose::exp(&a.transform_twist(&xi)), a * Pose::exp(&xi) * a.inverse(), epsilon = 1e-11);
    }

    #[test]
    fn coadjoint_is_dual_to_adjoint(a in pose(), p in wrench(), xi in twist()) {
        let lhs = (a.coadjoint() * p.to_vector()).dot(&xi.to_vector());
        let rhs = p.pair(&Twist::from_vector(a.adjoint() * xi.to_vector()));
        assert_relative_eq!(lhs, rhs, epsilon = 1e-10);
    }

    #[test]
    fn power_is_frame_invariant(a in pose(), w in wrench(), xi in twist()) {
        assert_relative_eq!(a.transform_wrench(&w).pair(&a.transform_twist(&xi)), w.pair(&xi), epsilon = 1e-10);
    }

    #[test]
    fn transform_wrench_moves_force_and_torque(a in pose(), w in wrench(), r in (-5.0..5.0f64, -5.0..5.0f64)) {
        // Body wrench (f, tau) = a force f through the body point r plus a pure torque
        // tau - r x f. In the world frame the force is R f at the point g.r, and the torque
        // about the world origin is the pure torque plus (g.r) x (R f).
        let cross = |p: Vector2<f64>, f: Vector2<f64>| p.x * f.y - p.y * f.x;
        let r = Vector2::new(r.0, r.1);
        let f = Vector2::new(w.fx, w.fy);
        let pure = w.tau - cross(r, f);
        let fw = a.act_vector(f);
        let expected = Wrench::new(fw.x, fw.y, pure + cross(a.act_point(r), fw));
        assert_relative_eq!(a.transform_wrench(&w), expected, epsilon = 1e-10);
        // Ad*_g takes it back to the body frame.
        let back = Wrench::from_vector(a.coadjoint() * expected.to_vector());
        assert_relative_eq!(back, w, epsilon = 1e-10);
    }

    #[test]
    fn interpolation_is_the_geodesic(a in pose(), b in pose(), s in 0.0..1.0f64) {
        let delta = (a.inverse() * b).log();
        // Endpoints.
        assert_relative_eq!(a.interpolate(&b, 0.0), a, epsilon = TOL);
        assert_relative_eq!(a.interpolate(&b, 1.0), b, epsilon = 1e-11);
        // Constant body velocity: the path splits at any s into two pieces along delta.
        let m = a.interpolate(&b, s);
        assert_relative_eq!((a.inverse() * m).log(), delta * s, epsilon = 1e-10);
        assert_relative_eq!(m.to_matrix() * (delta.hat() * (1.0 - s)).exp(), b.to_matrix(), epsilon = 1e-10);
    }

    #[test]
    fn normalize_repairs_drift(a in pose(), k in 0.5..2.0f64) {
        let drifted = Pose::from_translation_rotation(
            a.translation(),
            nalgebra::UnitComplex::new_unchecked(nalgebra::Complex::new(a.cos() * k, a.sin() * k)),
        );
        assert_relative_eq!(drifted.normalized(), a, epsilon = TOL);
    }

    #[test]
    fn isometry_round_trip(a in pose()) {
        let iso: Isometry2<f64> = a.into();
        assert_relative_eq!(iso.rotation.angle(), a.theta(), epsilon = TOL);
        assert_eq!(Pose::from(iso), a);
        assert_relative_eq!(Pose::from_matrix(&a.to_matrix(), 1e-12).unwrap(), a, epsilon = TOL);
    }
}

#[test]
fn edge_angles_round_trip() {
    for &t in EDGE_ANGLES.iter() {
        let g = Pose::new(0.7, -1.3, t);
        assert_relative_eq!(Pose::exp(&g.log()), g, epsilon = 1e-15);
        let xi = Twist::new(-2.0, 3.0, t);
        assert_relative_eq!(Pose::exp(&xi).log(), xi, epsilon = 1e-14);
        assert_relative_eq!(Pose::exp(&xi).to_matrix(), xi.hat().exp(), epsilon = 1e-14);
    }
}

#[test]
fn log_branch_at_half_turn() {
    // A half turn from either side is +pi.
    let up = Pose::from_cos_sin(1.0, 2.0, -1.0, 0.0).unwrap();
    let down = Pose::from_cos_sin(1.0, 2.0, -1.0, -0.0).unwrap();
    assert_eq!(up.theta(), PI);
    assert_eq!(down.theta(), PI);
    // log at the half turn: v = V(pi)^-1 t with V(pi) = [[0, -2/pi], [2/pi, 0]].
    let xi = up.log();
    assert_relative_eq!(xi, Twist::new(PI, -FRAC_PI_2, PI), epsilon = 1e-15);
    assert_relative_eq!(Pose::exp(&xi), up, epsilon = 1e-15);
    // exp of omega = -pi lands on the same pose, whose log reports +pi.
    let back = Pose::exp(&Twist::new(-PI, FRAC_PI_2, -PI));
    assert_relative_eq!(back, up, epsilon = 1e-15);
    assert_eq!(back.log().omega, PI);
    assert_eq!(Pose::new(0.0, 0.0, -PI).theta(), PI);
    // Interpolation between opposite headings turns counter-clockwise.
    let a = Pose::identity();
    let b = Pose::from_cos_sin(0.0, 0.0, -1.0, 0.0).unwrap();
    assert_relative_eq!(
        a.interpolate(&b, 0.5),
        Pose::new(0.0, 0.0, FRAC_PI_2),
        epsilon = 1e-15
    );
}

#[test]
fn exp_matches_closed_form_arcs() {
    // Straight line, and a circle of radius v / omega started heading along +x.
    assert_eq!(
        Pose::exp(&Twist::new(2.0, -1.0, 0.0)),
        Pose::new(2.0, -1.0, 0.0)
    );
    for &w in &[1e-9, 1e-3, 0.3, 2.0, -1.7] {
        let (v, r) = (1.5, 1.5 / w);
        let g = Pose::exp(&Twist::new(v, 0.0, w));
        // 1 - cos w = 2 sin^2(w / 2), written without cancellation for tiny w.
        let expected = Pose::new(r * w.sin(), r * 2.0 * (0.5 * w).sin().powi(2), w);
        assert_relative_eq!(g, expected, epsilon = 1e-12, max_relative = 1e-12);
    }
}

#[test]
fn small_angle_series_is_continuous_at_threshold() {
    let t = lie_se2::SMALL_ANGLE_THRESHOLD;
    let xi = |w: f64| Twist::new(3.0, -4.0, w);
    for w in [t, -t] {
        let below = Pose::exp(&xi(w * (1.0 - 1e-15)));
        let at = Pose::exp(&xi(w));
        assert_relative_eq!(below, at, epsilon = 1e-14);
        assert_relative_eq!(below.log(), at.log(), epsilon = 1e-14);
    }
}

#[test]
fn fallible_constructors_report_what_was_wrong() {
    assert_eq!(
        Pose::from_cos_sin(0.0, 0.0, 0.0, 0.0),
        Err(Se2Error::DegenerateRotation { cos: 0.0, sin: 0.0 })
    );
    assert!(matches!(
        Pose::from_cos_sin(0.0, 0.0, f64::NAN, 1.0),
        Err(Se2Error::DegenerateRotation { .. })
    ));
    assert!(matches!(
        Pose::from_cos_sin(f64::INFINITY, 0.0, 1.0, 0.0),
        Err(Se2Error::NonFiniteTranslation { .. })
    ));
    let mut m = Pose::new(1.0, 2.0, 0.3).to_matrix();
    m[(2, 0)] = 0.1;
    assert!(matches!(
        Pose::from_matrix(&m, 1e-9),
        Err(Se2Error::NotRigidTransform {
            what: "bottom row",
            ..
        })
    ));
    let mut m = Pose::new(1.0, 2.0, 0.3).to_matrix();
    m[(0, 0)] *= 1.1;
    assert!(matches!(
        Pose::from_matrix(&m, 1e-9),
        Err(Se2Error::NotRigidTransform {
            what: "rotation block",
            ..
        })
    ));
    let m = Matrix3::from_element(f64::NAN);
    assert!(Pose::from_matrix(&m, 1e-9).is_err());
    let msg = Pose::from_cos_sin(0.0, 0.0, 0.0, 0.0)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("(0, 0)"), "{msg}");
}

#[test]
fn non_finite_input_propagates_without_panic() {
    let g = Pose::new(f64::NAN, 0.0, f64::INFINITY);
    assert!(!g.is_finite());
    let _ = (
        g.log(),
        g.inverse(),
        g * g,
        g.interpolate(&g, 0.5),
        g.normalized(),
    );
    let xi = Twist::new(0.0, 0.0, f64::NAN);
    assert!(!Pose::exp(&xi).is_finite());
    assert!(!xi.left_jacobian_inv().iter().all(|v| v.is_finite()));
}

#[test]
fn angle_strategy_covers_half_open_range() {
    // Sanity of the test support itself: the strategy never yields -pi.
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    for _ in 0..1000 {
        let t = angle().new_tree(&mut runner).unwrap().current();
        assert!(t > -PI && t <= PI);
    }
}
