//! The quasi-static (inertia-free) model: the environment's forces balance at every instant.

use gaits::ShapeTrajectory;
use lie_se2::{Pose, Twist};
use nalgebra::{Matrix3, Vector2, Vector3};
use resistive_friction::QuasiStaticForm;

use crate::dynamics::vec_twist;
use crate::environment::wrench_and_jacobian;
use crate::kinematics::{ChainData, cross, perp};
use crate::{Accuracy, Chain, ChainError, Environment};

/// Offset added to the `j`-th velocity component (times `j + 1`, m/s) in the Coulomb vertex walk
/// to break ties between vertices; see [`QuasiStatic`].
const DEGENERACY_SHIFT: f64 = 1e-14;

#[derive(Clone, Debug)]
enum Law {
    Viscous,
    /// Weights `m g mu` per term: term `2 i` is link `i`'s tangential direction, `2 i + 1` its
    /// normal.
    CoulombBox(Vec<f64>),
}

/// The quasi-static (inertia-free) model of MODEL.md §7: at every instant the environment's
/// wrench on the body vanishes, `f(xi; r, r') = 0`, which fixes the body velocity `xi` from the
/// shape and its rate alone; the pose follows from `g' = g xi`, reconstructed as in
/// [`Simulation`](crate::Simulation): the heading and the centre of mass by the trapezoidal rule
/// on `omega` and on the centre of mass velocity `R(th) (I xi + B r')_xy / M`, which is
/// spectrally accurate over whole cycles of a periodic gait.
///
/// * **Viscous law (3)** on every link: `f` is linear in `xi`, `f = -K(r) xi - k(r, r')`, so
///   `xi = -K^-1 k = -A_v(r) r'` with the *resistive local connection* `A_v`
///   ([`QuasiStatic::viscous_connection`]).
/// * **Coulomb box law (4)** on every link: the force balance is the optimality condition of
///   minimising the dissipation `D(xi) = sum_i m_i g (mu_T |v_T,i| + mu_N |v_N,i|)`, a convex
///   piecewise-linear function of `xi` (the velocities are affine in `xi`): a weighted L1
///   regression with 3 unknowns and `2N` terms. It is solved exactly by walking the vertices of
///   `D` (at the optimum three velocity components vanish and their forces are the multipliers
///   of the optimality condition), warm-started from the previous instant's vertex.
///
/// Where it is valid: when inertial forces are small against the environment's, i.e. the
/// relaxation time `m / c` (viscous) or the ratio `a / (mu g)` of the links' accelerations to the
/// friction deceleration (Coulomb) is small against the gait's period. For the paper's 33 g
/// links on viscous `c = 0.22 kg/s` the relaxation time is 0.15 s against a 1 s period, so
/// inertia is *not* negligible there; the crate's tests check that the dynamic model tends to
/// this one as the masses shrink. Laws with stiction (`sigma > mu`) make the dissipation
/// non-convex; use [`Simulation`](crate::Simulation) for them (this type refuses them).
#[derive(Clone, Debug)]
pub struct QuasiStatic<G> {
    chain: Chain,
    env: Environment,
    gait: G,
    law: Law,
    nominal_step: f64,
    data: ChainData,
    forces: Vec<Vector2<f64>>,
    terms: Vec<Term>,
    active: [usize; 3],
    time: f64,
    pose: Pose,
    heading: f64,
    com: Vector2<f64>,
    xi: Vector3<f64>,
    steps: u64,
}

#[derive(Clone, Copy, Debug, Default)]
struct Term {
    a: Vector3<f64>,
    b: f64,
    w: f64,
}

