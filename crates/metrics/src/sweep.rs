//! Parameter sweeps: grids over a base scenario, run in parallel, resumable and shardable.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use gaits::GaitKind;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{CycleMetrics, Law, MetricsError, ModelKind, Outcome, Scenario};

/// Every parameter a sweep axis can set, with the kind of value it takes:
///
/// | parameter | value | sets |
/// |---|---|---|
/// | `gait.amplitude_deg` | number | `A` (deg) |
/// | `gait.frequency_hz` | number | `f` (Hz) |
/// | `gait.phase_lag_rad` | number | `phi_lag` (rad) |
/// | `gait.offset_deg` | number | `psi` (deg) |
/// | `gait.kind` | name | `forward`, `turning`, `in-place-rotation`, `parallel-parking` |
/// | `robot.links` | whole number | `N` (an unset phase lag follows as `2 pi / N`) |
/// | `robot.link_length_m`, `robot.link_width_m`, `robot.link_mass_kg` | number | link plate |
/// | `law` | law | the whole [`Law`] |
/// | `law.preset` | name | [`Law::Preset`] by name |
/// | `law.ratio` | number | `c_t / c_n` (viscous) or `mu_t / mu_n` (Coulomb box), see below |
/// | `law.c_t`, `law.c_n` | number | one viscous coefficient (kg/s) |
/// | `law.mu_t`, `law.mu_n` | number | one Coulomb box coefficient |
/// | `model` | name | `dynamic` or `quasi-static` |
/// | `steps_per_cycle` | whole number | the step override |
///
/// `law.ratio = r` keeps the smaller of the current two coefficients, `s`, and sets
/// `(t, n) = (r s, s)` for `r >= 1` and `(s, s / r)` for `r < 1`: with a base of 0.22 both ways
/// this is the paper's study (`c_N = 0.22` above ratio 1, `c_T = 0.22` below). Axes are applied
/// in order, so put `law` or `law.preset` axes before the coefficient axes they feed.
pub const PARAMETERS: &[&str] = &[
    "gait.amplitude_deg",
    "gait.frequency_hz",
    "gait.phase_lag_rad",
    "gait.offset_deg",
    "gait.kind",
    "robot.links",
    "robot.link_length_m",
    "robot.link_width_m",
    "robot.link_mass_kg",
    "law",
    "law.preset",
    "law.ratio",
    "law.c_t",
    "law.c_n",
    "law.mu_t",
    "law.mu_n",
    "model",
    "steps_per_cycle",
];

#[derive(Clone, Copy, PartialEq)]
enum ValueKind {
    Number,
    Name,
    Law,
}

fn value_kind(parameter: &str) -> Option<ValueKind> {
    PARAMETERS.contains(&parameter).then_some(match parameter {
        "gait.kind" | "law.preset" | "model" => ValueKind::Name,
        "law" => ValueKind::Law,
        _ => ValueKind::Number,
    })
}

/// One value on an axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AxisValue {
    /// A number (SI units or degrees, as the parameter's name says).
    Number(f64),
    /// A name (gait kind, preset, model).
    Name(String),
    /// A whole contact law.
    Law(Law),
}

impl AxisValue {
    /// The value as one CSV cell: the number, the name, or the law as compact JSON.
    pub fn to_cell(&self) -> String {
        match self {
            AxisValue::Number(x) => x.to_string(),
            AxisValue::Name(s) => s.clone(),
            AxisValue::Law(l) => serde_json::to_string(l).unwrap_or_default(),
        }
    }

    /// Parses a cell written by [`AxisValue::to_cell`].
    pub fn from_cell(cell: &str) -> Self {
        if let Ok(x) = cell.parse::<f64>() {
            return AxisValue::Number(x);
        }
        if cell.starts_with('{')
            && let Ok(l) = serde_json::from_str::<Law>(cell)
        {
            return AxisValue::Law(l);
        }
        AxisValue::Name(cell.to_owned())
    }
}

/// A named parameter and the values it takes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// One of [`PARAMETERS`].
    pub parameter: String,
    /// Its values, in order.
    pub values: Vec<AxisValue>,
}

