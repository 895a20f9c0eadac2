//! Least-squares identification of substrate parameters from tracked runs.

use std::fmt::Display;

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra_lm::{DMatrix, DVector, Dyn, Owned};
use nereis::metrics::Scenario;
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{KinematicMetrics, MarkerTracks, OptimizeError, measure_cycles, simulate_tracks};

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

/// Which per-cycle metrics enter the residuals.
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
    /// Cycles skipped at the start of each run (default 1).
    pub skip_cycles: usize,
    /// The metrics in the residuals (default stride and lateral displacement).
    pub metrics: Vec<FitMetric>,
    /// Confidence level of the intervals (default 0.95).
    pub confidence: f64,
    /// Relative step of the forward-difference Jacobian (default 1e-3; the step is this times
    /// `max(|x|, 1e-3)`). Not finer by default: where the links stick and slip irregularly
    /// (e.g. fine sand at A = 30 deg with the tangential mu near 0.8) the per-cycle metrics
    /// are rough at the 1e-6 scale (lateral displacements jump by 1e-5 m) and a finer
    /// difference quotient is noise.
    pub relative_step: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            skip_cycles: 1,
            metrics: vec![FitMetric::Stride, FitMetric::Lateral],
            confidence: 0.95,
            relative_step: 1e-3,
        }
    }
}

/// One residual: run, cycle, metric, measured and fitted value (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    /// The run's name.
    pub run: String,
    /// The cycle.
    pub cycle: usize,
    /// The metric.
    pub metric: FitMetric,
    /// Measured value.
    pub measured: f64,
    /// Model value at the fit.
    pub fitted: f64,
}

impl Residual {
    /// `measured - fitted`.
    pub fn residual(&self) -> f64 {
        self.measured - self.fitted
    }
}

/// The result of [`fit_substrate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitResult {
    /// The parameters, in order.
    pub names: Vec<String>,
    /// The estimates.
    pub estimate: Vec<f64>,
    /// Standard errors `sqrt(s^2 (J^T J)^-1_ii)`, `s^2 = RSS / (m - p)`.
    pub std_error: Vec<f64>,
    /// Lower ends of the confidence intervals (`estimate - t std_error`).
    pub ci_low: Vec<f64>,
    /// Upper ends.
    pub ci_high: Vec<f64>,
    /// The Student-t quantile `t_{(1 + confidence) / 2, m - p}` used.
    pub t_quantile: f64,
    /// The confidence level.
    pub confidence: f64,
    /// Residual sum of squares (m^2).
    pub rss: f64,
    /// Degrees of freedom `m - p`.
    pub dof: usize,
    /// Every residual at the estimate.
    pub residuals: Vec<Residual>,
    /// Simulations run.
    pub simulations: usize,
}

impl FitResult {
    /// The residual table as CSV text: `run,cycle,metric,measured,fitted,residual`.
    pub fn residual_csv(&self) -> String {
        let mut s = String::from("run,cycle,metric,measured,fitted,residual\n");
        for r in &self.residuals {
            s.push_str(&format!(
                "{},{},{},{},{},{}\n",
                r.run,
                r.cycle,
                r.metric.name(),
                r.measured,
                r.fitted,
                r.residual()
            ));
        }
        s
    }
}

/// The per-run data the residuals use: the measured cycles (alternate ones, see
/// [`fit_substrate`]) and the marker baseline.
struct Prepared {
    name: String,
    links: Vec<usize>,
    cycles: Vec<KinematicMetrics>,
    last_cycle: usize,
    baseline_m: f64,
}

fn metric_value(k: &KinematicMetrics, m: FitMetric, baseline: f64) -> f64 {
    match m {
        FitMetric::Stride => k.stride_m,
        FitMetric::Lateral => k.lateral_m,
        FitMetric::Heading => k.heading_change_rad * baseline,
    }
}

type RunBuilder<'a> = dyn Fn(&[f64], usize) -> Result<Scenario, String> + Sync + 'a;

