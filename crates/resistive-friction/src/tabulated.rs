//! The tabulated angle-of-attack law [`TabulatedLaw`], its CSV table, its fit from samples and
//! its errors.

use std::fmt::Write as _;

use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

use crate::contact::RestForceSet;
use crate::error::{FrictionError, Parameter, Requirement};
use crate::fit::MAX_FIT_CONDITION;
use crate::law::{FrictionLaw, LawContext, QuasiStaticForm};
use crate::regularization::Regularization;

/// The CSV header [`TabulatedLaw::from_csv`] requires and [`TabulatedLaw::to_csv`] writes.
pub const TABLE_CSV_HEADER: &str = "angle_deg,f_t_over_mg,f_n_over_mg";

/// One row of an angle-of-attack table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AngleRow {
    /// Angle of attack (deg, in `[0, 90]`): the angle between the link axis and its centre's
    /// velocity, folded into the first quadrant.
    pub angle_deg: f64,
    /// Magnitude of the tangential force over the weight, `|F_T| / (m g)` (dimensionless, >= 0).
    pub f_t_over_mg: f64,
    /// Magnitude of the normal force over the weight, `|F_N| / (m g)` (dimensionless, >= 0).
    pub f_n_over_mg: f64,
}

impl AngleRow {
    /// A row at `angle_deg` (deg) with force magnitudes `f_t_over_mg`, `f_n_over_mg` (over `m g`).
    pub const fn new(angle_deg: f64, f_t_over_mg: f64, f_n_over_mg: f64) -> Self {
        Self {
            angle_deg,
            f_t_over_mg,
            f_n_over_mg,
        }
    }
}

/// Which column of a table (or which component of a sample) a [`TableError`] is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum TableColumn {
    /// `angle_deg`.
    Angle,
    /// `f_t_over_mg`.
    Tangential,
    /// `f_n_over_mg`.
    Normal,
    /// A drag sample's `drag_over_mg`.
    Drag,
}

impl std::fmt::Display for TableColumn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TableColumn::Angle => "angle_deg",
            TableColumn::Tangential => "f_t_over_mg",
            TableColumn::Normal => "f_n_over_mg",
            TableColumn::Drag => "drag_over_mg",
        })
    }
}

/// What is wrong with an angle-of-attack table, its CSV text, or the samples of a fit.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TableError {
    /// Fewer than two rows.
    #[error("the table has {rows} rows; at least 2 are needed (one at 0 deg and one at 90 deg)")]
    TooFewRows {
        /// Rows given.
        rows: usize,
    },
    /// A value is NaN or infinite.
    #[error("row {row}: {column} = {value} is not finite")]
    NonFinite {
        /// Row index (0-based, data rows).
        row: usize,
        /// Column.
        column: TableColumn,
        /// The value.
        value: f64,
    },
    /// Angles not strictly increasing (unsorted or duplicate).
    #[error(
        "row {row}: angle {angle_deg} deg does not follow {previous_deg} deg; \
         angles must be strictly increasing (sorted, no duplicates)"
    )]
    NotIncreasing {
        /// Row index.
        row: usize,
        /// Its angle (deg).
        angle_deg: f64,
        /// The previous row's angle (deg).
        previous_deg: f64,
    },
    /// The table does not span exactly the quadrant `[0, 90]` deg.
    #[error(
        "the table spans {first_deg} to {last_deg} deg; it must start at exactly 0 and end at \
         exactly 90 deg (the law is extended to other angles by the link's symmetries)"
    )]
    AngleRange {
        /// First angle (deg).
        first_deg: f64,
        /// Last angle (deg).
        last_deg: f64,
    },
    /// A negative force magnitude: the component would push along the motion, and the law
    /// would not dissipate.
    #[error(
        "row {row}: {column} = {value} is negative; force magnitudes must be >= 0 so that each \
         component opposes the motion (F . v <= 0)"
    )]
    NotDissipative {
        /// Row index.
        row: usize,
        /// Column.
        column: TableColumn,
        /// The value.
        value: f64,
    },
    /// The CSV text has no header line.
    #[error("the CSV text has no header; the first non-comment line must be `{TABLE_CSV_HEADER}`")]
    MissingHeader,
    /// The CSV header names other columns.
    #[error("CSV line {line}: header `{found}`; expected `{TABLE_CSV_HEADER}`")]
    WrongHeader {
        /// Line number (1-based).
        line: usize,
        /// The header found.
        found: String,
    },
    /// A CSV data line has the wrong number of fields.
    #[error("CSV line {line}: {found} fields; expected 3 ({TABLE_CSV_HEADER})")]
    WrongFieldCount {
        /// Line number (1-based).
        line: usize,
        /// Fields found.
        found: usize,
    },
    /// A CSV field is not a number.
    #[error("CSV line {line}: {column} `{text}` is not a number")]
    NotANumber {
        /// Line number (1-based).
        line: usize,
        /// Column.
        column: TableColumn,
        /// The field's text.
        text: String,
    },
    /// A fit sample is not finite, or its angle is outside `[0, 90]` deg, or its force is negative.
    #[error(
        "sample {index}: {column} = {value} is invalid: angles must be finite and in [0, 90] deg, \
         force ratios finite and >= 0"
    )]
    InvalidSample {
        /// Sample index.
        index: usize,
        /// Which value.
        column: TableColumn,
        /// The value.
        value: f64,
    },
    /// Invalid fit options.
    #[error("fit option {name} = {value} is invalid: {allowed}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// Fewer sample equations than fitted coefficients.
    #[error(
        "the fit has {parameters} coefficients but the samples give only {equations} equations \
         (a drag sample gives one, a components sample two)"
    )]
    TooFewSamples {
        /// Equations from the samples.
        equations: usize,
        /// Coefficients fitted (2 per harmonic).
        parameters: usize,
    },
    /// The samples cannot determine the coefficients.
    #[error(
        "the samples do not determine the {parameters} coefficients (condition number \
         {condition:e}): add samples at other angles or fit fewer harmonics"
    )]
    Unidentifiable {
        /// Coefficients fitted.
        parameters: usize,
        /// Condition number of the column-scaled design matrix.
        condition: f64,
    },
    /// The fitted series is negative somewhere in the quadrant: the law would not dissipate.
    #[error(
        "the fitted {column} is {value} < 0 at {angle_deg} deg: the law would push along the \
         motion there; fit fewer harmonics or add samples"
    )]
    FitNotDissipative {
        /// Which magnitude.
        column: TableColumn,
        /// Where (deg).
        angle_deg: f64,
        /// Its value.
        value: f64,
    },
}

