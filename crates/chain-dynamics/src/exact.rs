//! The exact set-valued friction solve of one implicit step (model page §9).
//!
//! With the shape prescribed, each link's velocity components are affine in the body velocity,
//! `u_j = a_j . x + d_j`, and an implicit step that takes the friction at the step's end is the
//! optimality condition of the strictly convex, piecewise-quadratic problem
//!
//! ```text
//! minimise E(x) = 1/2 x^T M x - q^T x + w sum_j psi_j(a_j . x + d_j),
//! psi_j(u) = L+_j max(u, 0) + L-_j max(-u, 0) + c+_j/2 max(u, 0)^2 + c-_j/2 max(-u, 0)^2,
//! ```
//!
//! `M` symmetric positive definite (the locked inertia), `w > 0` (the step's weight of the
//! force, `beta h`), `L+-_j >= 0` the Coulomb-type levels of component `j` on its two sides and
//! `c+-_j >= 0` its viscous coefficients. The force on component `j` is `F_j = -psi_j'(u_j)`
//! where `u_j != 0`, and where `u_j = 0` (stuck) any `F_j = -lambda_j` with `lambda_j` in
//! `[-L-_j, L+_j]` that makes `x` stationary: `M x - q - w sum_j a_j F_j = 0`.
//!
//! [`ExactSolver::solve`] finds the minimiser exactly (no regularisation band) by a primal
//! active-set method over the stuck set `S` (at most three independent components, since `x`
//! has three entries):
//!
//! 1. on the current *piece* (the stuck set `S` held at zero velocity, every other component on
//!    a fixed side `s_j`) `E` is a quadratic; its minimiser on the affine set `u_S = 0` and the
//!    multipliers `lambda_S` follow from one 3 x 3 solve and a Schur complement of size `|S|`;
//! 2. from the iterate `x` towards that minimiser, the exact minimiser of `E` along the segment
//!    (a convex, piecewise-quadratic function of one variable, whose derivative jumps up where a
//!    component's velocity crosses zero) is found by walking its breakpoints in order;
//! 3. if the walk stops at a breakpoint (the derivative's jump takes it from negative to
//!    non-negative), that component sticks: it joins `S`; if it stops between breakpoints, the
//!    sides of the components it crossed change; if the piece's minimiser is the iterate
//!    itself, the multipliers are checked: all inside their bounds is the optimum (the KKT
//!    conditions hold: stuck forces inside their bounds, sliding forces at the level opposite
//!    their velocity), else the most violated component leaves `S` to slide on the side its
//!    multiplier points to (which is a descent direction).
//!
//! Finite termination: every move is along a descent direction with an exact line search, so
//! `E` strictly decreases; the iterate after a full move is the minimiser of its piece, so no
//! piece's minimiser is visited twice, and there are finitely many pieces (sides and stuck
//! sets). In floating point the iteration is also capped (then the step fails and is retried
//! shorter, as a Newton failure is).

use nalgebra::{Matrix3, Vector3};

/// One velocity component of the per-step problem.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Component {
    /// The row: `u = a . x + d` (m/s per body-velocity unit).
    pub(crate) a: Vector3<f64>,
    /// The offset (m/s): the component's velocity from the shape motion alone.
    pub(crate) d: f64,
    /// Coulomb-type level (N) for `u > 0` and for `u < 0` (`L+`, `L-`, both >= 0).
    pub(crate) level: [f64; 2],
    /// Viscous coefficient (kg/s) for `u > 0` and for `u < 0` (both >= 0).
    pub(crate) viscous: [f64; 2],
}

impl Component {
    /// Whether the component has a kink (a Coulomb-type level) or a change of curvature at zero.
    #[inline]
    fn has_breakpoint(&self) -> bool {
        self.level[0] > 0.0 || self.level[1] > 0.0 || self.viscous[0] != self.viscous[1]
    }

