//! Fixed-rate sampling of a trajectory into frames (servo set-points).

use crate::error::{finite, positive};
use crate::{GaitError, ShapeTrajectory};

/// Samples a trajectory at a fixed rate: frame `k` is at time `start_s + k / rate_hz`,
/// computed from `k` each time (no accumulated drift over long runs).
///
/// Holds the trajectory by value; pass `&gait` to borrow it (the trait is implemented for
/// references).
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use gaits::{PaperGait, Sampler};
/// let gait = PaperGait::forward_deg(11, 30.0, 1.0, 0.57)?;
/// let mut sampler = Sampler::new(&gait, 50.0, 0.0)?;
/// let mut phi = [0.0; 10];
/// assert_eq!(sampler.next_frame(&mut phi)?, 0.0);
/// assert_relative_eq!(sampler.next_frame(&mut phi)?, 0.02);
/// # Ok::<(), gaits::GaitError>(())
/// ```
#[derive(Clone, Debug)]
pub struct Sampler<T> {
    trajectory: T,
    rate_hz: f64,
    start_s: f64,
    next: u64,
}

impl<T: ShapeTrajectory> Sampler<T> {
    /// A sampler of `trajectory` at `rate_hz` (Hz, > 0) from `start_s` (s, finite).
    ///
    /// # Errors
    /// [`GaitError::NonPositive`] or [`GaitError::NonFinite`].
    pub fn new(trajectory: T, rate_hz: f64, start_s: f64) -> Result<Self, GaitError> {
        positive("rate_hz", rate_hz)?;
        finite("start_s", start_s)?;
        Ok(Self {
            trajectory,
            rate_hz,
            start_s,
            next: 0,
        })
    }

    /// Time (s) of frame `k`: `start_s + k / rate_hz`.
    pub fn frame_time(&self, k: u64) -> f64 {
        self.start_s + k as f64 / self.rate_hz
    }

    /// Index of the frame the next call will produce.
    pub fn next_index(&self) -> u64 {
        self.next
    }

    /// Makes frame `k` the next one.
    pub fn seek(&mut self, k: u64) {
        self.next = k;
    }

    /// Sampling rate (Hz).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// The sampled trajectory.
    pub fn trajectory(&self) -> &T {
        &self.trajectory
    }

    /// Writes the next frame's joint angles (rad, one per joint) and returns its time (s).
    /// The frame counter advances only on success.
    ///
    /// # Errors
    /// [`GaitError::BufferLength`] if `angles.len() != joint_count()`.
    pub fn next_frame(&mut self, angles: &mut [f64]) -> Result<f64, GaitError> {
        let t = self.frame_time(self.next);
        self.trajectory.angles(t, angles)?;
        self.next = self.next.saturating_add(1);
        Ok(t)
    }

    /// Like [`next_frame`](Self::next_frame), also writing velocities (rad/s) and
    /// accelerations (rad/s²) (for controllers that take feed-forward terms).
    ///
    /// # Errors
    /// [`GaitError::BufferLength`] if a slice's length is not `joint_count()`.
    pub fn next_state(
        &mut self,
        angles: &mut [f64],
        velocities: &mut [f64],
        accelerations: &mut [f64],
    ) -> Result<f64, GaitError> {
        let t = self.frame_time(self.next);
        self.trajectory
            .evaluate(t, angles, velocities, accelerations)?;
        self.next = self.next.saturating_add(1);
        Ok(t)
    }
}

/// One sampled frame: a time and the joint angles there.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Frame {
    /// Time (s).
    pub time_s: f64,
    /// Joint angles (rad), slot `k` = joint `k + 1`.
    pub angles_rad: Vec<f64>,
}

/// Samples `count` frames of `trajectory` at `rate_hz` from `start_s`, for offline use
/// (allocates one `Vec` per frame).
///
/// # Errors
/// As [`Sampler::new`].
///
/// # Example
/// ```
/// let gait = gaits::PaperGait::forward_deg(5, 20.0, 2.0, 1.2)?;
/// let frames = gaits::sample_frames(&gait, 100.0, 0.0, 50)?;
/// assert_eq!(frames.len(), 50);
/// assert_eq!(frames[49].angles_rad.len(), 4);
/// # Ok::<(), gaits::GaitError>(())
/// ```
pub fn sample_frames<T: ShapeTrajectory + ?Sized>(
    trajectory: &T,
    rate_hz: f64,
    start_s: f64,
    count: usize,
) -> Result<Vec<Frame>, GaitError> {
    let mut sampler = Sampler::new(trajectory, rate_hz, start_s)?;
    let n = trajectory.joint_count();
    let mut frames = Vec::with_capacity(count);
    for _ in 0..count {
        let mut angles_rad = vec![0.0; n];
        let time_s = sampler.next_frame(&mut angles_rad)?;
        frames.push(Frame { time_s, angles_rad });
    }
    Ok(frames)
}
