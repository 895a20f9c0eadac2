//! The facts of model page §2 as tests, and cross-checks between independent formulations.

mod common;

use approx::assert_relative_eq;
use chain_dynamics::*;
use common::*;
use lie_se2::{Pose, Twist};
use nalgebra::{Matrix3, Vector2};
use proptest::prelude::*;
use resistive_friction::{ContactLaw, Preset};

fn random_twist(rng: &mut TestRng) -> Twist {
    Twist::new(
        rng.range(-0.1, 0.1),
        rng.range(-0.1, 0.1),
        rng.range(-2.0, 2.0),
    )
}

fn random_forces(rng: &mut TestRng, n: usize) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|_| Vector2::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5)))
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The reduced momentum equation (2) and Newton-Euler on the group block give the same
    /// body acceleration for every chain, shape state, velocity and force.
    #[test]
    fn reduced_and_newton_euler_agree(seed in any::<u64>(), n in 2usize..14, t in 0.0f64..3.0) {
        let mut rng = TestRng(seed);
        let chain = random_chain(&mut rng, n);
        let gait = random_wiggle(&mut rng, n - 1);
        let data = data_at(&chain, &gait, t);
        let xi = random_twist(&mut rng);
        let forces = random_forces(&mut rng, n);
        let a = forward_dynamics(&chain, &data, &xi, &forces).unwrap();
        let b = forward_dynamics_reduced(&chain, &data, &xi, &forces).unwrap();
        let scale = 1.0 + a.vx.abs() + a.vy.abs() + a.omega.abs();
        prop_assert!((a.vx - b.vx).abs() < 1e-9 * scale, "{a:?} vs {b:?}");
        prop_assert!((a.vy - b.vy).abs() < 1e-9 * scale, "{a:?} vs {b:?}");
        prop_assert!((a.omega - b.omega).abs() < 1e-9 * scale, "{a:?} vs {b:?}");
    }

    /// I(r) is symmetric positive definite and is the kinetic-energy metric of the locked chain:
    /// 1/2 xi^T I xi equals the sum of the links' kinetic energies when r' = 0.
    #[test]
    fn locked_inertia_is_the_locked_kinetic_energy(seed in any::<u64>(), n in 2usize..14) {
        let mut rng = TestRng(seed);
        let chain = random_chain(&mut rng, n);
        let mut gait = random_wiggle(&mut rng, n - 1);
        gait.amp.iter_mut().for_each(|a| *a = 0.0); // frozen shape: r' = 0
        gait.offset.iter_mut().for_each(|o| *o = rng.range(-1.2, 1.2));
        let data = data_at(&chain, &gait, 0.3);
        let inertia = data.locked_inertia();
        prop_assert!((inertia - inertia.transpose()).norm() < 1e-15);
        let eig = inertia.symmetric_eigenvalues();
        prop_assert!(eig.iter().all(|&e| e > 0.0), "{eig:?}");
        let xi = random_twist(&mut rng);
        let v = nalgebra::Vector3::new(xi.vx, xi.vy, xi.omega);
        let ke = kinetic_energy(&chain, &data, &xi);
        prop_assert!((0.5 * v.dot(&(inertia * v)) - ke).abs() < 1e-12 * (1.0 + ke));
    }

    /// The body momentum is the sum of the links' momenta about the central link's centre,
    /// computed from their velocities (relative rates by finite differences of the link angles).
    #[test]
    fn body_momentum_is_sum_of_link_momenta(seed in any::<u64>(), n in 2usize..12, t in 0.0f64..2.0) {
        let mut rng = TestRng(seed);
        let chain = random_chain(&mut rng, n);
        let gait = random_wiggle(&mut rng, n - 1);
        let data = data_at(&chain, &gait, t);
        let h = 1e-6;
        let (dp, dm) = (data_at(&chain, &gait, t + h), data_at(&chain, &gait, t - h));
        let xi = random_twist(&mut rng);
        let p = body_momentum(&data, &xi);
        let (mut px, mut py, mut l) = (0.0, 0.0, 0.0);
        for (i, link) in chain.links().iter().enumerate() {
            let u = link_velocity(&data, i, &xi).unwrap();
            let pos = data.link_position(i).unwrap();
            let rate = (dp.link_angle(i).unwrap() - dm.link_angle(i).unwrap()) / (2.0 * h);
            px += link.mass() * u.x;
            py += link.mass() * u.y;
            l += link.mass() * (pos.x * u.y - pos.y * u.x) + link.inertia() * (xi.omega + rate);
        }
        prop_assert!((p.fx - px).abs() < 1e-9 && (p.fy - py).abs() < 1e-9, "{p:?} vs {px} {py}");
        prop_assert!((p.tau - l).abs() < 1e-8, "{} vs {}", p.tau, l);
    }

    /// Inverse dynamics: the torque at each joint from the moment balance of the links behind it
    /// equals that of the links in front of it (which holds only if the forward dynamics is right),
    /// and the work-energy identity sum tau phi' = dKE/dt - sum F.v holds.
    #[test]
    fn torques_balance_and_work_energy(seed in any::<u64>(), n in 2usize..12, t in 0.0f64..2.0) {
        let mut rng = TestRng(seed);
        let chain = random_chain(&mut rng, n);
        let gait = random_wiggle(&mut rng, n - 1);
        let data = data_at(&chain, &gait, t);
        let xi = random_twist(&mut rng);
        let forces = random_forces(&mut rng, n);
        let xi_dot = forward_dynamics(&chain, &data, &xi, &forces).unwrap();
        let mut tau = vec![0.0; n - 1];
        inverse_dynamics(&chain, &data, &xi, &xi_dot, &forces, &mut tau).unwrap();
        let cross = |a: Vector2<f64>, b: Vector2<f64>| a.x * b.y - a.y * b.x;
        let links = chain.links();
        for (k, tau_k) in tau.iter().enumerate() {
            let joint = data.link_position(k).unwrap() + data.link_tangent(k).unwrap() * (0.5 * links[k].length());
            let mut front = 0.0;
            for (i, link) in links.iter().enumerate().skip(k + 1) {
                let a = link_acceleration(&data, i, &xi, &xi_dot).unwrap();
                let rel = data.link_position(i).unwrap() - joint;
                front += cross(rel, a * link.mass() - forces[i])
                    + link.inertia() * (xi_dot.omega + data.link_relative_acceleration(i).unwrap());
            }
            prop_assert!((front - tau_k).abs() < 1e-10 * (1.0 + tau_k.abs()), "joint {k}: {front} vs {tau_k}");
        }
        // Work-energy.
        let power: f64 = tau.iter().zip(data.joint_rates()).map(|(t, r)| t * r).sum();
        let mut ke_rate = 0.0;
        for (i, link) in links.iter().enumerate() {
            let u = link_velocity(&data, i, &xi).unwrap();
            let a = link_acceleration(&data, i, &xi, &xi_dot).unwrap();
            let w = xi.omega + data.link_relative_rate(i).unwrap();
            let wd = xi_dot.omega + data.link_relative_acceleration(i).unwrap();
            ke_rate += link.mass() * u.dot(&a) + link.inertia() * w * wd;
        }
        let env_power = environment_power(&data, &xi, &forces);
        prop_assert!((power - (ke_rate - env_power)).abs() < 1e-10 * (1.0 + power.abs()), "{power} vs {}", ke_rate - env_power);
    }

    /// The local connection A(r) maps r' to the body velocity of zero momentum: xi = -A r' gives
    /// p = 0 (the first equation of (2) with p = 0).
    #[test]
    fn connection_gives_zero_momentum(seed in any::<u64>(), n in 2usize..12, t in 0.0f64..2.0) {
        let mut rng = TestRng(seed);
        let chain = random_chain(&mut rng, n);
        let gait = random_wiggle(&mut rng, n - 1);
        let data = data_at(&chain, &gait, t);
        let a = data.local_connection(&chain);
        let rd = nalgebra::DVector::from_column_slice(data.joint_rates());
        let xi = -(a * rd);
        let p = body_momentum(&data, &Twist::new(xi[0], xi[1], xi[2]));
        prop_assert!(p.fx.abs() < 1e-12 && p.fy.abs() < 1e-12 && p.tau.abs() < 1e-12, "{p:?}");
    }
}

