//! Per-cycle metrics from tracked marker positions: the one function that measures a
//! simulation and a robot run alike.

use chain_dynamics::{Locomotor, RunStats};
use gaits::WaveDirection;
use nereis_metrics::{CycleMeter, Scenario};
use serde::{Deserialize, Serialize};

use crate::OptimizeError;

/// Positions of markers over time: marker `m` sits at the centre of link `links[m]` (0-based,
/// tail first, as in `nereis`), and `xy[m][k]` is its position (m, any fixed planar frame) at
/// `times[k]` (s). Time 0 is the start of the commanded gait from rest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarkerTracks {
    /// The link of each marker.
    pub links: Vec<usize>,
    /// Sample times (s), strictly increasing.
    pub times: Vec<f64>,
    /// `xy[m][k]`: marker `m` at `times[k]` (m).
    pub xy: Vec<Vec<[f64; 2]>>,
}

impl MarkerTracks {
    /// Checks the shape: at least two markers on different links, one track per marker, every
    /// track as long as `times`, at least two samples, finite values, increasing times.
    ///
    /// # Errors
    /// [`OptimizeError::InvalidTracks`] saying what is wrong.
    pub fn validate(&self) -> Result<(), OptimizeError> {
        let bad = |m: String| Err(OptimizeError::InvalidTracks(m));
        if self.links.len() != self.xy.len() {
            return bad(format!(
                "{} marker links but {} tracks",
                self.links.len(),
                self.xy.len()
            ));
        }
        let (lo, hi) = (self.links.iter().min(), self.links.iter().max());
        if lo == hi {
            return bad(
                "at least two markers on different links are needed (the body axis joins the \
                 markers on the lowest and the highest link)"
                    .to_owned(),
            );
        }
        if self.times.len() < 2 {
            return bad("at least two samples are needed".to_owned());
        }
        if self
            .times
            .windows(2)
            .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
            || self.times.iter().any(|t| !t.is_finite())
        {
            return bad("the times must be finite and strictly increasing".to_owned());
        }
        for (m, track) in self.xy.iter().enumerate() {
            if track.len() != self.times.len() {
                return bad(format!(
                    "marker {m} (link {}) has {} samples for {} times",
                    self.links[m],
                    track.len(),
                    self.times.len()
                ));
            }
            if track.iter().flatten().any(|v| !v.is_finite()) {
                return bad(format!(
                    "marker {m} (link {}) has a non-finite position",
                    self.links[m]
                ));
            }
        }
        Ok(())
    }

    /// The indices of the markers on the lowest and on the highest link.
    fn ends(&self) -> (usize, usize) {
        let mut tail = 0;
        let mut head = 0;
        for (m, &l) in self.links.iter().enumerate() {
            if l < self.links[tail] {
                tail = m;
            }
            if l > self.links[head] {
                head = m;
            }
        }
        (tail, head)
    }

    /// Marker `m` at time `t` (linear interpolation; `t` within the samples).
    fn at(&self, m: usize, t: f64) -> [f64; 2] {
        let k = self.times.partition_point(|&s| s <= t);
        let k = k.clamp(1, self.times.len() - 1);
        let (t0, t1) = (self.times[k - 1], self.times[k]);
        let a = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let (p, q) = (self.xy[m][k - 1], self.xy[m][k]);
        [p[0] + a * (q[0] - p[0]), p[1] + a * (q[1] - p[1])]
    }

    /// Centroid of the markers at time `t`.
    fn centroid(&self, t: f64) -> [f64; 2] {
        let n = self.xy.len() as f64;
        let mut c = [0.0, 0.0];
        for m in 0..self.xy.len() {
            let p = self.at(m, t);
            c[0] += p[0] / n;
            c[1] += p[1] / n;
        }
        c
    }
}

