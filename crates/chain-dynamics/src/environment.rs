//! Environment forces on every link, and the external wrench they exert on the body.

use std::sync::Arc;

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use resistive_friction::{
    ContactLaw, DirectionalLaw, LinkEnvironment, Regularization, STRIBECK_EXP_CUTOFF,
};

use crate::kinematics::{ChainData, cross, perp};
use crate::{Chain, ChainError};

/// The resistive environment of a chain: one contact law per link, bound to that link's mass.
///
/// How the set-valued Coulomb-type laws are treated at zero velocity is a solver setting, not a
/// property of the substrate: see [`Accuracy::regularization`](crate::Accuracy).
///
/// Cheap to clone (the per-link laws live behind an `Arc`).
#[derive(Clone, Debug)]
pub struct Environment {
    links: Arc<[LinkEnvironment]>,
}

impl Environment {
    /// The same contact law on every link of `chain` (standard gravity 9.81 m/s^2).
    pub fn uniform(chain: &Chain, law: ContactLaw) -> Result<Self, ChainError> {
        Self::per_link(chain, vec![law; chain.link_count()])
    }

    /// One contact law per link, tail (link 0) first.
    ///
    /// # Errors
    /// [`ChainError::LawCountMismatch`] if `laws.len() != N`; [`ChainError::Friction`] if a
    /// law rejects its link's mass.
    pub fn per_link(chain: &Chain, laws: Vec<ContactLaw>) -> Result<Self, ChainError> {
        if laws.len() != chain.link_count() {
            return Err(ChainError::LawCountMismatch {
                links: chain.link_count(),
                laws: laws.len(),
            });
        }
        let links = laws
            .into_iter()
            .zip(chain.links())
            .map(|(law, link)| LinkEnvironment::new(law, link.mass()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            links: links.into(),
        })
    }

    /// The per-link environments, tail first.
    pub fn links(&self) -> &[LinkEnvironment] {
        &self.links
    }

    /// Number of links this environment is for.
    pub fn link_count(&self) -> usize {
        self.links.len()
    }
}

/// The external wrench `f` (body frame, about the central link's centre) the environment exerts at
/// body velocity `xi`, and its Jacobian `df/dxi` (3 x 3), writing every link's force (body frame,
/// N) into `forces`.
pub(crate) fn wrench_and_jacobian(
    env: &Environment,
    reg: &Regularization,
    data: &ChainData,
    xi: &Vector3<f64>,
    forces: &mut [Vector2<f64>],
) -> (Vector3<f64>, Matrix3<f64>) {
    wrench_and_jacobian_lagged(env, reg, data, xi, None, forces)
}

/// A separable law with its Coulomb-type magnitude fixed for one time step: per direction
/// (tangential, normal) and side (v >= 0, v < 0), `F = -sat(v / eps) magnitude - c v`.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Frozen {
    /// Whether the link's law is separable (otherwise it is evaluated as it is).
    separable: bool,
    /// `[direction][side]` magnitudes (N).
    magnitude: [[f64; 2]; 2],
    /// `[direction][side]` viscous coefficients (kg/s).
    viscous: [[f64; 2]; 2],
}

/// Freeze every separable law at the links' previous local velocities `lag` (`(v_T, v_N)`):
/// the general law's Stribeck factor `mu + (sigma - mu) exp(-|3 v/(2 v_b)|^3)` is evaluated there
/// once per step (semi-implicit stiction); viscous and Coulomb laws are frozen exactly.
pub(crate) fn freeze(env: &Environment, lag: &[Vector2<f64>], out: &mut [Frozen]) {
    for ((link, v), frozen) in env.links.iter().zip(lag).zip(out.iter_mut()) {
        let ContactLaw::Separable { tangential, normal } = link.law() else {
            frozen.separable = false;
            continue;
        };
        frozen.separable = true;
        let weight = link.weight();
        for (d, (law, v_lag)) in [(tangential, v.x), (normal, v.y)].into_iter().enumerate() {
            let (magnitude, viscous) = match law {
                DirectionalLaw::Viscous { c } => ([0.0; 2], [*c; 2]),
                DirectionalLaw::Coulomb { mu } => ([mu * weight; 2], [0.0; 2]),
                DirectionalLaw::General(g) => {
                    let factor = |side: &resistive_friction::StribeckParams| {
                        let x = (1.5 * v_lag / side.v_b).abs();
                        let x3 = x * x * x;
                        let e = if x3 > STRIBECK_EXP_CUTOFF {
                            0.0
                        } else {
                            (-x3).exp()
                        };
                        weight * (side.mu + (side.sigma - side.mu) * e)
                    };
                    (
                        [factor(&g.positive), factor(&g.negative)],
                        [g.positive.c, g.negative.c],
                    )
                }
                // A directional law added to `resistive-friction` later: evaluate the link as is.
                #[allow(unreachable_patterns)]
                _ => {
                    frozen.separable = false;
                    ([0.0; 2], [0.0; 2])
                }
            };
            frozen.magnitude[d] = magnitude;
            frozen.viscous[d] = viscous;
        }
    }
}

