//! Shared test support: the one central-difference helper, curated edge cases and proptest
//! strategies.
// Each test binary uses a different subset of these helpers.
#![allow(dead_code)]

use std::f64::consts::PI;

use lie_se2::{Pose, SMALL_ANGLE_THRESHOLD, Twist, Wrench};
use nalgebra::{Matrix3, SMatrix, Vector3};
use proptest::prelude::*;

/// Step of the central differences. With `f''' = O(1)` the truncation error is about
/// `h^2 / 6 ~ 2e-11` and the rounding error about `eps / h ~ 2e-10` per unit of `|f|`.
pub const H: f64 = 1e-5;

/// Tolerance for comparing an analytic derivative with [`derivative`] / [`jacobian`] (per unit
/// of magnitude: used as both `epsilon` and `max_relative`); about 100 times the error bound
/// above for the magnitudes the strategies produce (`|f| <= 50`).
pub const FD_TOL: f64 = 1e-7;

/// The one central-difference helper: `(f(t + h) - f(t - h)) / (2 h)`, for any fixed-size
/// matrix-valued function of a scalar.
pub fn derivative<const R: usize, const C: usize>(
    f: impl Fn(f64) -> SMatrix<f64, R, C>,
    t: f64,
    h: f64,
) -> SMatrix<f64, R, C> {
    (f(t + h) - f(t - h)) / (2.0 * h)
}

/// The Jacobian of `f: R^3 -> R^3` at `x`, one [`derivative`] per column.
pub fn jacobian(f: impl Fn(Vector3<f64>) -> Vector3<f64>, x: Vector3<f64>, h: f64) -> Matrix3<f64> {
    let mut j = Matrix3::zeros();
    for k in 0..3 {
        let e = Vector3::ith(k, 1.0);
        j.set_column(k, &derivative(|s| f(x + e * s), 0.0, h));
    }
    j
}

/// Rotation angles that stress the implementation: zero, tiny of both signs, both sides of the
/// series threshold, and the neighbourhood of the `log` branch at `pi`.
pub const EDGE_ANGLES: [f64; 12] = [
    0.0,
    1e-9,
    -1e-9,
    1e-6,
    SMALL_ANGLE_THRESHOLD * (1.0 - 1e-12),
    SMALL_ANGLE_THRESHOLD,
    -SMALL_ANGLE_THRESHOLD * (1.0 + 1e-12),
    1.0,
    -2.5,
    PI - 1e-9,
    -PI + 1e-9,
    PI,
];

/// Angles in `(-pi, pi]`: the curated edge cases a quarter of the time, uniform otherwise.
pub fn angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => proptest::sample::select(EDGE_ANGLES.to_vec()),
        3 => (-PI..PI).prop_map(|t| if t == -PI { PI } else { t }),
    ]
}

/// Angles with `|theta| <= max` (edge cases with `|theta| <= max`, else uniform).
pub fn angle_within(max: f64) -> impl Strategy<Value = f64> {
    let edges: Vec<f64> = EDGE_ANGLES
        .iter()
        .copied()
        .filter(|t| t.abs() <= max)
        .collect();
    prop_oneof![
        1 => proptest::sample::select(edges),
        3 => -max..=max,
    ]
}

/// A coordinate (m or m/s), `|c| <= 5`.
pub fn coord() -> impl Strategy<Value = f64> {
    -5.0..5.0f64
}

/// Poses with `|x|, |y| < 5` m and any heading.
pub fn pose() -> impl Strategy<Value = Pose> {
    (coord(), coord(), angle()).prop_map(|(x, y, t)| Pose::new(x, y, t))
}

/// Twists with `|v| < 5` and `|omega| <= max_omega`.
pub fn twist_within(max_omega: f64) -> impl Strategy<Value = Twist> {
    (coord(), coord(), angle_within(max_omega)).prop_map(|(a, b, w)| Twist::new(a, b, w))
}

/// Twists with `|v| < 5` and `omega` in `(-pi, pi]`.
pub fn twist() -> impl Strategy<Value = Twist> {
    (coord(), coord(), angle()).prop_map(|(a, b, w)| Twist::new(a, b, w))
}

/// Wrenches (or momenta) with components `|.| < 5`.
pub fn wrench() -> impl Strategy<Value = Wrench> {
    (coord(), coord(), coord()).prop_map(|(a, b, c)| Wrench::new(a, b, c))
}
