//! The friction-law interface: what a simulator asks of a link's environment law.
//!
//! The shipped laws ([`ContactLaw`]) implement [`FrictionLaw`], and so can a user's own law (a
//! granular angle-of-attack law, a law fitted to measurements, a coupled law): the dynamics
//! consumes the trait, so a user's law runs with the same implicit solver, the same accuracy
//! control and the same speed as a built-in one.

use std::fmt;

use nalgebra::{Matrix2, Vector2};

use crate::contact::{ContactLaw, RestForceSet};
use crate::error::FrictionError;
use crate::regularization::Regularization;

/// What a law is told about the link it acts on, at each evaluation.
#[derive(Clone, Copy, Debug)]
#[non_exhaustive]
pub struct LawContext<'a> {
    /// The link's weight `m g` (N, > 0): Coulomb-type laws scale with it.
    pub weight: f64,
    /// The link's mass (kg, > 0).
    pub mass: f64,
    /// How the sign of a set-valued law is regularised at zero velocity (a solver setting, not a
    /// property of the substrate). A single-valued law ignores it.
    pub regularization: &'a Regularization,
}

impl<'a> LawContext<'a> {
    /// A context for a link of mass `mass` (kg) and weight `weight` (N).
    pub fn new(weight: f64, mass: f64, regularization: &'a Regularization) -> Self {
        Self {
            weight,
            mass,
            regularization,
        }
    }
}

/// What an integrator needs to know about a law's velocity-weakening (stiction) part.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Stiction {
    /// The velocity scale (m/s, > 0) below which the force grows as the speed falls (the
    /// break-away velocity `v_b` of (5)); step-size control resolves motion on this scale.
    pub velocity_scale: f64,
}

impl Stiction {
    /// Stiction on the velocity scale `velocity_scale` (m/s).
    pub fn new(velocity_scale: f64) -> Self {
        Self { velocity_scale }
    }
}

/// The forms of law the quasi-static (inertia-free) model solves exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum QuasiStaticForm {
    /// Linear drag `F = -(c_t v_T, c_n v_N)` (kg/s): the resistive connection.
    Viscous {
        /// Tangential coefficient (kg/s).
        c_t: f64,
        /// Normal coefficient (kg/s).
        c_n: f64,
    },
    /// The Coulomb box law (4) `F = -m g (mu_t sgn v_T, mu_n sgn v_N)`: dissipation minimisation.
    CoulombBox {
        /// Tangential coefficient (-).
        mu_t: f64,
        /// Normal coefficient (-).
        mu_n: f64,
    },
}

/// A resistive environment law of one link: the force at the link's centre from the centre's
/// velocity in the link frame.
///
/// Conventions (the crate's): velocity `v = (v_T, v_N)` (m/s) along the link's tangent and
/// normal, force `(F_T, F_N)` (N) on the link, no torque about the centre. A law must dissipate
/// (`F . v <= 0`) and be single-valued once regularised: where the exact law is set-valued
/// (Coulomb-type laws at `v = 0`) it uses [`LawContext::regularization`] (see
/// [`Regularization`]). Coupled laws (the force along `t` depending on `v_N`) are allowed: the
/// Jacobian is a full 2 x 2 matrix.
///
/// Only [`force_and_jacobian`](Self::force_and_jacobian) is required; every other method has a
/// default that says "nothing special" (single-valued at rest, no stiction, not usable by the
/// quasi-static model). Evaluation must not allocate: it is on the simulator's hot path.
///
/// # Example: a law of one's own
/// ```
/// use nalgebra::{Matrix2, Vector2};
/// use resistive_friction::{FrictionLaw, LawContext, Regularization};
///
/// /// Quadratic drag, `F = -k |v| v` (k in kg/m).
/// #[derive(Debug)]
/// struct Quadratic { k: f64 }
///
/// impl FrictionLaw for Quadratic {
///     fn force_and_jacobian(&self, v: &Vector2<f64>, _: &LawContext<'_>) -> (Vector2<f64>, Matrix2<f64>) {
///         let s = v.norm();
///         // d(|v| v)/dv = |v| I + v v^T / |v|
///         let j = if s > 0.0 { Matrix2::identity() * s + v * v.transpose() / s } else { Matrix2::zeros() };
///         (-self.k * s * v, -self.k * j)
///     }
/// }
///
/// let reg = Regularization::default();
/// let ctx = LawContext::new(0.033 * 9.81, 0.033, &reg);
/// let f = Quadratic { k: 2.0 }.force(&Vector2::new(0.1, 0.0), &ctx);
/// approx::assert_relative_eq!(f.x, -0.02, max_relative = 1e-12);
/// ```
pub trait FrictionLaw: fmt::Debug + Send + Sync {
    /// The force `(F_T, F_N)` (N) at link-frame velocity `v` (m/s) and its Jacobian `dF/dv`
    /// (N s/m, 2 x 2, row = force component, column = velocity component).
    fn force_and_jacobian(
        &self,
        v: &Vector2<f64>,
        ctx: &LawContext<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>);

