//! Shape kinematics in the central link's frame and the reduced objects built on it.
//!
//! Everything here is expressed in the *body frame* `B` of the central link (origin at its centre
//! of mass, x axis along its tangent). For the shape `(r, r', r'')` the recursion outward from the
//! central link gives every link's relative pose and the velocity and acceleration its centre of
//! mass would have if the central link were held fixed (`xi = 0`):
//!
//! ```text
//! alpha_{k+1} = alpha_k + phi_k                 (relative link angles, alpha_c = 0)
//! p_{k+1}     = p_k + (L_k/2) t_k + (L_{k+1}/2) t_{k+1}      (centres, p_c = 0)
//! p'_{k+1}    = p'_k + (L_k/2) alpha'_k n_k + (L_{k+1}/2) alpha'_{k+1} n_{k+1}
//! p''_{k+1}   = p''_k + (L_k/2)(alpha''_k n_k - alpha'_k^2 t_k) + (same for k+1)
//! ```
//!
//! with `t_k = (cos alpha_k, sin alpha_k)` and `n_k = J t_k` (`J` the rotation by +90 deg), and the
//! mirror recursion towards the tail. With the body velocity `xi = (v, omega)` link `i`'s centre
//! moves with `u_i = v + omega J p_i + p'_i = G_i xi + p'_i`, `G_i = [I_2 | J p_i]` (2 x 3), and
//! turns with `omega + alpha'_i`.
//!
//! From these: the locked inertia tensor `I(r) = sum_i m_i G_i^T G_i + J_i e_3 e_3^T`, the shape
//! momentum `b = B(r) r' = sum_i (m_i p'_i, m_i p_i x p'_i + J_i alpha'_i)`, the body momentum
//! `p = I xi + b` and the local mechanical connection `A(r) = I^-1 B(r)`, so that
//! `xi = -A(r) r' + I^-1 p` (the first equation of (2)).

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::{Chain, ChainError};

/// `J v`: rotate a plane vector by +90 degrees.
#[inline]
pub(crate) fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

/// Planar cross product `a x b` (a scalar).
#[inline]
pub(crate) fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Mutable scratch state for one chain: every buffer the equations of motion need, allocated
/// once by [`ChainData::new`] so that evaluating them allocates nothing.
///
/// After [`ChainData::set_shape`] the per-link arrays (length `N`, indexed by link, tail first)
/// hold the shape kinematics in the central link's body frame, and the reduced objects
/// ([`locked_inertia`](Self::locked_inertia), [`shape_momentum`](Self::shape_momentum)) are
/// up to date.
#[derive(Clone, Debug)]
pub struct ChainData {
    /// Joint angles `r` (rad), length `N - 1`.
    pub(crate) r: Vec<f64>,
    /// Joint rates `r'` (rad/s).
    pub(crate) rd: Vec<f64>,
    /// Joint accelerations `r''` (rad/s^2).
    pub(crate) rdd: Vec<f64>,
    /// Relative link angles `alpha_i` (rad).
    pub(crate) alpha: Vec<f64>,
    /// `alpha'_i` (rad/s).
    pub(crate) alpha_d: Vec<f64>,
    /// `alpha''_i` (rad/s^2).
    pub(crate) alpha_dd: Vec<f64>,
    /// Link tangents `t_i` in the body frame.
    pub(crate) tangent: Vec<Vector2<f64>>,
    /// Link centres `p_i` in the body frame (m).
    pub(crate) pos: Vec<Vector2<f64>>,
    /// Shape-induced centre velocities `p'_i` (m/s).
    pub(crate) vel: Vec<Vector2<f64>>,
    /// Shape-induced centre accelerations `p''_i` (m/s^2).
    pub(crate) acc: Vec<Vector2<f64>>,
    /// Locked inertia tensor `I(r)`.
    pub(crate) inertia: Matrix3<f64>,
    /// Shape momentum `b = B(r) r'`.
    pub(crate) shape_momentum: Vector3<f64>,
    /// Centre of mass of the chain in the body frame (m).
    pub(crate) com: Vector2<f64>,
    /// Per link: the map from the body velocity to the link's local velocity (see
    /// [`LinkRows`]), for the current shape.
    pub(crate) rows: Vec<LinkRows>,
}