    /// Whether the component can stick (its potential has a kink at zero).
    #[inline]
    fn can_stick(&self) -> bool {
        self.level[0] + self.level[1] > 0.0
    }

    /// `psi'(u)` on side `side` (+1: `u >= 0` branch, -1: `u <= 0` branch).
    #[inline]
    fn slope(&self, side: i8, u: f64) -> f64 {
        if side > 0 {
            self.level[0] + self.viscous[0] * u
        } else {
            -self.level[1] + self.viscous[1] * u
        }
    }

    /// `psi''` on side `side`.
    #[inline]
    fn curvature(&self, side: i8) -> f64 {
        if side > 0 {
            self.viscous[0]
        } else {
            self.viscous[1]
        }
    }

    /// The potential `psi(u)`.
    #[cfg(test)]
    pub(crate) fn potential(&self, u: f64) -> f64 {
        if u >= 0.0 {
            self.level[0] * u + 0.5 * self.viscous[0] * u * u
        } else {
            -self.level[1] * u + 0.5 * self.viscous[1] * u * u
        }
    }
}

/// The most components that can be stuck at once (independent constraints on three unknowns).
pub(crate) const MAX_STUCK: usize = 3;

/// A component stuck at the solution is taken as violating its bound only beyond this fraction
/// of its bound (rounding of the multipliers; a multiplier exactly at its bound is the moment of
/// break-away, where sticking and sliding agree).
const BOUND_SLACK: f64 = 1e-12;

/// A constraint joins the stuck set only if its row keeps the stuck rows' Gram determinant (in
/// the metric of the piece's Hessian) above this fraction of the product of their norms.
const INDEPENDENCE: f64 = 1e-10;

/// A component whose velocity is below this fraction of the size of its terms (`|a| |x| + |d|`)
/// counts as at zero when the iteration cannot descend otherwise (rounding at a kink).
const NEAR_ZERO: f64 = 1e-12;

/// A move towards the piece's minimiser shorter than this fraction of the iterate's size is
/// rounding: the iterate is that minimiser.
const ROUNDING: f64 = 1024.0 * f64::EPSILON;

/// The outcome of one [`ExactSolver::solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Solve {
    /// The minimiser.
    pub(crate) x: Vector3<f64>,
    /// Active-set iterations (piece solves).
    pub(crate) iterations: u32,
    /// Passes over the components (line-search evaluations and piece assembly).
    pub(crate) passes: u32,
}

/// The solver's state and scratch (allocated once; [`solve`](Self::solve) allocates nothing).
#[derive(Clone, Debug, Default)]
pub(crate) struct ExactSolver {
    /// The problem's components (set by the caller).
    pub(crate) comps: Vec<Component>,
    /// Velocity of each component at the iterate (exactly 0 for stuck ones).
    u: Vec<f64>,
    /// Side of each component not stuck (+1 or -1; for `u = 0` the side it leaves to).
    side: Vec<i8>,
    /// Per component: in the stuck set.
    stuck_flag: Vec<bool>,
    /// The stuck set (component indices), `n_stuck` of them.
    stuck: [usize; MAX_STUCK],
    n_stuck: usize,
    /// The multipliers `lambda` of the stuck set at the solution (`F = -lambda`).
    lambda: [f64; MAX_STUCK],
}

/// The piece's minimiser and multipliers, or `None` if the stuck rows are dependent.
struct Piece {
    x: Vector3<f64>,
    lambda: [f64; MAX_STUCK],
}

impl ExactSolver {
    /// A solver for `n` components.
    pub(crate) fn new(n: usize) -> Self {
        Self {
            comps: vec![Component::default(); n],
            u: vec![0.0; n],
            side: vec![1; n],
            stuck_flag: vec![false; n],
            stuck: [0; MAX_STUCK],
            n_stuck: 0,
            lambda: [0.0; MAX_STUCK],
        }
    }

