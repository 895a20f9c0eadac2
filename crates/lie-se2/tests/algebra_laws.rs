//! Laws of the algebra se(2) and its dual: hat/vee, the bracket, ad and ad*, and the momentum
//! equation `p' = ad*_xi p + f` derived independently in the world frame.

mod common;

use approx::assert_relative_eq;
use common::{FD_TOL, H, derivative, pose, twist, wrench};
use lie_se2::{Momentum, Pose, Twist, Wrench};
use nalgebra::{Matrix2, Vector2, Vector3};
use proptest::prelude::*;

proptest! {
    #[test]
    fn hat_and_vee_are_inverse(xi in twist()) {
        assert_eq!(Twist::vee(&xi.hat()), xi);
        let m = xi.hat();
        // The se(2) matrix form: skew rotation block, zero bottom row.
        assert_eq!(m[(0, 1)], -m[(1, 0)]);
        assert_eq!((m[(0, 0)], m[(1, 1)], m.row(2).sum()), (0.0, 0.0, 0.0));
    }

    #[test]
    fn ad_is_the_matrix_commutator(xi in twist(), eta in twist()) {
        let commutator = xi.hat() * eta.hat() - eta.hat() * xi.hat();
        assert_relative_eq!(xi.bracket(&eta).hat(), commutator, epsilon = 1e-12);
        assert_relative_eq!(xi.ad() * eta.to_vector(), Twist::vee(&commutator).to_vector(), epsilon = 1e-12);
    }

    #[test]
    fn bracket_is_antisymmetric_and_satisfies_jacobi(a in twist(), b in twist(), c in twist()) {
        assert_relative_eq!(a.bracket(&b), -b.bracket(&a), epsilon = 0.0);
        let jacobi = a.bracket(&b.bracket(&c)) + b.bracket(&c.bracket(&a)) + c.bracket(&a.bracket(&b));
        assert_relative_eq!(jacobi, Twist::zero(), epsilon = 1e-11);
    }

    #[test]
    fn ad_is_the_derivative_of_adjoint(xi in twist(), g in pose()) {
        // d/dt Ad_{exp(t xi)} at t = 0 is ad_xi; and Ad_g ad_xi Ad_g^-1 = ad_{Ad_g xi}.
        let fd = derivative(|t| Pose::exp(&(xi * t)).adjoint(), 0.0, H);
        assert_relative_eq!(fd, xi.ad(), epsilon = FD_TOL);
        let lhs = g.adjoint() * xi.ad() * g.inverse().adjoint();
        assert_relative_eq!(lhs, g.transform_twist(&xi).ad(), epsilon = 1e-11);
    }

    #[test]
    fn coad_is_dual_to_ad(xi in twist(), eta in twist(), p in wrench()) {
        // <ad*_xi p, eta> = <p, [xi, eta]>, and the closed form of the docs.
        assert_relative_eq!(xi.coad(&p).pair(&eta), p.pair(&xi.bracket(&eta)), epsilon = 1e-11);
        assert_relative_eq!(xi.coad(&p).to_vector(), xi.ad().transpose() * p.to_vector(), epsilon = 0.0);
        let expected = Wrench::new(xi.omega * p.fy, -xi.omega * p.fx, xi.vy * p.fx - xi.vx * p.fy);
        assert_eq!(xi.coad(&p), expected);
    }

    #[test]
    fn coad_is_the_derivative_of_coadjoint(xi in twist(), p in wrench()) {
        // Body momentum of a world-fixed momentum P seen from exp(t xi) is Ad*_{exp(t xi)} P;
        // at t = 0 its rate is ad*_xi P.
        let fd = derivative(|t| Pose::exp(&(xi * t)).coadjoint() * p.to_vector(), 0.0, H);
        assert_relative_eq!(fd, xi.coad(&p).to_vector(), epsilon = FD_TOL);
    }

    #[test]
    fn vector_space_arithmetic(a in twist(), b in twist(), k in -3.0..3.0f64, w in wrench()) {
        assert_eq!((a + b).to_vector(), a.to_vector() + b.to_vector());
        assert_eq!((a - b).to_vector(), a.to_vector() - b.to_vector());
        assert_eq!((-a).to_vector(), -a.to_vector());
        assert_eq!((a * k).to_vector(), a.to_vector() * k);
        assert_eq!(k * a, a * k);
        let mut c = a;
        c += b;
        c -= b * 2.0;
        c *= k;
        assert_relative_eq!(c, (a - b) * k, epsilon = 1e-12);
        assert_eq!((w + w - w * 2.0).to_vector(), Vector3::zeros());
        assert_eq!(Wrench::from(w.to_vector()), w);
        assert_eq!(w.pair(&a), w.to_vector().dot(&a.to_vector()));
    }
}

