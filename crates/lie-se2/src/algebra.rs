//! The Lie algebra se(2) ([`Twist`]) and its dual se(2)* ([`Wrench`], [`Momentum`]).

use core::ops::{Add, AddAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use approx::{AbsDiffEq, RelativeEq, UlpsEq};
use nalgebra::{Matrix3, Vector3};

use crate::series;

/// An element of the Lie algebra se(2): a body velocity or a small displacement.
///
/// Components are `(v_x, v_y, omega)`: linear velocity of the frame origin (m/s) and rotation
/// rate (rad/s, counter-clockwise positive), both resolved in the frame the twist is expressed
/// in — for a body velocity `hat(xi) = g^-1 g'`, the body frame. When a twist is used as a
/// displacement (the argument of [`Pose::exp`](crate::Pose::exp)) the units are m, m, rad.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use lie_se2::Twist;
/// let xi = Twist::new(1.0, 0.0, 0.5);
/// let eta = Twist::new(0.0, 2.0, -0.25);
/// assert_relative_eq!(xi + eta, Twist::new(1.0, 2.0, 0.25));
/// assert_relative_eq!(Twist::vee(&xi.hat()), xi);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity along the frame's x axis (m/s).
    pub vx: f64,
    /// Linear velocity along the frame's y axis (m/s).
    pub vy: f64,
    /// Rotation rate, counter-clockwise positive (rad/s).
    pub omega: f64,
}

/// An element of the dual space se(2)*: a wrench (force and torque) or a momentum.
///
/// Components are `(f_x, f_y, tau)`: force (N) resolved in the frame the wrench is expressed
/// in, and torque (N m, counter-clockwise positive) about that frame's origin. A body momentum
/// `p = dl/dxi` (kg m/s, kg m/s, kg m^2/s) is also an element of se(2)*; [`Momentum`] is an
/// alias of this type. The pairing with a [`Twist`] is power ([`Wrench::pair`]).
///
/// # Example
/// ```
/// use lie_se2::{Twist, Wrench};
/// let w = Wrench::new(2.0, 0.0, 1.0);
/// let xi = Twist::new(0.5, 3.0, 4.0);
/// assert_eq!(w.pair(&xi), 2.0 * 0.5 + 1.0 * 4.0); // W
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// Force along the frame's x axis (N).
    pub fx: f64,
    /// Force along the frame's y axis (N).
    pub fy: f64,
    /// Torque about the frame's origin, counter-clockwise positive (N m).
    pub tau: f64,
}

/// A body momentum, an element of se(2)*: `(p_x, p_y, p_theta)` in kg m/s, kg m/s, kg m^2/s,
/// with the angular part about the origin of the frame it is expressed in.
///
/// It transforms between frames exactly like a wrench, hence the alias.
pub type Momentum = Wrench;

