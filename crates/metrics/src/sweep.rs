//! Parameter sweeps: grids over a base scenario, run in parallel, resumable and shardable.
//!
//! The one sweep engine of the workspace: the `nereis sweep` command is a thin wrapper over
//! [`Sweep::run_to_file`].

use std::collections::{BTreeMap, HashSet};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::cut;
use crate::{CycleMetrics, MetricsError, Outcome, Scenario};

/// The most points a grid may have (2^40, about 1.1e12): points are generated lazily, so this
/// bounds only the index arithmetic and the point counts shown.
pub const MAX_GRID_POINTS: u64 = 1 << 40;

/// One value on an axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AxisValue {
    /// A number (SI units or degrees, as the key's name says).
    Number(f64),
    /// A name (gait kind, preset, model).
    Name(String),
    /// Any JSON value (a whole sub-table such as a substrate), written to CSV as compact JSON.
    Value(Value),
}

impl AxisValue {
    /// The value as one CSV cell: the number, the name, or compact JSON.
    pub fn to_cell(&self) -> String {
        match self {
            AxisValue::Number(x) => x.to_string(),
            AxisValue::Name(s) => s.clone(),
            AxisValue::Value(v) => v.to_string(),
        }
    }

    /// Parses a cell written by [`AxisValue::to_cell`].
    pub fn from_cell(cell: &str) -> Self {
        if let Ok(x) = cell.parse::<f64>() {
            return AxisValue::Number(x);
        }
        if (cell.starts_with('{') || cell.starts_with('['))
            && let Ok(v) = serde_json::from_str::<Value>(cell)
        {
            return AxisValue::Value(v);
        }
        AxisValue::Name(cell.to_owned())
    }

    fn to_json(&self) -> Value {
        match self {
            // Whole numbers as integers so that integer fields (robot.links) accept them.
            AxisValue::Number(x) if x.fract() == 0.0 && x.abs() < 9.0e15 => Value::from(*x as i64),
            AxisValue::Number(x) => Value::from(*x),
            AxisValue::Name(s) => Value::from(s.clone()),
            AxisValue::Value(v) => v.clone(),
        }
    }
}

/// One step of a dotted path: a key or an array index.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Segment {
    Key(String),
    Index(usize),
}

/// Parses `robot.link[0].mass_kg` into keys and indices.
fn parse_path(path: &str) -> Result<Vec<Segment>, MetricsError> {
    let bad = |reason: &str| MetricsError::InvalidPath {
        path: cut(path),
        reason: reason.to_owned(),
    };
    if path.is_empty() || path.len() > 256 {
        return Err(bad(
            "expected a dotted key of the scenario, such as gait.amplitude_deg",
        ));
    }
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        let valid = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !valid {
            return Err(bad(
                "expected a dotted key of the scenario, such as gait.amplitude_deg or \
                 robot.link[0].mass_kg",
            ));
        }
        out.push(Segment::Key(name.to_owned()));
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .filter(|_| rest.starts_with('['))
                .ok_or_else(|| bad("expected [INDEX] after a key"))?;
            let i: usize = rest[1..close]
                .parse()
                .map_err(|_| bad("an array index must be a whole number >= 0"))?;
            out.push(Segment::Index(i));
            rest = &rest[close + 1..];
        }
    }
    Ok(out)
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "table",
    }
}

/// Sets the value at `path` in `root` (the serde value of a scenario). Every step but the
/// last must exist; the last key may be absent from its table (it is then added).
fn set_path(root: &mut Value, path: &[Segment], value: &AxisValue) -> Result<(), String> {
    let Some((leaf, steps)) = path.split_last() else {
        return Err("empty path".into());
    };
    let mut at = root;
    let mut shown = String::new();
    for seg in steps {
        at = match seg {
            Segment::Key(k) => {
                shown = if shown.is_empty() {
                    k.clone()
                } else {
                    format!("{shown}.{k}")
                };
                match at {
                    Value::Object(map) => map.get_mut(k).ok_or_else(|| {
                        format!("`{shown}` is not in this scenario (so it has nothing to set)")
                    })?,
                    other => {
                        return Err(format!(
                            "`{shown}` is inside a {}, not a table",
                            type_name(other)
                        ));
                    }
                }
            }
            Segment::Index(i) => {
                shown = format!("{shown}[{i}]");
                match at {
                    Value::Array(list) => {
                        let n = list.len();
                        list.get_mut(*i).ok_or_else(|| {
                            format!("`{shown}`: index out of range (the list has {n} entries)")
                        })?
                    }
                    other => {
                        return Err(format!("`{shown}`: a {} is not a list", type_name(other)));
                    }
                }
            }
        };
    }
    let new = value.to_json();
    let check = |old: Option<&Value>| -> Result<(), String> {
        match (old, value) {
            (None | Some(Value::Null), _) | (_, AxisValue::Value(_)) => Ok(()),
            (Some(Value::Number(n)), AxisValue::Number(x)) => {
                if (n.is_u64() || n.is_i64()) && x.fract() != 0.0 {
                    Err(format!("{x} is not a whole number"))
                } else {
                    Ok(())
                }
            }
            (Some(Value::String(_)), AxisValue::Name(_)) => Ok(()),
            (Some(old), _) => Err(format!(
                "the scenario gives it a {}, not a {}",
                type_name(old),
                match value {
                    AxisValue::Number(_) => "number",
                    _ => "name",
                }
            )),
        }
    };
    match (leaf, at) {
        (Segment::Key(k), Value::Object(map)) => {
            check(map.get(k))?;
            map.insert(k.clone(), new);
            // The two spellings of the phase lag are exclusive: the one set wins.
            match k.as_str() {
                "phase_lag_rad" => {
                    map.remove("phase_lag");
                }
                "phase_lag" => {
                    map.remove("phase_lag_rad");
                }
                _ => {}
            }
            Ok(())
        }
        (Segment::Index(i), Value::Array(list)) => {
            let n = list.len();
            let slot = list
                .get_mut(*i)
                .ok_or_else(|| format!("index {i} out of range (the list has {n} entries)"))?;
            check(Some(slot))?;
            *slot = new;
            Ok(())
        }
        (_, other) => Err(format!(
            "`{shown}` is a {}, so it has no such entry",
            type_name(other)
        )),
    }
}