/// A second derivative check: the analytic link accelerations match central differences of the
/// link velocities along a trajectory where xi(t) = xi0 + t xi1.
#[test]
fn link_acceleration_matches_finite_differences() {
    let mut rng = TestRng(7);
    let chain = random_chain(&mut rng, 7);
    let gait = random_wiggle(&mut rng, 6);
    let xi0 = random_twist(&mut rng);
    let xi1 = random_twist(&mut rng);
    let t = 0.4;
    let h = 1e-5;
    // World-frame velocity of link i: integrate the pose with g' = g xi to second order.
    let world_vel = |tt: f64, g: &Pose| {
        let data = data_at(&chain, &gait, tt);
        let xi = xi0 + xi1 * (tt - t);
        (0..chain.link_count())
            .map(|i| g.act_vector(link_velocity(&data, i, &xi).unwrap()))
            .collect::<Vec<_>>()
    };
    let g0 = Pose::identity();
    // Poses at t +- h from the exact exponential of the mean velocity (error O(h^3)).
    let gp = g0.compose(&Pose::exp(&((xi0 + xi1 * (0.5 * h)) * h)));
    let gm = g0.compose(&Pose::exp(&((xi0 - xi1 * (0.5 * h)) * (-h))));
    let (vp, vm) = (world_vel(t + h, &gp), world_vel(t - h, &gm));
    let data = data_at(&chain, &gait, t);
    for i in 0..chain.link_count() {
        let fd = (vp[i] - vm[i]) / (2.0 * h);
        let a = link_acceleration(&data, i, &xi0, &xi1).unwrap();
        assert_relative_eq!(fd, a, epsilon = 1e-5 * (1.0 + a.norm()));
    }
}