/// Link `i`'s local centre velocity as an affine function of the body velocity `xi`:
/// `v_T = tangent . xi + offset.x`, `v_N = normal . xi + offset.y`, where the rows are
/// `G_i^T t_i = (t_x, t_y, p_i x t_i)` and `G_i^T n_i`, and `offset = (t_i . p'_i, n_i . p'_i)`
/// (m/s). The same rows map a link-frame force `(F_T, F_N)` to its wrench on the body,
/// `F_T tangent + F_N normal`, and a 2 x 2 link Jacobian `D` to `R^T D R` with `R` the 2 x 3
/// matrix of the rows: they depend on the shape only, so a solver computes them once per shape.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct LinkRows {
    /// `G_i^T t_i` (-, -, m).
    pub(crate) tangent: Vector3<f64>,
    /// `G_i^T n_i` (-, -, m).
    pub(crate) normal: Vector3<f64>,
    /// The shape-induced local velocity `(t_i . p'_i, n_i . p'_i)` (m/s).
    pub(crate) offset: Vector2<f64>,
}

impl LinkRows {
    /// The local velocity `(v_T, v_N)` (m/s) at body velocity `xi`.
    #[inline(always)]
    pub(crate) fn local_velocity(&self, xi: &Vector3<f64>) -> Vector2<f64> {
        Vector2::new(
            self.tangent.dot(xi) + self.offset.x,
            self.normal.dot(xi) + self.offset.y,
        )
    }
}

impl ChainData {
    /// Scratch sized for `chain`, at the straight shape at rest.
    pub fn new(chain: &Chain) -> Self {
        let n = chain.link_count();
        let mut data = Self {
            r: vec![0.0; n - 1],
            rd: vec![0.0; n - 1],
            rdd: vec![0.0; n - 1],
            alpha: vec![0.0; n],
            alpha_d: vec![0.0; n],
            alpha_dd: vec![0.0; n],
            tangent: vec![Vector2::x(); n],
            pos: vec![Vector2::zeros(); n],
            vel: vec![Vector2::zeros(); n],
            acc: vec![Vector2::zeros(); n],
            inertia: Matrix3::identity(),
            shape_momentum: Vector3::zeros(),
            com: Vector2::zeros(),
            rows: vec![LinkRows::default(); n],
        };
        data.update(chain);
        data
    }

    /// Set the shape `(r, r', r'')` (each of length `N - 1`, rad, rad/s, rad/s^2) and update the
    /// shape kinematics and the reduced objects.
    ///
    /// # Errors
    /// [`ChainError::JointCountMismatch`] if a slice has the wrong length,
    /// [`ChainError::NonFinite`] if a value is not finite.
    pub fn set_shape(
        &mut self,
        chain: &Chain,
        r: &[f64],
        rd: &[f64],
        rdd: &[f64],
    ) -> Result<(), ChainError> {
        let m = chain.joint_count();
        for s in [r, rd, rdd] {
            if s.len() != m {
                return Err(ChainError::JointCountMismatch {
                    chain: m,
                    other: s.len(),
                });
            }
        }
        if let Some(v) = r.iter().chain(rd).chain(rdd).find(|v| !v.is_finite()) {
            return Err(ChainError::NonFinite {
                quantity: "shape",
                value: *v,
            });
        }
        self.r.copy_from_slice(r);
        self.rd.copy_from_slice(rd);
        self.rdd.copy_from_slice(rdd);
        self.update(chain);
        Ok(())
    }