impl<G: ShapeTrajectory> QuasiStatic<G> {
    /// The quasi-static model at `t = 0` with the central link at `initial_pose`. It steps with a
    /// fixed step: the gait's period over `accuracy.steps_per_cycle` (default
    /// [`Accuracy::steps_per_cycle_for`]), or for an aperiodic gait `accuracy.time_step` (default:
    /// the shape's time scale at `t = 0` over the same count); the other accuracy settings do not
    /// apply.
    ///
    /// # Errors
    /// [`ChainError::QuasiStaticUnsupported`] unless every link has the viscous law or every link
    /// the Coulomb box law; the mismatch errors of [`Simulation::new`](crate::Simulation::new).
    pub fn new(
        chain: Chain,
        env: Environment,
        gait: G,
        accuracy: Accuracy,
        initial_pose: Pose,
    ) -> Result<Self, ChainError> {
        if gait.joint_count() != chain.joint_count() {
            return Err(ChainError::JointCountMismatch {
                chain: chain.joint_count(),
                other: gait.joint_count(),
            });
        }
        if env.link_count() != chain.link_count() {
            return Err(ChainError::LawCountMismatch {
                links: chain.link_count(),
                laws: env.link_count(),
            });
        }
        accuracy.validate()?;
        let forms: Vec<Option<QuasiStaticForm>> = env
            .links()
            .iter()
            .map(|l| l.law().quasi_static_form())
            .collect();
        let law = if forms
            .iter()
            .all(|f| matches!(f, Some(QuasiStaticForm::Viscous { .. })))
        {
            Law::Viscous
        } else if forms
            .iter()
            .all(|f| matches!(f, Some(QuasiStaticForm::CoulombBox { .. })))
        {
            let mut w = Vec::with_capacity(2 * chain.link_count());
            for (l, form) in env.links().iter().zip(&forms) {
                let (mu_t, mu_n) = match *form {
                    Some(QuasiStaticForm::CoulombBox { mu_t, mu_n }) => (mu_t, mu_n),
                    _ => (0.0, 0.0),
                };
                if !(mu_t > 0.0 && mu_n > 0.0) {
                    return Err(ChainError::QuasiStaticUnsupported {
                        reason: "the Coulomb box law needs mu_T > 0 and mu_N > 0 for a unique force balance",
                    });
                }
                w.push(l.weight() * mu_t);
                w.push(l.weight() * mu_n);
            }
            Law::CoulombBox(w)
        } else {
            return Err(ChainError::QuasiStaticUnsupported {
                reason: "only the viscous law (3) or the Coulomb box law (4) on every link; use Simulation for others",
            });
        };
        let steps = accuracy
            .steps_per_cycle
            .unwrap_or_else(|| accuracy.steps_per_cycle_for(&env));
        let nominal_step = match gait.period() {
            Some(t) if t.is_finite() && t > 0.0 => t / steps as f64,
            _ => match accuracy.time_step {
                Some(h) => h,
                None => {
                    let mut probe = ChainData::new(&chain);
                    {
                        let (r, rd, rdd) = probe.shape_buffers();
                        gait.evaluate(0.0, r, rd, rdd)?;
                    }
                    crate::sim::gait_time_scale(None, &probe) / steps as f64
                }
            },
        };
        let n = chain.link_count();
        let data = ChainData::new(&chain);
        let mut qs = Self {
            chain,
            env,
            gait,
            law,
            nominal_step,
            data,
            forces: vec![Vector2::zeros(); n],
            terms: vec![Term::default(); 2 * n],
            active: [usize::MAX; 3],
            time: 0.0,
            pose: initial_pose,
            heading: initial_pose.theta(),
            com: Vector2::zeros(),
            xi: Vector3::zeros(),
            steps: 0,
        };
        qs.xi = qs.solve_at(0.0)?;
        qs.com = initial_pose.act_point(qs.data.com);
        Ok(qs)
    }