fn frictionless(chain: &Chain) -> Environment {
    Environment::uniform(chain, ContactLaw::viscous(0.0, 0.0).unwrap()).unwrap()
}

/// No environment forces and p(0) = 0: p stays 0 and g follows g' = -g A(r) r', integrated here
/// independently with classical RK4 on the connection.
#[test]
fn reconstruction_with_zero_momentum() {
    let mut rng = TestRng(11);
    let chain = random_chain(&mut rng, 9);
    let gait = random_wiggle(&mut rng, 8);
    let acc = Accuracy {
        time_step: Some(1e-3),
        ..Accuracy::default()
    };
    let mut sim = Simulation::new(
        chain.clone(),
        frictionless(&chain),
        gait.clone(),
        acc,
        Pose::identity(),
        InitialVelocity::ZeroMomentum,
    )
    .unwrap();
    let t_end = 1.0;
    for _ in 0..1000 {
        sim.step().unwrap();
        let p = sim.body_momentum();
        assert!(
            p.fx.abs() < 1e-13 && p.fy.abs() < 1e-13 && p.tau.abs() < 1e-14,
            "{p:?}"
        );
    }
    assert_relative_eq!(sim.time(), t_end, epsilon = 1e-9);
    // Independent: RK4 in (x, y, theta) on xi = -A(r) r' with 4000 steps.
    let rate = |tt: f64, q: &nalgebra::Vector3<f64>| {
        let data = data_at(&chain, &gait, tt);
        let a = data.local_connection(&chain);
        let xi = -(a * nalgebra::DVector::from_column_slice(data.joint_rates()));
        let (s, c) = q.z.sin_cos();
        nalgebra::Vector3::new(c * xi[0] - s * xi[1], s * xi[0] + c * xi[1], xi[2])
    };
    let mut q = nalgebra::Vector3::zeros();
    let steps = 4000;
    let h = t_end / steps as f64;
    for k in 0..steps {
        let tt = k as f64 * h;
        let k1 = rate(tt, &q);
        let k2 = rate(tt + 0.5 * h, &(q + k1 * (0.5 * h)));
        let k3 = rate(tt + 0.5 * h, &(q + k2 * (0.5 * h)));
        let k4 = rate(tt + h, &(q + k3 * h));
        q += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    let g = sim.pose();
    let moved = q.xy().norm() + q.z.abs();
    assert!(
        moved > 1e-3,
        "the test gait must actually reorient the body: {q:?}"
    );
    assert!(
        (g.x() - q.x).abs() < 2e-6 && (g.y() - q.y).abs() < 2e-6 && (g.theta() - q.z).abs() < 2e-5,
        "sim {g:?} vs rk4 {q:?}"
    );
}

/// No environment forces: the world-frame linear and angular momentum, summed from the links'
/// velocities, stay constant from any initial velocity.
#[test]
fn momentum_is_conserved_without_forces() {
    let mut rng = TestRng(3);
    let chain = random_chain(&mut rng, 7);
    let gait = random_wiggle(&mut rng, 6);
    let start = Pose::new(0.3, -0.2, 0.7);
    let mut sim = Simulation::new(
        chain.clone(),
        frictionless(&chain),
        gait,
        Accuracy::default(),
        start,
        InitialVelocity::Body(Twist::new(0.05, -0.02, 0.8)),
    )
    .unwrap();
    let total = |sim: &Simulation<Wiggle>| {
        let (mut p, mut l) = (Vector2::zeros(), 0.0);
        for (i, link) in sim.chain().links().iter().enumerate() {
            let v = sim.link_velocity(i).unwrap();
            let pose = sim.link_pose(i).unwrap();
            let x = pose.translation();
            let w = sim.body_velocity().omega + sim.data().link_relative_rate(i).unwrap();
            p += v * link.mass();
            l += link.mass() * (x.x * v.y - x.y * v.x) + link.inertia() * w;
        }
        (p, l)
    };
    let (p0, l0) = total(&sim);
    assert!(p0.norm() > 1e-3);
    for _ in 0..2000 {
        sim.step().unwrap();
    }
    let (p1, l1) = total(&sim);
    assert_relative_eq!(p1, p0, epsilon = 1e-12);
    assert_relative_eq!(l1, l0, epsilon = 1e-12);
}

/// SE(2) equivariance: starting from h.g0 gives h.g(t). With the same steps (fixed-step mode)
/// the step map is equivariant to rounding; under error control the accept/reject decisions can
/// flip by rounding, so the two runs take different steps and agree to their accuracy.
#[test]
fn simulation_is_se2_equivariant() {
    // (accuracy, position bound (m), heading bound (rad)); the error-controlled runs differed by
    // 8e-6 m and 1.2e-4 rad when measured (turning gait, 1.5 cycles, fine sand).
    for (accuracy, bound, angle_bound) in [
        (Accuracy::fixed_steps_per_cycle(6400), 1e-9, 1e-9),
        (
            Accuracy::error_controlled(),
            1e-4 * Chain::prototype_11_link().body_length(),
            1e-3,
        ),
    ] {
        let chain = Chain::prototype_11_link();
        let env = Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law())
            .unwrap();
        let gait =
            gaits::PaperGait::turning_deg(11, 30.0, 1.0, gaits::one_wavelength_phase_lag(11), 5.0)
                .unwrap();
        let g0 = Pose::new(0.01, 0.02, 0.1);
        let h = Pose::new(-1.5, 2.0, 2.4);
        let mut a = Simulation::new(
            chain.clone(),
            env.clone(),
            gait.clone(),
            accuracy,
            g0,
            InitialVelocity::Rest,
        )
        .unwrap();
        let mut b = Simulation::new(
            chain,
            env,
            gait,
            accuracy,
            h.compose(&g0),
            InitialVelocity::Rest,
        )
        .unwrap();
        a.advance_to(1.5).unwrap();
        b.advance_to(1.5).unwrap();
        let expect = h.compose(&a.pose());
        let got = b.pose();
        assert!(
            (expect.x() - got.x()).abs() < bound && (expect.y() - got.y()).abs() < bound,
            "{accuracy:?}: {expect:?} vs {got:?}"
        );
        assert!(
            (expect.cos() - got.cos()).abs() < angle_bound
                && (expect.sin() - got.sin()).abs() < angle_bound,
            "{accuracy:?}: heading {} vs {}",
            expect.theta(),
            got.theta()
        );
        assert!(
            a.pose().translation().norm() > 0.01,
            "the body must have moved"
        );
    }
}

