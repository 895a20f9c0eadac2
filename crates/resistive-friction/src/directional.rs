//! One-direction force laws `F(v)`: viscous (3), Coulomb (4) and the general law (5).

use crate::error::{Direction, FrictionError, Parameter, Requirement, Side, check};
use crate::regularization::Regularization;

/// Above this value of `x = |3 v / (2 v_b)|^3` the Stribeck factor `exp(-x)` is exactly `0.0`
/// in `f64` (the smallest subnormal is `exp(-744.4)`, and `exp(-x)` rounds to zero beyond
/// about 745.13), so the laws skip the `exp` call: the result is bit-for-bit identical.
///
/// The force evaluations ([`DirectionalLaw::force`], [`LinkEnvironment::force`](crate::LinkEnvironment::force))
/// also skip it earlier, once `mu (x - 54 ln 2) > sigma - mu`: the Stribeck term is then below
/// half an ulp of `mu`, so `mu + (sigma - mu) exp(-x)` rounds to `mu` and the result is again
/// bit-for-bit the same (for the fine-sand law this happens above about 2.2 v_b). The
/// derivative evaluations use only this underflow cutoff, since there the Stribeck slope is
/// the only term of its size.
pub const STRIBECK_EXP_CUTOFF: f64 = 746.0;

/// One side's parameters of the general law (5): `F(v) = -sgn(v) m g (mu + (c/(m g))|v| +
/// (sigma - mu) exp(-|3v/(2 v_b)|^3))`.
///
/// Fields are public so that tables can be written and refitted; a value built by hand is
/// checked by [`validate`](Self::validate), which every constructor and
/// [`LinkEnvironment::new`](crate::LinkEnvironment::new) call.
///
/// # Example
/// ```
/// use resistive_friction::StribeckParams;
/// // The paper's fine-sand tangential parameters (single blade, mounted transversely).
/// let p = StribeckParams::new(0.88, 1.18, 0.0, 1e-3).unwrap();
/// assert_eq!(p.sigma, 1.18);
/// assert!(StribeckParams::new(0.88, 0.5, 0.0, 1e-3).is_err()); // sigma < mu
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StribeckParams {
    /// Dynamic (Coulomb) coefficient mu (dimensionless, finite, >= 0).
    pub mu: f64,
    /// Static (break-away) coefficient sigma (dimensionless, finite, >= mu).
    pub sigma: f64,
    /// Viscous coefficient c (kg/s, finite, >= 0).
    pub c: f64,
    /// Break-away (Stribeck) velocity v_b (m/s, finite, > 0).
    pub v_b: f64,
}

impl StribeckParams {
    /// Validated parameters: `mu` (-), `sigma` (-), `c` (kg/s), `v_b` (m/s).
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] for a non-finite or negative coefficient or a
    /// non-positive `v_b`; [`FrictionError::StaticBelowDynamic`] when `sigma < mu`.
    pub fn new(mu: f64, sigma: f64, c: f64, v_b: f64) -> Result<Self, FrictionError> {
        let p = Self { mu, sigma, c, v_b };
        p.validate()?;
        Ok(p)
    }

    /// A pure Coulomb set (`sigma = mu`, `c = 0`); `v_b` is then irrelevant and set to 1 mm/s.
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] when `mu` is non-finite or negative.
    pub fn coulomb(mu: f64) -> Result<Self, FrictionError> {
        Self::new(mu, mu, 0.0, 1e-3)
    }

    /// Checks the requirements listed at each field.
    ///
    /// `sigma >= mu` is this crate's choice: it keeps sigma the break-away peak that the
    /// Stribeck term decays from, which is what (5) and Fig. 3 describe. Dissipation would hold
    /// for any `sigma >= 0`; a force that rises with speed is the job of `c`.
    ///
    /// # Errors
    /// As [`StribeckParams::new`].
    pub fn validate(&self) -> Result<(), FrictionError> {
        self.validate_at(None, None)
    }

    pub(crate) fn validate_at(
        &self,
        direction: Option<Direction>,
        side: Option<Side>,
    ) -> Result<(), FrictionError> {
        let p = |name| Parameter {
            name,
            direction,
            side,
        };
        check(p("mu"), self.mu, Requirement::NonNegative)?;
        check(p("sigma"), self.sigma, Requirement::NonNegative)?;
        check(p("c"), self.c, Requirement::NonNegative)?;
        check(p("v_b"), self.v_b, Requirement::Positive)?;
        check(p("v_b"), self.stribeck_rate(), Requirement::Positive)?;
        if self.sigma < self.mu {
            return Err(FrictionError::StaticBelowDynamic {
                direction,
                side: side.unwrap_or(Side::Positive),
                sigma: self.sigma,
                mu: self.mu,
            });
        }
        Ok(())
    }

    /// `k = (3 / (2 v_b))^3` (s^3/m^3), so that the Stribeck factor is `exp(-k |v|^3)`.
    #[inline]
    pub fn stribeck_rate(&self) -> f64 {
        let a = 1.5 / self.v_b;
        a * a * a
    }

    /// The force magnitude over the weight at speed `|v|` (exact law, `v != 0`):
    /// `mu + c|v|/(m g) + (sigma - mu) exp(-|3v/(2 v_b)|^3)`, for weight `weight_n` (N, > 0).
    pub fn force_ratio(&self, speed_m_per_s: f64, weight_n: f64) -> f64 {
        let s = speed_m_per_s.abs();
        self.c * s / weight_n + stribeck_level(self, self.stribeck_rate(), s)
    }
}

