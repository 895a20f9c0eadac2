//! Environment forces on every link, and the external wrench they exert on the body.

use std::sync::Arc;

use nalgebra::{Matrix3, Vector2, Vector3};
use resistive_friction::{
    ContactLaw, FrictionLaw, FrozenLevelLaw, LinkEnvironment, Regularization, STANDARD_GRAVITY,
};

use crate::kinematics::{ChainData, cross, perp};
use crate::{Chain, ChainError};

/// The resistive environment of a chain: one contact law per link, bound to that link's mass.
///
/// How the set-valued Coulomb-type laws are treated at zero velocity is a solver setting, not a
/// property of the substrate: see [`Accuracy::regularization`](crate::Accuracy).
///
/// Cheap to clone (the per-link laws live behind an `Arc`).
#[derive(Clone, Debug)]
pub struct Environment {
    links: Arc<[LinkEnvironment]>,
}

impl Environment {
    /// The same contact law on every link of `chain` (standard gravity 9.81 m/s^2).
    ///
    /// # Errors
    /// As [`per_link`](Self::per_link).
    pub fn uniform(chain: &Chain, law: ContactLaw) -> Result<Self, ChainError> {
        Self::per_link(chain, vec![law; chain.link_count()])
    }

    /// One contact law per link, tail (link 0) first (standard gravity 9.81 m/s^2).
    ///
    /// # Errors
    /// [`ChainError::LawCountMismatch`] if `laws.len() != N`; [`ChainError::Friction`] if a
    /// law rejects its link's mass.
    pub fn per_link(chain: &Chain, laws: Vec<ContactLaw>) -> Result<Self, ChainError> {
        Self::check_count(chain, laws.len())?;
        let links = laws
            .into_iter()
            .zip(chain.links())
            .map(|(law, link)| LinkEnvironment::new(law, link.mass()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            links: links.into(),
        })
    }

    /// The same law of any kind (a user's [`FrictionLaw`]) on every link of `chain` (standard
    /// gravity 9.81 m/s^2); the links share it.
    ///
    /// # Errors
    /// As [`from_laws`](Self::from_laws).
    pub fn uniform_law(chain: &Chain, law: Arc<dyn FrictionLaw>) -> Result<Self, ChainError> {
        Self::from_laws(chain, vec![law; chain.link_count()])
    }

