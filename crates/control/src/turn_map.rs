//! The measured turn map of the turning gait: heading change per cycle as a function of the
//! offset psi ([`TurnMap`], [`TurnMap::probe`]).

use chain_dynamics::Locomotor;
use gaits::{GaitKind, GaitParams};

use crate::error::check;
use crate::sensing::wrap;
use crate::{ControlError, GaitCommand};

/// Which way a positive offset psi turns the body: the sign of `d heading / d psi` at the
/// largest offsets ([`TurnMap::sense`]).
///
/// On fine sand the sense **reverses** between small and large offsets (see [`TurnMap`]), so a
/// sense alone does not describe the turn: the heading controller works from the whole measured
/// [`TurnMap`]. The dominant senses measured by [`TurnMap::probe`] (11-link robot, A 30 deg,
/// f 1 Hz, one wavelength, psi up to 15 deg): clockwise for the turning gait (6) on fine sand and
/// under eel-like viscous friction (`c_T / c_N = 1/2`), counter-clockwise under viscous friction
/// with `c_T / c_N = 4`; the in-place rotation (7) turns counter-clockwise on fine sand at
/// psi +10 deg (+7.36 deg per cycle).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TurnSense {
    /// `+psi` decreases the heading (the polychaete-like turning gait on fine sand at large psi;
    /// the default).
    #[default]
    PositivePsiTurnsClockwise,
    /// `+psi` increases the heading.
    PositivePsiTurnsCounterClockwise,
}

impl TurnSense {
    /// `-1` for clockwise, `+1` for counter-clockwise.
    pub fn sign(self) -> f64 {
        match self {
            TurnSense::PositivePsiTurnsClockwise => -1.0,
            TurnSense::PositivePsiTurnsCounterClockwise => 1.0,
        }
    }
}

/// How [`TurnMap::probe`] measures the map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TurnProbe {
    /// The largest offset probed, `|psi| <= max_offset_rad` (rad, in (0, pi/2]; default
    /// 15 deg): the heading controller's clamp.
    pub max_offset_rad: f64,
    /// Samples on each side of zero (1 to 64; default 12): psi takes the `2 n + 1` values
    /// `max_offset_rad * j / n`, `j = -n..=n` (1.25 deg apart at the defaults: fine enough
    /// that the linear interpolation places the fine-sand reversal's zero crossing to a
    /// fraction of a degree; at 2.5 deg it misplaced it by 1 deg).
    pub samples_per_side: usize,
    /// Cycles run from rest before the measurement (1 to 20; default 1): the start transient.
    pub settle_cycles: usize,
    /// Cycles measured (1 to 20; default 1).
    pub measure_cycles: usize,
    /// Samples of the body axis per cycle for the cycle mean (4 to 1000; default 50).
    pub samples_per_cycle: usize,
}

impl Default for TurnProbe {
    fn default() -> Self {
        Self {
            max_offset_rad: 15f64.to_radians(),
            samples_per_side: 12,
            settle_cycles: 1,
            measure_cycles: 1,
            samples_per_cycle: 50,
        }
    }
}

impl TurnProbe {
    fn validate(&self) -> Result<(), ControlError> {
        check(
            "max_offset_rad",
            self.max_offset_rad,
            self.max_offset_rad > 0.0 && self.max_offset_rad <= core::f64::consts::FRAC_PI_2,
            "in (0, pi/2] rad",
        )?;
        let count = |name, v: usize, lo: usize, hi: usize, allowed| {
            check(name, v as f64, (lo..=hi).contains(&v), allowed)
        };
        count("samples_per_side", self.samples_per_side, 1, 64, "1 to 64")?;
        count("settle_cycles", self.settle_cycles, 1, 20, "1 to 20")?;
        count("measure_cycles", self.measure_cycles, 1, 20, "1 to 20")?;
        count(
            "samples_per_cycle",
            self.samples_per_cycle,
            4,
            1000,
            "4 to 1000",
        )?;
        Ok(())
    }

    /// The offsets probed (rad), ascending.
    pub fn offsets(&self) -> Vec<f64> {
        let n = self.samples_per_side as i64;
        (-n..=n)
            .map(|j| self.max_offset_rad * j as f64 / n as f64)
            .collect()
    }
}

