//! The actuated model: joint angles as state, joint torques as input (model page §7, last hint).

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3};
use resistive_friction::{FrozenLevelLaw, Regularization};

use crate::environment::{LineTerm, freeze_levels, step_length_along};
use crate::kinematics::{ChainData, cross, perp};
use crate::sim::{
    BAND_FACTOR, BDF2_ESTIMATE, MAX_GROWTH, MAX_SWITCH_CUTS, MIN_SHRINK, SAFETY, SWITCH_OVERSHOOT,
    Schedule, next_step,
};
use crate::{Accuracy, Chain, ChainError, Environment, RunStats};
use lie_se2::{Pose, Twist};

/// What a [`JointActuation`] sees when asked for torques: the time and the joint state.
#[derive(Clone, Copy, Debug)]
pub struct ActuationContext<'a> {
    /// Time (s).
    pub time: f64,
    /// Joint angles `phi_k` (rad), joint 0 first, length `N - 1`.
    pub joint_angles: &'a [f64],
    /// Joint rates `phi_k'` (rad/s), length `N - 1`.
    pub joint_rates: &'a [f64],
}

/// The joint torque input of an [`ActuatedSimulation`]: servos, ideal torque feeds, a user's
/// model.
///
/// [`torques`](Self::torques) is evaluated at trial states inside the implicit step's Newton
/// iteration, so it must not change the actuator's state; [`accept`](Self::accept) is called
/// once per accepted step, at its end, for models with memory (a controller's integrator, a
/// deadband's latch). `impl JointActuation for ()` is the unactuated chain (zero torques).
pub trait JointActuation {
    /// Write the torque `tau_k` (N m) of every joint into `torques` (length `N - 1`), with the
    /// sign of [`inverse_dynamics`](crate::inverse_dynamics) (the torque link `k` exerts on link
    /// `k + 1`, counter-clockwise positive).
    ///
    /// # Errors
    /// Whatever the model reports (e.g. a gait that cannot be evaluated); the step fails with it.
    fn torques(&self, ctx: &ActuationContext<'_>, torques: &mut [f64]) -> Result<(), ChainError>;

    /// The diagonal derivatives `d tau_k / d phi_k` (N m/rad, into `stiffness`) and
    /// `d tau_k / d phi_k'` (N m s/rad, into `damping`), both zeroed before the call, for the
    /// Jacobian of the implicit step (they make stiff servos converge in few iterations; they do
    /// not change the solution). Default: leaves them zero.
    fn derivatives(&self, ctx: &ActuationContext<'_>, stiffness: &mut [f64], damping: &mut [f64]) {
        let _ = (ctx, stiffness, damping);
    }

    /// Called at the end of every accepted step with the new state (default: nothing).
    fn accept(&mut self, ctx: &ActuationContext<'_>) {
        let _ = ctx;
    }

    /// The number of joints this actuation drives, if it is fixed (a torque table, one servo
    /// per joint): [`ActuatedSimulation::new`] refuses a chain with another number (default:
    /// `None`, any chain; such an actuation must fill torque buffers of any length).
    fn joint_count(&self) -> Option<usize> {
        None
    }
}

impl JointActuation for () {
    fn torques(&self, _ctx: &ActuationContext<'_>, torques: &mut [f64]) -> Result<(), ChainError> {
        torques.iter_mut().for_each(|t| *t = 0.0);
        Ok(())
    }
}

/// Joint torques given as samples in time, linearly interpolated (held beyond the ends, or
/// repeated with a period): the ideal torque feed, e.g. the torques
/// [`Simulation::joint_torques`](crate::Simulation::joint_torques) reports along a prescribed
/// gait.
#[derive(Clone, Debug, PartialEq)]
pub struct TorqueFeed {
    times: Vec<f64>,
    /// Row-major: `torques[s * joints + k]`.
    torques: Vec<f64>,
    joints: usize,
    period: Option<f64>,
}

impl TorqueFeed {
    /// A feed from sample times (s, strictly increasing, at least one) and one row of `joints`
    /// torques (N m; at least one joint) per sample, row-major. With `period` (s, > 0) the time
    /// is taken modulo the period from the first sample on; the samples should then span one
    /// period.
    ///
    /// # Errors
    /// [`ChainError::TorqueFeedShape`] for no samples, no joints or a torque count other than
    /// `times.len() * joints`; [`ChainError::InvalidOption`] for times not strictly increasing
    /// or not finite, a non-finite torque or a bad period.
    pub fn new(
        times: Vec<f64>,
        torques: Vec<f64>,
        joints: usize,
        period: Option<f64>,
    ) -> Result<Self, ChainError> {
        if times.is_empty() || joints == 0 || times.len().checked_mul(joints) != Some(torques.len())
        {
            return Err(ChainError::TorqueFeedShape {
                times: times.len(),
                torques: torques.len(),
                joints,
            });
        }
        if let Some(w) = times
            .windows(2)
            .find(|w| !(w[0].is_finite() && w[1].is_finite() && w[1] > w[0]))
        {
            return Err(ChainError::InvalidOption {
                name: "torque feed times (allowed: finite, strictly increasing)",
                value: w[1],
            });
        }
        if let Some(v) = torques.iter().find(|v| !v.is_finite()) {
            return Err(ChainError::InvalidOption {
                name: "torque feed torque (allowed: finite N m)",
                value: *v,
            });
        }
        if let Some(p) = period.filter(|p| !(p.is_finite() && *p > 0.0)) {
            return Err(ChainError::InvalidOption {
                name: "torque feed period (allowed: finite, > 0 s)",
                value: p,
            });
        }
        Ok(Self {
            times,
            torques,
            joints,
            period,
        })
    }

    /// The number of joints of every row.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// The interpolated torques at time `t` (s) into `out` (length: the feed's
    /// [`joints`](Self::joints)).
    ///
    /// # Errors
    /// [`ChainError::TorqueFeedBuffer`] if `out` has another length.
    pub fn sample(&self, t: f64, out: &mut [f64]) -> Result<(), ChainError> {
        if out.len() != self.joints {
            return Err(ChainError::TorqueFeedBuffer {
                given: out.len(),
                joints: self.joints,
            });
        }
        let t0 = self.times[0];
        let t = match self.period {
            Some(p) => t0 + (t - t0).rem_euclid(p),
            None => t,
        };
        let j = self.joints;
        let n = self.times.len();
        let row = |s: usize| &self.torques[s * j..(s + 1) * j];
        if n == 1 || t <= t0 {
            out.copy_from_slice(row(0));
            return Ok(());
        }
        if t >= self.times[n - 1] {
            out.copy_from_slice(row(n - 1));
            return Ok(());
        }
        let s = self.times.partition_point(|&x| x <= t).max(1) - 1;
        let (ta, tb) = (self.times[s], self.times[s + 1]);
        let w = (t - ta) / (tb - ta);
        for ((o, a), b) in out.iter_mut().zip(row(s)).zip(row(s + 1)) {
            *o = a + (b - a) * w;
        }
        Ok(())
    }
}

impl JointActuation for TorqueFeed {
    fn torques(&self, ctx: &ActuationContext<'_>, torques: &mut [f64]) -> Result<(), ChainError> {
        self.sample(ctx.time, torques)
    }

    fn joint_count(&self) -> Option<usize> {
        Some(self.joints)
    }
}

/// Newton's iteration keeps a step's factored Newton matrix over its iterations (and its
/// evaluations after the first skip the matrices) while the update shrinks by this factor an
/// iteration and the full step is taken; otherwise the next iteration evaluates and factors
/// the matrix afresh. Measured (HS-81 benchmark cases, one cycle at the default fixed steps):
/// Newton iterations viscous 236 -> 244, fine sand 16,756 -> 16,776, with one factorisation a
/// step instead of one an iteration; keeping the factor over steps as well (the same `beta h`)
/// raised them to 290 and 26,067 (the matrix moves with the configuration).
const REFRESH_RATE: f64 = 0.5;

/// Newton's convergence test: the iterate `x + dv` is accepted when its distance to the
/// solution, estimated as `rate / (1 - rate) |dv|` from the contraction `rate = |dv| /
/// |dv_prev|` of the last full update (the geometric tail of a linearly converging iteration:
/// Hairer & Wanner, *Solving Ordinary Differential Equations II*, 2nd ed., 1996, sec. IV.8,
/// eqs. (8.10)-(8.11)), is within `tolerance`, or when `|dv|` itself is (`rate` >= 1, or no
/// full update before it). The plain test `|dv| <= tolerance` bounds the distance of `x`, the
/// iterate before the update, and so takes one iteration more than the accuracy asked for
/// whenever the iteration contracts fast: measured on the HS-81 benchmark cycle (viscous, 32
/// fixed steps, the third cycle) the plain test took 182 Newton iterations and 200 force
/// evaluations, this one 150 and 168; under error control at 1e-4 3,455 -> 2,322, at 1e-6
/// 12,065 -> 8,429 (`nereis-servo`'s `error_controlled_work` probe).
///
/// Used only when every link's law (frozen at the step's lag) is linear in the velocities:
/// with a Coulomb-type law the updates' ratio misjudges the distance when an iterate crosses
/// the regularisation band's kink under a factor formed on its other side (measured: the
/// Coulomb box law at 1024 steps a cycle ended 2.3e-7 rad in heading off the BDF2 solution,
/// against 1e-13 with the plain test, more than the step error there; estimating from the
/// larger of the last two ratios avoided it but saved almost nothing on sand), so there the
/// plain test stays and the runs are bit-identical to it.
#[inline]
fn converged_after(update: f64, rate: f64, tolerance: f64) -> bool {
    update <= tolerance || (rate < 1.0 && update * rate <= tolerance * (1.0 - rate))
}

/// Joint `k`'s unit twist at the body origin (body frame): the rotation with unit rate about
/// the joint's position `o_k`, `(v_o, omega) = (-J o_k, 1) = (o_k.y, -o_k.x, 1)`.
#[inline(always)]
fn joint_twist(o: Vector2<f64>) -> Vector3<f64> {
    Vector3::new(o.y, -o.x, 1.0)
}

/// The twist of every link (at the body origin, body frame; `N` of them into `out`) for the
/// generalised velocities `x = (xi, r')`: the central link `c` moves with `xi`, joint `k` adds
/// `S_k x_{3+k}` to the links ahead of it (`k >= c`) or subtracts it from the links behind it
/// (`k < c`), `S_k` its [`joint_twist`]. Link `i`'s centre then moves with `W_i x = (V.x -
/// V.z p_i.y, V.y + V.z p_i.x)` and turns with `w_i x = V.z`: the partial velocities of
/// [`ActuatedSimulation`]'s equations, in O(N).
fn link_twists(c: usize, joints: &[Vector2<f64>], x: &DVector<f64>, out: &mut [Vector3<f64>]) {
    let n = out.len();
    out[c] = Vector3::new(x[0], x[1], x[2]);
    for k in c..n - 1 {
        out[k + 1] = out[k] + joint_twist(joints[k]) * x[3 + k];
    }
    for k in (1..=c).rev() {
        let j = k - 1;
        out[j] = out[k] - joint_twist(joints[j]) * x[3 + j];
    }
}

/// The generalised forces `sum_i W_i^T (F_i, tau_i)` of link wrenches (about the body origin,
/// body frame: `(F_i, p_i x F_i + tau_i)`) into `out`: the group rows are the total wrench,
/// joint `k`'s row the unit twist `S_k` dotted with the total wrench of the links it turns
/// (those ahead of it for `k >= c`, with the sign `-1` those behind it for `k < c`), the sums
/// accumulated from the chain's ends in O(N).
fn generalised_forces(
    c: usize,
    joints: &[Vector2<f64>],
    wrenches: &[Vector3<f64>],
    out: &mut DVector<f64>,
) {
    let n = wrenches.len();
    let mut head = Vector3::zeros();
    for k in (c..n - 1).rev() {
        head += wrenches[k + 1];
        out[3 + k] = joint_twist(joints[k]).dot(&head);
    }
    let mut tail = Vector3::zeros();
    for j in 0..c {
        tail += wrenches[j];
        out[3 + j] = -joint_twist(joints[j]).dot(&tail);
    }
    let total = head + tail + wrenches[c];
    out[0] = total.x;
    out[1] = total.y;
    out[2] = total.z;
}

/// Link `i`'s 3 x 3 tensor about the body origin, `G_i^T A G_i + J_i e_3 e_3^T` with `G_i = [I_2
/// | J p_i]` and the symmetric 2 x 2 `A = [[a, b], [b, d]]` acting on its centre velocity
/// (`A = m_i I_2` for the mass matrix, `m_i I_2 - beta h D_i` for the Newton matrix): the
/// quadratic form `u^T A u + J_i omega^2` of the link's twist.
#[inline(always)]
fn link_tensor(a: f64, b: f64, d: f64, ji: f64, p: Vector2<f64>) -> Matrix3<f64> {
    let (qx, qy) = (-p.y, p.x);
    let (ex, ey) = (a * qx + b * qy, b * qx + d * qy);
    Matrix3::new(a, b, ex, b, d, ey, ex, ey, qx * ex + qy * ey + ji)
}

/// `sum_i W_i^T diag-block(A_i, J_i) W_i` from the links' [`link_tensor`]s `K_i`, into `out`
/// (`(N + 2)^2`, both triangles), by composite tensors (the composite-rigid-body idea,
/// Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 6): with `K^c_k` the sum of the
/// tensors of the links joint `k` turns, the group block is `sum_i K_i`, the group-joint column
/// `sigma_k K^c_k S_k` and a joint pair on the same side of the central link `S_j . K^c_k S_k`
/// (`k` the joint farther from it: the links both turn are those `k` turns); joints on
/// opposite sides turn no common link (zero). O(N^2) with a few flops an entry, where summing
/// the per-link outer products costs O(N^3).
fn form_matrix(
    c: usize,
    joints: &[Vector2<f64>],
    tensors: &[Matrix3<f64>],
    out: &mut DMatrix<f64>,
) {
    let n = tensors.len();
    out.fill(0.0);
    let set = |out: &mut DMatrix<f64>, a: usize, b: usize, x: f64| {
        out[(a, b)] = x;
        out[(b, a)] = x;
    };
    let mut composite = Matrix3::zeros();
    for k in (c..n - 1).rev() {
        composite += tensors[k + 1];
        let col = composite * joint_twist(joints[k]);
        for a in 0..3 {
            set(out, a, 3 + k, col[a]);
        }
        for (j, o) in joints.iter().enumerate().take(k + 1).skip(c) {
            set(out, 3 + j, 3 + k, joint_twist(*o).dot(&col));
        }
    }
    let head = composite;
    composite = Matrix3::zeros();
    for j in 0..c {
        composite += tensors[j];
        let col = composite * joint_twist(joints[j]);
        for a in 0..3 {
            set(out, a, 3 + j, -col[a]);
        }
        for (l, o) in joints.iter().enumerate().take(c).skip(j) {
            set(out, 3 + l, 3 + j, joint_twist(*o).dot(&col));
        }
    }
    let total = head + composite + tensors[c];
    for a in 0..3 {
        for b in 0..3 {
            out[(a, b)] = total[(a, b)];
        }
    }
}

/// Below this `beta h` times the largest angular rate (the central link's and the joints',
/// rad) the Newton matrix leaves out the derivative of the velocity-product (Coriolis and
/// centripetal) terms: it changes the matrix by about that fraction, which then no longer
/// changes Newton's iteration count (the fine-sand steps of 1/6400 s have ~5e-4; the viscous
/// steps of 1/32 s ~0.1, where the term halves the iterations: see
/// [`ActuatedSimulation`]'s *Scheme*).
const BIAS_JACOBIAN_THRESHOLD: f64 = 1e-3;

/// In-place LU factorisation with partial pivoting of the square matrix `a` (right-looking
/// Doolittle, column by column on nalgebra's column-major storage; rows interchanged as in
/// LAPACK's `getrf`, the interchange of step `k` recorded in `pivots[k]`): `L` (unit diagonal)
/// below the diagonal, `U` on and above it. `false` if a pivot is zero or not finite. No
/// allocation.
fn lu_factor(a: &mut DMatrix<f64>, pivots: &mut [usize]) -> bool {
    let n = a.nrows();
    for k in 0..n {
        let col = &a.as_slice()[k * n..(k + 1) * n];
        let (mut p, mut best) = (k, col[k].abs());
        for (i, x) in col.iter().enumerate().skip(k + 1) {
            if x.abs() > best {
                best = x.abs();
                p = i;
            }
        }
        if !(best > 0.0 && best.is_finite()) {
            return false;
        }
        pivots[k] = p;
        let s = a.as_mut_slice();
        if p != k {
            for column in s.chunks_exact_mut(n) {
                column.swap(k, p);
            }
        }
        let (left, right) = s.split_at_mut((k + 1) * n);
        let pivot_col = &mut left[k * n..];
        let d = pivot_col[k];
        for l in &mut pivot_col[k + 1..] {
            *l /= d;
        }
        let multipliers = &pivot_col[k + 1..];
        for column in right.chunks_exact_mut(n) {
            let akj = column[k];
            if akj != 0.0 {
                for (x, l) in column[k + 1..].iter_mut().zip(multipliers) {
                    *x -= l * akj;
                }
            }
        }
    }
    true
}

/// Solves `A x = b` in place (`b` becomes `x`) with the factors [`lu_factor`] left in `lu`.
fn lu_solve(lu: &DMatrix<f64>, pivots: &[usize], b: &mut DVector<f64>) {
    let n = lu.nrows();
    let s = lu.as_slice();
    let x = b.as_mut_slice();
    for (k, &p) in pivots.iter().enumerate() {
        x.swap(k, p);
    }
    for j in 0..n {
        let xj = x[j];
        if xj != 0.0 {
            for (xi, l) in x[j + 1..].iter_mut().zip(&s[j * n + j + 1..(j + 1) * n]) {
                *xi -= l * xj;
            }
        }
    }
    for j in (0..n).rev() {
        x[j] /= s[j * n + j];
        let xj = x[j];
        for (xi, u) in x[..j].iter_mut().zip(&s[j * n..j * n + j]) {
            *xi -= u * xj;
        }
    }
}

/// The most unknowns (`N + 2`: chains of up to 14 links) the Newton matrix is factored for on
/// fixed-size columns ([`SmallLu`]); longer chains use [`lu_factor`] on the matrix itself.
const SMALL: usize = 16;

/// [`lu_factor`] and [`lu_solve`] on a copy of the matrix in columns of [`SMALL`] entries (the
/// rows past `n` zero): the column updates run over the whole fixed-length column, with zero
/// multipliers above the pivot, so they compile to straight vector code without bounds checks
/// or loop tails (measured: 9.5 k instructions a factorisation of the 13 x 13 Newton matrix
/// on the matrix's own storage, 6.7 k here; the fine-sand probe cycle 403 M -> 383 M). The
/// same operations on the entries below the pivot, so the same factors (up to the sign of
/// zero).
#[derive(Clone, Debug)]
struct SmallLu {
    n: usize,
    cols: Vec<[f64; SMALL]>,
    pivots: [usize; SMALL],
}

impl SmallLu {
    /// Storage for `n` unknowns, `None` past [`SMALL`].
    fn new(n: usize) -> Option<Self> {
        (n <= SMALL).then(|| Self {
            n,
            cols: vec![[0.0; SMALL]; n],
            pivots: [0; SMALL],
        })
    }