/// Precomputed Stribeck rates `k = (3/(2 v_b))^3` (s^3/m^3) of the two sides of a law.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Rates {
    pub(crate) positive: f64,
    pub(crate) negative: f64,
    /// The two sides are the same law (parameters and rates equal), so one side's Stribeck
    /// level serves both.
    pub(crate) symmetric: bool,
}

/// `exp(-k|v|^3)`, skipping `exp` past [`STRIBECK_EXP_CUTOFF`] (where it is exactly 0).
#[inline(always)]
fn stribeck_factor(k: f64, abs_v: f64) -> f64 {
    let x = k * abs_v * abs_v * abs_v;
    if x < STRIBECK_EXP_CUTOFF {
        (-x).exp()
    } else {
        0.0
    }
}

/// `54 ln 2`: with `x > 54 ln 2 + 1 + ln((sigma - mu)/mu)` the Stribeck term
/// `(sigma - mu) exp(-x)` is below `mu 2^-54 / e`, i.e. below half an ulp of `mu`, so
/// `mu + (sigma - mu) exp(-x)` rounds to `mu` exactly. Since `ln r <= r - 1`, the cheap test
/// `mu (x - 54 ln 2) > sigma - mu` implies it.
const HALF_ULP_EXPONENT: f64 = 54.0 * core::f64::consts::LN_2;

/// `mu + (sigma - mu) exp(-k|v|^3)` (dimensionless). Skips `exp` when the result is provably
/// `mu` to the last bit (see [`HALF_ULP_EXPONENT`]) or when `exp` underflows: bit-for-bit the
/// same value as evaluating the formula with `exp` every time.
#[inline(always)]
fn stribeck_level(p: &StribeckParams, k: f64, abs_v: f64) -> f64 {
    let x = k * abs_v * abs_v * abs_v;
    let dmu = p.sigma - p.mu;
    if x >= STRIBECK_EXP_CUTOFF || p.mu * (x - HALF_ULP_EXPONENT) > dmu {
        p.mu + dmu * 0.0
    } else {
        p.mu + dmu * (-x).exp()
    }
}

/// Force of one side of (5) with `sgn` replaced by `s` (exact sign or saturation).
#[inline(always)]
fn general_force(p: &StribeckParams, k: f64, v: f64, s: f64, w: f64) -> f64 {
    -s * w * stribeck_level(p, k, v.abs()) - p.c * v
}

/// Force and derivative of one side of (5), given `s` and `ds/dv`.
#[inline(always)]
fn general_force_and_derivative(
    p: &StribeckParams,
    k: f64,
    v: f64,
    s: f64,
    ds: f64,
    w: f64,
) -> (f64, f64) {
    let av = v.abs();
    let e = stribeck_factor(k, av);
    let dmu = p.sigma - p.mu;
    let level = p.mu + dmu * e;
    // d(level)/dv = (sigma - mu) e * d(-k|v|^3)/dv = -3 k v |v| (sigma - mu) e.
    let dlevel = -3.0 * k * v * av * dmu * e;
    let f = -s * w * level - p.c * v;
    let df = -ds * w * level - s * w * dlevel - p.c;
    (f, df)
}