    /// One law of any kind (a user's [`FrictionLaw`], or a shipped law as
    /// `Arc::new(PreparedContactLaw::new(law)?)`) per link, tail (link 0) first, under standard
    /// gravity 9.81 m/s^2.
    ///
    /// # Errors
    /// [`ChainError::LawCountMismatch`] if `laws.len() != N`; [`ChainError::Friction`] if a
    /// law's [`FrictionLaw::validate`] fails or it rejects its link's mass.
    pub fn from_laws(chain: &Chain, laws: Vec<Arc<dyn FrictionLaw>>) -> Result<Self, ChainError> {
        Self::check_count(chain, laws.len())?;
        let links = laws
            .into_iter()
            .zip(chain.links())
            .map(|(law, link)| LinkEnvironment::with_law(law, link.mass(), STANDARD_GRAVITY))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            links: links.into(),
        })
    }

    /// One bound link environment per link, tail first (each with its own mass and gravity).
    ///
    /// # Errors
    /// [`ChainError::LawCountMismatch`] if `links.len() != N`.
    pub fn from_link_environments(
        chain: &Chain,
        links: Vec<LinkEnvironment>,
    ) -> Result<Self, ChainError> {
        Self::check_count(chain, links.len())?;
        Ok(Self {
            links: links.into(),
        })
    }

    fn check_count(chain: &Chain, laws: usize) -> Result<(), ChainError> {
        if laws != chain.link_count() {
            return Err(ChainError::LawCountMismatch {
                links: chain.link_count(),
                laws,
            });
        }
        Ok(())
    }

    /// The per-link environments, tail first.
    pub fn links(&self) -> &[LinkEnvironment] {
        &self.links
    }

    /// Number of links this environment is for.
    pub fn link_count(&self) -> usize {
        self.links.len()
    }

    /// The time (s) in which the environment's resistance relaxes the body's momentum at the
    /// link speed `speed` (m/s, > 0): `tau = sum_i m_i / sum_i k_i`, with `k_i` link `i`'s
    /// secant drag `|F(v)| / v` at `|v| = speed`, the weaker of the two signs in each direction,
    /// averaged over the tangential and normal directions (the drag of a translation averaged
    /// over the links' orientations). For the viscous law (3) `k = c`, so a uniform isotropic
    /// chain gets exactly `m / c`, the decay time of its translation; for the Coulomb law (4) `k
    /// = mu m g / speed`, so `tau = speed / (mu g)`, the time to stop from `speed`.
    ///
    /// A transient of the motion from its start (the momentum the shape's motion gives the body
    /// from rest) decays like `exp(-t / tau)`; when `tau` is long against a gait cycle,
    /// successive cycles agree while the body coasts. Infinite when no link's force registers
    /// at that speed (every coefficient zero, or so small that the force underflows): a
    /// frictionless body conserves its momentum.
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use chain_dynamics::{Chain, Environment};
    /// use resistive_friction::ContactLaw;
    /// let chain = Chain::prototype_11_link(); // 33 g links
    /// let env = Environment::uniform(&chain, ContactLaw::viscous(1e-6, 1e-6).unwrap()).unwrap();
    /// assert_relative_eq!(env.momentum_relaxation_time(0.385), 0.033 / 1e-6, max_relative = 1e-12);
    /// ```
    pub fn momentum_relaxation_time(&self, speed: f64) -> f64 {
        let reg = Regularization::default();
        let (mut mass, mut drag) = (0.0, 0.0);
        for link in self.links.iter() {
            mass += link.mass();
            let along = |axis: Vector2<f64>| {
                [1.0, -1.0]
                    .into_iter()
                    .map(|s| {
                        let f = link.force(&(axis * (s * speed)), &reg);
                        (f.dot(&axis).abs() / speed).max(0.0)
                    })
                    .fold(f64::INFINITY, f64::min)
            };
            let k = 0.5 * (along(Vector2::x()) + along(Vector2::y()));
            if k.is_finite() {
                drag += k;
            }
        }
        if drag > 0.0 {
            mass / drag
        } else {
            f64::INFINITY
        }
    }
}

/// The external wrench `f` (body frame, about the central link's centre) the environment exerts at
/// body velocity `xi`, and its Jacobian `df/dxi` (3 x 3), writing every link's force (body frame,
/// N) into `forces`.
pub(crate) fn wrench_and_jacobian(
    env: &Environment,
    reg: &Regularization,
    data: &ChainData,
    xi: &Vector3<f64>,
    forces: &mut [Vector2<f64>],
) -> (Vector3<f64>, Matrix3<f64>) {
    wrench_and_jacobian_lagged(env, reg, data, xi, None, forces)
}

/// [`wrench_and_jacobian`] with, if `lag` is given, every law's velocity-weakening part taken at
/// the links' lagged local velocities `lag[i]` (see [`FrictionLaw::force_and_jacobian_lagged`]).
pub(crate) fn wrench_and_jacobian_lagged(
    env: &Environment,
    reg: &Regularization,
    data: &ChainData,
    xi: &Vector3<f64>,
    lag: Option<&[Vector2<f64>]>,
    forces: &mut [Vector2<f64>],
) -> (Vector3<f64>, Matrix3<f64>) {
    let mut f = Vector3::zeros();
    let mut jac = Matrix3::zeros();
    for (i, link) in env.links.iter().enumerate() {
        let rows = &data.rows[i];
        let local = rows.local_velocity(xi);
        let (fl, dl) = match lag {
            Some(lag) => link.force_and_jacobian_lagged(&local, &lag[i], reg),
            None => link.force_and_jacobian(&local, reg),
        };
        accumulate(data, i, &fl, &mut f, forces);
        // df/dxi = R^T D R, R the 2 x 3 matrix of the rows.
        let a = rows.tangent * dl[(0, 0)] + rows.normal * dl[(0, 1)];
        let b = rows.tangent * dl[(1, 0)] + rows.normal * dl[(1, 1)];
        jac += rows.tangent * a.transpose() + rows.normal * b.transpose();
    }
    (f, jac)
}