    /// Factors `a` (`n x n`); `false` if a pivot is zero or not finite.
    fn factor(&mut self, a: &DMatrix<f64>) -> bool {
        let n = self.n;
        for (col, src) in self.cols.iter_mut().zip(a.as_slice().chunks_exact(n)) {
            col[..n].copy_from_slice(src);
        }
        for k in 0..n {
            let (mut p, mut best) = (k, self.cols[k][k].abs());
            for i in k + 1..n {
                let x = self.cols[k][i].abs();
                if x > best {
                    best = x;
                    p = i;
                }
            }
            if !(best > 0.0 && best.is_finite()) {
                return false;
            }
            self.pivots[k] = p;
            if p != k {
                for col in &mut self.cols {
                    col.swap(k, p);
                }
            }
            let (left, right) = self.cols.split_at_mut(k + 1);
            let pivot = &mut left[k];
            let d = pivot[k];
            let mut multipliers = [0.0; SMALL];
            for l in &mut pivot[k + 1..n] {
                *l /= d;
            }
            multipliers[k + 1..n].copy_from_slice(&pivot[k + 1..n]);
            for col in right.iter_mut() {
                let akj = col[k];
                if akj != 0.0 {
                    for (x, l) in col.iter_mut().zip(&multipliers) {
                        *x -= l * akj;
                    }
                }
            }
        }
        true
    }

    /// Solves `A x = b` in place with the factors of the last [`factor`](Self::factor).
    fn solve(&self, b: &mut DVector<f64>) {
        let n = self.n;
        let mut x = [0.0; SMALL];
        x[..n].copy_from_slice(b.as_slice());
        for k in 0..n {
            x.swap(k, self.pivots[k]);
        }
        for j in 0..n {
            let (xj, col) = (x[j], &self.cols[j]);
            for i in j + 1..n {
                x[i] -= col[i] * xj;
            }
        }
        for j in (0..n).rev() {
            let col = &self.cols[j];
            x[j] /= col[j];
            let xj = x[j];
            for i in 0..j {
                x[i] -= col[i] * xj;
            }
        }
        b.as_mut_slice().copy_from_slice(&x[..n]);
    }
}

/// The starting state of an [`ActuatedSimulation`].
#[derive(Clone, Debug, PartialEq)]
pub struct ActuatedStart {
    /// Pose of the central link (`world_from_body`).
    pub pose: Pose,
    /// Body velocity of the central link.
    pub body_velocity: Twist,
    /// Joint angles (rad), length `N - 1`.
    pub joint_angles: Vec<f64>,
    /// Joint rates (rad/s), length `N - 1`.
    pub joint_rates: Vec<f64>,
}

impl ActuatedStart {
    /// The straight chain at rest at the origin.
    pub fn rest(chain: &Chain) -> Self {
        Self {
            pose: Pose::identity(),
            body_velocity: Twist::new(0.0, 0.0, 0.0),
            joint_angles: vec![0.0; chain.joint_count()],
            joint_rates: vec![0.0; chain.joint_count()],
        }
    }

