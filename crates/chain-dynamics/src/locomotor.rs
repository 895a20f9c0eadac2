//! One interface over the dynamic and the quasi-static models, for code that measures motion.

use gaits::ShapeTrajectory;
use lie_se2::Pose;
use nalgebra::Vector2;

use crate::{Chain, ChainData, ChainError, QuasiStatic, RunStats, Simulation};

/// A time-stepping model of a chain's locomotion: [`Simulation`] (full dynamics) or
/// [`QuasiStatic`] (inertia-free). Metrics and sweeps are written against this trait.
pub trait Locomotor {
    /// Advance by one nominal step.
    fn step(&mut self) -> Result<(), ChainError>;
    /// Advance to `t_end` (s), landing on it exactly.
    fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError>;
    /// Advance by one step that does not pass `t_end` (s) (nothing if `t_end <= time()`): the
    /// steps a caller samples at to integrate along the run. Default: one nominal step, cut at
    /// `t_end`.
    fn step_towards(&mut self, t_end: f64) -> Result<(), ChainError> {
        let t = (self.time() + self.nominal_step()).min(t_end);
        self.advance_to(t)
    }
    /// The run's work and accuracy record, if the model keeps one (default: `None`).
    fn run_stats(&self) -> Option<RunStats> {
        None
    }
    /// The momentum relaxation time (s) of the body in its environment, if the model has
    /// inertia: [`Environment::momentum_relaxation_time`](crate::Environment::momentum_relaxation_time)
    /// at the speed of one body length per time scale (the period). How long the transient from
    /// the start state takes to die out, for a steady-state search. Default `None` (no inertia,
    /// as in [`QuasiStatic`], or not known).
    fn relaxation_time(&self) -> Option<f64> {
        None
    }
    /// Calls `f` with the model as it was at time `t` inside its last step (`t` strictly
    /// between the step's start and [`time`](Self::time)), from the integrator's dense output,
    /// and returns `Ok(true)`; `Ok(false)`, without calling `f`, if the model has no dense
    /// output there. Callers that integrate along the run (cycle means) use it to integrate at
    /// the integrator's order instead of by the trapezoidal rule. Default: `Ok(false)`;
    /// [`Simulation`] has dense output under [`Integrator::Radau5`](crate::Integrator::Radau5).
    fn within_last_step(
        &mut self,
        t: f64,
        f: &mut dyn FnMut(&dyn Locomotor),
    ) -> Result<bool, ChainError> {
        let _ = (t, f);
        Ok(false)
    }
    /// Current time (s).
    fn time(&self) -> f64;
    /// The nominal step (s).
    fn nominal_step(&self) -> f64;
    /// The period of the shape trajectory (s), if it has one.
    fn period(&self) -> Option<f64>;
    /// The chain.
    fn chain(&self) -> &Chain;
    /// Shape kinematics at the current time (joint angles and rates, link positions in the
    /// central link's frame).
    fn data(&self) -> &ChainData;
    /// Pose of the central link.
    fn pose(&self) -> Pose;
    /// Heading of the central link (rad), unwrapped.
    fn heading(&self) -> f64;
    /// World position of the chain's centre of mass (m).
    fn centre_of_mass(&self) -> Vector2<f64>;
    /// World pose of link `i`.
    fn link_pose(&self, i: usize) -> Option<Pose>;
    /// Environment force on link `i`, world frame (N).
    fn link_force(&self, i: usize) -> Option<Vector2<f64>>;
    /// World velocity of link `i`'s centre (m/s).
    fn link_velocity(&self, i: usize) -> Option<Vector2<f64>>;
    /// Joint torques at the current time (N m) into `torques` (length `N - 1`).
    fn joint_torques(&self, torques: &mut [f64]) -> Result<(), ChainError>;
}

macro_rules! forward_locomotor {
    ($ty:ident $(, $extra:item)*) => {
        impl<G: ShapeTrajectory> Locomotor for $ty<G> {
            fn step(&mut self) -> Result<(), ChainError> {
                $ty::step(self)
            }
            fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
                $ty::advance_to(self, t_end)
            }
            fn time(&self) -> f64 {
                $ty::time(self)
            }
            fn nominal_step(&self) -> f64 {
                $ty::nominal_step(self)
            }
            fn period(&self) -> Option<f64> {
                self.gait().period()
            }
            fn chain(&self) -> &Chain {
                $ty::chain(self)
            }
            fn data(&self) -> &ChainData {
                $ty::data(self)
            }
            fn pose(&self) -> Pose {
                $ty::pose(self)
            }
            fn heading(&self) -> f64 {
                $ty::heading(self)
            }
            fn centre_of_mass(&self) -> Vector2<f64> {
                $ty::centre_of_mass(self)
            }
            fn link_pose(&self, i: usize) -> Option<Pose> {
                $ty::link_pose(self, i)
            }
            fn link_force(&self, i: usize) -> Option<Vector2<f64>> {
                $ty::link_force(self, i)
            }
            fn link_velocity(&self, i: usize) -> Option<Vector2<f64>> {
                $ty::link_velocity(self, i)
            }
            fn joint_torques(&self, torques: &mut [f64]) -> Result<(), ChainError> {
                $ty::joint_torques(self, torques)
            }
            $($extra)*
        }
    };
}

forward_locomotor!(
    Simulation,
    fn step_towards(&mut self, t_end: f64) -> Result<(), ChainError> {
        Simulation::step_towards(self, t_end)
    },
    fn run_stats(&self) -> Option<RunStats> {
        Some(Simulation::run_stats(self))
    },
    fn within_last_step(
        &mut self,
        t: f64,
        f: &mut dyn FnMut(&dyn Locomotor),
    ) -> Result<bool, ChainError> {
        Simulation::within_last_step(self, t, |s| f(s)).map(|r| r.is_some())
    },
    fn relaxation_time(&self) -> Option<f64> {
        // The step's time scale (the period, else the gait's time scale or rate estimate).
        let scale = crate::sim::gait_time_scale(self.gait().time_scale(), Simulation::data(self));
        let speed = self.chain().body_length() / scale;
        Some(self.environment().momentum_relaxation_time(speed))
    }
);
forward_locomotor!(QuasiStatic);