/// The kinematic metrics of one cycle `[t0, t0 + T]` of marker tracks.
///
/// Definitions (the `nereis-metrics` ones, with the markers standing in for the body; the
/// model page §5, §8):
/// * `d`: displacement of the markers' centroid over the cycle (m). With a marker on every
///   link centre of identical links this is the centre of mass' displacement.
/// * `e`: unit vector of the cycle mean (trapezoidal over the samples, end points
///   interpolated) of (marker on the highest link minus marker on the lowest link), the mean
///   body axis; `w = -e` for a wave towards link 1, else `w = e`.
/// * stride `S_L = d . w`, velocity `S_L / T`, lateral displacement `d . (J e)` (`J` the
///   +90 deg rotation).
/// * heading change: the rotation over the cycle of the vector from the lowest-link marker to
///   the highest-link marker (rad, in `(-pi, pi]`, counter-clockwise positive). Over a whole
///   steady cycle the shape repeats, so this is the rotation of every link, the central one's
///   included.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct KinematicMetrics {
    /// 0-based cycle number (`t0 = cycle T`).
    pub cycle: usize,
    /// Start time (s).
    pub start_time_s: f64,
    /// Period (s).
    pub period_s: f64,
    /// Centroid displacement `d` (m).
    pub displacement_m: [f64; 2],
    /// Mean body axis `e`.
    pub body_axis: [f64; 2],
    /// Stride `S_L` (m).
    pub stride_m: f64,
    /// Mean velocity `S_L / T` (m/s).
    pub velocity_m_per_s: f64,
    /// Heading change (rad).
    pub heading_change_rad: f64,
    /// Lateral displacement (m).
    pub lateral_m: f64,
}

/// The metrics of cycle `cycle` (`[cycle T, (cycle + 1) T]`) of `tracks`, for a gait of period
/// `period_s` whose wave travels in `wave` (`None`: measured along `+e`).
///
/// # Errors
/// [`OptimizeError::InvalidTracks`] for malformed tracks or a non-positive period,
/// [`OptimizeError::TooShort`] if the samples do not cover the cycle.
pub fn cycle_kinematics(
    tracks: &MarkerTracks,
    period_s: f64,
    wave: Option<WaveDirection>,
    cycle: usize,
) -> Result<KinematicMetrics, OptimizeError> {
    tracks.validate()?;
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(OptimizeError::InvalidTracks(format!(
            "the period {period_s} s must be finite and positive"
        )));
    }
    let t0 = cycle as f64 * period_s;
    let t1 = t0 + period_s;
    let (first, last) = (tracks.times[0], tracks.times[tracks.times.len() - 1]);
    let slack = 1e-9 * period_s;
    if t0 < first - slack || t1 > last + slack {
        return Err(OptimizeError::TooShort {
            start_s: first,
            end_s: last,
            period_s,
            first_cycle: cycle,
        });
    }
    let (tail, head) = tracks.ends();
    let axis_at = |t: f64| {
        let (p, q) = (tracks.at(tail, t), tracks.at(head, t));
        [q[0] - p[0], q[1] - p[1]]
    };
    // Trapezoidal mean of the axis over [t0, t1]: interpolated ends, the samples between.
    let mut nodes = vec![t0];
    nodes.extend(
        tracks
            .times
            .iter()
            .copied()
            .filter(|&t| t > t0 + slack && t < t1 - slack),
    );
    nodes.push(t1);
    let mut mean = [0.0, 0.0];
    let mut prev = axis_at(t0);
    for w in nodes.windows(2) {
        let next = axis_at(w[1]);
        let h = 0.5 * (w[1] - w[0]);
        mean[0] += h * (prev[0] + next[0]);
        mean[1] += h * (prev[1] + next[1]);
        prev = next;
    }
    let norm = mean[0].hypot(mean[1]);
    let e = if norm > 0.0 {
        [mean[0] / norm, mean[1] / norm]
    } else {
        [1.0, 0.0]
    };
    let w = match wave {
        Some(WaveDirection::TowardsLink1) => [-e[0], -e[1]],
        _ => e,
    };
    let (c0, c1) = (tracks.centroid(t0), tracks.centroid(t1));
    let d = [c1[0] - c0[0], c1[1] - c0[1]];
    let stride = d[0] * w[0] + d[1] * w[1];
    let (a0, a1) = (axis_at(t0), axis_at(t1));
    let heading = (a0[0] * a1[1] - a0[1] * a1[0]).atan2(a0[0] * a1[0] + a0[1] * a1[1]);
    Ok(KinematicMetrics {
        cycle,
        start_time_s: t0,
        period_s,
        displacement_m: d,
        body_axis: e,
        stride_m: stride,
        velocity_m_per_s: stride / period_s,
        heading_change_rad: heading,
        lateral_m: -d[0] * e[1] + d[1] * e[0],
    })
}