/// A tabulated angle-of-attack law: granular drag as a function of the angle between a link's
/// axis and its velocity, from a table of measurements (a [`FrictionLaw`]).
///
/// # The form
/// In granular media the resistive force on a slender element barely depends on its speed but
/// strongly on its orientation relative to its motion: granular resistive force theory writes
/// the force per element as functions of the angle of attack only, scaled by the local
/// resistance of the medium (R. D. Maladen, Y. Ding, C. Li and D. I. Goldman, "Undulatory
/// swimming in sand: subsurface locomotion of the sandfish lizard", *Science* 325, 2009; C. Li,
/// T. Zhang and D. I. Goldman, "A terradynamics of legged locomotion on granular media",
/// *Science* 339, 2013). Table I of the paper shows the same for the SCMs on fine sand: the
/// dynamic coefficients change by a few percent over a threefold range of traction speed
/// (model page §3). Here the scale is the link's weight `W = m g`, as for the Coulomb-type laws.
///
/// With the link-frame velocity `v = (v_T, v_N) = |v| (cos a, sin a)` and the angle of attack
/// folded into the first quadrant, `theta = atan2(|v_N|, |v_T|)` in `[0, 90 deg]`, the law is
///
/// `F_T = -W sgn(v_T) f_t(theta)`, `F_N = -W sgn(v_N) f_n(theta)`,
///
/// where `f_t, f_n >= 0` (dimensionless) are the table's columns, the magnitudes of the force
/// components over `W`.
///
/// # Symmetries and dissipation
/// The form assumes a link symmetric fore-aft and left-right (a plate or rod), which is what
/// the folding into one quadrant encodes: `F_T` is odd in `v_T` and even in `v_N`, `F_N` is odd
/// in `v_N` and even in `v_T`. Each component opposes its own velocity component, so
/// `F_T v_T <= 0`, `F_N v_N <= 0` and `F . v <= 0` for every velocity (the law dissipates)
/// exactly when the magnitudes are non-negative, which the table must be and the interpolation
/// preserves.
///
/// # Interpolation
/// Monotone piecewise cubic Hermite interpolation in the angle (F. N. Fritsch and R. E.
/// Carlson, SIAM J. Numer. Anal. 17, 1980), with the weighted-harmonic-mean node slopes of
/// Fritsch and Butland (SIAM J. Sci. Stat. Comput. 5, 1984): on every interval the interpolant is
/// monotone and stays between its two table values, so non-negative tables give non-negative
/// magnitudes (no overshoot, hence no spurious force along the motion). It is `C^1` in the
/// angle. At the two ends the slopes the symmetries require are imposed: `f_t'(0) = 0` and
/// `f_n'(90 deg) = 0` (the reflections of `F_T` about `v_N = 0` and of `F_N` about `v_T = 0` are
/// even, so any other slope would put a kink in the force there); the other two end slopes use
/// the one-sided shape-preserving three-point formula. A table reproduces constant data exactly
/// and smooth data with an error `O(h^2)` in the spacing `h`: measured for the projected law's
/// `cos a` and `sin a` (tables at 0.5 to 15 deg), the largest error relative to the coefficient
/// is about `1.1e-5 (h / 1 deg)^2`, i.e. 2.8e-4 at 5 deg and 1.1e-5 at 1 deg (the crate's tests
/// check 3e-4 and 1.2e-5).
///
/// # At rest, and the regularisation
/// At `v = 0` the direction, hence the force, is undefined: the law is set-valued there, like
/// the Coulomb laws, and where a table has `f_t(90 deg) > 0` or `f_n(0) > 0` (a box-like law) the
/// sign of the component is set-valued on the whole axis `v_T = 0` or `v_N = 0` too. The law
/// regularises each component's sign with the velocity scale of [`LawContext::regularization`]
/// exactly as the box law (4) does, `sgn(v_T) -> sat(v_T / eps)`, `sgn(v_N) -> sat(v_N / eps)`;
/// outside the bands `|v_T| < eps`, `|v_N| < eps` the regularised law is the exact one. A table of
/// constants `(mu_t, mu_n)` *is* the regularised box law.
///
/// # Jacobian
/// With `s_T = sat(v_T / eps)`, `s_N = sat(v_N / eps)`, `theta_T = d theta / d v_T =
/// -|v_N| sgn(v_T) / |v|^2` and `theta_N = |v_T| sgn(v_N) / |v|^2`:
///
/// `dF_T/dv_T = -W (s_T' f_t + s_T f_t' theta_T)`, `dF_T/dv_N = -W s_T f_t' theta_N`,
/// `dF_N/dv_T = -W s_N f_n' theta_T`, `dF_N/dv_N = -W (s_N' f_n + s_N f_n' theta_N)`
///
/// (a coupled law: the off-diagonal terms do not vanish). The products `s theta` stay below
/// `1 / eps` in magnitude everywhere; at `v = 0` exactly, where the derivative depends on the
/// direction of approach, the axis limits `diag(-W f_t(0) / eps, -W f_n(90 deg) / eps)` are
/// returned. At the kinks `|v_T| = eps`, `|v_N| = eps` the outer one-sided value is returned, as
/// by [`Regularization::sat_and_derivative`].
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector2;
/// use resistive_friction::{FrictionLaw, LawContext, Regularization, TabulatedLaw};
///
/// // Magnitudes over m g at 0, 45 and 90 deg angle of attack.
/// let law = TabulatedLaw::from_csv(
///     "angle_deg,f_t_over_mg,f_n_over_mg\n0,0.88,0\n45,0.7,0.6\n90,0,0.73\n",
/// )?;
/// let reg = Regularization::default();
/// let ctx = LawContext::new(0.033 * 9.81, 0.033, &reg);
/// // Moving along the link: only a tangential drag, 0.88 m g.
/// let f = law.force(&Vector2::new(0.01, 0.0), &ctx);
/// assert_relative_eq!(f.x, -0.88 * 0.033 * 9.81, max_relative = 1e-12);
/// assert_eq!(f.y, 0.0);
/// // At 45 deg, the table's row; each component opposes its velocity component.
/// let f = law.force(&Vector2::new(-0.01, 0.01), &ctx);
/// assert_relative_eq!(f.x, 0.7 * 0.033 * 9.81, max_relative = 1e-12);
/// assert_relative_eq!(f.y, -0.6 * 0.033 * 9.81, max_relative = 1e-12);
/// # Ok::<(), resistive_friction::TableError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct TabulatedLaw {
    /// Knot angles (rad), strictly increasing from 0 to pi/2.
    angles: Vec<f64>,
    /// The same in degrees, as given.
    angles_deg: Vec<f64>,
    /// `f_t` at the knots.
    f_t: Vec<f64>,
    /// `f_n` at the knots.
    f_n: Vec<f64>,
    /// Node slopes `df_t/dtheta` (1/rad).
    d_t: Vec<f64>,
    /// Node slopes `df_n/dtheta` (1/rad).
    d_n: Vec<f64>,
    /// `1 / h` when the knots are equally spaced (O(1) interval lookup).
    uniform_inv_h: Option<f64>,
    /// Largest `f_t` and `f_n` (the interpolant's maxima).
    max_t: f64,
    max_n: f64,
}