    /// The body velocity the force balance gives at time `t`, updating the shape, forces and
    /// (Coulomb) active set.
    fn solve_at(&mut self, t: f64) -> Result<Vector3<f64>, ChainError> {
        {
            let (r, rd, rdd) = self.data.shape_buffers();
            self.gait.evaluate(t, r, rd, rdd)?;
        }
        self.data.check_finite(t)?;
        self.data.update(&self.chain);
        let xi = match &self.law {
            Law::Viscous => {
                let reg = resistive_friction::Regularization::default();
                let zero = Vector3::zeros();
                let (f0, df) =
                    wrench_and_jacobian(&self.env, &reg, &self.data, &zero, &mut self.forces);
                let xi = df
                    .lu()
                    .solve(&(-f0))
                    .ok_or(ChainError::QuasiStaticUnsupported {
                        reason: "singular viscous resistance matrix (some c = 0?)",
                    })?;
                crate::environment::wrench(&self.env, &reg, &self.data, &xi, &mut self.forces);
                xi
            }
            Law::CoulombBox(w) => {
                for i in 0..self.chain.link_count() {
                    let t_i = self.data.tangent[i];
                    let n_i = perp(t_i);
                    let p = self.data.pos[i];
                    let pd = self.data.vel[i];
                    // A distinct perturbation of each term's offset, far below any velocity that
                    // matters, makes every vertex non-degenerate (symmetric shapes otherwise put
                    // four velocity components at zero at once and the vertex walk could cycle).
                    let (dt, dn) = (
                        DEGENERACY_SHIFT * (2 * i + 1) as f64,
                        DEGENERACY_SHIFT * (2 * i + 2) as f64,
                    );
                    self.terms[2 * i] = Term {
                        a: Vector3::new(t_i.x, t_i.y, cross(p, t_i)),
                        b: t_i.dot(&pd) + dt,
                        w: w[2 * i],
                    };
                    self.terms[2 * i + 1] = Term {
                        a: Vector3::new(n_i.x, n_i.y, cross(p, n_i)),
                        b: n_i.dot(&pd) + dn,
                        w: w[2 * i + 1],
                    };
                }
                let (xi, lambda) = l1_vertex_walk(&self.terms, &mut self.active)?;
                for i in 0..self.chain.link_count() {
                    let mut fl = [0.0; 2];
                    for (d, f) in fl.iter_mut().enumerate() {
                        let j = 2 * i + d;
                        let term = &self.terms[j];
                        let s = match self.active.iter().position(|&a| a == j) {
                            Some(k) => lambda[k],
                            None => (term.a.dot(&xi) + term.b).signum(),
                        };
                        *f = -term.w * s;
                    }
                    let t_i = self.data.tangent[i];
                    self.forces[i] = t_i * fl[0] + perp(t_i) * fl[1];
                }
                xi
            }
        };
        if !xi.iter().all(|v| v.is_finite()) {
            return Err(ChainError::Diverged { time: t });
        }
        Ok(xi)
    }

