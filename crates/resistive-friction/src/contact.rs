//! Per-link laws (two directions) and the link environment that binds a law to a link's weight.

use std::sync::Arc;

use nalgebra::{Matrix2, Vector2};

use crate::STANDARD_GRAVITY;
use crate::directional::{DirectionalLaw, GeneralLaw, Rates};
use crate::error::{Direction, FrictionError, Parameter, Requirement, check};
use crate::law::{FrictionLaw, LawContext, QuasiStaticForm, Stiction};
use crate::regularization::Regularization;

/// The force law of one link, in the link frame (tangent `t`, normal `n`).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector2;
/// use resistive_friction::{ContactLaw, LinkEnvironment, Regularization};
/// let reg = Regularization::default();
/// let v = Vector2::new(0.01, 0.01); // diagonal motion, m/s
/// let weight = 1.0 * 9.81;
/// let boxed = LinkEnvironment::new(ContactLaw::coulomb_box(0.5, 0.5).unwrap(), 1.0).unwrap();
/// let circle = LinkEnvironment::new(ContactLaw::friction_circle(0.5).unwrap(), 1.0).unwrap();
/// // Box law (4): each component saturates on its own, |F| = sqrt(2) mu m g.
/// assert_relative_eq!(boxed.force(&v, &reg).norm(), 2f64.sqrt() * 0.5 * weight, max_relative = 1e-14);
/// // Friction circle: |F| = mu m g in every direction.
/// assert_relative_eq!(circle.force(&v, &reg).norm(), 0.5 * weight, max_relative = 1e-14);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum ContactLaw {
    /// Independent laws per direction: `F_T = F_t(v_T)`, `F_N = F_n(v_N)`. Viscous (3) is
    /// `Viscous` in both, the Coulomb box law (4) is `Coulomb` in both, the general law (5)
    /// is `General` in both; any mix is allowed.
    Separable {
        /// Law along the tangent.
        tangential: DirectionalLaw,
        /// Law along the normal.
        normal: DirectionalLaw,
    },
    /// Isotropic Coulomb friction (friction circle / cone): `F = -mu m g v/|v|`.
    /// Unlike the box law (4) with `mu_T = mu_N`, its magnitude does not depend on direction.
    FrictionCircle {
        /// Coulomb coefficient (-, finite, >= 0).
        mu: f64,
    },
    /// The anisotropic Coulomb law of PyElastica and of Hu and Shelley's snake model,
    /// `F = -m g (mu_T u_T t + mu_N u_N n)` with `u = v/|v|` (for `mu_t = mu_n` it is the
    /// friction circle).
    Projected {
        /// Tangential coefficient (-, finite, >= 0).
        mu_t: f64,
        /// Normal coefficient (-, finite, >= 0).
        mu_n: f64,
    },
}

