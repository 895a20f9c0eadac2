//! Shared test helpers.

use nalgebra::{SMatrix, SVector};

/// Central-difference Jacobian of `f: R^N -> R^M` at `x` with step `h`:
/// column `j` is `(f(x + h e_j) - f(x - h e_j)) / (2 h)` (truncation error O(h^2)).
///
/// This is the single numerical-differentiation helper every analytic derivative in the
/// tests is checked against (scalar laws use `N = M = 1`).
pub fn central_difference<const N: usize, const M: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    x: &SVector<f64, N>,
    h: f64,
) -> SMatrix<f64, M, N> {
    let mut jac = SMatrix::<f64, M, N>::zeros();
    for j in 0..N {
        let mut xp = *x;
        let mut xm = *x;
        xp[j] += h;
        xm[j] -= h;
        let d = (f(&xp) - f(&xm)) / (2.0 * h);
        jac.set_column(j, &d);
    }
    jac
}

/// Scalar convenience wrapper over [`central_difference`].
pub fn central_difference_scalar(f: impl Fn(f64) -> f64, x: f64, h: f64) -> f64 {
    central_difference::<1, 1>(
        |v| SVector::<f64, 1>::new(f(v[0])),
        &SVector::<f64, 1>::new(x),
        h,
    )[(0, 0)]
}