/// What a closure axis calls: sets its value on the scenario.
pub type Setter = dyn Fn(&mut Scenario, &AxisValue) -> Result<(), MetricsError> + Send + Sync;

#[derive(Clone)]
enum Target {
    /// A dotted path of the scenario's serde value.
    Path(Vec<Segment>),
    /// A user's setter.
    Closure(Arc<Setter>),
}

/// A parameter and the values it takes: either a dotted path of the scenario
/// (`gait.amplitude_deg`, `substrate.normal.mu`, `robot.link[0].mass_kg`,
/// `gait.amplitudes_deg[2]`), set on the serde value of the schema and re-validated, or a
/// closure ([`Axis::closure`]) for parameters that are not one field (such as a friction ratio
/// that keeps the smaller coefficient).
#[derive(Clone)]
pub struct Axis {
    /// The name (the path, or the closure axis's column name).
    pub parameter: String,
    /// Its values, in order.
    pub values: Vec<AxisValue>,
    target: Result<Target, String>,
}

impl std::fmt::Debug for Axis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Axis")
            .field("parameter", &self.parameter)
            .field("values", &self.values)
            .field(
                "target",
                &match &self.target {
                    Ok(Target::Path(_)) => "path",
                    Ok(Target::Closure(_)) => "closure",
                    Err(_) => "invalid path",
                },
            )
            .finish()
    }
}

impl PartialEq for Axis {
    /// Same name, values and kind of target (two closures compare by identity).
    fn eq(&self, other: &Self) -> bool {
        self.parameter == other.parameter
            && self.values == other.values
            && match (&self.target, &other.target) {
                (Ok(Target::Path(a)), Ok(Target::Path(b))) => a == b,
                (Ok(Target::Closure(a)), Ok(Target::Closure(b))) => Arc::ptr_eq(a, b),
                (Err(a), Err(b)) => a == b,
                _ => false,
            }
    }
}

impl Axis {
    /// A path axis of values (any [`AxisValue`]).
    pub fn values(parameter: impl Into<String>, values: Vec<AxisValue>) -> Self {
        let parameter = parameter.into();
        let target = parse_path(&parameter)
            .map(Target::Path)
            .map_err(|e| e.to_string());
        Self {
            parameter,
            values,
            target,
        }
    }

    /// A numeric path axis.
    pub fn new(parameter: impl Into<String>, values: impl IntoIterator<Item = f64>) -> Self {
        Self::values(
            parameter,
            values.into_iter().map(AxisValue::Number).collect(),
        )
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

    /// A path axis of names (`gait.kind`, `substrate.preset`, `simulation.model`).
    pub fn names<S: Into<String>>(
        parameter: impl Into<String>,
        names: impl IntoIterator<Item = S>,
    ) -> Self {
        Self::values(
            parameter,
            names
                .into_iter()
                .map(|s| AxisValue::Name(s.into()))
                .collect(),
        )
    }

    /// A numeric axis that sets its value with `set` (for library users: any parameter, not
    /// only one field). The scenario is re-validated after all axes are applied.
    ///
    /// # Example
    /// ```
    /// use nereis_metrics::{Axis, Grid, Scenario, Sweep};
    /// let ratio = Axis::closure("law.ratio", [0.5, 2.0], |s, r| s.substrate.set_ratio(r));
    /// let sweep = Sweep::new(Scenario::default(), Grid::new(vec![ratio]))?;
    /// assert_eq!(sweep.scenario(1)?.substrate.ratio(), Some(2.0));
    /// # Ok::<(), nereis_metrics::MetricsError>(())
    /// ```
    pub fn closure(
        parameter: impl Into<String>,
        values: impl IntoIterator<Item = f64>,
        set: impl Fn(&mut Scenario, f64) -> Result<(), MetricsError> + Send + Sync + 'static,
    ) -> Self {
        let name: String = parameter.into();
        let shown = name.clone();
        let f = move |s: &mut Scenario, v: &AxisValue| match v {
            AxisValue::Number(x) => set(s, *x),
            other => Err(MetricsError::InvalidAxisValue {
                parameter: shown.clone(),
                value: cut(&other.to_cell()),
                reason: "needs a number".into(),
            }),
        };
        Self {
            parameter: name,
            values: values.into_iter().map(AxisValue::Number).collect(),
            target: Ok(Target::Closure(Arc::new(f))),
        }
    }

    /// Whether this axis sets a dotted path (not a closure).
    pub fn is_path(&self) -> bool {
        matches!(self.target, Ok(Target::Path(_)))
    }
}

/// The cartesian product of axes, enumerated in row-major order (the last axis varies
/// fastest); point `index` is stable for a given grid. Points are computed on demand.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Grid {
    /// The axes, outermost first.
    pub axes: Vec<Axis>,
}

impl Grid {
    /// A grid of these axes.
    pub fn new(axes: Vec<Axis>) -> Self {
        Self { axes }
    }

    /// Number of points, checked: the product of the axis lengths (1 for no axes).
    ///
    /// # Errors
    /// [`MetricsError::GridTooLarge`] above [`MAX_GRID_POINTS`] (or on overflow).
    pub fn checked_len(&self) -> Result<usize, MetricsError> {
        let mut n: u64 = 1;
        for a in &self.axes {
            n = n
                .checked_mul(a.values.len() as u64)
                .filter(|&n| n <= MAX_GRID_POINTS)
                .ok_or_else(|| MetricsError::GridTooLarge {
                    sizes: self
                        .axes
                        .iter()
                        .map(|a| a.values.len().to_string())
                        .collect::<Vec<_>>()
                        .join(" x "),
                    max: MAX_GRID_POINTS,
                })?;
        }
        usize::try_from(n).map_err(|_| MetricsError::GridTooLarge {
            sizes: n.to_string(),
            max: usize::MAX as u64,
        })
    }