impl ContactLaw {
    /// Viscous law (3): `c_t`, `c_n` in kg/s.
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] for a non-finite or negative coefficient.
    pub fn viscous(c_t: f64, c_n: f64) -> Result<Self, FrictionError> {
        Self::separable(
            DirectionalLaw::Viscous { c: c_t },
            DirectionalLaw::Viscous { c: c_n },
        )
    }

    /// Coulomb box law (4), component-wise `sgn`.
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] for a non-finite or negative coefficient.
    pub fn coulomb_box(mu_t: f64, mu_n: f64) -> Result<Self, FrictionError> {
        Self::separable(
            DirectionalLaw::Coulomb { mu: mu_t },
            DirectionalLaw::Coulomb { mu: mu_n },
        )
    }

    /// Isotropic friction circle with coefficient `mu`.
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] for a non-finite or negative `mu`.
    pub fn friction_circle(mu: f64) -> Result<Self, FrictionError> {
        let law = Self::FrictionCircle { mu };
        law.validate()?;
        Ok(law)
    }

    /// Projected anisotropic Coulomb law (PyElastica, Hu-Shelley).
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] for a non-finite or negative coefficient.
    pub fn projected(mu_t: f64, mu_n: f64) -> Result<Self, FrictionError> {
        let law = Self::Projected { mu_t, mu_n };
        law.validate()?;
        Ok(law)
    }

    /// The general law (5) in both directions (16 parameters).
    ///
    /// # Errors
    /// As [`GeneralLaw::new`], with the direction named in the error.
    pub fn general(tangential: GeneralLaw, normal: GeneralLaw) -> Result<Self, FrictionError> {
        Self::separable(
            DirectionalLaw::General(tangential),
            DirectionalLaw::General(normal),
        )
    }

    /// Any mix of directional laws.
    ///
    /// # Errors
    /// As the directional laws' constructors, with the direction named in the error.
    pub fn separable(
        tangential: DirectionalLaw,
        normal: DirectionalLaw,
    ) -> Result<Self, FrictionError> {
        let law = Self::Separable { tangential, normal };
        law.validate()?;
        Ok(law)
    }

    /// Checks every parameter.
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] or [`FrictionError::StaticBelowDynamic`].
    pub fn validate(&self) -> Result<(), FrictionError> {
        match self {
            Self::Separable { tangential, normal } => {
                tangential.validate_at(Some(Direction::Tangential))?;
                normal.validate_at(Some(Direction::Normal))
            }
            Self::FrictionCircle { mu } => {
                check(Parameter::named("mu"), *mu, Requirement::NonNegative)
            }
            Self::Projected { mu_t, mu_n } => {
                check(Parameter::named("mu_t"), *mu_t, Requirement::NonNegative)?;
                check(Parameter::named("mu_n"), *mu_n, Requirement::NonNegative)
            }
        }
    }

    /// Whether the law is linear viscous (3) in both directions (`F = -diag(c_t, c_n) v`).
    pub fn is_viscous(&self) -> bool {
        self.viscous_coefficients().is_some()
    }

    /// `(c_t, c_n)` (kg/s) when the law is viscous (3) in both directions.
    pub fn viscous_coefficients(&self) -> Option<(f64, f64)> {
        match self {
            Self::Separable {
                tangential: DirectionalLaw::Viscous { c: c_t },
                normal: DirectionalLaw::Viscous { c: c_n },
            } => Some((*c_t, *c_n)),
            _ => None,
        }
    }

    /// `(mu_t, mu_n)` when the law is the pure Coulomb box law (4) (both directions
    /// [`DirectionalLaw::Coulomb`]; an equivalent [`GeneralLaw`] is not recognised).
    pub fn coulomb_box_coefficients(&self) -> Option<(f64, f64)> {
        match self {
            Self::Separable {
                tangential: DirectionalLaw::Coulomb { mu: mu_t },
                normal: DirectionalLaw::Coulomb { mu: mu_n },
            } => Some((*mu_t, *mu_n)),
            _ => None,
        }
    }
}

/// The set of forces (N, link frame) a law can supply to a link at rest (`v = 0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RestForceSet {
    /// A box: `F_T` in `tangential.0..=tangential.1`, `F_N` in `normal.0..=normal.1`
    /// (separable laws; see [`DirectionalLaw::rest_bounds`] for the sign convention).
    Box {
        /// `(lower, upper)` tangential force (N).
        tangential: (f64, f64),
        /// `(lower, upper)` normal force (N).
        normal: (f64, f64),
    },
    /// A centred filled ellipse `(F_T/a_t)^2 + (F_N/a_n)^2 <= 1` (friction circle: `a_t = a_n`;
    /// projected law: `a = mu m g` per direction).
    Ellipse {
        /// Tangential semi-axis (N, >= 0).
        semi_axis_t: f64,
        /// Normal semi-axis (N, >= 0).
        semi_axis_n: f64,
    },
}

impl RestForceSet {
    /// Whether force `f` (N) lies in the set, with absolute slack `tol` (N, >= 0).
    pub fn contains(&self, f: &Vector2<f64>, tol: f64) -> bool {
        match *self {
            Self::Box { tangential, normal } => {
                f.x >= tangential.0 - tol
                    && f.x <= tangential.1 + tol
                    && f.y >= normal.0 - tol
                    && f.y <= normal.1 + tol
            }
            Self::Ellipse {
                semi_axis_t,
                semi_axis_n,
            } => {
                let (a, b) = (semi_axis_t + tol, semi_axis_n + tol);
                if a == 0.0 || b == 0.0 {
                    return f.x.abs() <= a && f.y.abs() <= b;
                }
                (f.x / a).powi(2) + (f.y / b).powi(2) <= 1.0
            }
        }
    }
}

/// A [`ContactLaw`] with its Stribeck rates `(3/(2 v_b))^3` precomputed: the form in which
/// [`LinkEnvironment::new`] stores a shipped law (evaluating a bare [`ContactLaw`] through
/// [`FrictionLaw`] recomputes the rates at every call).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreparedContactLaw {
    law: ContactLaw,
    /// Stribeck rates (tangential, normal) of general laws.
    rates: [Rates; 2],
}

