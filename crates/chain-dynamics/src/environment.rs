//! Environment forces on every link, and the external wrench they exert on the body.

use std::sync::Arc;

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use resistive_friction::{
    ContactLaw, FrictionLaw, LinkEnvironment, Regularization, STANDARD_GRAVITY,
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
    ///
    /// # Errors
    /// As [`per_link`](Self::per_link).
    pub fn uniform(chain: &Chain, law: ContactLaw) -> Result<Self, ChainError> {
        Self::per_link(chain, vec![law; chain.link_count()])
    }

    /// One contact law per link, tail (link 0) first (standard gravity 9.81 m/s^2).
    ///
    /// # Errors
    /// [`ChainError::LawCountMismatch`] if `laws.len() != N`; [`ChainError::Friction`] if a
    /// law rejects its link's mass.
    pub fn per_link(chain: &Chain, laws: Vec<ContactLaw>) -> Result<Self, ChainError> {
        Self::check_count(chain, laws.len())?;
        let links = laws
            .into_iter()
            .zip(chain.links())
            .map(|(law, link)| LinkEnvironment::new(law, link.mass()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            links: links.into(),
        })
    }

    /// The same law of any kind (a user's [`FrictionLaw`]) on every link of `chain` (standard
    /// gravity 9.81 m/s^2); the links share it.
    ///
    /// # Errors
    /// As [`from_laws`](Self::from_laws).
    pub fn uniform_law(chain: &Chain, law: Arc<dyn FrictionLaw>) -> Result<Self, ChainError> {
        Self::from_laws(chain, vec![law; chain.link_count()])
    }

    /// One law of any kind (a user's [`FrictionLaw`], or a shipped law as
    /// `Arc::new(PreparedContactLaw::new(law)?)`) per link, tail (link 0) first, under standard
    /// gravity 9.81 m/s^2.
    ///
    /// # Errors
    /// [`ChainError::LawCountMismatch`] if `laws.len() != N`; [`ChainError::Friction`] if a
    /// law's [`FrictionLaw::validate`] fails or it rejects its link's mass.
    pub fn from_laws(chain: &Chain, laws: Vec<Arc<dyn FrictionLaw>>) -> Result<Self, ChainError> {
        Self::check_count(chain, laws.len())?;
        let links = laws
            .into_iter()
            .zip(chain.links())
            .map(|(law, link)| LinkEnvironment::with_law(law, link.mass(), STANDARD_GRAVITY))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            links: links.into(),
        })
    }

    /// One bound link environment per link, tail first (each with its own mass and gravity).
    ///
    /// # Errors
    /// [`ChainError::LawCountMismatch`] if `links.len() != N`.
    pub fn from_link_environments(
        chain: &Chain,
        links: Vec<LinkEnvironment>,
    ) -> Result<Self, ChainError> {
        Self::check_count(chain, links.len())?;
        Ok(Self {
            links: links.into(),
        })
    }

    fn check_count(chain: &Chain, laws: usize) -> Result<(), ChainError> {
        if laws != chain.link_count() {
            return Err(ChainError::LawCountMismatch {
                links: chain.link_count(),
                laws,
            });
        }
        Ok(())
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

/// [`wrench_and_jacobian`] with, if `lag` is given, every law's velocity-weakening part taken at
/// the links' lagged local velocities `lag[i]` (see [`FrictionLaw::force_and_jacobian_lagged`]).
pub(crate) fn wrench_and_jacobian_lagged(
    env: &Environment,
    reg: &Regularization,
    data: &ChainData,
    xi: &Vector3<f64>,
    lag: Option<&[Vector2<f64>]>,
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
        let (fl, dl) = match lag {
            Some(lag) => link.force_and_jacobian_lagged(&local, &lag[i], reg),
            None => link.force_and_jacobian(&local, reg),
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