/// The metrics of every whole cycle the tracks cover, from cycle `first_cycle` on.
///
/// # Errors
/// As [`cycle_kinematics`]; [`OptimizeError::TooShort`] if not even one cycle is covered.
pub fn measure_cycles(
    tracks: &MarkerTracks,
    period_s: f64,
    wave: Option<WaveDirection>,
    first_cycle: usize,
) -> Result<Vec<KinematicMetrics>, OptimizeError> {
    tracks.validate()?;
    let last = tracks.times[tracks.times.len() - 1];
    let mut out = Vec::new();
    let mut k = first_cycle;
    while (k + 1) as f64 * period_s <= last * (1.0 + 1e-12) + 1e-12 {
        out.push(cycle_kinematics(tracks, period_s, wave, k)?);
        k += 1;
    }
    if out.is_empty() {
        return Err(OptimizeError::TooShort {
            start_s: tracks.times[0],
            end_s: last,
            period_s,
            first_cycle,
        });
    }
    Ok(out)
}

/// A simulated run of `scenario` from rest over `cycles` whole cycles, as marker tracks: a
/// marker at the centre of each of `links`, sampled at every step of the metrics' step grid
/// (`CycleMeter::steps_per_cycle` per cycle), starting at `t = 0`. Also returns the gait's
/// period and wave direction.
///
/// # Errors
/// [`OptimizeError::Simulation`] for an invalid scenario or a failed step,
/// [`OptimizeError::InvalidTracks`] for a link index out of range.
pub fn simulate_tracks(
    scenario: &Scenario,
    links: &[usize],
    cycles: usize,
) -> Result<(MarkerTracks, f64, Option<WaveDirection>), OptimizeError> {
    let (model, wave) = scenario.build()?;
    let meter = CycleMeter::new(model.as_ref(), wave)?;
    let steps = meter.steps_per_cycle();
    let period = model
        .period()
        .ok_or_else(|| OptimizeError::Simulation("the gait has no period".into()))?;
    let h = period / steps as f64;
    let mut times = Vec::with_capacity(cycles * steps + 1);
    times.push(0.0);
    for c in 0..cycles {
        let t0 = c as f64 * period;
        times.extend((1..=steps).map(|j| t0 + j as f64 * h));
    }
    let (tracks, _) = sample_model(model, links, &times)?;
    Ok((tracks, period, wave))
}

/// A simulated run of `scenario` from rest as marker tracks sampled at `times` (s, from 0,
/// strictly increasing; e.g. a camera's frame times): a marker at the centre of each of
/// `links`. The model advances to each time exactly (a fixed step is cut short there; under
/// error control the step controller lands on it).
///
/// # Errors
/// [`OptimizeError::InvalidTracks`] for no, negative, non-finite or non-increasing times or a
/// link index out of range; [`OptimizeError::Simulation`] for an invalid scenario or a failed
/// step.
pub fn sample_tracks(
    scenario: &Scenario,
    links: &[usize],
    times: &[f64],
) -> Result<MarkerTracks, OptimizeError> {
    sample_tracks_counted(scenario, links, times).map(|(tracks, _)| tracks)
}

/// [`sample_tracks`] and the model's work record.
pub(crate) fn sample_tracks_counted(
    scenario: &Scenario,
    links: &[usize],
    times: &[f64],
) -> Result<(MarkerTracks, Option<RunStats>), OptimizeError> {
    if times.is_empty()
        || times.iter().any(|t| !(t.is_finite() && *t >= 0.0))
        || times.windows(2).any(|w| w[1] <= w[0])
    {
        return Err(OptimizeError::InvalidTracks(
            "the sample times must be finite, >= 0 s and strictly increasing".to_owned(),
        ));
    }
    let (model, _) = scenario.build()?;
    sample_model(model, links, times)
}

/// Advances `model` (at `t = 0`) to each of `times` (checked by the caller) and records the
/// markers at the centres of `links`.
fn sample_model(
    mut model: Box<dyn Locomotor + Send>,
    links: &[usize],
    times: &[f64],
) -> Result<(MarkerTracks, Option<RunStats>), OptimizeError> {
    let n = model.chain().link_count();
    if let Some(&bad) = links.iter().find(|&&l| l >= n) {
        return Err(OptimizeError::InvalidTracks(format!(
            "marker link {bad} does not exist: the robot has links 0 to {}",
            n - 1
        )));
    }
    let mut xy = vec![Vec::with_capacity(times.len()); links.len()];
    for &t in times {
        model.advance_to(t)?;
        for (m, &l) in links.iter().enumerate() {
            let p = model
                .link_pose(l)
                .ok_or_else(|| OptimizeError::Simulation(format!("no link {l}")))?
                .translation();
            xy[m].push([p.x, p.y]);
        }
    }
    Ok((
        MarkerTracks {
            links: links.to_vec(),
            times: times.to_vec(),
            xy,
        },
        model.run_stats(),
    ))
}