/// The general law (5) in one direction with full anisotropy: one parameter set for `v > 0`,
/// another for `v < 0` (8 parameters).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use resistive_friction::{GeneralLaw, Regularization, StribeckParams};
/// let law = GeneralLaw::symmetric(StribeckParams::new(0.73, 1.08, 0.0, 1e-3).unwrap()).unwrap();
/// let w = 0.033 * 9.81;
/// // Far above v_b the Stribeck term has died out: the force is -mu m g.
/// assert_relative_eq!(law.force(0.02, w, &Regularization::default()), -0.73 * w, max_relative = 1e-15);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GeneralLaw {
    /// Parameters used for `v > 0` (and for `v = 0` in the regularised form, where `F = 0`).
    pub positive: StribeckParams,
    /// Parameters used for `v < 0`.
    pub negative: StribeckParams,
}

impl GeneralLaw {
    /// A law with separate sets for `v > 0` and `v < 0`.
    ///
    /// # Errors
    /// As [`StribeckParams::new`], with the side named in the error.
    pub fn new(positive: StribeckParams, negative: StribeckParams) -> Result<Self, FrictionError> {
        let law = Self { positive, negative };
        law.validate()?;
        Ok(law)
    }

    /// An odd-symmetric law: the same set on both sides.
    ///
    /// # Errors
    /// As [`StribeckParams::new`].
    pub fn symmetric(params: StribeckParams) -> Result<Self, FrictionError> {
        Self::new(params, params)
    }

    /// Whether both sides carry the same parameters (then `F(-v) = -F(v)` exactly).
    pub fn is_symmetric(&self) -> bool {
        self.positive == self.negative
    }

    /// The parameter set governing velocity `v` (m/s): positive for `v >= 0`, negative otherwise.
    #[inline]
    pub fn side(&self, v: f64) -> &StribeckParams {
        if v >= 0.0 {
            &self.positive
        } else {
            &self.negative
        }
    }

    /// Checks both sides.
    ///
    /// # Errors
    /// As [`StribeckParams::new`].
    pub fn validate(&self) -> Result<(), FrictionError> {
        self.validate_at(None)
    }

    pub(crate) fn validate_at(&self, direction: Option<Direction>) -> Result<(), FrictionError> {
        self.positive.validate_at(direction, Some(Side::Positive))?;
        self.negative.validate_at(direction, Some(Side::Negative))
    }

    /// Regularised force (N) at velocity `v` (m/s) for weight `weight_n = m g` (N):
    /// `-sat(v/eps) m g (mu + (sigma - mu) exp(-|3v/(2 v_b)|^3)) - c v`.
    #[inline]
    pub fn force(&self, v: f64, weight_n: f64, reg: &Regularization) -> f64 {
        self.force_with(v, weight_n, reg, &self.rates())
    }

    /// The Stribeck rates `k` of both sides, for evaluation with precomputed rates.
    #[inline]
    pub(crate) fn rates(&self) -> Rates {
        let (positive, negative) = (self.positive.stribeck_rate(), self.negative.stribeck_rate());
        Rates {
            positive,
            negative,
            symmetric: self.negative == self.positive && negative == positive,
        }
    }

    #[inline(always)]
    pub(crate) fn force_with(&self, v: f64, w: f64, reg: &Regularization, k: &Rates) -> f64 {
        let (p, k) = if v >= 0.0 {
            (&self.positive, k.positive)
        } else {
            (&self.negative, k.negative)
        };
        general_force(p, k, v, reg.sat(v), w)
    }

    #[inline(always)]
    pub(crate) fn force_and_derivative_with(
        &self,
        v: f64,
        w: f64,
        reg: &Regularization,
        k: &Rates,
    ) -> (f64, f64) {
        let (s, ds) = reg.sat_and_derivative(v);
        if v == 0.0 {
            let inv = reg.inv_velocity_scale();
            let dp = -inv * w * self.positive.sigma - self.positive.c;
            let dn = -inv * w * self.negative.sigma - self.negative.c;
            return (0.0, 0.5 * (dp + dn));
        }
        let (p, k) = if v > 0.0 {
            (&self.positive, k.positive)
        } else {
            (&self.negative, k.negative)
        };
        general_force_and_derivative(p, k, v, s, ds, w)
    }

