//! The trajectory of a scenario's run: the poses the run went through, for plots and files
//! (`nereis simulate --trajectory`, Python's `Outcome.trajectory`).
//!
//! A run under error control takes steps of very different lengths (microseconds through a
//! stick-slip switch, milliseconds elsewhere), so a trajectory is not sampled on a grid made
//! from one step: by default it has one row at the start and one after every step the run took
//! ([`Sampling::Steps`]), or rows at a rate the user sets ([`Sampling::Rate`]). Either way the
//! number of rows is known before the first one is produced, and [`Trajectory::plan`] refuses a
//! trajectory longer than a bound ([`DEFAULT_MAX_TRAJECTORY_ROWS`] unless set), before any row.

use chain_dynamics::{Chain, ChainData, ChainError, Locomotor, RunStats};
use lie_se2::Pose;
use nalgebra::Vector2;

use crate::{CycleMeter, MetricsError, Outcome, Scenario};

/// The most rows a trajectory has unless the caller sets another bound: 200,000 rows, about
/// 100 MB of CSV for the 11-link robot (`4 + 2 N` numbers a row, about 20 characters each).
pub const DEFAULT_MAX_TRAJECTORY_ROWS: u64 = 200_000;

/// When a trajectory takes its rows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sampling {
    /// One row at the start and one after every step the run took: a replay of the measured
    /// run step for step (the models are deterministic), the steps its cycle metrics
    /// integrate over. Rows: the run's accepted steps plus one.
    Steps,
    /// Rows at `t = k / hz` (`k = 0, 1, ...` while `t` is within the run's whole cycles),
    /// each reached with [`Locomotor::advance_to`], which lands on it: under error control the
    /// model's steps are cut at the sample times, so the trajectory's steps are not the
    /// measured run's (its positions agree with it to within the tolerance). Rows:
    /// `floor(cycles T hz) + 1`.
    Rate(f64),
}

/// One row of a trajectory (world frame, SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryRow {
    /// Time (s).
    pub time_s: f64,
    /// The central link's pose: x (m), y (m), heading (rad, unwrapped).
    pub pose: [f64; 3],
    /// Every link's centre (m), link 0 (the tail) first.
    pub link_centres_m: Vec<[f64; 2]>,
}

/// A trajectory of a scenario's run, planned (its row count known and within the bound) and
/// ready to be produced by [`Trajectory::rows`].
pub struct Trajectory<'a> {
    scenario: &'a Scenario,
    cycles: usize,
    sampling: Sampling,
    rows: u64,
}

impl<'a> Trajectory<'a> {
    /// Plans the trajectory of `outcome`, the result of `scenario.run()` (its cycle count and
    /// step count), sampled as `sampling`, refusing one of more than `max_rows` rows.
    ///
    /// # Errors
    /// [`MetricsError::TrajectoryTooLong`] above `max_rows`; [`MetricsError::OutOfRange`] for
    /// a rate that is not positive and finite; [`Scenario::build`]'s errors.
    pub fn plan(
        scenario: &'a Scenario,
        outcome: &Outcome,
        sampling: Sampling,
        max_rows: u64,
    ) -> Result<Self, MetricsError> {
        let cycles = outcome.state.cycles;
        let rows = match sampling {
            Sampling::Steps => match outcome.accuracy {
                Some(a) => a.steps_accepted.saturating_add(1),
                // The quasi-static model: fixed steps, the same number every cycle.
                None => {
                    let (model, wave) = scenario.build_at(scenario.first_pose())?;
                    let steps = CycleMeter::new(model.as_ref(), wave)?.steps_per_cycle() as u64;
                    steps.saturating_mul(cycles as u64).saturating_add(1)
                }
            },
            Sampling::Rate(hz) => {
                if !(hz.is_finite() && hz > 0.0) {
                    return Err(MetricsError::OutOfRange {
                        key: "sample rate (Hz)".into(),
                        value: hz.to_string(),
                        expected: "a positive, finite rate".into(),
                    });
                }
                let period = outcome.state.last().map_or(0.0, |m| m.period_s);
                let end = cycles as f64 * period;
                let k = (end * hz * (1.0 + 4.0 * f64::EPSILON)).floor();
                if k >= u64::MAX as f64 {
                    u64::MAX
                } else {
                    k as u64 + 1
                }
            }
        };
        if rows > max_rows {
            return Err(MetricsError::TrajectoryTooLong { rows, max_rows });
        }
        Ok(Self {
            scenario,
            cycles,
            sampling,
            rows,
        })
    }