impl PreparedContactLaw {
    /// Checks `law` and precomputes its rates.
    ///
    /// # Errors
    /// Any error of [`ContactLaw::validate`].
    pub fn new(law: ContactLaw) -> Result<Self, FrictionError> {
        law.validate()?;
        Ok(Self::unchecked(law))
    }

    #[inline(always)]
    fn unchecked(law: ContactLaw) -> Self {
        let rates = match &law {
            ContactLaw::Separable { tangential, normal } => [tangential.rates(), normal.rates()],
            _ => [Rates::default(); 2],
        };
        Self { law, rates }
    }

    /// The law.
    #[inline]
    pub fn law(&self) -> &ContactLaw {
        &self.law
    }

    /// The law with its velocity-weakening level frozen at the lagged velocity `v_lag` (m/s,
    /// link frame) for a link of weight `weight` (N): what
    /// [`force_and_jacobian_lagged`](FrictionLaw::force_and_jacobian_lagged) evaluates at that
    /// `v_lag`, with the Stribeck level (and its `exp`) computed once instead of at every call.
    /// `None` for the friction circle and the projected law (they are not separable).
    #[inline]
    pub fn frozen_level(&self, v_lag: &Vector2<f64>, weight: f64) -> Option<FrozenLevelLaw> {
        let ContactLaw::Separable { tangential, normal } = &self.law else {
            return None;
        };
        let (lt, ct) = frozen_directional(tangential, v_lag.x, weight, &self.rates[0]);
        let (ln, cn) = frozen_directional(normal, v_lag.y, weight, &self.rates[1]);
        Some(FrozenLevelLaw {
            level: [lt, ln],
            viscous: [ct, cn],
        })
    }
}

/// A separable law with its velocity-weakening level frozen at a lagged velocity: per direction
/// `F = -sat(v/eps) level_s - c_s v` and `dF/dv = -sat'(v/eps) level_s - c_s`, the side `s`
/// (`v >= 0` or `v < 0`) chosen by the sign of `v`. Made by [`PreparedContactLaw::frozen_level`]
/// or [`LinkEnvironment::frozen_level`]; it gives the same numbers as
/// [`FrictionLaw::force_and_jacobian_lagged`] of the law it was made from, at the same `v_lag`
/// (the viscous law (3) has level 0, the Coulomb law (4) level `mu m g`, the general law (5)
/// `m g (mu + (sigma - mu) exp(-|3 v_lag/(2 v_b)|^3))`).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector2;
/// use resistive_friction::{LinkEnvironment, Preset, Regularization};
/// let link = LinkEnvironment::new(Preset::FineSandSingleBladeTransverse.contact_law(), 0.033).unwrap();
/// let reg = Regularization::default();
/// let (v, lag) = (Vector2::new(2e-3, -5e-4), Vector2::new(1e-3, -4e-4));
/// let frozen = link.frozen_level(&lag).unwrap();
/// let (f, slope) = frozen.force_and_slopes(&v, &reg);
/// let (g, j) = link.force_and_jacobian_lagged(&v, &lag, &reg);
/// assert_relative_eq!(f, g, max_relative = 1e-15);
/// assert_relative_eq!(slope.x, j[(0, 0)], max_relative = 1e-15);
/// assert_relative_eq!(slope.y, j[(1, 1)], max_relative = 1e-15);
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrozenLevelLaw {
    /// Coulomb-type level (N) per direction (tangential, normal), per side (`v >= 0`, `v < 0`).
    level: [[f64; 2]; 2],
    /// Viscous coefficient (kg/s), indexed as `level`.
    viscous: [[f64; 2]; 2],
}

impl FrozenLevelLaw {
    /// Whether the law is linear in `v` (no Coulomb-type level on any side: a viscous law).
    #[inline]
    pub fn is_linear(&self) -> bool {
        self.level == [[0.0; 2]; 2]
    }

    /// The Coulomb-type levels (N), `[tangential, normal]`, each `[v > 0, v < 0]`: the exact
    /// law's force on a sliding component is `-level[0]` for `v > 0` and `+level[1]` for
    /// `v < 0` (plus the viscous part), and at rest any force in `[-level[0], level[1]]` (for
    /// the general law (5) frozen at `v_lag = 0`, the rest bounds `(-sigma_+ m g, sigma_- m g)`).
    /// For solvers that treat the set-valued law exactly instead of through the band.
    #[inline]
    pub fn levels(&self) -> [[f64; 2]; 2] {
        self.level
    }

    /// The viscous coefficients (kg/s), indexed as [`levels`](Self::levels).
    #[inline]
    pub fn viscous_coefficients(&self) -> [[f64; 2]; 2] {
        self.viscous
    }

