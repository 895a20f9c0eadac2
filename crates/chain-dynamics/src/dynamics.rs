//! Equations of motion at one instant: forward dynamics in two independent formulations,
//! inverse dynamics (joint torques), energy and momentum.
//!
//! All quantities are in the central link's body frame. Link forces are given per link as plane
//! vectors in that frame (N), applied at the link's centre of mass.

use lie_se2::{Twist, Wrench};
use nalgebra::{Matrix3, Vector2, Vector3};
use resistive_friction::Regularization;

use crate::kinematics::{ChainData, cross};
use crate::{Chain, ChainError, Environment, environment};

pub(crate) fn twist_vec(xi: &Twist) -> Vector3<f64> {
    Vector3::new(xi.vx, xi.vy, xi.omega)
}

pub(crate) fn vec_twist(v: &Vector3<f64>) -> Twist {
    Twist::new(v.x, v.y, v.z)
}

pub(crate) fn vec_wrench(v: &Vector3<f64>) -> Wrench {
    Wrench::new(v.x, v.y, v.z)
}

fn check_forces(chain: &Chain, forces: &[Vector2<f64>]) -> Result<(), ChainError> {
    if forces.len() != chain.link_count() {
        return Err(ChainError::LawCountMismatch {
            links: chain.link_count(),
            laws: forces.len(),
        });
    }
    Ok(())
}

/// The body momentum `p = I(r) xi + B(r) r'` (the paper's `p = d l / d xi`), in the body frame.
pub fn body_momentum(data: &ChainData, xi: &Twist) -> Wrench {
    vec_wrench(&(data.inertia * twist_vec(xi) + data.shape_momentum))
}

/// The environment's forces on every link (body frame, N, written into `forces`, length `N`),
/// regularised with `regularization` at zero velocity, and their wrench on the body about the central link's centre, at body velocity `xi`.
pub fn external_wrench(
    env: &Environment,
    regularization: &Regularization,
    data: &ChainData,
    xi: &Twist,
    forces: &mut [Vector2<f64>],
) -> Result<Wrench, ChainError> {
    if forces.len() != env.link_count() || data.pos.len() != env.link_count() {
        return Err(ChainError::LawCountMismatch {
            links: data.pos.len(),
            laws: forces.len(),
        });
    }
    Ok(vec_wrench(&environment::wrench(
        env,
        regularization,
        data,
        &twist_vec(xi),
        forces,
    )))
}

pub(crate) fn forward_dynamics_vec(
    chain: &Chain,
    data: &ChainData,
    xi: &Vector3<f64>,
    f: &Vector3<f64>,
) -> Vector3<f64> {
    // I xi' = f - sum_i G_i^T m_i a0_i - sum_i J_i alpha''_i e3, with a0_i the acceleration of
    // link i's centre at xi' = 0.
    let zero = Vector3::zeros();
    let mut rhs = *f;
    for (i, link) in chain.links().iter().enumerate() {
        let a0 = data.link_acceleration_body(i, xi, &zero) * link.mass();
        rhs.x -= a0.x;
        rhs.y -= a0.y;
        rhs.z -= cross(data.pos[i], a0) + link.inertia() * data.alpha_dd[i];
    }
    solve_spd(&data.inertia, &rhs)
}

/// Solve `m x = rhs` for the symmetric positive definite 3 x 3 `m` (Cholesky).
pub(crate) fn solve_spd(m: &Matrix3<f64>, rhs: &Vector3<f64>) -> Vector3<f64> {
    match m.cholesky() {
        Some(ch) => ch.solve(rhs),
        None => m
            .lu()
            .solve(rhs)
            .unwrap_or_else(|| Vector3::repeat(f64::NAN)),
    }
}

/// Forward dynamics by Newton-Euler on the whole body: the body acceleration `xi'` for body
/// velocity `xi` under the link forces `forces` (body frame, N, one per link).
///
/// The group block of the Newton-Euler equations: `sum_i (m_i a_i, m_i p_i x a_i + J_i (omega' +
/// alpha''_i)) = (sum_i F_i, sum_i p_i x F_i)` with `a_i = G_i xi' + a0_i`, solved for `xi'`.
pub fn forward_dynamics(
    chain: &Chain,
    data: &ChainData,
    xi: &Twist,
    forces: &[Vector2<f64>],
) -> Result<Twist, ChainError> {
    check_forces(chain, forces)?;
    let f = sum_wrench(data, forces);
    Ok(vec_twist(&forward_dynamics_vec(
        chain,
        data,
        &twist_vec(xi),
        &f,
    )))
}

fn sum_wrench(data: &ChainData, forces: &[Vector2<f64>]) -> Vector3<f64> {
    forces
        .iter()
        .zip(&data.pos)
        .fold(Vector3::zeros(), |acc, (fb, p)| {
            acc + Vector3::new(fb.x, fb.y, cross(*p, *fb))
        })
}