/// The links' laws with their velocity-weakening level frozen at the lagged local velocities
/// `lag` (see [`LinkEnvironment::frozen_level`]), into `out` (`None`: a law evaluated through
/// [`LinkEnvironment::force_and_jacobian_lagged`]). Once per step, before the Newton iteration.
/// Returns whether the line search of [`newton_step_length`] applies: every law frozen, and one
/// of them not linear.
pub(crate) fn freeze_levels(
    env: &Environment,
    lag: &[Vector2<f64>],
    out: &mut [Option<FrozenLevelLaw>],
) -> bool {
    let (mut all, mut kinked) = (true, false);
    for ((o, link), v) in out.iter_mut().zip(env.links.iter()).zip(lag) {
        *o = link.frozen_level(v);
        match o {
            Some(law) => kinked |= !law.is_linear(),
            None => all = false,
        }
    }
    all && kinked
}

/// [`wrench_and_jacobian_lagged`] with the lag `lag` whose frozen laws `frozen` were made by
/// [`freeze_levels`] (the same numbers, the level computed once per step). For every frozen
/// law it also records the link's local velocity and link-frame force in `terms` (length `N`),
/// which [`newton_step_length`] takes from there along a Newton direction from `xi`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn wrench_and_jacobian_frozen(
    env: &Environment,
    reg: &Regularization,
    data: &ChainData,
    xi: &Vector3<f64>,
    lag: &[Vector2<f64>],
    frozen: &[Option<FrozenLevelLaw>],
    forces: &mut [Vector2<f64>],
    terms: &mut [LineTerm],
) -> (Vector3<f64>, Matrix3<f64>) {
    let mut f = Vector3::zeros();
    let mut jac = Matrix3::zeros();
    for (i, link) in env.links.iter().enumerate() {
        let rows = &data.rows[i];
        let local = rows.local_velocity(xi);
        match &frozen[i] {
            Some(law) => {
                let (fl, slope) = law.force_and_slopes(&local, reg);
                let term = &mut terms[i];
                term.velocity = local;
                term.force = fl;
                accumulate(data, i, &fl, &mut f, forces);
                // Diagonal D: R^T D R = d_T t t^T + d_N n n^T.
                add_diagonal_law_jacobian(&mut jac, &rows.tangent, &rows.normal, &slope);
            }
            None => {
                let (fl, dl) = link.force_and_jacobian_lagged(&local, &lag[i], reg);
                accumulate(data, i, &fl, &mut f, forces);
                let a = rows.tangent * dl[(0, 0)] + rows.normal * dl[(0, 1)];
                let b = rows.tangent * dl[(1, 0)] + rows.normal * dl[(1, 1)];
                jac += rows.tangent * a.transpose() + rows.normal * b.transpose();
            }
        }
    }
    (f, jac)
}

/// `jac += t (t d_T)^T + n (n d_N)^T` (`slope = (d_T, d_N)`), entry by entry: the products and
/// sums of the outer products written with nalgebra, in the same order (the same numbers),
/// without its generic matrix-product loops.
#[inline(always)]
fn add_diagonal_law_jacobian(
    jac: &mut Matrix3<f64>,
    t: &Vector3<f64>,
    n: &Vector3<f64>,
    slope: &Vector2<f64>,
) {
    let a = [t.x * slope.x, t.y * slope.x, t.z * slope.x];
    let b = [n.x * slope.y, n.y * slope.y, n.z * slope.y];
    let (t, n) = ([t.x, t.y, t.z], [n.x, n.y, n.z]);
    let m = jac.as_mut_slice();
    for j in 0..3 {
        for i in 0..3 {
            // Column-major storage: entry (i, j) at 3 j + i.
            m[3 * j + i] += t[i] * a[j] + n[i] * b[j];
        }
    }
}