    /// Regularised force (N) and its derivative `dF/dv` (N s/m). At `v = 0` the derivative is
    /// the mean of the two one-sided derivatives (they differ only for anisotropic laws).
    #[inline]
    pub fn force_and_derivative(&self, v: f64, weight_n: f64, reg: &Regularization) -> (f64, f64) {
        self.force_and_derivative_with(v, weight_n, reg, &self.rates())
    }

    /// Exact force (N) for `v != 0`; `None` at `v = 0`, where (5) is set-valued (unless both
    /// sides have `sigma = 0`, where it is `Some(0.0)`).
    #[inline]
    pub fn exact_force(&self, v: f64, weight_n: f64) -> Option<f64> {
        if v == 0.0 {
            if self.positive.sigma == 0.0 && self.negative.sigma == 0.0 {
                Some(0.0)
            } else {
                None
            }
        } else {
            let p = self.side(v);
            Some(general_force(p, p.stribeck_rate(), v, v.signum(), weight_n))
        }
    }

    /// Rest bounds `(-sigma_+ m g, sigma_- m g)` (N); see [`DirectionalLaw::rest_bounds`].
    #[inline]
    pub fn rest_bounds(&self, weight_n: f64) -> (f64, f64) {
        (
            -self.positive.sigma * weight_n,
            self.negative.sigma * weight_n,
        )
    }
}

/// A force law for one link-frame direction (tangential or normal): the force `F` (N) on the
/// link as a function of that velocity component `v` (m/s).
///
/// Sign convention: `F` is the force *on the link*, so it opposes `v` (`F v <= 0`).
///
/// Variants may be written directly (they are plain data); the `viscous`, `coulomb` and
/// `general` constructors validate, and so does [`LinkEnvironment::new`](crate::LinkEnvironment::new).
///
/// # Example
/// ```
/// use resistive_friction::{DirectionalLaw, Regularization};
/// let reg = Regularization::default();
/// let viscous = DirectionalLaw::viscous(0.22).unwrap();
/// assert_eq!(viscous.force(0.01, 0.3, &reg), -0.0022);
/// let coulomb = DirectionalLaw::coulomb(0.5).unwrap();
/// assert_eq!(coulomb.force(-0.01, 0.3, &reg), 0.15);
/// assert_eq!(coulomb.rest_bounds(0.3), (-0.15, 0.15));
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum DirectionalLaw {
    /// Viscous law (3): `F = -c v`, `c` in kg/s (finite, >= 0).
    Viscous {
        /// Viscous coefficient (kg/s).
        c: f64,
    },
    /// Coulomb law (4): `F = -mu m g sgn(v)`, `mu` dimensionless (finite, >= 0).
    Coulomb {
        /// Coulomb coefficient (-).
        mu: f64,
    },
    /// The general law (5) with separate parameter sets for `v > 0` and `v < 0`.
    General(GeneralLaw),
}

