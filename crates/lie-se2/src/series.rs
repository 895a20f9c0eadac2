//! The scalar functions of the rotation angle that appear in `exp`, `log` and the Jacobians.
//!
//! Each has a removable singularity at `theta = 0`. Below [`SMALL_ANGLE_THRESHOLD`] the Taylor
//! series is used; the first omitted term is below `theta^8 / 8!` relative, i.e. below `1e-20`
//! at the threshold. Above it the closed forms are written so that no subtraction cancels:
//! `1 - cos(theta)` is computed as `sin^2 / (1 + cos)` while `cos > 0`. The one closed form that
//! still cancels is `theta - sin(theta)` in [`sin_defect`]; its relative error is about
//! `6 eps / theta^2` (below `1e-11` just above the threshold, and it only enters the Jacobians).

use crate::SMALL_ANGLE_THRESHOLD;

/// `1 - cos(theta)` from `cos` and `sin` of `theta`, without cancellation for `cos > 0`.
#[inline]
pub(crate) fn one_minus_cos(cos: f64, sin: f64) -> f64 {
    if cos > 0.0 {
        sin * sin / (1.0 + cos)
    } else {
        1.0 - cos
    }
}

/// `(sin(theta) / theta, (1 - cos(theta)) / theta)`: the entries of `V(theta)`, the
/// translation part of `exp`, given `theta` and its cosine and sine.
#[inline]
pub(crate) fn exp_coefficients(theta: f64, cos: f64, sin: f64) -> (f64, f64) {
    if theta.abs() < SMALL_ANGLE_THRESHOLD {
        let t2 = theta * theta;
        let a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0));
        let b = theta * (0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)));
        (a, b)
    } else {
        (sin / theta, one_minus_cos(cos, sin) / theta)
    }
}

/// `(theta / 2) cot(theta / 2)`: the diagonal of `V(theta)^-1`, the translation part of `log`.
///
/// Finite for `|theta| <= pi` (zero at `pi`).
#[inline]
pub(crate) fn half_cot_half(theta: f64, cos: f64, sin: f64) -> f64 {
    if theta.abs() < SMALL_ANGLE_THRESHOLD {
        let t2 = theta * theta;
        1.0 - t2 / 12.0 * (1.0 + t2 / 60.0 * (1.0 + t2 / 42.0))
    } else if cos > 0.0 {
        // theta sin / (2 (1 - cos)) = theta (1 + cos) / (2 sin).
        theta * (1.0 + cos) / (2.0 * sin)
    } else {
        theta * sin / (2.0 * (1.0 - cos))
    }
}

/// `((theta - sin(theta)) / theta^2, (1 - cos(theta)) / theta^2)`: the coefficients of the
/// translation-rotation coupling column of the Jacobians.
#[inline]
pub(crate) fn sin_defect(theta: f64, cos: f64, sin: f64) -> (f64, f64) {
    if theta.abs() < SMALL_ANGLE_THRESHOLD {
        let t2 = theta * theta;
        let c = theta / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)));
        let d = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0));
        (c, d)
    } else {
        let t2 = theta * theta;
        ((theta - sin) / t2, one_minus_cos(cos, sin) / t2)
    }
}