    /// World velocity of the centre of mass at the current state: `R(th) (I xi + B r')_xy / M`.
    fn com_velocity(&self) -> Vector2<f64> {
        let p = self.data.inertia * self.xi + self.data.shape_momentum;
        let (s, c) = self.heading.sin_cos();
        Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y) / self.chain.total_mass()
    }

    /// Advance by one nominal step.
    pub fn step(&mut self) -> Result<(), ChainError> {
        self.step_by(self.nominal_step)
    }

    /// Advance by `h` seconds (positive, finite).
    pub fn step_by(&mut self, h: f64) -> Result<(), ChainError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(ChainError::InvalidOption {
                name: "step",
                value: h,
            });
        }
        let t1 = self.time + h;
        let v0 = self.com_velocity();
        let xi1 = self.solve_at(t1)?;
        self.heading += 0.5 * h * (self.xi.z + xi1.z);
        self.xi = xi1;
        let v1 = self.com_velocity();
        self.com += (v0 + v1) * (0.5 * h);
        let (s, c) = self.heading.sin_cos();
        let cb = self.data.com;
        let t = self.com - Vector2::new(c * cb.x - s * cb.y, s * cb.x + c * cb.y);
        self.pose = Pose::new(t.x, t.y, self.heading);
        self.time = t1;
        self.steps += 1;
        Ok(())
    }

    /// Advance to `t_end` (s), landing on it exactly (see [`Simulation::advance_to`](crate::Simulation::advance_to)).
    pub fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
        while let Some((step, last)) = crate::sim::next_step(self.time, t_end, self.nominal_step)? {
            self.step_by(step)?;
            if last {
                self.time = t_end;
            }
        }
        Ok(())
    }

    /// The resistive local connection `A_v(r)` (3 x (N - 1)) of a viscous environment at the
    /// current shape: `xi = -A_v(r) r'`. `None` unless every link is viscous. Allocates.
    pub fn viscous_connection(&self) -> Option<nalgebra::Matrix3xX<f64>> {
        if !matches!(self.law, Law::Viscous) {
            return None;
        }
        let m = self.chain.joint_count();
        let reg = resistive_friction::Regularization::default();
        let mut probe = self.data.clone();
        let mut forces = vec![Vector2::zeros(); self.chain.link_count()];
        let zero = Vector3::zeros();
        let mut out = nalgebra::Matrix3xX::zeros(m);
        for j in 0..m {
            probe.rd.iter_mut().for_each(|v| *v = 0.0);
            probe.rd[j] = 1.0;
            probe.update(&self.chain);
            let (f0, df) = wrench_and_jacobian(&self.env, &reg, &probe, &zero, &mut forces);
            let col = df.lu().solve(&f0)?;
            out.set_column(j, &col);
        }
        Some(out)
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Nominal step (s).
    pub fn nominal_step(&self) -> f64 {
        self.nominal_step
    }
    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }
    /// The shape trajectory.
    pub fn gait(&self) -> &G {
        &self.gait
    }
    /// Shape kinematics at the current time.
    pub fn data(&self) -> &ChainData {
        &self.data
    }
    /// Pose of the central link.
    pub fn pose(&self) -> Pose {
        self.pose
    }
    /// Heading of the central link (rad), unwrapped.
    pub fn heading(&self) -> f64 {
        self.heading
    }
    /// Body velocity of the central link.
    pub fn body_velocity(&self) -> Twist {
        vec_twist(&self.xi)
    }
    /// Environment forces on the links in the body frame (N), tail first. For the Coulomb box law
    /// the forces of the (three) velocity components at rest are the force balance's multipliers.
    pub fn link_forces_body(&self) -> &[Vector2<f64>] {
        &self.forces
    }
    /// Environment force on link `i` in the world frame (N).
    pub fn link_force(&self, i: usize) -> Option<Vector2<f64>> {
        self.forces.get(i).map(|f| self.pose.act_vector(*f))
    }
    /// World pose of link `i`.
    pub fn link_pose(&self, i: usize) -> Option<Pose> {
        self.data.world_link_pose(&self.pose, i)
    }
    /// World velocity of link `i`'s centre (m/s).
    pub fn link_velocity(&self, i: usize) -> Option<Vector2<f64>> {
        self.data.world_link_velocity(&self.pose, &self.xi, i)
    }
    /// World position of the chain's centre of mass (m).
    pub fn centre_of_mass(&self) -> Vector2<f64> {
        self.com
    }
    /// Joint torques of the inertia-free model (N m): the moment of the environment forces behind
    /// each joint about it, `tau_k = sum_{i <= k} (p_i - o_k) x F_i`.
    pub fn joint_torques(&self, torques: &mut [f64]) -> Result<(), ChainError> {
        if torques.len() != self.chain.joint_count() {
            return Err(ChainError::JointCountMismatch {
                chain: self.chain.joint_count(),
                other: torques.len(),
            });
        }
        let links = self.chain.links();
        let mut s_force = Vector2::zeros();
        let mut s_moment = 0.0;
        for (k, tau) in torques.iter_mut().enumerate() {
            s_force += self.forces[k];
            s_moment += cross(self.data.pos[k], self.forces[k]);
            let joint = self.data.pos[k] + self.data.tangent[k] * (0.5 * links[k].length());
            *tau = s_moment - cross(joint, s_force);
        }
        Ok(())
    }
}

