//! The planar special Euclidean group SE(2), its Lie algebra se(2) and its dual se(2)*:
//! poses, twists and wrenches for planar robots.
//!
//! This crate is the geometric vocabulary of the reduced equations of motion of an undulatory
//! chain (Sfakiotakis and Tsakiris, "Polychaete-like undulatory robotic locomotion in
//! unstructured substrates", eq. (2); the workspace's model page (`docs/model.md`, `nereis::model`) §1-2):
//!
//! ```text
//! g' = g (-A(r) r' + I(r)^-1 p),      p' = ad*_xi p + f,      xi = g^-1 g'.
//! ```
//!
//! The type of a 3-vector says what it means:
//!
//! | type | space | components (in this order) | units |
//! |---|---|---|---|
//! | [`Pose`] `g` | group SE(2) | `(x, y, theta)`, stored as `x, y, cos theta, sin theta` | m, m, rad |
//! | [`Twist`] `xi` | algebra se(2) | `(v_x, v_y, omega)` | m/s, m/s, rad/s (or m, m, rad as a displacement) |
//! | [`Wrench`] / [`Momentum`] `w`, `p` | dual se(2)* | `(f_x, f_y, tau)` | N, N, N m (or kg m/s, kg m/s, kg m^2/s) |
//!
//! # Conventions
//!
//! * **Pose.** `g = (R(theta), t)` with `t = (x, y)` is `world_from_body`: it maps body-frame
//!   coordinates to world-frame coordinates, `p_world = R p_body + t`
//!   ([`Pose::act_point`]); free vectors rotate only ([`Pose::act_vector`]). As a homogeneous
//!   matrix, `g = [[R, t], [0, 1]]` ([`Pose::to_matrix`]). Composition is
//!   `world_from_a * a_from_b = world_from_b` ([`Pose::compose`], `*`).
//! * **Twist.** `xi = (v, omega)` with `hat(xi) = [[0, -omega, v_x], [omega, 0, v_y], [0, 0, 0]]`
//!   ([`Twist::hat`], [`Twist::vee`]). The *body* velocity of a moving pose is
//!   `hat(xi) = g^-1 g'`: `v` is the velocity of the body origin and `omega` the rotation rate,
//!   both resolved in the body frame.
//! * **Exponential.** `exp(xi) = (R(omega), V(omega) v)` with
//!   `V(omega) = (sin omega / omega) I + ((1 - cos omega) / omega) J`, `J = [[0, -1], [1, 0]]`:
//!   the pose reached after one unit of time at constant body velocity `xi` ([`Pose::exp`]).
//!   [`Pose::log`] is its inverse on `theta in (-pi, pi]` (see *Branch* below).
//! * **Adjoint.** `Ad_g xi = vee(g hat(xi) g^-1)`,
//!   `Ad_g = [[cos, -sin, y], [sin, cos, -x], [0, 0, 1]]` ([`Pose::adjoint`]): re-expresses a
//!   twist given in the body frame in the frame `g` is expressed in.
//!   `ad_xi eta = [xi, eta] = vee(hat(xi) hat(eta) - hat(eta) hat(xi))`
//!   ([`Twist::ad`], [`Twist::bracket`]), `ad_xi = [[0, -omega, v_y], [omega, 0, -v_x], [0, 0, 0]]`.
//! * **Duality.** A wrench or momentum `w` pairs with a twist as power,
//!   `<w, xi> = f_x v_x + f_y v_y + tau omega` ([`Wrench::pair`]); the torque is about the origin
//!   of the frame the wrench is expressed in. Wrenches move between frames so that power is
//!   frame invariant: [`Pose::transform_wrench`] applies `Ad_{g^-1}^T` (body to world), and
//!   [`Pose::coadjoint`] is `Ad*_g := Ad_g^T` (world to body), so
//!   `<Ad*_g p, xi> = <p, Ad_g xi>`.
//! * **Momentum equation (sign convention).** `ad*_xi := ad_xi^T` ([`Twist::coad`]):
//!
//!   ```text
//!   ad*_xi p = (omega p_y, -omega p_x, v_y p_x - v_x p_y).
//!   ```
//!
//!   With this sign the body-frame momentum of a rigid body (or of a chain with locked shape)
//!   obeys `p' = ad*_xi p + f` — the second equation of the paper's (2) — which is the statement
//!   that the world-frame momentum `Ad_{g^-1}^T p` changes only by the external wrench `f`
//!   (expressed in the body frame). The test suite checks this against a world-frame
//!   derivation.
//! * **Jacobians.** For small `d`,
//!   `exp(xi + d) ~= exp(J_l(xi) d) exp(xi)` and `exp(xi + d) ~= exp(xi) exp(J_r(xi) d)`
//!   ([`Twist::left_jacobian`], [`Twist::right_jacobian`] and their `_inv`). They satisfy
//!   `J_r(xi) = J_l(-xi)` and `J_l(xi) = Ad_{exp(xi)} J_r(xi)`.
//! * **Branch.** [`Pose::theta`] and the `omega` of [`Pose::log`] lie in `(-pi, pi]`; a half turn
//!   is reported as `+pi`. Hence `exp(log g) = g` for every pose and `log(exp xi) = xi` for
//!   `|omega| < pi` (and for `omega = pi`). [`Pose::interpolate`] follows the shorter arc, and
//!   turns counter-clockwise when the two orientations are exactly opposite.
//! * **Small angles.** Every function with a removable singularity at zero rotation switches
//!   to its Taylor series below [`SMALL_ANGLE_THRESHOLD`] rad, so nothing divides `0 / 0`:
//!   `exp` and `log` are accurate to rounding level at every angle, the Jacobians to about
//!   `1e-11` relative (see the constant).
//!
//! # Example
//!
//! ```
//! use approx::assert_relative_eq;
//! use lie_se2::{Pose, Twist, Wrench};
//! use std::f64::consts::FRAC_PI_2;
//!
//! // Drive forward at pi/2 m/s while turning left at pi/2 rad/s, for 1 s: a quarter circle of
//! // radius 1 m, ending at (1, 1) and heading along +y.
//! let xi = Twist::new(FRAC_PI_2, 0.0, FRAC_PI_2);
//! let world_from_body = Pose::exp(&xi);
//! assert_relative_eq!(world_from_body, Pose::new(1.0, 1.0, FRAC_PI_2), epsilon = 1e-12);
//! assert_relative_eq!(world_from_body.log(), xi, epsilon = 1e-12);
//!
//! // A point one metre ahead of the body origin.
//! let ahead = world_from_body.act_point(nalgebra::Vector2::new(1.0, 0.0));
//! assert_relative_eq!(ahead, nalgebra::Vector2::new(1.0, 2.0), epsilon = 1e-12);
//!
//! // Power is the same in every frame.
//! let w = Wrench::new(0.3, -1.2, 0.05);
//! let power_world = world_from_body
//!     .transform_wrench(&w)
//!     .pair(&world_from_body.transform_twist(&xi));
//! assert_relative_eq!(power_world, w.pair(&xi), epsilon = 1e-12);
//!
//! // The momentum equation's coadjoint term: (omega p_y, -omega p_x, v_y p_x - v_x p_y).
//! let p = Wrench::new(2.0, 1.0, 0.0);
//! assert_relative_eq!(
//!     xi.coad(&p),
//!     Wrench::new(FRAC_PI_2, -2.0 * FRAC_PI_2, -FRAC_PI_2),
//!     epsilon = 1e-12
//! );
//! ```
//!
//! # Out of scope
//!
//! Three-dimensional groups (SO(3), SE(3)), other parametrisations of SE(2) (Euler, Cayley),
//! integrators and dynamics (they live in the workspace's `chain-dynamics` crate), covariance
//! propagation, and generic (non-`f64`) scalars. Nothing here allocates or panics; non-finite
//! input propagates as non-finite output, and [`Pose::is_finite`] and friends let a caller check.
//!
//! ## The model page
//! "Model page §N" refers to the workspace's page of conventions, equations and definitions:
//! [`nereis::model`](https://docs.rs/nereis/latest/nereis/model/index.html) on docs.rs,
//! `docs/model.md` in the repository.

