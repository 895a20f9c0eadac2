//! The prescribed-shape model as a first-order system of six states, for one-step methods
//! ([`crate::radau`]): `y = (c_x, c_y, th, P_x, P_y, L)` with `c` the chain's centre of mass
//! (world, m), `th` the central link's heading (rad, unwrapped), `P` the world linear momentum
//! (N s) and `L` the angular momentum about the centre of mass (N m s). Then
//!
//! ```text
//! c' = P / M,   th' = omega,   P' = R(th) F,   L' = tau - c_b x F
//! ```
//!
//! with `(F, tau)` the environment's wrench in the body frame about the central link's centre,
//! `c_b` the centre of mass in the body frame, and the body velocity `xi` recovered from the
//! body momentum `p = (R^T P, L + c_b x R^T P) = I(r) xi + b(r)` (model page §2). Every
//! right-hand side is smooth in `y` where the laws are: the pose is integrated at the method's
//! order, not by the trapezoidal rule of the multistep step.

use gaits::ShapeTrajectory;
use lie_se2::Pose;
use nalgebra::{Matrix3, Vector2, Vector3};
use resistive_friction::Regularization;

use crate::dynamics::solve_spd;
use crate::environment::{wrench, wrench_and_jacobian};
use crate::kinematics::{ChainData, cross};
use crate::radau::{Jacobian6, OdeSystem, State6};
use crate::{Chain, ChainError, Environment};

/// The shapes at a step's three stage times, kept while the step is retried at the same size.
#[derive(Clone, Debug)]
pub(crate) struct StageShapes {
    slots: [ChainData; 3],
    times: [f64; 3],
    next: usize,
}

impl StageShapes {
    pub(crate) fn new(chain: &Chain) -> Self {
        Self {
            slots: std::array::from_fn(|_| ChainData::new(chain)),
            times: [f64::NAN; 3],
            next: 0,
        }
    }

    /// Forgets every shape (the gait changed).
    pub(crate) fn clear(&mut self) {
        self.times = [f64::NAN; 3];
    }

    /// The slot holding the shape at `t`, if one does.
    pub(crate) fn find(&self, t: f64) -> Option<usize> {
        self.times.iter().position(|&s| s == t)
    }

    /// Swaps the shape of slot `k` with `data` (the simulation's current shape), so that the
    /// step's end shape becomes the current one without a copy.
    pub(crate) fn swap_into(&mut self, k: usize, data: &mut ChainData) {
        std::mem::swap(&mut self.slots[k], data);
        self.times[k] = f64::NAN;
    }

    fn load<G: ShapeTrajectory>(
        &mut self,
        chain: &Chain,
        gait: &G,
        t: f64,
    ) -> Result<usize, ChainError> {
        if let Some(k) = self.find(t) {
            return Ok(k);
        }
        let k = self.next;
        self.next = (self.next + 1) % 3;
        self.times[k] = f64::NAN;
        self.slots[k].load_shape(chain, gait, t)?;
        self.times[k] = t;
        Ok(k)
    }
}

/// The body velocity and the heading's `(cos, sin)` at state `y` for shape `data`.
pub(crate) fn body_velocity(data: &ChainData, y: &State6) -> (Vector3<f64>, (f64, f64)) {
    let (s, c) = y[2].sin_cos();
    let lin = Vector2::new(c * y[3] + s * y[4], -s * y[3] + c * y[4]);
    let p = Vector3::new(lin.x, lin.y, y[5] + cross(data.com, lin));
    (solve_spd(&data.inertia, &(p - data.shape_momentum)), (c, s))
}

/// The state of a chain with shape `data` whose central link is at `pose` (heading `heading`,
/// unwrapped) moving with body velocity `xi`.
pub(crate) fn state_of(data: &ChainData, pose: &Pose, heading: f64, xi: &Vector3<f64>) -> State6 {
    let p = data.inertia * xi + data.shape_momentum;
    let lin = Vector2::new(p.x, p.y);
    let angular = p.z - cross(data.com, lin);
    let (s, c) = heading.sin_cos();
    let com = pose.act_point(data.com);
    State6::new(
        com.x,
        com.y,
        heading,
        c * lin.x - s * lin.y,
        s * lin.x + c * lin.y,
        angular,
    )
}

