//! Calibration of the general law (5) from test-bed data by least squares.

use nalgebra::{DMatrix, DVector};

use crate::directional::{DirectionalLaw, GeneralLaw, STRIBECK_EXP_CUTOFF, StribeckParams};
use crate::error::{FrictionError, Parameter, Requirement, check};
use crate::preset::FINE_SAND_BREAKAWAY_VELOCITY;

/// Largest accepted condition number of the column-scaled design matrix.
pub const MAX_FIT_CONDITION: f64 = 1e10;

/// Grid points (log-spaced) of the break-away velocity search before golden-section refinement.
pub const VB_SEARCH_GRID_POINTS: usize = 48;

/// Which law to fit to samples `(v, y = F/(m g))`. The model is
/// `y(v) = mu + c' v + (sigma - mu) exp(-(3 v/(2 v_b))^3)` with `c' = c/(m g)` (s/m), i.e.
/// (5) divided by the weight for `v >= 0`; the variants fix parts of it.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum FitModel {
    /// `y = mu` (1 parameter): the least-squares `mu` is the mean of the samples.
    Coulomb,
    /// `y = mu + c' v` (2 parameters).
    CoulombViscous,
    /// `y = mu + (sigma - mu) e(v)` (+ `c' v` when `viscous`) with the given `v_b` (m/s, > 0):
    /// linear least squares in `(mu, [c'], sigma - mu)`.
    Stribeck {
        /// Break-away velocity (m/s, finite, > 0).
        v_b: f64,
        /// Whether to fit `c'` too.
        viscous: bool,
    },
    /// As `Stribeck` with `v_b` searched in `[v_b_min, v_b_max]` (m/s): a log-spaced grid of
    /// [`VB_SEARCH_GRID_POINTS`] then golden-section refinement, linear least squares at each
    /// trial `v_b`. `v_b` counts as one more parameter.
    StribeckSearch {
        /// Lower end of the search (m/s, finite, > 0).
        v_b_min: f64,
        /// Upper end of the search (m/s, finite, >= `v_b_min`).
        v_b_max: f64,
        /// Whether to fit `c'` too.
        viscous: bool,
    },
}

impl FitModel {
    /// Number of fitted parameters (the searched `v_b` included).
    pub fn parameter_count(&self) -> usize {
        match *self {
            FitModel::Coulomb => 1,
            FitModel::CoulombViscous => 2,
            FitModel::Stribeck { viscous, .. } => 2 + usize::from(viscous),
            FitModel::StribeckSearch { viscous, .. } => 3 + usize::from(viscous),
        }
    }
}

/// The result of [`fit`]: parameters of (5) per unit weight, and the residual.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Fit {
    /// The model that was fitted.
    pub model: FitModel,
    /// Dynamic (Coulomb) coefficient mu (-).
    pub mu: f64,
    /// Viscous coefficient over weight, `c' = c/(m g)` (s/m); 0 when not fitted.
    pub c_over_weight: f64,
    /// Static coefficient sigma (-); equal to `mu` when the model has no Stribeck term.
    pub sigma: f64,
    /// Break-away velocity (m/s) of Stribeck models; `None` otherwise.
    pub v_b: Option<f64>,
    /// Sum of squared residuals `sum (y_i - y(v_i))^2` (dimensionless^2).
    pub sum_of_squares: f64,
    /// Root-mean-square residual `sqrt(sum_of_squares / n)` (dimensionless).
    pub rms: f64,
    /// Number of samples `n`.
    pub samples: usize,
}

impl Fit {
    /// The fitted curve `y(v) = F/(m g)` at traction speed `v` (m/s, >= 0).
    pub fn predict(&self, v: f64) -> f64 {
        let e = self.v_b.map_or(0.0, |vb| stribeck_column(v, vb));
        self.mu + self.c_over_weight * v + (self.sigma - self.mu) * e
    }

    /// Parameters of (5) for a link of weight `weight_n` (N): `c = c' m g`; `v_b` from the fit,
    /// or [`FINE_SAND_BREAKAWAY_VELOCITY`] when the model has none (then `sigma = mu` and
    /// `v_b` has no effect).
    ///
    /// # Errors
    /// As [`StribeckParams::new`]: e.g. [`FrictionError::StaticBelowDynamic`] when the data
    /// put sigma below mu, or a negative mu or c.
    pub fn params(&self, weight_n: f64) -> Result<StribeckParams, FrictionError> {
        check(Parameter::named("weight"), weight_n, Requirement::Positive)?;
        StribeckParams::new(
            self.mu,
            self.sigma,
            self.c_over_weight * weight_n,
            self.v_b.unwrap_or(FINE_SAND_BREAKAWAY_VELOCITY),
        )
    }