impl TabulatedLaw {
    /// The law from table rows (angles in deg, sorted, from exactly 0 to exactly 90; force
    /// magnitudes over `m g`, >= 0).
    ///
    /// # Errors
    /// [`TableError::TooFewRows`], [`TableError::NonFinite`], [`TableError::NotIncreasing`]
    /// (unsorted or duplicate angles), [`TableError::AngleRange`],
    /// [`TableError::NotDissipative`] (a negative magnitude).
    pub fn new(rows: &[AngleRow]) -> Result<Self, TableError> {
        if rows.len() < 2 {
            return Err(TableError::TooFewRows { rows: rows.len() });
        }
        for (row, r) in rows.iter().enumerate() {
            for (column, value) in [
                (TableColumn::Angle, r.angle_deg),
                (TableColumn::Tangential, r.f_t_over_mg),
                (TableColumn::Normal, r.f_n_over_mg),
            ] {
                if !value.is_finite() {
                    return Err(TableError::NonFinite { row, column, value });
                }
            }
            if row > 0 && r.angle_deg <= rows[row - 1].angle_deg {
                return Err(TableError::NotIncreasing {
                    row,
                    angle_deg: r.angle_deg,
                    previous_deg: rows[row - 1].angle_deg,
                });
            }
        }
        let (first, last) = (rows[0].angle_deg, rows[rows.len() - 1].angle_deg);
        if first != 0.0 || last != 90.0 {
            return Err(TableError::AngleRange {
                first_deg: first,
                last_deg: last,
            });
        }
        for (row, r) in rows.iter().enumerate() {
            for (column, value) in [
                (TableColumn::Tangential, r.f_t_over_mg),
                (TableColumn::Normal, r.f_n_over_mg),
            ] {
                if value < 0.0 {
                    return Err(TableError::NotDissipative { row, column, value });
                }
            }
        }
        let mut angles: Vec<f64> = rows.iter().map(|r| r.angle_deg.to_radians()).collect();
        // Exactly pi/2 at the end (90 deg -> rad rounds to it, but say so).
        *angles.last_mut().expect("two rows or more") = std::f64::consts::FRAC_PI_2;
        let f_t: Vec<f64> = rows.iter().map(|r| r.f_t_over_mg).collect();
        let f_n: Vec<f64> = rows.iter().map(|r| r.f_n_over_mg).collect();
        let d_t = pchip_slopes(&angles, &f_t, EndSlope::ZeroAtStart);
        let d_n = pchip_slopes(&angles, &f_n, EndSlope::ZeroAtEnd);
        let n = angles.len();
        let h0 = angles[n - 1] / (n - 1) as f64;
        let uniform = angles
            .iter()
            .enumerate()
            .all(|(k, &a)| (a - k as f64 * h0).abs() <= 1e-12 * angles[n - 1]);
        let max_t = f_t.iter().copied().fold(0.0, f64::max);
        let max_n = f_n.iter().copied().fold(0.0, f64::max);
        Ok(Self {
            angles,
            angles_deg: rows.iter().map(|r| r.angle_deg).collect(),
            f_t,
            f_n,
            d_t,
            d_n,
            uniform_inv_h: uniform.then(|| 1.0 / h0),
            max_t,
            max_n,
        })
    }