    /// The shape of `gait` at time `t` (s): its angles, rates and accelerations, checked
    /// finite, and everything derived from them ([`ChainData::update`]).
    pub(crate) fn load_shape<G: gaits::ShapeTrajectory + ?Sized>(
        &mut self,
        chain: &Chain,
        gait: &G,
        t: f64,
    ) -> Result<(), ChainError> {
        {
            let (r, rd, rdd) = self.shape_buffers();
            gait.evaluate(t, r, rd, rdd)?;
        }
        self.check_finite(t)?;
        self.update(chain);
        Ok(())
    }

    /// The shape buffers, for a gait to write into before [`ChainData::update`].
    pub(crate) fn shape_buffers(&mut self) -> (&mut [f64], &mut [f64], &mut [f64]) {
        (&mut self.r, &mut self.rd, &mut self.rdd)
    }

    /// Recompute the kinematics and reduced objects from the stored shape.
    pub(crate) fn update(&mut self, chain: &Chain) {
        self.update_kinematics(chain);
        self.update_reduced(chain);
    }

    /// Recompute the per-link kinematics only (`alpha`, its rates, tangents, centres and their
    /// shape-induced velocities and accelerations) from the stored shape, leaving the reduced
    /// objects ([`locked_inertia`](Self::locked_inertia), [`shape_momentum`](Self::shape_momentum),
    /// the centre of mass and the link rows) as they were: for a solver that needs only the
    /// links' motion (the actuated model's residual).
    pub(crate) fn update_kinematics(&mut self, chain: &Chain) {
        let links = chain.links();
        let n = links.len();
        let c = chain.central_link();
        self.alpha[c] = 0.0;
        self.alpha_d[c] = 0.0;
        self.alpha_dd[c] = 0.0;
        self.tangent[c] = Vector2::x();
        self.pos[c] = Vector2::zeros();
        self.vel[c] = Vector2::zeros();
        self.acc[c] = Vector2::zeros();
        // Towards the head: link k -> k + 1 through joint k.
        for k in c..n - 1 {
            let j = k + 1;
            self.alpha[j] = self.alpha[k] + self.r[k];
            self.alpha_d[j] = self.alpha_d[k] + self.rd[k];
            self.alpha_dd[j] = self.alpha_dd[k] + self.rdd[k];
            let (s, co) = self.alpha[j].sin_cos();
            self.tangent[j] = Vector2::new(co, s);
            let (hk, hj) = (0.5 * links[k].length(), 0.5 * links[j].length());
            let (tk, tj) = (self.tangent[k], self.tangent[j]);
            let (nk, nj) = (perp(tk), perp(tj));
            let (wk, wj) = (self.alpha_d[k], self.alpha_d[j]);
            let (ak, aj) = (self.alpha_dd[k], self.alpha_dd[j]);
            self.pos[j] = self.pos[k] + tk * hk + tj * hj;
            self.vel[j] = self.vel[k] + nk * (hk * wk) + nj * (hj * wj);
            self.acc[j] =
                self.acc[k] + (nk * ak - tk * (wk * wk)) * hk + (nj * aj - tj * (wj * wj)) * hj;
        }
        // Towards the tail: link k -> k - 1 through joint k - 1.
        for k in (1..=c).rev() {
            let j = k - 1;
            self.alpha[j] = self.alpha[k] - self.r[j];
            self.alpha_d[j] = self.alpha_d[k] - self.rd[j];
            self.alpha_dd[j] = self.alpha_dd[k] - self.rdd[j];
            let (s, co) = self.alpha[j].sin_cos();
            self.tangent[j] = Vector2::new(co, s);
            let (hk, hj) = (0.5 * links[k].length(), 0.5 * links[j].length());
            let (tk, tj) = (self.tangent[k], self.tangent[j]);
            let (nk, nj) = (perp(tk), perp(tj));
            let (wk, wj) = (self.alpha_d[k], self.alpha_d[j]);
            let (ak, aj) = (self.alpha_dd[k], self.alpha_dd[j]);
            self.pos[j] = self.pos[k] - tk * hk - tj * hj;
            self.vel[j] = self.vel[k] - nk * (hk * wk) - nj * (hj * wj);
            self.acc[j] =
                self.acc[k] - (nk * ak - tk * (wk * wk)) * hk - (nj * aj - tj * (wj * wj)) * hj;
        }
    }