/// One link of the line search of [`newton_step_length`]: its local velocity at the iterate
/// (m/s), the velocity's rate along the Newton direction, and the link-frame force at the
/// iterate (N). The velocity and the force are those [`wrench_and_jacobian_frozen`] computed
/// at the iterate.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct LineTerm {
    velocity: Vector2<f64>,
    rate: Vector2<f64>,
    force: Vector2<f64>,
}

/// The Newton step's length `s` in `(0, 1]` along the direction `dx` from the iterate `x`
/// (residual `res`, locked inertia `inertia`, `bh = beta h`), and the number of model
/// evaluations it took; `None` when a link's law has no frozen form (the caller then
/// backtracks on the residual). `terms` holds the links' velocities and forces at `x`, as the
/// evaluation of [`wrench_and_jacobian_frozen`] at `x` left them.
///
/// With every law frozen (see [`freeze_levels`]) the step's residual `r(x) = I x + b - mu(x) -
/// bh f(x)` is, apart from the small rotation of the transported momentum `mu(x)`, the
/// gradient of the strictly convex potential `E(x) = x^T I x / 2 + ... + bh sum Phi(v_k(x))`,
/// `Phi' = -F` of each link velocity component `v_k` (affine in `x`). Along the direction,
/// `g(s) = dx . r(x + s dx) = dx . r(x) + s dx^T I dx - bh sum_k d_k (F_k(v_k + s d_k) -
/// F_k(v_k))` (the rotation's term is antisymmetric and drops out to first order) is
/// continuous, increasing and piecewise linear (kinks where a component enters or leaves the
/// regularisation band, or changes side): its root in `(0, 1]` is found exactly by a
/// safeguarded Newton iteration on it (exact on each linear piece, bisection otherwise),
/// costing a few evaluations of the frozen laws and no kinematics. The full Newton step is
/// taken when `g(1) <= 0`. A component that the full step would carry across the band is so
/// stopped where the potential is least, typically inside the band (a sticking link), instead
/// of the overshoot that a residual-norm backtracking halves many times.
#[allow(clippy::too_many_arguments)]
pub(crate) fn newton_step_length(
    data: &ChainData,
    frozen: &[Option<FrozenLevelLaw>],
    reg: &Regularization,
    dx: &Vector3<f64>,
    res: &Vector3<f64>,
    inertia: &Matrix3<f64>,
    bh: f64,
    terms: &mut [LineTerm],
) -> Option<(f64, u64)> {
    for ((term, rows), law) in terms.iter_mut().zip(&data.rows).zip(frozen) {
        law.as_ref()?;
        term.rate = Vector2::new(rows.tangent.dot(dx), rows.normal.dot(dx));
    }
    let a = dx.dot(res);
    let b = dx.dot(&(inertia * dx));
    step_length_along(frozen, reg, a, b, bh, terms)
}

impl LineTerm {
    /// A link's term at the iterate: its local velocity and link-frame force there (m/s, N),
    /// and the velocity's rate along the Newton direction.
    #[inline(always)]
    pub(crate) fn new(velocity: Vector2<f64>, rate: Vector2<f64>, force: Vector2<f64>) -> Self {
        Self {
            velocity,
            rate,
            force,
        }
    }

    /// The same term with the velocity's rate along the direction set to `rate`.
    #[inline(always)]
    pub(crate) fn with_rate(self, rate: Vector2<f64>) -> Self {
        Self { rate, ..self }
    }
}

