//! The glue: servos on every joint, commanded by a gait, as the joint torque input of the
//! actuated chain model.

use std::cell::{Cell, RefCell};

use chain_dynamics::{ActuationContext, ChainError, JointActuation};
use gaits::ShapeTrajectory;

use crate::{Servo, ServoError, ServoParams};

/// One [`Servo`] per joint, each commanded to follow its joint of the shape trajectory `G` (any
/// gait source: the paper's gaits, a serpenoid, a schedule). Implements
/// [`JointActuation`]: torques from the servo model at the commanded angles and rates.
///
/// After every accepted step ([`JointActuation::accept`]) it records, per joint, the command and
/// whether the servo was torque limited, for the realised-amplitude and torque-limited-fraction
/// metrics ([`commands`](Self::commands), [`limited`](Self::limited)).
#[derive(Clone, Debug)]
pub struct ServoActuation<G> {
    gait: G,
    servos: Vec<Servo>,
    /// Command buffers for the gait's evaluation (angles, rates, accelerations).
    scratch: RefCell<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    /// The time the commands in `scratch` are for (NaN: none). The model asks for torques at
    /// the same time at every Newton iteration of a step; the gait (a function of time alone,
    /// not changeable through this type) is evaluated once per time.
    scratch_time: Cell<f64>,
    commands: Vec<f64>,
    limited: Vec<bool>,
}

impl<G: ShapeTrajectory> ServoActuation<G> {
    /// Servos with `params` (one per joint of `gait`, joint 0 first) following `gait`.
    ///
    /// # Errors
    /// [`ServoError::InvalidParameter`] for a bad parameter, or (name `joint count`) when
    /// `params.len()` is not the gait's joint count.
    pub fn new(gait: G, params: &[ServoParams]) -> Result<Self, ServoError> {
        let m = gait.joint_count();
        if params.len() != m {
            return Err(ServoError::InvalidParameter {
                name: "joint count",
                value: params.len() as f64,
                allowed: "one servo per joint of the gait",
            });
        }
        let servos = params
            .iter()
            .map(|p| Servo::new(*p))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            gait,
            servos,
            scratch: RefCell::new((vec![0.0; m], vec![0.0; m], vec![0.0; m])),
            scratch_time: Cell::new(f64::NAN),
            commands: vec![0.0; m],
            limited: vec![false; m],
        })
    }

    /// The same servo on every joint.
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn uniform(gait: G, params: ServoParams) -> Result<Self, ServoError> {
        let m = gait.joint_count();
        Self::new(gait, &vec![params; m])
    }

    /// The gait commanded.
    pub fn gait(&self) -> &G {
        &self.gait
    }
    /// The servos, joint 0 first.
    pub fn servos(&self) -> &[Servo] {
        &self.servos
    }
    /// The commanded joint angles (rad) at the last accepted step.
    pub fn commands(&self) -> &[f64] {
        &self.commands
    }
    /// Per joint: the servo was torque limited at the last accepted step.
    pub fn limited(&self) -> &[bool] {
        &self.limited
    }

    fn each(
        &self,
        ctx: &ActuationContext<'_>,
        mut f: impl FnMut(usize, f64, crate::ServoOutput),
    ) -> Result<(), ChainError> {
        let mut scratch = self.scratch.borrow_mut();
        let (r, rd, rdd) = &mut *scratch;
        if self.scratch_time.get() != ctx.time {
            self.scratch_time.set(f64::NAN);
            self.gait.evaluate(ctx.time, r, rd, rdd)?;
            self.scratch_time.set(ctx.time);
        }
        for (k, servo) in self.servos.iter().enumerate() {
            let out = servo.output(r[k], rd[k], ctx.joint_angles[k], ctx.joint_rates[k]);
            f(k, r[k], out);
        }
        Ok(())
    }
}

impl<G: ShapeTrajectory> JointActuation for ServoActuation<G> {
    fn torques(&self, ctx: &ActuationContext<'_>, torques: &mut [f64]) -> Result<(), ChainError> {
        self.each(ctx, |k, _, out| torques[k] = out.torque)
    }

    fn derivatives(&self, ctx: &ActuationContext<'_>, stiffness: &mut [f64], damping: &mut [f64]) {
        // A gait that fails here fails in `torques` too, which reports it.
        let _ = self.each(ctx, |k, _, out| {
            stiffness[k] = out.stiffness;
            damping[k] = out.damping;
        });
    }

    fn joint_count(&self) -> Option<usize> {
        Some(self.servos.len())
    }

    fn accept(&mut self, ctx: &ActuationContext<'_>) {
        let (mut commands, mut limited) = (
            std::mem::take(&mut self.commands),
            std::mem::take(&mut self.limited),
        );
        let _ = self.each(ctx, |k, c, out| {
            commands[k] = c;
            limited[k] = out.limited;
        });
        self.commands = commands;
        self.limited = limited;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ServoPreset, Supply};
    use gaits::{PaperGait, one_wavelength_phase_lag};

    /// The commands kept for the last time asked are those of that time: torques asked at a
    /// sequence of times that revisits earlier ones equal those of a fresh actuation at each.
    #[test]
    fn torques_at_revisited_times_are_those_of_a_fresh_actuation() {
        let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
        let params = ServoPreset::HitecHs81.params(Supply::V4_8);
        let kept = ServoActuation::uniform(gait.clone(), params).unwrap();
        let angles: Vec<f64> = (0..10).map(|k| 0.1 * k as f64 - 0.4).collect();
        let rates: Vec<f64> = (0..10).map(|k| 0.3 - 0.05 * k as f64).collect();
        for t in [0.1, 0.1, 0.37, 0.1, 0.37, 0.37, 0.9] {
            let ctx = ActuationContext {
                time: t,
                joint_angles: &angles,
                joint_rates: &rates,
            };
            let (mut a, mut b) = (vec![0.0; 10], vec![0.0; 10]);
            kept.torques(&ctx, &mut a).unwrap();
            let fresh = ServoActuation::uniform(gait.clone(), params).unwrap();
            fresh.torques(&ctx, &mut b).unwrap();
            assert_eq!(a, b, "t = {t}");
        }
    }
}