    /// The reduced objects and the link rows from the per-link kinematics.
    fn update_reduced(&mut self, chain: &Chain) {
        let links = chain.links();
        let mut inertia = Matrix3::zeros();
        let mut b = Vector3::zeros();
        let mut com = Vector2::zeros();
        for (i, link) in links.iter().enumerate() {
            let m = link.mass();
            let p = self.pos[i];
            let pd = self.vel[i];
            inertia[(0, 0)] += m;
            inertia[(1, 1)] += m;
            inertia[(0, 2)] -= m * p.y;
            inertia[(1, 2)] += m * p.x;
            inertia[(2, 2)] += m * p.norm_squared() + link.inertia();
            b.x += m * pd.x;
            b.y += m * pd.y;
            b.z += m * cross(p, pd) + link.inertia() * self.alpha_d[i];
            com += p * m;
        }
        self.com = com / inertia[(0, 0)];
        inertia[(2, 0)] = inertia[(0, 2)];
        inertia[(2, 1)] = inertia[(1, 2)];
        self.inertia = inertia;
        self.shape_momentum = b;
        for (((row, t), p), pd) in self
            .rows
            .iter_mut()
            .zip(&self.tangent)
            .zip(&self.pos)
            .zip(&self.vel)
        {
            let n = perp(*t);
            *row = LinkRows {
                tangent: Vector3::new(t.x, t.y, cross(*p, *t)),
                normal: Vector3::new(n.x, n.y, cross(*p, n)),
                offset: Vector2::new(t.dot(pd), n.dot(pd)),
            };
        }
    }

    /// Locked inertia tensor `I(r)` (3 x 3, symmetric positive definite; kg, kg m, kg m^2),
    /// about the central link's centre in its frame.
    pub fn locked_inertia(&self) -> Matrix3<f64> {
        self.inertia
    }

    /// Shape momentum `B(r) r'` (N s, N s, N m s): the body momentum the shape motion alone
    /// carries, so that the body momentum is `p = I(r) xi + B(r) r'`.
    pub fn shape_momentum(&self) -> Vector3<f64> {
        self.shape_momentum
    }

    /// The chain's centre of mass in the central link's frame (m).
    pub fn centre_of_mass(&self) -> Vector2<f64> {
        self.com
    }

    /// Joint angles `r` last set (rad).
    pub fn joint_angles(&self) -> &[f64] {
        &self.r
    }
    /// Joint rates `r'` last set (rad/s).
    pub fn joint_rates(&self) -> &[f64] {
        &self.rd
    }
    /// Joint accelerations `r''` last set (rad/s^2).
    pub fn joint_accelerations(&self) -> &[f64] {
        &self.rdd
    }

    /// Link `i`'s centre in the central link's frame (m). `None` if `i >= N`.
    pub fn link_position(&self, i: usize) -> Option<Vector2<f64>> {
        self.pos.get(i).copied()
    }
    /// Link `i`'s angle relative to the central link (rad). `None` if `i >= N`.
    pub fn link_angle(&self, i: usize) -> Option<f64> {
        self.alpha.get(i).copied()
    }

    /// Link `i`'s angular rate relative to the central link, `alpha'_i` (rad/s).
    pub fn link_relative_rate(&self, i: usize) -> Option<f64> {
        self.alpha_d.get(i).copied()
    }
    /// Link `i`'s angular acceleration relative to the central link, `alpha''_i` (rad/s^2).
    pub fn link_relative_acceleration(&self, i: usize) -> Option<f64> {
        self.alpha_dd.get(i).copied()
    }
    /// Link `i`'s tangent `t_i` in the central link's frame (unit vector towards link `N - 1`).
    pub fn link_tangent(&self, i: usize) -> Option<Vector2<f64>> {
        self.tangent.get(i).copied()
    }
    /// Velocity of link `i`'s centre relative to the central link's frame, `p'_i` (m/s): what
    /// the shape motion alone gives.
    pub fn link_relative_velocity(&self, i: usize) -> Option<Vector2<f64>> {
        self.vel.get(i).copied()
    }