    /// Forgets the stuck set (the next solve starts from none).
    pub(crate) fn clear_stuck(&mut self) {
        for &j in &self.stuck[..self.n_stuck] {
            self.stuck_flag[j] = false;
        }
        self.n_stuck = 0;
    }

    /// Whether component `j` is stuck at the last solution.
    #[inline]
    pub(crate) fn is_stuck(&self, j: usize) -> bool {
        self.stuck_flag[j]
    }

    /// The stuck components at the last solution.
    pub(crate) fn stuck_set(&self) -> &[usize] {
        &self.stuck[..self.n_stuck]
    }

    /// Velocity of component `j` at the last solution (exactly 0 when stuck).
    #[cfg(test)]
    pub(crate) fn velocity(&self, j: usize) -> f64 {
        self.u[j]
    }

    /// The force (N) on component `j` at the last solution: `-psi'(u)` when sliding, the
    /// constraint force `-lambda` when stuck.
    pub(crate) fn force(&self, j: usize) -> f64 {
        if self.stuck_flag[j] {
            let k = self.stuck[..self.n_stuck]
                .iter()
                .position(|&s| s == j)
                .unwrap_or(0);
            -self.lambda[k]
        } else {
            -self.comps[j].slope(self.side[j], self.u[j])
        }
    }

    /// The objective `E(x)` (for tests).
    #[cfg(test)]
    pub(crate) fn objective(
        &self,
        m: &Matrix3<f64>,
        q: &Vector3<f64>,
        w: f64,
        x: &Vector3<f64>,
    ) -> f64 {
        let mut e = 0.5 * x.dot(&(m * x)) - q.dot(x);
        for c in &self.comps {
            e += w * c.potential(c.a.dot(x) + c.d);
        }
        e
    }

    /// The minimiser of the piece: stuck set held at zero, the others on their sides.
    fn piece(&self, m: &Matrix3<f64>, q: &Vector3<f64>, w: f64) -> Option<Piece> {
        let mut h = *m;
        let mut g = *q;
        for (j, c) in self.comps.iter().enumerate() {
            if self.stuck_flag[j] {
                continue;
            }
            let s = self.side[j];
            let cv = c.curvature(s);
            // psi'(a.x + d) = slope(s, 0) + cv (a.x + d): linear part to the right-hand side,
            // curvature to the Hessian.
            g -= c.a * (w * (c.slope(s, 0.0) + cv * c.d));
            if cv != 0.0 {
                h += c.a * c.a.transpose() * (w * cv);
            }
        }
        let chol = h.cholesky()?;
        let x_free = chol.solve(&g);
        let k = self.n_stuck;
        if k == 0 {
            return Some(Piece {
                x: x_free,
                lambda: [0.0; MAX_STUCK],
            });
        }
        // Y = H^-1 A^T, Schur complement A Y (k x k, padded with the identity).
        let mut y = [Vector3::zeros(); MAX_STUCK];
        for (i, &j) in self.stuck[..k].iter().enumerate() {
            y[i] = chol.solve(&self.comps[j].a);
        }
        let mut schur = Matrix3::identity();
        let mut rhs = Vector3::zeros();
        for (r, &jr) in self.stuck[..k].iter().enumerate() {
            let ar = &self.comps[jr].a;
            for (col, yc) in y[..k].iter().enumerate() {
                schur[(r, col)] = ar.dot(yc);
            }
            rhs[r] = ar.dot(&x_free) + self.comps[jr].d;
        }
        let nu = schur.lu().solve(&rhs)?;
        let mut x = x_free;
        let mut lambda = [0.0; MAX_STUCK];
        for i in 0..k {
            x -= y[i] * nu[i];
            lambda[i] = nu[i] / w;
        }
        if !(x.iter().all(|v| v.is_finite()) && lambda.iter().all(|v| v.is_finite())) {
            return None;
        }
        Some(Piece { x, lambda })
    }