    /// Number of points (saturating at `usize::MAX`; [`Sweep::new`] rejects grids above
    /// [`MAX_GRID_POINTS`]).
    pub fn len(&self) -> usize {
        self.axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
            .unwrap_or(usize::MAX)
    }

    /// Whether the grid has no points (some axis is empty).
    pub fn is_empty(&self) -> bool {
        self.axes.iter().any(|a| a.values.is_empty())
    }

    /// The value of every axis at point `index` (`None` past the end).
    pub fn point(&self, index: usize) -> Option<Vec<&AxisValue>> {
        if index >= self.len() || self.is_empty() {
            return None;
        }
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

    /// The axis entries of point `index` (empty past the end).
    pub fn entries(&self, index: usize) -> Vec<AxisEntry> {
        self.point(index)
            .unwrap_or_default()
            .into_iter()
            .zip(&self.axes)
            .map(|(v, a)| AxisEntry {
                parameter: a.parameter.clone(),
                value: v.clone(),
            })
            .collect()
    }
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

/// The worker threads a sweep asked for `requested` runs `points` points on: at most
/// `requested`, at most the threads this machine runs at once
/// ([`std::thread::available_parallelism`], which honours CPU affinity and cgroup quotas), at
/// most one per point, and at least 1. Sweeps are CPU-bound, so threads beyond these only cost
/// their start-up (a pool of 4,000 threads took 42 s to run 3 points on 2 cores).
///
/// [`Sweep::run`] and [`Sweep::run_to_file`] build their pools of this size, and front ends
/// that build their own pool (the Python bindings) call it too.
///
/// # Example
/// ```
/// let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
/// assert_eq!(nereis_metrics::sweep_threads(4000, 3), cores.min(3));
/// assert_eq!(nereis_metrics::sweep_threads(1, 0), 1);
/// ```
pub fn sweep_threads(requested: usize, points: usize) -> usize {
    let machine = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    requested.min(machine).min(points).max(1)
}

/// How to run a sweep.
#[derive(Clone, Copy)]
pub struct RunOptions<'a> {
    /// Worker threads (`None`, the default: rayon's global pool, one per core). A request is
    /// bounded by the machine and the points to run ([`sweep_threads`]).
    pub threads: Option<usize>,
    /// Run only this shard (default: the whole grid).
    pub shard: Option<Shard>,
    /// Called after every finished point, from the worker thread that finished it.
    pub progress: Option<&'a (dyn Fn(Progress) + Sync)>,
    /// [`Sweep::run_to_file`]: keep the rows already in the file (default true); false starts
    /// the file afresh.
    pub resume: bool,
    /// [`Sweep::run_to_file`]: rerun the points whose rows in the file are errors (default
    /// false).
    pub retry_failed: bool,
}

impl Default for RunOptions<'_> {
    fn default() -> Self {
        Self {
            threads: None,
            shard: None,
            progress: None,
            resume: true,
            retry_failed: false,
        }
    }
}