    /// The law from CSV text: an optional block of `#` comment lines and blank lines, the header
    /// [`TABLE_CSV_HEADER`] (`angle_deg,f_t_over_mg,f_n_over_mg`), then one row per line:
    /// the angle of attack in degrees (`[0, 90]`, strictly increasing, first 0, last 90) and the
    /// magnitudes of the tangential and normal force over the link's weight `m g`
    /// (dimensionless, >= 0). Fields are separated by commas; spaces around them are ignored.
    ///
    /// # Errors
    /// [`TableError::MissingHeader`], [`TableError::WrongHeader`],
    /// [`TableError::WrongFieldCount`], [`TableError::NotANumber`], and those of
    /// [`TabulatedLaw::new`].
    pub fn from_csv(text: &str) -> Result<Self, TableError> {
        let mut rows = Vec::new();
        let mut header = false;
        for (k, raw) in text.lines().enumerate() {
            let line = k + 1;
            let trimmed = raw.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                continue;
            }
            if !header {
                let names: Vec<&str> = trimmed.split(',').map(str::trim).collect();
                if names.join(",") != TABLE_CSV_HEADER {
                    return Err(TableError::WrongHeader {
                        line,
                        found: trimmed.to_owned(),
                    });
                }
                header = true;
                continue;
            }
            let fields: Vec<&str> = trimmed.split(',').map(str::trim).collect();
            if fields.len() != 3 {
                return Err(TableError::WrongFieldCount {
                    line,
                    found: fields.len(),
                });
            }
            let mut values = [0.0; 3];
            for ((v, text), column) in values.iter_mut().zip(&fields).zip([
                TableColumn::Angle,
                TableColumn::Tangential,
                TableColumn::Normal,
            ]) {
                *v = text.parse().map_err(|_| TableError::NotANumber {
                    line,
                    column,
                    text: (*text).to_owned(),
                })?;
            }
            rows.push(AngleRow::new(values[0], values[1], values[2]));
        }
        if !header {
            return Err(TableError::MissingHeader);
        }
        Self::new(&rows)
    }

    /// The table as CSV text in the format [`TabulatedLaw::from_csv`] reads (round-trips
    /// exactly: numbers are written with Rust's shortest exact representation).
    pub fn to_csv(&self) -> String {
        let mut out = String::from(TABLE_CSV_HEADER);
        out.push('\n');
        for r in self.rows() {
            let _ = writeln!(out, "{},{},{}", r.angle_deg, r.f_t_over_mg, r.f_n_over_mg);
        }
        out
    }

    /// The table's rows (angles in deg).
    pub fn rows(&self) -> Vec<AngleRow> {
        (0..self.angles.len())
            .map(|k| AngleRow::new(self.angles_deg[k], self.f_t[k], self.f_n[k]))
            .collect()
    }

    /// The interpolated magnitudes `(f_t, f_n)` (over `m g`) at angle of attack `angle_deg`
    /// (deg), folded into `[0, 90]` by the symmetries (`a`, `-a` and `180 - a` give the same).
    pub fn magnitudes_at_deg(&self, angle_deg: f64) -> (f64, f64) {
        let (s, c) = angle_deg.to_radians().sin_cos();
        let e = self.eval(s.abs().atan2(c.abs()));
        (e.f_t, e.f_n)
    }

    /// The largest magnitudes `(max f_t, max f_n)` over the quadrant: the largest table values,
    /// since the interpolant never exceeds them.
    pub fn max_magnitudes(&self) -> (f64, f64) {
        (self.max_t, self.max_n)
    }

    /// Fits a smooth low-order series to samples and tabulates it (see [`AngleFit`]).
    ///
    /// The series respect the symmetries of the law ([`TabulatedLaw`]'s docs): with `K =
    /// options.harmonics`,
    /// `f_t(theta) = sum_{k<K} a_k cos((2k+1) theta)`, `f_n(theta) = sum_{k<K} b_k sin((2k+1) theta)`,
    /// so `f_t'(0) = 0`, `f_t(90 deg) = 0`, `f_n(0) = 0` and `f_n'(90 deg) = 0` hold for any
    /// coefficients. `K = 1` is the projected form `(a_0 cos theta, b_0 sin theta)`. The
    /// coefficients are the linear least-squares solution over the samples' equations (a
    /// [`AngleSample::Drag`] gives `f_t cos theta + f_n sin theta = drag`, a
    /// [`AngleSample::Components`] gives one equation per component); the fitted series is then
    /// tabulated every `90 / ceil(90 / options.grid_step_deg)` deg.
    ///
    /// # Example: Table I's single-blade means
    /// ```
    /// use approx::assert_relative_eq;
    /// use resistive_friction::{AngleFitOptions, AngleSample, TabulatedLaw};
    /// // Blades transverse: moving along the link is perpendicular to the blades (0.88),
    /// // moving across it parallel to them (0.73).
    /// let fit = TabulatedLaw::fit(
    ///     &[AngleSample::drag(0.0, 0.88), AngleSample::drag(90.0, 0.73)],
    ///     AngleFitOptions::default(),
    /// )?;
    /// assert_relative_eq!(fit.law.magnitudes_at_deg(0.0).0, 0.88, max_relative = 1e-12);
    /// assert_relative_eq!(fit.law.magnitudes_at_deg(90.0).1, 0.73, max_relative = 1e-12);
    /// # Ok::<(), resistive_friction::TableError>(())
    /// ```
    ///
    /// # Errors
    /// [`TableError::InvalidOption`], [`TableError::InvalidSample`],
    /// [`TableError::TooFewSamples`], [`TableError::Unidentifiable`],
    /// [`TableError::FitNotDissipative`] (the series is negative somewhere on the grid).
    pub fn fit(samples: &[AngleSample], options: AngleFitOptions) -> Result<AngleFit, TableError> {
        let k = options.harmonics;
        if k == 0 || k > AngleFitOptions::MAX_HARMONICS {
            return Err(TableError::InvalidOption {
                name: "harmonics",
                value: k as f64,
                allowed: "an integer from 1 to 8",
            });
        }
        let step = options.grid_step_deg;
        if !(step.is_finite() && step > 0.0 && step <= 90.0) {
            return Err(TableError::InvalidOption {
                name: "grid_step_deg",
                value: step,
                allowed: "finite, > 0 and <= 90 deg",
            });
        }
        let parameters = 2 * k;
        let mut equations: Vec<(Vec<f64>, f64)> = Vec::new();
        for (index, s) in samples.iter().enumerate() {
            let bad = |column, value| TableError::InvalidSample {
                index,
                column,
                value,
            };
            let angle = s.angle_deg();
            if !(angle.is_finite() && (0.0..=90.0).contains(&angle)) {
                return Err(bad(TableColumn::Angle, angle));
            }
            let theta = angle.to_radians();
            let basis_t = |j: usize| ((2 * j + 1) as f64 * theta).cos();
            let basis_n = |j: usize| ((2 * j + 1) as f64 * theta).sin();
            match *s {
                AngleSample::Drag { drag_over_mg, .. } => {
                    if !(drag_over_mg.is_finite() && drag_over_mg >= 0.0) {
                        return Err(bad(TableColumn::Drag, drag_over_mg));
                    }
                    let (sn, cs) = theta.sin_cos();
                    let row = (0..k)
                        .map(|j| basis_t(j) * cs)
                        .chain((0..k).map(|j| basis_n(j) * sn))
                        .collect();
                    equations.push((row, drag_over_mg));
                }
                AngleSample::Components {
                    f_t_over_mg,
                    f_n_over_mg,
                    ..
                } => {
                    for (column, value) in [
                        (TableColumn::Tangential, f_t_over_mg),
                        (TableColumn::Normal, f_n_over_mg),
                    ] {
                        if !(value.is_finite() && value >= 0.0) {
                            return Err(bad(column, value));
                        }
                    }
                    let row_t = (0..k).map(basis_t).chain((0..k).map(|_| 0.0)).collect();
                    let row_n = (0..k).map(|_| 0.0).chain((0..k).map(basis_n)).collect();
                    equations.push((row_t, f_t_over_mg));
                    equations.push((row_n, f_n_over_mg));
                }
            }
        }
        if equations.len() < parameters {
            return Err(TableError::TooFewSamples {
                equations: equations.len(),
                parameters,
            });
        }
        let m = equations.len();
        let a = DMatrix::from_fn(m, parameters, |i, j| equations[i].0[j]);
        let y = DVector::from_fn(m, |i, _| equations[i].1);
        // Column scaling so the condition number measures identifiability, not units.
        let scales: Vec<f64> = (0..parameters)
            .map(|j| {
                let n = a.column(j).norm();
                if n > 0.0 { 1.0 / n } else { 0.0 }
            })
            .collect();
        let scaled = DMatrix::from_fn(m, parameters, |i, j| a[(i, j)] * scales[j]);
        let svd = scaled.svd(true, true);
        let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
        let condition = if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        };
        if condition.is_nan() || condition > MAX_FIT_CONDITION || scales.contains(&0.0) {
            return Err(TableError::Unidentifiable {
                parameters,
                condition,
            });
        }
        let z = svd.solve(&y, 0.0).map_err(|_| TableError::Unidentifiable {
            parameters,
            condition,
        })?;
        let coef: Vec<f64> = (0..parameters).map(|j| z[j] * scales[j]).collect();
        let residual = &a * DVector::from_column_slice(&coef) - &y;
        let rms_residual = (residual.norm_squared() / m as f64).sqrt();
        let (tangential, normal) = (coef[..k].to_vec(), coef[k..].to_vec());

        let intervals = (90.0 / step).ceil() as usize;
        let mut rows = Vec::with_capacity(intervals + 1);
        for i in 0..=intervals {
            let deg = if i == intervals {
                90.0
            } else {
                90.0 * i as f64 / intervals as f64
            };
            let theta = deg.to_radians();
            // The ends are exact zeros of the series (round-off would leave +-1e-17).
            let f_t = if i == intervals {
                0.0
            } else {
                series(&tangential, |j| ((2 * j + 1) as f64 * theta).cos())
            };
            let f_n = if i == 0 {
                0.0
            } else {
                series(&normal, |j| ((2 * j + 1) as f64 * theta).sin())
            };
            for (column, value) in [(TableColumn::Tangential, f_t), (TableColumn::Normal, f_n)] {
                if value < 0.0 {
                    return Err(TableError::FitNotDissipative {
                        column,
                        angle_deg: deg,
                        value,
                    });
                }
            }
            rows.push(AngleRow::new(deg, f_t, f_n));
        }
        Ok(AngleFit {
            law: Self::new(&rows)?,
            tangential,
            normal,
            rms_residual,
        })
    }

    /// Interpolated magnitudes and their angle derivatives at `theta` in `[0, pi/2]` (rad).
    #[inline]
    fn eval(&self, theta: f64) -> Eval {
        let n = self.angles.len();
        let k = match self.uniform_inv_h {
            Some(inv_h) => ((theta * inv_h) as usize).min(n - 2),
            None => self
                .angles
                .partition_point(|&a| a <= theta)
                .saturating_sub(1)
                .min(n - 2),
        };
        let (x0, x1) = (self.angles[k], self.angles[k + 1]);
        let h = x1 - x0;
        let t = ((theta - x0) / h).clamp(0.0, 1.0);
        let (t2, t3) = (t * t, t * t * t);
        let (h00, h10, h01, h11) = (
            2.0 * t3 - 3.0 * t2 + 1.0,
            t3 - 2.0 * t2 + t,
            -2.0 * t3 + 3.0 * t2,
            t3 - t2,
        );
        let (g00, g10, g01, g11) = (
            (6.0 * t2 - 6.0 * t) / h,
            3.0 * t2 - 4.0 * t + 1.0,
            (6.0 * t - 6.0 * t2) / h,
            3.0 * t2 - 2.0 * t,
        );
        let hermite = |y: &[f64], d: &[f64]| {
            (
                h00 * y[k] + h10 * h * d[k] + h01 * y[k + 1] + h11 * h * d[k + 1],
                g00 * y[k] + g10 * d[k] + g01 * y[k + 1] + g11 * d[k + 1],
            )
        };
        let (f_t, df_t) = hermite(&self.f_t, &self.d_t);
        let (f_n, df_n) = hermite(&self.f_n, &self.d_n);
        Eval {
            // Cubic round-off must not turn a zero magnitude into a tiny negative one.
            f_t: f_t.max(0.0),
            df_t,
            f_n: f_n.max(0.0),
            df_n,
        }
    }

    fn constant_columns(&self) -> Option<(f64, f64)> {
        let (t0, n0) = (self.f_t[0], self.f_n[0]);
        (self.f_t.iter().all(|&v| v == t0) && self.f_n.iter().all(|&v| v == n0)).then_some((t0, n0))
    }
}