/// Forward dynamics by the paper's reduced momentum equation (2): with `p = I(r) xi + B(r) r'`,
/// `p' = ad*_xi p + f` gives `I xi' = ad*_xi p + f - I' xi - (B r')'`.
///
/// `I'` and `(B r')'` are the derivatives of the locked inertia and shape momentum along the
/// shape motion. This is an independent formulation of [`forward_dynamics`]: the two agree for
/// every state (a test in this crate checks it).
pub fn forward_dynamics_reduced(
    chain: &Chain,
    data: &ChainData,
    xi: &Twist,
    forces: &[Vector2<f64>],
) -> Result<Twist, ChainError> {
    check_forces(chain, forces)?;
    let f = sum_wrench(data, forces);
    let mut i_dot = Matrix3::zeros();
    let mut b_dot = Vector3::zeros();
    for (i, link) in chain.links().iter().enumerate() {
        let m = link.mass();
        let p = data.pos[i];
        let pd = data.vel[i];
        let pdd = data.acc[i];
        i_dot[(0, 2)] -= m * pd.y;
        i_dot[(1, 2)] += m * pd.x;
        i_dot[(2, 2)] += 2.0 * m * p.dot(&pd);
        b_dot += Vector3::new(
            m * pdd.x,
            m * pdd.y,
            m * cross(p, pdd) + link.inertia() * data.alpha_dd[i],
        );
    }
    i_dot[(2, 0)] = i_dot[(0, 2)];
    i_dot[(2, 1)] = i_dot[(1, 2)];
    let x = twist_vec(xi);
    let p = body_momentum(data, xi);
    let coad = xi.coad(&p);
    let rhs = Vector3::new(coad.fx, coad.fy, coad.tau) + f - i_dot * x - b_dot;
    Ok(vec_twist(&solve_spd(&data.inertia, &rhs)))
}

/// Inverse dynamics: the joint torques `tau` (N m, written into `torques`, length `N - 1`) that
/// realise the current shape motion `(r, r', r'')` while the body moves with `xi`, `xi'` under
/// the link forces `forces` (body frame, N).
///
/// `tau_k` is the torque link `k` exerts on link `k + 1` at joint `k` (positive counter-clockwise,
/// so `tau_k phi_k' > 0` is power delivered by the actuator). It is the moment balance of the
/// links behind the joint about the joint: `tau_k = sum_{i <= k} [(p_i - o_k) x (F_i - m_i a_i) -
/// J_i (omega' + alpha''_i)]`, evaluated by one sweep from the tail (O(N)).
pub fn inverse_dynamics(
    chain: &Chain,
    data: &ChainData,
    xi: &Twist,
    xi_dot: &Twist,
    forces: &[Vector2<f64>],
    torques: &mut [f64],
) -> Result<(), ChainError> {
    check_forces(chain, forces)?;
    if torques.len() != chain.joint_count() {
        return Err(ChainError::JointCountMismatch {
            chain: chain.joint_count(),
            other: torques.len(),
        });
    }
    inverse_dynamics_vec(
        chain,
        data,
        &twist_vec(xi),
        &twist_vec(xi_dot),
        forces,
        torques,
    );
    Ok(())
}

pub(crate) fn inverse_dynamics_vec(
    chain: &Chain,
    data: &ChainData,
    xi: &Vector3<f64>,
    xi_dot: &Vector3<f64>,
    forces: &[Vector2<f64>],
    torques: &mut [f64],
) {
    let links = chain.links();
    // Running sums over links 0..=k of the net force F_i - m_i a_i and of its moment about the
    // body origin minus the rotational inertia term.
    let mut s_force = Vector2::zeros();
    let mut s_moment = 0.0;
    for k in 0..links.len() - 1 {
        let link = &links[k];
        let a = data.link_acceleration_body(k, xi, xi_dot);
        let net = forces[k] - a * link.mass();
        s_force += net;
        s_moment += cross(data.pos[k], net) - link.inertia() * (xi_dot.z + data.alpha_dd[k]);
        let joint = data.pos[k] + data.tangent[k] * (0.5 * link.length());
        torques[k] = s_moment - cross(joint, s_force);
    }
}

/// Kinetic energy `1/2 sum_i (m_i |u_i|^2 + J_i (omega + alpha'_i)^2)` (J).
pub fn kinetic_energy(chain: &Chain, data: &ChainData, xi: &Twist) -> f64 {
    let x = twist_vec(xi);
    chain
        .links()
        .iter()
        .enumerate()
        .map(|(i, link)| {
            let u = data.link_velocity_body(i, &x);
            let w = x.z + data.alpha_d[i];
            0.5 * (link.mass() * u.norm_squared() + link.inertia() * w * w)
        })
        .sum()
}

/// Power the environment delivers to the body, `sum_i F_i . u_i` (W; never positive for a
/// dissipative law).
pub fn environment_power(data: &ChainData, xi: &Twist, forces: &[Vector2<f64>]) -> f64 {
    let x = twist_vec(xi);
    forces
        .iter()
        .enumerate()
        .map(|(i, f)| f.dot(&data.link_velocity_body(i, &x)))
        .sum()
}

/// The absolute velocity of link `i`'s centre for body velocity `xi`, in the body frame (m/s).
pub fn link_velocity(data: &ChainData, i: usize, xi: &Twist) -> Option<Vector2<f64>> {
    (i < data.pos.len()).then(|| data.link_velocity_body(i, &twist_vec(xi)))
}

/// The absolute acceleration of link `i`'s centre for body velocity `xi` and acceleration `xi'`,
/// in the body frame (m/s^2).
pub fn link_acceleration(
    data: &ChainData,
    i: usize,
    xi: &Twist,
    xi_dot: &Twist,
) -> Option<Vector2<f64>> {
    (i < data.pos.len()).then(|| data.link_acceleration_body(i, &twist_vec(xi), &twist_vec(xi_dot)))
}