impl Axis {
    /// A numeric axis.
    pub fn new(parameter: impl Into<String>, values: impl IntoIterator<Item = f64>) -> Self {
        Self {
            parameter: parameter.into(),
            values: values.into_iter().map(AxisValue::Number).collect(),
        }
    }
    /// `count` evenly spaced values from `start` to `end` inclusive (`count = 1` gives `start`).
    pub fn linspace(parameter: impl Into<String>, start: f64, end: f64, count: usize) -> Self {
        let step = if count > 1 {
            (end - start) / (count - 1) as f64
        } else {
            0.0
        };
        Self::new(
            parameter,
            (0..count).map(|i| {
                if i + 1 == count && count > 1 {
                    end
                } else {
                    start + i as f64 * step
                }
            }),
        )
    }
    /// An axis of names (`gait.kind`, `law.preset`, `model`).
    pub fn names<S: Into<String>>(
        parameter: impl Into<String>,
        names: impl IntoIterator<Item = S>,
    ) -> Self {
        Self {
            parameter: parameter.into(),
            values: names
                .into_iter()
                .map(|s| AxisValue::Name(s.into()))
                .collect(),
        }
    }
    /// An axis of whole laws (parameter `law`).
    pub fn laws(laws: impl IntoIterator<Item = Law>) -> Self {
        Self {
            parameter: "law".into(),
            values: laws.into_iter().map(AxisValue::Law).collect(),
        }
    }
}

/// The cartesian product of axes, enumerated in row-major order (the last axis varies
/// fastest); point `index` is stable for a given grid.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// The axes, outermost first.
    pub axes: Vec<Axis>,
}

impl Grid {
    /// A grid of these axes.
    pub fn new(axes: Vec<Axis>) -> Self {
        Self { axes }
    }
    /// Number of points (the product of the axis lengths; 1 for no axes).
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product()
    }
    /// Whether the grid has no points (some axis is empty).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The value of every axis at point `index` (`None` past the end).
    pub fn point(&self, index: usize) -> Option<Vec<&AxisValue>> {
        if index >= self.len() {
            return None;
        }
        // Row-major: the last axis varies fastest. A grid without axes has one point (the base
        // scenario) with no values.
        let mut picks = vec![0usize; self.axes.len()];
        let mut rest = index;
        for (slot, axis) in picks.iter_mut().zip(&self.axes).rev() {
            let n = axis.values.len();
            *slot = rest % n;
            rest /= n;
        }
        Some(
            self.axes
                .iter()
                .zip(picks)
                .map(|(axis, i)| &axis.values[i])
                .collect(),
        )
    }
}

fn bad(parameter: &str, value: &AxisValue, reason: impl Into<String>) -> MetricsError {
    MetricsError::InvalidAxisValue {
        parameter: parameter.to_owned(),
        value: value.to_cell(),
        reason: reason.into(),
    }
}

fn whole(parameter: &str, value: &AxisValue, x: f64) -> Result<usize, MetricsError> {
    if x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x <= u32::MAX as f64 {
        Ok(x as usize)
    } else {
        Err(bad(parameter, value, "needs a whole number"))
    }
}

/// The name of a gait kind used by sweeps and results: `forward`, `turning`,
/// `in-place-rotation`, `parallel-parking`.
pub fn gait_kind_name(kind: GaitKind) -> &'static str {
    match kind {
        GaitKind::Forward => "forward",
        GaitKind::Turning => "turning",
        GaitKind::InPlaceRotation => "in-place-rotation",
        GaitKind::ParallelParking => "parallel-parking",
    }
}