    /// The force `(F_T, F_N)` (N) at link-frame velocity `v` (m/s) and the diagonal of its
    /// Jacobian, `(dF_T/dv_T, dF_N/dv_N)` (N s/m; the law is separable, so the rest is 0).
    #[inline(always)]
    pub fn force_and_slopes(
        &self,
        v: &Vector2<f64>,
        reg: &Regularization,
    ) -> (Vector2<f64>, Vector2<f64>) {
        let (ft, dt) = frozen_eval(&self.level[0], &self.viscous[0], v.x, reg);
        let (fn_, dn) = frozen_eval(&self.level[1], &self.viscous[1], v.y, reg);
        (Vector2::new(ft, fn_), Vector2::new(dt, dn))
    }
}

/// `(level, c)` per side `[v >= 0, v < 0]` of one direction at lagged velocity `v_lag`.
#[inline(always)]
fn frozen_directional(law: &DirectionalLaw, v_lag: f64, w: f64, k: &Rates) -> ([f64; 2], [f64; 2]) {
    match law {
        DirectionalLaw::Viscous { c } => ([0.0; 2], [*c; 2]),
        DirectionalLaw::Coulomb { mu } => ([mu * w; 2], [0.0; 2]),
        DirectionalLaw::General(g) => {
            let level = |p: &crate::StribeckParams, rate: f64| {
                let a = v_lag.abs();
                let x = rate * a * a * a;
                let e = if x < crate::STRIBECK_EXP_CUTOFF {
                    (-x).exp()
                } else {
                    0.0
                };
                w * (p.mu + (p.sigma - p.mu) * e)
            };
            let positive = level(&g.positive, k.positive);
            let negative = if k.symmetric {
                positive
            } else {
                level(&g.negative, k.negative)
            };
            ([positive, negative], [g.positive.c, g.negative.c])
        }
    }
}

/// One direction of a [`FrozenLevelLaw`].
#[inline(always)]
fn frozen_eval(level: &[f64; 2], c: &[f64; 2], v: f64, reg: &Regularization) -> (f64, f64) {
    let side = usize::from(v < 0.0);
    let (level, c) = (level[side], c[side]);
    let (s, ds) = reg.sat_and_derivative(v);
    (-s * level - c * v, -ds * level - c)
}

/// One direction of a separable law with its velocity-weakening level taken at `v_lag`: `F =
/// -sat(v/eps) W level(v_lag) - c v`, the side chosen by the sign of `v`.
#[inline(always)]
fn lagged_directional(
    law: &DirectionalLaw,
    v: f64,
    v_lag: f64,
    w: f64,
    reg: &Regularization,
    k: &Rates,
) -> (f64, f64) {
    match law {
        DirectionalLaw::General(g) => {
            let (p, rate) = if v < 0.0 {
                (&g.negative, k.negative)
            } else {
                (&g.positive, k.positive)
            };
            let a = v_lag.abs();
            let x = rate * a * a * a;
            let e = if x < crate::STRIBECK_EXP_CUTOFF {
                (-x).exp()
            } else {
                0.0
            };
            let level = w * (p.mu + (p.sigma - p.mu) * e);
            let (s, ds) = reg.sat_and_derivative(v);
            (-s * level - p.c * v, -ds * level - p.c)
        }
        other => other.force_and_derivative_with(v, w, reg, k),
    }
}

impl FrictionLaw for PreparedContactLaw {
    /// Separable laws: each component by [`DirectionalLaw::force_and_derivative`] (diagonal
    /// Jacobian). Friction circle: `-m g mu sat(|v|/eps) v/|v|`, i.e. `-(m g mu/eps) v` for
    /// `|v| < eps`. Projected law: `-m g sat(|v|/eps) (mu_T u_T, mu_N u_N)`, `u = v/|v|`. For
    /// the circle and projected laws outside the band the Jacobian is `-m g diag(mu) (I - u
    /// u^T)/|v|`; inside it is `-(m g/eps) diag(mu)`.
    #[inline]
    fn force_and_jacobian(
        &self,
        v: &Vector2<f64>,
        ctx: &LawContext<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        let w = ctx.weight;
        let reg = ctx.regularization;
        let (mu_t, mu_n) = match &self.law {
            ContactLaw::Separable { tangential, normal } => {
                let (ft, dt) = tangential.force_and_derivative_with(v.x, w, reg, &self.rates[0]);
                let (fn_, dn) = normal.force_and_derivative_with(v.y, w, reg, &self.rates[1]);
                return (Vector2::new(ft, fn_), Matrix2::new(dt, 0.0, 0.0, dn));
            }
            ContactLaw::FrictionCircle { mu } => (*mu, *mu),
            ContactLaw::Projected { mu_t, mu_n } => (*mu_t, *mu_n),
        };
        radial_force_and_jacobian(v, mu_t, mu_n, w, reg)
    }