    /// The number of rows [`rows`](Self::rows) produces.
    pub fn len(&self) -> u64 {
        self.rows
    }

    /// Whether the trajectory has no rows (never: it has the start's).
    pub fn is_empty(&self) -> bool {
        self.rows == 0
    }

    /// Replays the run and hands every row, in time order, to `row`. Rows come a cycle at a
    /// time (a cycle's rows are held until its end, where the `mean-axis` start's rotation of
    /// the first cycle is known).
    ///
    /// # Errors
    /// The first error of `row` (the replay stops there); the run's errors;
    /// [`MetricsError::TrajectoryTooLong`] if the replay went past the planned count (it does
    /// not: the models are deterministic).
    pub fn rows<E: From<MetricsError>>(
        &self,
        mut row: impl FnMut(&TrajectoryRow) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut emitted = 0u64;
        let mut emit = |r: &TrajectoryRow| -> Result<(), E> {
            emitted += 1;
            if emitted > self.rows {
                return Err(MetricsError::TrajectoryTooLong {
                    rows: emitted,
                    max_rows: self.rows,
                }
                .into());
            }
            row(r)
        };
        match self.sampling {
            Sampling::Rate(hz) => {
                let (mut model, _) = self.scenario.build()?;
                emit(&row_of(model.as_ref(), Rotation::NONE)?)?;
                for k in 1..self.rows {
                    model
                        .advance_to(k as f64 / hz)
                        .map_err(MetricsError::from)?;
                    emit(&row_of(model.as_ref(), Rotation::NONE)?)?;
                }
            }
            Sampling::Steps => {
                // The measured run: built as `Scenario::run` builds it, at the first guess of
                // the start pose, and rotated onto the `mean-axis` start after its first cycle
                // (the dynamics are invariant under rotations of the plane).
                let (mut model, wave) = self.scenario.build_at(self.scenario.first_pose())?;
                let mut meter = CycleMeter::new(model.as_ref(), wave)?;
                let centre = {
                    let p = model.pose();
                    [p.x(), p.y()]
                };
                let mut recorder = Recorder {
                    model: model.as_mut(),
                    rows: Vec::new(),
                    error: None,
                };
                recorder.record();
                let mut rotation = None;
                for k in 0..self.cycles {
                    let m = meter.cycle(&mut recorder, k)?;
                    if let Some(e) = recorder.error.take() {
                        return Err(e.into());
                    }
                    let rot = *rotation.get_or_insert_with(|| {
                        Rotation::about(centre, self.scenario.mean_axis_correction(m.body_axis))
                    });
                    for mut r in recorder.rows.drain(..) {
                        rot.apply(&mut r);
                        emit(&r)?;
                    }
                }
                // No cycle (not reached: a run has at least one): the start row.
                let rot = rotation.unwrap_or(Rotation::NONE);
                for mut r in recorder.rows.drain(..) {
                    rot.apply(&mut r);
                    emit(&r)?;
                }
            }
        }
        Ok(())
    }
}

/// A rotation of the plane by `angle` about `centre`.
#[derive(Clone, Copy, Debug)]
struct Rotation {
    centre: [f64; 2],
    angle: f64,
    sin: f64,
    cos: f64,
}

impl Rotation {
    const NONE: Rotation = Rotation {
        centre: [0.0, 0.0],
        angle: 0.0,
        sin: 0.0,
        cos: 1.0,
    };

    fn about(centre: [f64; 2], angle: f64) -> Self {
        let (sin, cos) = angle.sin_cos();
        Self {
            centre,
            angle,
            sin,
            cos,
        }
    }