/// Sets `parameter` (one of [`PARAMETERS`]) of `scenario` to `value`.
///
/// # Errors
/// [`MetricsError::UnknownParameter`] for a name not in [`PARAMETERS`],
/// [`MetricsError::InvalidAxisValue`] for a value of the wrong kind or a law parameter the
/// scenario's law does not have.
pub fn apply(
    scenario: &mut Scenario,
    parameter: &str,
    value: &AxisValue,
) -> Result<(), MetricsError> {
    let kind = value_kind(parameter).ok_or_else(|| MetricsError::UnknownParameter {
        name: parameter.to_owned(),
        valid: PARAMETERS,
    })?;
    match (kind, value) {
        (ValueKind::Number, AxisValue::Number(x)) => {
            let x = *x;
            match parameter {
                "gait.amplitude_deg" => scenario.gait.amplitude_deg = x,
                "gait.frequency_hz" => scenario.gait.frequency_hz = x,
                "gait.phase_lag_rad" => scenario.gait.phase_lag_rad = Some(x),
                "gait.offset_deg" => scenario.gait.offset_deg = x,
                "robot.links" => scenario.robot.links = whole(parameter, value, x)?,
                "robot.link_length_m" => scenario.robot.link_length_m = x,
                "robot.link_width_m" => scenario.robot.link_width_m = x,
                "robot.link_mass_kg" => scenario.robot.link_mass_kg = x,
                "steps_per_cycle" => scenario.steps_per_cycle = Some(whole(parameter, value, x)?),
                _ => {
                    let law = &mut scenario.law;
                    match (parameter, law) {
                        (
                            "law.ratio",
                            Law::Viscous { c_t: t, c_n: n } | Law::CoulombBox { mu_t: t, mu_n: n },
                        ) => {
                            if !(x.is_finite() && x > 0.0) {
                                return Err(bad(
                                    parameter,
                                    value,
                                    "a ratio must be finite and positive",
                                ));
                            }
                            let s = t.min(*n);
                            (*t, *n) = if x >= 1.0 { (x * s, s) } else { (s, s / x) };
                        }
                        ("law.c_t", Law::Viscous { c_t, .. }) => *c_t = x,
                        ("law.c_n", Law::Viscous { c_n, .. }) => *c_n = x,
                        ("law.mu_t", Law::CoulombBox { mu_t, .. }) => *mu_t = x,
                        ("law.mu_n", Law::CoulombBox { mu_n, .. }) => *mu_n = x,
                        (_, law) => {
                            return Err(bad(
                                parameter,
                                value,
                                format!("the law is `{}`", law.label()),
                            ));
                        }
                    }
                }
            }
        }
        (ValueKind::Name, AxisValue::Name(name)) => match parameter {
            "gait.kind" => {
                scenario.gait.kind = [
                    GaitKind::Forward,
                    GaitKind::Turning,
                    GaitKind::InPlaceRotation,
                    GaitKind::ParallelParking,
                ]
                .into_iter()
                .find(|k| gait_kind_name(*k) == name)
                .ok_or_else(|| {
                    bad(
                        parameter,
                        value,
                        "valid: forward, turning, in-place-rotation, parallel-parking",
                    )
                })?;
            }
            "law.preset" => scenario.law = Law::Preset { name: name.clone() },
            _ => {
                scenario.model = [ModelKind::Dynamic, ModelKind::QuasiStatic]
                    .into_iter()
                    .find(|k| k.name() == name)
                    .ok_or_else(|| bad(parameter, value, "valid: dynamic, quasi-static"))?;
            }
        },
        (ValueKind::Law, AxisValue::Law(law)) => scenario.law = law.clone(),
        _ => {
            let want = match kind {
                ValueKind::Number => "a number",
                ValueKind::Name => "a name",
                ValueKind::Law => "a law",
            };
            return Err(bad(parameter, value, format!("needs {want}")));
        }
    }
    Ok(())
}

/// The `k`-th of `n` shards of a sweep (0-based `k`): the contiguous block of point indices
/// `[k len / n, (k + 1) len / n)`, so shards `0..n` in order cover the grid exactly once.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard (0-based, `< n`).
    pub k: usize,
    /// Number of shards (`>= 1`).
    pub n: usize,
}

impl Shard {
    /// Shard `k` of `n`.
    ///
    /// # Errors
    /// [`MetricsError::InvalidShard`] unless `n >= 1` and `k < n`.
    pub fn new(k: usize, n: usize) -> Result<Self, MetricsError> {
        if n == 0 || k >= n {
            return Err(MetricsError::InvalidShard { k, n });
        }
        Ok(Self { k, n })
    }

    /// The point indices of this shard in a grid of `len` points.
    pub fn range(&self, len: usize) -> Range<usize> {
        let at = |k: usize| ((k as u128 * len as u128) / self.n.max(1) as u128) as usize;
        at(self.k.min(self.n))..at((self.k + 1).min(self.n))
    }
}

/// Progress of a running sweep, handed to the callback after each point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    /// Points finished in this shard, counting those read back from a results file.
    pub done: usize,
    /// Points in this shard.
    pub total: usize,
    /// The grid index of the point just finished.
    pub index: usize,
}

/// How to run a sweep.
#[derive(Clone, Copy, Default)]
pub struct RunOptions<'a> {
    /// Worker threads (`None`, the default: rayon's global pool, one per core).
    pub threads: Option<usize>,
    /// Run only this shard (default: the whole grid).
    pub shard: Option<Shard>,
    /// Called after every finished point, from the worker thread that finished it.
    pub progress: Option<&'a (dyn Fn(Progress) + Sync)>,
}

