//! Gaits chained in time, with C2 blends at each switch.

use crate::error::{buffer, finite, positive};
use crate::trajectory::{check_args, smoothstep5};
use crate::{GaitError, ShapeTrajectory};

/// Largest joint count a [`Schedule`] accepts (so N <= 129 links). Blending evaluates the
/// outgoing trajectory into fixed-size stack arrays of this length, so evaluation never
/// allocates and needs no caller-owned scratch.
pub const MAX_SCHEDULE_JOINTS: usize = 128;

/// How long a schedule segment lasts.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SegmentDuration {
    /// A number of periods of the segment's trajectory (> 0; the trajectory must be periodic).
    Cycles(f64),
    /// A duration in seconds (> 0).
    Seconds(f64),
}

/// How a schedule switches into a segment.
///
/// Over the first `w` seconds of the incoming segment the output is
/// `phi = (1 - b) phi_a + b phi_b`, with `phi_a` the outgoing trajectory (continued past its
/// nominal end), `phi_b` the incoming one and `b` the quintic smoothstep from 0 to 1 over the
/// window. Since `b`, `b'`, `b''` are 0 at the start and `1, 0, 0` at the end, angle, velocity
/// and acceleration are continuous at both ends of the window.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Blend {
    /// Half a period of the incoming trajectory (the default: short enough not to eat into a
    /// gait's cycles, long enough to keep the extra acceleration moderate).
    #[default]
    HalfPeriod,
    /// A number of periods of the incoming trajectory (> 0).
    Cycles(f64),
    /// A window in seconds (> 0).
    Seconds(f64),
}

struct Segment {
    trajectory: Box<dyn ShapeTrajectory + Send + Sync>,
    start_s: f64,
    duration_s: f64,
    blend_s: f64,
}

/// A sequence of trajectories, each over its own time window, switched with a [`Blend`].
///
/// Segment `k` starts at `T_k = sum of the earlier durations` (segment 0 at `t = 0`) and is
/// evaluated at its **local time** `t - T_k`, so every gait starts at its own phase 0. Before
/// `t = 0` the first trajectory is evaluated (at negative local time); after the last segment's
/// nominal end the last trajectory simply continues. The blend window of segment `k >= 1` is
/// the first `w_k` seconds of it (`w_k <=` its duration, so windows never overlap).
///
/// `period()` is `None`. Evaluation finds the segment by binary search and does not allocate.
///
/// # Example
/// ```
/// use gaits::{PaperGait, Schedule, SegmentDuration, ShapeTrajectory, one_wavelength_phase_lag};
/// let lag = one_wavelength_phase_lag(11);
/// let forward = PaperGait::forward_deg(11, 30.0, 1.0, lag)?;
/// let turning = PaperGait::turning_deg(11, 30.0, 1.0, lag, 5.0)?;
/// let rotation = PaperGait::in_place_rotation_deg(11, 30.0, 1.0, lag, 10.0)?;
/// let plan = Schedule::new(forward, SegmentDuration::Cycles(10.0))?
///     .then(turning, SegmentDuration::Cycles(20.0))?
///     .then(rotation, SegmentDuration::Seconds(5.0))?;
/// assert_eq!(plan.duration_s(), 35.0);
/// let mut phi = [0.0; 10];
/// plan.angles(10.2, &mut phi)?; // inside the forward -> turning blend
/// # Ok::<(), gaits::GaitError>(())
/// ```
pub struct Schedule {
    joints: usize,
    segments: Vec<Segment>,
}

impl core::fmt::Debug for Schedule {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let mut list = f.debug_list();
        for s in &self.segments {
            list.entry(&(s.start_s, s.duration_s, s.blend_s));
        }
        list.finish()
    }
}

fn seconds(
    traj: &dyn ShapeTrajectory,
    what: &'static str,
    cycles_or_seconds: Result<f64, f64>,
) -> Result<f64, GaitError> {
    match cycles_or_seconds {
        Ok(cycles) => {
            positive(what, cycles)?;
            let period = traj.period().ok_or(GaitError::NotPeriodic { what })?;
            Ok(cycles * period)
        }
        Err(s) => positive(what, s),
    }
}

fn duration_s(traj: &dyn ShapeTrajectory, d: SegmentDuration) -> Result<f64, GaitError> {
    match d {
        SegmentDuration::Cycles(c) => seconds(traj, "segment duration", Ok(c)),
        SegmentDuration::Seconds(s) => seconds(traj, "segment duration", Err(s)),
    }
}

impl Schedule {
    /// A schedule that starts with `first` for `duration`.
    ///
    /// # Errors
    /// [`GaitError::NonPositive`], [`GaitError::NonFinite`] or [`GaitError::NotPeriodic`] for a
    /// bad duration; [`GaitError::TooManyJoints`] above [`MAX_SCHEDULE_JOINTS`].
    pub fn new<T>(first: T, duration: SegmentDuration) -> Result<Self, GaitError>
    where
        T: ShapeTrajectory + Send + Sync + 'static,
    {
        let joints = first.joint_count();
        if joints > MAX_SCHEDULE_JOINTS {
            return Err(GaitError::TooManyJoints {
                joints,
                max: MAX_SCHEDULE_JOINTS,
            });
        }
        let duration_s = duration_s(&first, duration)?;
        Ok(Self {
            joints,
            segments: vec![Segment {
                trajectory: Box::new(first),
                start_s: 0.0,
                duration_s,
                blend_s: 0.0,
            }],
        })
    }

