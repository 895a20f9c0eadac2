//! Smooth start: a C2 amplitude ramp.

use crate::error::positive;
use crate::trajectory::{check_args, smoothstep5};
use crate::{GaitError, ShapeTrajectory};

/// A trajectory started smoothly from the straight shape: `phi(t) = s(t) phi_g(t)` with
/// `s` the quintic smoothstep over `[0, duration]`,
/// `s = 10u³ - 15u⁴ + 6u⁵`, `u = t / duration` (clamped: `s = 0` for `t <= 0`, `s = 1` for
/// `t >= duration`).
///
/// The whole joint angle is scaled, offsets included, so the chain starts straight and at rest:
/// `phi(0) = phi'(0) = phi''(0) = 0`. Derivatives (product rule):
/// `phi' = s' phi_g + s phi_g'`, `phi'' = s'' phi_g + 2 s' phi_g' + s phi_g''`.
/// Because `s'` and `s''` vanish at both ends the result is C2 everywhere, and equals the inner
/// trajectory exactly for `t >= duration`.
///
/// [`period`](ShapeTrajectory::period) is `None`: the ramped trajectory is not periodic.
///
/// # Example
/// ```
/// use gaits::{PaperGait, ShapeTrajectory};
/// let ramped = PaperGait::forward_deg(11, 30.0, 1.0, 0.57)?.with_ramp(2.0)?;
/// let mut phi = [1.0; 10];
/// ramped.angles(0.0, &mut phi)?;
/// assert!(phi.iter().all(|&p| p == 0.0));
/// assert_eq!(ramped.period(), None);
/// # Ok::<(), gaits::GaitError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Ramped<T> {
    inner: T,
    duration_s: f64,
}

impl<T: ShapeTrajectory> Ramped<T> {
    /// Ramps `inner` in over `cycles` of its period (`cycles > 0`).
    ///
    /// # Errors
    /// [`GaitError::NotPeriodic`] if `inner` has no period; [`GaitError::NonPositive`] or
    /// [`GaitError::NonFinite`] for a bad `cycles`.
    pub fn over_cycles(inner: T, cycles: f64) -> Result<Self, GaitError> {
        positive("ramp cycles", cycles)?;
        let period = inner.period().ok_or(GaitError::NotPeriodic {
            what: "ramp length",
        })?;
        Self::over_seconds(inner, cycles * period)
    }

    /// Ramps `inner` in over `duration_s` seconds (`> 0`).
    ///
    /// # Errors
    /// [`GaitError::NonPositive`] or [`GaitError::NonFinite`] for a bad duration.
    pub fn over_seconds(inner: T, duration_s: f64) -> Result<Self, GaitError> {
        positive("ramp duration_s", duration_s)?;
        Ok(Self { inner, duration_s })
    }

    /// Ramp length (s).
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The ramped trajectory.
    pub fn inner(&self) -> &T {
        &self.inner
    }

    /// Returns the ramped trajectory.
    pub fn into_inner(self) -> T {
        self.inner
    }

    /// The ramp factor and its time derivatives `(s, s', s'')` at `t` (s; 1/s; 1/s²).
    pub fn scale(&self, t: f64) -> (f64, f64, f64) {
        smoothstep5(t, 0.0, self.duration_s)
    }
}

impl<T: ShapeTrajectory> ShapeTrajectory for Ramped<T> {
    fn joint_count(&self) -> usize {
        self.inner.joint_count()
    }

    fn period(&self) -> Option<f64> {
        None
    }

    fn evaluate(
        &self,
        t: f64,
        angles: &mut [f64],
        velocities: &mut [f64],
        accelerations: &mut [f64],
    ) -> Result<(), GaitError> {
        check_args(self.joint_count(), t, angles, velocities, accelerations)?;
        self.inner.evaluate(t, angles, velocities, accelerations)?;
        let (s, ds, dds) = self.scale(t);
        if s == 1.0 && ds == 0.0 && dds == 0.0 {
            return Ok(());
        }
        for ((phi, dphi), ddphi) in angles
            .iter_mut()
            .zip(velocities.iter_mut())
            .zip(accelerations.iter_mut())
        {
            let (p, v, a) = (*phi, *dphi, *ddphi);
            *phi = s * p;
            *dphi = ds * p + s * v;
            *ddphi = dds * p + 2.0 * ds * v + s * a;
        }
        Ok(())
    }

    fn angles(&self, t: f64, angles: &mut [f64]) -> Result<(), GaitError> {
        self.inner.angles(t, angles)?;
        let (s, _, _) = self.scale(t);
        if s != 1.0 {
            angles.iter_mut().for_each(|p| *p *= s);
        }
        Ok(())
    }
}