impl std::fmt::Debug for RunOptions<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field("threads", &self.threads)
            .field("shard", &self.shard)
            .field("progress", &self.progress.map(|_| "callback"))
            .finish()
    }
}

/// An axis value of a result row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisEntry {
    /// The parameter.
    pub parameter: String,
    /// Its value at this point.
    pub value: AxisValue,
}

/// The steady metrics of a row (see [`CycleMetrics`](crate::CycleMetrics) for definitions).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowMetrics {
    /// Stride length `S_L` (m, signed relative to the wave).
    pub stride_m: f64,
    /// `S_L` in body lengths.
    pub stride_body_lengths: f64,
    /// Mean velocity `f S_L` (m/s).
    pub velocity_m_per_s: f64,
    /// Mean velocity `f S_L` (m/h).
    pub velocity_m_per_h: f64,
    /// Average power `P` (W).
    pub power_w: f64,
    /// Efficiency `k S_L / P`.
    pub efficiency: f64,
    /// Head-link force `F_h` (N).
    pub head_force_n: f64,
    /// Heading change per cycle (deg).
    pub heading_change_deg: f64,
    /// Lateral displacement per cycle (m).
    pub lateral_m: f64,
}

/// One grid point's result: where it is, what it ran, what it measured.
///
/// A point whose scenario or simulation fails gives a row with `error` set and no metrics; the
/// sweep goes on. A point that hit the cycle cap has `steady = false` and the last (transient)
/// cycle's metrics: filter on `steady` before using them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Grid index (row-major).
    pub index: usize,
    /// The value of every axis.
    pub axes: Vec<AxisEntry>,
    /// Links `N`.
    pub links: usize,
    /// Law label ([`Law::label`]).
    pub law: String,
    /// `c_t / c_n` or `mu_t / mu_n`, if the law has one.
    pub ratio: Option<f64>,
    /// Gait kind ([`gait_kind_name`]).
    pub gait: String,
    /// Amplitude `A` (deg).
    pub amplitude_deg: f64,
    /// Frequency `f` (Hz).
    pub frequency_hz: f64,
    /// Phase lag (rad).
    pub phase_lag_rad: f64,
    /// Offset `psi` (deg).
    pub offset_deg: f64,
    /// Model ([`ModelKind::name`]).
    pub model: String,
    /// Whether the steady state was reached.
    pub steady: bool,
    /// Cycles simulated.
    pub cycles: usize,
    /// Metrics of the last cycle (`None` if the point failed).
    pub metrics: Option<RowMetrics>,
    /// Why the point failed, if it did.
    pub error: Option<String>,
}

const METRIC_COLUMNS: [&str; 9] = [
    "stride_m",
    "stride_body_lengths",
    "velocity_m_per_s",
    "velocity_m_per_h",
    "power_w",
    "efficiency",
    "head_force_n",
    "heading_change_deg",
    "lateral_m",
];
const PARAM_COLUMNS: [&str; 9] = [
    "links",
    "law",
    "ratio",
    "gait",
    "amplitude_deg",
    "frequency_hz",
    "phase_lag_rad",
    "offset_deg",
    "model",
];

impl From<&CycleMetrics> for RowMetrics {
    fn from(m: &CycleMetrics) -> Self {
        Self {
            stride_m: m.stride_m,
            stride_body_lengths: m.stride_body_lengths,
            velocity_m_per_s: m.velocity_m_per_s(),
            velocity_m_per_h: m.velocity_m_per_h(),
            power_w: m.power_w,
            efficiency: m.efficiency,
            head_force_n: m.head_force_n,
            heading_change_deg: m.heading_change_deg(),
            lateral_m: m.lateral_m,
        }
    }
}