    /// The chain on the gait's shape at `t = 0`: joint angles and rates from `gait`, the
    /// central link at `pose` and at rest (zero body velocity). The start the servo scenarios,
    /// benches and tests use for a servo-driven run of a gait.
    ///
    /// # Errors
    /// [`ChainError::Gait`] if the gait cannot be evaluated at 0, [`ChainError::NonFinite`]
    /// for a non-finite angle or rate.
    pub fn on_gait<G: gaits::ShapeTrajectory + ?Sized>(
        gait: &G,
        pose: Pose,
    ) -> Result<Self, ChainError> {
        let m = gait.joint_count();
        let (mut r, mut rd, mut rdd) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        gait.evaluate(0.0, &mut r, &mut rd, &mut rdd)?;
        if let Some(v) = r.iter().chain(&rd).find(|v| !v.is_finite()) {
            return Err(ChainError::NonFinite {
                quantity: "gait shape at t = 0",
                value: *v,
            });
        }
        Ok(Self {
            pose,
            body_velocity: Twist::new(0.0, 0.0, 0.0),
            joint_angles: r,
            joint_rates: rd,
        })
    }
}

/// The configuration part of the state: central-link pose coordinates and joint angles.
#[derive(Clone, Debug)]
struct Config {
    x: f64,
    y: f64,
    th: f64,
    r: Vec<f64>,
}

/// Forward dynamics of the actuated chain (`N + 2` degrees of freedom) under joint torques from a
/// [`JointActuation`], in the same environment laws as [`Simulation`](crate::Simulation).
/// Implements [`Locomotor`](crate::Locomotor), so the cycle metrics and sweeps run on it.
//////
/// # Equations
/// The generalised velocities are `v = (xi, r')` (`N + 2` of them: the central link's body
/// velocity and the joint rates). Link `i`'s centre moves with `u_i = W_i(r) v` and turns with
/// `omega_i = w_i v`, where (body frame of the central link, `c` the central link, `o_j` joint
/// `j`'s position)
///
/// ```text
/// W_i = [ I_2 | J p_i | columns j:  J (p_i - o_j)  if c <= j < i   (joint j turns the links ahead)
///                                  -J (p_i - o_j)  if i <= j < c   (joint j turns the links behind)
///                                   0              otherwise ]
/// w_i = [ 0 0 1 | +1 if c <= j < i, -1 if i <= j < c, 0 otherwise ]
/// ```
///
/// Kane's equations with these partial velocities give the equations of motion
///
/// ```text
/// M(r) v' = sum_i W_i^T (F_i - m_i a0_i) + (0, 0, 0, tau)
/// M(r)    = sum_i m_i W_i^T W_i + J_i w_i^T w_i      ((N + 2) x (N + 2), symmetric positive definite)
/// ```
///
/// with `a0_i` the acceleration of link `i`'s centre at `v' = 0` (centripetal and transport
/// terms) and `F_i` the environment force of the same [`FrictionLaw`](resistive_friction::FrictionLaw)
/// per link as the prescribed-shape models. The joint torque `tau_k` enters as the generalised
/// force of `phi_k` (its virtual work is `tau_k dphi_k`), with the sign of
/// [`inverse_dynamics`](crate::inverse_dynamics): feeding that function's torques back gives the
/// prescribed motion (a test checks it). The group block of `M` is the locked inertia `I(r)`, its
/// coupling block `B(r)` (`I(r) xi + B(r) r'` is the body momentum).
///
/// # Why the joint-space mass matrix
/// The residual of the implicit step (the right-hand side and `M (v - v_hat)`) is evaluated in
/// O(N) without forming `M`: the links' twists are accumulated outward from the central link
/// (`link_twists`) and the generalised forces inward from the chain's ends
/// (`generalised_forces`). The Newton matrix `M - beta h sum_i W_i^T D_i W_i` is formed once
/// per factorisation in O(N^2) by composite tensors (`form_matrix`) and factored densely
/// (Cholesky on a preallocated matrix: no allocation per step), O(N^3). For the paper's robots
/// (`N <= 11`, `N + 2 = 13` unknowns) the factorisation costs less than the force laws; an O(N)
/// articulated-body recursion would pay off only for chains of several tens of links, and the
/// friction Jacobian the implicit step needs is as dense as `M` anyway, so a recursion would not
/// remove the dense solve of the Newton iteration. Measured (callgrind, the HS-81 viscous
/// benchmark cycle from the start, `one_cycle_for_instruction_counts`): 9.95 M instructions with
/// the per-link sums of outer products over the partial velocities, 5.43 M with the recursions,
/// the same Newton iterations and results to rounding (1e-16 m).
///
/// # Scheme
/// Steps of the variable-step BDF2 formula (on the first step backward Euler in the velocities
/// and the trapezoidal rule in the configuration) on all the state, `(x, y, th, r)` and `v`
/// (fixed steps, or error controlled, below): per step Newton's method on the `N + 2` end
/// velocities, with
/// the configuration at the end of the step a function of them (the BDF2 formula for `q' =
/// Q(q) v`), the Jacobian `M - beta h (sym(sum_i W_i^T D_i W_i) - dC/dv + dtau/dr' + beta h
/// dtau/dr)` with `C(r, v)` the velocity-product (Coriolis and centripetal) generalised force
/// (`add_bias_jacobian`; left out when `beta h` times the largest angular rate is below
/// 1e-3) and LU factors (the matrix is not symmetric). It is modified Newton: the derivatives
/// of `M` and of the forces through the configuration are left out; they are O(h^2 |v|)
/// relative (measured against a finite-difference Jacobian on the viscous benchmark: the
/// Newton step 0.1-3 % off the exact one, where leaving out `dC/dv` too, O(h |v|), made it
/// 5-60 %), so the iteration still converges to the BDF2 solution, which it checks, and a
/// backtracking line search. Measured on the viscous HS-81 benchmark cycle from the start (32
/// steps): 269 Newton iterations without `dC/dv`, 207 with it, 131 with the exact
/// (finite-difference) Jacobian formed at every iteration. The matrix is formed and
/// factored at Newton's first guess and kept for the step's later iterations while they
/// contract (at least 2x an iteration with full steps; else it is formed afresh), so those
/// iterations evaluate only the residual, in O(N). With every law linear in the velocities
/// (viscous) the iteration stops when the distance to the solution estimated from the
/// updates' contraction is below [`Accuracy::newton_tolerance`] (`converged_after`), else
/// when the update is: on the viscous benchmark cycle 207 -> 175 Newton iterations, the end
/// state within 1.2e-10 m of the BDF2 solution (1e-12 tolerance) where the plain test left
/// 5e-13 (the 32- and 128-step runs differ by 1.9e-3 m). The accepted
/// state's reported accelerations are the BDF2 formula's own derivative `(v - v_hat) / (beta
/// h)`, equal to `M^-1 rhs` there to within the Newton tolerance over `beta h`. As in
/// [`Simulation`](crate::Simulation)'s fixed-step mode the Coulomb-type laws are regularised
/// (a linear ramp of half-width
/// [`Accuracy::regularization`], default 1e-5 m/s) and the velocity-weakening (Stribeck) part is
/// lagged at the previous step's velocities, so each step is a monotone problem. The step is
/// [`Accuracy::steps_per_cycle`] of the given period, else [`Accuracy::time_step`], else the laws'
/// automatic count [`Accuracy::steps_per_cycle_for`] per period (per second without a period),
/// unless error control is asked for.
///
/// # Error control
/// With [`Accuracy::tolerance`] alone (no fixed step set) the steps are error controlled with
/// [`Simulation`](crate::Simulation)'s controller and its tolerance semantics: the local error
/// of every velocity (the joint rates and the angular velocity scaled by the body length `L`)
/// from the difference between the BDF2 corrector and a quadratic-extrapolation predictor
/// (also Newton's first guess), relative to `tol` with the floor `tol L / T` (`T` the period,
/// or 1 s without one); rejected steps are retried shorter, the next step follows `0.9
/// err^(-1/3)`, a periodic input's cycles propose the previous cycle's steps, and a step is cut
/// to end just past the first sign change of a link velocity component under a Coulomb-type
/// law. The band is `1e-2 tol L / T` unless set, and with a velocity-weakening (Stribeck) law
/// each step is solved twice, the level lagged at the predictor and then at the first solution,
/// the change counted as error, so the level is implicit to within the tolerance.
///
/// What it costs, measured on the 11-link robot with HS-81 servos following the forward gait
/// (A 30 deg, f 1 Hz), one cycle (2 s to 3 s; `nereis-servo`'s ignored test
/// `error_controlled_work_per_cycle_of_the_benchmark_cases`): viscous (0.44/0.22) at 1e-4 922
/// accepted and 243 rejected steps (3,455 force evaluations), at 1e-6 3,756 and 424 (12,065)
/// (the default 32 fixed steps are 7.2e-3 off in the distance travelled; 1e-4 is 1.8e-4 off,
/// 1e-6 1.4e-5); fine sand (single blade, transverse) at 1e-4 2,352 and 777 steps with
/// 22,428 force evaluations, at 1e-6 10,147 and 1,585 with 73,507 (the default 6,400 fixed
/// steps are 3.4e-4 off; 1e-4 is 3.1e-4 off, 1e-6 4.4e-6). The line search is
/// [`Simulation`](crate::Simulation)'s exact one for frozen Coulomb-type laws (see
/// `solve_step`): the residual-norm backtracking it replaced halved a full step that
/// overshoots the narrow band about 15 times an iteration (774,309 force evaluations at 1e-4,
/// 5.4 million at 1e-6) and let Newton's iteration fail hundreds of times a second of sand
/// (each failure a step cut 4x, which is why those runs were more accurate than their
/// tolerance asked: 1e-4 was 1.7e-5 off).
///
/// # Open-loop torque feeds are unstable
/// Driven open loop (torques that do not depend on the state, e.g. a [`TorqueFeed`] of
/// inverse-dynamics torques), the chain amplifies small deviations from the motion: on the
/// 11-link robot with the paper's forward gait (A 30 deg, 1 Hz) a 1e-9 rad nudge of a joint
/// grows about 3e4-fold between 0.1 s and 0.4 s under the Coulomb box law (0.44/0.22) and about
/// 1e3-fold over the cycle under the viscous law, by the same factor at 1000 to 16000 steps a
/// cycle and regularisation bands of 1e-4 to 1e-6 m/s (measured; the ignored test
/// `open_loop_deviations_grow_at_a_rate_set_by_the_model_not_the_step` in `tests/actuated.rs`).
/// It is the model's instability, not the integrator's: fed-back inverse-dynamics torques
/// reproduce the gait open loop only until the discretisation error has grown (to 1e-6 rad
/// over a cycle for neither law at affordable steps; Coulomb departs by radians within the
/// cycle), while any feedback on the joint angles that vanishes on the gait (a servo, a PD)
/// holds it: with such a PD the fed-back torques give the gait's shape to 4e-8 rad and its
/// stride to 3e-7 relative over a cycle at 8000 steps (Coulomb; the crate's tests).
///
/// The hot path ([`step`](Self::step)) allocates nothing.
#[derive(Clone, Debug)]
pub struct ActuatedSimulation<A> {
    chain: Chain,
    env: Environment,
    actuation: A,
    period: Option<f64>,
    regularization: Regularization,
    step: f64,
    newton_tolerance: f64,
    max_newton_iterations: usize,
    time: f64,
    /// Configuration now and one step back.
    q: Config,
    q_prev: Config,
    /// Velocities now and one step back.
    v: DVector<f64>,
    v_prev: DVector<f64>,
    /// Velocities two steps back (Newton's first guess).
    v_prev2: DVector<f64>,
    step_prev: f64,
    step_prev2: f64,
    steps: u64,
    /// Reported kinematics (joint angles, rates and accelerations of the current state).
    data: ChainData,
    /// Link forces of the current state (body frame, N).
    state_forces: Vec<Vector2<f64>>,
    /// Applied torques of the current state (N m).
    state_torques: Vec<f64>,
    // Scratch, allocated once.
    work: ChainData,
    trial: Config,
    /// Joint positions `o_k` (body frame, m) of the last evaluation.
    joints: Vec<Vector2<f64>>,
    /// Per link: the twist of the step's velocity change (see [`link_twists`]).
    twists: Vec<Vector3<f64>>,
    /// Per link: the wrench of `F_i - m_i a0_i` about the body origin.
    rhs_wrenches: Vec<Vector3<f64>>,
    /// Per link: the wrench of the momentum change `m_i W_i scratch`, `J_i w_i scratch`.
    res_wrenches: Vec<Vector3<f64>>,
    /// Per link: the tensor of the matrix being formed (see [`link_tensor`]).
    tensors: Vec<Matrix3<f64>>,
    /// The matrix of the last evaluation that formed one: `M - beta h sym(dF/dv)`, plus the
    /// velocity-product derivative `beta h dC/dv` (see [`add_bias_jacobian`](Self::add_bias_jacobian)).
    matrix: DMatrix<f64>,
    /// Row interchanges of the LU factors in `newton` (chains past [`SMALL`] unknowns).
    pivots: Vec<usize>,
    /// The LU factors of the Newton matrix for up to [`SMALL`] unknowns.
    small: Option<SmallLu>,
    /// Scratch of the velocity-product derivative: per link the change of the shape velocity
    /// `p'_i` and of the shape acceleration `p''_i` along one direction.
    bias_vel: Vec<Vector2<f64>>,
    bias_acc: Vec<Vector2<f64>>,
    /// Scratch: a column of generalised forces.
    column: DVector<f64>,
    /// The links' laws with the step's lag frozen (see `freeze_levels`), for the line search
    /// and, while `frozen_for_step`, the evaluations of the step's Newton iteration.
    frozen: Vec<Option<FrozenLevelLaw>>,
    frozen_for_step: bool,
    /// Per link at Newton's iterate: local velocity, its rate along the Newton direction and
    /// the link-frame force (the line search's model); `trial_terms` those of the last
    /// evaluation.
    line_terms: Vec<LineTerm>,
    trial_terms: Vec<LineTerm>,
    newton: DMatrix<f64>,
    rhs: DVector<f64>,
    res: DVector<f64>,
    trial_res: DVector<f64>,
    dv: DVector<f64>,
    x: DVector<f64>,
    v_trial: DVector<f64>,
    v_hat: DVector<f64>,
    scratch: DVector<f64>,
    stiffness: Vec<f64>,
    damping: Vec<f64>,
    forces: Vec<Vector2<f64>>,
    lag: Vec<Vector2<f64>>,
    applied: Vec<f64>,
    stats: RunStats,
    /// Error control: the relative tolerance (`None`: fixed steps).
    tolerance: Option<f64>,
    /// Error control: the velocity error floor `tol L / T` (m/s).
    velocity_floor: f64,
    /// Error control: the step to try next (s).
    next_step: f64,
    /// Error control: the smallest step allowed (s).
    min_step: f64,
    /// Error control with a period: the step schedule (shared with [`Simulation`](crate::Simulation)).
    schedule: Schedule,
    /// Whether a law has a velocity-weakening part (two passes per step under error control).
    has_stiction: bool,
    /// Per link: whether its law is set-valued at rest (error control ends a step at a switch).
    set_valued: Vec<bool>,
    /// The links' local velocities at the current state (the start of the next step).
    start_velocities: Vec<Vector2<f64>>,
    /// The accelerations `v'` of the current state.
    accel: DVector<f64>,
    /// Error control: the predictor of the step being tried.
    guess: DVector<f64>,
    /// Error control with stiction: the first pass's solution.
    first: DVector<f64>,
}

impl<A: JointActuation> ActuatedSimulation<A> {
    /// An actuated simulation from `start` at `t = 0`. `period` (s) is the period of the joint
    /// commands, if they have one: the step is counted per period, and the cycle metrics need it.
    ///
    /// # Errors
    /// [`ChainError::LawCountMismatch`] if the environment is for another number of links,
    /// [`ChainError::ActuationJointCount`] for an actuation of another number of joints
    /// ([`JointActuation::joint_count`]), [`ChainError::JointCountMismatch`] for start vectors
    /// of the wrong length,
    /// [`ChainError::NonFinite`] for a non-finite start value, [`ChainError::InvalidOption`] for
    /// bad accuracy settings or period, [`ChainError::Diverged`] if the mass matrix of the start
    /// configuration cannot be factored.
    pub fn new(
        chain: Chain,
        env: Environment,
        actuation: A,
        accuracy: Accuracy,
        period: Option<f64>,
        start: ActuatedStart,
    ) -> Result<Self, ChainError> {
        accuracy.validate()?;
        if env.link_count() != chain.link_count() {
            return Err(ChainError::LawCountMismatch {
                links: chain.link_count(),
                laws: env.link_count(),
            });
        }
        let m = chain.joint_count();
        if let Some(k) = actuation.joint_count().filter(|&k| k != m) {
            return Err(ChainError::ActuationJointCount {
                chain: m,
                actuation: k,
            });
        }
        for s in [&start.joint_angles, &start.joint_rates] {
            if s.len() != m {
                return Err(ChainError::JointCountMismatch {
                    chain: m,
                    other: s.len(),
                });
            }
        }
        let b = start.body_velocity;
        let pose = start.pose;
        if let Some(v) = [pose.x(), pose.y(), pose.theta(), b.vx, b.vy, b.omega]
            .iter()
            .chain(&start.joint_angles)
            .chain(&start.joint_rates)
            .find(|v| !v.is_finite())
        {
            return Err(ChainError::NonFinite {
                quantity: "actuated start state",
                value: *v,
            });
        }
        if let Some(p) = period.filter(|p| !(p.is_finite() && *p > 0.0)) {
            return Err(ChainError::InvalidOption {
                name: "period (allowed: finite, > 0 s)",
                value: p,
            });
        }
        let auto = accuracy.steps_per_cycle_for(&env);
        let scale = period.unwrap_or(1.0);
        let adaptive = !accuracy.is_fixed_step();
        let tolerance = accuracy.tolerance.unwrap_or(Accuracy::DEFAULT_TOLERANCE);
        let velocity_scale = chain.body_length() / scale;
        let (step, coarse) = match (period, accuracy.steps_per_cycle, accuracy.time_step) {
            (Some(t), Some(n), _) => (t / n as f64, n < auto),
            (_, _, Some(h)) => (h, h > scale / auto as f64 * (1.0 + 1e-9)),
            _ => (scale / auto as f64, false),
        };
        let regularization = match (accuracy.regularization, adaptive) {
            (Some(r), _) => r,
            (None, false) => Regularization::default(),
            (None, true) => Regularization::new(BAND_FACTOR * tolerance * velocity_scale)?,
        };
        let has_stiction = env.links().iter().any(|l| l.law().stiction().is_some());
        let set_valued = env
            .links()
            .iter()
            .map(|l| l.law().is_set_valued_at_rest())
            .collect();
        // Error control: the Newton iteration also stops below 1e-3 of the velocity error
        // floor and 1e-2 of the band, as in `Simulation`.
        let newton_tolerance = if adaptive {
            accuracy
                .newton_tolerance
                .min(1e-3 * tolerance * velocity_scale)
                .min(1e-2 * regularization.velocity_scale())
        } else {
            accuracy.newton_tolerance
        };
        let n = chain.link_count();
        let dof = m + 3;
        let q = Config {
            x: pose.x(),
            y: pose.y(),
            th: pose.theta(),
            r: start.joint_angles.clone(),
        };
        let mut v = DVector::zeros(dof);
        v[0] = b.vx;
        v[1] = b.vy;
        v[2] = b.omega;
        for k in 0..m {
            v[3 + k] = start.joint_rates[k];
        }
        let mut sim = Self {
            data: ChainData::new(&chain),
            work: ChainData::new(&chain),
            state_forces: vec![Vector2::zeros(); n],
            state_torques: vec![0.0; m],
            trial: q.clone(),
            q_prev: q.clone(),
            q,
            v_prev: v.clone(),
            v_prev2: v.clone(),
            v,
            joints: vec![Vector2::zeros(); m],
            twists: vec![Vector3::zeros(); n],
            rhs_wrenches: vec![Vector3::zeros(); n],
            res_wrenches: vec![Vector3::zeros(); n],
            tensors: vec![Matrix3::zeros(); n],
            matrix: DMatrix::zeros(dof, dof),
            pivots: vec![0; dof],
            small: SmallLu::new(dof),
            bias_vel: vec![Vector2::zeros(); n],
            bias_acc: vec![Vector2::zeros(); n],
            column: DVector::zeros(dof),
            frozen: vec![None; n],
            frozen_for_step: false,
            line_terms: vec![LineTerm::default(); n],
            trial_terms: vec![LineTerm::default(); n],
            newton: DMatrix::zeros(dof, dof),
            rhs: DVector::zeros(dof),
            res: DVector::zeros(dof),
            trial_res: DVector::zeros(dof),
            dv: DVector::zeros(dof),
            x: DVector::zeros(dof),
            v_trial: DVector::zeros(dof),
            v_hat: DVector::zeros(dof),
            scratch: DVector::zeros(dof),
            stiffness: vec![0.0; m],
            damping: vec![0.0; m],
            forces: vec![Vector2::zeros(); n],
            lag: vec![Vector2::zeros(); n],
            applied: vec![0.0; m],
            chain,
            env,
            actuation,
            period,
            regularization,
            step,
            newton_tolerance,
            max_newton_iterations: accuracy.max_newton_iterations,
            time: 0.0,
            step_prev: 0.0,
            step_prev2: 0.0,
            steps: 0,
            stats: RunStats {
                tolerance: adaptive.then_some(tolerance),
                fixed_step: (!adaptive).then_some(step),
                regularization: regularization.velocity_scale(),
                coarse_fixed_step: coarse && !adaptive,
                ..RunStats::default()
            },
            tolerance: adaptive.then_some(tolerance),
            velocity_floor: tolerance * velocity_scale,
            next_step: 1e-3 * scale * tolerance.sqrt(),
            min_step: 1e-12 * scale,
            schedule: Schedule::new(period.filter(|_| adaptive)),
            has_stiction,
            set_valued,
            start_velocities: vec![Vector2::zeros(); n],
            accel: DVector::zeros(dof),
            guess: DVector::zeros(dof),
            first: DVector::zeros(dof),
        };
        // The lagged velocities of the start state are its own.
        sim.trial.r.copy_from_slice(&sim.q.r);
        sim.v_trial.copy_from(&sim.v);
        sim.evaluate(0.0, Some(0.0))?;
        sim.local_velocities_into_lag();
        sim.finish_state()?;
        Ok(sim)
    }