    #[inline]
    fn force(&self, v: &Vector2<f64>, ctx: &LawContext<'_>) -> Vector2<f64> {
        let w = ctx.weight;
        let reg = ctx.regularization;
        match &self.law {
            ContactLaw::Separable { tangential, normal } => Vector2::new(
                tangential.force_with(v.x, w, reg, &self.rates[0]),
                normal.force_with(v.y, w, reg, &self.rates[1]),
            ),
            ContactLaw::FrictionCircle { mu } => {
                -(w * radial_gain(v, reg)) * Vector2::new(*mu * v.x, *mu * v.y)
            }
            ContactLaw::Projected { mu_t, mu_n } => {
                -(w * radial_gain(v, reg)) * Vector2::new(*mu_t * v.x, *mu_n * v.y)
            }
        }
    }

    /// Separable laws: the general law's velocity-weakening level `mu + (sigma - mu) exp(-|3
    /// v_lag/(2 v_b)|^3)` is taken at `v_lag` (per component), the sign and the viscous term at
    /// `v`; the other directional laws and the circle and projected laws are not lagged.
    #[inline]
    fn force_and_jacobian_lagged(
        &self,
        v: &Vector2<f64>,
        v_lag: &Vector2<f64>,
        ctx: &LawContext<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        match &self.law {
            ContactLaw::Separable { tangential, normal } => {
                let w = ctx.weight;
                let reg = ctx.regularization;
                let (ft, dt) = lagged_directional(tangential, v.x, v_lag.x, w, reg, &self.rates[0]);
                let (fn_, dn) = lagged_directional(normal, v.y, v_lag.y, w, reg, &self.rates[1]);
                (Vector2::new(ft, fn_), Matrix2::new(dt, 0.0, 0.0, dn))
            }
            _ => self.force_and_jacobian(v, ctx),
        }
    }

    fn exact_force(&self, v: &Vector2<f64>, ctx: &LawContext<'_>) -> Option<Vector2<f64>> {
        let w = ctx.weight;
        match &self.law {
            ContactLaw::Separable { tangential, normal } => Some(Vector2::new(
                tangential.exact_force(v.x, w)?,
                normal.exact_force(v.y, w)?,
            )),
            ContactLaw::FrictionCircle { mu } => projected_exact(v, *mu, *mu, w),
            ContactLaw::Projected { mu_t, mu_n } => projected_exact(v, *mu_t, *mu_n, w),
        }
    }

    fn rest_bounds(&self, weight: f64) -> RestForceSet {
        let w = weight;
        match &self.law {
            ContactLaw::Separable { tangential, normal } => RestForceSet::Box {
                tangential: tangential.rest_bounds(w),
                normal: normal.rest_bounds(w),
            },
            ContactLaw::FrictionCircle { mu } => RestForceSet::Ellipse {
                semi_axis_t: mu * w,
                semi_axis_n: mu * w,
            },
            ContactLaw::Projected { mu_t, mu_n } => RestForceSet::Ellipse {
                semi_axis_t: mu_t * w,
                semi_axis_n: mu_n * w,
            },
        }
    }

    fn is_set_valued_at_rest(&self) -> bool {
        match &self.law {
            ContactLaw::Separable { tangential, normal } => {
                tangential.is_set_valued_at_rest() || normal.is_set_valued_at_rest()
            }
            ContactLaw::FrictionCircle { mu } => *mu > 0.0,
            ContactLaw::Projected { mu_t, mu_n } => *mu_t > 0.0 || *mu_n > 0.0,
        }
    }

    /// The smallest break-away velocity `v_b` among the general law's sides with `sigma > mu`.
    fn stiction(&self) -> Option<Stiction> {
        let ContactLaw::Separable { tangential, normal } = &self.law else {
            return None;
        };
        let mut scale: Option<f64> = None;
        for d in [tangential, normal] {
            if let DirectionalLaw::General(g) = d {
                for side in [&g.positive, &g.negative] {
                    if side.sigma > side.mu {
                        scale = Some(scale.map_or(side.v_b, |s| s.min(side.v_b)));
                    }
                }
            }
        }
        scale.map(Stiction::new)
    }