struct Problem<'a> {
    runs: &'a [Prepared],
    build: &'a RunBuilder<'a>,
    metrics: &'a [FitMetric],
    x: DVector<f64>,
    residuals: Option<DVector<f64>>,
    step: f64,
    simulations: std::sync::atomic::AtomicUsize,
    last_error: std::sync::Mutex<Option<String>>,
}

impl Problem<'_> {
    /// Model values (in residual order) at `x`: every run simulated, measured by the same
    /// function as the data.
    fn model(&self, x: &[f64]) -> Result<Vec<f64>, String> {
        let per_run: Vec<Result<Vec<f64>, String>> = self
            .runs
            .par_iter()
            .enumerate()
            .map(|(r, run)| {
                let scenario = (self.build)(x, r)?;
                self.simulations
                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let (tracks, period, wave) =
                    simulate_tracks(&scenario, &run.links, run.last_cycle + 1)
                        .map_err(|e| e.to_string())?;
                let sim = measure_cycles(&tracks, period, wave, 0).map_err(|e| e.to_string())?;
                let mut out = Vec::new();
                for k in &run.cycles {
                    let s = sim.get(k.cycle).ok_or("the simulation is short")?;
                    for &m in self.metrics {
                        out.push(metric_value(s, m, run.baseline_m));
                    }
                }
                Ok(out)
            })
            .collect();
        let mut all = Vec::new();
        for r in per_run {
            all.extend(r?);
        }
        Ok(all)
    }

    fn measured(&self) -> Vec<f64> {
        let mut out = Vec::new();
        for run in self.runs {
            for k in &run.cycles {
                for &m in self.metrics {
                    out.push(metric_value(k, m, run.baseline_m));
                }
            }
        }
        out
    }

    fn residuals_at(&self, x: &[f64]) -> Option<DVector<f64>> {
        match self.model(x) {
            Ok(model) => {
                let meas = self.measured();
                Some(DVector::from_iterator(
                    meas.len(),
                    meas.iter().zip(&model).map(|(m, f)| f - m),
                ))
            }
            Err(e) => {
                *self.last_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                None
            }
        }
    }

    /// Forward-difference Jacobian of the residuals at `x` (columns computed in parallel).
    fn jacobian_at(&self, x: &[f64], r0: &DVector<f64>) -> Option<DMatrix<f64>> {
        let cols: Vec<Option<DVector<f64>>> = (0..x.len())
            .into_par_iter()
            .map(|j| {
                let h = self.step * x[j].abs().max(1e-3);
                let mut xp = x.to_vec();
                xp[j] += h;
                let rp = self.residuals_at(&xp)?;
                Some((rp - r0) / h)
            })
            .collect();
        let cols: Option<Vec<DVector<f64>>> = cols.into_iter().collect();
        Some(DMatrix::from_columns(&cols?))
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
        self.residuals = self.residuals_at(x.as_slice());
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.residuals.clone()
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let r0 = self.residuals.as_ref()?;
        self.jacobian_at(self.x.as_slice(), r0)
    }
}

