//! Least-squares identification of substrate parameters from tracked runs.

use std::fmt::Display;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use chain_dynamics::RunStats;
use gaits::WaveDirection;
use nalgebra::{DMatrix, DVector};
use nereis_metrics::Scenario;
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use rayon::prelude::*;
use rmpfit::{MPConfig, MPError, MPFitter, MPMaxFev, MPPar, MPResult, MPSide, MPSuccess};
use serde::{Deserialize, Serialize};

use crate::kinematics::sample_tracks_counted;
use crate::{KinematicMetrics, MarkerTracks, OptimizeError, measure_cycles};

/// One measured run: marker tracks recorded while the robot executed the gait of its
/// scenario (the scenario the builder makes for it; time 0 = the gait's start from rest).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeasuredRun {
    /// A label for the residual table.
    pub name: String,
    /// The tracks.
    pub tracks: MarkerTracks,
}

/// A parameter to fit: its name and starting value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitParameter {
    /// The name (e.g. `substrate.tangential.mu`).
    pub name: String,
    /// The starting value.
    pub initial: f64,
}

/// What the residuals of a fit are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitResiduals {
    /// Every coordinate of every marker at every sample (the default): measured minus the
    /// simulation sampled at the same times and mapped into the camera's frame by a rigid
    /// motion fitted per run ([`rigid_alignment`], 3 degrees of freedom per run). For
    /// independent Gaussian marker noise this is the maximum-likelihood fit.
    #[default]
    Positions,
    /// The per-cycle metrics [`FitOptions::metrics`] of alternate cycles from
    /// [`FitOptions::skip_cycles`] on (stride, lateral motion, heading: fewer, derived
    /// residuals; kept for comparison).
    Metrics,
}

impl FitResiduals {
    /// `positions` or `metrics`.
    pub fn name(&self) -> &'static str {
        match self {
            FitResiduals::Positions => "positions",
            FitResiduals::Metrics => "metrics",
        }
    }
}

/// Which per-cycle metrics enter the residuals of a [`FitResiduals::Metrics`] fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitMetric {
    /// The stride `S_L` (m).
    Stride,
    /// The lateral displacement (m).
    Lateral,
    /// The heading change times the marker baseline (rad x m = m, the arc the head marker
    /// sweeps about the tail marker), so it weighs like a displacement.
    Heading,
}

impl FitMetric {
    /// `stride`, `lateral` or `heading`.
    pub fn name(&self) -> &'static str {
        match self {
            FitMetric::Stride => "stride",
            FitMetric::Lateral => "lateral",
            FitMetric::Heading => "heading",
        }
    }
}

/// How a fit runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// What the residuals are (default [`FitResiduals::Positions`]).
    pub residuals: FitResiduals,
    /// [`FitResiduals::Metrics`] only: cycles skipped at the start of each run (default 1).
    pub skip_cycles: usize,
    /// [`FitResiduals::Metrics`] only: the metrics in the residuals (default stride and
    /// lateral displacement).
    pub metrics: Vec<FitMetric>,
    /// Confidence level of the intervals (default 0.95).
    pub confidence: f64,
    /// Relative step of the central-difference Jacobian (default [`FitOptions::DEFAULT_STEP`];
    /// the step is this times `max(|x|, 1e-3)`).
    pub relative_step: f64,
    /// The relative tolerance of error control that the fit's simulations run at, replacing
    /// the scenarios' fixed-step settings (default [`FitOptions::DEFAULT_TOLERANCE`]; `None`:
    /// the scenarios' own settings). See [`fit_substrate`] for why.
    pub tolerance: Option<f64>,
}

impl FitOptions {
    /// The default error-control tolerance of the fit's simulations, 1e-8.
    pub const DEFAULT_TOLERANCE: f64 = 1e-8;
    /// The default relative step of the Jacobian, 1e-4.
    pub const DEFAULT_STEP: f64 = 1e-4;
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            residuals: FitResiduals::Positions,
            skip_cycles: 1,
            metrics: vec![FitMetric::Stride, FitMetric::Lateral],
            confidence: 0.95,
            relative_step: Self::DEFAULT_STEP,
            tolerance: Some(Self::DEFAULT_TOLERANCE),
        }
    }
}

/// A coordinate of a marker position.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Coordinate {
    /// The camera frame's x.
    X,
    /// The camera frame's y.
    Y,
}

impl Coordinate {
    /// `x` or `y`.
    pub fn name(&self) -> &'static str {
        match self {
            Coordinate::X => "x",
            Coordinate::Y => "y",
        }
    }
}