/// The turn map of the turning gait (6) for one robot, environment and base gait: the steady
/// heading change per cycle (rad, counter-clockwise positive) at each sampled offset psi (rad),
/// linear between samples. Built by [`probe`](Self::probe) (a short open-loop run of the user's
/// own model per sample) or from a table ([`from_table`](Self::from_table)).
///
/// **The reversal on fine sand.** The turn is not monotonic in psi. Measured by
/// [`probe`](Self::probe) at its defaults (the test `the_turn_map_reverses_on_fine_sand`; 11-link
/// robot, A 30 deg, f 1 Hz, one wavelength, the dynamic model at its default accuracy,
/// single-blade transverse fine sand), deg per cycle:
///
/// | psi (deg) | 0 | 1.25 | 2.5 | 3.75 | 5 | 6.25 | 7.5 | 8.75 | 10 | 11.25 | 12.5 | 13.75 | 15 |
/// |---|---|---|---|---|---|---|---|---|---|---|---|---|---|
/// | fine sand | +0.001 | +0.02 | +0.51 | +0.73 | +0.81 | +1.54 | -1.51 | -4.75 | -7.39 | -10.1 | -14.6 | -21.5 | -26.0 |
///
/// (the direct runs: +0.59, +0.81, -0.06, -7.39, -26.0 at psi 2, 5, 6.8, 10, 15), and
/// `map(-psi) = -map(psi)` to 1e-10 deg (the robot is symmetric). Small offsets turn the body
/// counter-clockwise, weakly; beyond about 6.8 deg the turn reverses and grows to 26 deg per
/// cycle clockwise. Under viscous friction with `c_T / c_N = 4` (quasi-static model) the map is
/// monotonic, counter-clockwise for `+psi` (+5.23 and +14.6 deg per cycle at 5 and 10 deg).
/// Only the 11-link robot at A 30 deg, f 1 Hz was measured; other robots, amplitudes and
/// substrates need their own probe.
///
/// **Branches.** The controller inverts the map on two *branches*: from the sample of the most
/// clockwise turn (the map's minimum) and from that of the most counter-clockwise one (its
/// maximum), the longer of the two strictly monotonic runs of samples that end there. On fine
/// sand they are psi in `[6.25, 15]` deg (turns from +1.54 down to -26.0 deg per cycle) and
/// `[-15, -6.25]` deg ([`branch_offsets`](Self::branch_offsets)); where the turn folds back
/// towards the largest offsets (a 5-link robot under viscous friction turns most at 7.5 deg and
/// less at 10 deg) a branch stops at the extremum. Each branch reaches every turn rate of its
/// sign and, across a reversal, a little of the other sign; together they reach every rate
/// between the map's extremes ([`turn_range`](Self::turn_range)). A monotonic map is one branch.
/// [`sense`](Self::sense) says which way `+psi` turns between the two extremes.
#[derive(Clone, Debug, PartialEq)]
pub struct TurnMap {
    psi_rad: Vec<f64>,
    turn_rad_per_cycle: Vec<f64>,
    /// Sample indices `(first, last)` of the branch through the most clockwise turn.
    min_branch: (usize, usize),
    /// The same for the most counter-clockwise turn.
    max_branch: (usize, usize),
}

/// One of the two branches of a [`TurnMap`] the controller inverts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Branch {
    /// Through the most clockwise turn (the map's minimum).
    Clockwise,
    /// Through the most counter-clockwise turn (its maximum).
    CounterClockwise,
}

/// The indices of the smallest and the largest value (the first of equal ones).
fn extremes(m: &[f64]) -> (usize, usize) {
    let (mut lo, mut hi) = (0, 0);
    for (k, &v) in m.iter().enumerate() {
        if v < m[lo] {
            lo = k;
        }
        if v > m[hi] {
            hi = k;
        }
    }
    (lo, hi)
}

/// The longer (in turn covered) of the two strictly monotonic runs of samples that end at the
/// extremum `i`: `(first, last)` indices.
fn widest_run(m: &[f64], i: usize) -> (usize, usize) {
    let mut left = i;
    if i > 0 {
        let s = (m[i] - m[i - 1]).signum();
        while left > 0 && (m[left] - m[left - 1]) * s > 0.0 {
            left -= 1;
        }
    }
    let mut right = i;
    if i + 1 < m.len() {
        let s = (m[i + 1] - m[i]).signum();
        while right + 1 < m.len() && (m[right + 1] - m[right]) * s > 0.0 {
            right += 1;
        }
    }
    if (m[i] - m[left]).abs() >= (m[i] - m[right]).abs() {
        (left, i)
    } else {
        (i, right)
    }
}

