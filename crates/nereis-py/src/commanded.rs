//! A gait whose parameters can be changed while a simulation runs, without a jump in the joint
//! angles, velocities or accelerations.
//!
//! Each change starts a new *segment* at the simulation time it is applied, `t_s`: the paper's
//! gait with the new parameters, evaluated at a local time shifted so that its phase
//! `2 pi f tau` at `t_s` equals the phase the old gait had there (the wave keeps going when the
//! frequency changes). Over a blend window `w` after `t_s` the output is
//! `phi = (1 - b) phi_old + b phi_new` with the quintic smoothstep `b(u) = 10u^3 - 15u^4 + 6u^5`,
//! `u = (t - t_s) / w` (the blend of `gaits::Schedule`, whose docs give the derivation), so the
//! angle, velocity and acceleration are continuous at both ends of the window. `phi_old` is
//! whatever the trajectory was before the change, itself possibly still blending: up to
//! [`MAX_OVERLAPPING_BLENDS`] windows may overlap.

use std::sync::Mutex;

use nereis::gaits::{GaitError, GaitKind, GaitParams, PaperGait, ShapeTrajectory};

/// Most blend windows that may be open at one time (commands closer together than the blend
/// window stack up; more than this is refused).
pub const MAX_OVERLAPPING_BLENDS: usize = 16;

/// Largest joint count (the blend evaluates into stack buffers of this length).
const MAX_JOINTS: usize = nereis::gaits::MAX_SCHEDULE_JOINTS;

/// New values for some of the gait's parameters (`None` keeps the current one).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Gait kind.
    pub kind: Option<GaitKind>,
    /// Amplitude `A` (rad).
    pub amplitude_rad: Option<f64>,
    /// Frequency `f` (Hz).
    pub frequency_hz: Option<f64>,
    /// Phase lag (rad).
    pub phase_lag_rad: Option<f64>,
    /// Offset `psi` (rad).
    pub offset_rad: Option<f64>,
}

impl Command {
    /// Whether the command changes nothing.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

#[derive(Clone, Debug)]
struct Segment {
    gait: PaperGait,
    start_s: f64,
    /// Local time of the gait at `start_s`.
    shift_s: f64,
    blend_s: f64,
}

impl Segment {
    fn local(&self, t: f64) -> f64 {
        t - self.start_s + self.shift_s
    }
}

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CommandError {
    /// The new parameters make no valid gait.
    #[error("{0}")]
    Gait(#[from] GaitError),
    /// The blend window is negative or not finite.
    #[error("blend = {0} s: expected a finite number >= 0")]
    Blend(f64),
    /// Too many blends would overlap.
    #[error(
        "more than {max} gait changes within one blend window ({blend_s} s): send commands less \
         often or shorten the blend"
    )]
    TooManyBlends {
        /// [`MAX_OVERLAPPING_BLENDS`].
        max: usize,
        /// The current blend window (s).
        blend_s: f64,
    },
    /// The robot has more joints than the blend supports.
    #[error("{joints} joints: a commanded gait supports at most {max}")]
    TooManyJoints {
        /// Joints of the gait.
        joints: usize,
        /// Largest count.
        max: usize,
    },
}

/// The paper's gait under commands, as a [`ShapeTrajectory`] (see the module docs).
///
/// Its `period()` is the first gait's (so a simulation built on it picks that gait's steps per
/// cycle). Evaluation takes a lock that only [`CommandedGait::command`] contends for and does
/// not allocate.
#[derive(Debug)]
pub struct CommandedGait {
    joints: usize,
    period: Option<f64>,
    segments: Mutex<Vec<Segment>>,
}

impl Clone for CommandedGait {
    fn clone(&self) -> Self {
        Self {
            joints: self.joints,
            period: self.period,
            segments: Mutex::new(self.lock().clone()),
        }
    }
}

fn smoothstep5(t: f64, t0: f64, width: f64) -> (f64, f64, f64) {
    if width <= 0.0 {
        return if t >= t0 {
            (1.0, 0.0, 0.0)
        } else {
            (0.0, 0.0, 0.0)
        };
    }
    let u = (t - t0) / width;
    if u <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if u >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        let v = 1.0 - u;
        let s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
        (
            s,
            30.0 * u * u * v * v / width,
            60.0 * u * v * (1.0 - 2.0 * u) / (width * width),
        )
    }
}