    /// The links' local velocities `(v_T, v_N)` of the last evaluation into `lag`.
    fn local_velocities_into_lag(&mut self) {
        let v = &self.v_trial;
        let xi = Vector3::new(v[0], v[1], v[2]);
        for (i, o) in self.lag.iter_mut().enumerate() {
            let t = self.work.tangent[i];
            let u = self.work.link_velocity_body(i, &xi);
            *o = Vector2::new(u.dot(&t), u.dot(&perp(t)));
        }
    }

    /// Evaluates at configuration `trial` and velocities `v_trial`, time `t`: the kinematics
    /// into `work`, the joint positions into `joints`, the right-hand side
    /// `sum_i W_i^T (F_i - m_i a0_i) + (0, tau)` into `rhs`, `M scratch` into `trial_res` (`M`
    /// times the step's velocity change, for the residual), the link forces (body frame) into
    /// `forces` and the applied torques into `applied`, all in O(N) (see [`link_twists`] and
    /// [`generalised_forces`]).
    ///
    /// With `matrix` = `Some(bh)` it also forms `M - bh sym(sum_i W_i^T D_i W_i)` into `matrix`
    /// (`D_i` the law's Jacobian `dF/du` in the body frame, symmetrised; `bh = 0` gives `M`)
    /// by the composite-tensor recursion of [`form_matrix`] in O(N^2), and the actuator's
    /// derivatives into `stiffness` and `damping`; with `None` those are left as they were (a
    /// Newton iteration that keeps its factor needs only the residual).
    fn evaluate(&mut self, t: f64, matrix: Option<f64>) -> Result<(), ChainError> {
        let chain = &self.chain;
        let m = chain.joint_count();
        let c = chain.central_link();
        let v = &self.v_trial;
        {
            let (r, rd, rdd) = self.work.shape_buffers();
            r.copy_from_slice(&self.trial.r);
            for k in 0..m {
                rd[k] = v[3 + k];
            }
            rdd.iter_mut().for_each(|x| *x = 0.0);
        }
        self.work.update_kinematics(chain);
        let data = &self.work;
        let links = chain.links();
        for (k, o) in self.joints.iter_mut().enumerate() {
            *o = data.pos[k] + data.tangent[k] * (0.5 * links[k].length());
        }
        // The links' twists under the step's velocity change: `W_i scratch` from them.
        link_twists(c, &self.joints, &self.scratch, &mut self.twists);
        let xi = Vector3::new(v[0], v[1], v[2]);
        let zero = Vector3::zeros();
        for (i, link) in links.iter().enumerate() {
            let (mi, ji) = (link.mass(), link.inertia());
            let p = data.pos[i];
            // The law's force and Jacobian at the link's local velocity.
            let tg = data.tangent[i];
            let nm = perp(tg);
            let u = data.link_velocity_body(i, &xi);
            let local = Vector2::new(u.dot(&tg), u.dot(&nm));
            // Within a step the law frozen at the step's lag (the same numbers, to rounding,
            // without the Stribeck level's `exp` at every evaluation).
            let (fl, dl) = match (self.frozen_for_step, &self.frozen[i]) {
                (true, Some(law)) => {
                    let (f, slope) = law.force_and_slopes(&local, &self.regularization);
                    (f, Matrix2::new(slope.x, 0.0, 0.0, slope.y))
                }
                _ => self.env.links()[i].force_and_jacobian_lagged(
                    &local,
                    &self.lag[i],
                    &self.regularization,
                ),
            };
            let fb = tg * fl.x + nm * fl.y;
            self.forces[i] = fb;
            self.trial_terms[i] = LineTerm::new(local, Vector2::zeros(), fl);
            let a0 = data.link_acceleration_body(i, &xi, &zero);
            let net = fb - a0 * mi;
            self.rhs_wrenches[i] = Vector3::new(net.x, net.y, cross(p, net));
            // Link i's momentum change over the step, as a wrench about the body origin.
            let dv = self.twists[i];
            let du = Vector2::new(dv.x - dv.z * p.y, dv.y + dv.z * p.x) * mi;
            self.res_wrenches[i] = Vector3::new(du.x, du.y, cross(p, du) + ji * dv.z);
            if let Some(bh) = matrix {
                let rot = Matrix2::new(tg.x, nm.x, tg.y, nm.y);
                let d = rot * dl * rot.transpose();
                let off = -0.5 * bh * (d[(0, 1)] + d[(1, 0)]);
                self.tensors[i] = link_tensor(mi - bh * d[(0, 0)], off, mi - bh * d[(1, 1)], ji, p);
            }
        }
        generalised_forces(c, &self.joints, &self.rhs_wrenches, &mut self.rhs);
        generalised_forces(c, &self.joints, &self.res_wrenches, &mut self.trial_res);
        if let Some(bh) = matrix {
            form_matrix(c, &self.joints, &self.tensors, &mut self.matrix);
            let rates = v.iter().skip(2).fold(0.0f64, |a, x| a.max(x.abs()));
            if bh * rates > BIAS_JACOBIAN_THRESHOLD {
                self.add_bias_jacobian(bh);
            }
        }
        let ctx = ActuationContext {
            time: t,
            joint_angles: &self.trial.r,
            joint_rates: &self.work.rd,
        };
        self.actuation.torques(&ctx, &mut self.applied)?;
        if matrix.is_some() {
            self.stiffness.iter_mut().for_each(|x| *x = 0.0);
            self.damping.iter_mut().for_each(|x| *x = 0.0);
            self.actuation
                .derivatives(&ctx, &mut self.stiffness, &mut self.damping);
        }
        for k in 0..m {
            self.rhs[3 + k] += self.applied[k];
        }
        Ok(())
    }

    /// Adds `beta h dC/dv` to `matrix`, with `C(r, v) = sum_i W_i^T m_i a0_i` the generalised
    /// velocity-product force (Coriolis and centripetal; `a0_i` link `i`'s acceleration at `v'
    /// = 0`) at the configuration and velocities `v_trial` of the last evaluation (kinematics
    /// in `work`, joint positions in `joints`): the part of the residual's Jacobian that is
    /// first order in `beta h |v|` and not symmetric. Column `a` is `W^T (m_i da0_i)` for the
    /// unit direction `e_a`, `da0_i` the directional derivative of the bilinear `a0_i = p''_i +
    /// omega J p'_i + omega J u_i` (`p''_i` at `r'' = 0`), by the recursions of
    /// [`ChainData`]'s kinematics differentiated in the rates: O(N) a column, O(N^2) in all.
    fn add_bias_jacobian(&mut self, bh: f64) {
        let chain = &self.chain;
        let links = chain.links();
        let n = links.len();
        let c = chain.central_link();
        let dof = self.column.len();
        let data = &self.work;
        let v = &self.v_trial;
        let xi = Vector3::new(v[0], v[1], v[2]);
        let wrench = |i: usize, da: Vector2<f64>| {
            let f = da * links[i].mass();
            Vector3::new(f.x, f.y, cross(data.pos[i], f))
        };
        // The group directions: r' unchanged (no change of p'_i, p''_i), da0_i = omega J du +
        // d omega J (p'_i + u_i) with du = G_i e_a.
        for a in 0..3 {
            for (i, w) in self.rhs_wrenches.iter_mut().enumerate() {
                let p = data.pos[i];
                let du = match a {
                    0 => Vector2::new(1.0, 0.0),
                    1 => Vector2::new(0.0, 1.0),
                    _ => Vector2::new(-p.y, p.x),
                };
                let mut da = perp(du) * xi.z;
                if a == 2 {
                    da += perp(data.vel[i] + data.link_velocity_body(i, &xi));
                }
                *w = wrench(i, da);
            }
            generalised_forces(c, &self.joints, &self.rhs_wrenches, &mut self.column);
            self.matrix.column_mut(a).axpy(bh, &self.column, 1.0);
        }
        // Joint k's direction moves only the links it turns (alpha'_i changes by +-1 there):
        // the kinematic recursion differentiated in r'_k, outward from the joint.
        for k in 0..dof - 3 {
            self.rhs_wrenches
                .iter_mut()
                .for_each(|w| *w = Vector3::zeros());
            let (dp, dq) = (&mut self.bias_vel, &mut self.bias_acc);
            // (link the joint is fixed to, first link it turns, outward step, sign of d alpha')
            let (from, sign) = if k >= c { (k, 1.0) } else { (k + 1, -1.0) };
            dp[from] = Vector2::zeros();
            dq[from] = Vector2::zeros();
            let mut prev = from;
            let mut dr_prev = 0.0;
            loop {
                let i = if k >= c {
                    if prev + 1 >= n {
                        break;
                    }
                    prev + 1
                } else {
                    if prev == 0 {
                        break;
                    }
                    prev - 1
                };
                // d alpha'_i = sign on every link the joint turns; the recursion's terms are
                // those of `ChainData::update` (towards the head: +, towards the tail: -).
                let dr = sign;
                let (hk, hj) = (0.5 * links[prev].length(), 0.5 * links[i].length());
                let (tk, tj) = (data.tangent[prev], data.tangent[i]);
                let (wk, wj) = (data.alpha_d[prev], data.alpha_d[i]);
                let step_vel = perp(tk) * (hk * dr_prev) + perp(tj) * (hj * dr);
                let step_acc = tk * (2.0 * hk * wk * dr_prev) + tj * (2.0 * hj * wj * dr);
                if k >= c {
                    dp[i] = dp[prev] + step_vel;
                    dq[i] = dq[prev] - step_acc;
                } else {
                    dp[i] = dp[prev] - step_vel;
                    dq[i] = dq[prev] + step_acc;
                }
                let da = dq[i] + perp(dp[i]) * (2.0 * xi.z);
                self.rhs_wrenches[i] = wrench(i, da);
                prev = i;
                dr_prev = dr;
            }
            generalised_forces(c, &self.joints, &self.rhs_wrenches, &mut self.column);
            self.matrix.column_mut(3 + k).axpy(bh, &self.column, 1.0);
        }
    }

    /// The end configuration of the step for end velocities `v_trial` (BDF2 with coefficients
    /// `a1, a0` and `beta h`) into `trial`.
    ///
    /// On the first step (`steps == 0`, where the velocities take a backward Euler step, `bh =
    /// h`) the configuration takes the trapezoidal rule `q_1 = q_0 + h (Q(q_0) v_0 + Q(q_1)
    /// v_1) / 2` instead: its local error is `O(h^3)` where backward Euler's is `h^2 q'' / 2`,
    /// the largest joint-angle error of a fed-back gait (measured: 1.5e-5 rad at 1000 steps a
    /// cycle, the whole error of the first 0.1 s), while the velocities keep backward Euler's
    /// damping of the stiff friction band's start transient (a second-order start of the
    /// velocities from a Taylor history made the Coulomb case worse: the start acceleration
    /// inside the band is that transient's).
    fn end_config(&mut self, a1: f64, a0: f64, bh: f64) {
        if self.steps == 0 {
            let (q, v0, v) = (&self.q, &self.v, &self.v_trial);
            let hh = 0.5 * bh;
            let th = q.th + hh * (v0[2] + v[2]);
            let (s0, c0) = q.th.sin_cos();
            let (s, c) = th.sin_cos();
            self.trial.th = th;
            self.trial.x = q.x + hh * (c0 * v0[0] - s0 * v0[1] + c * v[0] - s * v[1]);
            self.trial.y = q.y + hh * (s0 * v0[0] + c0 * v0[1] + s * v[0] + c * v[1]);
            for k in 0..q.r.len() {
                self.trial.r[k] = q.r[k] + hh * (v0[3 + k] + v[3 + k]);
            }
            return;
        }
        let (q, qp, v) = (&self.q, &self.q_prev, &self.v_trial);
        let th = a1 * q.th + a0 * qp.th + bh * v[2];
        let (s, c) = th.sin_cos();
        self.trial.th = th;
        self.trial.x = a1 * q.x + a0 * qp.x + bh * (c * v[0] - s * v[1]);
        self.trial.y = a1 * q.y + a0 * qp.y + bh * (s * v[0] + c * v[1]);
        for k in 0..q.r.len() {
            self.trial.r[k] = a1 * q.r[k] + a0 * qp.r[k] + bh * v[3 + k];
        }
    }