/// `sum_j c_j basis(j)`.
fn series(c: &[f64], basis: impl Fn(usize) -> f64) -> f64 {
    c.iter().enumerate().map(|(j, c)| c * basis(j)).sum()
}

#[derive(Clone, Copy, Debug)]
struct Eval {
    f_t: f64,
    df_t: f64,
    f_n: f64,
    df_n: f64,
}

/// Which end's slope the symmetry fixes at zero.
#[derive(Clone, Copy, Debug, PartialEq)]
enum EndSlope {
    ZeroAtStart,
    ZeroAtEnd,
}

/// Fritsch-Butland node slopes of the monotone cubic interpolant, with the symmetric end's
/// slope zero and the other end's from the one-sided shape-preserving three-point formula.
fn pchip_slopes(x: &[f64], y: &[f64], zero: EndSlope) -> Vec<f64> {
    let n = x.len();
    let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
    let delta: Vec<f64> = (0..n - 1).map(|k| (y[k + 1] - y[k]) / h[k]).collect();
    let mut d = vec![0.0; n];
    for k in 1..n - 1 {
        let (d0, d1) = (delta[k - 1], delta[k]);
        if d0 * d1 > 0.0 {
            let w1 = 2.0 * h[k] + h[k - 1];
            let w2 = h[k] + 2.0 * h[k - 1];
            d[k] = (w1 + w2) / (w1 / d0 + w2 / d1);
        }
    }
    let end = |h0: f64, h1: f64, d0: f64, d1: f64| {
        let s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
        if s * d0 <= 0.0 {
            0.0
        } else if d0 * d1 <= 0.0 && s.abs() > 3.0 * d0.abs() {
            3.0 * d0
        } else {
            s
        }
    };
    let (first, last) = if n == 2 {
        (delta[0], delta[0])
    } else {
        (
            end(h[0], h[1], delta[0], delta[1]),
            end(h[n - 2], h[n - 3], delta[n - 2], delta[n - 3]),
        )
    };
    match zero {
        EndSlope::ZeroAtStart => {
            d[0] = 0.0;
            d[n - 1] = last;
        }
        EndSlope::ZeroAtEnd => {
            d[0] = first;
            d[n - 1] = 0.0;
        }
    }
    // The harmonic means satisfy |d_k| <= 3 min(|delta_k-1|, |delta_k|) and the end formulas
    // are limited to 3 |delta|, so (d_k, d_k+1) / delta_k lies in [0, 3]^2 on every interval:
    // Fritsch and Carlson's sufficient condition for a monotone cubic.
    d
}