    fn quasi_static_form(&self) -> Option<QuasiStaticForm> {
        if let Some((c_t, c_n)) = self.law.viscous_coefficients() {
            return Some(QuasiStaticForm::Viscous { c_t, c_n });
        }
        self.law
            .coulomb_box_coefficients()
            .map(|(mu_t, mu_n)| QuasiStaticForm::CoulombBox { mu_t, mu_n })
    }

    fn as_contact_law(&self) -> Option<&ContactLaw> {
        Some(&self.law)
    }

    fn validate(&self) -> Result<(), FrictionError> {
        self.law.validate()
    }
}

/// A bare [`ContactLaw`] through the trait: as [`PreparedContactLaw`], with the Stribeck rates
/// recomputed at each call (store a [`PreparedContactLaw`], as [`LinkEnvironment`] does, on a
/// hot path).
impl FrictionLaw for ContactLaw {
    #[inline]
    fn force_and_jacobian(
        &self,
        v: &Vector2<f64>,
        ctx: &LawContext<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        PreparedContactLaw::unchecked(*self).force_and_jacobian(v, ctx)
    }
    #[inline]
    fn force(&self, v: &Vector2<f64>, ctx: &LawContext<'_>) -> Vector2<f64> {
        PreparedContactLaw::unchecked(*self).force(v, ctx)
    }
    fn force_and_jacobian_lagged(
        &self,
        v: &Vector2<f64>,
        v_lag: &Vector2<f64>,
        ctx: &LawContext<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        PreparedContactLaw::unchecked(*self).force_and_jacobian_lagged(v, v_lag, ctx)
    }
    fn exact_force(&self, v: &Vector2<f64>, ctx: &LawContext<'_>) -> Option<Vector2<f64>> {
        PreparedContactLaw::unchecked(*self).exact_force(v, ctx)
    }
    fn rest_bounds(&self, weight: f64) -> RestForceSet {
        PreparedContactLaw::unchecked(*self).rest_bounds(weight)
    }
    fn is_set_valued_at_rest(&self) -> bool {
        PreparedContactLaw::unchecked(*self).is_set_valued_at_rest()
    }
    fn stiction(&self) -> Option<Stiction> {
        PreparedContactLaw::unchecked(*self).stiction()
    }
    fn quasi_static_form(&self) -> Option<QuasiStaticForm> {
        PreparedContactLaw::unchecked(*self).quasi_static_form()
    }
    fn as_contact_law(&self) -> Option<&ContactLaw> {
        Some(self)
    }
    fn validate(&self) -> Result<(), FrictionError> {
        ContactLaw::validate(self)
    }
}

/// A friction law bound to one link's mass and gravity: the object the dynamics asks "what
/// force does this link feel at this velocity?".
///
/// Velocities are the link's CoM velocity in the link frame, `v = (v_T, v_N)` (m/s); forces
/// are `(F_T, F_N)` (N), applied at the CoM with no torque. The law is any [`FrictionLaw`],
/// shared behind an `Arc` (cheap to clone); a shipped [`ContactLaw`] is stored as a
/// [`PreparedContactLaw`], and one bound by [`new`](Self::new) or
/// [`with_gravity`](Self::with_gravity) is also kept by value and evaluated without the `dyn`
/// call (the same numbers, inlined). The weight `m g` is precomputed; evaluation allocates nothing and
/// cannot fail.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector2;
/// use resistive_friction::{LinkEnvironment, Preset, Regularization};
/// let link = LinkEnvironment::new(Preset::FineSandSingleBladeTransverse.contact_law(), 0.033).unwrap();
/// let f = link.force(&Vector2::new(0.01, -0.01), &Regularization::default());
/// // 10 mm/s is ten break-away velocities: pure Coulomb with mu_T = 0.88, mu_N = 0.73.
/// assert_relative_eq!(f.x, -0.88 * 0.033 * 9.81, max_relative = 1e-12);
/// assert_relative_eq!(f.y, 0.73 * 0.033 * 9.81, max_relative = 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct LinkEnvironment {
    law: Arc<dyn FrictionLaw>,
    /// The shipped law when the link was bound to one ([`new`](Self::new),
    /// [`with_gravity`](Self::with_gravity)): evaluated by static dispatch (inlined), not
    /// through the `dyn` call. The same law (the same allocation) as `law`; behind a pointer
    /// so that the link stays small to move.
    prepared: Option<Arc<PreparedContactLaw>>,
    mass: f64,
    gravity: f64,
    weight: f64,
}

