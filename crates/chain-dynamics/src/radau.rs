//! The three-stage Radau IIA method (order 5, stiffly accurate, L-stable) with an embedded
//! order-3 error estimate and its collocation polynomial as dense output, for the six-state
//! system of [`crate::Simulation`] (model page §9): a one-step method, so a discontinuity of
//! the forces costs it no restart, unlike a multistep formula.
//!
//! Written here rather than taken from an ODE crate for control and allocation: the step is
//! driven one accepted step at a time by the simulation (which caps it at period boundaries and
//! reads the dense output between steps), its Newton iteration and error norm are the model's,
//! and everything lives in fixed-size stack matrices (an 18 x 18 stage system), so the hot
//! path allocates nothing.
//!
//! # The method
//! Nodes `c = ((4 - sqrt 6) / 10, (4 + sqrt 6) / 10, 1)` and the collocation matrix `A` of
//! Radau IIA (Hairer and Wanner, *Solving Ordinary Differential Equations II*, 2nd ed., 1996,
//! §IV.5, Table 5.6). The stage increments `Z_i = Y_i - y0` solve `Z = h (A x I) F(Z)`, found
//! by simplified Newton with the Jacobian at the step's start; `y1 = y0 + Z_3`.
//!
//! The error estimate is that of Hairer and Wanner §IV.8: an embedded formula
//! `y^ = y0 + h (g0 f(t0, y0) + sum b^_i f(Y_i))` of order 3, with `g0` the real eigenvalue of
//! `A`, gives `y^ - y1 = g0 h f0 + sum e_i Z_i` (`e = A^-T (b^ - b)`), filtered by
//! `(I - g0 h J)^-1` so that it stays bounded on stiff components. The weights `b^` are solved
//! here from the order conditions (the unit test checks them against the book's closed form).
//!
//! The step-size controller is the book's: `h_new = h / q` with `q = err^(1/4) / fac`, the
//! safety factor `fac` lowered when Newton needed many iterations, the growth at most 8x and
//! the shrink at most 5x per step, and the predictive (Gustafsson) correction after an
//! accepted step.

use nalgebra::{SMatrix, SVector};

use crate::ChainError;

/// The state dimension.
pub(crate) const DIM: usize = 6;
/// A state vector.
pub(crate) type State6 = SVector<f64, DIM>;
/// A state Jacobian.
pub(crate) type Jacobian6 = SMatrix<f64, DIM, DIM>;
type Stages = SVector<f64, { 3 * DIM }>;
type StageMatrix = SMatrix<f64, { 3 * DIM }, { 3 * DIM }>;

/// The right-hand side `y' = f(t, y)` of the system being integrated.
pub(crate) trait OdeSystem {
    /// `f(t, y)`.
    fn rhs(&mut self, t: f64, y: &State6) -> Result<State6, ChainError>;
    /// `df/dy` at `(t, y)` (it need not be exact: the Newton iteration is a simplified one).
    fn jacobian(&mut self, t: f64, y: &State6) -> Result<Jacobian6, ChainError>;
}

/// The method's coefficients.
struct Tableau {
    c: [f64; 3],
    a: [[f64; 3]; 3],
    /// The real eigenvalue of `A`.
    g0: f64,
    /// The error estimate's weights on the stage increments.
    e: [f64; 3],
}