impl Row {
    /// The row of grid point `index` (at `axes`) for `scenario` and the outcome of running it:
    /// its last cycle's metrics and steady flag, or, if the run failed, the error as a one-line
    /// message (so that a results file stays one row per line).
    pub fn from_run<E: std::fmt::Display>(
        index: usize,
        axes: Vec<AxisEntry>,
        scenario: &Scenario,
        outcome: Result<Outcome, E>,
    ) -> Self {
        let s = scenario;
        let mut row = Row {
            index,
            axes,
            links: s.robot.links,
            law: s.law.label().to_owned(),
            ratio: s.law.ratio(),
            gait: gait_kind_name(s.gait.kind).to_owned(),
            amplitude_deg: s.gait.amplitude_deg,
            frequency_hz: s.gait.frequency_hz,
            phase_lag_rad: s.gait.phase_lag_for(s.robot.links),
            offset_deg: s.gait.offset_deg,
            model: s.model.name().to_owned(),
            steady: false,
            cycles: 0,
            metrics: None,
            error: None,
        };
        match outcome {
            Ok(outcome) => {
                row.steady = outcome.state.steady;
                row.cycles = outcome.state.cycles;
                row.metrics = outcome.state.last().map(RowMetrics::from);
            }
            Err(e) => row.error = Some(e.to_string().replace(['\n', '\r'], " ")),
        }
        row
    }
}

impl RowMetrics {
    fn values(&self) -> [f64; 9] {
        [
            self.stride_m,
            self.stride_body_lengths,
            self.velocity_m_per_s,
            self.velocity_m_per_h,
            self.power_w,
            self.efficiency,
            self.head_force_n,
            self.heading_change_deg,
            self.lateral_m,
        ]
    }
    fn from_values(v: [f64; 9]) -> Self {
        Self {
            stride_m: v[0],
            stride_body_lengths: v[1],
            velocity_m_per_s: v[2],
            velocity_m_per_h: v[3],
            power_w: v[4],
            efficiency: v[5],
            head_force_n: v[6],
            heading_change_deg: v[7],
            lateral_m: v[8],
        }
    }
}

/// The CSV header for a grid with these axis parameters: `index`, the axis parameters, the
/// scenario's key parameters, `steady`, `cycles`, the metrics (`stride_m`, `power_w`, ...,
/// names carry units) and `error`.
pub fn csv_header<'a>(axis_parameters: impl IntoIterator<Item = &'a str>) -> Vec<String> {
    let mut h = vec!["index".to_owned()];
    h.extend(axis_parameters.into_iter().map(str::to_owned));
    h.extend(PARAM_COLUMNS.iter().map(|s| (*s).to_owned()));
    h.push("steady".into());
    h.push("cycles".into());
    h.extend(METRIC_COLUMNS.iter().map(|s| (*s).to_owned()));
    h.push("error".into());
    h
}

impl Row {
    /// The row as CSV cells in the order of [`csv_header`] (empty cells for missing values).
    pub fn to_cells(&self) -> Vec<String> {
        let mut c = vec![self.index.to_string()];
        c.extend(self.axes.iter().map(|a| a.value.to_cell()));
        c.push(self.links.to_string());
        c.push(self.law.clone());
        c.push(self.ratio.map(|r| r.to_string()).unwrap_or_default());
        c.push(self.gait.clone());
        for x in [
            self.amplitude_deg,
            self.frequency_hz,
            self.phase_lag_rad,
            self.offset_deg,
        ] {
            c.push(x.to_string());
        }
        c.push(self.model.clone());
        c.push(self.steady.to_string());
        c.push(self.cycles.to_string());
        match &self.metrics {
            Some(m) => c.extend(m.values().iter().map(|x| x.to_string())),
            None => c.extend(std::iter::repeat_n(String::new(), METRIC_COLUMNS.len())),
        }
        c.push(self.error.clone().unwrap_or_default());
        c
    }

    /// Parses cells laid out as `header` (from [`csv_header`]).
    fn from_cells(header: &[String], cells: &csv::StringRecord) -> Result<Self, String> {
        if cells.len() != header.len() {
            return Err(format!("{} fields, expected {}", cells.len(), header.len()));
        }
        let axes_n = header.len() - 1 - PARAM_COLUMNS.len() - 2 - METRIC_COLUMNS.len() - 1;
        let get = |i: usize| cells.get(i).unwrap_or("");
        let num = |i: usize| {
            get(i)
                .parse::<f64>()
                .map_err(|e| format!("column {}: {e}", header[i]))
        };
        let int = |i: usize| {
            get(i)
                .parse::<usize>()
                .map_err(|e| format!("column {}: {e}", header[i]))
        };
        let index = int(0)?;
        let axes = (0..axes_n)
            .map(|a| AxisEntry {
                parameter: header[1 + a].clone(),
                value: AxisValue::from_cell(get(1 + a)),
            })
            .collect();
        let p = 1 + axes_n;
        let ratio = if get(p + 2).is_empty() {
            None
        } else {
            Some(num(p + 2)?)
        };
        let s = p + PARAM_COLUMNS.len();
        let steady = get(s)
            .parse::<bool>()
            .map_err(|e| format!("column steady: {e}"))?;
        let m0 = s + 2;
        let metrics = if get(m0).is_empty() {
            None
        } else {
            let mut v = [0.0; 9];
            for (j, slot) in v.iter_mut().enumerate() {
                *slot = num(m0 + j)?;
            }
            Some(RowMetrics::from_values(v))
        };
        let err = get(header.len() - 1);
        Ok(Row {
            index,
            axes,
            links: int(p)?,
            law: get(p + 1).to_owned(),
            ratio,
            gait: get(p + 3).to_owned(),
            amplitude_deg: num(p + 4)?,
            frequency_hz: num(p + 5)?,
            phase_lag_rad: num(p + 6)?,
            offset_deg: num(p + 7)?,
            model: get(p + 8).to_owned(),
            steady,
            cycles: int(s + 1)?,
            metrics,
            error: (!err.is_empty()).then(|| err.to_owned()),
        })
    }
}