impl std::fmt::Debug for RunOptions<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field("threads", &self.threads)
            .field("shard", &self.shard)
            .field("progress", &self.progress.map(|_| "callback"))
            .field("resume", &self.resume)
            .field("retry_failed", &self.retry_failed)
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
    /// Substrate label ([`Substrate::label`](crate::Substrate::label); `per-link` when links
    /// have their own).
    pub law: String,
    /// `c_t / c_n` or `mu_t / mu_n`, if the substrate has one.
    pub ratio: Option<f64>,
    /// Gait kind ([`GaitName::name`](crate::GaitName::name)).
    pub gait: String,
    /// Amplitude `A` (deg; a table's largest `A_i`).
    pub amplitude_deg: f64,
    /// Frequency `f` (Hz).
    pub frequency_hz: f64,
    /// Phase lag (rad; see [`GaitSpec::phase_lag_for`](crate::GaitSpec::phase_lag_for)).
    pub phase_lag_rad: f64,
    /// Offset `psi` (deg; a table's mean `d_i`).
    pub offset_deg: f64,
    /// Model ([`ModelKind::name`](crate::ModelKind::name)).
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
        let links = s.robot.link_count();
        let per_link = s.robot.link.iter().any(|l| l.substrate.is_some());
        let mut row = Row {
            index,
            axes,
            links,
            law: if per_link {
                "per-link".to_owned()
            } else {
                s.substrate.label().to_owned()
            },
            ratio: if per_link { None } else { s.substrate.ratio() },
            gait: s.gait.kind.name().to_owned(),
            amplitude_deg: s.gait.summary_amplitude_deg(),
            frequency_hz: s.gait.frequency_hz,
            phase_lag_rad: s.gait.phase_lag_for(links),
            offset_deg: s.gait.summary_offset_deg(),
            model: s.simulation.model.name().to_owned(),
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

    /// Parses cells laid out as `header` (from [`csv_header`]) and checks them: every number
    /// parses, the metrics are finite, and a row has either metrics or an error.
    fn from_cells(header: &[String], cells: &csv::StringRecord) -> Result<Self, String> {
        let fixed = 1 + PARAM_COLUMNS.len() + 2 + METRIC_COLUMNS.len() + 1;
        if header.len() < fixed {
            return Err(format!(
                "the header has {} columns, a results file has at least {fixed}",
                header.len()
            ));
        }
        if cells.len() != header.len() {
            return Err(format!("{} fields, expected {}", cells.len(), header.len()));
        }
        let axes_n = header.len() - fixed;
        let get = |i: usize| cells.get(i).unwrap_or("");
        let num = |i: usize| {
            get(i)
                .parse::<f64>()
                .map_err(|e| format!("column {}: `{}`: {e}", header[i], cut(get(i))))
        };
        let finite = |i: usize| {
            num(i).and_then(|x| {
                if x.is_finite() {
                    Ok(x)
                } else {
                    Err(format!(
                        "column {} = {x}: expected a finite number",
                        header[i]
                    ))
                }
            })
        };
        let int = |i: usize| {
            get(i)
                .parse::<usize>()
                .map_err(|e| format!("column {}: `{}`: {e}", header[i], cut(get(i))))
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
            Some(finite(p + 2)?)
        };
        let s = p + PARAM_COLUMNS.len();
        let steady = get(s)
            .parse::<bool>()
            .map_err(|e| format!("column steady: `{}`: {e}", cut(get(s))))?;
        let m0 = s + 2;
        let metrics = if (m0..m0 + METRIC_COLUMNS.len()).all(|i| get(i).is_empty()) {
            None
        } else {
            let mut v = [0.0; 9];
            for (j, slot) in v.iter_mut().enumerate() {
                *slot = finite(m0 + j)?;
            }
            Some(RowMetrics::from_values(v))
        };
        let err = get(header.len() - 1);
        match (&metrics, err.is_empty()) {
            (Some(_), false) => return Err("a row with metrics has an error text".into()),
            (None, true) => return Err("a row without metrics has no error text".into()),
            _ => {}
        }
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

/// Writes rows as CSV with the header of [`csv_header`] (the axis names taken from `grid`),
/// without the [`FINGERPRINT_COLUMN`] of [`Sweep::run_to_file`]'s files (an export: such a file
/// is read by [`read_results`] but not resumed).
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
    /// The columns of [`csv_header`] (without the [`FINGERPRINT_COLUMN`]).
    header: Vec<String>,
    /// Whether the header ends with the [`FINGERPRINT_COLUMN`].
    fingerprinted: bool,
    header_line: String,
    rows: Vec<FileRow>,
    valid_len: usize,
}

impl ResultsFile {
    fn empty() -> Self {
        Self {
            header: Vec::new(),
            fingerprinted: false,
            header_line: String::new(),
            rows: Vec::new(),
            valid_len: 0,
        }
    }
}

/// A row of a results file, its fingerprint cell (in a file that has the column) and its line.
struct FileRow {
    row: Row,
    fingerprint: Option<String>,
    line: usize,
}

/// Parses a results file's text. Only newline-terminated lines are complete; a kill mid-write
/// leaves a partial last line, which is dropped (and cut off the file before appending). Files
/// with and without the [`FINGERPRINT_COLUMN`] are read.
fn parse_results(path: &Path, text: &str) -> Result<ResultsFile, MetricsError> {
    let valid_len = text.rfind('\n').map_or(0, |i| i + 1);
    let complete = &text[..valid_len];
    let mut lines = complete.lines();
    let Some(header_line) = lines.next() else {
        return Ok(ResultsFile::empty());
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
    let mut header: Vec<String> = record(header_line)
        .map_err(|e| parse(1, e.to_string()))?
        .map(|r| r.iter().map(str::to_owned).collect())
        .unwrap_or_default();
    let fingerprinted = header.last().is_some_and(|h| h == FINGERPRINT_COLUMN);
    if fingerprinted {
        header.pop();
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.is_empty() {
            continue;
        }
        let mut rec = record(line)
            .map_err(|e| parse(i + 2, e.to_string()))?
            .unwrap_or_default();
        let fingerprint = if fingerprinted {
            if rec.len() != header.len() + 1 {
                return Err(parse(
                    i + 2,
                    format!("{} fields, expected {}", rec.len(), header.len() + 1),
                ));
            }
            let cell = rec.get(header.len()).unwrap_or("").to_owned();
            rec.truncate(header.len());
            Some(cell)
        } else {
            None
        };
        rows.push(FileRow {
            row: Row::from_cells(&header, &rec).map_err(|m| parse(i + 2, m))?,
            fingerprint,
            line: i + 2,
        });
    }
    Ok(ResultsFile {
        header,
        fingerprinted,
        header_line: cut(header_line),
        rows,
        valid_len,
    })
}

/// Parses the text of a results file (as [`read_results`] reads one), for fuzzing and tools.
///
/// # Errors
/// [`MetricsError::Parse`] for a malformed complete line (`path` names the source).
pub fn parse_results_text(path: &Path, text: &str) -> Result<Vec<Row>, MetricsError> {
    let mut by_index = BTreeMap::new();
    for r in parse_results(path, text)?.rows {
        by_index.insert(r.row.index, r.row);
    }
    Ok(by_index.into_values().collect())
}

/// Reads a CSV results file (a sweep's output, or several shards' outputs concatenated with
/// their headers dropped but the first) and returns its rows in grid order, one per index
/// (the last occurrence wins). A truncated last line is dropped; every other row is checked
/// (numbers parse, metrics finite, metrics or an error). Files with the
/// [`FINGERPRINT_COLUMN`] (those of [`Sweep::run_to_file`]) and without it (older files,
/// [`write_csv`]) are read alike; the fingerprints are checked by a resume, not here.
///
/// # Errors
/// [`MetricsError::Io`] if the file cannot be read, [`MetricsError::Parse`] for a malformed
/// complete line.
pub fn read_results(path: impl AsRef<Path>) -> Result<Vec<Row>, MetricsError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    parse_results_text(path, &text)
}

/// The version written into result fingerprints.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The last column of the files of [`Sweep::run_to_file`]: every row's
/// [`Fingerprint::cell`], so that the file alone proves which sweep wrote each row.
pub const FINGERPRINT_COLUMN: &str = "fingerprint";

/// What a results file was made from: each row of the file carries it ([`Fingerprint::cell`]
/// in the [`FINGERPRINT_COLUMN`]), it is written next to the file as `FILE.meta.json`, and
/// [`Sweep::run_to_file`] checks both on resume.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fingerprint {
    /// The nereis version that wrote the file.
    pub nereis: String,
    /// FNV-1a 64 hash (hex) of the canonical scenario (its JSON serialisation).
    pub scenario: String,
    /// FNV-1a 64 hash (hex) of the grid (each axis's name, kind and values).
    pub grid: String,
    /// The axis names, outermost first.
    pub axes: Vec<String>,
}