macro_rules! vector_space {
    ($t:ident, $a:ident, $b:ident, $c:ident) => {
        impl $t {
            /// The zero element.
            #[inline]
            pub const fn zero() -> Self {
                Self {
                    $a: 0.0,
                    $b: 0.0,
                    $c: 0.0,
                }
            }

            /// From the component vector, in the documented component order.
            #[inline]
            pub fn from_vector(v: Vector3<f64>) -> Self {
                Self {
                    $a: v[0],
                    $b: v[1],
                    $c: v[2],
                }
            }

            /// The component vector, in the documented component order.
            #[inline]
            pub fn to_vector(&self) -> Vector3<f64> {
                Vector3::new(self.$a, self.$b, self.$c)
            }

            /// Whether every component is finite (neither NaN nor infinite).
            #[inline]
            pub fn is_finite(&self) -> bool {
                self.$a.is_finite() && self.$b.is_finite() && self.$c.is_finite()
            }
        }

        impl From<Vector3<f64>> for $t {
            #[inline]
            fn from(v: Vector3<f64>) -> Self {
                Self::from_vector(v)
            }
        }

        impl From<$t> for Vector3<f64> {
            #[inline]
            fn from(x: $t) -> Self {
                x.to_vector()
            }
        }

        impl Add for $t {
            type Output = Self;
            #[inline]
            fn add(self, o: Self) -> Self {
                Self {
                    $a: self.$a + o.$a,
                    $b: self.$b + o.$b,
                    $c: self.$c + o.$c,
                }
            }
        }

        impl Sub for $t {
            type Output = Self;
            #[inline]
            fn sub(self, o: Self) -> Self {
                Self {
                    $a: self.$a - o.$a,
                    $b: self.$b - o.$b,
                    $c: self.$c - o.$c,
                }
            }
        }

        impl Neg for $t {
            type Output = Self;
            #[inline]
            fn neg(self) -> Self {
                Self {
                    $a: -self.$a,
                    $b: -self.$b,
                    $c: -self.$c,
                }
            }
        }

        impl Mul<f64> for $t {
            type Output = Self;
            #[inline]
            fn mul(self, k: f64) -> Self {
                Self {
                    $a: self.$a * k,
                    $b: self.$b * k,
                    $c: self.$c * k,
                }
            }
        }

        impl Mul<$t> for f64 {
            type Output = $t;
            #[inline]
            fn mul(self, x: $t) -> $t {
                x * self
            }
        }

        impl AddAssign for $t {
            #[inline]
            fn add_assign(&mut self, o: Self) {
                *self = *self + o;
            }
        }

        impl SubAssign for $t {
            #[inline]
            fn sub_assign(&mut self, o: Self) {
                *self = *self - o;
            }
        }

        impl MulAssign<f64> for $t {
            #[inline]
            fn mul_assign(&mut self, k: f64) {
                *self = *self * k;
            }
        }

        /// Component-wise absolute comparison (default epsilon: `f64::EPSILON`).
        impl AbsDiffEq for $t {
            type Epsilon = f64;
            fn default_epsilon() -> f64 {
                f64::default_epsilon()
            }
            fn abs_diff_eq(&self, o: &Self, epsilon: f64) -> bool {
                self.$a.abs_diff_eq(&o.$a, epsilon)
                    && self.$b.abs_diff_eq(&o.$b, epsilon)
                    && self.$c.abs_diff_eq(&o.$c, epsilon)
            }
        }

        /// Component-wise relative comparison.
        impl RelativeEq for $t {
            fn default_max_relative() -> f64 {
                f64::default_max_relative()
            }
            fn relative_eq(&self, o: &Self, epsilon: f64, max_relative: f64) -> bool {
                self.$a.relative_eq(&o.$a, epsilon, max_relative)
                    && self.$b.relative_eq(&o.$b, epsilon, max_relative)
                    && self.$c.relative_eq(&o.$c, epsilon, max_relative)
            }
        }

        /// Component-wise comparison in units in the last place.
        impl UlpsEq for $t {
            fn default_max_ulps() -> u32 {
                f64::default_max_ulps()
            }
            fn ulps_eq(&self, o: &Self, epsilon: f64, max_ulps: u32) -> bool {
                self.$a.ulps_eq(&o.$a, epsilon, max_ulps)
                    && self.$b.ulps_eq(&o.$b, epsilon, max_ulps)
                    && self.$c.ulps_eq(&o.$c, epsilon, max_ulps)
            }
        }
    };
}

vector_space!(Twist, vx, vy, omega);
vector_space!(Wrench, fx, fy, tau);

impl Twist {
    /// A twist from its components: `vx`, `vy` in m/s (or m), `omega` in rad/s (or rad).
    #[inline]
    pub const fn new(vx: f64, vy: f64, omega: f64) -> Self {
        Self { vx, vy, omega }
    }

    /// The 3x3 matrix form `[[0, -omega, v_x], [omega, 0, v_y], [0, 0, 0]]`.
    ///
    /// # Example
    /// ```
    /// use lie_se2::Twist;
    /// let m = Twist::new(1.0, 2.0, 3.0).hat();
    /// assert_eq!((m[(0, 1)], m[(1, 0)], m[(0, 2)], m[(1, 2)]), (-3.0, 3.0, 1.0, 2.0));
    /// ```
    #[inline]
    pub fn hat(&self) -> Matrix3<f64> {
        Matrix3::new(
            0.0,
            -self.omega,
            self.vx, //
            self.omega,
            0.0,
            self.vy, //
            0.0,
            0.0,
            0.0,
        )
    }