/// What one residual compares.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ResidualSource {
    /// A marker coordinate at a sample ([`FitResiduals::Positions`]).
    Position {
        /// The marker's link.
        link: usize,
        /// The sample's time (s).
        time_s: f64,
        /// The coordinate.
        coordinate: Coordinate,
    },
    /// A per-cycle metric ([`FitResiduals::Metrics`]).
    Metric {
        /// The cycle.
        cycle: usize,
        /// The metric.
        metric: FitMetric,
    },
}

/// One residual: run, what it compares, measured and fitted value (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    /// The run's name.
    pub run: String,
    /// The marker coordinate or metric.
    pub source: ResidualSource,
    /// Measured value (m).
    pub measured: f64,
    /// Model value at the fit (m; for positions, in the camera frame).
    pub fitted: f64,
}

impl Residual {
    /// `measured - fitted`.
    pub fn residual(&self) -> f64 {
        self.measured - self.fitted
    }
}

/// A rigid motion of the plane, `p -> R(angle) p + (x, y)`: the map from the simulation's
/// frame to a run's camera frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    /// Rotation (rad, counter-clockwise).
    pub angle_rad: f64,
    /// Translation x (m).
    pub x_m: f64,
    /// Translation y (m).
    pub y_m: f64,
}

impl CameraFrame {
    /// `R(angle) p + (x, y)`.
    pub fn act(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.angle_rad.sin_cos();
        [
            c * p[0] - s * p[1] + self.x_m,
            s * p[0] + c * p[1] + self.y_m,
        ]
    }
}

/// The rigid motion `T` minimising `sum_k |to_k - T from_k|^2` (2-D Procrustes without
/// scaling, in closed form): with the centroids `f`, `t` and the centred points `a_k`, `b_k`,
/// the angle is `atan2(sum a_k x b_k, sum a_k . b_k)` and the translation `t - R f` (Kabsch's
/// solution, W. Kabsch, *Acta Cryst.* A32, 1976, specialised to the plane). Pairs beyond the
/// shorter slice are ignored; empty input gives the identity.
pub fn rigid_alignment(from: &[[f64; 2]], to: &[[f64; 2]]) -> CameraFrame {
    let n = from.len().min(to.len());
    if n == 0 {
        return CameraFrame {
            angle_rad: 0.0,
            x_m: 0.0,
            y_m: 0.0,
        };
    }
    let mean = |p: &[[f64; 2]]| {
        let mut c = [0.0, 0.0];
        for q in &p[..n] {
            c[0] += q[0];
            c[1] += q[1];
        }
        [c[0] / n as f64, c[1] / n as f64]
    };
    let (f, t) = (mean(from), mean(to));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (a, b) in from[..n].iter().zip(&to[..n]) {
        let a = [a[0] - f[0], a[1] - f[1]];
        let b = [b[0] - t[0], b[1] - t[1]];
        dot += a[0] * b[0] + a[1] * b[1];
        cross += a[0] * b[1] - a[1] * b[0];
    }
    let angle_rad = cross.atan2(dot);
    let (s, c) = angle_rad.sin_cos();
    CameraFrame {
        angle_rad,
        x_m: t[0] - (c * f[0] - s * f[1]),
        y_m: t[1] - (s * f[0] + c * f[1]),
    }
}

/// The result of [`fit_substrate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitResult {
    /// The parameters, in order.
    pub names: Vec<String>,
    /// The estimates.
    pub estimate: Vec<f64>,
    /// Standard errors `sqrt(s^2 (J^T J)^-1_ii)`, `s^2 = RSS / dof`.
    pub std_error: Vec<f64>,
    /// Lower ends of the confidence intervals (`estimate - t std_error`).
    pub ci_low: Vec<f64>,
    /// Upper ends.
    pub ci_high: Vec<f64>,
    /// The Student-t quantile `t_{(1 + confidence) / 2, dof}` used.
    pub t_quantile: f64,
    /// The confidence level.
    pub confidence: f64,
    /// What the residuals are.
    pub kind: FitResiduals,
    /// Residual sum of squares (m^2).
    pub rss: f64,
    /// Degrees of freedom: residuals minus parameters, minus 3 per run for the camera frames
    /// of a [`FitResiduals::Positions`] fit.
    pub dof: usize,
    /// The estimated marker noise `s = sqrt(RSS / dof)` (m).
    pub noise_m: f64,
    /// Every residual at the estimate.
    pub residuals: Vec<Residual>,
    /// [`FitResiduals::Positions`]: each run's fitted camera frame (empty otherwise).
    pub frames: Vec<CameraFrame>,
    /// Simulations run.
    pub simulations: usize,
    /// Integration steps accepted over all simulations (dynamic model; 0 where the model keeps
    /// no record).
    pub steps: u64,
    /// Newton iterations over all simulations (dynamic model).
    pub newton_iterations: u64,
}