    /// Appends `next` for `duration`, blended in over [`Blend::HalfPeriod`].
    ///
    /// # Errors
    /// As [`then_with_blend`](Self::then_with_blend).
    pub fn then<T>(self, next: T, duration: SegmentDuration) -> Result<Self, GaitError>
    where
        T: ShapeTrajectory + Send + Sync + 'static,
    {
        self.then_with_blend(next, duration, Blend::HalfPeriod)
    }

    /// Appends `next` for `duration`, blended in over `blend`.
    ///
    /// # Errors
    /// [`GaitError::JointCountMismatch`]; [`GaitError::NonPositive`], [`GaitError::NonFinite`]
    /// or [`GaitError::NotPeriodic`] for a bad duration or blend; [`GaitError::BlendTooLong`]
    /// if the blend window exceeds the segment.
    pub fn then_with_blend<T>(
        mut self,
        next: T,
        duration: SegmentDuration,
        blend: Blend,
    ) -> Result<Self, GaitError>
    where
        T: ShapeTrajectory + Send + Sync + 'static,
    {
        let segment = self.segments.len();
        if next.joint_count() != self.joints {
            return Err(GaitError::JointCountMismatch {
                segment,
                expected: self.joints,
                found: next.joint_count(),
            });
        }
        let duration_s = duration_s(&next, duration)?;
        let blend_s = match blend {
            Blend::HalfPeriod => seconds(&next, "blend", Ok(0.5))?,
            Blend::Cycles(c) => seconds(&next, "blend", Ok(c))?,
            Blend::Seconds(s) => seconds(&next, "blend", Err(s))?,
        };
        if blend_s > duration_s {
            return Err(GaitError::BlendTooLong {
                segment,
                blend_s,
                duration_s,
            });
        }
        let start_s = finite("schedule end", self.duration_s())?;
        self.segments.push(Segment {
            trajectory: Box::new(next),
            start_s,
            duration_s,
            blend_s,
        });
        Ok(self)
    }

    /// Total nominal duration (s): the sum of the segments' durations.
    pub fn duration_s(&self) -> f64 {
        self.segments
            .last()
            .map_or(0.0, |last| last.start_s + last.duration_s)
    }

    /// Number of segments (>= 1).
    pub fn segment_count(&self) -> usize {
        self.segments.len()
    }

    /// Start time (s) of segment `k`, or `None` if out of range.
    pub fn segment_start_s(&self, k: usize) -> Option<f64> {
        self.segments.get(k).map(|s| s.start_s)
    }

    /// Blend window (s) at the start of segment `k` (0 for segment 0), or `None` if out of
    /// range.
    pub fn blend_s(&self, k: usize) -> Option<f64> {
        self.segments.get(k).map(|s| s.blend_s)
    }

    /// Index of the segment active at time `t` (s): 0 before `t = 0`, the last one after the
    /// end. A NaN `t` gives 0.
    pub fn segment_index(&self, t: f64) -> usize {
        self.segments
            .partition_point(|s| s.start_s <= t)
            .saturating_sub(1)
    }

    /// `(k, local time, blend)` at `t`: the blend is `Some((b, b', b''))` inside a window.
    fn locate(&self, t: f64) -> (usize, f64, Option<(f64, f64, f64)>) {
        let k = self.segment_index(t);
        let seg = &self.segments[k];
        let local = t - seg.start_s;
        if k > 0 && local < seg.blend_s {
            (k, local, Some(smoothstep5(local, 0.0, seg.blend_s)))
        } else {
            (k, local, None)
        }
    }
}

impl ShapeTrajectory for Schedule {
    fn joint_count(&self) -> usize {
        self.joints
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
        check_args(self.joints, t, angles, velocities, accelerations)?;
        let (k, local, blend) = self.locate(t);
        let incoming = &self.segments[k];
        incoming
            .trajectory
            .evaluate(local, angles, velocities, accelerations)?;
        let Some((b, db, ddb)) = blend else {
            return Ok(());
        };
        let outgoing = &self.segments[k - 1];
        let n = self.joints;
        let mut pa = [0.0; MAX_SCHEDULE_JOINTS];
        let mut va = [0.0; MAX_SCHEDULE_JOINTS];
        let mut aa = [0.0; MAX_SCHEDULE_JOINTS];
        outgoing.trajectory.evaluate(
            t - outgoing.start_s,
            &mut pa[..n],
            &mut va[..n],
            &mut aa[..n],
        )?;
        for j in 0..n {
            let (p, v, a) = (angles[j], velocities[j], accelerations[j]);
            let (dp, dv) = (p - pa[j], v - va[j]);
            angles[j] = pa[j] + b * dp;
            velocities[j] = va[j] + b * dv + db * dp;
            accelerations[j] = aa[j] + b * (a - aa[j]) + 2.0 * db * dv + ddb * dp;
        }
        Ok(())
    }

    fn angles(&self, t: f64, angles: &mut [f64]) -> Result<(), GaitError> {
        finite("t", t)?;
        buffer(self.joints, angles.len())?;
        let (k, local, blend) = self.locate(t);
        let incoming = &self.segments[k];
        incoming.trajectory.angles(local, angles)?;
        let Some((b, _, _)) = blend else {
            return Ok(());
        };
        let outgoing = &self.segments[k - 1];
        let n = self.joints;
        let mut pa = [0.0; MAX_SCHEDULE_JOINTS];
        outgoing
            .trajectory
            .angles(t - outgoing.start_s, &mut pa[..n])?;
        for (p, &a) in angles.iter_mut().zip(&pa[..n]) {
            *p = a + b * (*p - a);
        }
        Ok(())
    }
}