fn csv_line(cells: &[String]) -> Result<Vec<u8>, MetricsError> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    w.write_record(cells).map_err(|e| MetricsError::Serialize {
        message: e.to_string(),
    })?;
    w.into_inner().map_err(|e| MetricsError::Serialize {
        message: e.to_string(),
    })
}

/// Writes rows as CSV with the header of [`csv_header`] (the axis names taken from `grid`).
///
/// # Errors
/// [`MetricsError::Serialize`] if writing fails.
pub fn write_csv<W: Write>(grid: &Grid, rows: &[Row], mut out: W) -> Result<(), MetricsError> {
    let ser = |e: std::io::Error| MetricsError::Serialize {
        message: e.to_string(),
    };
    out.write_all(&csv_line(&csv_header(
        grid.axes.iter().map(|a| a.parameter.as_str()),
    ))?)
    .map_err(ser)?;
    for r in rows {
        out.write_all(&csv_line(&r.to_cells())?).map_err(ser)?;
    }
    out.flush().map_err(ser)
}

/// The rows as a JSON array (one object per grid point, every metric and parameter).
///
/// # Errors
/// [`MetricsError::Serialize`] if serialisation fails (it does not for rows made by a sweep).
pub fn to_json(rows: &[Row]) -> Result<String, MetricsError> {
    serde_json::to_string_pretty(rows).map_err(|e| MetricsError::Serialize {
        message: e.to_string(),
    })
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> MetricsError + '_ {
    move |source| MetricsError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A results file read back: its header, rows (file order) and the length of its valid prefix.
struct ResultsFile {
    header: Vec<String>,
    header_line: String,
    rows: Vec<Row>,
    valid_len: usize,
}

fn parse_results(path: &Path, text: &str) -> Result<ResultsFile, MetricsError> {
    // Only newline-terminated lines are complete; a kill mid-write leaves a partial last line,
    // which is dropped (and cut off the file before appending).
    let valid_len = text.rfind('\n').map_or(0, |i| i + 1);
    let complete = &text[..valid_len];
    let mut lines = complete.lines();
    let Some(header_line) = lines.next() else {
        return Ok(ResultsFile {
            header: Vec::new(),
            header_line: String::new(),
            rows: Vec::new(),
            valid_len: 0,
        });
    };
    let record = |line: &str| {
        csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_bytes())
            .records()
            .next()
            .transpose()
    };
    let parse = |n: usize, message: String| MetricsError::Parse {
        path: path.to_path_buf(),
        line: n,
        message,
    };
    let header: Vec<String> = record(header_line)
        .map_err(|e| parse(1, e.to_string()))?
        .map(|r| r.iter().map(str::to_owned).collect())
        .unwrap_or_default();
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.is_empty() {
            continue;
        }
        let rec = record(line)
            .map_err(|e| parse(i + 2, e.to_string()))?
            .unwrap_or_default();
        rows.push(Row::from_cells(&header, &rec).map_err(|m| parse(i + 2, m))?);
    }
    Ok(ResultsFile {
        header,
        header_line: header_line.to_owned(),
        rows,
        valid_len,
    })
}