impl FitResult {
    /// The residual table as CSV text, one row per residual: for positions
    /// `run,link,time_s,coordinate,measured_m,fitted_m,residual_m`, for metrics
    /// `run,cycle,metric,measured,fitted,residual`.
    pub fn residual_csv(&self) -> String {
        let mut s = String::from(match self.kind {
            FitResiduals::Positions => {
                "run,link,time_s,coordinate,measured_m,fitted_m,residual_m\n"
            }
            FitResiduals::Metrics => "run,cycle,metric,measured,fitted,residual\n",
        });
        for r in &self.residuals {
            let what = match r.source {
                ResidualSource::Position {
                    link,
                    time_s,
                    coordinate,
                } => format!("{link},{time_s},{}", coordinate.name()),
                ResidualSource::Metric { cycle, metric } => {
                    format!("{cycle},{}", metric.name())
                }
            };
            s.push_str(&format!(
                "{},{what},{},{},{}\n",
                r.run,
                r.measured,
                r.fitted,
                r.residual()
            ));
        }
        s
    }
}

/// The per-run data the residuals use.
struct Prepared {
    name: String,
    links: Vec<usize>,
    /// The sample times (s) the simulation is sampled at.
    times: Vec<f64>,
    /// Metrics: the gait's period (s) and wave direction.
    period_s: f64,
    wave: Option<WaveDirection>,
    /// Positions: the measured points, sample-major (`k * markers + m`).
    points: Vec<[f64; 2]>,
    /// Metrics: the measured cycles and the last one, and the marker baseline.
    cycles: Vec<KinematicMetrics>,
    last_cycle: usize,
    baseline_m: f64,
}

impl Prepared {
    fn len(&self, kind: FitResiduals, metrics: usize) -> usize {
        match kind {
            FitResiduals::Positions => 2 * self.points.len(),
            FitResiduals::Metrics => self.cycles.len() * metrics,
        }
    }

    /// The measured values in residual order.
    fn measured(&self, kind: FitResiduals, metrics: &[FitMetric]) -> Vec<f64> {
        match kind {
            FitResiduals::Positions => self.points.iter().flat_map(|p| [p[0], p[1]]).collect(),
            FitResiduals::Metrics => self
                .cycles
                .iter()
                .flat_map(|k| metrics.iter().map(|&m| metric_value(k, m, self.baseline_m)))
                .collect(),
        }
    }

    /// What each residual compares, in residual order.
    fn sources(&self, kind: FitResiduals, metrics: &[FitMetric]) -> Vec<ResidualSource> {
        match kind {
            FitResiduals::Positions => {
                let markers = self.links.len();
                (0..self.points.len())
                    .flat_map(|i| {
                        let (k, m) = (i / markers, i % markers);
                        [Coordinate::X, Coordinate::Y].map(|coordinate| ResidualSource::Position {
                            link: self.links[m],
                            time_s: self.times[k],
                            coordinate,
                        })
                    })
                    .collect()
            }
            FitResiduals::Metrics => self
                .cycles
                .iter()
                .flat_map(|k| {
                    metrics.iter().map(|&metric| ResidualSource::Metric {
                        cycle: k.cycle,
                        metric,
                    })
                })
                .collect(),
        }
    }
}

fn metric_value(k: &KinematicMetrics, m: FitMetric, baseline: f64) -> f64 {
    match m {
        FitMetric::Stride => k.stride_m,
        FitMetric::Lateral => k.lateral_m,
        FitMetric::Heading => k.heading_change_rad * baseline,
    }
}

/// One run's model values in residual order and its camera frame (positions).
type RunValues = (Vec<f64>, Option<CameraFrame>);

type RunBuilder<'a> = dyn Fn(&[f64], usize) -> Result<Scenario, String> + Sync + 'a;

struct Problem<'a> {
    runs: &'a [Prepared],
    build: &'a RunBuilder<'a>,
    kind: FitResiduals,
    metrics: &'a [FitMetric],
    tolerance: Option<f64>,
    measured: Vec<f64>,
    /// The last residuals computed (the point's bits, the residuals): MPFIT asks for the
    /// residuals at the point whose Jacobian it wants, which it has just evaluated.
    last: Option<(Vec<u64>, Vec<f64>)>,
    config: MPConfig,
    pars: Vec<MPPar>,
    step: f64,
    simulations: AtomicUsize,
    steps: AtomicU64,
    newton_iterations: AtomicU64,
    last_error: Mutex<Option<String>>,
}