    /// Evaluates at `v_trial` (the Newton matrix `M - beta h sym(dF/dv)` too if `matrices`) and
    /// writes the residual
    /// `M (v - v_hat) - beta h rhs` into `trial_res`; returns its norm.
    fn residual_at_trial(
        &mut self,
        t1: f64,
        (a1, a0, bh): (f64, f64, f64),
        matrices: bool,
    ) -> Result<f64, ChainError> {
        self.end_config(a1, a0, bh);
        self.scratch.copy_from(&self.v_trial);
        self.scratch -= &self.v_hat;
        self.evaluate(t1, matrices.then_some(bh))?;
        self.stats.force_evaluations += 1;
        self.trial_res.axpy(-bh, &self.rhs, 1.0);
        Ok(self.residual_norm(&self.trial_res))
    }

    fn residual_norm(&self, r: &DVector<f64>) -> f64 {
        let l = self.chain.body_length();
        r.iter()
            .enumerate()
            .map(|(k, x)| if k < 2 { x * x } else { (x / l) * (x / l) })
            .sum::<f64>()
            .sqrt()
    }

    fn update_norm(&self, dv: &DVector<f64>) -> f64 {
        let l = self.chain.body_length();
        dv.iter()
            .enumerate()
            .map(|(k, x)| if k < 2 { x * x } else { (x * l) * (x * l) })
            .sum::<f64>()
            .sqrt()
    }

    /// Solves `newton dv = -res` with the LU factors [`solve_newton`](Self::solve_newton) left
    /// in `newton` and `pivots` (forward and back substitution).
    fn solve_with_factor(&mut self) {
        self.dv.copy_from(&self.res);
        self.dv.neg_mut();
        match &self.small {
            Some(lu) => lu.solve(&mut self.dv),
            None => lu_solve(&self.newton, &self.pivots, &mut self.dv),
        }
    }

    /// Factors `newton` in place (LU with partial pivoting, no allocation: the Newton matrix
    /// with the velocity-product derivative is not symmetric) and solves `newton dv = -res`;
    /// `false` if the matrix is singular.
    fn solve_newton(&mut self) -> bool {
        let factored = match &mut self.small {
            Some(lu) => lu.factor(&self.newton),
            None => lu_factor(&mut self.newton, &mut self.pivots),
        };
        if !factored {
            return false;
        }
        self.solve_with_factor();
        true
    }

    /// The BDF2 coefficients `(a1, a0, beta h)` of a step of `h` seconds from the current state
    /// (`q_1 = a1 q + a0 q_prev + beta h q_1'`; backward Euler on the first step).
    fn coefficients(&self, h: f64) -> (f64, f64, f64) {
        if self.steps == 0 {
            (1.0, 0.0, h)
        } else {
            let w = h / self.step_prev;
            let d = 1.0 + 2.0 * w;
            ((1.0 + w) * (1.0 + w) / d, -w * w / d, (1.0 + w) / d * h)
        }
    }

    /// One step of `h` seconds (variable-step BDF2; the first step backward Euler in the
    /// velocities and the trapezoidal rule in the configuration, see
    /// [`end_config`](Self::end_config)), committed; leaves the state untouched if Newton's
    /// iteration fails.
    fn try_step(&mut self, h: f64) -> Result<(), ChainError> {
        // Newton's first guess: quadratic extrapolation of the last three velocities (linear
        // of the last two on the second step). Measured on the HS-81 benchmark cases (the
        // nereis-servo `work_per_cycle` test): fine sand 3.07 -> 2.62 Newton iterations a step
        // against the linear guess; viscous unchanged at 7.3 (there the iteration's rate, not
        // its start, sets the count; with the velocity-product derivative in the Newton
        // matrix it is 6.5 from the start, first updates of 0.5-2.7 m/s scaled still).
        self.x.copy_from(&self.v);
        if self.steps > 1 {
            let (hp, hp2) = (self.step_prev, self.step_prev2);
            let l0 = h * (h + hp) / (hp2 * (hp + hp2));
            let l1 = -h * (h + hp + hp2) / (hp * hp2);
            let l2 = (h + hp + hp2) * (h + hp) / ((hp + hp2) * hp);
            self.x *= l2;
            self.x.axpy(l1, &self.v_prev, 1.0);
            self.x.axpy(l0, &self.v_prev2, 1.0);
        } else if self.steps > 0 {
            let w = h / self.step_prev;
            self.x *= 1.0 + w;
            self.x.axpy(-w, &self.v_prev, 1.0);
        }
        self.solve_step(h, self.newton_tolerance)?;
        self.commit_step(h)
    }

    /// Newton's iteration for the end velocities of a step of `h` seconds from the guess in
    /// `x`, to an update (for linear laws: an estimated distance to the solution, see
    /// [`converged_after`]) below `tolerance`; the solution is left in `x` and nothing of the state
    /// changes. On return `v_trial` and `work` hold the last evaluation (within `tolerance` of
    /// the solution).
    fn solve_step(&mut self, h: f64, tolerance: f64) -> Result<(), ChainError> {
        let (a1, a0, _) = self.coefficients(h);
        self.v_hat.copy_from(&self.v);
        self.v_hat *= a1;
        self.v_hat.axpy(a0, &self.v_prev, 1.0);
        // The lag is fixed for the whole iteration: the laws' levels frozen at it once, for the
        // line search (see `line_length`).
        let line_model = freeze_levels(&self.env, &self.lag, &mut self.frozen);
        self.frozen_for_step = true;
        let outcome = self.newton_iteration(h, tolerance, line_model);
        self.frozen_for_step = false;
        outcome
    }

    /// [`solve_step`](Self::solve_step)'s iteration, the laws frozen at the step's lag in
    /// `frozen` (`line_model`: every law frozen, one Coulomb-type).
    fn newton_iteration(
        &mut self,
        h: f64,
        tolerance: f64,
        line_model: bool,
    ) -> Result<(), ChainError> {
        let m = self.chain.joint_count();
        let t1 = self.time + h;
        let (a1, a0, bh) = self.coefficients(h);
        let model_first = line_model && self.tolerance.is_some();
        self.v_trial.copy_from(&self.x);
        let coefficients = (a1, a0, bh);
        let mut norm = self.residual_at_trial(t1, coefficients, true)?;
        // Whether `matrix` is that of `x` (else a fresh factor needs an evaluation).
        let mut matrices_at_x = true;
        self.accept_trial();
        let mut converged = false;
        // The step's first factor (in `newton`) is kept while the updates shrink by
        // REFRESH_RATE an iteration and the full step is taken; otherwise the next iteration
        // factors the matrix afresh.
        let mut kept = false;
        let mut previous = f64::INFINITY;
        // Whether the last update was taken in full (`x` is the previous iterate plus it).
        let mut full_previous = false;
        // The contraction estimate is trusted only for laws that are linear in the velocities
        // (see [`converged_after`]).
        let smooth = self
            .frozen
            .iter()
            .all(|law| law.as_ref().is_some_and(FrozenLevelLaw::is_linear));
        for _ in 0..self.max_newton_iterations {
            self.stats.newton_iterations += 1;
            if kept {
                self.solve_with_factor();
            } else {
                if !matrices_at_x {
                    self.v_trial.copy_from(&self.x);
                    norm = self.residual_at_trial(t1, coefficients, true)?;
                    self.accept_trial();
                }
                // M - beta h (dF/dv - dC/dv + dtau/dphi' + beta h dtau/dphi).
                self.newton.copy_from(&self.matrix);
                for k in 0..m {
                    self.newton[(3 + k, 3 + k)] -= bh * (self.damping[k] + bh * self.stiffness[k]);
                }
                if !self.solve_newton() {
                    break;
                }
                kept = true;
            }
            let update = self.update_norm(&self.dv);
            // The distance of `x + dv` to the solution, estimated from the contraction since
            // the last update if that was taken in full (see [`converged_after`]).
            let rate = if smooth && full_previous {
                update / previous
            } else {
                f64::INFINITY
            };
            if converged_after(update, rate, tolerance) {
                self.x += &self.dv;
                converged = true;
                break;
            }
            if update > REFRESH_RATE * previous {
                kept = false;
            }
            previous = update;
            // The step length along the direction: with every law frozen and one of them
            // Coulomb-type, under error control (a band of 1e-2 tol L / T, which full steps
            // overshoot) the line model's root, taken as it is; in fixed-step mode the full
            // step when it reduces the residual, else the model's length; otherwise (user
            // laws, linear laws) the full step, halved until the residual falls. As
            // `Simulation`'s Newton iteration.
            let slopes = if line_model {
                Some(self.line_slopes(bh))
            } else {
                None
            };
            let mut s = 1.0;
            if model_first && let Some(length) = slopes.and_then(|ab| self.line_length(ab, bh)) {
                s = length;
            }
            loop {
                self.v_trial.copy_from(&self.x);
                self.v_trial.axpy(s, &self.dv, 1.0);
                let trial = self.residual_at_trial(t1, coefficients, false)?;
                let accept = model_first || trial <= (1.0 - 1e-4 * s) * norm || s < 1e-8;
                // The full step does not reduce the residual: the model's length, if the laws
                // have one, else halving.
                let next = match (s == 1.0, accept, slopes) {
                    (true, false, Some(ab)) => self.line_length(ab, bh).filter(|&l| l < 1.0),
                    _ => None,
                };
                if accept || next.is_some() {
                    let trial = match next {
                        Some(length) => {
                            s = length;
                            self.v_trial.copy_from(&self.x);
                            self.v_trial.axpy(s, &self.dv, 1.0);
                            self.residual_at_trial(t1, coefficients, false)?
                        }
                        None => trial,
                    };
                    if s < 1.0 {
                        kept = false;
                    }
                    full_previous = s == 1.0;
                    self.x.copy_from(&self.v_trial);
                    self.accept_trial();
                    norm = trial;
                    matrices_at_x = false;
                    break;
                }
                s *= 0.5;
            }
        }
        if !self.x.iter().all(|v| v.is_finite()) {
            return Err(ChainError::Diverged { time: t1 });
        }
        if !converged {
            return Err(ChainError::NewtonDidNotConverge {
                time: t1,
                residual: norm,
            });
        }
        Ok(())
    }

    /// The last evaluation (at `v_trial`) becomes Newton's iterate's: its residual into `res`,
    /// its links' line terms into `line_terms`.
    fn accept_trial(&mut self) {
        std::mem::swap(&mut self.res, &mut self.trial_res);
        std::mem::swap(&mut self.line_terms, &mut self.trial_terms);
    }

    /// For the line search along the Newton direction `dv` from the iterate (whose evaluation
    /// left its kinematics in `work` and `joints`, its residual in `res`): every link's velocity
    /// rate `(t_i . W_i dv, n_i . W_i dv)` into `line_terms`, and the slopes `(a, b)` of the
    /// line model, `a = dv . res` and `b = dv^T M dv - beta h sum_k (dtau_k/dphi_k' + beta h
    /// dtau_k/dphi_k) dv_k^2` (the kinetic energy of `dv` twice, `sum_i m_i |W_i dv|^2 + J_i
    /// (w_i dv)^2`, and the actuator's smooth part).
    fn line_slopes(&mut self, bh: f64) -> (f64, f64) {
        let c = self.chain.central_link();
        link_twists(c, &self.joints, &self.dv, &mut self.twists);
        let data = &self.work;
        let mut b = 0.0;
        for (i, link) in self.chain.links().iter().enumerate() {
            let p = data.pos[i];
            let tw = self.twists[i];
            let du = Vector2::new(tw.x - tw.z * p.y, tw.y + tw.z * p.x);
            let t = data.tangent[i];
            let rate = Vector2::new(du.dot(&t), du.dot(&perp(t)));
            self.line_terms[i] = self.line_terms[i].with_rate(rate);
            b += link.mass() * du.norm_squared() + link.inertia() * tw.z * tw.z;
        }
        for k in 0..self.stiffness.len() {
            let d = self.dv[3 + k];
            b -= bh * (self.damping[k] + bh * self.stiffness[k]) * d * d;
        }
        (self.dv.dot(&self.res), b)
    }

    /// The line model's step length from the slopes of [`line_slopes`](Self::line_slopes)
    /// (see `step_length_along`), its law evaluations counted in the run's work record.
    fn line_length(&mut self, (a, b): (f64, f64), bh: f64) -> Option<f64> {
        let (s, evaluations) = step_length_along(
            &self.frozen,
            &self.regularization,
            a,
            b,
            bh,
            &self.line_terms,
        )?;
        self.stats.line_search_evaluations += evaluations;
        Some(s)
    }