/// The central link's pose at state `y` for shape `data`.
pub(crate) fn pose_of(data: &ChainData, y: &State6) -> Pose {
    let (s, c) = y[2].sin_cos();
    let cb = data.com;
    Pose::new(
        y[0] - (c * cb.x - s * cb.y),
        y[1] - (s * cb.x + c * cb.y),
        y[2],
    )
}

/// The system at one step: the model's parts borrowed from the simulation.
pub(crate) struct ChainSystem<'a, G> {
    pub(crate) chain: &'a Chain,
    pub(crate) env: &'a Environment,
    pub(crate) gait: &'a G,
    pub(crate) reg: &'a Regularization,
    /// The shape at `current_time` (the step's start).
    pub(crate) current: &'a ChainData,
    pub(crate) current_time: f64,
    pub(crate) stages: &'a mut StageShapes,
    /// Link forces of the last evaluation (body frame).
    pub(crate) forces: &'a mut [Vector2<f64>],
    pub(crate) evaluations: u64,
}

impl<G: ShapeTrajectory> ChainSystem<'_, G> {
    fn shape(&mut self, t: f64) -> Result<Option<usize>, ChainError> {
        if t == self.current_time {
            return Ok(None);
        }
        self.stages.load(self.chain, self.gait, t).map(Some)
    }

    /// The right-hand side and the body velocity and wrench there.
    pub(crate) fn evaluate(
        &mut self,
        t: f64,
        y: &State6,
    ) -> Result<(State6, Vector3<f64>, Vector3<f64>), ChainError> {
        let slot = self.shape(t)?;
        let data = match slot {
            None => self.current,
            Some(k) => &self.stages.slots[k],
        };
        self.evaluations += 1;
        let (xi, (c, s)) = body_velocity(data, y);
        let f = wrench(self.env, self.reg, data, &xi, self.forces);
        let m = self.chain.total_mass();
        let tau = f.z - cross(data.com, Vector2::new(f.x, f.y));
        let dy = State6::new(
            y[3] / m,
            y[4] / m,
            xi.z,
            c * f.x - s * f.y,
            s * f.x + c * f.y,
            tau,
        );
        Ok((dy, xi, f))
    }
}