impl Problem<'_> {
    /// Run `r`'s scenario at `x`, with the fit's accuracy.
    fn scenario(&self, x: &[f64], r: usize) -> Result<Scenario, String> {
        let mut s = (self.build)(x, r)?;
        if let Some(tol) = self.tolerance {
            s.simulation.tolerance = Some(tol);
            s.simulation.steps_per_cycle = None;
            s.simulation.time_step = None;
        }
        Ok(s)
    }

    fn count(&self, stats: Option<RunStats>) {
        if let Some(st) = stats {
            self.steps.fetch_add(st.steps_accepted, Ordering::Relaxed);
            self.newton_iterations
                .fetch_add(st.newton_iterations, Ordering::Relaxed);
        }
    }

    /// Run `r`'s model values (in residual order) at `x`, and its camera frame (positions).
    fn run_model(&self, x: &[f64], r: usize) -> Result<RunValues, String> {
        let run = &self.runs[r];
        let scenario = self.scenario(x, r)?;
        self.simulations.fetch_add(1, Ordering::Relaxed);
        match self.kind {
            FitResiduals::Positions => {
                let (tracks, stats) = sample_tracks_counted(&scenario, &run.links, &run.times)
                    .map_err(|e| e.to_string())?;
                self.count(stats);
                let markers = run.links.len();
                let sim: Vec<[f64; 2]> = (0..run.points.len())
                    .map(|i| tracks.xy[i % markers][i / markers])
                    .collect();
                let frame = rigid_alignment(&sim, &run.points);
                Ok((
                    sim.iter()
                        .flat_map(|&p| {
                            let q = frame.act(p);
                            [q[0], q[1]]
                        })
                        .collect(),
                    Some(frame),
                ))
            }
            FitResiduals::Metrics => {
                let (tracks, stats) = sample_tracks_counted(&scenario, &run.links, &run.times)
                    .map_err(|e| e.to_string())?;
                self.count(stats);
                let sim = measure_cycles(&tracks, run.period_s, run.wave, 0)
                    .map_err(|e| e.to_string())?;
                let mut out = Vec::new();
                for k in &run.cycles {
                    let s = sim.get(k.cycle).ok_or("the simulation is short")?;
                    for &m in self.metrics {
                        out.push(metric_value(s, m, run.baseline_m));
                    }
                }
                Ok((out, None))
            }
        }
    }

    /// Model values (in residual order) at `x` and the camera frames: every run simulated
    /// (in parallel).
    fn model(&self, x: &[f64]) -> Result<(Vec<f64>, Vec<CameraFrame>), String> {
        let per_run: Vec<Result<RunValues, String>> = (0..self.runs.len())
            .into_par_iter()
            .map(|r| self.run_model(x, r))
            .collect();
        let mut all = Vec::with_capacity(self.measured.len());
        let mut frames = Vec::new();
        for r in per_run {
            let (values, frame) = r?;
            all.extend(values);
            frames.extend(frame);
        }
        Ok((all, frames))
    }

    /// `model - measured` at `x` (`None` if a simulation fails; the error is kept).
    fn residuals_at(&self, x: &[f64]) -> Option<DVector<f64>> {
        match self.model(x) {
            Ok((model, _)) => Some(DVector::from_iterator(
                model.len(),
                model.iter().zip(&self.measured).map(|(f, m)| f - m),
            )),
            Err(e) => {
                *self.last_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                None
            }
        }
    }

    /// Central-difference Jacobian of the residuals at `x` (columns computed in parallel).
    fn jacobian_at(&self, x: &[f64]) -> Option<DMatrix<f64>> {
        let cols: Vec<Option<DVector<f64>>> = (0..x.len())
            .into_par_iter()
            .map(|j| {
                let h = self.step * x[j].abs().max(1e-3);
                let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
                xp[j] += h;
                xm[j] -= h;
                let (rp, rm) = rayon::join(|| self.residuals_at(&xp), || self.residuals_at(&xm));
                Some((rp? - rm?) / (2.0 * h))
            })
            .collect();
        let cols: Option<Vec<DVector<f64>>> = cols.into_iter().collect();
        Some(DMatrix::from_columns(&cols?))
    }

    fn error_text(&self) -> String {
        self.last_error
            .lock()
            .map(|e| e.clone())
            .ok()
            .flatten()
            .unwrap_or_default()
    }
}

