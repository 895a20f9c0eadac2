//! The group SE(2) ([`Pose`]).

use core::ops::Mul;

use approx::{AbsDiffEq, RelativeEq, UlpsEq};
use nalgebra::{Isometry2, Matrix3, Translation2, UnitComplex, Vector2};

use crate::{Se2Error, Twist, Wrench, series};

/// An element of SE(2): a planar rigid transform, named `world_from_body` in the docs.
///
/// Stores the translation `(x, y)` (m) and the rotation as `(cos theta, sin theta)`, a unit
/// complex number, so composing poses involves no trigonometry and no angle wrapping. It maps
/// body coordinates to world coordinates: `p_world = R(theta) p_body + (x, y)`.
///
/// Composition does not re-unitise the rotation; the norm of `(cos, sin)` drifts by about one
/// ulp per [`Pose::compose`] (a random walk), so [`Pose::normalize`] is only needed after
/// millions of compositions. Non-finite input yields a non-finite pose (check with
/// [`Pose::is_finite`]); nothing panics.
///
/// `PartialEq` compares the stored components exactly; use the `approx` traits
/// (`assert_relative_eq!(a, b, epsilon = ...)`), which compare `x, y, cos, sin`
/// component-wise, for tolerant comparison.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use lie_se2::Pose;
/// use nalgebra::Vector2;
/// let world_from_a = Pose::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
/// let a_from_b = Pose::new(2.0, 0.0, 0.0);
/// let world_from_b = world_from_a * a_from_b;
/// assert_relative_eq!(world_from_b, Pose::new(1.0, 2.0, std::f64::consts::FRAC_PI_2), epsilon = 1e-15);
/// assert_relative_eq!(world_from_b.inverse() * world_from_b, Pose::identity(), epsilon = 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    x: f64,
    y: f64,
    cos: f64,
    sin: f64,
}