fn bad_map(reason: &'static str) -> ControlError {
    ControlError::InvalidTurnMap { reason }
}

impl TurnMap {
    /// A map from a table: offsets `psi_rad` (rad, finite, strictly increasing, at least two,
    /// within `[-pi/2, pi/2]`) and the heading change per cycle at each (rad, finite).
    ///
    /// # Errors
    /// [`ControlError::InvalidTurnMap`] if the table is malformed, if the turns are all of one
    /// sign (the gait cannot turn both ways within the offsets), or if the two branches (see
    /// [`TurnMap`]) leave a gap of turn rates between them.
    pub fn from_table(
        psi_rad: Vec<f64>,
        turn_rad_per_cycle: Vec<f64>,
    ) -> Result<Self, ControlError> {
        if psi_rad.len() != turn_rad_per_cycle.len() {
            return Err(bad_map("the offsets and the turns differ in length"));
        }
        if psi_rad.len() < 2 {
            return Err(bad_map("at least two samples are needed"));
        }
        if psi_rad
            .iter()
            .chain(&turn_rad_per_cycle)
            .any(|v| !v.is_finite())
        {
            return Err(bad_map("a value is not finite"));
        }
        if psi_rad.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad_map("the offsets must be strictly increasing"));
        }
        if psi_rad
            .iter()
            .any(|p| p.abs() > core::f64::consts::FRAC_PI_2)
        {
            return Err(bad_map("an offset is outside [-pi/2, pi/2] rad"));
        }
        let m = &turn_rad_per_cycle;
        let (i_min, i_max) = extremes(m);
        if !(m[i_min] < 0.0 && m[i_max] > 0.0) {
            return Err(bad_map(
                "the gait must turn both ways within the offsets probed (the turns are all of \
                 one sign); probe larger offsets",
            ));
        }
        let min_branch = widest_run(m, i_min);
        let max_branch = widest_run(m, i_max);
        // The branch to the most clockwise turn covers m[i_min] up to the other end's turn, the
        // other one m[i_max] down to its other end's: they must meet.
        let min_top = m[min_branch.0].max(m[min_branch.1]);
        let max_bottom = m[max_branch.0].min(m[max_branch.1]);
        if min_top < max_bottom {
            return Err(bad_map(
                "the monotonic branches to the largest turns of either sign leave a gap of turn \
                 rates between them (the map reverses more than once); probe with more samples \
                 or another gait",
            ));
        }
        Ok(Self {
            psi_rad,
            turn_rad_per_cycle,
            min_branch,
            max_branch,
        })
    }

    /// A straight-line map through zero: `turn(psi) = sense.sign() * turn_at_max * psi / max`
    /// for `|psi| <= max_offset_rad` (rad, in (0, pi/2]) and `turn_at_max_rad_per_cycle`
    /// (rad, above 0), for a plant whose turn is known to be monotonic (the former
    /// `TurnSense`-only controller, with a known authority).
    ///
    /// # Errors
    /// [`ControlError::InvalidOption`] for a bad offset or turn.
    pub fn linear(
        sense: TurnSense,
        turn_at_max_rad_per_cycle: f64,
        max_offset_rad: f64,
    ) -> Result<Self, ControlError> {
        check(
            "max_offset_rad",
            max_offset_rad,
            max_offset_rad > 0.0 && max_offset_rad <= core::f64::consts::FRAC_PI_2,
            "in (0, pi/2] rad",
        )?;
        check(
            "turn_at_max_rad_per_cycle",
            turn_at_max_rad_per_cycle,
            turn_at_max_rad_per_cycle > 0.0,
            "finite, > 0 rad",
        )?;
        let r = sense.sign() * turn_at_max_rad_per_cycle;
        Self::from_table(vec![-max_offset_rad, max_offset_rad], vec![-r, r])
    }

    /// Measures the map of the turning gait (6) with the base gait `base` (its offset is
    /// ignored): for each offset of [`TurnProbe::offsets`], `build` makes a fresh model at rest
    /// running the command it is given (the user's robot, environment, accuracy and start
    /// pose), which runs `settle_cycles + measure_cycles + 1` cycles; the turn is the change of
    /// the cycle-mean body axis (the angle of `sum_i L_i t_i`, model page §8, sampled
    /// `samples_per_cycle` times a cycle and unwrapped) from cycle `settle_cycles` to cycle
    /// `settle_cycles + measure_cycles`, per cycle.
    ///
    /// Cost: `(2 n + 1) (settle + measure + 1)` cycles of the model, 75 at the defaults (on fine
    /// sand at the default accuracy about 1 s in the workspace's test build).
    ///
    /// # Errors
    /// `build`'s errors; converted from [`ControlError`]: [`ControlError::InvalidOption`] for a
    /// bad probe setting or a base frequency that is not finite and > 0, the model's errors, and
    /// [`ControlError::InvalidTurnMap`] if the measured map cannot steer (see
    /// [`from_table`](Self::from_table)).
    pub fn probe<P, F, E>(mut build: F, base: GaitParams, probe: &TurnProbe) -> Result<Self, E>
    where
        P: Locomotor + ?Sized,
        F: FnMut(GaitCommand) -> Result<Box<P>, E>,
        E: From<ControlError>,
    {
        probe.validate()?;
        check(
            "frequency_hz",
            base.frequency_hz,
            base.frequency_hz > 0.0,
            "finite, > 0 Hz",
        )?;
        let period = 1.0 / base.frequency_hz;
        let offsets = probe.offsets();
        let mut turns = Vec::with_capacity(offsets.len());
        for &psi in &offsets {
            let command = GaitCommand {
                kind: GaitKind::Turning,
                params: GaitParams {
                    offset_rad: psi,
                    ..base
                },
            };
            let mut model = build(command)?;
            let mut last = None;
            let mut mean = |model: &mut P, cycle: usize| -> Result<f64, ControlError> {
                let n = probe.samples_per_cycle;
                let mut sum = 0.0;
                for j in 0..n {
                    let t = period * (cycle as f64 + j as f64 / n as f64);
                    model.advance_to(t)?;
                    let raw = body_axis(&*model);
                    let axis = match last {
                        None => raw,
                        Some(prev) => prev + wrap(raw - prev),
                    };
                    last = Some(axis);
                    sum += axis;
                }
                Ok(sum / n as f64)
            };
            let a = mean(&mut model, probe.settle_cycles)?;
            // Keep the unwrapping continuous through the cycles in between.
            for c in probe.settle_cycles + 1..probe.settle_cycles + probe.measure_cycles {
                mean(&mut model, c)?;
            }
            let b = mean(&mut model, probe.settle_cycles + probe.measure_cycles)?;
            turns.push((b - a) / probe.measure_cycles as f64);
        }
        Ok(Self::from_table(offsets, turns)?)
    }

    /// The samples `(psi_rad, turn_rad_per_cycle)`, psi ascending.
    pub fn samples(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.psi_rad
            .iter()
            .copied()
            .zip(self.turn_rad_per_cycle.iter().copied())
    }

    /// The turn (rad per cycle) at `psi_rad`, linear between samples, clamped to the table's
    /// offsets.
    pub fn turn_at(&self, psi_rad: f64) -> f64 {
        let p = &self.psi_rad;
        let m = &self.turn_rad_per_cycle;
        let x = psi_rad.clamp(p[0], p[p.len() - 1]);
        let k = p.partition_point(|&v| v <= x).clamp(1, p.len() - 1);
        let f = (x - p[k - 1]) / (p[k] - p[k - 1]);
        m[k - 1] + f * (m[k] - m[k - 1])
    }

    /// The offsets' range `(min, max)` (rad): the controller's clamp.
    pub fn offset_range(&self) -> (f64, f64) {
        (self.psi_rad[0], self.psi_rad[self.psi_rad.len() - 1])
    }

    /// The dominant sense: which way `+psi` turns between the offsets of the largest turns of
    /// either sign (clockwise if the most counter-clockwise turn is at the smaller offset).
    pub fn sense(&self) -> TurnSense {
        let (lo, hi) = extremes(&self.turn_rad_per_cycle);
        if hi > lo {
            TurnSense::PositivePsiTurnsCounterClockwise
        } else {
            TurnSense::PositivePsiTurnsClockwise
        }
    }

    /// Checks a sense the user states against the map's [`sense`](Self::sense).
    ///
    /// # Errors
    /// [`ControlError::TurnSenseMismatch`] (naming where the map turns most each way) if they
    /// differ.
    pub fn check_sense(&self, given: TurnSense) -> Result<(), ControlError> {
        if self.sense() == given {
            return Ok(());
        }
        let (lo, hi) = extremes(&self.turn_rad_per_cycle);
        let deg = |v: f64| v.to_degrees();
        Err(ControlError::TurnSenseMismatch {
            ccw_turn_deg: deg(self.turn_rad_per_cycle[hi]),
            ccw_psi_deg: deg(self.psi_rad[hi]),
            cw_turn_deg: deg(self.turn_rad_per_cycle[lo]),
            cw_psi_deg: deg(self.psi_rad[lo]),
        })
    }

    /// Whether the turn reverses: the map is not strictly monotonic over its offsets.
    pub fn reverses(&self) -> bool {
        let m = &self.turn_rad_per_cycle;
        let s = (m[m.len() - 1] - m[0]).signum();
        m.windows(2).any(|w| (w[1] - w[0]) * s <= 0.0)
    }

    /// The turn rates the map reaches, `(min, max)` (rad per cycle): the controller's clamp.
    pub fn turn_range(&self) -> (f64, f64) {
        let m = &self.turn_rad_per_cycle;
        let (lo, hi) = extremes(m);
        (m[lo], m[hi])
    }

    /// The offsets `(min, max)` (rad) of the two branches the controller inverts (see
    /// [`TurnMap`]): on fine sand the counter-clockwise branch is `(-15, -6.25)` deg.
    pub fn branch_offsets(&self, counter_clockwise: bool) -> (f64, f64) {
        let (i, j) = if counter_clockwise {
            self.max_branch
        } else {
            self.min_branch
        };
        (self.psi_rad[i], self.psi_rad[j])
    }

    /// The index range of a branch's samples.
    fn branch_range(&self, b: Branch) -> (usize, usize) {
        match b {
            Branch::Clockwise => self.min_branch,
            Branch::CounterClockwise => self.max_branch,
        }
    }

    /// Whether `branch` reaches the turn `r` (rad per cycle).
    pub(crate) fn reaches(&self, branch: Branch, r: f64) -> bool {
        let (i, j) = self.branch_range(branch);
        let (a, b) = (self.turn_rad_per_cycle[i], self.turn_rad_per_cycle[j]);
        r >= a.min(b) && r <= a.max(b)
    }

    /// The branch of the sign of `r`.
    pub(crate) fn branch_for(&self, r: f64) -> Branch {
        if r < 0.0 {
            Branch::Clockwise
        } else {
            Branch::CounterClockwise
        }
    }

    /// The offset (rad) at which `branch` turns `r` (rad per cycle; clamped to the branch's
    /// range), linear between samples.
    pub(crate) fn invert(&self, branch: Branch, r: f64) -> f64 {
        let (i, j) = self.branch_range(branch);
        let p = &self.psi_rad;
        let m = &self.turn_rad_per_cycle;
        if i == j {
            return p[i];
        }
        for k in i..j {
            let (a, b) = (m[k], m[k + 1]);
            if r >= a.min(b) && r <= a.max(b) {
                let f = (r - a) / (b - a);
                return p[k] + f * (p[k + 1] - p[k]);
            }
        }
        // Outside the branch: its nearer end.
        if (r - m[i]).abs() <= (r - m[j]).abs() {
            p[i]
        } else {
            p[j]
        }
    }
}

/// The body axis (rad, in `(-pi, pi]`): the angle of `sum_i L_i t_i` (model page §8).
pub(crate) fn body_axis<L: Locomotor + ?Sized>(model: &L) -> f64 {
    let (mut ax, mut ay) = (0.0, 0.0);
    for (i, link) in model.chain().links().iter().enumerate() {
        let th = model.link_pose(i).map_or(0.0, |p| p.theta());
        ax += link.length() * th.cos();
        ay += link.length() * th.sin();
    }
    ay.atan2(ax)
}