fn tableau() -> Tableau {
    let s6 = 6f64.sqrt();
    let c = [(4.0 - s6) / 10.0, (4.0 + s6) / 10.0, 1.0];
    let a = [
        [
            (88.0 - 7.0 * s6) / 360.0,
            (296.0 - 169.0 * s6) / 1800.0,
            (-2.0 + 3.0 * s6) / 225.0,
        ],
        [
            (296.0 + 169.0 * s6) / 1800.0,
            (88.0 + 7.0 * s6) / 360.0,
            (-2.0 - 3.0 * s6) / 225.0,
        ],
        [(16.0 - s6) / 36.0, (16.0 + s6) / 36.0, 1.0 / 9.0],
    ];
    // The real eigenvalue of A: the real root of its characteristic polynomial, by Newton from
    // the trace's third (A's eigenvalues are about 0.275 and 0.162 +- 0.185 i).
    let am = nalgebra::Matrix3::from_fn(|i, j| a[i][j]);
    let (tr, det) = (am.trace(), am.determinant());
    let m2 = {
        // Sum of the principal 2 x 2 minors.
        let m = |i: usize, j: usize| am[(i, i)] * am[(j, j)] - am[(i, j)] * am[(j, i)];
        m(0, 1) + m(0, 2) + m(1, 2)
    };
    let p = |x: f64| ((x - tr) * x + m2) * x - det;
    let dp = |x: f64| (3.0 * x - 2.0 * tr) * x + m2;
    let mut g0 = 0.3;
    for _ in 0..50 {
        g0 -= p(g0) / dp(g0);
    }
    // b^ - b from: sum (b^ - b) = -g0 (the embedded formula's weight at t0 is g0), and
    // sum (b^ - b) c^k = 0 for k = 1, 2 (both formulas integrate t and t^2 exactly).
    let v = nalgebra::Matrix3::from_fn(|k, i| c[i].powi(k as i32));
    let d = v
        .lu()
        .solve(&nalgebra::Vector3::new(-g0, 0.0, 0.0))
        .unwrap_or_else(nalgebra::Vector3::zeros);
    let e = am
        .transpose()
        .lu()
        .solve(&d)
        .unwrap_or_else(nalgebra::Vector3::zeros);
    Tableau {
        c,
        a,
        g0,
        e: [e[0], e[1], e[2]],
    }
}

/// The controller's bounds and the Newton iteration's limits.
const SAFETY: f64 = 0.9;
const MAX_GROWTH: f64 = 8.0;
const MAX_SHRINK: f64 = 5.0;
const MAX_NEWTON: u32 = 7;

/// Work done by the integrator.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct RadauWork {
    pub(crate) accepted: u64,
    pub(crate) rejected: u64,
    pub(crate) newton_iterations: u64,
    pub(crate) rhs_evaluations: u64,
    pub(crate) jacobians: u64,
    pub(crate) decompositions: u64,
}

/// The last accepted step, for dense output and for the next step's starting guess.
#[derive(Clone, Copy, Debug)]
pub(crate) struct DenseStep {
    pub(crate) t0: f64,
    pub(crate) h: f64,
    pub(crate) y0: State6,
    z: [State6; 3],
}

impl DenseStep {
    /// The collocation polynomial at `t0 + theta h` (exact at the nodes; `theta` outside
    /// `[0, 1]` extrapolates).
    pub(crate) fn at_fraction(&self, theta: f64, c: &[f64; 3]) -> State6 {
        let mut y = self.y0;
        for i in 0..3 {
            let mut l = theta / c[i];
            for j in 0..3 {
                if j != i {
                    l *= (theta - c[j]) / (c[i] - c[j]);
                }
            }
            y += self.z[i] * l;
        }
        y
    }
}

/// The integrator: its settings, the controller's memory and the last step.
#[derive(Clone, Debug)]
pub(crate) struct Radau5 {
    c: [f64; 3],
    a: [[f64; 3]; 3],
    g0: f64,
    e: [f64; 3],
    /// Relative tolerance per component (0: absolute only).
    rtol: State6,
    /// Absolute tolerance per component.
    atol: State6,
    /// Newton's stopping level, in units of the error norm.
    newton_level: f64,
    /// The step to try next (s).
    pub(crate) h: f64,
    /// The smallest step allowed (s).
    pub(crate) h_min: f64,
    /// The previous accepted step and its error (predictive controller).
    h_accepted: f64,
    err_accepted: f64,
    /// The last step tried was rejected.
    last_rejected: bool,
    /// Newton's contraction estimate carried between steps.
    eta: f64,
    pub(crate) last: Option<DenseStep>,
    pub(crate) work: RadauWork,
}

/// An accepted step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Accepted {
    pub(crate) h: f64,
    pub(crate) y1: State6,
    /// The scaled error estimate (<= 1).
    pub(crate) err: f64,
}