    /// The fitted law as a symmetric [`DirectionalLaw`]: `Coulomb` for [`FitModel::Coulomb`],
    /// `General` otherwise.
    ///
    /// # Errors
    /// As [`Fit::params`].
    pub fn directional_law(&self, weight_n: f64) -> Result<DirectionalLaw, FrictionError> {
        match self.model {
            FitModel::Coulomb => DirectionalLaw::coulomb(self.mu),
            _ => DirectionalLaw::general(GeneralLaw::symmetric(self.params(weight_n)?)?),
        }
    }
}

/// `exp(-(3 v/(2 v_b))^3)` for `v >= 0`.
fn stribeck_column(v: f64, v_b: f64) -> f64 {
    let x = (1.5 * v.abs() / v_b).powi(3);
    if x < STRIBECK_EXP_CUTOFF {
        (-x).exp()
    } else {
        0.0
    }
}

/// Fits `model` to samples `(v, y)`: traction speed `v` (m/s, >= 0) and measured force
/// magnitude over weight `y = |F|/(m g)`, by (linear, or linear plus a 1-D search over `v_b`)
/// least squares.
///
/// A static (break-away) measurement enters as a sample at `v = 0`: there the Stribeck models
/// equal `sigma` (the limit of (5) as `v -> 0+`), so the static value pins `sigma` (see
/// [`ScmMeasurements::samples_with_static`](crate::ScmMeasurements::samples_with_static)).
/// Leave it out of `Coulomb`/`CoulombViscous` fits, which would treat it as a dynamic value.
/// A fit may return `sigma < mu` or a negative coefficient when the data say so; converting it
/// with [`Fit::params`] then reports the error.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use resistive_friction::{BladeOrientation, FitModel, TABLE_I_SINGLE_BLADE, fit};
/// let samples = TABLE_I_SINGLE_BLADE.dynamic_samples(BladeOrientation::Perpendicular);
/// let f = fit(&samples, FitModel::Coulomb).unwrap();
/// assert_relative_eq!(f.mu, 0.884, max_relative = 1e-12); // Table I quotes 0.88
/// ```
///
/// # Errors
/// [`FrictionError::InvalidSample`] for a non-finite sample or negative velocity;
/// [`FrictionError::InvalidParameter`] for an invalid `v_b` or search range;
/// [`FrictionError::TooFewSamples`] when there are fewer samples than parameters;
/// [`FrictionError::Unidentifiable`] when the samples cannot separate the parameters.
pub fn fit(samples: &[(f64, f64)], model: FitModel) -> Result<Fit, FrictionError> {
    for (index, &(velocity, force_ratio)) in samples.iter().enumerate() {
        if !(velocity.is_finite() && force_ratio.is_finite() && velocity >= 0.0) {
            return Err(FrictionError::InvalidSample {
                index,
                velocity,
                force_ratio,
            });
        }
    }
    let parameters = model.parameter_count();
    if samples.len() < parameters {
        return Err(FrictionError::TooFewSamples {
            samples: samples.len(),
            parameters,
        });
    }
    match model {
        FitModel::Coulomb => linear_fit(samples, false, None, model),
        FitModel::CoulombViscous => linear_fit(samples, true, None, model),
        FitModel::Stribeck { v_b, viscous } => {
            check(Parameter::named("v_b"), v_b, Requirement::Positive)?;
            linear_fit(samples, viscous, Some(v_b), model)
        }
        FitModel::StribeckSearch {
            v_b_min,
            v_b_max,
            viscous,
        } => {
            check(Parameter::named("v_b_min"), v_b_min, Requirement::Positive)?;
            check(Parameter::named("v_b_max"), v_b_max, Requirement::Positive)?;
            if v_b_max < v_b_min {
                return Err(FrictionError::InvalidSearchRange { v_b_min, v_b_max });
            }
            search_fit(samples, viscous, v_b_min, v_b_max, model)
        }
    }
}