impl Default for Pose {
    /// The identity.
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// The pose at `(x, y)` (m) with heading `theta` (rad, any real value; counter-clockwise
    /// from the world x axis).
    #[inline]
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        let (sin, cos) = theta.sin_cos();
        Self { x, y, cos, sin }
    }

    /// The identity transform (`x = y = theta = 0`).
    #[inline]
    pub const fn identity() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            cos: 1.0,
            sin: 0.0,
        }
    }

    /// The pose with translation `t` (m) and rotation `rotation`.
    #[inline]
    pub fn from_translation_rotation(t: Vector2<f64>, rotation: UnitComplex<f64>) -> Self {
        Self {
            x: t.x,
            y: t.y,
            cos: rotation.re,
            sin: rotation.im,
        }
    }

    /// The pose at `(x, y)` (m) whose rotation is the direction of `(cos, sin)`, which is
    /// normalised (it need not be a unit vector).
    ///
    /// # Errors
    /// [`Se2Error::NonFiniteTranslation`] if `x` or `y` is not finite;
    /// [`Se2Error::DegenerateRotation`] if `cos` or `sin` is not finite, or
    /// `hypot(cos, sin) < f64::MIN_POSITIVE` (no direction).
    ///
    /// # Example
    /// ```
    /// use lie_se2::Pose;
    /// let g = Pose::from_cos_sin(0.0, 0.0, 0.0, 2.0).unwrap();
    /// assert_eq!((g.cos(), g.sin()), (0.0, 1.0));
    /// assert!(Pose::from_cos_sin(0.0, 0.0, 0.0, 0.0).is_err());
    /// ```
    pub fn from_cos_sin(x: f64, y: f64, cos: f64, sin: f64) -> Result<Self, Se2Error> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(Se2Error::NonFiniteTranslation { x, y });
        }
        let n = cos.hypot(sin);
        if !(n.is_finite() && n >= f64::MIN_POSITIVE) {
            return Err(Se2Error::DegenerateRotation { cos, sin });
        }
        Ok(Self {
            x,
            y,
            cos: cos / n,
            sin: sin / n,
        })
    }

    /// The pose of a 3x3 homogeneous matrix `[[R, t], [0, 0, 1]]`.
    ///
    /// `tolerance` (dimensionless, e.g. `1e-9`) bounds the largest absolute deviation of the
    /// bottom row from `(0, 0, 1)` and of `R` from a rotation (`R^T R = I`, `det R = 1`,
    /// checked through `R = [[c, -s], [s, c]]` with `c^2 + s^2 = 1`). The accepted rotation
    /// is re-unitised.
    ///
    /// # Errors
    /// [`Se2Error::NotRigidTransform`] if a check fails (or an entry is not finite).
    pub fn from_matrix(m: &Matrix3<f64>, tolerance: f64) -> Result<Self, Se2Error> {
        // `dev <= tolerance` is false for a NaN deviation or tolerance: reject those too.
        let within = |dev: f64| dev <= tolerance;
        let bottom = if m.iter().all(|v| v.is_finite()) {
            m[(2, 0)]
                .abs()
                .max(m[(2, 1)].abs())
                .max((m[(2, 2)] - 1.0).abs())
        } else {
            f64::NAN
        };
        if !within(bottom) {
            return Err(Se2Error::NotRigidTransform {
                what: "bottom row",
                deviation: bottom,
                tolerance,
            });
        }
        let (c, s) = (m[(0, 0)], m[(1, 0)]);
        let rot = (m[(1, 1)] - c)
            .abs()
            .max((m[(0, 1)] + s).abs())
            .max((c * c + s * s - 1.0).abs());
        let rotation_error = Se2Error::NotRigidTransform {
            what: "rotation block",
            deviation: rot,
            tolerance,
        };
        if !within(rot) {
            return Err(rotation_error);
        }
        Self::from_cos_sin(m[(0, 2)], m[(1, 2)], c, s).map_err(|_| rotation_error)
    }

    /// The x coordinate of the body origin in the world frame (m).
    #[inline]
    pub fn x(&self) -> f64 {
        self.x
    }

    /// The y coordinate of the body origin in the world frame (m).
    #[inline]
    pub fn y(&self) -> f64 {
        self.y
    }

    /// The heading `theta = atan2(sin, cos)` (rad), in `(-pi, pi]`.
    #[inline]
    pub fn theta(&self) -> f64 {
        let th = self.sin.atan2(self.cos);
        // atan2 gives -pi for sin = -0.0, and for a tiny negative sin (e.g. sin(-pi) = -1.2e-16)
        // that rounds onto -pi; report that half turn as +pi.
        if th == -core::f64::consts::PI {
            core::f64::consts::PI
        } else {
            th
        }
    }

    /// `cos theta` of the stored rotation.
    #[inline]
    pub fn cos(&self) -> f64 {
        self.cos
    }

    /// `sin theta` of the stored rotation.
    #[inline]
    pub fn sin(&self) -> f64 {
        self.sin
    }

    /// The translation `(x, y)` (m): the body origin in the world frame.
    #[inline]
    pub fn translation(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }

    /// The rotation as a nalgebra unit complex number `cos + i sin`.
    #[inline]
    pub fn rotation(&self) -> UnitComplex<f64> {
        UnitComplex::new_unchecked(nalgebra::Complex::new(self.cos, self.sin))
    }

    /// Whether all stored components are finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.cos.is_finite() && self.sin.is_finite()
    }

    /// The composition `self * other`: `world_from_a.compose(&a_from_b) = world_from_b`.
    #[inline]
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            x: self.x + self.cos * other.x - self.sin * other.y,
            y: self.y + self.sin * other.x + self.cos * other.y,
            cos: self.cos * other.cos - self.sin * other.sin,
            sin: self.sin * other.cos + self.cos * other.sin,
        }
    }

    /// The inverse transform: `world_from_body.inverse() = body_from_world`.
    #[inline]
    pub fn inverse(&self) -> Pose {
        Pose {
            x: -(self.cos * self.x + self.sin * self.y),
            y: self.sin * self.x - self.cos * self.y,
            cos: self.cos,
            sin: -self.sin,
        }
    }

    /// Maps a point from body to world coordinates: `R p + t` (m).
    #[inline]
    pub fn act_point(&self, p: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.x + self.cos * p.x - self.sin * p.y,
            self.y + self.sin * p.x + self.cos * p.y,
        )
    }

    /// Maps a free vector (a direction, velocity or force) from body to world coordinates:
    /// `R v` (rotation only).
    #[inline]
    pub fn act_vector(&self, v: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.cos * v.x - self.sin * v.y,
            self.sin * v.x + self.cos * v.y,
        )
    }

    /// The group exponential: the pose reached from the identity after moving for unit time
    /// at constant body velocity `xi`.
    ///
    /// `exp(xi) = (R(omega), V(omega) v)` with
    /// `V = [[sin w / w, -(1 - cos w) / w], [(1 - cos w) / w, sin w / w]]`, `w = omega`
    /// (Taylor series below [`SMALL_ANGLE_THRESHOLD`](crate::SMALL_ANGLE_THRESHOLD)).
    /// Defined for every `xi`; `omega` need not lie in `(-pi, pi]`.
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use lie_se2::{Pose, Twist};
    /// // Half a circle of radius 1 m, driving at pi m/s and turning at pi rad/s.
    /// let g = Pose::exp(&Twist::new(std::f64::consts::PI, 0.0, std::f64::consts::PI));
    /// assert_relative_eq!(g, Pose::new(0.0, 2.0, std::f64::consts::PI), epsilon = 1e-14);
    /// ```
    #[inline]
    pub fn exp(xi: &Twist) -> Pose {
        let th = xi.omega;
        let (sin, cos) = th.sin_cos();
        let (a, b) = series::exp_coefficients(th, cos, sin);
        Pose {
            x: a * xi.vx - b * xi.vy,
            y: b * xi.vx + a * xi.vy,
            cos,
            sin,
        }
    }

    /// The group logarithm: the twist `xi` with `exp(xi) = self` and `omega in (-pi, pi]`.
    ///
    /// `omega = theta()`, `v = V(omega)^-1 t` with
    /// `V^-1 = [[alpha, omega/2], [-omega/2, alpha]]`, `alpha = (omega/2) cot(omega/2)`.
    /// The branch: a half turn gives `omega = +pi` (where `alpha = 0`, still finite), so
    /// `log` is defined on all of SE(2) and `exp(log g) = g` always.
    #[inline]
    pub fn log(&self) -> Twist {
        let th = self.theta();
        let al = series::half_cot_half(th, self.cos, self.sin);
        let h = 0.5 * th;
        Twist {
            vx: al * self.x + h * self.y,
            vy: -h * self.x + al * self.y,
            omega: th,
        }
    }

    /// The adjoint matrix `Ad_g = [[cos, -sin, y], [sin, cos, -x], [0, 0, 1]]`, with
    /// `hat(Ad_g xi) = g hat(xi) g^-1`.
    ///
    /// It maps a twist expressed in the body frame of `g` to the same motion expressed in the
    /// frame `g` is expressed in (the world frame, for `g = world_from_body`).
    #[inline]
    pub fn adjoint(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.cos, -self.sin, self.y, //
            self.sin, self.cos, -self.x, //
            0.0, 0.0, 1.0,
        )
    }

    /// `Ad_g xi` without forming the matrix: a body-frame twist re-expressed in the world
    /// frame (angular rate unchanged; linear part is the world velocity of the point at the
    /// world origin moving with the body).
    #[inline]
    pub fn transform_twist(&self, xi: &Twist) -> Twist {
        Twist {
            vx: self.cos * xi.vx - self.sin * xi.vy + self.y * xi.omega,
            vy: self.sin * xi.vx + self.cos * xi.vy - self.x * xi.omega,
            omega: xi.omega,
        }
    }

    /// The coadjoint matrix `Ad*_g := Ad_g^T`, so `<Ad*_g p, xi> = <p, Ad_g xi>`.
    ///
    /// It maps a wrench or momentum expressed in the world frame (torque about the world
    /// origin) to the body frame of `g` (torque about the body origin); it is the inverse of
    /// [`Pose::transform_wrench`].
    #[inline]
    pub fn coadjoint(&self) -> Matrix3<f64> {
        self.adjoint().transpose()
    }

    /// `Ad_{g^-1}^T w` without forming a matrix: a body-frame wrench re-expressed in the world
    /// frame, force rotated and torque taken about the world origin,
    /// `(R f, tau + t x (R f))`.
    ///
    /// Power is frame invariant:
    /// `g.transform_wrench(&w).pair(&g.transform_twist(&xi)) == w.pair(&xi)`.
    #[inline]
    pub fn transform_wrench(&self, w: &Wrench) -> Wrench {
        let fx = self.cos * w.fx - self.sin * w.fy;
        let fy = self.sin * w.fx + self.cos * w.fy;
        Wrench {
            fx,
            fy,
            tau: w.tau + self.x * fy - self.y * fx,
        }
    }

    /// The geodesic interpolation `self * exp(s log(self^-1 other))`.
    ///
    /// `s = 0` gives `self`, `s = 1` gives `other` (up to rounding); other values of `s`
    /// extrapolate along the same constant-body-velocity path. The relative rotation is
    /// taken on the shorter arc; an exact half turn is traversed counter-clockwise (the
    /// [`Pose::log`] branch).
    #[inline]
    pub fn interpolate(&self, other: &Pose, s: f64) -> Pose {
        let delta = self.inverse().compose(other).log();
        self.compose(&Pose::exp(&(delta * s)))
    }

    /// The 3x3 homogeneous matrix `[[cos, -sin, x], [sin, cos, y], [0, 0, 1]]`.
    #[inline]
    pub fn to_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.cos, -self.sin, self.x, //
            self.sin, self.cos, self.y, //
            0.0, 0.0, 1.0,
        )
    }

    /// The same pose with `(cos, sin)` rescaled to unit length (see [`Pose::normalize`]).
    #[inline]
    pub fn normalized(&self) -> Pose {
        let mut g = *self;
        g.normalize();
        g
    }

    /// Re-unitises the stored `(cos, sin)` in place, removing the rounding drift accumulated
    /// by long chains of compositions. A pose with a non-finite or zero rotation becomes
    /// non-finite.
    #[inline]
    pub fn normalize(&mut self) {
        let n = (self.cos * self.cos + self.sin * self.sin).sqrt();
        self.cos /= n;
        self.sin /= n;
    }
}