/// Isotropic viscous drag with the same c/m on every link: the world linear momentum decays as
/// P(t) = P(0) exp(-(c/m) t) whatever the shape does (the closed form), so the centre of mass
/// comes to a standstill and there is no net stride.
#[test]
fn isotropic_viscous_drag_brings_the_centre_of_mass_to_rest() {
    let chain = Chain::prototype_11_link();
    let c = 0.22;
    let env = Environment::uniform(&chain, ContactLaw::viscous(c, c).unwrap()).unwrap();
    let gait =
        gaits::PaperGait::forward_deg(11, 30.0, 1.0, gaits::one_wavelength_phase_lag(11)).unwrap();
    let mut sim = Simulation::new(
        chain.clone(),
        env,
        gait,
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Body(Twist::new(0.02, 0.01, 0.0)),
    )
    .unwrap();
    let momentum = |sim: &Simulation<gaits::PaperGait>| {
        (0..11)
            .map(|i| sim.link_velocity(i).unwrap() * chain.links()[i].mass())
            .sum::<Vector2<f64>>()
    };
    let p0 = momentum(&sim);
    let rate = c / chain.links()[0].mass();
    for cycle in 1..=3 {
        sim.advance_to(cycle as f64).unwrap();
        let expect = p0 * (-rate * cycle as f64).exp();
        let got = momentum(&sim);
        assert!(
            (got - expect).norm() < 1e-4 * p0.norm(),
            "cycle {cycle}: {got:?} vs {expect:?}"
        );
    }
    // Net stride over a late cycle: below 1e-6 body lengths.
    sim.advance_to(8.0).unwrap();
    let a = sim.centre_of_mass();
    sim.advance_to(9.0).unwrap();
    let b = sim.centre_of_mass();
    assert!((b - a).norm() < 1e-6 * chain.body_length(), "{:?}", b - a);
}