    /// Accepts the solution in `x` as the end of a step of `h` seconds: the end configuration
    /// and velocities become the state, and the state's forces, torques, accelerations and
    /// local velocities (the next step's lag) are evaluated there.
    fn commit_step(&mut self, h: f64) -> Result<(), ChainError> {
        let t1 = self.time + h;
        let (a1, a0, bh) = self.coefficients(h);
        self.v_trial.copy_from(&self.x);
        self.end_config(a1, a0, bh);
        std::mem::swap(&mut self.q_prev, &mut self.q);
        std::mem::swap(&mut self.q, &mut self.trial);
        self.trial.r.copy_from_slice(&self.q.r);
        std::mem::swap(&mut self.v_prev2, &mut self.v_prev);
        std::mem::swap(&mut self.v_prev, &mut self.v);
        self.v.copy_from(&self.x);
        self.step_prev2 = self.step_prev;
        self.step_prev = h;
        self.steps += 1;
        self.time = t1;
        // The accelerations: the BDF2 formula's own derivative, `v' = (v - v_hat) / (beta h)`
        // (`M^-1 rhs` to within the Newton tolerance over `beta h`), without a solve.
        self.dv.copy_from(&self.v);
        self.dv -= &self.v_hat;
        self.dv /= bh;
        self.update_data();
        // The forces and torques of the accepted state from its kinematics in `data` (the
        // numbers an evaluation there gives, without its matrices, bias terms and generalised
        // forces), the forces under the step's lag; then the next step's lag.
        let xi = Vector3::new(self.v[0], self.v[1], self.v[2]);
        for (i, link) in self.env.links().iter().enumerate() {
            let t = self.data.tangent[i];
            let n = perp(t);
            let u = self.data.link_velocity_body(i, &xi);
            let local = Vector2::new(u.dot(&t), u.dot(&n));
            let (fl, _) =
                link.force_and_jacobian_lagged(&local, &self.lag[i], &self.regularization);
            self.forces[i] = t * fl.x + n * fl.y;
            self.lag[i] = local;
        }
        let ctx = ActuationContext {
            time: t1,
            joint_angles: &self.q.r,
            joint_rates: &self.data.rd,
        };
        self.actuation.torques(&ctx, &mut self.applied)?;
        self.record_quantities();
        Ok(())
    }

    /// After an evaluation at the current state with `matrix` = `Some(0.0)` (the matrix is then
    /// `M`): the accelerations `v' = M^-1 rhs` into the
    /// reported kinematics, the state's forces and torques, and the actuator's `accept`.
    fn finish_state(&mut self) -> Result<(), ChainError> {
        self.newton.copy_from(&self.matrix);
        self.res.copy_from(&self.rhs);
        self.res.neg_mut();
        // solve_newton solves newton dv = -res, i.e. M dv = rhs.
        if !self.solve_newton() {
            return Err(ChainError::Diverged { time: self.time });
        }
        self.record_state();
        Ok(())
    }

    /// After an evaluation at the current state, with its accelerations `v'` in `dv`: the
    /// reported kinematics, the state's forces and torques, and the actuator's `accept`.
    fn record_state(&mut self) {
        self.update_data();
        self.record_quantities();
    }

    /// The reported kinematics of the current state (`q`, `v` and the accelerations in `dv`)
    /// into `data`.
    fn update_data(&mut self) {
        let m = self.chain.joint_count();
        {
            let (r, rd, rdd) = self.data.shape_buffers();
            r.copy_from_slice(&self.q.r);
            for k in 0..m {
                rd[k] = self.v[3 + k];
                rdd[k] = self.dv[3 + k];
            }
        }
        self.data.update(&self.chain);
    }

    /// The state's accelerations (`dv`), start velocities (`lag`), forces and torques into the
    /// state, and the actuator's `accept`.
    fn record_quantities(&mut self) {
        self.accel.copy_from(&self.dv);
        self.start_velocities.copy_from_slice(&self.lag);
        self.state_forces.copy_from_slice(&self.forces);
        self.state_torques.copy_from_slice(&self.applied);
        let ctx = ActuationContext {
            time: self.time,
            joint_angles: &self.q.r,
            joint_rates: &self.data.rd,
        };
        self.actuation.accept(&ctx);
    }

    /// Advance by one step: in error-controlled mode one accepted adaptive step, in fixed-step
    /// mode one fixed step.
    pub fn step(&mut self) -> Result<(), ChainError> {
        if self.tolerance.is_some() {
            let h = self.proposal();
            return self.adaptive_step(h).map(|_| ());
        }
        self.step_with_retries(self.step, 0)
    }

    /// The step to try next under error control: the controller's proposal, or with a period
    /// the schedule's.
    fn proposal(&self) -> f64 {
        self.schedule
            .proposal(self.time, self.next_step)
            .unwrap_or(self.next_step)
    }

    /// The predictor of error control, into `guess`: the velocities extrapolated to `time + h`
    /// through the last three accepted values (quadratic), the last two (linear) after one step,
    /// or with the start's accelerations (Euler) on the first step.
    fn predict(&mut self, h: f64) {
        self.guess.copy_from(&self.v);
        match self.steps {
            0 => self.guess.axpy(h, &self.accel, 1.0),
            1 => {
                let w = h / self.step_prev;
                self.guess *= 1.0 + w;
                self.guess.axpy(-w, &self.v_prev, 1.0);
            }
            _ => {
                let (h1, h2) = (self.step_prev, self.step_prev2);
                let l0 = (h + h1) * (h + h1 + h2) / (h1 * (h1 + h2));
                let l1 = -h * (h + h1 + h2) / (h1 * h2);
                let l2 = h * (h + h1) / ((h1 + h2) * h2);
                self.guess *= l0;
                self.guess.axpy(l1, &self.v_prev, 1.0);
                self.guess.axpy(l2, &self.v_prev2, 1.0);
            }
        }
    }

    /// The links' local velocities at the end configuration of a step of `h` seconds for end
    /// velocities `v_trial` (kinematics only, no forces) into `lag`.
    fn lag_at_trial(&mut self, h: f64) {
        let (a1, a0, bh) = self.coefficients(h);
        self.end_config(a1, a0, bh);
        {
            let (r, rd, _) = self.work.shape_buffers();
            r.copy_from_slice(&self.trial.r);
            for (w, v) in rd.iter_mut().zip(self.v_trial.iter().skip(3)) {
                *w = *v;
            }
        }
        self.work.update_kinematics(&self.chain);
        self.local_velocities_into_lag();
    }

    /// The fraction of the step tried at which the first velocity component of a link with a
    /// set-valued law changes sign (linear interpolation between `start_velocities` and the end
    /// velocities in `lag`), if one does so before [`SWITCH_LATE`](crate::sim::SWITCH_LATE) of it: as
    /// [`Simulation`](crate::Simulation)'s switch location.
    fn first_switch(&self) -> Option<f64> {
        crate::sim::first_switch(
            &self.start_velocities,
            &self.lag,
            None,
            &self.set_valued,
            self.regularization.velocity_scale(),
        )
    }

    /// One accepted step of error-controlled integration, trying `h` first; returns the step
    /// taken (s). The same control as [`Simulation`](crate::Simulation)'s (see
    /// [`Accuracy`]): the local error of every velocity (the joint rates and the angular
    /// velocity scaled by the body length) from the corrector - predictor difference, against
    /// `floor + tol |v|`; the step-size rule, the schedule of a periodic input and the cut at
    /// the first Coulomb switch are shared with it. With a velocity-weakening law the step is
    /// solved twice (the Stribeck level at the predictor, then at the first solution) and the
    /// change enters the error.
    fn adaptive_step(&mut self, mut h: f64) -> Result<f64, ChainError> {
        let l = self.chain.body_length();
        let tol = self.tolerance.unwrap_or(Accuracy::DEFAULT_TOLERANCE);
        let floor = self.velocity_floor;
        let mut rejected_before = false;
        let mut switch_cuts = 0;
        loop {
            if h < self.min_step {
                return Err(ChainError::StepTooSmall {
                    time: self.time,
                    step: h,
                });
            }
            self.predict(h);
            if self.has_stiction {
                self.v_trial.copy_from(&self.guess);
                self.lag_at_trial(h);
            } else {
                // No velocity-weakening part: the lag is the start's (as in fixed steps).
                self.lag.copy_from_slice(&self.start_velocities);
            }
            self.x.copy_from(&self.guess);
            let mut outcome = self.solve_step(h, self.newton_tolerance);
            let mut two_passes = false;
            if outcome.is_ok() && self.has_stiction {
                // Second pass with the Stribeck level at the first pass's solution.
                self.first.copy_from(&self.x);
                self.lag_at_trial(h);
                two_passes = true;
                outcome = self.solve_step(h, self.newton_tolerance);
            }
            match outcome {
                Ok(()) => {}
                Err(ChainError::NewtonDidNotConverge { .. }) => {
                    self.stats.steps_rejected += 1;
                    rejected_before = true;
                    h *= 0.25;
                    continue;
                }
                Err(e) => return Err(e),
            }
            let coefficient = match self.steps {
                0 => 0.5,
                1 => 1.0,
                _ => BDF2_ESTIMATE,
            };
            let mut err: f64 = 0.0;
            for k in 0..self.x.len() {
                let w = if k < 2 { 1.0 } else { l };
                let x = self.x[k];
                let d = (x - self.guess[k]).abs() * w * coefficient;
                let lagging = if two_passes {
                    (x - self.first[k]).abs() * w
                } else {
                    0.0
                };
                let size = x.abs().max(self.v[k].abs()) * w;
                err = err.max(d.max(lagging) / (floor + tol * size));
            }
            let order_exponent = if self.steps == 0 { 0.5 } else { 1.0 / 3.0 };
            let factor = if err > 0.0 {
                SAFETY * err.powf(-order_exponent)
            } else {
                MAX_GROWTH
            };
            if err <= 1.0 && switch_cuts < MAX_SWITCH_CUTS {
                // End the step just past the first switch of a Coulomb-type force.
                self.local_velocities_into_lag();
                if let Some(theta) = self.first_switch() {
                    self.stats.steps_rejected += 1;
                    switch_cuts += 1;
                    h *= (theta * SWITCH_OVERSHOOT).min(1.0);
                    continue;
                }
            }
            if err <= 1.0 {
                let t0 = self.time;
                self.commit_step(h)?;
                self.stats.steps_accepted += 1;
                let growth = if rejected_before { 1.0 } else { MAX_GROWTH };
                self.next_step = h * factor.clamp(MIN_SHRINK, growth);
                self.schedule.accepted(t0, self.time, err);
                return Ok(h);
            }
            self.stats.steps_rejected += 1;
            rejected_before = true;
            h *= factor.clamp(MIN_SHRINK, SAFETY);
        }
    }

    fn step_with_retries(&mut self, h: f64, depth: u32) -> Result<(), ChainError> {
        match self.try_step(h) {
            Err(ChainError::NewtonDidNotConverge { .. }) if depth < 6 => {
                self.stats.steps_rejected += 1;
                self.step_with_retries(0.5 * h, depth + 1)?;
                self.step_with_retries(0.5 * h, depth + 1)
            }
            Ok(()) => {
                self.stats.steps_accepted += 1;
                Ok(())
            }
            other => other,
        }
    }

    /// Advance by one step that does not pass `t_end` (s); nothing if `t_end <= time()`.
    pub fn step_towards(&mut self, t_end: f64) -> Result<(), ChainError> {
        if self.tolerance.is_some() {
            if let Some((h, last)) = next_step(self.time, t_end, self.proposal())? {
                let taken = self.adaptive_step(h)?;
                // Land on `t_end` only if the control did not shorten the last step.
                if last && taken == h {
                    self.time = t_end;
                }
            }
            return Ok(());
        }
        if let Some((h, last)) = next_step(self.time, t_end, self.step)? {
            self.step_with_retries(h, 0)?;
            if last {
                self.time = t_end;
            }
        }
        Ok(())
    }

    /// Advance to `t_end` (s), landing on it exactly.
    pub fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
        while self.time < t_end {
            let before = self.time;
            self.step_towards(t_end)?;
            if self.time == before {
                break;
            }
        }
        Ok(())
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// The step (s) the next [`step`](Self::step) tries: the fixed step, or in error-controlled
    /// mode the controller's proposal.
    pub fn nominal_step(&self) -> f64 {
        if self.tolerance.is_some() {
            self.next_step
        } else {
            self.step
        }
    }
    /// The period given at construction (s).
    pub fn period(&self) -> Option<f64> {
        self.period
    }
    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }
    /// The environment.
    pub fn environment(&self) -> &Environment {
        &self.env
    }
    /// The actuation.
    pub fn actuation(&self) -> &A {
        &self.actuation
    }
    /// The actuation, mutably (e.g. to change a command between steps).
    pub fn actuation_mut(&mut self) -> &mut A {
        &mut self.actuation
    }
    /// The joint angles, rates and accelerations of the current state, and the shape kinematics
    /// built on them.
    pub fn data(&self) -> &ChainData {
        &self.data
    }
    /// Joint angles (rad).
    pub fn joint_angles(&self) -> &[f64] {
        &self.q.r
    }
    /// Joint rates (rad/s).
    pub fn joint_rates(&self) -> &[f64] {
        self.data.joint_rates()
    }
    /// Pose of the central link (`world_from_body`).
    pub fn pose(&self) -> Pose {
        Pose::new(self.q.x, self.q.y, self.q.th)
    }
    /// Heading of the central link (rad), unwrapped.
    pub fn heading(&self) -> f64 {
        self.q.th
    }
    /// Body velocity of the central link.
    pub fn body_velocity(&self) -> Twist {
        Twist::new(self.v[0], self.v[1], self.v[2])
    }
    /// The run's work record (fixed steps: `tolerance` is `None`).
    pub fn run_stats(&self) -> RunStats {
        self.stats
    }
    /// World position of the centre of mass (m).
    pub fn centre_of_mass(&self) -> Vector2<f64> {
        self.pose().act_point(self.data.com)
    }
    /// World pose of link `i`.
    pub fn link_pose(&self, i: usize) -> Option<Pose> {
        self.data.world_link_pose(&self.pose(), i)
    }
    /// Environment force on link `i`, world frame (N).
    pub fn link_force(&self, i: usize) -> Option<Vector2<f64>> {
        self.state_forces.get(i).map(|f| self.pose().act_vector(*f))
    }
    /// World velocity of link `i`'s centre (m/s).
    pub fn link_velocity(&self, i: usize) -> Option<Vector2<f64>> {
        let xi = Vector3::new(self.v[0], self.v[1], self.v[2]);
        self.data.world_link_velocity(&self.pose(), &xi, i)
    }
    /// The torques the actuation applies at the current state (N m) into `torques`.
    ///
    /// # Errors
    /// [`ChainError::JointCountMismatch`] if `torques.len() != N - 1`.
    pub fn joint_torques(&self, torques: &mut [f64]) -> Result<(), ChainError> {
        if torques.len() != self.state_torques.len() {
            return Err(ChainError::JointCountMismatch {
                chain: self.state_torques.len(),
                other: torques.len(),
            });
        }
        torques.copy_from_slice(&self.state_torques);
        Ok(())
    }
    /// Kinetic energy `1/2 v^T M(r) v` (J), from the link velocities.
    pub fn kinetic_energy(&self) -> f64 {
        crate::kinetic_energy(&self.chain, &self.data, &self.body_velocity())
    }
    /// Total linear and angular momentum in the world frame (angular about the world origin),
    /// from the link velocities.
    pub fn world_momentum(&self) -> Vector3<f64> {
        let g = self.pose();
        let xi = Vector3::new(self.v[0], self.v[1], self.v[2]);
        let mut out = Vector3::zeros();
        for (i, link) in self.chain.links().iter().enumerate() {
            let p = g.act_point(self.data.pos[i]);
            let u = g.act_vector(self.data.link_velocity_body(i, &xi)) * link.mass();
            out.x += u.x;
            out.y += u.y;
            out.z += cross(p, u) + link.inertia() * (xi.z + self.data.alpha_d[i]);
        }
        out
    }
    /// Power the environment delivers, `sum_i F_i . u_i` (W; never positive for a dissipative
    /// law).
    pub fn environment_power(&self) -> f64 {
        let xi = Vector3::new(self.v[0], self.v[1], self.v[2]);
        self.state_forces
            .iter()
            .enumerate()
            .map(|(i, f)| f.dot(&self.data.link_velocity_body(i, &xi)))
            .sum()
    }
}