/// Reads a CSV results file (a sweep's output, or several shards' outputs concatenated with
/// their headers dropped but the first) and returns its rows in grid order, one per index
/// (the last occurrence wins). A truncated last line is dropped.
///
/// # Errors
/// [`MetricsError::Io`] if the file cannot be read, [`MetricsError::Parse`] for a malformed
/// complete line.
pub fn read_results(path: impl AsRef<Path>) -> Result<Vec<Row>, MetricsError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut by_index = BTreeMap::new();
    for r in parse_results(path, &text)?.rows {
        by_index.insert(r.index, r);
    }
    Ok(by_index.into_values().collect())
}

/// A base scenario and a grid of parameter changes to it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// The scenario every point starts from.
    pub base: Scenario,
    /// The axes.
    pub grid: Grid,
}

impl Sweep {
    /// A sweep of `grid` over `base`.
    ///
    /// # Errors
    /// [`MetricsError::UnknownParameter`] (listing the valid names) for an axis parameter not in
    /// [`PARAMETERS`]; [`MetricsError::InvalidAxisValue`] for a value of the wrong kind.
    /// (Values that fail only in combination, such as a `law.c_t` axis over a Coulomb law,
    /// give error rows when run.)
    pub fn new(base: Scenario, grid: Grid) -> Result<Self, MetricsError> {
        for axis in &grid.axes {
            let kind =
                value_kind(&axis.parameter).ok_or_else(|| MetricsError::UnknownParameter {
                    name: axis.parameter.clone(),
                    valid: PARAMETERS,
                })?;
            for v in &axis.values {
                let ok = matches!(
                    (kind, v),
                    (ValueKind::Number, AxisValue::Number(_))
                        | (ValueKind::Name, AxisValue::Name(_))
                        | (ValueKind::Law, AxisValue::Law(_))
                );
                if !ok {
                    return Err(bad(
                        &axis.parameter,
                        v,
                        "wrong kind of value for this parameter",
                    ));
                }
            }
        }
        Ok(Self { base, grid })
    }

    /// Number of grid points.
    pub fn len(&self) -> usize {
        self.grid.len()
    }

    /// Whether the grid is empty.
    pub fn is_empty(&self) -> bool {
        self.grid.is_empty()
    }

    /// The scenario at grid point `index`: the base with every axis applied in order.
    ///
    /// # Errors
    /// [`MetricsError::InvalidOption`] past the end of the grid; the errors of [`apply`].
    pub fn scenario(&self, index: usize) -> Result<Scenario, MetricsError> {
        let point = self.grid.point(index).ok_or(MetricsError::InvalidOption {
            name: "index",
            value: index as f64,
        })?;
        let mut s = self.base.clone();
        for (axis, value) in self.grid.axes.iter().zip(point) {
            apply(&mut s, &axis.parameter, value)?;
        }
        Ok(s)
    }

    /// The CSV header of this sweep's results ([`csv_header`]).
    pub fn header(&self) -> Vec<String> {
        csv_header(self.grid.axes.iter().map(|a| a.parameter.as_str()))
    }

    /// Runs grid point `index` to its steady state; failures become an error row.
    pub fn run_point(&self, index: usize) -> Row {
        let axes = self
            .grid
            .point(index)
            .unwrap_or_default()
            .into_iter()
            .zip(&self.grid.axes)
            .map(|(v, a)| AxisEntry {
                parameter: a.parameter.clone(),
                value: v.clone(),
            })
            .collect();
        match self.scenario(index) {
            Ok(s) => {
                let outcome = s.run();
                Row::from_run(index, axes, &s, outcome)
            }
            Err(e) => Row::from_run(index, axes, &self.base, Err::<Outcome, _>(e)),
        }
    }