    /// Whether component `j`'s row is independent of the stuck rows (Gram determinant in the
    /// metric `m^-1`, relative to the product of the rows' norms there).
    fn independent(&self, m_chol: &nalgebra::Cholesky<f64, nalgebra::U3>, j: usize) -> bool {
        let k = self.n_stuck;
        if k >= MAX_STUCK {
            return false;
        }
        let mut rows = [Vector3::zeros(); MAX_STUCK + 1];
        for (i, &s) in self.stuck[..k].iter().enumerate() {
            rows[i] = self.comps[s].a;
        }
        rows[k] = self.comps[j].a;
        let mut gram = Matrix3::identity();
        let mut norms = 1.0;
        let solved: [Vector3<f64>; MAX_STUCK + 1] = std::array::from_fn(|i| {
            if i <= k {
                m_chol.solve(&rows[i])
            } else {
                Vector3::zeros()
            }
        });
        for r in 0..=k {
            for c in 0..=k {
                gram[(r, c)] = rows[r].dot(&solved[c]);
            }
            norms *= gram[(r, r)];
        }
        norms > 0.0 && gram.determinant() > INDEPENDENCE * norms
    }

    fn add_stuck(&mut self, j: usize) {
        self.stuck[self.n_stuck] = j;
        self.n_stuck += 1;
        self.stuck_flag[j] = true;
        self.u[j] = 0.0;
    }

    fn remove_stuck(&mut self, k: usize, side: i8) {
        let j = self.stuck[k];
        self.stuck_flag[j] = false;
        self.side[j] = side;
        self.u[j] = 0.0;
        for i in k..self.n_stuck - 1 {
            self.stuck[i] = self.stuck[i + 1];
        }
        self.n_stuck -= 1;
    }

