//! Shared test helpers.
#![allow(dead_code)]

use gaits::ShapeTrajectory;

/// The one central-difference helper of the test suite: `(g(t + h) - g(t - h)) / (2h)` for a
/// vector-valued `g` written into a buffer of length `n`. Truncation error `h² |g'''| / 6`.
pub fn central_diff(g: impl Fn(f64, &mut [f64]), t: f64, h: f64, n: usize) -> Vec<f64> {
    let mut plus = vec![0.0; n];
    let mut minus = vec![0.0; n];
    g(t + h, &mut plus);
    g(t - h, &mut minus);
    plus.iter()
        .zip(&minus)
        .map(|(p, m)| (p - m) / (2.0 * h))
        .collect()
}

/// `(angles, velocities, accelerations)` of `traj` at `t`.
pub fn eval(traj: &dyn ShapeTrajectory, t: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = traj.joint_count();
    let (mut p, mut v, mut a) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    traj.evaluate(t, &mut p, &mut v, &mut a).unwrap();
    (p, v, a)
}

/// Asserts that the analytic velocity and acceleration of `traj` at `t` match central
/// differences of its angle and velocity, within `tol_v` (rad/s) and `tol_a` (rad/s²).
pub fn assert_derivatives(traj: &dyn ShapeTrajectory, t: f64, h: f64, tol_v: f64, tol_a: f64) {
    let n = traj.joint_count();
    let (_, v, a) = eval(traj, t);
    let dv = central_diff(|s, out| out.copy_from_slice(&eval(traj, s).0), t, h, n);
    let da = central_diff(|s, out| out.copy_from_slice(&eval(traj, s).1), t, h, n);
    for j in 0..n {
        assert!(
            (v[j] - dv[j]).abs() <= tol_v,
            "joint {j} t {t}: velocity {} vs fd {}",
            v[j],
            dv[j]
        );
        assert!(
            (a[j] - da[j]).abs() <= tol_a,
            "joint {j} t {t}: acceleration {} vs fd {}",
            a[j],
            da[j]
        );
    }
    // The angles-only path agrees with evaluate.
    let mut p = vec![0.0; n];
    traj.angles(t, &mut p).unwrap();
    assert_eq!(p, eval(traj, t).0);
}