/// The root search of [`newton_step_length`] for any number of unknowns: the step length `s`
/// in `(0, 1]` where `g(s) = a + s b - bh sum_k d_k (F_k(v_k + s d_k) - F_k(v_k))` changes
/// sign, with `a = dx . r(x)` the residual's slope along the direction `dx`, `b = dx^T A dx`
/// its smooth (mass, linear) part and the links' velocities, rates and forces in `terms` (every
/// law frozen; `None` otherwise), and the number of law evaluations it took. The full step when
/// `dx` is not a descent direction (`a >= 0` or `b <= 0`) or `g(1) <= 0`.
pub(crate) fn step_length_along(
    frozen: &[Option<FrozenLevelLaw>],
    reg: &Regularization,
    a: f64,
    b: f64,
    bh: f64,
    terms: &[LineTerm],
) -> Option<(f64, u64)> {
    if frozen.iter().any(Option::is_none) {
        return None;
    }
    if !(a < 0.0 && b > 0.0) {
        // Not a descent direction of the potential (the rotation term dominates): full step.
        return Some((1.0, 0));
    }
    let mut evaluations = 0;
    let mut g = |s: f64| {
        evaluations += 1;
        let (mut value, mut slope) = (a + s * b, b);
        for (term, law) in terms.iter().zip(frozen.iter().flatten()) {
            let (f, df) = law.force_and_slopes(&(term.velocity + term.rate * s), reg);
            let d = term.rate;
            value -= bh * (d.x * (f.x - term.force.x) + d.y * (f.y - term.force.y));
            slope -= bh * (d.x * d.x * df.x + d.y * d.y * df.y);
        }
        (value, slope)
    };
    let (mut value, mut slope) = g(1.0);
    if value <= 0.0 {
        return Some((1.0, evaluations));
    }
    let (mut lo, mut hi, mut s) = (0.0, 1.0, 1.0);
    for _ in 0..MAX_LINE_ITERATIONS {
        let mut next = s - value / slope;
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        s = next;
        (value, slope) = g(s);
        if value < 0.0 {
            lo = s;
        } else {
            hi = s;
        }
        if value.abs() <= LINE_TOLERANCE * -a || hi - lo <= LINE_TOLERANCE * hi {
            break;
        }
    }
    Some((s, evaluations))
}

/// Iterations of [`newton_step_length`]'s root search at most (each piece of the piecewise
/// linear model is solved exactly; bisection bounds the rest).
const MAX_LINE_ITERATIONS: usize = 60;
/// Relative accuracy of [`newton_step_length`]'s root (of the directional derivative and of
/// the step length).
const LINE_TOLERANCE: f64 = 1e-12;

/// Link `i`'s force `fl` (link frame): its body-frame force into `forces[i]` and its wrench
/// (body frame, about the central link's centre) added to `f`.
#[inline(always)]
pub(crate) fn accumulate(
    data: &ChainData,
    i: usize,
    fl: &Vector2<f64>,
    f: &mut Vector3<f64>,
    forces: &mut [Vector2<f64>],
) {
    let t = data.tangent[i];
    let fb = t * fl.x + perp(t) * fl.y;
    forces[i] = fb;
    *f += Vector3::new(fb.x, fb.y, cross(data.pos[i], fb));
}

/// The external wrench only (no Jacobian), writing the link forces (body frame) into `forces`.
pub(crate) fn wrench(
    env: &Environment,
    reg: &Regularization,
    data: &ChainData,
    xi: &Vector3<f64>,
    forces: &mut [Vector2<f64>],
) -> Vector3<f64> {
    let mut f = Vector3::zeros();
    for (i, link) in env.links.iter().enumerate() {
        let fl = link.force(&data.rows[i].local_velocity(xi), reg);
        accumulate(data, i, &fl, &mut f, forces);
    }
    f
}

/// Every link's centre velocity in its own frame, `(v_T, v_N)` (m/s), into `out`.
pub(crate) fn local_velocities(data: &ChainData, xi: &Vector3<f64>, out: &mut [Vector2<f64>]) {
    for (o, rows) in out.iter_mut().zip(&data.rows) {
        *o = rows.local_velocity(xi);
    }
}