impl CommandedGait {
    /// Starts with `gait` at `t = 0`.
    ///
    /// # Errors
    /// [`CommandError::TooManyJoints`] above 128 joints.
    pub fn new(gait: PaperGait) -> Result<Self, CommandError> {
        let joints = gait.joint_count();
        if joints > MAX_JOINTS {
            return Err(CommandError::TooManyJoints {
                joints,
                max: MAX_JOINTS,
            });
        }
        Ok(Self {
            joints,
            period: gait.period(),
            segments: Mutex::new(vec![Segment {
                gait,
                start_s: 0.0,
                shift_s: 0.0,
                blend_s: 0.0,
            }]),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Segment>> {
        // A panic while holding the lock leaves the segments consistent (they are only pushed
        // and drained), so a poisoned lock is still usable.
        self.segments
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The gait in force after the last command (blends aside).
    pub fn current(&self) -> PaperGait {
        self.lock()
            .last()
            .map(|s| s.gait.clone())
            .unwrap_or_else(|| unreachable!("a commanded gait always has a segment"))
    }

    /// Changes the gait from time `t_s` (s; at or after the last change), blending over
    /// `blend_s` seconds (0: switch at once, with a jump in the angles).
    ///
    /// # Errors
    /// [`CommandError::Gait`] if the new parameters are invalid (e.g. an offset on the forward
    /// gait), [`CommandError::Blend`], [`CommandError::TooManyBlends`]. On error nothing
    /// changes.
    pub fn command(&self, t_s: f64, command: &Command, blend_s: f64) -> Result<(), CommandError> {
        if !(blend_s.is_finite() && blend_s >= 0.0) {
            return Err(CommandError::Blend(blend_s));
        }
        let mut segments = self.lock();
        let last = segments
            .last()
            .cloned()
            .unwrap_or_else(|| unreachable!("a commanded gait always has a segment"));
        let old = last.gait.params();
        let params = GaitParams {
            amplitude_rad: command.amplitude_rad.unwrap_or(old.amplitude_rad),
            frequency_hz: command.frequency_hz.unwrap_or(old.frequency_hz),
            phase_lag_rad: command.phase_lag_rad.unwrap_or(old.phase_lag_rad),
            offset_rad: command.offset_rad.unwrap_or(old.offset_rad),
        };
        let kind = command.kind.unwrap_or(last.gait.kind());
        let gait = PaperGait::new(kind, last.gait.links(), params)?;
        // The old gait's phase at t_s, in cycles; the new one starts there.
        let cycles = old.frequency_hz * last.local(t_s);
        let shift_s = cycles.rem_euclid(1.0) / params.frequency_hz;
        // Segments whose successor's blend is over by t_s are no longer needed.
        let keep_from = (0..segments.len())
            .rev()
            .find(|&k| k == 0 || t_s >= segments[k].start_s + segments[k].blend_s)
            .unwrap_or(0);
        if segments.len() - keep_from > MAX_OVERLAPPING_BLENDS {
            return Err(CommandError::TooManyBlends {
                max: MAX_OVERLAPPING_BLENDS,
                blend_s,
            });
        }
        segments.drain(..keep_from);
        segments.push(Segment {
            gait,
            start_s: t_s,
            shift_s,
            blend_s,
        });
        Ok(())
    }

    /// Number of segments kept (1 + the changes whose blends may still matter).
    pub fn segment_count(&self) -> usize {
        self.lock().len()
    }
}

impl ShapeTrajectory for CommandedGait {
    fn joint_count(&self) -> usize {
        self.joints
    }

    fn period(&self) -> Option<f64> {
        self.period
    }

    fn evaluate(
        &self,
        t: f64,
        angles: &mut [f64],
        velocities: &mut [f64],
        accelerations: &mut [f64],
    ) -> Result<(), GaitError> {
        let segments = self.lock();
        let n = self.joints;
        // The newest segment started at or before t, and the oldest one still blending into it.
        let k = segments
            .partition_point(|s| s.start_s <= t)
            .saturating_sub(1);
        let mut j0 = k;
        while j0 > 0 && t < segments[j0].start_s + segments[j0].blend_s {
            j0 -= 1;
        }
        let first = &segments[j0];
        first
            .gait
            .evaluate(first.local(t), angles, velocities, accelerations)?;
        let mut p = [0.0; MAX_JOINTS];
        let mut v = [0.0; MAX_JOINTS];
        let mut a = [0.0; MAX_JOINTS];
        for s in &segments[j0 + 1..=k] {
            s.gait
                .evaluate(s.local(t), &mut p[..n], &mut v[..n], &mut a[..n])?;
            let (b, db, ddb) = smoothstep5(t, s.start_s, s.blend_s);
            for i in 0..n {
                let (dp, dv) = (p[i] - angles[i], v[i] - velocities[i]);
                let da = a[i] - accelerations[i];
                accelerations[i] += b * da + 2.0 * db * dv + ddb * dp;
                velocities[i] += b * dv + db * dp;
                angles[i] += b * dp;
            }
        }
        Ok(())
    }

    fn angles(&self, t: f64, angles: &mut [f64]) -> Result<(), GaitError> {
        let n = self.joints;
        let mut v = [0.0; MAX_JOINTS];
        let mut a = [0.0; MAX_JOINTS];
        self.evaluate(
            t,
            angles,
            &mut v[..n.min(MAX_JOINTS)],
            &mut a[..n.min(MAX_JOINTS)],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nereis::gaits::one_wavelength_phase_lag;
    use proptest::prelude::*;

    fn forward(a_deg: f64, f: f64) -> PaperGait {
        PaperGait::forward_deg(11, a_deg, f, one_wavelength_phase_lag(11)).unwrap()
    }

    fn eval(g: &dyn ShapeTrajectory, t: f64) -> ([f64; 10], [f64; 10], [f64; 10]) {
        let (mut p, mut v, mut a) = ([0.0; 10], [0.0; 10], [0.0; 10]);
        g.evaluate(t, &mut p, &mut v, &mut a).unwrap();
        (p, v, a)
    }

    #[test]
    fn without_commands_it_is_the_paper_gait() {
        let g = CommandedGait::new(forward(30.0, 1.0)).unwrap();
        for k in 0..50 {
            let t = 0.037 * k as f64;
            let (p, v, a) = eval(&g, t);
            let (q, w, b) = eval(&forward(30.0, 1.0), t);
            assert_eq!((p, v, a), (q, w, b));
        }
    }

    #[test]
    fn after_the_blend_it_is_the_new_gait_with_the_phase_carried_over() {
        // f: 1 Hz -> 2 Hz at t = 0.3 s; the old phase there is 0.3 cycles, so the new gait at
        // t > 0.3 + w runs at local time 0.15 s + (t - 0.3).
        let g = CommandedGait::new(forward(30.0, 1.0)).unwrap();
        let cmd = Command {
            frequency_hz: Some(2.0),
            amplitude_rad: Some(20f64.to_radians()),
            ..Command::default()
        };
        g.command(0.3, &cmd, 0.25).unwrap();
        let new = forward(20.0, 2.0);
        for t in [0.56, 0.8, 1.3, 7.1] {
            let (p, v, a) = eval(&g, t);
            let (q, w, b) = eval(&new, 0.15 + (t - 0.3));
            for i in 0..10 {
                assert_relative_eq!(p[i], q[i], epsilon = 1e-12);
                assert_relative_eq!(v[i], w[i], epsilon = 1e-11);
                assert_relative_eq!(a[i], b[i], epsilon = 1e-9);
            }
        }
        // Before the change it is still the old gait.
        assert_eq!(eval(&g, 0.29), eval(&forward(30.0, 1.0), 0.29));
    }

    /// Angle, velocity and acceleration agree on both sides of `t` (a window's end): within
    /// `2 h` of each other for `h = 1e-9` s, far above what the bounded rates can move them.
    fn continuous(g: &CommandedGait, t: f64) {
        let h = 1e-9;
        let (pl, vl, al) = eval(g, t - h);
        let (pr, vr, ar) = eval(g, t + h);
        for i in 0..10 {
            assert!((pl[i] - pr[i]).abs() < 1e-6, "angle jump at {t}");
            assert!((vl[i] - vr[i]).abs() < 1e-4, "velocity jump at {t}");
            assert!((al[i] - ar[i]).abs() < 2e-2, "acceleration jump at {t}");
        }
    }

    /// Inside a window, velocity and acceleration are the derivatives of the angle: central
    /// differences with step 1e-6 s (truncation ~1e-12 times the third and fourth derivatives,
    /// at most ~1e6 and ~1e8 for a 50 ms window).
    fn consistent(g: &CommandedGait, t: f64) {
        let d = 1e-6;
        let (_, v0, a0) = eval(g, t);
        let (pm, vm, _) = eval(g, t - d);
        let (pp, vp, _) = eval(g, t + d);
        for i in 0..10 {
            assert_relative_eq!((pp[i] - pm[i]) / (2.0 * d), v0[i], epsilon = 1e-5);
            assert_relative_eq!((vp[i] - vm[i]) / (2.0 * d), a0[i], epsilon = 1e-3);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn every_change_is_c2(
            a0 in 5.0..50.0f64, f0 in 0.5..2.0f64,
            a1 in 0.0..50.0f64, f1 in 0.5..2.0f64, lag in 0.2..1.2f64,
            t_s in 0.0..3.0f64, w in 0.05..1.0f64, u in 0.05..0.95f64,
            // A second command, possibly inside the first one's window.
            dt2 in 0.01..1.0f64, a2 in 0.0..50.0f64,
        ) {
            let g = CommandedGait::new(forward(a0, f0)).unwrap();
            g.command(t_s, &Command {
                amplitude_rad: Some(a1.to_radians()),
                frequency_hz: Some(f1),
                phase_lag_rad: Some(lag),
                ..Command::default()
            }, w).unwrap();
            let t2 = t_s + dt2;
            g.command(t2, &Command { amplitude_rad: Some(a2.to_radians()), ..Command::default() }, w)
                .unwrap();
            let ends = [t_s, t_s + w, t2, t2 + w];
            for t in ends {
                continuous(&g, t);
            }
            for t in [t_s + u * w, t2 + u * w] {
                if ends.iter().all(|e| (t - e).abs() > 1e-4) {
                    consistent(&g, t);
                }
            }
        }
    }

    #[test]
    fn invalid_commands_change_nothing() {
        let g = CommandedGait::new(forward(30.0, 1.0)).unwrap();
        let bad = Command {
            offset_rad: Some(0.1),
            ..Command::default()
        };
        assert!(matches!(
            g.command(0.5, &bad, 0.5),
            Err(CommandError::Gait(GaitError::ForwardWithOffset { .. }))
        ));
        assert!(matches!(
            g.command(0.5, &Command::default(), -1.0),
            Err(CommandError::Blend(_))
        ));
        assert_eq!(g.segment_count(), 1);
        // Turning accepts the offset.
        let turn = Command {
            kind: Some(GaitKind::Turning),
            offset_rad: Some(0.1),
            ..Command::default()
        };
        g.command(0.5, &turn, 0.5).unwrap();
        assert_eq!(g.current().kind(), GaitKind::Turning);
    }

    #[test]
    fn overlapping_blends_are_capped_and_finished_ones_dropped() {
        let g = CommandedGait::new(forward(30.0, 1.0)).unwrap();
        let cmd = |a: f64| Command {
            amplitude_rad: Some(a),
            ..Command::default()
        };
        for k in 0..MAX_OVERLAPPING_BLENDS {
            g.command(0.01 * k as f64, &cmd(0.1 + 0.01 * k as f64), 1.0)
                .unwrap();
        }
        assert!(matches!(
            g.command(0.2, &cmd(0.3), 1.0),
            Err(CommandError::TooManyBlends { .. })
        ));
        // Once every window is over, one segment remains besides the new one.
        g.command(5.0, &cmd(0.3), 1.0).unwrap();
        assert_eq!(g.segment_count(), 2);
    }
}