impl<A: JointActuation> crate::Locomotor for ActuatedSimulation<A> {
    fn step(&mut self) -> Result<(), ChainError> {
        ActuatedSimulation::step(self)
    }
    fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
        ActuatedSimulation::advance_to(self, t_end)
    }
    fn step_towards(&mut self, t_end: f64) -> Result<(), ChainError> {
        ActuatedSimulation::step_towards(self, t_end)
    }
    fn run_stats(&self) -> Option<RunStats> {
        Some(self.stats)
    }
    fn relaxation_time(&self) -> Option<f64> {
        // The step's time scale: the period, else 1 s (as in `new`).
        let speed = self.chain.body_length() / self.period.unwrap_or(1.0);
        Some(self.env.momentum_relaxation_time(speed))
    }
    fn time(&self) -> f64 {
        self.time
    }
    fn nominal_step(&self) -> f64 {
        ActuatedSimulation::nominal_step(self)
    }
    fn period(&self) -> Option<f64> {
        self.period
    }
    fn chain(&self) -> &Chain {
        &self.chain
    }
    fn data(&self) -> &ChainData {
        &self.data
    }
    fn pose(&self) -> Pose {
        ActuatedSimulation::pose(self)
    }
    fn heading(&self) -> f64 {
        self.q.th
    }
    fn centre_of_mass(&self) -> Vector2<f64> {
        ActuatedSimulation::centre_of_mass(self)
    }
    fn link_pose(&self, i: usize) -> Option<Pose> {
        ActuatedSimulation::link_pose(self, i)
    }
    fn link_force(&self, i: usize) -> Option<Vector2<f64>> {
        ActuatedSimulation::link_force(self, i)
    }
    fn link_velocity(&self, i: usize) -> Option<Vector2<f64>> {
        ActuatedSimulation::link_velocity(self, i)
    }
    fn joint_torques(&self, torques: &mut [f64]) -> Result<(), ChainError> {
        ActuatedSimulation::joint_torques(self, torques)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use resistive_friction::ContactLaw;

    /// The partial velocities `W_i` written out column by column (the explicit formula of the
    /// type's documentation, `N` blocks of 3 rows by `N + 2`): the independent formulation the
    /// O(N) recursions are checked against.
    fn explicit_partials(chain: &Chain, data: &ChainData) -> Vec<f64> {
        let n = chain.link_count();
        let m = chain.joint_count();
        let dof = m + 3;
        let c = chain.central_link();
        let links = chain.links();
        let mut out = vec![0.0; n * 3 * dof];
        for i in 0..n {
            let w = &mut out[i * 3 * dof..(i + 1) * 3 * dof];
            let p = data.pos[i];
            w[0] = 1.0;
            w[dof + 1] = 1.0;
            w[2] = -p.y;
            w[dof + 2] = p.x;
            w[2 * dof + 2] = 1.0;
            for j in 0..m {
                let sign = if j >= c && i > j {
                    1.0
                } else if j < c && i <= j {
                    -1.0
                } else {
                    continue;
                };
                let o = data.pos[j] + data.tangent[j] * (0.5 * links[j].length());
                let col = perp(p - o) * sign;
                w[3 + j] = col.x;
                w[dof + 3 + j] = col.y;
                w[2 * dof + 3 + j] = sign;
            }
        }
        out
    }

    /// The O(N) partial velocities, generalised forces and the composite-tensor matrix against
    /// the explicit `W_i` and the kinematics module's independent recursion: `W_i v` is the link
    /// velocity `G_i xi + p'_i`; the matrix at `beta h = 0` is `sum_i W_i^T diag(m_i, m_i, J_i)
    /// W_i`, its group block the locked inertia `I(r)`, its coupling block times `r'` the shape
    /// momentum `B(r) r'` and `1/2 v^T M v` the kinetic energy; at `beta h > 0` it is `M - beta h
    /// sum_i W_i^T D_i W_i` with the law's Jacobian `D_i`; the right-hand side is `sum_i W_i^T
    /// (F_i - m_i a0_i)`.
    #[test]
    fn partial_velocities_and_mass_matrix_match_the_kinematics() {
        for n in [2, 5, 8, 11] {
            let chain =
                Chain::uniform(n, crate::Link::plate(0.035, 0.022, 0.033).unwrap()).unwrap();
            let env =
                Environment::uniform(&chain, ContactLaw::viscous(0.44, 0.22).unwrap()).unwrap();
            let m = n - 1;
            let mut start = ActuatedStart::rest(&chain);
            for k in 0..m {
                start.joint_angles[k] = 0.4 * ((k as f64) * 1.3).sin();
                start.joint_rates[k] = 0.9 * ((k as f64) * 0.7 + 0.2).cos();
            }
            start.body_velocity = Twist::new(0.01, -0.02, 0.3);
            let mut sim = ActuatedSimulation::new(
                chain.clone(),
                env.clone(),
                (),
                Accuracy::default(),
                Some(1.0),
                start.clone(),
            )
            .unwrap();
            let dof = m + 3;
            let xi = Vector3::new(0.01, -0.02, 0.3);
            let mut v = DVector::zeros(dof);
            for a in 0..dof {
                v[a] = if a < 3 {
                    xi[a]
                } else {
                    start.joint_rates[a - 3]
                };
            }
            let c = chain.central_link();
            // The reference kinematics at the start shape, `r'' = 0` (the bias terms' `a0`).
            let mut data = ChainData::new(&chain);
            data.set_shape(
                &chain,
                &start.joint_angles,
                &start.joint_rates,
                &vec![0.0; m],
            )
            .unwrap();
            let partial = explicit_partials(&chain, &data);
            let mut twists = vec![Vector3::zeros(); n];
            link_twists(c, &sim.joints, &v, &mut twists);
            for i in 0..n {
                let w = &partial[i * 3 * dof..(i + 1) * 3 * dof];
                let mut u = Vector2::zeros();
                let mut om = 0.0;
                for a in 0..dof {
                    u += Vector2::new(w[a], w[dof + a]) * v[a];
                    om += w[2 * dof + a] * v[a];
                }
                let exact = data.link_velocity_body(i, &xi);
                assert_relative_eq!(u, exact, epsilon = 1e-12);
                assert_relative_eq!(om, xi.z + data.alpha_d[i], epsilon = 1e-12);
                let p = data.pos[i];
                let tw = twists[i];
                let recursive = Vector2::new(tw.x - tw.z * p.y, tw.y + tw.z * p.x);
                assert_relative_eq!(recursive, exact, epsilon = 1e-12);
                assert_relative_eq!(tw.z, om, epsilon = 1e-12);
            }
            // The explicit sums, at beta h = 0 and 1e-4 s (below the velocity-product
            // derivative's threshold: that part has its own test).
            for bh in [0.0, 1e-4] {
                let mut want = DMatrix::zeros(dof, dof);
                let mut rhs = DVector::zeros(dof);
                for (i, link) in chain.links().iter().enumerate() {
                    let w = &partial[i * 3 * dof..(i + 1) * 3 * dof];
                    let tg = data.tangent[i];
                    let nm = perp(tg);
                    let u = data.link_velocity_body(i, &xi);
                    let local = Vector2::new(u.dot(&tg), u.dot(&nm));
                    let (fl, dl) = env.links()[i].force_and_jacobian_lagged(
                        &local,
                        &sim.lag[i],
                        &sim.regularization,
                    );
                    let rot = Matrix2::new(tg.x, nm.x, tg.y, nm.y);
                    let d = rot * dl * rot.transpose();
                    let net = tg * fl.x + nm * fl.y
                        - data.link_acceleration_body(i, &xi, &Vector3::zeros()) * link.mass();
                    for a in 0..dof {
                        let wa = Vector2::new(w[a], w[dof + a]);
                        rhs[a] += wa.dot(&net);
                        for b in 0..dof {
                            let wb = Vector2::new(w[b], w[dof + b]);
                            want[(a, b)] += link.mass() * wa.dot(&wb)
                                + link.inertia() * w[2 * dof + a] * w[2 * dof + b]
                                - bh * wa.dot(&(d * wb));
                        }
                    }
                }
                sim.trial.r.copy_from_slice(&start.joint_angles);
                sim.v_trial.copy_from(&v);
                sim.evaluate(0.0, Some(bh)).unwrap();
                let scale = want.amax();
                for a in 0..dof {
                    assert_relative_eq!(sim.rhs[a], rhs[a], epsilon = 1e-12 * (1.0 + rhs.amax()));
                    for b in 0..dof {
                        assert_relative_eq!(
                            sim.matrix[(a, b)],
                            want[(a, b)],
                            epsilon = 1e-13 * scale
                        );
                    }
                }
            }
            sim.evaluate(0.0, Some(0.0)).unwrap();
            let mass = sim.matrix.clone();
            for a in 0..3 {
                for b in 0..3 {
                    assert_relative_eq!(mass[(a, b)], data.inertia[(a, b)], epsilon = 1e-15);
                }
                let coupling: f64 = (0..m)
                    .map(|k| mass[(a, 3 + k)] * start.joint_rates[k])
                    .sum();
                assert_relative_eq!(coupling, data.shape_momentum[a], epsilon = 1e-15);
            }
            // 1/2 v^T M v is the kinetic energy.
            let ke = 0.5 * v.dot(&(&mass * &v));
            assert_relative_eq!(
                ke,
                crate::kinetic_energy(&chain, &data, &Twist::new(xi.x, xi.y, xi.z)),
                max_relative = 1e-12
            );
        }
    }

    /// The velocity-product derivative in the Newton matrix is the derivative of the right-hand
    /// side: without friction and torques, `(matrix(beta h) - M) / beta h = -d rhs / dv` at a
    /// fixed configuration, against central differences of `rhs` (exact for the quadratic
    /// velocity-product terms up to rounding).
    #[test]
    fn velocity_product_derivative_is_the_derivative_of_the_right_hand_side() {
        let chain = Chain::prototype_11_link();
        let env = Environment::uniform(&chain, ContactLaw::viscous(0.0, 0.0).unwrap()).unwrap();
        let m = chain.joint_count();
        let dof = m + 3;
        let mut start = ActuatedStart::rest(&chain);
        for k in 0..m {
            start.joint_angles[k] = 0.5 * ((k as f64) * 0.9).sin();
            start.joint_rates[k] = 2.0 * ((k as f64) * 0.7 + 0.2).cos();
        }
        start.body_velocity = Twist::new(0.03, -0.01, 0.8);
        let mut sim = ActuatedSimulation::new(
            chain,
            env,
            (),
            Accuracy::default(),
            Some(1.0),
            start.clone(),
        )
        .unwrap();
        let mut v = DVector::zeros(dof);
        v[0] = 0.03;
        v[1] = -0.01;
        v[2] = 0.8;
        for k in 0..m {
            v[3 + k] = start.joint_rates[k];
        }
        sim.trial.r.copy_from_slice(&start.joint_angles);
        sim.v_trial.copy_from(&v);
        sim.evaluate(0.0, Some(0.0)).unwrap();
        let mass = sim.matrix.clone();
        let bh = 0.5;
        sim.evaluate(0.0, Some(bh)).unwrap();
        let derivative = (&sim.matrix - &mass) / bh;
        let e = 1e-4;
        for a in 0..dof {
            let mut rhs = [DVector::zeros(dof), DVector::zeros(dof)];
            for (s, out) in [e, -e].iter().zip(rhs.iter_mut()) {
                sim.v_trial.copy_from(&v);
                sim.v_trial[a] += s;
                sim.evaluate(0.0, None).unwrap();
                out.copy_from(&sim.rhs);
            }
            let fd = -(&rhs[0] - &rhs[1]) / (2.0 * e);
            for b in 0..dof {
                assert_relative_eq!(derivative[(b, a)], fd[b], epsilon = 1e-9);
            }
        }
        assert!(derivative.amax() > 1e-3, "{}", derivative.amax());
    }

    /// Under error control on fine sand (stick-slip in a band of 1e-2 tol L / T) the line
    /// model's step length keeps Newton's work per step small: on the 11-link robot under a
    /// joint PD to the paper's forward gait (0.3 s from the gait's start at 1e-4) measured
    /// 7.5 force evaluations a step (accepted or rejected) with it, 242 with the residual-norm
    /// backtracking it replaced (which halves a full step that overshoots the band many
    /// times); the run agrees with one at a 100x tighter tolerance to within the tolerance
    /// (joint angles 3e-5 rad apart).
    #[test]
    fn error_control_on_sand_takes_the_line_models_step_length() {
        use gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
        use resistive_friction::Preset;
        use std::cell::RefCell;
        struct Pd {
            gait: PaperGait,
            buffers: RefCell<[Vec<f64>; 3]>,
        }
        impl JointActuation for Pd {
            fn torques(&self, ctx: &ActuationContext<'_>, t: &mut [f64]) -> Result<(), ChainError> {
                let mut b = self.buffers.borrow_mut();
                let [r, rd, rdd] = &mut *b;
                self.gait.evaluate(ctx.time, r, rd, rdd)?;
                for (k, t) in t.iter_mut().enumerate() {
                    *t = 0.5 * (r[k] - ctx.joint_angles[k]) + 0.01 * (rd[k] - ctx.joint_rates[k]);
                }
                Ok(())
            }
            fn derivatives(&self, _: &ActuationContext<'_>, k: &mut [f64], d: &mut [f64]) {
                k.iter_mut().for_each(|x| *x = -0.5);
                d.iter_mut().for_each(|x| *x = -0.01);
            }
        }
        let run = |tol: f64| {
            let chain = Chain::prototype_11_link();
            let env =
                Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law())
                    .unwrap();
            let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
            let m = chain.joint_count();
            let mut start = ActuatedStart::rest(&chain);
            let mut rdd = vec![0.0; m];
            gait.evaluate(
                0.0,
                &mut start.joint_angles,
                &mut start.joint_rates,
                &mut rdd,
            )
            .unwrap();
            let pd = Pd {
                gait,
                buffers: RefCell::new([vec![0.0; m], vec![0.0; m], vec![0.0; m]]),
            };
            let mut sim = ActuatedSimulation::new(
                chain,
                env,
                pd,
                Accuracy::with_tolerance(tol),
                Some(1.0),
                start,
            )
            .unwrap();
            sim.advance_to(0.3).unwrap();
            (
                sim.run_stats(),
                sim.joint_angles().to_vec(),
                sim.centre_of_mass(),
            )
        };
        let (stats, angles, com) = run(1e-4);
        let (_, fine_angles, fine_com) = run(1e-6);
        let steps = (stats.steps_accepted + stats.steps_rejected) as f64;
        let per_step = stats.force_evaluations as f64 / steps;
        assert!(
            per_step < 20.0,
            "{per_step} force evaluations a step ({stats:?})"
        );
        assert!(stats.line_search_evaluations > 0, "{stats:?}");
        for (a, b) in angles.iter().zip(&fine_angles) {
            assert!((a - b).abs() < 1e-3, "{a} {b}");
        }
        assert!((com - fine_com).norm() < 1e-4 * 0.4, "{com} {fine_com}");
    }

    /// [`converged_after`] on the scalar iteration `x_(k+1) - a = rho (x_k - a)` (contraction
    /// `rho` exactly, so the estimate `rate / (1 - rate) |dv|` is the distance in closed form):
    /// the iterate it accepts is within the tolerance of the fixed point `a` (for `rho <= 1/2`;
    /// beyond, where it accepts with the plain test `|dv| <= tol`, within that test's `rho /
    /// (1 - rho) tol`), never later than the plain test and, for fast contraction, an
    /// iteration before it.
    #[test]
    fn contraction_test_accepts_iterates_within_the_tolerance() {
        let (a, tol) = (0.3, 1e-9);
        for rho in [0.02, 0.1, 0.3, 0.45, 0.7, 0.95] {
            let (mut x, mut previous) = (1.5, f64::INFINITY);
            let (mut accepted, mut plain) = (None, None);
            for k in 0..2000 {
                let dv: f64 = a + rho * (x - a) - x;
                let update = dv.abs();
                let rate = if k > 0 {
                    update / previous
                } else {
                    f64::INFINITY
                };
                if accepted.is_none() && converged_after(update, rate, tol) {
                    // Within the tolerance, or (slow contraction, where the plain test
                    // accepts first) within the plain test's `rho / (1 - rho) tol`.
                    let distance = (x + dv - a).abs();
                    let bound = tol * (rho / (1.0 - rho)).max(1.0);
                    assert!(distance <= bound * (1.0 + 1e-6), "rho {rho}: {distance}");
                    accepted = Some(k);
                }
                if update <= tol {
                    plain = Some(k);
                    break;
                }
                x += dv;
                previous = update;
            }
            let (accepted, plain) = (accepted.unwrap(), plain.unwrap());
            assert!(accepted <= plain, "rho {rho}: {accepted} {plain}");
            if rho <= 0.3 {
                assert!(accepted < plain, "rho {rho}: {accepted} {plain}");
            }
        }
        // No estimate without a contraction (rate >= 1, or none measured).
        assert!(!converged_after(2.0 * tol, 1.0, tol));
        assert!(!converged_after(2.0 * tol, f64::INFINITY, tol));
        assert!(converged_after(tol, f64::INFINITY, tol));
    }

    /// On a viscous (linear-law) chain, where Newton's iteration stops on the contraction
    /// estimate, the velocities it accepts are within the Newton tolerance (the scaled update
    /// norm) of the step's BDF2 solution, found by iterating on from them to 1e-13, over the
    /// steps of a third of a cycle from the gait's shape at rest.
    #[test]
    fn newton_accepts_velocities_within_the_tolerance_of_the_step_solution() {
        use gaits::{PaperGait, one_wavelength_phase_lag};
        let chain = Chain::prototype_11_link();
        let env = Environment::uniform(&chain, ContactLaw::viscous(0.44, 0.22).unwrap()).unwrap();
        let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
        let start = ActuatedStart::on_gait(&gait, Pose::identity()).unwrap();
        let accuracy = Accuracy::fixed_steps_per_cycle(32);
        let tol = accuracy.newton_tolerance;
        let mut sim = ActuatedSimulation::new(chain, env, (), accuracy, Some(1.0), start).unwrap();
        let h = sim.nominal_step();
        let mut worst = 0.0f64;
        for _ in 0..11 {
            sim.x.copy_from(&sim.v);
            sim.solve_step(h, tol).unwrap();
            let accepted = sim.x.clone();
            sim.solve_step(h, 1e-13).unwrap();
            let distance = sim.update_norm(&(&accepted - &sim.x));
            assert!(distance <= tol, "{distance} at t = {}", sim.time());
            worst = worst.max(distance);
            sim.step().unwrap();
        }
        assert!(worst > 0.0);
    }

    /// Both LU paths (fixed-size columns up to `SMALL` unknowns, the matrix's own storage past
    /// it) solve a non-symmetric system needing row interchanges as nalgebra's LU does.
    #[test]
    fn lu_paths_solve_as_nalgebra_does() {
        for n in [3, 13, SMALL, 21] {
            let a = DMatrix::from_fn(n, n, |i, j| {
                let x = ((i * 7 + j * 3) as f64 * 0.37).sin();
                if i == j { 0.1 * x } else { x }
            });
            let b = DVector::from_fn(n, |i, _| (i as f64 * 0.9).cos());
            let want = a.clone().lu().solve(&b).unwrap();
            let mut lu_in_place = a.clone();
            let mut pivots = vec![0; n];
            assert!(lu_factor(&mut lu_in_place, &mut pivots));
            let mut x = b.clone();
            lu_solve(&lu_in_place, &pivots, &mut x);
            assert_relative_eq!(x, want, max_relative = 1e-9, epsilon = 1e-12);
            if let Some(mut small) = SmallLu::new(n) {
                assert!(small.factor(&a));
                let mut y = b.clone();
                small.solve(&mut y);
                assert_relative_eq!(y, want, max_relative = 1e-9, epsilon = 1e-12);
            } else {
                assert!(n > SMALL);
            }
        }
        let mut singular = DMatrix::zeros(4, 4);
        assert!(!SmallLu::new(4).unwrap().factor(&singular));
        assert!(!lu_factor(&mut singular, &mut [0; 4]));
    }

    /// `ActuatedStart::on_gait` is the gait's shape at 0 with the body at rest at the pose.
    #[test]
    fn start_on_a_gait_is_its_shape_at_zero_at_rest() {
        use gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
        let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
        let pose = Pose::new(0.1, -0.2, 0.3);
        let start = ActuatedStart::on_gait(&gait, pose).unwrap();
        let (mut r, mut rd, mut rdd) = (vec![0.0; 10], vec![0.0; 10], vec![0.0; 10]);
        gait.evaluate(0.0, &mut r, &mut rd, &mut rdd).unwrap();
        assert_eq!(start.joint_angles, r);
        assert_eq!(start.joint_rates, rd);
        assert_eq!(start.pose, pose);
        assert_eq!(start.body_velocity, Twist::new(0.0, 0.0, 0.0));
        assert!(rd.iter().any(|w| w.abs() > 0.1), "{rd:?}");
    }

    /// The accelerations a step reports (the BDF2 formula's derivative, no solve) are the
    /// equations of motion's `M^-1 rhs` at the accepted state, to within the Newton tolerance
    /// over `beta h` (viscous and Coulomb, a smooth torque input).
    #[test]
    fn reported_accelerations_are_the_equations_of_motion() {
        use resistive_friction::ContactLaw;
        struct Sines;
        impl JointActuation for Sines {
            fn torques(&self, ctx: &ActuationContext<'_>, t: &mut [f64]) -> Result<(), ChainError> {
                for (k, t) in t.iter_mut().enumerate() {
                    *t = 2e-3 * (6.0 * ctx.time + 0.6 * k as f64).sin();
                }
                Ok(())
            }
        }
        for law in [
            ContactLaw::viscous(0.44, 0.22).unwrap(),
            ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
        ] {
            let chain = Chain::prototype_11_link();
            let env = Environment::uniform(&chain, law).unwrap();
            let mut start = ActuatedStart::rest(&chain);
            for (k, w) in start.joint_rates.iter_mut().enumerate() {
                *w = 0.5 * (0.7 * k as f64).cos();
            }
            let mut sim = ActuatedSimulation::new(
                chain,
                env,
                Sines,
                Accuracy::fixed_steps_per_cycle(400),
                Some(1.0),
                start,
            )
            .unwrap();
            sim.advance_to(0.3).unwrap();
            let reported = sim.data.rdd.clone();
            // M^-1 rhs at the state, with the state's own lag.
            sim.trial.r.copy_from_slice(&sim.q.r);
            let v = sim.v.clone();
            sim.v_trial.copy_from(&v);
            sim.evaluate(sim.time, Some(0.0)).unwrap();
            sim.finish_state().unwrap();
            let scale = 1.0 + reported.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            for (a, b) in reported.iter().zip(&sim.data.rdd) {
                assert_relative_eq!(*a, *b, epsilon = 1e-6 * scale);
            }
        }
    }

    /// Forward dynamics of inverse dynamics is the identity: at states of the prescribed-shape
    /// model (viscous, Coulomb and fine sand), the actuated model's accelerations under the
    /// torques of `inverse_dynamics` are the gait's `r''` and the prescribed model's `xi'`.
    #[test]
    fn forward_dynamics_of_the_inverse_dynamics_torques_is_the_gait() {
        use crate::{InitialVelocity, Simulation};
        use gaits::{PaperGait, one_wavelength_phase_lag};
        use resistive_friction::Preset;
        for law in [
            ContactLaw::viscous(0.44, 0.22).unwrap(),
            ContactLaw::coulomb_box(0.44, 0.22).unwrap(),
            Preset::FineSandMultiBladeTransverse.contact_law(),
        ] {
            let chain = Chain::prototype_11_link();
            let env = Environment::uniform(&chain, law).unwrap();
            let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
            let mut sim = Simulation::new(
                chain.clone(),
                env.clone(),
                gait,
                Accuracy::fixed_steps_per_cycle(256),
                Pose::identity(),
                InitialVelocity::Rest,
            )
            .unwrap();
            let m = chain.joint_count();
            for t in [0.3, 0.77, 1.2] {
                sim.advance_to(t).unwrap();
                // The reference from the public one-instant functions, all at this state.
                let xi = sim.body_velocity();
                let mut forces = vec![Vector2::zeros(); chain.link_count()];
                crate::external_wrench(&env, sim.regularization(), sim.data(), &xi, &mut forces)
                    .unwrap();
                let xd = crate::forward_dynamics(&chain, sim.data(), &xi, &forces).unwrap();
                let mut tau = vec![0.0; m];
                crate::inverse_dynamics(&chain, sim.data(), &xi, &xd, &forces, &mut tau).unwrap();
                let feed = TorqueFeed::new(vec![0.0], tau, m, None).unwrap();
                let start = ActuatedStart {
                    pose: sim.pose(),
                    body_velocity: xi,
                    joint_angles: sim.data().joint_angles().to_vec(),
                    joint_rates: sim.data().joint_rates().to_vec(),
                };
                let mut act = ActuatedSimulation::new(
                    chain.clone(),
                    env.clone(),
                    feed,
                    Accuracy::fixed_steps_per_cycle(256),
                    Some(1.0),
                    start,
                )
                .unwrap();
                // The same regularisation and no lag: the state's own law values.
                act.regularization = *sim.regularization();
                act.trial.r.copy_from_slice(&act.q.r);
                let v = act.v.clone();
                act.v_trial.copy_from(&v);
                act.evaluate(0.0, Some(0.0)).unwrap();
                act.local_velocities_into_lag();
                act.evaluate(0.0, Some(0.0)).unwrap();
                act.finish_state().unwrap();
                let scale = 1.0 + xd.vx.abs() + xd.vy.abs();
                assert_relative_eq!(act.dv[0], xd.vx, epsilon = 1e-9 * scale);
                assert_relative_eq!(act.dv[1], xd.vy, epsilon = 1e-9 * scale);
                assert_relative_eq!(act.dv[2], xd.omega, epsilon = 1e-9 * (1.0 + xd.omega.abs()));
                for (k, want) in sim.data().joint_accelerations().iter().enumerate() {
                    assert_relative_eq!(act.dv[3 + k], *want, epsilon = 1e-8 * (1.0 + want.abs()));
                }
            }
        }
    }
}