impl Fingerprint {
    /// The fingerprint as one CSV cell, `VERSION:SCENARIO:GRID` (the nereis version and the two
    /// hashes; the axes are the file's header), as every row of a results file ends.
    ///
    /// # Example
    /// ```
    /// use nereis_metrics::{Axis, Grid, Scenario, Sweep, VERSION};
    /// let sweep = Sweep::new(Scenario::default(), Grid::new(vec![Axis::new("gait.amplitude_deg", [20.0])]))?;
    /// let f = sweep.fingerprint();
    /// assert_eq!(f.cell(), format!("{VERSION}:{}:{}", f.scenario, f.grid));
    /// # Ok::<(), nereis_metrics::MetricsError>(())
    /// ```
    pub fn cell(&self) -> String {
        format!("{}:{}:{}", self.nereis, self.scenario, self.grid)
    }

    /// Parses [`Fingerprint::cell`] (`None` if malformed), with these axes.
    fn from_cell(cell: &str, axes: &[String]) -> Option<Self> {
        let mut parts = cell.rsplitn(3, ':');
        let grid = parts.next()?;
        let scenario = parts.next()?;
        let nereis = parts.next()?;
        Some(Self {
            nereis: nereis.to_owned(),
            scenario: scenario.to_owned(),
            grid: grid.to_owned(),
            axes: axes.to_vec(),
        })
    }

    /// What differs between this sweep's fingerprint and `found` (empty if nothing).
    fn differences(&self, found: &Fingerprint) -> Vec<String> {
        let mut differs = Vec::new();
        if found.scenario != self.scenario {
            differs.push("the scenario differs (another file or other values)".to_owned());
        }
        if found.grid != self.grid || found.axes != self.axes {
            differs.push("the grid differs (other --vary keys or values)".to_owned());
        }
        if found.nereis != self.nereis {
            differs.push(format!(
                "it was written by nereis {}, this is {}",
                cut(&found.nereis),
                self.nereis
            ));
        }
        differs
    }
}

fn fnv1a(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The sidecar of a results file: `FILE.meta.json`.
pub fn fingerprint_path(results: &Path) -> PathBuf {
    let mut name = results
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".meta.json");
    results.with_file_name(name)
}

/// Checks that `path` is absent or a regular file (not a FIFO, a directory, a device or a
/// symbolic link), so that writing it cannot hang or land elsewhere.
///
/// # Errors
/// [`MetricsError::BadOutput`] saying what it is.
pub fn check_output_path(path: &Path) -> Result<(), MetricsError> {
    let bad = |reason: &str| MetricsError::BadOutput {
        path: path.to_path_buf(),
        reason: reason.to_owned(),
    };
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io_err(path)(e)),
        Ok(m) if m.file_type().is_symlink() => Err(bad(
            "is a symbolic link; give the file it points to, or another path",
        )),
        Ok(m) if m.is_file() => Ok(()),
        Ok(m) if m.is_dir() => Err(bad("is a directory; give a file path")),
        Ok(_) => Err(bad(
            "is not a regular file (a FIFO, socket or device); give a file path",
        )),
    }
}

/// Writes `bytes` to `path` through a uniquely named temporary file in the same directory and
/// an atomic rename, so that a kill leaves either the old or the new file and concurrent
/// writers of different files never share a temporary.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), MetricsError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".nereis-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(io_err(dir))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // tempfile creates 0600; results are ordinary files.
        let mode = std::fs::metadata(path).map_or(0o644, |m| m.permissions().mode() & 0o777);
        std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(mode))
            .map_err(io_err(tmp.path()))?;
    }
    tmp.write_all(bytes)
        .and_then(|_| tmp.as_file().sync_all())
        .map_err(io_err(tmp.path()))?;
    tmp.persist(path).map_err(|e| io_err(path)(e.error))?;
    Ok(())
}

/// What [`Sweep::run_to_file`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct FileRun {
    /// The rows of the shard (or grid), in grid order.
    pub rows: Vec<Row>,
    /// Points computed by this call.
    pub ran: usize,
    /// Points of the shard taken from the file.
    pub reused: usize,
}

/// A base scenario and a grid of parameter changes to it.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The scenario every point starts from.
    pub base: Scenario,
    /// The axes.
    pub grid: Grid,
    base_value: Value,
}

impl PartialEq for Sweep {
    fn eq(&self, other: &Self) -> bool {
        self.base == other.base && self.grid == other.grid
    }
}

fn deserialize(value: Value) -> Result<Scenario, MetricsError> {
    // Echoed input cut, the schema's list of allowed keys whole.
    serde_json::from_value::<Scenario>(value).map_err(|e| MetricsError::Deserialize {
        message: crate::message_line(&e.to_string()),
    })
}