    /// The force only (default: the first part of
    /// [`force_and_jacobian`](Self::force_and_jacobian)).
    fn force(&self, v: &Vector2<f64>, ctx: &LawContext<'_>) -> Vector2<f64> {
        self.force_and_jacobian(v, ctx).0
    }

    /// As [`force_and_jacobian`](Self::force_and_jacobian), with the law's velocity-weakening
    /// (stiction) part evaluated at the lagged velocity `v_lag` (m/s) instead of at `v`: a
    /// semi-implicit form for integrators that keep the solve of each step monotone. The
    /// Jacobian is with respect to `v` only. Default: the unlagged law (a law without velocity
    /// weakening needs nothing else).
    fn force_and_jacobian_lagged(
        &self,
        v: &Vector2<f64>,
        v_lag: &Vector2<f64>,
        ctx: &LawContext<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        let _ = v_lag;
        self.force_and_jacobian(v, ctx)
    }

    /// The exact (unregularised) force (N) at `v`, `None` where the law is set-valued there
    /// (default: `None` if the law [is set-valued at rest](Self::is_set_valued_at_rest) and
    /// `v = 0`, else the regularised force, which a single-valued law equals).
    fn exact_force(&self, v: &Vector2<f64>, ctx: &LawContext<'_>) -> Option<Vector2<f64>> {
        if self.is_set_valued_at_rest() && v.x == 0.0 && v.y == 0.0 {
            None
        } else {
            Some(self.force(v, ctx))
        }
    }

    /// The set of forces the law can supply at rest, for a link of weight `weight` (N)
    /// (default: only zero, a single-valued law).
    fn rest_bounds(&self, weight: f64) -> RestForceSet {
        let _ = weight;
        RestForceSet::Box {
            tangential: (0.0, 0.0),
            normal: (0.0, 0.0),
        }
    }

    /// Whether the law is set-valued at zero velocity (a Coulomb-type part), so that its
    /// regularisation matters (default: false).
    fn is_set_valued_at_rest(&self) -> bool {
        false
    }

    /// The law's velocity-weakening part, if any (default: none).
    fn stiction(&self) -> Option<Stiction> {
        None
    }

    /// The form in which the quasi-static model can solve the law exactly, if any (default:
    /// none; the quasi-static model then refuses the law).
    fn quasi_static_form(&self) -> Option<QuasiStaticForm> {
        None
    }

    /// The law as one of the shipped [`ContactLaw`]s, if it is one (for display and
    /// serialisation; default: none).
    fn as_contact_law(&self) -> Option<&ContactLaw> {
        None
    }

    /// Checks the law's parameters (default: nothing to check).
    ///
    /// # Errors
    /// A [`FrictionError`] naming the bad parameter and what is allowed.
    fn validate(&self) -> Result<(), FrictionError> {
        Ok(())
    }
}