impl LinkEnvironment {
    /// Binds `law` to a link of mass `mass_kg` (kg, finite, > 0) under
    /// [`STANDARD_GRAVITY`].
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] (`"mass"`) or any error of [`ContactLaw::validate`].
    pub fn new(law: ContactLaw, mass_kg: f64) -> Result<Self, FrictionError> {
        Self::with_gravity(law, mass_kg, STANDARD_GRAVITY)
    }

    /// As [`new`](Self::new) with gravity `g` (m/s^2, finite, > 0).
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] (`"mass"`, `"gravity"`, or `"weight"` if `m g`
    /// overflows) or any error of [`ContactLaw::validate`].
    pub fn with_gravity(law: ContactLaw, mass_kg: f64, g: f64) -> Result<Self, FrictionError> {
        law.validate()?;
        let prepared = Arc::new(PreparedContactLaw::unchecked(law));
        let mut link = Self::with_law(prepared.clone(), mass_kg, g)?;
        link.prepared = Some(prepared);
        Ok(link)
    }

    /// Binds any [`FrictionLaw`] (a user's own law) to a link of mass `mass_kg` (kg, finite,
    /// > 0) under gravity `g` (m/s^2, finite, > 0; [`STANDARD_GRAVITY`] is the workspace's).
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] (`"mass"`, `"gravity"`, `"weight"`) or any error of
    /// the law's [`FrictionLaw::validate`].
    pub fn with_law(
        law: Arc<dyn FrictionLaw>,
        mass_kg: f64,
        g: f64,
    ) -> Result<Self, FrictionError> {
        check(Parameter::named("mass"), mass_kg, Requirement::Positive)?;
        check(Parameter::named("gravity"), g, Requirement::Positive)?;
        let weight = mass_kg * g;
        check(Parameter::named("weight"), weight, Requirement::Positive)?;
        law.validate()?;
        Ok(Self {
            law,
            prepared: None,
            mass: mass_kg,
            gravity: g,
            weight,
        })
    }

    /// The link's law.
    #[inline]
    pub fn law(&self) -> &dyn FrictionLaw {
        &*self.law
    }

    /// The link's law, shared.
    #[inline]
    pub fn shared_law(&self) -> &Arc<dyn FrictionLaw> {
        &self.law
    }

    /// The link's law as a shipped [`ContactLaw`], if it is one.
    #[inline]
    pub fn contact_law(&self) -> Option<&ContactLaw> {
        self.law.as_contact_law()
    }

    /// The link's mass (kg).
    #[inline]
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Gravity (m/s^2).
    #[inline]
    pub fn gravity(&self) -> f64 {
        self.gravity
    }

    /// The weight `m g` (N).
    #[inline]
    pub fn weight(&self) -> f64 {
        self.weight
    }

    /// The context the law is evaluated in: this link's weight and mass and `reg`.
    #[inline]
    pub fn context<'a>(&self, reg: &'a Regularization) -> LawContext<'a> {
        LawContext::new(self.weight, self.mass, reg)
    }

    /// Regularised force `(F_T, F_N)` (N) at link-frame velocity `v = (v_T, v_N)` (m/s)
    /// (see [`PreparedContactLaw`]'s [`FrictionLaw::force_and_jacobian`] for the shipped laws).
    #[inline]
    pub fn force(&self, v: &Vector2<f64>, reg: &Regularization) -> Vector2<f64> {
        self.law.force(v, &self.context(reg))
    }

    /// Regularised force (N) and its Jacobian `dF/dv` (N s/m, 2x2; diagonal for separable
    /// laws).
    #[inline]
    pub fn force_and_jacobian(
        &self,
        v: &Vector2<f64>,
        reg: &Regularization,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        match &self.prepared {
            Some(p) => p.force_and_jacobian(v, &self.context(reg)),
            None => self.law.force_and_jacobian(v, &self.context(reg)),
        }
    }

    /// As [`force_and_jacobian`](Self::force_and_jacobian) with the law's velocity-weakening
    /// part taken at `v_lag` (see [`FrictionLaw::force_and_jacobian_lagged`]).
    #[inline]
    pub fn force_and_jacobian_lagged(
        &self,
        v: &Vector2<f64>,
        v_lag: &Vector2<f64>,
        reg: &Regularization,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        match &self.prepared {
            Some(p) => p.force_and_jacobian_lagged(v, v_lag, &self.context(reg)),
            None => self
                .law
                .force_and_jacobian_lagged(v, v_lag, &self.context(reg)),
        }
    }

    /// The link's law with its velocity-weakening level frozen at `v_lag` (m/s, link frame):
    /// the same numbers as [`force_and_jacobian_lagged`](Self::force_and_jacobian_lagged) at
    /// that `v_lag`, with the level computed once, for an implicit solver that evaluates the
    /// law many times at one lag. `None` unless the link was bound to a separable shipped
    /// [`ContactLaw`] by [`new`](Self::new) or [`with_gravity`](Self::with_gravity) (a law
    /// given as a trait object is not looked into).
    #[inline]
    pub fn frozen_level(&self, v_lag: &Vector2<f64>) -> Option<FrozenLevelLaw> {
        self.prepared
            .as_ref()
            .and_then(|p| p.frozen_level(v_lag, self.weight))
    }

    /// The exact (unregularised) force (N); `None` where the law is set-valued: a
    /// Coulomb-type component with non-zero coefficient at exactly zero velocity (separable
    /// laws), or `v = 0` for the circle and projected laws.
    #[inline]
    pub fn exact_force(&self, v: &Vector2<f64>) -> Option<Vector2<f64>> {
        let reg = Regularization::default();
        self.law.exact_force(v, &self.context(&reg))
    }

    /// The set of forces the law can supply at `v = 0` (N).
    pub fn rest_bounds(&self) -> RestForceSet {
        self.law.rest_bounds(self.weight)
    }
}