impl Mul for Pose {
    type Output = Pose;
    /// [`Pose::compose`].
    #[inline]
    fn mul(self, rhs: Pose) -> Pose {
        self.compose(&rhs)
    }
}

impl From<Isometry2<f64>> for Pose {
    #[inline]
    fn from(iso: Isometry2<f64>) -> Self {
        Pose::from_translation_rotation(iso.translation.vector, iso.rotation)
    }
}

impl From<Pose> for Isometry2<f64> {
    #[inline]
    fn from(g: Pose) -> Self {
        Isometry2::from_parts(Translation2::new(g.x, g.y), g.rotation())
    }
}

/// Component-wise absolute comparison of `x, y, cos, sin` (default epsilon: `f64::EPSILON`).
impl AbsDiffEq for Pose {
    type Epsilon = f64;
    fn default_epsilon() -> f64 {
        f64::default_epsilon()
    }
    fn abs_diff_eq(&self, o: &Self, epsilon: f64) -> bool {
        self.x.abs_diff_eq(&o.x, epsilon)
            && self.y.abs_diff_eq(&o.y, epsilon)
            && self.cos.abs_diff_eq(&o.cos, epsilon)
            && self.sin.abs_diff_eq(&o.sin, epsilon)
    }
}

/// Component-wise relative comparison of `x, y, cos, sin`.
impl RelativeEq for Pose {
    fn default_max_relative() -> f64 {
        f64::default_max_relative()
    }
    fn relative_eq(&self, o: &Self, epsilon: f64, max_relative: f64) -> bool {
        self.x.relative_eq(&o.x, epsilon, max_relative)
            && self.y.relative_eq(&o.y, epsilon, max_relative)
            && self.cos.relative_eq(&o.cos, epsilon, max_relative)
            && self.sin.relative_eq(&o.sin, epsilon, max_relative)
    }
}

/// Component-wise comparison of `x, y, cos, sin` in units in the last place.
impl UlpsEq for Pose {
    fn default_max_ulps() -> u32 {
        f64::default_max_ulps()
    }
    fn ulps_eq(&self, o: &Self, epsilon: f64, max_ulps: u32) -> bool {
        self.x.ulps_eq(&o.x, epsilon, max_ulps)
            && self.y.ulps_eq(&o.y, epsilon, max_ulps)
            && self.cos.ulps_eq(&o.cos, epsilon, max_ulps)
            && self.sin.ulps_eq(&o.sin, epsilon, max_ulps)
    }
}