    /// The twist of a 3x3 matrix: the inverse of [`Twist::hat`].
    ///
    /// A matrix that is not exactly of the se(2) form is first projected orthogonally onto
    /// se(2): `omega` is the mean of `m[(1, 0)]` and `-m[(0, 1)]`, the bottom row and diagonal
    /// are ignored. `vee(hat(xi)) == xi` exactly.
    #[inline]
    pub fn vee(m: &Matrix3<f64>) -> Self {
        Self {
            vx: m[(0, 2)],
            vy: m[(1, 2)],
            omega: 0.5 * (m[(1, 0)] - m[(0, 1)]),
        }
    }

    /// The matrix of `ad_xi`: `ad_xi eta = [xi, eta]`,
    /// `ad_xi = [[0, -omega, v_y], [omega, 0, -v_x], [0, 0, 0]]`.
    #[inline]
    pub fn ad(&self) -> Matrix3<f64> {
        Matrix3::new(
            0.0,
            -self.omega,
            self.vy, //
            self.omega,
            0.0,
            -self.vx, //
            0.0,
            0.0,
            0.0,
        )
    }

    /// The Lie bracket `[self, eta] = vee(hat(self) hat(eta) - hat(eta) hat(self))`
    /// `= (-omega eta_y + v_y eta_omega, omega eta_x - v_x eta_omega, 0)`.
    #[inline]
    pub fn bracket(&self, eta: &Twist) -> Twist {
        Twist {
            vx: -self.omega * eta.vy + self.vy * eta.omega,
            vy: self.omega * eta.vx - self.vx * eta.omega,
            omega: 0.0,
        }
    }

    /// The coadjoint action `ad*_xi p := ad_xi^T p = (omega p_y, -omega p_x, v_y p_x - v_x p_y)`.
    ///
    /// This is the term of the momentum equation `p' = ad*_xi p + f` (the paper's (2)) for a
    /// body momentum `p` and body velocity `xi`, both in the body frame: it is the rate at which
    /// a world-fixed momentum appears to change when seen from the moving body frame. Note the
    /// sign: some texts define `ad*` as `-ad^T`; here `ad*_xi = +ad_xi^T`, so that
    /// `<ad*_xi p, eta> = <p, [xi, eta]>`.
    ///
    /// # Example
    /// ```
    /// use lie_se2::{Twist, Wrench};
    /// // A body moving forward along its x axis while turning left sees a forward momentum
    /// // swing to its right (negative y).
    /// let xi = Twist::new(1.0, 0.0, 0.5);
    /// let p = Wrench::new(2.0, 0.0, 0.0);
    /// assert_eq!(xi.coad(&p), Wrench::new(0.0, -1.0, 0.0));
    /// ```
    #[inline]
    pub fn coad(&self, p: &Wrench) -> Wrench {
        Wrench {
            fx: self.omega * p.fy,
            fy: -self.omega * p.fx,
            tau: self.vy * p.fx - self.vx * p.fy,
        }
    }

    /// The left Jacobian `J_l(xi)` of the exponential: `exp(xi + d) ~= exp(J_l(xi) d) exp(xi)`
    /// to first order in `d`.
    ///
    /// With `theta = omega`, `rho = (v_x, v_y)`,
    /// `a = sin(theta)/theta`, `b = (1 - cos theta)/theta`, `c = (theta - sin theta)/theta^2`,
    /// `d = (1 - cos theta)/theta^2`:
    /// `J_l = [[a, -b, c rho_x + d rho_y], [b, a, c rho_y - d rho_x], [0, 0, 1]]`.
    /// Invertible unless `omega` is a non-zero multiple of `2 pi`.
    pub fn left_jacobian(&self) -> Matrix3<f64> {
        let (a, b, c, d) = self.jacobian_coefficients();
        let (x, y) = (self.vx, self.vy);
        Matrix3::new(
            a,
            -b,
            c * x + d * y, //
            b,
            a,
            c * y - d * x, //
            0.0,
            0.0,
            1.0,
        )
    }