/// Linear least squares for `(mu, [c'], [sigma - mu])`.
fn linear_fit(
    samples: &[(f64, f64)],
    viscous: bool,
    v_b: Option<f64>,
    model: FitModel,
) -> Result<Fit, FrictionError> {
    let n = samples.len();
    let k = 1 + usize::from(viscous) + usize::from(v_b.is_some());
    let mut a = DMatrix::<f64>::zeros(n, k);
    let y = DVector::<f64>::from_iterator(n, samples.iter().map(|s| s.1));
    for (i, &(v, _)) in samples.iter().enumerate() {
        let mut j = 0;
        a[(i, j)] = 1.0;
        j += 1;
        if viscous {
            a[(i, j)] = v;
            j += 1;
        }
        if let Some(vb) = v_b {
            a[(i, j)] = stribeck_column(v, vb);
        }
    }
    // Equilibrate the columns so the condition number measures identifiability, not units.
    let mut scale = vec![1.0; k];
    for (j, s) in scale.iter_mut().enumerate() {
        let norm = a.column(j).norm();
        *s = if norm > 0.0 { 1.0 / norm } else { 0.0 };
        a.column_mut(j).scale_mut(*s);
    }
    let svd = a.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let condition = if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    };
    if condition.is_nan() || condition > MAX_FIT_CONDITION {
        return Err(FrictionError::Unidentifiable {
            parameters: k,
            condition,
            hint: if v_b.is_some() {
                "sigma needs a sample below about 2 v_b (e.g. the static value at v = 0), \
                 and c needs samples at two or more distinct velocities"
            } else {
                "c needs samples at two or more distinct velocities"
            },
        });
    }
    let z = svd
        .solve(&y, 0.0)
        .map_err(|_| FrictionError::Unidentifiable {
            parameters: k,
            condition,
            hint: "the least-squares solve failed",
        })?;
    let residual = &y - &a * &z;
    let sum_of_squares = residual.norm_squared();
    let coef = |j: usize| z[j] * scale[j];
    let mu = coef(0);
    let c_over_weight = if viscous { coef(1) } else { 0.0 };
    let sigma = if v_b.is_some() { mu + coef(k - 1) } else { mu };
    Ok(Fit {
        model,
        mu,
        c_over_weight,
        sigma,
        v_b,
        sum_of_squares,
        rms: (sum_of_squares / n as f64).sqrt(),
        samples: n,
    })
}

/// Grid plus golden-section search over `ln v_b`, linear least squares inside.
fn search_fit(
    samples: &[(f64, f64)],
    viscous: bool,
    v_b_min: f64,
    v_b_max: f64,
    model: FitModel,
) -> Result<Fit, FrictionError> {
    let (lo, hi) = (v_b_min.ln(), v_b_max.ln());
    let eval = |t: f64| linear_fit(samples, viscous, Some(t.exp()), model);
    let cost = |t: f64| eval(t).map_or(f64::INFINITY, |f| f.sum_of_squares);
    let m = VB_SEARCH_GRID_POINTS;
    let grid = |i: usize| lo + (hi - lo) * i as f64 / (m - 1) as f64;
    let mut best = 0;
    let mut best_cost = f64::INFINITY;
    for i in 0..m {
        let c = cost(grid(i));
        if c < best_cost {
            best_cost = c;
            best = i;
        }
    }
    if !best_cost.is_finite() {
        // Every trial failed: report the error of the middle of the range.
        return eval(0.5 * (lo + hi));
    }
    // Golden-section refinement on the bracket around the best grid point.
    let (mut a, mut b) = (grid(best.saturating_sub(1)), grid((best + 1).min(m - 1)));
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (b - r * (b - a), a + r * (b - a));
    let (mut f1, mut f2) = (cost(x1), cost(x2));
    for _ in 0..80 {
        if (b - a).abs() <= 1e-12 * (1.0 + a.abs()) {
            break;
        }
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - r * (b - a);
            f1 = cost(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + r * (b - a);
            f2 = cost(x2);
        }
    }
    let t = if f1 <= f2 { x1 } else { x2 };
    let refined = eval(t);
    match refined {
        Ok(f) if f.sum_of_squares <= best_cost => Ok(f),
        _ => eval(grid(best)),
    }
}