impl Sweep {
    /// A sweep of `grid` over `base`.
    ///
    /// # Errors
    /// [`MetricsError::InvalidPath`] for an axis that is not a dotted path of the scenario
    /// (it names a key the base does not have, or a last key the schema does not know: a
    /// misspelt key is refused before the first point, with the allowed keys),
    /// [`MetricsError::GridTooLarge`], and [`MetricsError::Deserialize`] if the base does not
    /// serialise. Values that fail only at some points give error rows when run (or are found
    /// up front by [`Sweep::scenario`]).
    pub fn new(base: Scenario, grid: Grid) -> Result<Self, MetricsError> {
        grid.checked_len()?;
        let base_value = serde_json::to_value(&base).map_err(|e| MetricsError::Deserialize {
            message: e.to_string(),
        })?;
        for axis in &grid.axes {
            match &axis.target {
                Err(e) => {
                    return Err(MetricsError::InvalidPath {
                        path: cut(&axis.parameter),
                        reason: e.clone(),
                    });
                }
                Ok(Target::Path(path)) => {
                    // The path must lead somewhere in the base (its first value tells).
                    if let Some(v) = axis.values.first() {
                        let mut probe = base_value.clone();
                        set_path(&mut probe, path, v).map_err(|reason| {
                            MetricsError::InvalidPath {
                                path: cut(&axis.parameter),
                                reason,
                            }
                        })?;
                        // A last key the schema does not know (a misspelt key) is refused here,
                        // not as an error row at every point; other errors of the first value
                        // (out of range, wrong kind) may hold at some points only.
                        if let Err(MetricsError::Deserialize { message }) = deserialize(probe)
                            && message.contains("unknown field")
                        {
                            return Err(MetricsError::InvalidPath {
                                path: cut(&axis.parameter),
                                reason: message,
                            });
                        }
                    }
                }
                Ok(Target::Closure(_)) => {}
            }
        }
        Ok(Self {
            base,
            grid,
            base_value,
        })
    }

    /// Number of grid points.
    pub fn len(&self) -> usize {
        self.grid.len()
    }

    /// Whether the grid is empty.
    pub fn is_empty(&self) -> bool {
        self.grid.is_empty()
    }

    /// The scenario at grid point `index`: the base with every axis applied in order (path
    /// axes on the serde value, closures on the typed scenario), then validated.
    ///
    /// # Errors
    /// [`MetricsError::InvalidOption`] past the end of the grid; [`MetricsError::InvalidAxisValue`]
    /// for a value that does not fit its path; [`MetricsError::Deserialize`] and the errors of
    /// [`Scenario::validate`] for the scenario it makes.
    pub fn scenario(&self, index: usize) -> Result<Scenario, MetricsError> {
        let point = self.grid.point(index).ok_or(MetricsError::InvalidOption {
            name: "index",
            value: index as f64,
        })?;
        enum State {
            Value(Value),
            Typed(Box<Scenario>),
        }
        let mut state = State::Value(self.base_value.clone());
        for (axis, value) in self.grid.axes.iter().zip(point) {
            match &axis.target {
                Ok(Target::Path(path)) => {
                    let mut v = match state {
                        State::Value(v) => v,
                        State::Typed(s) => {
                            serde_json::to_value(&s).map_err(|e| MetricsError::Deserialize {
                                message: e.to_string(),
                            })?
                        }
                    };
                    set_path(&mut v, path, value).map_err(|reason| {
                        MetricsError::InvalidAxisValue {
                            parameter: cut(&axis.parameter),
                            value: cut(&value.to_cell()),
                            reason,
                        }
                    })?;
                    state = State::Value(v);
                }
                Ok(Target::Closure(f)) => {
                    let mut s = match state {
                        State::Value(v) => Box::new(deserialize(v)?),
                        State::Typed(s) => s,
                    };
                    f(&mut s, value)?;
                    state = State::Typed(s);
                }
                Err(e) => {
                    return Err(MetricsError::InvalidPath {
                        path: cut(&axis.parameter),
                        reason: e.clone(),
                    });
                }
            }
        }
        let s = match state {
            State::Value(v) => deserialize(v)?,
            State::Typed(s) => *s,
        };
        s.validate()?;
        Ok(s)
    }

    /// The CSV header of this sweep's results ([`csv_header`]).
    pub fn header(&self) -> Vec<String> {
        csv_header(self.grid.axes.iter().map(|a| a.parameter.as_str()))
    }

    /// The fingerprint of this sweep: nereis version, canonical scenario, grid.
    pub fn fingerprint(&self) -> Fingerprint {
        let mut grid = String::new();
        for a in &self.grid.axes {
            grid.push_str(&a.parameter);
            grid.push(if a.is_path() { '=' } else { '~' });
            for v in &a.values {
                grid.push_str(&v.to_cell());
                grid.push('\u{1f}');
            }
            grid.push('\n');
        }
        Fingerprint {
            nereis: VERSION.to_owned(),
            scenario: fnv1a(self.base_value.to_string().as_bytes()),
            grid: fnv1a(grid.as_bytes()),
            axes: self.grid.axes.iter().map(|a| a.parameter.clone()).collect(),
        }
    }

    /// Runs grid point `index` to its steady state; failures become an error row.
    pub fn run_point(&self, index: usize) -> Row {
        let axes = self.grid.entries(index);
        match self.scenario(index) {
            Ok(s) => {
                let outcome = s.run();
                Row::from_run(index, axes, &s, outcome)
            }
            Err(e) => Row::from_run(index, axes, &self.base, Err::<Outcome, _>(e)),
        }
    }

    /// Runs `f` on rayon's global pool (`threads = None`) or on a pool of
    /// [`sweep_threads`]`(n, points)` threads.
    fn in_pool<T: Send>(
        threads: Option<usize>,
        points: usize,
        f: impl FnOnce() -> T + Send,
    ) -> Result<T, MetricsError> {
        match threads {
            None => Ok(f()),
            Some(n) => {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(sweep_threads(n, points))
                    .build()
                    .map_err(|e| MetricsError::ThreadPool {
                        message: e.to_string(),
                    })?;
                Ok(pool.install(f))
            }
        }
    }

    fn range(&self, options: &RunOptions<'_>) -> Range<usize> {
        let len = if self.grid.is_empty() { 0 } else { self.len() };
        options.shard.map_or(0..len, |s| s.range(len))
    }