impl DirectionalLaw {
    /// Validated viscous law (3) with `c` in kg/s.
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] (`"c"`) when `c` is non-finite or negative.
    pub fn viscous(c: f64) -> Result<Self, FrictionError> {
        let law = Self::Viscous { c };
        law.validate()?;
        Ok(law)
    }

    /// Validated Coulomb law (4) with coefficient `mu`.
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] (`"mu"`) when `mu` is non-finite or negative.
    pub fn coulomb(mu: f64) -> Result<Self, FrictionError> {
        let law = Self::Coulomb { mu };
        law.validate()?;
        Ok(law)
    }

    /// Validated general law (5).
    ///
    /// # Errors
    /// As [`GeneralLaw::new`].
    pub fn general(law: GeneralLaw) -> Result<Self, FrictionError> {
        law.validate()?;
        Ok(Self::General(law))
    }

    /// Checks the variant's parameter requirements.
    ///
    /// # Errors
    /// As the constructors.
    pub fn validate(&self) -> Result<(), FrictionError> {
        self.validate_at(None)
    }

    pub(crate) fn validate_at(&self, direction: Option<Direction>) -> Result<(), FrictionError> {
        let p = |name| Parameter {
            name,
            direction,
            side: None,
        };
        match self {
            Self::Viscous { c } => check(p("c"), *c, Requirement::NonNegative),
            Self::Coulomb { mu } => check(p("mu"), *mu, Requirement::NonNegative),
            Self::General(g) => g.validate_at(direction),
        }
    }

    /// Whether this is the linear viscous law (3).
    pub fn is_viscous(&self) -> bool {
        matches!(self, Self::Viscous { .. })
    }

    /// Whether the law is set-valued at `v = 0` (a Coulomb-type part with a non-zero bound).
    pub fn is_set_valued_at_rest(&self) -> bool {
        let (lo, hi) = self.rest_bounds(1.0);
        lo != 0.0 || hi != 0.0
    }

    /// Regularised force (N) at velocity `v` (m/s) for weight `weight_n = m g` (N), with
    /// `sgn(v)` replaced by `sat(v/eps)` (the viscous law needs no regularisation).
    /// Exact for `|v| >= eps`; `F(0) = 0`.
    #[inline]
    pub fn force(&self, v: f64, weight_n: f64, reg: &Regularization) -> f64 {
        self.force_with(v, weight_n, reg, &self.rates())
    }

    /// Stribeck rates of a general law (zeros otherwise), precomputed by `LinkEnvironment`.
    #[inline]
    pub(crate) fn rates(&self) -> Rates {
        match self {
            Self::General(g) => g.rates(),
            _ => Rates::default(),
        }
    }

    #[inline(always)]
    pub(crate) fn force_with(&self, v: f64, w: f64, reg: &Regularization, k: &Rates) -> f64 {
        match self {
            Self::Viscous { c } => -c * v,
            Self::Coulomb { mu } => -mu * w * reg.sat(v),
            Self::General(g) => g.force_with(v, w, reg, k),
        }
    }

    #[inline(always)]
    pub(crate) fn force_and_derivative_with(
        &self,
        v: f64,
        w: f64,
        reg: &Regularization,
        k: &Rates,
    ) -> (f64, f64) {
        match self {
            Self::Viscous { c } => (-c * v, -c),
            Self::Coulomb { mu } => {
                let (s, ds) = reg.sat_and_derivative(v);
                (-mu * w * s, -mu * w * ds)
            }
            Self::General(g) => g.force_and_derivative_with(v, w, reg, k),
        }
    }

    /// Regularised force (N) and its derivative `dF/dv` (N s/m), for implicit integrators.
    ///
    /// The derivative is piecewise smooth: inside the band it includes the ramp slope
    /// `-m g sigma / eps`; at the kinks `|v| = eps` the outer one-sided value is returned (any
    /// value between the two is a valid generalised derivative).
    #[inline]
    pub fn force_and_derivative(&self, v: f64, weight_n: f64, reg: &Regularization) -> (f64, f64) {
        self.force_and_derivative_with(v, weight_n, reg, &self.rates())
    }

    /// The exact (unregularised) force (N); `None` where the law is set-valued, i.e. a
    /// Coulomb-type law with a non-zero coefficient at exactly `v = 0`.
    #[inline]
    pub fn exact_force(&self, v: f64, weight_n: f64) -> Option<f64> {
        match self {
            Self::Viscous { c } => Some(-c * v),
            Self::Coulomb { mu } => {
                if v != 0.0 {
                    Some(-mu * weight_n * v.signum())
                } else if *mu == 0.0 {
                    Some(0.0)
                } else {
                    None
                }
            }
            Self::General(g) => g.exact_force(v, weight_n),
        }
    }

    /// The interval `(lower, upper)` of forces (N) the law can supply at `v = 0`.
    ///
    /// Sign convention: these are values of the friction force itself, with the sign of
    /// [`force`](Self::force): `lower = lim F(v)` as `v -> 0+` and `upper = lim F(v)` as
    /// `v -> 0-`, i.e. `(-sigma_+ m g, sigma_- m g)` for the general law, `(-mu m g, mu m g)`
    /// for Coulomb and `(0, 0)` for viscous. A link at rest stays at rest while the other forces
    /// on it along this direction, `f_other`, satisfy `-f_other` in `[lower, upper]`, i.e.
    /// `f_other` in `[-upper, -lower] = [-sigma_- m g, sigma_+ m g]`: pushing in `+` direction
    /// must overcome the positive side's static coefficient.
    #[inline]
    pub fn rest_bounds(&self, weight_n: f64) -> (f64, f64) {
        match self {
            Self::Viscous { .. } => (0.0, 0.0),
            Self::Coulomb { mu } => (-mu * weight_n, mu * weight_n),
            Self::General(g) => g.rest_bounds(weight_n),
        }
    }
}