    fn point(&self, p: &mut [f64; 2]) {
        if self.angle == 0.0 {
            return;
        }
        let [cx, cy] = self.centre;
        let (dx, dy) = (p[0] - cx, p[1] - cy);
        *p = [
            cx + self.cos * dx - self.sin * dy,
            cy + self.sin * dx + self.cos * dy,
        ];
    }

    fn apply(&self, r: &mut TrajectoryRow) {
        if self.angle == 0.0 {
            return;
        }
        let mut xy = [r.pose[0], r.pose[1]];
        self.point(&mut xy);
        r.pose = [xy[0], xy[1], r.pose[2] + self.angle];
        for c in &mut r.link_centres_m {
            self.point(c);
        }
    }
}

/// The row of `model` at its current time.
fn row_of(model: &dyn Locomotor, rot: Rotation) -> Result<TrajectoryRow, MetricsError> {
    let pose = model.pose();
    let n = model.chain().link_count();
    let mut link_centres_m = Vec::with_capacity(n);
    for i in 0..n {
        let p = model
            .link_pose(i)
            .ok_or(MetricsError::InvalidOption {
                name: "link index",
                value: i as f64,
            })?
            .translation();
        link_centres_m.push([p.x, p.y]);
    }
    let mut r = TrajectoryRow {
        time_s: model.time(),
        pose: [pose.x(), pose.y(), model.heading()],
        link_centres_m,
    };
    rot.apply(&mut r);
    Ok(r)
}

/// The model, recording a row after every step it takes (the cycle meter steps it).
struct Recorder<'m> {
    model: &'m mut (dyn Locomotor + Send),
    rows: Vec<TrajectoryRow>,
    error: Option<MetricsError>,
}

impl Recorder<'_> {
    fn record(&mut self) {
        if self.error.is_none() {
            match row_of(self.model, Rotation::NONE) {
                Ok(r) => self.rows.push(r),
                Err(e) => self.error = Some(e),
            }
        }
    }

    /// Records a row if `before` (the time before a step) was left.
    fn after(&mut self, before: f64, result: Result<(), ChainError>) -> Result<(), ChainError> {
        if result.is_ok() && self.model.time() > before {
            self.record();
        }
        result
    }
}

impl Locomotor for Recorder<'_> {
    fn step(&mut self) -> Result<(), ChainError> {
        let t = self.model.time();
        let r = self.model.step();
        self.after(t, r)
    }
    fn advance_to(&mut self, t_end: f64) -> Result<(), ChainError> {
        // One row at the end (the meter steps with `step_towards`, one step a call).
        let t = self.model.time();
        let r = self.model.advance_to(t_end);
        self.after(t, r)
    }
    fn step_towards(&mut self, t_end: f64) -> Result<(), ChainError> {
        let t = self.model.time();
        let r = self.model.step_towards(t_end);
        self.after(t, r)
    }
    fn run_stats(&self) -> Option<RunStats> {
        self.model.run_stats()
    }
    fn relaxation_time(&self) -> Option<f64> {
        self.model.relaxation_time()
    }
    fn time(&self) -> f64 {
        self.model.time()
    }
    fn nominal_step(&self) -> f64 {
        self.model.nominal_step()
    }
    fn period(&self) -> Option<f64> {
        self.model.period()
    }
    fn chain(&self) -> &Chain {
        self.model.chain()
    }
    fn data(&self) -> &ChainData {
        self.model.data()
    }
    fn pose(&self) -> Pose {
        self.model.pose()
    }
    fn heading(&self) -> f64 {
        self.model.heading()
    }
    fn centre_of_mass(&self) -> Vector2<f64> {
        self.model.centre_of_mass()
    }
    fn link_pose(&self, i: usize) -> Option<Pose> {
        self.model.link_pose(i)
    }
    fn link_force(&self, i: usize) -> Option<Vector2<f64>> {
        self.model.link_force(i)
    }
    fn link_velocity(&self, i: usize) -> Option<Vector2<f64>> {
        self.model.link_velocity(i)
    }
    fn joint_torques(&self, torques: &mut [f64]) -> Result<(), ChainError> {
        self.model.joint_torques(torques)
    }
}