/// Fits `parameters` so that simulated runs match `runs` in least squares.
///
/// `build(x, r)` makes the scenario of run `r` (the commanded gait, the robot, the substrate
/// with the fitted values `x` in the order of `parameters`). For each run, the measured
/// cycles from [`FitOptions::skip_cycles`] on, every other one (cycles `skip, skip + 2, ...`,
/// so that no two residuals share a marker sample and independent marker noise gives
/// independent residuals), are compared with the same cycles of a simulation of the run's
/// scenario from rest, both measured by [`crate::cycle_kinematics`] on the same markers; the
/// residuals are the chosen [`FitMetric`]s. The minimiser is the `levenberg-marquardt` crate
/// (a MINPACK-style Levenberg-Marquardt) with a forward-difference Jacobian.
///
/// Confidence intervals: with `J` the Jacobian at the estimate, `s^2 = RSS / (m - p)`,
/// covariance `s^2 (J^T J)^-1`, interval `estimate +- t_{(1+c)/2, m-p} std_error` (the usual
/// linearised intervals; e.g. Seber and Wild, *Nonlinear Regression*, 1989, §5.1).
///
/// # Errors
/// [`OptimizeError::InvalidOption`] for no parameter, a bad confidence or step, or too few
/// residuals (`m <= p`); [`OptimizeError::TooShort`] / [`OptimizeError::InvalidTracks`] for
/// unusable tracks; [`OptimizeError::Fit`] when the simulation fails at some parameter values
/// or `J^T J` is singular (a parameter the data do not determine).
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
    if options.metrics.is_empty() {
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
        let scenario = build_dyn(&x0, r).map_err(|message| OptimizeError::Scenario {
            point: x0.clone(),
            message,
        })?;
        let gait = scenario.gait.gait(scenario.robot.links)?;
        let period = 1.0 / scenario.gait.frequency_hz;
        let all = measure_cycles(
            &run.tracks,
            period,
            gait.wave_direction(),
            options.skip_cycles,
        )?;
        let cycles: Vec<KinematicMetrics> = all.into_iter().step_by(2).collect();
        let last_cycle = cycles.last().map_or(0, |k| k.cycle);
        let (lo, hi) = (
            run.tracks.links.iter().min().copied().unwrap_or(0),
            run.tracks.links.iter().max().copied().unwrap_or(0),
        );
        // Distance between the centres of links `lo` and `hi` of the straight chain.
        let chain = scenario.robot.chain()?;
        let baseline_m: f64 = (lo..hi)
            .map(|k| 0.5 * (chain.links()[k].length() + chain.links()[k + 1].length()))
            .sum();
        prepared.push(Prepared {
            name: run.name.clone(),
            links: run.tracks.links.clone(),
            cycles,
            last_cycle,
            baseline_m,
        });
    }
    let m: usize = prepared
        .iter()
        .map(|r| r.cycles.len() * options.metrics.len())
        .sum();
    if m <= p {
        return Err(OptimizeError::InvalidOption {
            name: "residuals",
            value: m as f64,
            allowed: "more residuals than parameters: record more cycles or runs",
        });
    }
    let mut problem = Problem {
        runs: &prepared,
        build: &build_dyn,
        metrics: &options.metrics,
        x: DVector::from_vec(x0.clone()),
        residuals: None,
        step: options.relative_step,
        simulations: std::sync::atomic::AtomicUsize::new(0),
        last_error: std::sync::Mutex::new(None),
    };
    problem.set_params(&DVector::from_vec(x0));
    if problem.residuals.is_none() {
        return Err(OptimizeError::Fit(format!(
            "the model fails at the initial values: {}",
            problem
                .last_error
                .lock()
                .map(|e| e.clone())
                .ok()
                .flatten()
                .unwrap_or_default()
        )));
    }
    let (problem, report) = LevenbergMarquardt::new().minimize(problem);
    if !report.termination.was_successful() {
        let detail = problem
            .last_error
            .lock()
            .map(|e| e.clone())
            .ok()
            .flatten()
            .unwrap_or_default();
        return Err(OptimizeError::Fit(format!(
            "Levenberg-Marquardt stopped: {:?} {detail}",
            report.termination
        )));
    }
    let x = problem.x.clone();
    let r = problem
        .residuals
        .clone()
        .ok_or_else(|| OptimizeError::Fit("no residuals at the estimate".into()))?;
    let j = problem
        .jacobian_at(x.as_slice(), &r)
        .ok_or_else(|| OptimizeError::Fit("no Jacobian at the estimate".into()))?;
    let rss = r.norm_squared();
    let dof = m - p;
    let s2 = rss / dof as f64;
    let jtj = j.transpose() * &j;
    let inv = jtj
        .clone()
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
    let meas = problem.measured();
    let mut residuals = Vec::with_capacity(m);
    let mut idx = 0;
    for run in &prepared {
        for k in &run.cycles {
            for &metric in &options.metrics {
                residuals.push(Residual {
                    run: run.name.clone(),
                    cycle: k.cycle,
                    metric,
                    measured: meas[idx],
                    fitted: meas[idx] + r[idx],
                });
                idx += 1;
            }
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
        rss,
        dof,
        residuals,
        simulations: problem
            .simulations
            .load(std::sync::atomic::Ordering::Relaxed),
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