/// `sgn` with `sgn(0) = 0` (unlike `f64::signum`).
#[inline]
fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl FrictionLaw for TabulatedLaw {
    fn force_and_jacobian(
        &self,
        v: &Vector2<f64>,
        ctx: &LawContext<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        let w = ctx.weight;
        let reg: &Regularization = ctx.regularization;
        let inv_eps = reg.inv_velocity_scale();
        let (vt, vn) = (v.x, v.y);
        let r = vt.hypot(vn);
        if r == 0.0 {
            let e0 = self.eval(0.0);
            let e90 = self.eval(std::f64::consts::FRAC_PI_2);
            return (
                Vector2::zeros(),
                Matrix2::new(-w * e0.f_t * inv_eps, 0.0, 0.0, -w * e90.f_n * inv_eps),
            );
        }
        let (at, an) = (vt.abs(), vn.abs());
        let e = self.eval(an.atan2(at));
        let (st, dst) = reg.sat_and_derivative(vt);
        let (sn, dsn) = reg.sat_and_derivative(vn);
        let (ut, un) = (at / r, an / r);
        // |s| / r, computed without forming |v|^2 (bounded by 1 / eps).
        let kt = if at * inv_eps < 1.0 {
            ut * inv_eps
        } else {
            1.0 / r
        };
        let kn = if an * inv_eps < 1.0 {
            un * inv_eps
        } else {
            1.0 / r
        };
        let (gt, gn) = (sign(vt), sign(vn));
        // s_T theta_T = -kt un, s_T theta_N = gt gn kt ut, s_N theta_T = -gt gn kn un,
        // s_N theta_N = kn ut.
        let force = Vector2::new(-w * st * e.f_t, -w * sn * e.f_n);
        let jac = Matrix2::new(
            -w * (dst * e.f_t - e.df_t * kt * un),
            -w * e.df_t * gt * gn * kt * ut,
            w * e.df_n * gt * gn * kn * un,
            -w * (dsn * e.f_n + e.df_n * kn * ut),
        );
        (force, jac)
    }

    fn force(&self, v: &Vector2<f64>, ctx: &LawContext<'_>) -> Vector2<f64> {
        let (vt, vn) = (v.x, v.y);
        if vt == 0.0 && vn == 0.0 {
            return Vector2::zeros();
        }
        let e = self.eval(vn.abs().atan2(vt.abs()));
        let reg = ctx.regularization;
        Vector2::new(
            -ctx.weight * reg.sat(vt) * e.f_t,
            -ctx.weight * reg.sat(vn) * e.f_n,
        )
    }

    /// The unregularised law `-W (sgn(v_T) f_t(theta), sgn(v_N) f_n(theta))`; `None` where it is
    /// set-valued: at `v = 0`, on the axis `v_T = 0` if `f_t(90 deg) > 0` and on the axis
    /// `v_N = 0` if `f_n(0) > 0` (box-like tables).
    fn exact_force(&self, v: &Vector2<f64>, ctx: &LawContext<'_>) -> Option<Vector2<f64>> {
        let (vt, vn) = (v.x, v.y);
        let n = self.angles.len();
        if (vt == 0.0 && vn == 0.0 && self.is_set_valued_at_rest())
            || (vt == 0.0 && self.f_t[n - 1] > 0.0)
            || (vn == 0.0 && self.f_n[0] > 0.0)
        {
            return None;
        }
        let e = self.eval(vn.abs().atan2(vt.abs()));
        Some(Vector2::new(
            -ctx.weight * sign(vt) * e.f_t,
            -ctx.weight * sign(vn) * e.f_n,
        ))
    }

    /// The bounding box `[-W max f_t, W max f_t] x [-W max f_n, W max f_n]` of the forces the
    /// law supplies as the velocity tends to zero from any direction: exact for a table of
    /// constants (the box law), a superset of their convex hull otherwise.
    fn rest_bounds(&self, weight: f64) -> RestForceSet {
        RestForceSet::Box {
            tangential: (-weight * self.max_t, weight * self.max_t),
            normal: (-weight * self.max_n, weight * self.max_n),
        }
    }

    /// True unless every magnitude is zero.
    fn is_set_valued_at_rest(&self) -> bool {
        self.max_t > 0.0 || self.max_n > 0.0
    }

    /// The Coulomb box law when both columns are constant and positive (then the tabulated law
    /// *is* the box law); otherwise none.
    fn quasi_static_form(&self) -> Option<QuasiStaticForm> {
        self.constant_columns()
            .filter(|&(t, n)| t > 0.0 && n > 0.0)
            .map(|(mu_t, mu_n)| QuasiStaticForm::CoulombBox { mu_t, mu_n })
    }

    /// Re-checks the table's invariants (finite, non-negative magnitudes; angles increasing from
    /// 0 to pi/2), which every constructor establishes.
    fn validate(&self) -> Result<(), FrictionError> {
        for (name, column) in [("f_t_over_mg", &self.f_t), ("f_n_over_mg", &self.f_n)] {
            for &value in column.iter() {
                if !(value.is_finite() && value >= 0.0) {
                    return Err(FrictionError::InvalidParameter {
                        parameter: Parameter::named(name),
                        value,
                        requirement: Requirement::NonNegative,
                    });
                }
            }
        }
        for pair in self.angles.windows(2) {
            if pair[1].is_nan() || pair[1] <= pair[0] {
                return Err(FrictionError::InvalidParameter {
                    parameter: Parameter::named("angle_deg"),
                    value: pair[1].to_degrees(),
                    requirement: Requirement::Finite,
                });
            }
        }
        Ok(())
    }
}