    /// Minimises `E` (see the module docs) from the start `x0`, keeping the stuck set of the
    /// last solve if `warm` (the start is then first moved to that set's piece minimiser, which
    /// satisfies its constraints at the current rows; dropped if they are dependent). `None`
    /// if the iteration did not finish within `max_iterations` (or a solve broke down).
    pub(crate) fn solve(
        &mut self,
        m: &Matrix3<f64>,
        q: &Vector3<f64>,
        w: f64,
        x0: &Vector3<f64>,
        warm: bool,
        max_iterations: u32,
    ) -> Option<Solve> {
        let mut passes = 0u32;
        let m_chol = m.cholesky()?;
        let mut x = *x0;
        // Sides from the start.
        for (j, c) in self.comps.iter().enumerate() {
            let u = c.a.dot(&x) + c.d;
            self.u[j] = u;
            self.side[j] = if u < 0.0 { -1 } else { 1 };
        }
        passes += 1;
        if !warm {
            self.clear_stuck();
        } else if self.n_stuck > 0 {
            for &j in &self.stuck[..self.n_stuck] {
                self.u[j] = 0.0;
            }
            passes += 1;
            match self.piece(m, q, w) {
                Some(p) => {
                    x = p.x;
                    for (j, c) in self.comps.iter().enumerate() {
                        if self.stuck_flag[j] {
                            self.u[j] = 0.0;
                        } else {
                            let u = c.a.dot(&x) + c.d;
                            self.u[j] = u;
                            self.side[j] = if u < 0.0 { -1 } else { 1 };
                        }
                    }
                    passes += 1;
                }
                None => self.clear_stuck(),
            }
        }
        let mut iterations = 0u32;
        // A component that just left the stuck set (it must not rejoin at zero step length).
        let mut released: Option<usize> = None;
        loop {
            if iterations >= max_iterations {
                return None;
            }
            iterations += 1;
            passes += 1;
            let piece = self.piece(m, q, w)?;
            let d = piece.x - x;
            let scale = x.abs().max() + piece.x.abs().max();
            // At the piece's minimiser to rounding (the solves' rounding is a few hundred ulps
            // of the largest entry; a smaller move would leave `x` where it is).
            if d.abs().max() <= ROUNDING * scale {
                // At the piece's minimiser: the multipliers decide.
                x = piece.x;
                self.lambda = piece.lambda;
                let mut worst: Option<(usize, i8, f64)> = None;
                for k in 0..self.n_stuck {
                    let c = &self.comps[self.stuck[k]];
                    let l = piece.lambda[k];
                    let slack = BOUND_SLACK * (c.level[0] + c.level[1]);
                    let (excess, side) = if l > c.level[0] + slack {
                        ((l - c.level[0]) / (c.level[0] + c.level[1]), 1)
                    } else if l < -c.level[1] - slack {
                        ((-c.level[1] - l) / (c.level[0] + c.level[1]), -1)
                    } else {
                        continue;
                    };
                    if worst.is_none_or(|(_, _, e)| excess > e) {
                        worst = Some((k, side, excess));
                    }
                }
                match worst {
                    None => {
                        // The sliding velocities at the solution itself (not their updates).
                        for (j, c) in self.comps.iter().enumerate() {
                            if !self.stuck_flag[j] {
                                self.u[j] = c.a.dot(&x) + c.d;
                            }
                        }
                        return Some(Solve {
                            x,
                            iterations,
                            passes,
                        });
                    }
                    Some((k, side, _)) => {
                        released = Some(self.stuck[k]);
                        self.remove_stuck(k, side);
                        continue;
                    }
                }
            }
            // The exact line search along d on [0, 1].
            passes += 1;
            let md = m * d;
            let dmd = d.dot(&md);
            let g0 = d.dot(&(m * x - q));
            let mut s_cur = 0.0f64;
            // The right derivative of E along d at s, and the curvature after s.
            let deriv = |solver: &Self, s: f64| -> (f64, f64) {
                let mut g = g0 + s * dmd;
                let mut h = dmd;
                for (j, c) in solver.comps.iter().enumerate() {
                    if solver.stuck_flag[j] {
                        continue;
                    }
                    let r = c.a.dot(&d);
                    if r == 0.0 {
                        continue;
                    }
                    let mut u = solver.u[j] + s * r;
                    // At its breakpoint (to rounding) a component is at zero, leaving to the
                    // side it moves to.
                    if u.abs() <= 8.0 * f64::EPSILON * (solver.u[j].abs() + (s * r).abs()) {
                        u = 0.0;
                    }
                    let side = if u > 0.0 {
                        1
                    } else if u < 0.0 {
                        -1
                    } else if r > 0.0 {
                        1
                    } else {
                        -1
                    };
                    g += w * r * c.slope(side, u);
                    h += w * r * r * c.curvature(side);
                }
                (g, h)
            };
            let (mut g, mut h) = deriv(self, 0.0);
            passes += 1;
            if g >= 0.0 {
                // Not a descent direction: a component at zero velocity outside the stuck set
                // blocks it (it would have to stick).
                // Also one at zero to rounding (its side then flips back and forth between
                // pieces): the nearest to zero, relative to the size of its terms.
                let xs = x.abs().max();
                let mut nearest: Option<(usize, f64)> = None;
                for (j, c) in self.comps.iter().enumerate() {
                    if self.stuck_flag[j] || !c.can_stick() || Some(j) == released {
                        continue;
                    }
                    let size = c.a.abs().max() * xs + c.d.abs();
                    let r = self.u[j].abs() / size.max(f64::MIN_POSITIVE);
                    if r <= NEAR_ZERO && nearest.is_none_or(|(_, b)| r < b) {
                        nearest = Some((j, r));
                    }
                }
                let added = match nearest {
                    Some((j, _)) if self.independent(&m_chol, j) => {
                        self.add_stuck(j);
                        true
                    }
                    _ => false,
                };
                released = None;
                if !added {
                    // Rounding: the iterate is the piece's minimiser to within it.
                    x = piece.x;
                    for (j, c) in self.comps.iter().enumerate() {
                        if !self.stuck_flag[j] && c.a.dot(&d) != 0.0 {
                            let u = c.a.dot(&x) + c.d;
                            self.u[j] = u;
                            if u != 0.0 {
                                self.side[j] = if u > 0.0 { 1 } else { -1 };
                            }
                        }
                    }
                }
                continue;
            }
            released = None;
            let s_end;
            let mut stick: Option<usize> = None;
            loop {
                // The next breakpoint ahead of s_cur.
                let mut s_next = f64::INFINITY;
                let mut at_next: Option<usize> = None;
                for (j, c) in self.comps.iter().enumerate() {
                    if self.stuck_flag[j] || !c.has_breakpoint() {
                        continue;
                    }
                    let r = c.a.dot(&d);
                    let u = self.u[j];
                    if u == 0.0 || r == 0.0 || (u > 0.0) == (r > 0.0) {
                        continue;
                    }
                    let s = -u / r;
                    if s > s_cur && s < s_next {
                        s_next = s;
                        at_next = Some(j);
                    }
                }
                // The root of the derivative on this piece of the segment.
                let root = if h > 0.0 {
                    s_cur - g / h
                } else {
                    f64::INFINITY
                };
                if root <= s_next.min(1.0) {
                    s_end = root.max(s_cur);
                    break;
                }
                if s_next >= 1.0 {
                    s_end = 1.0;
                    break;
                }
                let j = at_next.unwrap_or(0);
                (g, h) = deriv(self, s_next);
                passes += 1;
                if g >= 0.0 && self.comps[j].can_stick() {
                    // The derivative's jump at the breakpoint makes it non-negative: the
                    // minimum is at the kink, where component j sticks.
                    s_end = s_next;
                    stick = Some(j);
                    break;
                }
                s_cur = s_next;
            }
            // Move to s_end.
            let full = s_end >= 1.0 && stick.is_none();
            x = if full { piece.x } else { x + d * s_end };
            for (j, c) in self.comps.iter().enumerate() {
                if self.stuck_flag[j] {
                    continue;
                }
                let r = c.a.dot(&d);
                if r == 0.0 {
                    continue;
                }
                let u = self.u[j] + s_end * r;
                // A component that reached zero exactly keeps the side it moves to.
                let crossed = self.u[j] != 0.0 && (u == 0.0 || (u > 0.0) != (self.u[j] > 0.0));
                self.u[j] = u;
                if u > 0.0 {
                    self.side[j] = 1;
                } else if u < 0.0 {
                    self.side[j] = -1;
                } else if crossed {
                    self.side[j] = if r > 0.0 { 1 } else { -1 };
                }
            }
            passes += 1;
            if let Some(j) = stick {
                if self.independent(&m_chol, j) {
                    self.add_stuck(j);
                } else {
                    // Dependent on the stuck rows (degenerate): it stays at zero, sliding.
                    self.u[j] = 0.0;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A random SPD matrix and components from a seed-free strategy.
    fn spd(a: [f64; 6]) -> Matrix3<f64> {
        let l = Matrix3::new(
            1.0 + a[0].abs(),
            0.0,
            0.0,
            a[1],
            1.0 + a[2].abs(),
            0.0,
            a[3],
            a[4],
            1.0 + a[5].abs(),
        );
        l * l.transpose()
    }

    fn comps_strategy(n: usize) -> impl Strategy<Value = Vec<Component>> {
        prop::collection::vec(
            (
                prop::array::uniform3(-1.0f64..1.0),
                -1.0f64..1.0,
                prop::array::uniform2(0.0f64..1.0),
                prop::array::uniform2(0.0f64..0.5),
                0u8..4,
            )
                .prop_map(|(a, d, level, viscous, kind)| Component {
                    a: Vector3::from(a),
                    d,
                    // Mix: pure Coulomb, Coulomb + viscous, viscous only, anisotropic.
                    level: if kind == 2 { [0.0; 2] } else { level },
                    viscous: if kind == 0 { [0.0; 2] } else { viscous },
                }),
            1..n,
        )
    }

    /// KKT check of a solution, independently of the solver's bookkeeping: every component with
    /// `u != 0` (beyond a tolerance) contributes `-psi'(u)`; the stuck ones' forces are found by
    /// least squares from the stationarity residual, and must lie inside their bounds.
    fn check_kkt(
        solver: &ExactSolver,
        m: &Matrix3<f64>,
        q: &Vector3<f64>,
        w: f64,
        x: &Vector3<f64>,
    ) {
        let mut r = m * x - q;
        let scale = 1.0 + x.norm() + q.norm();
        let mut zero = Vec::new();
        for (j, c) in solver.comps.iter().enumerate() {
            let u = c.a.dot(x) + c.d;
            if u.abs() <= 1e-10 * (1.0 + c.d.abs()) && c.can_stick() {
                zero.push(j);
            } else {
                let side = if u >= 0.0 { 1 } else { -1 };
                r += c.a * (w * c.slope(side, u));
            }
        }
        assert!(
            zero.len() <= 3,
            "more than three stuck components: {zero:?}"
        );
        // r + w sum_zero a_j lambda_j = 0 with lambda_j in [-L-, L+].
        if zero.is_empty() {
            assert!(r.norm() <= 1e-9 * scale, "stationarity residual {r}");
            return;
        }
        let k = zero.len();
        let mut a = nalgebra::DMatrix::zeros(3, k);
        for (col, &j) in zero.iter().enumerate() {
            a.set_column(col, &(solver.comps[j].a * w));
        }
        let svd = a.clone().svd(true, true);
        let lambda = svd
            .solve(
                &nalgebra::DVector::from_column_slice((-r).as_slice()),
                1e-12,
            )
            .unwrap();
        let res = &a * &lambda + nalgebra::DVector::from_column_slice(r.as_slice());
        assert!(
            res.norm() <= 1e-8 * scale,
            "stuck forces cannot balance: residual {}",
            res.norm()
        );
        for (col, &j) in zero.iter().enumerate() {
            let c = &solver.comps[j];
            let l = lambda[col];
            let tol = 1e-8 * (1.0 + c.level[0] + c.level[1]);
            assert!(
                l <= c.level[0] + tol && l >= -c.level[1] - tol,
                "stuck component {j}: lambda {l} outside [{}, {}]",
                -c.level[1],
                c.level[0]
            );
        }
    }

    /// No point of a 3 x 3 x 3 grid around the solution at three radii has a lower objective
    /// (a second, derivative-free check beside the KKT conditions: `E` is convex, so a local
    /// minimiser is the global one).
    fn no_better_nearby(
        solver: &ExactSolver,
        m: &Matrix3<f64>,
        q: &Vector3<f64>,
        w: f64,
        x: &Vector3<f64>,
    ) {
        let e0 = solver.objective(m, q, w, x);
        for r in [1e-2, 1e-4, 1e-6] {
            for i in -1i32..=1 {
                for j in -1i32..=1 {
                    for k in -1i32..=1 {
                        let y = x + Vector3::new(i as f64, j as f64, k as f64) * r;
                        let e = solver.objective(m, q, w, &y);
                        assert!(
                            e >= e0 - 1e-12 * (1.0 + e0.abs()),
                            "E({y}) = {e} < E(x) = {e0}"
                        );
                    }
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]
        #[test]
        fn the_solution_satisfies_the_kkt_conditions(
            mm in prop::array::uniform6(-1.0f64..1.0),
            q in prop::array::uniform3(-3.0f64..3.0),
            w in 0.1f64..3.0,
            comps in comps_strategy(24),
            x0 in prop::array::uniform3(-1.0f64..1.0),
        ) {
            let m = spd(mm);
            let q = Vector3::from(q);
            let mut solver = ExactSolver::new(comps.len());
            solver.comps.copy_from_slice(&comps);
            let s = solver.solve(&m, &q, w, &Vector3::from(x0), false, 400).expect("finished");
            check_kkt(&solver, &m, &q, w, &s.x);
            no_better_nearby(&solver, &m, &q, w, &s.x);
            // The solver's own forces: stuck inside the bounds, sliding at -psi'(u).
            let mut wrench = Vector3::zeros();
            for (j, c) in comps.iter().enumerate() {
                let f = solver.force(j);
                if solver.is_stuck(j) {
                    prop_assert!(f >= -c.level[0] - 1e-9 && f <= c.level[1] + 1e-9);
                    prop_assert!((c.a.dot(&s.x) + c.d).abs() <= 1e-9);
                } else {
                    let u = solver.velocity(j);
                    prop_assert!(u * f <= 1e-12, "sliding force {f} not opposing u {u}");
                }
                wrench += c.a * f;
            }
            let r = m * s.x - q - wrench * w;
            prop_assert!(r.norm() <= 1e-9 * (1.0 + q.norm()), "stationarity {r}");
            // A warm start from the solution's stuck set at another start finds the same point.
            let again = solver.solve(&m, &q, w, &Vector3::zeros(), true, 400).expect("warm");
            prop_assert!((again.x - s.x).norm() <= 1e-9 * (1.0 + s.x.norm()));
        }
    }

    /// Many random problems of the size of a 20-link chain: the KKT conditions hold, and the
    /// cases exercise one, two and three stuck components.
    #[test]
    fn random_problems_stick_up_to_three_components() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut counts = [0usize; 4];
        for _ in 0..2000 {
            let m = spd(std::array::from_fn(|_| next()));
            let q = Vector3::new(next(), next(), next()) * 2.0;
            let mut solver = ExactSolver::new(40);
            for c in solver.comps.iter_mut() {
                let l = 0.5 * (1.0 + next());
                *c = Component {
                    a: Vector3::new(next(), next(), next()),
                    d: 0.3 * next(),
                    level: [0.1 * l, 0.1 * l * (1.0 + 0.5 * next())],
                    viscous: [0.0; 2],
                };
            }
            let s = solver
                .solve(&m, &q, 1.0, &Vector3::zeros(), false, 400)
                .expect("finished");
            check_kkt(&solver, &m, &q, 1.0, &s.x);
            counts[solver.stuck_set().len()] += 1;
        }
        assert!(counts.iter().all(|&c| c > 20), "stuck-set sizes {counts:?}");
    }

    /// A one-dimensional case by hand: x scalar in the first coordinate, one Coulomb component
    /// u = x: minimise x^2/2 - q x + w L |x|: x = 0 for |q| <= w L, else q - w L sgn(q).
    #[test]
    fn a_single_coulomb_component_is_soft_thresholding() {
        let m = Matrix3::identity();
        let mut solver = ExactSolver::new(1);
        solver.comps[0] = Component {
            a: Vector3::x(),
            d: 0.0,
            level: [0.5, 0.5],
            viscous: [0.0; 2],
        };
        for (q, expect) in [(0.3, 0.0), (-0.49, 0.0), (2.0, 1.5), (-1.0, -0.5)] {
            let s = solver
                .solve(
                    &m,
                    &Vector3::new(q, 0.0, 0.0),
                    1.0,
                    &Vector3::new(0.7, 0.0, 0.0),
                    false,
                    20,
                )
                .unwrap();
            assert!((s.x.x - expect).abs() < 1e-15, "q {q}: x {}", s.x.x);
            if expect == 0.0 {
                assert!(solver.is_stuck(0));
                assert!((solver.force(0) - -q).abs() < 1e-15);
            }
        }
    }
}
