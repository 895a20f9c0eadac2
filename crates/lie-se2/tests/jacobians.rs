//! The left and right Jacobians of `exp` and their inverses, each against central finite
//! differences of `exp`/`log` (the shared [`common::jacobian`] helper), plus their algebraic
//! identities.

mod common;

use std::f64::consts::PI;

use approx::assert_relative_eq;
use common::{EDGE_ANGLES, FD_TOL, H, jacobian, twist_within};
use lie_se2::{Pose, Twist};
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

/// `d -> log(exp(xi + d) exp(xi)^-1)`: its derivative at 0 is `J_l(xi)`.
fn left_fd(xi: Twist) -> Matrix3<f64> {
    let g_inv = Pose::exp(&xi).inverse();
    jacobian(
        |d| {
            (Pose::exp(&(xi + Twist::from_vector(d))) * g_inv)
                .log()
                .to_vector()
        },
        Vector3::zeros(),
        H,
    )
}

/// `d -> log(exp(xi)^-1 exp(xi + d))`: its derivative at 0 is `J_r(xi)`.
fn right_fd(xi: Twist) -> Matrix3<f64> {
    let g_inv = Pose::exp(&xi).inverse();
    jacobian(
        |d| {
            (g_inv * Pose::exp(&(xi + Twist::from_vector(d))))
                .log()
                .to_vector()
        },
        Vector3::zeros(),
        H,
    )
}

/// `d -> log(exp(d) exp(xi))`: its derivative at 0 is `J_l(xi)^-1` (needs `|omega| < pi`).
fn left_inv_fd(xi: Twist) -> Matrix3<f64> {
    let g = Pose::exp(&xi);
    jacobian(
        |d| (Pose::exp(&Twist::from_vector(d)) * g).log().to_vector(),
        Vector3::zeros(),
        H,
    )
}

/// `d -> log(exp(xi) exp(d))`: its derivative at 0 is `J_r(xi)^-1` (needs `|omega| < pi`).
fn right_inv_fd(xi: Twist) -> Matrix3<f64> {
    let g = Pose::exp(&xi);
    jacobian(
        |d| (g * Pose::exp(&Twist::from_vector(d))).log().to_vector(),
        Vector3::zeros(),
        H,
    )
}

fn scale(m: &Matrix3<f64>) -> f64 {
    1.0 + m.amax()
}

proptest! {
    #[test]
    fn left_jacobian_matches_finite_differences(xi in twist_within(2.0 * PI - 0.1)) {
        let j = xi.left_jacobian();
        assert_relative_eq!(left_fd(xi), j, epsilon = FD_TOL * scale(&j));
    }

    #[test]
    fn right_jacobian_matches_finite_differences(xi in twist_within(2.0 * PI - 0.1)) {
        let j = xi.right_jacobian();
        assert_relative_eq!(right_fd(xi), j, epsilon = FD_TOL * scale(&j));
    }

    #[test]
    fn inverse_jacobians_match_finite_differences(xi in twist_within(PI - 1e-3)) {
        let jl = xi.left_jacobian_inv();
        let jr = xi.right_jacobian_inv();
        assert_relative_eq!(left_inv_fd(xi), jl, epsilon = FD_TOL * scale(&jl));
        assert_relative_eq!(right_inv_fd(xi), jr, epsilon = FD_TOL * scale(&jr));
    }

    #[test]
    fn inverses_invert(xi in twist_within(2.0 * PI - 0.1)) {
        assert_relative_eq!(xi.left_jacobian() * xi.left_jacobian_inv(), Matrix3::identity(), epsilon = 1e-12);
        assert_relative_eq!(xi.right_jacobian() * xi.right_jacobian_inv(), Matrix3::identity(), epsilon = 1e-12);
    }

    #[test]
    fn left_and_right_are_related(xi in twist_within(2.0 * PI)) {
        // J_r(xi) = J_l(-xi) and J_l(xi) = Ad_{exp xi} J_r(xi).
        assert_relative_eq!(xi.right_jacobian(), (-xi).left_jacobian(), epsilon = 1e-15);
        assert_relative_eq!(xi.right_jacobian_inv(), (-xi).left_jacobian_inv(), epsilon = 1e-15);
        assert_relative_eq!(xi.left_jacobian(), Pose::exp(&xi).adjoint() * xi.right_jacobian(), epsilon = 1e-12);
        // J_r(xi) xi = xi: the direction of motion is its own tangent.
        assert_relative_eq!(xi.right_jacobian() * xi.to_vector(), xi.to_vector(), epsilon = 1e-12);
    }
}

#[test]
fn jacobians_at_edge_angles() {
    for &w in EDGE_ANGLES.iter() {
        let xi = Twist::new(1.5, -0.8, w);
        let (jl, jr) = (xi.left_jacobian(), xi.right_jacobian());
        assert_relative_eq!(left_fd(xi), jl, epsilon = FD_TOL * scale(&jl));
        assert_relative_eq!(right_fd(xi), jr, epsilon = FD_TOL * scale(&jr));
        assert_relative_eq!(
            jl * xi.left_jacobian_inv(),
            Matrix3::identity(),
            epsilon = 1e-14
        );
        assert_relative_eq!(
            jr * xi.right_jacobian_inv(),
            Matrix3::identity(),
            epsilon = 1e-14
        );
        if w.abs() < PI - 1e-3 {
            let (li, ri) = (xi.left_jacobian_inv(), xi.right_jacobian_inv());
            assert_relative_eq!(left_inv_fd(xi), li, epsilon = FD_TOL * scale(&li));
            assert_relative_eq!(right_inv_fd(xi), ri, epsilon = FD_TOL * scale(&ri));
        }
    }
}

#[test]
fn jacobians_at_zero_are_identity_plus_half_ad() {
    // To first order J_l = I + ad/2, J_r = I - ad/2 (both exact at xi = 0).
    assert_eq!(Twist::zero().left_jacobian(), Matrix3::identity());
    assert_eq!(Twist::zero().right_jacobian_inv(), Matrix3::identity());
    let xi = Twist::new(0.3, -0.2, 1e-7) * 1e-6;
    let half_ad = xi.ad() * 0.5;
    assert_relative_eq!(
        xi.left_jacobian(),
        Matrix3::identity() + half_ad,
        epsilon = 1e-13
    );
    assert_relative_eq!(
        xi.right_jacobian(),
        Matrix3::identity() - half_ad,
        epsilon = 1e-13
    );
}

#[test]
fn series_and_closed_form_agree_at_threshold() {
    let t = lie_se2::SMALL_ANGLE_THRESHOLD;
    for w in [t, -t] {
        let a = Twist::new(2.0, 3.0, w * (1.0 - 1e-15));
        let b = Twist::new(2.0, 3.0, w);
        assert_relative_eq!(a.left_jacobian(), b.left_jacobian(), epsilon = 1e-12);
        assert_relative_eq!(a.right_jacobian(), b.right_jacobian(), epsilon = 1e-12);
        assert_relative_eq!(
            a.left_jacobian_inv(),
            b.left_jacobian_inv(),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            a.right_jacobian_inv(),
            b.right_jacobian_inv(),
            epsilon = 1e-12
        );
    }
}