    /// The right Jacobian `J_r(xi) = J_l(-xi)`: `exp(xi + d) ~= exp(xi) exp(J_r(xi) d)` to
    /// first order in `d`.
    ///
    /// In the notation of [`Twist::left_jacobian`]:
    /// `J_r = [[a, b, c rho_x - d rho_y], [-b, a, c rho_y + d rho_x], [0, 0, 1]]`.
    pub fn right_jacobian(&self) -> Matrix3<f64> {
        let (a, b, c, d) = self.jacobian_coefficients();
        let (x, y) = (self.vx, self.vy);
        Matrix3::new(
            a,
            b,
            c * x - d * y, //
            -b,
            a,
            c * y + d * x, //
            0.0,
            0.0,
            1.0,
        )
    }

    /// The inverse of [`Twist::left_jacobian`], in closed form:
    /// `log(exp(d) exp(xi)) ~= xi + J_l(xi)^-1 d`.
    ///
    /// `J_l^-1 = [[W, -W u], [0, 1]]` with `W = [[alpha, theta/2], [-theta/2, alpha]]`,
    /// `alpha = (theta/2) cot(theta/2)` and `u` the top of the third column of `J_l`.
    /// Finite for `|omega| < 2 pi`.
    pub fn left_jacobian_inv(&self) -> Matrix3<f64> {
        let (c, d, al, h) = self.inverse_coefficients();
        let (x, y) = (self.vx, self.vy);
        let (ux, uy) = (c * x + d * y, c * y - d * x);
        Matrix3::new(
            al,
            h,
            -(al * ux + h * uy), //
            -h,
            al,
            -(-h * ux + al * uy), //
            0.0,
            0.0,
            1.0,
        )
    }

    /// The inverse of [`Twist::right_jacobian`], in closed form:
    /// `log(exp(xi) exp(d)) ~= xi + J_r(xi)^-1 d`. Finite for `|omega| < 2 pi`.
    pub fn right_jacobian_inv(&self) -> Matrix3<f64> {
        let (c, d, al, h) = self.inverse_coefficients();
        let (x, y) = (self.vx, self.vy);
        let (ux, uy) = (c * x - d * y, c * y + d * x);
        Matrix3::new(
            al,
            -h,
            -(al * ux - h * uy), //
            h,
            al,
            -(h * ux + al * uy), //
            0.0,
            0.0,
            1.0,
        )
    }

    /// `(a, b, c, d)` of the Jacobian formulas.
    #[inline]
    fn jacobian_coefficients(&self) -> (f64, f64, f64, f64) {
        let th = self.omega;
        let (s, co) = th.sin_cos();
        let (a, b) = series::exp_coefficients(th, co, s);
        let (c, d) = series::sin_defect(th, co, s);
        (a, b, c, d)
    }

    /// `(c, d, alpha, theta / 2)` of the inverse Jacobian formulas (one `sin_cos`).
    #[inline]
    fn inverse_coefficients(&self) -> (f64, f64, f64, f64) {
        let th = self.omega;
        let (s, co) = th.sin_cos();
        let (c, d) = series::sin_defect(th, co, s);
        (c, d, series::half_cot_half(th, co, s), 0.5 * th)
    }
}

impl Wrench {
    /// A wrench from its components: forces `fx`, `fy` in N, torque `tau` in N m (or the
    /// corresponding momentum units, kg m/s and kg m^2/s).
    #[inline]
    pub const fn new(fx: f64, fy: f64, tau: f64) -> Self {
        Self { fx, fy, tau }
    }

    /// The dual pairing `<w, xi> = f_x v_x + f_y v_y + tau omega`: the power (W) delivered by
    /// this wrench to a body moving with twist `xi`, both expressed in the same frame.
    #[inline]
    pub fn pair(&self, xi: &Twist) -> f64 {
        self.fx * xi.vx + self.fy * xi.vy + self.tau * xi.omega
    }
}