impl Problem<'_> {
    /// The residuals at `x`, from [`Problem::last`] when `x` is its point.
    fn residuals_cached(&mut self, x: &[f64]) -> MPResult<&[f64]> {
        let key: Vec<u64> = x.iter().map(|v| v.to_bits()).collect();
        if self.last.as_ref().is_none_or(|(k, _)| *k != key) {
            let r = self.residuals_at(x).ok_or(MPError::Eval)?;
            self.last = Some((key, r.iter().copied().collect()));
        }
        Ok(self.last.as_ref().map_or(&[][..], |(_, r)| r.as_slice()))
    }
}

impl MPFitter for Problem<'_> {
    fn eval(&mut self, params: &[f64], deviates: &mut [f64]) -> MPResult<()> {
        deviates.copy_from_slice(self.residuals_cached(params)?);
        Ok(())
    }

    fn number_of_points(&self) -> usize {
        self.measured.len()
    }

    fn config(&self) -> &MPConfig {
        &self.config
    }

    fn parameters(&self) -> &[MPPar] {
        &self.pars
    }

    fn jacobian(
        &mut self,
        params: &[f64],
        deviates: &mut [f64],
        derivs: &mut [Option<Vec<f64>>],
    ) -> MPResult<()> {
        deviates.copy_from_slice(self.residuals_cached(params)?);
        let j = self.jacobian_at(params).ok_or(MPError::Eval)?;
        for (i, column) in derivs.iter_mut().enumerate() {
            if let Some(column) = column {
                column.copy_from_slice(j.column(i).as_slice());
            }
        }
        Ok(())
    }
}