/// A rigid body of mass `m`, rotational inertia `j` about its centre of mass, which sits at the
/// body-frame point `c`. Under a constant world force `force` through the centre of mass its
/// world motion is known in closed form: the centre of mass moves as
/// `r(t) = r0 + v0 t + force t^2 / (2 m)` and the body spins at the constant rate `omega`.
#[derive(Debug, Clone, Copy)]
struct FreeBody {
    m: f64,
    j: f64,
    c: Vector2<f64>,
    r0: Vector2<f64>,
    v0: Vector2<f64>,
    theta0: f64,
    omega: f64,
    force: Vector2<f64>,
}

fn rot(t: f64) -> Matrix2<f64> {
    Matrix2::new(t.cos(), -t.sin(), t.sin(), t.cos())
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

impl FreeBody {
    fn theta(&self, t: f64) -> f64 {
        self.theta0 + self.omega * t
    }
    fn com_velocity(&self, t: f64) -> Vector2<f64> {
        self.v0 + self.force * (t / self.m)
    }
    /// The pose of the body frame: its origin is the centre of mass minus R c.
    fn pose(&self, t: f64) -> Pose {
        let r = self.r0 + self.v0 * t + self.force * (t * t / (2.0 * self.m));
        let origin = r - rot(self.theta(t)) * self.c;
        Pose::new(origin.x, origin.y, self.theta(t))
    }
    /// Body velocity: origin velocity R^T (r' - omega J R c) = R^T r' - omega J c, and omega.
    fn body_velocity(&self, t: f64) -> Twist {
        let v = rot(self.theta(t)).transpose() * self.com_velocity(t)
            - Vector2::new(-self.c.y, self.c.x) * self.omega;
        Twist::new(v.x, v.y, self.omega)
    }
    /// Body momentum from first principles: linear m R^T r', angular (about the body origin)
    /// j omega + c x (m R^T r').
    fn body_momentum(&self, t: f64) -> Momentum {
        let lin = rot(self.theta(t)).transpose() * self.com_velocity(t) * self.m;
        Momentum::new(lin.x, lin.y, self.j * self.omega + cross(self.c, lin))
    }
    /// The external wrench in the body frame: R^T F through the body point c.
    fn body_wrench(&self, t: f64) -> Wrench {
        let f = rot(self.theta(t)).transpose() * self.force;
        Wrench::new(f.x, f.y, cross(self.c, f))
    }
}

fn free_body() -> impl Strategy<Value = FreeBody> {
    (
        (0.1..3.0f64, 0.01..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        (-2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64),
        (-3.0..3.0f64, -3.0..3.0f64),
    )
        .prop_map(
            |((m, j, cx, cy), (rx, ry, vx, vy), (theta0, omega))| FreeBody {
                m,
                j,
                c: Vector2::new(cx, cy),
                r0: Vector2::new(rx, ry),
                v0: Vector2::new(vx, vy),
                theta0,
                omega,
                force: Vector2::zeros(),
            },
        )
}

proptest! {
    #[test]
    fn momentum_equation_matches_world_frame_mechanics(
        body in free_body(),
        force in (-2.0..2.0f64, -2.0..2.0f64),
        t in -1.0..1.0f64,
    ) {
        for force in [Vector2::zeros(), Vector2::new(force.0, force.1)] {
            let body = FreeBody { force, ..body };
            // The kinematics used below is right: g^-1 g' = hat(xi) along the closed-form motion.
            let g = body.pose(t);
            let dg = derivative(|s| body.pose(s).to_matrix(), t, H);
            let xi_fd = Twist::vee(&(g.to_matrix().try_inverse().unwrap() * dg));
            let xi = body.body_velocity(t);
            assert_relative_eq!(xi_fd, xi, epsilon = FD_TOL * 10.0);

            // The paper's (2): p' = ad*_xi p + f, with p' by central differences of the
            // first-principles body momentum.
            let p = body.body_momentum(t);
            let dp = Wrench::from_vector(derivative(|s| body.body_momentum(s).to_vector(), t, H));
            assert_relative_eq!(dp, xi.coad(&p) + body.body_wrench(t), epsilon = FD_TOL * 10.0);

            // Seen from the world, the momentum changes only by the applied wrench.
            let world = |s: f64| body.pose(s).transform_wrench(&body.body_momentum(s)).to_vector();
            let r = body.pose(t).act_point(body.c);
            let applied = Vector3::new(force.x, force.y, cross(r, force));
            assert_relative_eq!(derivative(world, t, H), applied, epsilon = FD_TOL * 10.0);
        }
    }
}

#[test]
fn free_body_world_momentum_is_conserved() {
    let body = FreeBody {
        m: 0.033 * 11.0, // the 11-link prototype's total mass, kg
        j: 2.0e-3,
        c: Vector2::new(0.05, -0.01),
        r0: Vector2::new(0.2, 0.1),
        v0: Vector2::new(0.03, -0.02),
        theta0: 0.4,
        omega: 1.3,
        force: Vector2::zeros(),
    };
    let p0 = body.pose(0.0).transform_wrench(&body.body_momentum(0.0));
    for k in 1..50 {
        let t = 0.1 * f64::from(k);
        let pw = body.pose(t).transform_wrench(&body.body_momentum(t));
        assert_relative_eq!(pw, p0, epsilon = 1e-15);
    }
}