/// Force and Jacobian of the circle (`mu_t = mu_n`) and projected laws.
#[inline(always)]
fn radial_force_and_jacobian(
    v: &Vector2<f64>,
    mu_t: f64,
    mu_n: f64,
    w: f64,
    reg: &Regularization,
) -> (Vector2<f64>, Matrix2<f64>) {
    let r = v.x.hypot(v.y);
    let eps = reg.velocity_scale();
    // F = -w D g(r) v with D = diag(mu), g = 1/eps (r < eps) or 1/r (r >= eps).
    let (gain, dgain_over_r) = if r < eps {
        (reg.inv_velocity_scale(), 0.0)
    } else {
        let g = 1.0 / r;
        (g, -g * g * g) // d(1/r)/dv = -v/r^3
    };
    let f = Vector2::new(-w * gain * mu_t * v.x, -w * gain * mu_n * v.y);
    // J = -w D (g I + (dg/dr / r) v v^T).
    let m = Matrix2::new(
        gain + dgain_over_r * v.x * v.x,
        dgain_over_r * v.x * v.y,
        dgain_over_r * v.y * v.x,
        gain + dgain_over_r * v.y * v.y,
    );
    let j = Matrix2::new(
        -w * mu_t * m[(0, 0)],
        -w * mu_t * m[(0, 1)],
        -w * mu_n * m[(1, 0)],
        -w * mu_n * m[(1, 1)],
    );
    (f, j)
}

/// `sat(|v|/eps)/|v|`: `1/eps` inside the band, `1/|v|` outside.
#[inline(always)]
fn radial_gain(v: &Vector2<f64>, reg: &Regularization) -> f64 {
    let r = v.x.hypot(v.y);
    if r < reg.velocity_scale() {
        reg.inv_velocity_scale()
    } else {
        1.0 / r
    }
}

#[inline(always)]
fn projected_exact(v: &Vector2<f64>, mu_t: f64, mu_n: f64, w: f64) -> Option<Vector2<f64>> {
    let r = v.x.hypot(v.y);
    if r == 0.0 {
        return if mu_t == 0.0 && mu_n == 0.0 {
            Some(Vector2::zeros())
        } else {
            None
        };
    }
    Some(Vector2::new(-w * mu_t * v.x / r, -w * mu_n * v.y / r))
}

/// Forces on a whole chain: `out[i] = links[i].force(&velocities[i], reg)`.
///
/// `links`, `velocities` (link-frame CoM velocities, m/s) and `out` (N) must have equal lengths.
///
/// # Errors
/// [`FrictionError::LengthMismatch`] when the lengths differ (nothing is written then).
pub fn chain_forces(
    links: &[LinkEnvironment],
    velocities: &[Vector2<f64>],
    reg: &Regularization,
    out: &mut [Vector2<f64>],
) -> Result<(), FrictionError> {
    if links.len() != velocities.len() || links.len() != out.len() {
        return Err(FrictionError::LengthMismatch {
            links: links.len(),
            velocities: velocities.len(),
            out: out.len(),
        });
    }
    for ((link, v), f) in links.iter().zip(velocities).zip(out.iter_mut()) {
        *f = link.force(v, reg);
    }
    Ok(())
}
