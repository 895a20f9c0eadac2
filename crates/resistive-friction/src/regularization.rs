//! The velocity scale that turns the set-valued `sgn` into a single-valued, Lipschitz function.

use crate::error::{FrictionError, Parameter, Requirement, check};

/// Linear saturation of the sign function, `sat(v/eps) = clamp(v/eps, -1, 1)`, with a named
/// velocity scale `eps` (m/s).
///
/// Every Coulomb-type term of every law replaces `sgn(v)` with `sat(v/eps)`: the force is the
/// exact law for `|v| >= eps` and a steep linear (viscous) ramp of slope `1/eps` inside the band
/// `|v| < eps`. Use it with ODE integrators; time-stepping solvers that handle the set-valued law
/// themselves use [`exact_force`](crate::LinkEnvironment::exact_force) and the rest bounds
/// instead.
///
/// # Example
/// ```
/// use resistive_friction::Regularization;
/// let reg = Regularization::new(1e-3).unwrap();
/// assert_eq!(reg.sat(5e-4), 0.5);
/// assert_eq!(reg.sat(-2e-3), -1.0);
/// assert_eq!(Regularization::default().velocity_scale(), 1e-5);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "f64", into = "f64")
)]
pub struct Regularization {
    eps: f64,
    inv_eps: f64,
}

impl Regularization {
    /// The default velocity scale, 1e-5 m/s.
    ///
    /// model page §7 quotes 1e-5 m/s for regularising `sgn`. The paper's link velocities are of
    /// the order of mm/s to cm/s (Table I's traction velocities are 5.8-18.2 mm/s; the break-away
    /// velocity of the fine-sand law is 1 mm/s), two to three decades above it, so outside brief
    /// velocity reversals the regularised law *is* the exact law.
    pub const DEFAULT_VELOCITY_SCALE: f64 = 1e-5;

    /// A regularisation with velocity scale `eps` (m/s, finite and > 0).
    ///
    /// # Errors
    /// [`FrictionError::InvalidParameter`] (`"velocity_scale"`) when `eps` is not finite or
    /// not positive.
    pub fn new(velocity_scale_m_per_s: f64) -> Result<Self, FrictionError> {
        check(
            Parameter::named("velocity_scale"),
            velocity_scale_m_per_s,
            Requirement::Positive,
        )?;
        let inv_eps = 1.0 / velocity_scale_m_per_s;
        check(
            Parameter::named("velocity_scale"),
            inv_eps,
            Requirement::Positive,
        )?;
        Ok(Self {
            eps: velocity_scale_m_per_s,
            inv_eps,
        })
    }

    /// The velocity scale `eps` (m/s).
    #[inline]
    pub fn velocity_scale(&self) -> f64 {
        self.eps
    }

    /// `sat(v/eps) = clamp(v/eps, -1, 1)` (dimensionless, in [-1, 1]; NaN for NaN `v`).
    #[inline]
    pub fn sat(&self, v: f64) -> f64 {
        (v * self.inv_eps).clamp(-1.0, 1.0)
    }

    /// `sat(v/eps)` and its derivative with respect to `v` (1/eps inside the band `|v| < eps`,
    /// 0 for `|v| >= eps`; at the kinks `|v| = eps` this picks the outer one-sided value).
    #[inline]
    pub fn sat_and_derivative(&self, v: f64) -> (f64, f64) {
        let x = v * self.inv_eps;
        if x.abs() < 1.0 {
            (x, self.inv_eps)
        } else {
            (x.clamp(-1.0, 1.0), 0.0)
        }
    }

    /// `1/eps` (s/m).
    #[inline]
    pub(crate) fn inv_velocity_scale(&self) -> f64 {
        self.inv_eps
    }
}

impl Default for Regularization {
    /// [`Regularization::DEFAULT_VELOCITY_SCALE`] = 1e-5 m/s.
    fn default() -> Self {
        Self {
            eps: Self::DEFAULT_VELOCITY_SCALE,
            inv_eps: 1.0 / Self::DEFAULT_VELOCITY_SCALE,
        }
    }
}

impl TryFrom<f64> for Regularization {
    type Error = FrictionError;
    /// Same as [`Regularization::new`].
    fn try_from(value: f64) -> Result<Self, Self::Error> {
        Self::new(value)
    }
}

impl From<Regularization> for f64 {
    /// The velocity scale (m/s).
    fn from(value: Regularization) -> Self {
        value.eps
    }
}