impl Radau5 {
    /// An integrator with relative tolerances `rtol` and absolute ones `atol` per component,
    /// trying `h` first.
    pub(crate) fn new(tol: f64, rtol: State6, atol: State6, h: f64, h_min: f64) -> Self {
        let t = tableau();
        Self {
            c: t.c,
            a: t.a,
            g0: t.g0,
            e: t.e,
            rtol,
            atol,
            // The book's `max(10 eps / tol, min(0.03, sqrt tol))`.
            newton_level: (10.0 * f64::EPSILON / tol).max(0.03f64.min(tol.sqrt())),
            h,
            h_min,
            h_accepted: 0.0,
            err_accepted: 0.0,
            last_rejected: false,
            eta: 1.0,
            last: None,
            work: RadauWork::default(),
        }
    }

    pub(crate) fn nodes(&self) -> &[f64; 3] {
        &self.c
    }

    fn scale(&self, y0: &State6, y1: &State6) -> State6 {
        State6::from_fn(|i, _| self.atol[i] + self.rtol[i] * y0[i].abs().max(y1[i].abs()))
    }

    fn norm(x: &State6, sc: &State6) -> f64 {
        (x.component_div(sc).norm_squared() / DIM as f64).sqrt()
    }

    /// One accepted step from `(t0, y0)` (with `f0 = f(t0, y0)`) no longer than `h_max`,
    /// retrying shorter steps as the error control and the Newton iteration require.
    pub(crate) fn step(
        &mut self,
        sys: &mut impl OdeSystem,
        t0: f64,
        y0: &State6,
        f0: &State6,
        h_max: f64,
    ) -> Result<Accepted, ChainError> {
        let mut jac = sys.jacobian(t0, y0)?;
        self.work.jacobians += 1;
        let mut h = self.h.min(h_max);
        let mut first_try = true;
        loop {
            if h.is_nan() || h < self.h_min {
                return Err(ChainError::StepTooSmall { time: t0, step: h });
            }
            match self.attempt(sys, t0, y0, f0, &jac, h, first_try)? {
                Attempt::Accepted(acc, h_next) => {
                    self.h = h_next;
                    self.last_rejected = false;
                    return Ok(acc);
                }
                Attempt::Rejected(h_next) => {
                    self.work.rejected += 1;
                    self.last_rejected = true;
                    h = h_next.min(h_max);
                }
                Attempt::NoConvergence => {
                    self.work.rejected += 1;
                    self.last_rejected = true;
                    h *= 0.5;
                    // The Jacobian is that of the step's start: fresh already, but a Newton
                    // failure may follow from a stale guess only, which the shorter step fixes.
                    jac = sys.jacobian(t0, y0)?;
                    self.work.jacobians += 1;
                }
            }
            first_try = false;
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn attempt(
        &mut self,
        sys: &mut impl OdeSystem,
        t0: f64,
        y0: &State6,
        f0: &State6,
        jac: &Jacobian6,
        h: f64,
        first_try: bool,
    ) -> Result<Attempt, ChainError> {
        // The stage system I - h (A x J), decomposed once per try.
        let mut m = StageMatrix::identity();
        for i in 0..3 {
            for j in 0..3 {
                let block = jac * (-h * self.a[i][j]);
                let mut view = m.fixed_view_mut::<DIM, DIM>(DIM * i, DIM * j);
                view += block;
            }
        }
        let lu = m.lu();
        self.work.decompositions += 1;
        // The starting guess: the previous step's collocation polynomial, extrapolated.
        let mut z = [State6::zeros(); 3];
        if let Some(last) = &self.last
            && (last.t0 + last.h - t0).abs() <= 1e-12 * last.h.max(t0.abs())
        {
            let y_end = last.at_fraction(1.0, &self.c);
            for (i, zi) in z.iter_mut().enumerate() {
                *zi = last.at_fraction(1.0 + self.c[i] * h / last.h, &self.c) - y_end;
            }
        }
        let sc0 = self.scale(y0, y0);
        let mut converged = false;
        let mut previous_norm = 0.0;
        let mut eta = self.eta.max(f64::EPSILON).powf(0.8);
        let mut iterations = 0;
        let mut f = [State6::zeros(); 3];
        while iterations < MAX_NEWTON {
            iterations += 1;
            for (fi, (zi, ci)) in f.iter_mut().zip(z.iter().zip(&self.c)) {
                *fi = sys.rhs(t0 + ci * h, &(y0 + zi))?;
            }
            self.work.rhs_evaluations += 3;
            let mut r = Stages::zeros();
            for (i, (zi, ai)) in z.iter().zip(&self.a).enumerate() {
                let ri = (f[0] * ai[0] + f[1] * ai[1] + f[2] * ai[2]) * h - zi;
                r.fixed_rows_mut::<DIM>(DIM * i).copy_from(&ri);
            }
            let Some(dz) = lu.solve(&r) else {
                return Ok(Attempt::NoConvergence);
            };
            if !dz.iter().all(|v| v.is_finite()) {
                return Ok(Attempt::NoConvergence);
            }
            let mut norm_sq = 0.0;
            for (i, zi) in z.iter_mut().enumerate() {
                let d: State6 = dz.fixed_rows::<DIM>(DIM * i).into_owned();
                norm_sq += d.component_div(&sc0).norm_squared();
                *zi += d;
            }
            let norm = (norm_sq / (3 * DIM) as f64).sqrt();
            if iterations > 1 {
                let rate = norm / previous_norm;
                if rate >= 0.99 {
                    break;
                }
                eta = rate / (1.0 - rate);
                // Would not converge within the iterations left.
                if rate.powi((MAX_NEWTON - iterations) as i32) / (1.0 - rate) * norm
                    > self.newton_level
                {
                    break;
                }
            }
            previous_norm = norm;
            if eta * norm <= self.newton_level || norm == 0.0 {
                converged = true;
                break;
            }
        }
        self.work.newton_iterations += u64::from(iterations);
        if !converged {
            return Ok(Attempt::NoConvergence);
        }
        self.eta = eta;
        let y1 = y0 + z[2];
        // The error estimate, filtered by (I - g0 h J)^-1.
        let filter = (Jacobian6::identity() - jac * (self.g0 * h)).lu();
        let sum = z[0] * self.e[0] + z[1] * self.e[1] + z[2] * self.e[2];
        let raw = f0 * (self.g0 * h) + sum;
        let Some(mut err_v) = filter.solve(&raw) else {
            return Ok(Attempt::NoConvergence);
        };
        let sc = self.scale(y0, &y1);
        let mut err = Self::norm(&err_v, &sc);
        if err >= 1.0 && (self.last.is_none() || self.last_rejected || !first_try) {
            // The book's second estimate on a rejection: f at y0 + estimate, which removes the
            // stiff components' overestimate.
            let f_shift = sys.rhs(t0, &(y0 + err_v))?;
            self.work.rhs_evaluations += 1;
            if let Some(v) = filter.solve(&(f_shift * (self.g0 * h) + sum)) {
                err_v = v;
                err = Self::norm(&err_v, &sc);
            }
        }
        if !err.is_finite() {
            return Ok(Attempt::NoConvergence);
        }
        let fac = SAFETY
            .min(SAFETY * f64::from(2 * MAX_NEWTON + 1) / f64::from(iterations + 2 * MAX_NEWTON));
        let mut q = (err.max(1e-10).powf(0.25) / fac).clamp(1.0 / MAX_GROWTH, MAX_SHRINK);
        if err < 1.0 {
            self.work.accepted += 1;
            if self.h_accepted > 0.0 && self.err_accepted > 0.0 {
                // Gustafsson's predictive controller.
                let gus = (self.h_accepted / h)
                    * (err.max(1e-10).powi(2) / self.err_accepted).powf(0.25)
                    / fac;
                q = q.max(gus.clamp(1.0 / MAX_GROWTH, MAX_SHRINK));
            }
            self.h_accepted = h;
            self.err_accepted = err.max(1e-2);
            let mut h_next = h / q;
            if self.last_rejected {
                h_next = h_next.min(h);
            }
            self.last = Some(DenseStep { t0, h, y0: *y0, z });
            Ok(Attempt::Accepted(Accepted { h, y1, err }, h_next))
        } else {
            let h_next = if self.last.is_none() && first_try {
                0.1 * h
            } else {
                h / q
            };
            Ok(Attempt::Rejected(h_next))
        }
    }
}

enum Attempt {
    Accepted(Accepted, f64),
    Rejected(f64),
    NoConvergence,
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn the_error_weights_are_the_books_closed_form() {
        // Hairer and Wanner's RADAU5 writes the estimate as g0 (h f0 + sum dd_i Z_i) with
        // dd = (-(13 + 7 sqrt 6) / 3, (-13 + 7 sqrt 6) / 3, -1 / 3), and g0 as the real root
        // 1 / u1, u1 = 30 / (6 + 81^(1/3) - 9^(1/3)).
        let t = tableau();
        let s6 = 6f64.sqrt();
        let g0 = (6.0 + 81f64.cbrt() - 9f64.cbrt()) / 30.0;
        assert_relative_eq!(t.g0, g0, max_relative = 1e-14);
        let dd = [
            -(13.0 + 7.0 * s6) / 3.0,
            (-13.0 + 7.0 * s6) / 3.0,
            -1.0 / 3.0,
        ];
        for (e, d) in t.e.iter().zip(dd) {
            assert_relative_eq!(*e, g0 * d, max_relative = 1e-12);
        }
    }

    #[test]
    fn the_tableau_has_the_radau_order_conditions() {
        // Stage order 3 (C(3)): sum_j a_ij c_j^(k-1) = c_i^k / k; quadrature order 5 with the
        // last row as weights.
        let t = tableau();
        for i in 0..3 {
            for k in 1..=3 {
                let s: f64 = (0..3).map(|j| t.a[i][j] * t.c[j].powi(k - 1)).sum();
                assert_relative_eq!(s, t.c[i].powi(k) / f64::from(k), epsilon = 1e-14);
            }
        }
        for k in 1..=5 {
            let s: f64 = (0..3).map(|j| t.a[2][j] * t.c[j].powi(k - 1)).sum();
            assert_relative_eq!(s, 1.0 / f64::from(k), epsilon = 1e-14);
        }
    }

    /// Three decoupled pairs: a damped oscillator, a stiff linear decay towards a moving target
    /// (Prothero-Robinson, lambda = -1e6) and a nonlinear logistic growth, with closed forms.
    struct Test {
        evaluations: u64,
    }
    const LAMBDA: f64 = -1e6;
    fn exact(t: f64) -> State6 {
        // x'' + 0.2 x' + x = 0 from x = 1, x' = 0 (omega_d = sqrt(0.99)).
        let wd = 0.99f64.sqrt();
        let e = (-0.1 * t).exp();
        let x = e * ((wd * t).cos() + 0.1 / wd * (wd * t).sin());
        let v = -e * (1.0 + 0.01 / 0.99) * wd * (wd * t).sin();
        let logistic = 1.0 / (1.0 + 9.0 * (-t).exp());
        State6::new(x, v, t.sin(), logistic, (2.0 * t).cos(), 0.5 * t * t)
    }
    impl OdeSystem for Test {
        fn rhs(&mut self, t: f64, y: &State6) -> Result<State6, ChainError> {
            self.evaluations += 1;
            Ok(State6::new(
                y[1],
                -y[0] - 0.2 * y[1],
                LAMBDA * (y[2] - t.sin()) + t.cos(),
                y[3] * (1.0 - y[3]),
                LAMBDA * (y[4] - (2.0 * t).cos()) - 2.0 * (2.0 * t).sin(),
                t,
            ))
        }
        fn jacobian(&mut self, _t: f64, y: &State6) -> Result<Jacobian6, ChainError> {
            let mut j = Jacobian6::zeros();
            j[(0, 1)] = 1.0;
            j[(1, 0)] = -1.0;
            j[(1, 1)] = -0.2;
            j[(2, 2)] = LAMBDA;
            j[(3, 3)] = 1.0 - 2.0 * y[3];
            j[(4, 4)] = LAMBDA;
            Ok(j)
        }
    }

    fn integrate(tol: f64, t_end: f64) -> (State6, Radau5, Vec<DenseStep>) {
        let mut sys = Test { evaluations: 0 };
        let mut r = Radau5::new(tol, State6::repeat(tol), State6::repeat(tol), 1e-3, 1e-14);
        let (mut t, mut y) = (0.0, exact(0.0));
        let mut steps = Vec::new();
        while t < t_end {
            let f0 = sys.rhs(t, &y).unwrap();
            let acc = r.step(&mut sys, t, &y, &f0, t_end - t).unwrap();
            steps.push(r.last.unwrap());
            t = if t_end - (t + acc.h) < 1e-12 {
                t_end
            } else {
                t + acc.h
            };
            y = acc.y1;
        }
        (y, r, steps)
    }

    #[test]
    fn error_control_meets_the_tolerance_against_the_closed_forms() {
        for &tol in &[1e-4, 1e-6, 1e-8] {
            let (y, r, _) = integrate(tol, 10.0);
            let err = (y - exact(10.0)).abs().max();
            // Global error over 10 s: within a small multiple of the tolerance.
            assert!(err < 20.0 * tol, "tol {tol}: error {err:e}");
            // The stiff components (lambda = -1e6) do not set the step: order 5 with an order-3
            // estimate takes about tol^(-1/4) steps.
            let expected = 10.0 * tol.powf(-0.25);
            assert!(
                (r.work.accepted as f64) < expected,
                "tol {tol}: {} steps",
                r.work.accepted
            );
        }
    }

    #[test]
    fn the_global_error_falls_with_the_tolerance() {
        let (y4, _, _) = integrate(1e-5, 5.0);
        let (y8, _, _) = integrate(1e-9, 5.0);
        let e4 = (y4 - exact(5.0)).abs().max();
        let e8 = (y8 - exact(5.0)).abs().max();
        assert!(e8 < 1e-2 * e4, "{e4:e} -> {e8:e}");
    }

    #[test]
    fn fixed_steps_converge_at_order_five_on_the_smooth_components() {
        // Oscillator and logistic only (the stiff ones are exact to rounding after a step).
        let run = |n: usize| {
            let mut sys = Test { evaluations: 0 };
            let mut r = Radau5::new(1e-12, State6::repeat(1.0), State6::repeat(1.0), 1.0, 1e-14);
            let h = 2.0 / n as f64;
            let (mut t, mut y) = (0.0, exact(0.0));
            for _ in 0..n {
                let f0 = sys.rhs(t, &y).unwrap();
                // A huge tolerance (scale 1) accepts every step: fixed steps.
                r.h = h;
                let acc = r.step(&mut sys, t, &y, &f0, h).unwrap();
                assert_eq!(acc.h, h);
                t += h;
                y = acc.y1;
            }
            let e = exact(t);
            (y[0] - e[0]).abs().max((y[3] - e[3]).abs())
        };
        let (e1, e2) = (run(8), run(16));
        let order = (e1 / e2).log2();
        assert!(
            (4.5..6.0).contains(&order),
            "observed order {order}: {e1:e} {e2:e}"
        );
    }

    #[test]
    fn the_dense_output_is_accurate_inside_the_steps() {
        let tol = 1e-8;
        let (_, r, steps) = integrate(tol, 3.0);
        let mut worst: f64 = 0.0;
        for s in &steps {
            for k in 1..8 {
                let theta = f64::from(k) / 8.0;
                let y = s.at_fraction(theta, r.nodes());
                let e = exact(s.t0 + theta * s.h);
                // The smooth components (the stiff ones' collocation polynomial is exact only
                // at the nodes).
                worst = worst.max((y[0] - e[0]).abs()).max((y[3] - e[3]).abs());
            }
        }
        // Order 3 between the nodes: within a small multiple of the tolerance.
        assert!(worst < 50.0 * tol, "{worst:e}");
    }
}