/// Minimise `sum_j w_j |a_j . x + b_j|` over `x` in R^3 by walking the vertices of the
/// piecewise-linear objective. `active` holds the three terms that vanish at the current vertex
/// (a warm start; any invalid entry triggers a cold start). Returns the minimiser and the
/// multipliers `lambda` (in [-1, 1]) of the active terms: the subgradient of `|.|` chosen there.
fn l1_vertex_walk(
    terms: &[Term],
    active: &mut [usize; 3],
) -> Result<(Vector3<f64>, [f64; 3]), ChainError> {
    const MAX_ITERATIONS: usize = 200;
    let m = terms.len();
    let valid = |z: &[usize; 3]| {
        z.iter().all(|&j| j < m)
            && z[0] != z[1]
            && z[1] != z[2]
            && z[0] != z[2]
            && Matrix3::from_rows(&[
                terms[z[0]].a.transpose(),
                terms[z[1]].a.transpose(),
                terms[z[2]].a.transpose(),
            ])
            .determinant()
            .abs()
                > 1e-12
    };
    if !valid(active) {
        *active = cold_start(terms)?;
    }
    for _ in 0..MAX_ITERATIONS {
        let rows = Matrix3::from_rows(&[
            terms[active[0]].a.transpose(),
            terms[active[1]].a.transpose(),
            terms[active[2]].a.transpose(),
        ]);
        let lu = rows.lu();
        let rhs = -Vector3::new(terms[active[0]].b, terms[active[1]].b, terms[active[2]].b);
        let x = lu.solve(&rhs).ok_or(ChainError::QuasiStaticUnsupported {
            reason: "degenerate vertex",
        })?;
        // Subgradient of the inactive terms.
        let mut g = Vector3::zeros();
        for (j, t) in terms.iter().enumerate() {
            if !active.contains(&j) {
                g += t.a * (t.w * (t.a.dot(&x) + t.b).signum());
            }
        }
        // rows^T mu = -g, lambda = mu / w.
        let mu = rows
            .transpose()
            .lu()
            .solve(&(-g))
            .ok_or(ChainError::QuasiStaticUnsupported {
                reason: "degenerate vertex",
            })?;
        let lambda = [
            mu[0] / terms[active[0]].w,
            mu[1] / terms[active[1]].w,
            mu[2] / terms[active[2]].w,
        ];
        // Bland's rule against cycling on degenerate vertices: the violating active term with the
        // smallest index leaves.
        let leaving = (0..3)
            .filter(|&k| lambda[k].abs() > 1.0 + 1e-9)
            .min_by_key(|&k| active[k]);
        let Some(k_out) = leaving else {
            return Ok((x, lambda.map(|l| l.clamp(-1.0, 1.0))));
        };
        let worst = lambda[k_out].abs();

        // Leave term k_out: direction d with a_out . d = sign(lambda), other actives fixed.
        let sigma = lambda[k_out].signum();
        let mut e = Vector3::zeros();
        e[k_out] = sigma;
        let d = lu.solve(&e).ok_or(ChainError::QuasiStaticUnsupported {
            reason: "degenerate vertex",
        })?;
        let mut slope = terms[active[k_out]].w * (1.0 - worst);
        // Breakpoints along x + s d of the inactive terms, in increasing s.
        let mut best: Option<(f64, usize)> = None;
        let mut candidates = [(0.0f64, 0usize, 0.0f64); 64];
        let mut count = 0;
        for (j, t) in terms.iter().enumerate() {
            if active.contains(&j) {
                continue;
            }
            let sj = t.a.dot(&d);
            if sj.abs() < 1e-14 {
                continue;
            }
            let tj = -(t.a.dot(&x) + t.b) / sj;
            if tj >= -1e-15 && count < candidates.len() {
                candidates[count] = (tj.max(0.0), j, 2.0 * t.w * sj.abs());
                count += 1;
            }
        }
        let cand = &mut candidates[..count];
        cand.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for &(s, j, inc) in cand.iter() {
            slope += inc;
            if slope >= 0.0 {
                best = Some((s, j));
                break;
            }
        }
        let Some((_, j_in)) = best else {
            return Err(ChainError::QuasiStaticUnsupported {
                reason: "the dissipation is unbounded below",
            });
        };
        active[k_out] = j_in;
    }
    Err(ChainError::QuasiStaticUnsupported {
        reason: "the vertex walk did not terminate (degenerate shape)",
    })
}

fn cold_start(terms: &[Term]) -> Result<[usize; 3], ChainError> {
    // Greedy: the best-conditioned triple among the first term and the rest.
    let m = terms.len();
    let mut best = (0.0, [0, 0, 0]);
    for j in 1..m {
        for k in j + 1..m {
            let det = Matrix3::from_rows(&[
                terms[0].a.transpose(),
                terms[j].a.transpose(),
                terms[k].a.transpose(),
            ])
            .determinant()
            .abs();
            if det > best.0 {
                best = (det, [0, j, k]);
            }
        }
    }
    if best.0 > 1e-12 {
        Ok(best.1)
    } else {
        Err(ChainError::QuasiStaticUnsupported {
            reason: "the link velocities do not determine the body velocity",
        })
    }
}