/// Fits `parameters` so that simulated runs match `runs` in least squares.
///
/// `build(x, r)` makes the scenario of run `r` (the commanded gait, the robot, the substrate
/// with the fitted values `x` in the order of `parameters`).
///
/// # Residuals
/// * [`FitResiduals::Positions`] (the default): each run's scenario is simulated from rest
///   and sampled at the run's sample times (s, from 0; [`crate::sample_tracks`]); the
///   simulated markers are mapped onto the measured ones by the rigid motion that fits them
///   best ([`rigid_alignment`]: the camera's frame is unknown), and every coordinate of every
///   marker at every sample is a residual. With independent Gaussian marker noise of one
///   standard deviation these are the maximum-likelihood residuals; the frame is eliminated in
///   closed form (variable projection, G. H. Golub and V. Pereyra, *SIAM J. Numer. Anal.* 10,
///   1973), so the Jacobian of the projected residuals gives the parameters' covariance with
///   the frames' uncertainty accounted for, and the frames take 3 degrees of freedom per run.
/// * [`FitResiduals::Metrics`]: the measured cycles from [`FitOptions::skip_cycles`] on,
///   every other one (so that no two residuals share a marker sample), compared with the same
///   cycles of a simulation from rest sampled at the run's times, both measured by
///   [`crate::cycle_kinematics`]; the residuals are the chosen [`FitMetric`]s.
///
/// # Accuracy of the simulations
/// By default the fit simulates with error control at [`FitOptions::DEFAULT_TOLERANCE`],
/// whatever the scenarios say. A fixed-step simulation of stick-slip (the Stribeck laws) is
/// not a smooth function of the friction parameters: which step a link sticks or slips in
/// changes discretely as a parameter moves, so the marker positions jump, and a
/// finite-difference Jacobian across such jumps, and the intervals built on it, are wrong
/// (measured on fine sand: see the crate's `tests/identify.rs`). Under error control every
/// step ends just past a stick-slip switch and the positions follow the parameters to about
/// the tolerance, well below the Jacobian's step.
///
/// The minimiser is MINPACK's Levenberg-Marquardt as the `rmpfit` crate (a port of C. B.
/// Markwardt's CMPFIT) has it, `ftol = xtol = sqrt(eps)`, the orthogonality test off, at most
/// `100 (p + 1)` residual evaluations, with a central-difference Jacobian.
///
/// # Confidence intervals
/// With `J` the Jacobian at the estimate, `s^2 = RSS / dof`, covariance `s^2 (J^T J)^-1`,
/// interval `estimate +- t_{(1+c)/2, dof} std_error` (the usual linearised intervals; e.g.
/// Seber and Wild, *Nonlinear Regression*, 1989, §5.1).
///
/// # Errors
/// [`OptimizeError::InvalidOption`] for no parameter, a bad confidence, step or tolerance, or
/// too few residuals (`dof = 0`); [`OptimizeError::TooShort`] / [`OptimizeError::InvalidTracks`]
/// for unusable tracks (negative sample times included); [`OptimizeError::Fit`] when the
/// simulation fails at some parameter values or `J^T J` is singular (a parameter the data do
/// not determine).
pub fn fit_substrate<F, E>(
    runs: &[MeasuredRun],
    parameters: &[FitParameter],
    build: F,
    options: &FitOptions,
) -> Result<FitResult, OptimizeError>
where
    F: Fn(&[f64], usize) -> Result<Scenario, E> + Sync,
    E: Display,
{
    let p = parameters.len();
    if p == 0 {
        return Err(OptimizeError::InvalidOption {
            name: "parameters",
            value: 0.0,
            allowed: "at least one parameter to fit",
        });
    }
    if runs.is_empty() {
        return Err(OptimizeError::InvalidOption {
            name: "runs",
            value: 0.0,
            allowed: "at least one run",
        });
    }
    if !(options.confidence > 0.0 && options.confidence < 1.0) {
        return Err(OptimizeError::InvalidOption {
            name: "confidence",
            value: options.confidence,
            allowed: "strictly between 0 and 1",
        });
    }
    if !(options.relative_step > 0.0 && options.relative_step < 0.1) {
        return Err(OptimizeError::InvalidOption {
            name: "relative_step",
            value: options.relative_step,
            allowed: "in (0, 0.1)",
        });
    }
    if let Some(tol) = options.tolerance
        && !(1e-10..=0.1).contains(&tol)
    {
        return Err(OptimizeError::InvalidOption {
            name: "tolerance",
            value: tol,
            allowed: "from 1e-10 to 0.1 (or none: the scenarios' own settings)",
        });
    }
    let kind = options.residuals;
    if kind == FitResiduals::Metrics && options.metrics.is_empty() {
        return Err(OptimizeError::InvalidOption {
            name: "metrics",
            value: 0.0,
            allowed: "at least one of stride, lateral, heading",
        });
    }
    let x0: Vec<f64> = parameters.iter().map(|q| q.initial).collect();
    if let Some(q) = parameters.iter().find(|q| !q.initial.is_finite()) {
        return Err(OptimizeError::InvalidParameter {
            name: q.name.clone(),
            reason: "the initial value must be finite".into(),
        });
    }
    let build_dyn = |x: &[f64], r: usize| build(x, r).map_err(|e| e.to_string());
    let mut prepared = Vec::new();
    for (r, run) in runs.iter().enumerate() {
        run.tracks.validate()?;
        let scenario = build_dyn(&x0, r).map_err(|message| OptimizeError::Scenario {
            point: x0.clone(),
            message,
        })?;
        let mut prep = Prepared {
            name: run.name.clone(),
            links: run.tracks.links.clone(),
            times: run.tracks.times.clone(),
            period_s: 0.0,
            wave: None,
            points: Vec::new(),
            cycles: Vec::new(),
            last_cycle: 0,
            baseline_m: 0.0,
        };
        if let Some(t) = run.tracks.times.iter().find(|t| **t < 0.0) {
            return Err(OptimizeError::InvalidTracks(format!(
                "run `{}`: sample time {t} s is before the gait's start (time 0)",
                run.name
            )));
        }
        match kind {
            FitResiduals::Positions => {
                let markers = run.tracks.links.len();
                prep.points = (0..prep.times.len() * markers)
                    .map(|i| run.tracks.xy[i % markers][i / markers])
                    .collect();
            }
            FitResiduals::Metrics => {
                let gait = scenario.gait.gait(scenario.robot.links)?;
                let period = 1.0 / scenario.gait.frequency_hz;
                let all = measure_cycles(
                    &run.tracks,
                    period,
                    gait.wave_direction(),
                    options.skip_cycles,
                )?;
                prep.cycles = all.into_iter().step_by(2).collect();
                prep.period_s = period;
                prep.wave = gait.wave_direction();
                prep.last_cycle = prep.cycles.last().map_or(0, |k| k.cycle);
                let (lo, hi) = (
                    run.tracks.links.iter().min().copied().unwrap_or(0),
                    run.tracks.links.iter().max().copied().unwrap_or(0),
                );
                // Distance between the centres of links `lo` and `hi` of the straight chain.
                let chain = scenario.robot.chain()?;
                prep.baseline_m = (lo..hi)
                    .map(|k| 0.5 * (chain.links()[k].length() + chain.links()[k + 1].length()))
                    .sum();
            }
        }
        prepared.push(prep);
    }
    let m: usize = prepared
        .iter()
        .map(|r| r.len(kind, options.metrics.len()))
        .sum();
    let frame_dof = match kind {
        FitResiduals::Positions => 3 * prepared.len(),
        FitResiduals::Metrics => 0,
    };
    if m <= p + frame_dof {
        return Err(OptimizeError::InvalidOption {
            name: "residuals",
            value: m as f64,
            allowed: "more residuals than parameters (and 3 per run for the camera frames of a \
                      positions fit): record more samples or runs",
        });
    }
    let measured: Vec<f64> = prepared
        .iter()
        .flat_map(|r| r.measured(kind, &options.metrics))
        .collect();
    let mut problem = Problem {
        runs: &prepared,
        build: &build_dyn,
        kind,
        metrics: &options.metrics,
        tolerance: options.tolerance,
        measured,
        last: None,
        // MINPACK's recommended ftol = xtol = sqrt(eps) (tighter asks for more than
        // simulations under error control can give and wastes iterations on their noise); no
        // orthogonality test (gtol, which MPFIT wants positive); the evaluations MINPACK's
        // lmder allows, 100 (p + 1).
        config: MPConfig {
            ftol: f64::EPSILON.sqrt(),
            xtol: f64::EPSILON.sqrt(),
            gtol: f64::MIN_POSITIVE,
            max_fev: MPMaxFev::Limited(100 * (p + 1)),
            ..MPConfig::default()
        },
        pars: (0..p)
            .map(|_| MPPar {
                side: MPSide::User,
                ..MPPar::default()
            })
            .collect(),
        step: options.relative_step,
        simulations: AtomicUsize::new(0),
        steps: AtomicU64::new(0),
        newton_iterations: AtomicU64::new(0),
        last_error: Mutex::new(None),
    };
    if problem.residuals_cached(&x0).is_err() {
        return Err(OptimizeError::Fit(format!(
            "the model fails at the initial values: {}",
            problem.error_text()
        )));
    }
    let mut x_fit = x0.clone();
    let status = problem.mpfit(&mut x_fit).map_err(|e| {
        OptimizeError::Fit(format!(
            "Levenberg-Marquardt stopped: {e} {}",
            problem.error_text()
        ))
    })?;
    let stopped = match status.success {
        MPSuccess::Chi | MPSuccess::Par | MPSuccess::Both | MPSuccess::Dir => None,
        MPSuccess::MaxIter => Some("the iteration limit was reached before convergence"),
        MPSuccess::Ftol | MPSuccess::Xtol | MPSuccess::Gtol => {
            Some("no further improvement is possible at the tolerances")
        }
        MPSuccess::NotDone => Some("the fit did not finish"),
    };
    if let Some(why) = stopped {
        return Err(OptimizeError::Fit(format!(
            "Levenberg-Marquardt stopped: {why} after {} residual evaluations {}",
            status.n_fev,
            problem.error_text()
        )));
    }
    let x = DVector::from_vec(x_fit);
    let (model, frames) = problem
        .model(x.as_slice())
        .map_err(|e| OptimizeError::Fit(format!("no residuals at the estimate: {e}")))?;
    let j = problem.jacobian_at(x.as_slice()).ok_or_else(|| {
        OptimizeError::Fit(format!(
            "no Jacobian at the estimate: {}",
            problem.error_text()
        ))
    })?;
    let rss: f64 = model
        .iter()
        .zip(&problem.measured)
        .map(|(f, m)| (f - m) * (f - m))
        .sum();
    let dof = m - p - frame_dof;
    let s2 = rss / dof as f64;
    let jtj = j.transpose() * &j;
    let inv = jtj
        .try_inverse()
        .filter(|i| i.iter().all(|v| v.is_finite()))
        .ok_or_else(|| {
            OptimizeError::Fit(
                "J^T J is singular: the runs do not determine every parameter (fit fewer, or \
                 add runs with other gaits)"
                    .into(),
            )
        })?;
    let t = student_t_quantile(0.5 * (1.0 + options.confidence), dof);
    let std_error: Vec<f64> = (0..p).map(|i| (s2 * inv[(i, i)]).max(0.0).sqrt()).collect();
    let estimate: Vec<f64> = x.iter().copied().collect();
    let mut residuals = Vec::with_capacity(m);
    let mut idx = 0;
    for run in &prepared {
        for source in run.sources(kind, &options.metrics) {
            residuals.push(Residual {
                run: run.name.clone(),
                source,
                measured: problem.measured[idx],
                fitted: model[idx],
            });
            idx += 1;
        }
    }
    Ok(FitResult {
        names: parameters.iter().map(|q| q.name.clone()).collect(),
        ci_low: estimate
            .iter()
            .zip(&std_error)
            .map(|(e, s)| e - t * s)
            .collect(),
        ci_high: estimate
            .iter()
            .zip(&std_error)
            .map(|(e, s)| e + t * s)
            .collect(),
        estimate,
        std_error,
        t_quantile: t,
        confidence: options.confidence,
        kind,
        rss,
        dof,
        noise_m: s2.sqrt(),
        residuals,
        frames,
        simulations: problem.simulations.load(Ordering::Relaxed),
        steps: problem.steps.load(Ordering::Relaxed),
        newton_iterations: problem.newton_iterations.load(Ordering::Relaxed),
    })
}