    /// World pose of link `i` when the central link is at `g`.
    pub(crate) fn world_link_pose(&self, g: &lie_se2::Pose, i: usize) -> Option<lie_se2::Pose> {
        let p = self.pos.get(i)?;
        Some(g.compose(&lie_se2::Pose::new(p.x, p.y, self.alpha[i])))
    }

    /// World velocity of link `i`'s centre when the central link is at `g` with body velocity `xi`.
    pub(crate) fn world_link_velocity(
        &self,
        g: &lie_se2::Pose,
        xi: &Vector3<f64>,
        i: usize,
    ) -> Option<Vector2<f64>> {
        (i < self.pos.len()).then(|| g.act_vector(self.link_velocity_body(i, xi)))
    }

    /// Velocity of link `i`'s centre, in the body frame, for body velocity `xi`:
    /// `u_i = v + omega J p_i + p'_i` (m/s).
    #[inline]
    pub(crate) fn link_velocity_body(&self, i: usize, xi: &Vector3<f64>) -> Vector2<f64> {
        let p = self.pos[i];
        Vector2::new(xi.x - xi.z * p.y, xi.y + xi.z * p.x) + self.vel[i]
    }

    /// Absolute acceleration of link `i`'s centre in the body frame, for body velocity `xi` and
    /// body acceleration `xi_dot`: `a_i = u_i' + omega J u_i = G_i xi' + p''_i + omega J p'_i + omega J u_i`
    /// (the world-frame acceleration, expressed in the rotating body frame).
    #[inline]
    pub(crate) fn link_acceleration_body(
        &self,
        i: usize,
        xi: &Vector3<f64>,
        xi_dot: &Vector3<f64>,
    ) -> Vector2<f64> {
        let p = self.pos[i];
        let u = self.link_velocity_body(i, xi);
        Vector2::new(xi_dot.x - xi_dot.z * p.y, xi_dot.y + xi_dot.z * p.x)
            + self.acc[i]
            + perp(self.vel[i]) * xi.z
            + perp(u) * xi.z
    }

    /// Local mechanical connection `A(r)` (3 x (N - 1)) at the current shape: column `j` is
    /// `I(r)^-1` times the body momentum a unit rate of joint `j` carries with `xi = 0`.
    ///
    /// This allocates its result (it is not on any hot path); the simulation uses
    /// [`shape_momentum`](Self::shape_momentum) instead, which is `B(r) r'` directly.
    pub fn local_connection(&self, chain: &Chain) -> nalgebra::Matrix3xX<f64> {
        let m = chain.joint_count();
        let mut out = nalgebra::Matrix3xX::zeros(m);
        let mut probe = self.clone();
        let inv = self.inertia.try_inverse().unwrap_or_else(Matrix3::zeros);
        for j in 0..m {
            probe.rd.iter_mut().for_each(|v| *v = 0.0);
            probe.rdd.iter_mut().for_each(|v| *v = 0.0);
            probe.rd[j] = 1.0;
            probe.update(chain);
            out.set_column(j, &(inv * probe.shape_momentum));
        }
        out
    }
}

impl ChainData {
    pub(crate) fn check_finite(&self, time: f64) -> Result<(), ChainError> {
        if let Some(v) = self
            .r
            .iter()
            .chain(&self.rd)
            .chain(&self.rdd)
            .find(|v| !v.is_finite())
        {
            return Err(ChainError::NonFiniteShape { time, value: *v });
        }
        Ok(())
    }
}