#[inline]
fn frozen_directional(magnitude: &[f64; 2], viscous: &[f64; 2], v: f64, eps: f64) -> (f64, f64) {
    let side = usize::from(v < 0.0);
    let (m, c) = (magnitude[side], viscous[side]);
    if v.abs() < eps {
        (-(v / eps) * m - c * v, -m / eps - c)
    } else {
        (-v.signum() * m - c * v, -c)
    }
}

/// [`wrench_and_jacobian`] with, if `frozen` is given, every separable law evaluated in its
/// frozen form (see [`freeze`]).
pub(crate) fn wrench_and_jacobian_lagged(
    env: &Environment,
    reg: &Regularization,
    data: &ChainData,
    xi: &Vector3<f64>,
    frozen: Option<&[Frozen]>,
    forces: &mut [Vector2<f64>],
) -> (Vector3<f64>, Matrix3<f64>) {
    let mut f = Vector3::zeros();
    let mut jac = Matrix3::zeros();
    for (i, link) in env.links.iter().enumerate() {
        let t = data.tangent[i];
        let n = perp(t);
        let p = data.pos[i];
        let u = data.link_velocity_body(i, xi);
        let local = Vector2::new(u.dot(&t), u.dot(&n));
        let (fl, dl) = match frozen.map(|f| &f[i]) {
            Some(fz) if fz.separable => {
                let eps = reg.velocity_scale();
                let (ft, dt) = frozen_directional(&fz.magnitude[0], &fz.viscous[0], local.x, eps);
                let (fnn, dn) = frozen_directional(&fz.magnitude[1], &fz.viscous[1], local.y, eps);
                (Vector2::new(ft, fnn), Matrix2::new(dt, 0.0, 0.0, dn))
            }
            _ => link.force_and_jacobian(&local, reg),
        };
        let fb = t * fl.x + n * fl.y;
        forces[i] = fb;
        f += Vector3::new(fb.x, fb.y, cross(p, fb));
        // dF_body/du_body = R D R^T with R = [t n].
        let r = Matrix2::new(t.x, n.x, t.y, n.y);
        let d = r * dl * r.transpose();
        // du/dxi = G = [I2 | J p]; df/dxi = G^T d G.
        let jp = perp(p);
        let dg2 = d * jp; // d * column 3 of G
        // G^T d G blocks.
        jac[(0, 0)] += d[(0, 0)];
        jac[(0, 1)] += d[(0, 1)];
        jac[(1, 0)] += d[(1, 0)];
        jac[(1, 1)] += d[(1, 1)];
        jac[(0, 2)] += dg2.x;
        jac[(1, 2)] += dg2.y;
        let row = jp.transpose() * d; // (Jp)^T d
        jac[(2, 0)] += row[(0, 0)];
        jac[(2, 1)] += row[(0, 1)];
        jac[(2, 2)] += jp.dot(&dg2);
    }
    (f, jac)
}

/// The external wrench only (no Jacobian), writing the link forces (body frame) into `forces`.
pub(crate) fn wrench(
    env: &Environment,
    reg: &Regularization,
    data: &ChainData,
    xi: &Vector3<f64>,
    forces: &mut [Vector2<f64>],
) -> Vector3<f64> {
    let mut f = Vector3::zeros();
    for (i, link) in env.links.iter().enumerate() {
        let t = data.tangent[i];
        let n = perp(t);
        let u = data.link_velocity_body(i, xi);
        let fl = link.force(&Vector2::new(u.dot(&t), u.dot(&n)), reg);
        let fb = t * fl.x + n * fl.y;
        forces[i] = fb;
        f += Vector3::new(fb.x, fb.y, cross(data.pos[i], fb));
    }
    f
}

/// Every link's centre velocity in its own frame, `(v_T, v_N)` (m/s), into `out`.
pub(crate) fn local_velocities(data: &ChainData, xi: &Vector3<f64>, out: &mut [Vector2<f64>]) {
    for (i, o) in out.iter_mut().enumerate() {
        let t = data.tangent[i];
        let u = data.link_velocity_body(i, xi);
        *o = Vector2::new(u.dot(&t), u.dot(&perp(t)));
    }
}