/// The standard normal quantile (Acklam's rational approximation refined by one Halley step
/// on `erfc`; absolute error below 1e-9 for `0 < p < 1`).
pub fn normal_quantile(p: f64) -> f64 {
    // Acklam's coefficients.
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let lower = 0.02425;
    if p < lower {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - lower {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// `P(|T| <= t)` for Student's t with `nu` (whole, >= 1) degrees of freedom, by the closed
/// forms of Abramowitz and Stegun 26.7.3 (odd `nu`) and 26.7.4 (even `nu`).
fn student_t_central(t: f64, nu: usize) -> f64 {
    let theta = (t / (nu as f64).sqrt()).atan();
    let (s, c) = theta.sin_cos();
    let c2 = c * c;
    if nu % 2 == 1 {
        if nu == 1 {
            return 2.0 * theta / std::f64::consts::PI;
        }
        // cos + (2/3) cos^3 + (2 4)/(3 5) cos^5 + ... up to cos^(nu - 2).
        let mut term = c;
        let mut sum = c;
        let mut k = 1;
        while k + 2 < nu {
            term *= c2 * (k + 1) as f64 / (k + 2) as f64;
            sum += term;
            k += 2;
        }
        2.0 / std::f64::consts::PI * (theta + s * sum)
    } else {
        // 1 + (1/2) cos^2 + (1 3)/(2 4) cos^4 + ... up to cos^(nu - 2).
        let mut term = 1.0;
        let mut sum = 1.0;
        let mut k = 0;
        while k + 2 < nu {
            term *= c2 * (k + 1) as f64 / (k + 2) as f64;
            sum += term;
            k += 2;
        }
        s * sum
    }
}

/// The Student-t quantile `t_{p, nu}` (`0.5 <= p < 1`, whole `nu >= 1`): the exact
/// distribution (the closed forms of Abramowitz and Stegun 26.7.3-4) inverted by bisection to 1e-12.
pub fn student_t_quantile(p: f64, nu: usize) -> f64 {
    let target = (2.0 * p - 1.0).clamp(0.0, 1.0);
    let nu = nu.max(1);
    let (mut lo, mut hi) = (0.0, 1.0);
    while student_t_central(hi, nu) < target && hi < 1e12 {
        hi *= 2.0;
    }
    while hi - lo > 1e-12 * hi.max(1.0) {
        let mid = 0.5 * (lo + hi);
        if student_t_central(mid, nu) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Adds independent Gaussian noise of standard deviation `sigma_m` (m) to every coordinate of
/// `tracks` (seeded xoshiro256++, Box-Muller), as a camera's marker noise.
///
/// # Errors
/// [`OptimizeError::InvalidOption`] for a negative or non-finite `sigma_m`.
pub fn add_marker_noise(
    tracks: &MarkerTracks,
    sigma_m: f64,
    seed: u64,
) -> Result<MarkerTracks, OptimizeError> {
    if !(sigma_m.is_finite() && sigma_m >= 0.0) {
        return Err(OptimizeError::InvalidOption {
            name: "sigma_m",
            value: sigma_m,
            allowed: "finite and >= 0",
        });
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut uniform = move || ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let mut out = tracks.clone();
    for track in &mut out.xy {
        for p in track.iter_mut() {
            let (u1, u2) = (uniform(), uniform());
            let r = (-2.0 * u1.ln()).sqrt();
            let a = 2.0 * std::f64::consts::PI * u2;
            p[0] += sigma_m * r * a.cos();
            p[1] += sigma_m * r * a.sin();
        }
    }
    Ok(out)
}