    fn in_pool<T: Send>(
        threads: Option<usize>,
        f: impl FnOnce() -> T + Send,
    ) -> Result<T, MetricsError> {
        match threads {
            None => Ok(f()),
            Some(n) => {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|e| MetricsError::ThreadPool {
                        message: e.to_string(),
                    })?;
                Ok(pool.install(f))
            }
        }
    }

    /// Runs every point of the grid (or of `options.shard`) in parallel and returns the rows in
    /// grid order, whatever the number of threads.
    ///
    /// # Errors
    /// [`MetricsError::ThreadPool`] if a pool of `options.threads` cannot be built. Points that
    /// fail do not abort the sweep: they give error rows.
    pub fn run(&self, options: &RunOptions<'_>) -> Result<Vec<Row>, MetricsError> {
        let range = options.shard.map_or(0..self.len(), |s| s.range(self.len()));
        let total = range.len();
        let done = AtomicUsize::new(0);
        Self::in_pool(options.threads, || {
            range
                .into_par_iter()
                .map(|index| {
                    let row = self.run_point(index);
                    if let Some(cb) = options.progress {
                        cb(Progress {
                            done: done.fetch_add(1, Ordering::Relaxed) + 1,
                            total,
                            index,
                        });
                    }
                    row
                })
                .collect()
        })
    }

    /// Runs the grid (or `options.shard`) writing each finished row to the CSV file `path` as
    /// it completes, and resumes from that file: rows already in it are not recomputed. At the
    /// end the file is rewritten sorted by index; the rows of the shard are returned in grid
    /// order.
    ///
    /// While running, rows land in completion order (each row carries its index) and each is
    /// flushed as soon as it is written, so killing the process loses no finished point; a
    /// partially written last line is detected and dropped on the next run.
    ///
    /// # Errors
    /// [`MetricsError::HeaderMismatch`] if the file holds another sweep's columns,
    /// [`MetricsError::Io`] or [`MetricsError::Parse`] for unreadable files, and the errors of
    /// [`Sweep::run`].
    pub fn run_to_file(
        &self,
        path: impl AsRef<Path>,
        options: &RunOptions<'_>,
    ) -> Result<Vec<Row>, MetricsError> {
        let path = path.as_ref();
        let header = self.header();
        let header_bytes = csv_line(&header)?;
        let expected = String::from_utf8_lossy(&header_bytes).trim_end().to_owned();
        let existing = match std::fs::read_to_string(path) {
            Ok(text) => parse_results(path, &text).map(|f| (f, text.len()))?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => (
                ResultsFile {
                    header: Vec::new(),
                    header_line: String::new(),
                    rows: Vec::new(),
                    valid_len: 0,
                },
                0,
            ),
            Err(e) => return Err(io_err(path)(e)),
        };
        let (file, len) = existing;
        if !file.header.is_empty() && file.header != header {
            return Err(MetricsError::HeaderMismatch {
                path: path.to_path_buf(),
                expected,
                found: file.header_line,
            });
        }
        let mut writer = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io_err(path))?;
        if file.valid_len < len {
            writer
                .set_len(file.valid_len as u64)
                .map_err(io_err(path))?;
        }
        if file.header.is_empty() {
            writer
                .write_all(&header_bytes)
                .and_then(|_| writer.flush())
                .map_err(io_err(path))?;
        }
        let mut rows: BTreeMap<usize, Row> = file.rows.into_iter().map(|r| (r.index, r)).collect();
        let range = options.shard.map_or(0..self.len(), |s| s.range(self.len()));
        let missing: Vec<usize> = range.clone().filter(|i| !rows.contains_key(i)).collect();
        let total = range.len();
        let done = AtomicUsize::new(total - missing.len());
        let writer = Mutex::new(writer);
        let fresh: Vec<Row> = Self::in_pool(options.threads, || {
            missing
                .into_par_iter()
                .map(|index| {
                    let row = self.run_point(index);
                    let line = csv_line(&row.to_cells())?;
                    {
                        let mut w = writer.lock().unwrap_or_else(|p| p.into_inner());
                        w.write_all(&line)
                            .and_then(|_| w.flush())
                            .map_err(io_err(path))?;
                    }
                    if let Some(cb) = options.progress {
                        cb(Progress {
                            done: done.fetch_add(1, Ordering::Relaxed) + 1,
                            total,
                            index,
                        });
                    }
                    Ok(row)
                })
                .collect::<Result<Vec<Row>, MetricsError>>()
        })??;
        drop(writer);
        rows.extend(fresh.into_iter().map(|r| (r.index, r)));
        let sorted: Vec<Row> = rows.into_values().collect();
        rewrite_sorted(path, &self.grid, &sorted)?;
        Ok(sorted
            .into_iter()
            .filter(|r| range.contains(&r.index))
            .collect())
    }
}

/// Replaces `path` by the sorted rows, through a temporary file and a rename, so that a kill
/// during the rewrite leaves either the old or the new file.
fn rewrite_sorted(path: &Path, grid: &Grid, rows: &[Row]) -> Result<(), MetricsError> {
    let mut tmp_name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    tmp_name.push(".sorting");
    let tmp: PathBuf = path.with_file_name(tmp_name);
    let file = File::create(&tmp).map_err(io_err(&tmp))?;
    write_csv(grid, rows, std::io::BufWriter::new(file))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}