/// A sample for [`TabulatedLaw::fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum AngleSample {
    /// The force opposing the motion, along the direction of motion, over `m g`: what a towing
    /// test measures (Table I's traction force). `drag = f_t cos theta + f_n sin theta`.
    Drag {
        /// Angle of attack (deg, in `[0, 90]`).
        angle_deg: f64,
        /// Drag over the weight (dimensionless, >= 0).
        drag_over_mg: f64,
    },
    /// Both link-frame force magnitudes over `m g` (a two-axis force measurement).
    Components {
        /// Angle of attack (deg, in `[0, 90]`).
        angle_deg: f64,
        /// `|F_T| / (m g)` (>= 0).
        f_t_over_mg: f64,
        /// `|F_N| / (m g)` (>= 0).
        f_n_over_mg: f64,
    },
}

impl AngleSample {
    /// A drag sample at `angle_deg` (deg).
    pub const fn drag(angle_deg: f64, drag_over_mg: f64) -> Self {
        Self::Drag {
            angle_deg,
            drag_over_mg,
        }
    }

    /// A two-component sample at `angle_deg` (deg).
    pub const fn components(angle_deg: f64, f_t_over_mg: f64, f_n_over_mg: f64) -> Self {
        Self::Components {
            angle_deg,
            f_t_over_mg,
            f_n_over_mg,
        }
    }