#![deny(missing_docs)]

mod algebra;
mod pose;
mod series;

pub use algebra::{Momentum, Twist, Wrench};
pub use pose::Pose;

/// Rotation magnitude (rad) below which `exp`, `log` and the Jacobians use Taylor series
/// instead of their closed forms (value: `1e-2` rad).
///
/// The series keep four terms, so their truncation error at the threshold is below `1e-20`
/// relative; above it the closed forms lose at most about `1e-11` relative (in the Jacobians'
/// `(theta - sin theta) / theta^2`; `exp` and `log` have no cancelling closed form).
pub const SMALL_ANGLE_THRESHOLD: f64 = 1e-2;

/// What can be wrong with data handed to a fallible constructor of this crate.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Se2Error {
    /// A rotation given as `(cos, sin)` was not finite, or too close to `(0, 0)` to normalise.
    #[error(
        "rotation (cos, sin) = ({cos}, {sin}) cannot be normalised: it must be finite and not (0, 0)"
    )]
    DegenerateRotation {
        /// The cosine component that was given.
        cos: f64,
        /// The sine component that was given.
        sin: f64,
    },
    /// A translation was not finite.
    #[error("translation ({x}, {y}) is not finite")]
    NonFiniteTranslation {
        /// The x component that was given (m).
        x: f64,
        /// The y component that was given (m).
        y: f64,
    },
    /// A 3x3 matrix was not a homogeneous rigid transform `[[R, t], [0, 0, 1]]` within the
    /// tolerance.
    #[error(
        "matrix is not a homogeneous rigid transform: {what} deviates by {deviation:e} (tolerance {tolerance:e})"
    )]
    NotRigidTransform {
        /// Which property failed: `"bottom row"` or `"rotation block"`.
        what: &'static str,
        /// The largest absolute deviation found (NaN if the entries were not finite).
        deviation: f64,
        /// The tolerance it was compared against.
        tolerance: f64,
    },
}