impl<G: ShapeTrajectory> OdeSystem for ChainSystem<'_, G> {
    fn rhs(&mut self, t: f64, y: &State6) -> Result<State6, ChainError> {
        self.evaluate(t, y).map(|(dy, _, _)| dy)
    }

    fn jacobian(&mut self, t: f64, y: &State6) -> Result<Jacobian6, ChainError> {
        let slot = self.shape(t)?;
        let data = match slot {
            None => self.current,
            Some(k) => &self.stages.slots[k],
        };
        self.evaluations += 1;
        let (xi, (c, s)) = body_velocity(data, y);
        let (f, df) = wrench_and_jacobian(self.env, self.reg, data, &xi, self.forces);
        let cb = data.com;
        let lin = Vector2::new(c * y[3] + s * y[4], -s * y[3] + c * y[4]);
        // d p / d y (3 x 6; the position columns are zero): p_lin = R^T P,
        // p_ang = L + c_b x p_lin.
        let mut dp = nalgebra::Matrix3x6::<f64>::zeros();
        // d p_lin / d th = (p_lin.y, -p_lin.x).
        let dlin_dth = Vector2::new(lin.y, -lin.x);
        dp[(0, 2)] = dlin_dth.x;
        dp[(1, 2)] = dlin_dth.y;
        dp[(2, 2)] = cross(cb, dlin_dth);
        // d p_lin / d P = R^T.
        let rt = [[c, s], [-s, c]];
        for (j, col) in [3, 4].into_iter().enumerate() {
            dp[(0, col)] = rt[0][j];
            dp[(1, col)] = rt[1][j];
            dp[(2, col)] = cb.x * rt[1][j] - cb.y * rt[0][j];
        }
        dp[(2, 5)] = 1.0;
        let inverse = data
            .inertia
            .try_inverse()
            .unwrap_or_else(|| Matrix3::repeat(f64::NAN));
        let dxi = inverse * dp;
        let dfy = df * dxi;
        let m = self.chain.total_mass();
        let mut j = Jacobian6::zeros();
        j[(0, 3)] = 1.0 / m;
        j[(1, 4)] = 1.0 / m;
        for col in 0..6 {
            j[(2, col)] = dxi[(2, col)];
            // P' = R F: d/dy = R dF/dy (+ dR/dth F in the heading's column).
            j[(3, col)] = c * dfy[(0, col)] - s * dfy[(1, col)];
            j[(4, col)] = s * dfy[(0, col)] + c * dfy[(1, col)];
            j[(5, col)] = dfy[(2, col)] - (cb.x * dfy[(1, col)] - cb.y * dfy[(0, col)]);
        }
        j[(3, 2)] += -(s * f.x + c * f.y);
        j[(4, 2)] += c * f.x - s * f.y;
        Ok(j)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
    use resistive_friction::ContactLaw;

    const N: usize = 11;

    fn robot() -> (Chain, Environment, PaperGait) {
        let chain = Chain::prototype_11_link();
        let law = ContactLaw::coulomb_box(0.44, 0.22).unwrap();
        let env = Environment::uniform(&chain, law).unwrap();
        let gait = PaperGait::forward_deg(N, 30.0, 1.0, one_wavelength_phase_lag(N)).unwrap();
        (chain, env, gait)
    }

    #[test]
    fn state_and_pose_round_trip() {
        let (chain, _, gait) = robot();
        let mut data = ChainData::new(&chain);
        {
            let (r, rd, rdd) = data.shape_buffers();
            gait.evaluate(0.3, r, rd, rdd).unwrap();
        }
        data.update(&chain);
        let pose = Pose::new(0.4, -1.2, 0.7 + 4.0 * std::f64::consts::PI);
        let xi = Vector3::new(0.05, -0.02, 0.3);
        let y = state_of(&data, &pose, pose.theta(), &xi);
        let back = pose_of(&data, &y);
        assert_relative_eq!(back.x(), pose.x(), epsilon = 1e-12);
        assert_relative_eq!(back.y(), pose.y(), epsilon = 1e-12);
        assert_relative_eq!(back.theta(), pose.theta(), epsilon = 1e-12);
        let (v, _) = body_velocity(&data, &y);
        assert_relative_eq!(v, xi, epsilon = 1e-12);
    }

    #[test]
    fn the_jacobian_matches_central_differences() {
        let (chain, env, gait) = robot();
        let reg = Regularization::new(0.05).unwrap();
        let mut data = ChainData::new(&chain);
        {
            let (r, rd, rdd) = data.shape_buffers();
            gait.evaluate(0.3, r, rd, rdd).unwrap();
        }
        data.update(&chain);
        let mut stages = StageShapes::new(&chain);
        let mut forces = vec![Vector2::zeros(); N];
        let mut sys = ChainSystem {
            chain: &chain,
            env: &env,
            gait: &gait,
            reg: &reg,
            current: &data,
            current_time: 0.3,
            stages: &mut stages,
            forces: &mut forces,
            evaluations: 0,
        };
        let pose = Pose::new(0.4, -1.2, 0.7);
        // Slow enough that every link is inside the wide band (smooth there).
        let y = state_of(&data, &pose, 0.7, &Vector3::new(0.004, -0.002, 0.01));
        let j = sys.jacobian(0.3, &y).unwrap();
        for col in 0..6 {
            let d = 1e-7 * (1.0 + y[col].abs());
            let (mut yp, mut ym) = (y, y);
            yp[col] += d;
            ym[col] -= d;
            let fd = (sys.rhs(0.3, &yp).unwrap() - sys.rhs(0.3, &ym).unwrap()) / (2.0 * d);
            for row in 0..6 {
                assert_relative_eq!(j[(row, col)], fd[row], epsilon = 1e-5, max_relative = 1e-5);
            }
        }
    }
}