    /// Runs every point of the grid (or of `options.shard`) in parallel and returns the rows in
    /// grid order, whatever the number of threads (`options.threads`, bounded by
    /// [`sweep_threads`]).
    ///
    /// # Errors
    /// [`MetricsError::ThreadPool`] if a pool of `options.threads` cannot be built. Points that
    /// fail do not abort the sweep: they give error rows.
    pub fn run(&self, options: &RunOptions<'_>) -> Result<Vec<Row>, MetricsError> {
        let range = self.range(options);
        let total = range.len();
        let done = AtomicUsize::new(0);
        Self::in_pool(options.threads, total, || {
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

    /// Reads the rows of an existing results file for a resume, checking that the file belongs
    /// to this sweep: its header, every row's fingerprint cell, index and axis values, and the
    /// sidecar's fingerprint (`sidecar`, its text; empty if there is none). The rows decide: a
    /// file without the fingerprint column is refused unless it has no rows.
    fn existing(&self, path: &Path, sidecar: &str) -> Result<(ResultsFile, usize), MetricsError> {
        let mismatch = |what: String| MetricsError::ResumeMismatch {
            path: path.to_path_buf(),
            what,
        };
        let text = match std::fs::read_to_string(path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok((ResultsFile::empty(), 0));
            }
            Err(e) => return Err(io_err(path)(e)),
        };
        let file = parse_results(path, &text)?;
        if file.header.is_empty() {
            return Ok((file, text.len()));
        }
        if file.header != self.header() {
            let expected = String::from_utf8_lossy(&csv_line(&self.file_header())?)
                .trim_end()
                .to_owned();
            return Err(MetricsError::HeaderMismatch {
                path: path.to_path_buf(),
                expected,
                found: file.header_line,
            });
        }
        if !file.fingerprinted {
            if file.rows.is_empty() {
                // An older file's header and no row: nothing to keep, so it starts afresh.
                return Ok((ResultsFile::empty(), text.len()));
            }
            return Err(MetricsError::UnprovenResults {
                path: path.to_path_buf(),
            });
        }
        let mine = self.fingerprint();
        if !sidecar.trim().is_empty() {
            let meta = fingerprint_path(path);
            let found: Fingerprint = serde_json::from_str(sidecar).map_err(|e| {
                mismatch(format!(
                    "its fingerprint {} is unreadable ({e})",
                    meta.display()
                ))
            })?;
            let differs = mine.differences(&found);
            if !differs.is_empty() {
                return Err(mismatch(format!(
                    "{}: {}",
                    meta.display(),
                    differs.join("; ")
                )));
            }
        }
        let cell = mine.cell();
        let len = self.len();
        for r in &file.rows {
            let row = &r.row;
            if r.fingerprint.as_deref() != Some(cell.as_str()) {
                let found = r.fingerprint.as_deref().unwrap_or("");
                let differs = Fingerprint::from_cell(found, &mine.axes)
                    .map(|f| mine.differences(&f))
                    .filter(|d| !d.is_empty())
                    .map_or_else(
                        || format!("its fingerprint `{}` is not this sweep's", cut(found)),
                        |d| d.join("; "),
                    );
                return Err(mismatch(format!(
                    "row {} (line {}) was written by another sweep: {differs}",
                    row.index, r.line
                )));
            }
            let same = row.index < len && {
                let point = self.grid.point(row.index).unwrap_or_default();
                point.len() == row.axes.len()
                    && point.iter().zip(&row.axes).all(|(v, a)| **v == a.value)
            };
            if !same {
                return Err(mismatch(format!(
                    "row {} does not match this sweep's grid (were the ranges changed?)",
                    row.index
                )));
            }
        }
        Ok((file, text.len()))
    }

    /// The header of the files [`Sweep::run_to_file`] writes: [`Sweep::header`] and
    /// [`FINGERPRINT_COLUMN`].
    pub fn file_header(&self) -> Vec<String> {
        let mut h = self.header();
        h.push(FINGERPRINT_COLUMN.to_owned());
        h
    }

    /// Runs the grid (or `options.shard`) writing each finished row to the CSV file `path` as
    /// it completes, and with `options.resume` (the default) resumes from that file: rows
    /// already in it are not recomputed (error rows are, with `options.retry_failed`). At the
    /// end the file is rewritten sorted by index, through a uniquely named temporary file and
    /// an atomic rename.
    ///
    /// While running, rows land in completion order (each row carries its index) and each is
    /// flushed as soon as it is written, so killing the process loses no finished point; a
    /// partially written last line is detected and dropped on the next run. Points are
    /// generated lazily, so the grid's size costs no memory.
    ///
    /// **Fingerprints.** Every row ends with this sweep's [`Fingerprint::cell`] (the
    /// [`FINGERPRINT_COLUMN`]: nereis version, canonical scenario, grid), so the file alone
    /// proves which sweep wrote each row: a resume refuses a file with a row of another sweep
    /// (naming what differs) and a file without the column (an older one) that has rows. The
    /// fingerprint is also written next to the file (`FILE.meta.json`, see
    /// [`fingerprint_path`]), for people and tools, and a resume refuses a sidecar that
    /// differs; a missing sidecar is rewritten.
    ///
    /// **Lock.** For its whole life the sweep holds an exclusive lock ([`File::try_lock`]) on
    /// the sidecar, which is written in place and never renamed, so every sweep of one output
    /// path contends for the same lock, and (on Unix) on the CSV file while it appends to it,
    /// so a hard link to the file is locked too. A second sweep of the same output fails at
    /// once with [`MetricsError::OutputLocked`]. (On file systems without locks the sweep runs
    /// unlocked.)
    ///
    /// **Threads.** `options.threads` is bounded by [`sweep_threads`] over the points this call
    /// runs.
    ///
    /// # Errors
    /// [`MetricsError::BadOutput`] for a path that is not a regular file,
    /// [`MetricsError::OutputLocked`] while another sweep writes it,
    /// [`MetricsError::HeaderMismatch`] / [`MetricsError::ResumeMismatch`] if the file holds
    /// another sweep's results, [`MetricsError::UnprovenResults`] for an older file without
    /// fingerprints, [`MetricsError::Io`] or [`MetricsError::Parse`] for unreadable files, and
    /// the errors of [`Sweep::run`].
    pub fn run_to_file(
        &self,
        path: impl AsRef<Path>,
        options: &RunOptions<'_>,
    ) -> Result<FileRun, MetricsError> {
        let path = path.as_ref();
        check_output_path(path)?;
        check_output_path(&fingerprint_path(path))?;
        let mut lock = OutputLock::take(path)?;
        let result = self.run_locked(path, options, &mut lock);
        if result.is_err() {
            lock.abandon();
        }
        result
    }

    fn run_locked(
        &self,
        path: &Path,
        options: &RunOptions<'_>,
        lock: &mut OutputLock,
    ) -> Result<FileRun, MetricsError> {
        // The file's own lock too (before reading it): another path to the same file (a hard
        // link) has another sidecar. Unix only: Windows' locks are mandatory and would refuse
        // this sweep's own reads of the file.
        let mut writer = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io_err(path))?;
        #[cfg(unix)]
        lock_file(&writer, path, path)?;
        let (file, len) = if options.resume {
            let sidecar = lock.read()?;
            self.existing(path, &sidecar)?
        } else {
            (ResultsFile::empty(), 0)
        };
        let fingerprint = self.fingerprint();
        let meta =
            serde_json::to_vec_pretty(&fingerprint).map_err(|e| MetricsError::Serialize {
                message: e.to_string(),
            })?;
        lock.write(&meta)?;
        let cell = fingerprint.cell();
        if !options.resume || file.valid_len < len {
            writer
                .set_len(file.valid_len as u64)
                .map_err(io_err(path))?;
        }
        if file.header.is_empty() {
            writer
                .write_all(&csv_line(&self.file_header())?)
                .and_then(|_| writer.flush())
                .map_err(io_err(path))?;
        }
        let mut rows: BTreeMap<usize, Row> = file
            .rows
            .into_iter()
            .map(|r| (r.row.index, r.row))
            .collect();
        let range = self.range(options);
        let have: HashSet<usize> = rows
            .values()
            .filter(|r| range.contains(&r.index))
            .filter(|r| !(options.retry_failed && r.error.is_some()))
            .map(|r| r.index)
            .collect();
        let total = range.len();
        let reused = have.len();
        let done = AtomicUsize::new(reused);
        let writer = Mutex::new(writer);
        let fresh: Vec<Row> = Self::in_pool(options.threads, total - reused, || {
            range
                .clone()
                .into_par_iter()
                .filter(|i| !have.contains(i))
                .map(|index| {
                    let row = self.run_point(index);
                    let line = file_line(&row, &cell)?;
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
        // The file is replaced below; the sidecar's lock covers the rename.
        drop(writer);
        let ran = fresh.len();
        rows.extend(fresh.into_iter().map(|r| (r.index, r)));
        let sorted: Vec<Row> = rows.into_values().collect();
        let mut bytes = csv_line(&self.file_header())?;
        for r in &sorted {
            bytes.extend(file_line(r, &cell)?);
        }
        write_atomically(path, &bytes)?;
        Ok(FileRun {
            rows: sorted
                .into_iter()
                .filter(|r| range.contains(&r.index))
                .collect(),
            ran,
            reused,
        })
    }
}

/// A row as a line of a file of [`Sweep::run_to_file`]: its cells and the fingerprint cell.
fn file_line(row: &Row, fingerprint: &str) -> Result<Vec<u8>, MetricsError> {
    let mut cells = row.to_cells();
    cells.push(fingerprint.to_owned());
    csv_line(&cells)
}

/// Takes `file`'s exclusive lock without waiting; `path` is the output named in the error,
/// `lock` the file locked.
fn lock_file(file: &File, path: &Path, lock: &Path) -> Result<(), MetricsError> {
    match file.try_lock() {
        Ok(()) => Ok(()),
        Err(TryLockError::WouldBlock) => Err(MetricsError::OutputLocked {
            path: path.to_path_buf(),
            lock: lock.to_path_buf(),
        }),
        // A file system without locks: run unlocked rather than not at all.
        Err(TryLockError::Error(e)) if e.kind() == std::io::ErrorKind::Unsupported => Ok(()),
        Err(TryLockError::Error(e)) => Err(io_err(lock)(e)),
    }
}

/// The sidecar of a running sweep, opened and exclusively locked for the sweep's life (the
/// lock goes with the handle). It is written in place, never renamed, so that every sweep of
/// one output locks the same file.
struct OutputLock {
    path: PathBuf,
    file: File,
    /// This sweep created the sidecar and has not written it yet (it is removed on failure).
    created: bool,
}

impl OutputLock {
    fn take(results: &Path) -> Result<Self, MetricsError> {
        let path = fingerprint_path(results);
        let open = |new: bool| {
            OpenOptions::new()
                .read(true)
                .write(true)
                .create_new(new)
                .open(&path)
        };
        let (file, created) = match open(true) {
            Ok(f) => (f, true),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                (open(false).map_err(io_err(&path))?, false)
            }
            Err(e) => return Err(io_err(&path)(e)),
        };
        lock_file(&file, results, &path)?;
        Ok(Self {
            path,
            file,
            created,
        })
    }

    /// The sidecar's text (empty for a new one).
    fn read(&mut self) -> Result<String, MetricsError> {
        let mut text = String::new();
        self.file
            .rewind()
            .and_then(|_| self.file.read_to_string(&mut text))
            .map_err(io_err(&self.path))?;
        Ok(text)
    }

    /// Replaces the sidecar's contents with `bytes`.
    fn write(&mut self, bytes: &[u8]) -> Result<(), MetricsError> {
        self.created = false;
        self.file
            .set_len(0)
            .and_then(|_| self.file.rewind())
            .and_then(|_| self.file.write_all(bytes))
            .and_then(|_| self.file.sync_data())
            .map_err(io_err(&self.path))
    }

    /// After a failure: removes the sidecar if this sweep created it and wrote nothing to it.
    fn abandon(&mut self) {
        if self.created {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}