    /// The sample's angle of attack (deg).
    pub fn angle_deg(&self) -> f64 {
        match *self {
            Self::Drag { angle_deg, .. } | Self::Components { angle_deg, .. } => angle_deg,
        }
    }
}

/// Options of [`TabulatedLaw::fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AngleFitOptions {
    /// Harmonics per component, `K` (1 to [`AngleFitOptions::MAX_HARMONICS`]; default 1, the
    /// projected form, which two samples at 0 and 90 deg determine).
    pub harmonics: usize,
    /// Spacing of the tabulated series (deg, in `(0, 90]`, rounded down to divide 90; default
    /// 1 deg, where the interpolation error is about 1.1e-5 of the coefficients for `K = 1`;
    /// it scales as the spacing squared).
    pub grid_step_deg: f64,
}

impl AngleFitOptions {
    /// Largest number of harmonics accepted.
    pub const MAX_HARMONICS: usize = 8;
}

impl Default for AngleFitOptions {
    /// One harmonic (the lowest order that has the law's symmetries), tabulated every degree.
    fn default() -> Self {
        Self {
            harmonics: 1,
            grid_step_deg: 1.0,
        }
    }
}

/// The result of [`TabulatedLaw::fit`].
#[derive(Clone, Debug, PartialEq)]
pub struct AngleFit {
    /// The fitted series tabulated on the grid.
    pub law: TabulatedLaw,
    /// `a_k` of `f_t(theta) = sum a_k cos((2k+1) theta)`.
    pub tangential: Vec<f64>,
    /// `b_k` of `f_n(theta) = sum b_k sin((2k+1) theta)`.
    pub normal: Vec<f64>,
    /// Root-mean-square residual over the samples' equations (dimensionless).
    pub rms_residual: f64,
}