/// Friction dissipates along a fine-sand run: sum F.v <= 0 at every step.
#[test]
fn environment_dissipates() {
    let chain = Chain::prototype_11_link();
    let env =
        Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law()).unwrap();
    let gait =
        gaits::PaperGait::forward_deg(11, 40.0, 1.0, gaits::one_wavelength_phase_lag(11)).unwrap();
    let mut sim = Simulation::new(
        chain,
        env,
        gait,
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    for _ in 0..1600 {
        sim.step().unwrap();
        let p = environment_power(sim.data(), &sim.body_velocity(), sim.link_forces_body());
        assert!(
            p <= 1e-15,
            "environment power {p} > 0 at t = {}",
            sim.time()
        );
    }
}

/// Bad input gets typed errors.
#[test]
fn bad_input_is_rejected() {
    assert!(matches!(
        Chain::new(vec![Link::plate(0.03, 0.02, 0.03).unwrap()]),
        Err(ChainError::TooFewLinks { links: 1 })
    ));
    assert!(matches!(
        Link::plate(0.03, 0.02, -1.0),
        Err(ChainError::InvalidLink { field: "mass", .. })
    ));
    assert!(matches!(
        Link::plate(f64::NAN, 0.02, 1.0),
        Err(ChainError::InvalidLink {
            field: "length",
            ..
        })
    ));
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.2, 0.2).unwrap()).unwrap();
    let gait = gaits::PaperGait::forward_deg(9, 30.0, 1.0, 0.5).unwrap();
    let err = Simulation::new(
        chain.clone(),
        env.clone(),
        gait,
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap_err();
    assert_eq!(
        err,
        ChainError::JointCountMismatch {
            chain: 10,
            other: 8
        }
    );
    assert!(err.to_string().contains("10 joints"));
    let short = Chain::prototype_8_link();
    assert!(matches!(
        Environment::per_link(&short, vec![ContactLaw::viscous(0.1, 0.1).unwrap(); 3]),
        Err(ChainError::LawCountMismatch { links: 8, laws: 3 })
    ));
    let gait = gaits::PaperGait::forward_deg(11, 30.0, 1.0, 0.5).unwrap();
    let bad = Accuracy {
        steps_per_cycle: Some(1),
        ..Accuracy::default()
    };
    assert!(matches!(
        Simulation::new(
            chain,
            env,
            gait,
            bad,
            Pose::identity(),
            InitialVelocity::Rest
        ),
        Err(ChainError::InvalidOption { .. })
    ));
    let _ = Matrix3::<f64>::identity();
}
