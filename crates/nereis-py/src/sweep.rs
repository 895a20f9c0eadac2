//! `nereis.sweep`: a grid over a scenario, run in parallel with the GIL released.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

use nereis::metrics::{Axis, AxisValue, Grid, Row, RowMetrics, Sweep, sweep_threads};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use rayon::prelude::*;

use crate::convert::{from_py, to_py, value_error};
use crate::interrupt::POLL;
use crate::scenario::PyScenario;

/// The friction-ratio axis: not one field of the scenario, so a closure axis
/// ([`nereis::metrics::Substrate::set_ratio`]: the smaller coefficient is kept).
pub const RATIO_AXIS: &str = "law.ratio";

/// One axis from a name and its values: a float64 array (or anything numpy turns into one),
/// else a list of names or tables through serde. A name is a dotted key of the scenario
/// (`gait.amplitude_deg`, `substrate.tangential.c`, `robot.link[0].mass_kg`, ...) or
/// [`RATIO_AXIS`].
fn axis(parameter: String, values: &Bound<'_, PyAny>) -> PyResult<Axis> {
    // A numpy array of integers or other floats is taken as float64 (`np.arange(5, 12, 2)`).
    let numeric = values
        .getattr("dtype")
        .and_then(|d| d.getattr("kind"))
        .and_then(|k| k.extract::<String>())
        .is_ok_and(|k| matches!(k.as_str(), "b" | "i" | "u" | "f"));
    let values = if numeric {
        &values.call_method1("astype", ("float64",))?
    } else {
        values
    };
    let numbers = values
        .extract::<PyReadonlyArray1<'_, f64>>()
        .ok()
        .map(|a| a.as_array().to_vec());
    if parameter == RATIO_AXIS {
        let Some(numbers) = numbers else {
            return Err(value_error(format!(
                "sweep axis {RATIO_AXIS}: expected numbers (ratios c_T / c_N or mu_T / mu_N > 0)"
            )));
        };
        return Ok(Axis::closure(parameter, numbers, |s, r| {
            s.substrate.set_ratio(r)
        }));
    }
    if let Some(numbers) = numbers {
        return Ok(Axis::new(parameter, numbers));
    }
    let values: Vec<AxisValue> = from_py(values, &format!("sweep axis {parameter}"))?;
    Ok(Axis::values(parameter, values))
}

/// Runs the points of `sweep` on `threads` workers (rayon's pool by default); `None` for a
/// point skipped after `cancel` was set.
fn run_points(
    sweep: &Sweep,
    threads: Option<usize>,
    cancel: &AtomicBool,
    done: &AtomicUsize,
) -> Result<Vec<Option<Row>>, String> {
    let work = || {
        (0..sweep.len())
            .into_par_iter()
            .map(|i| {
                if cancel.load(Ordering::Relaxed) {
                    return None;
                }
                let row = sweep.run_point(i);
                done.fetch_add(1, Ordering::Relaxed);
                Some(row)
            })
            .collect()
    };
    match threads {
        None => Ok(work()),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|pool| pool.install(work))
            .map_err(|e| e.to_string()),
    }
}

/// Runs a grid of variations of `scenario` in parallel, each point to its steady state, and
/// returns its results as a dict of numpy columns named like the sweep CSV's (`index`, one
/// column per axis, `links`, `law`, `ratio`, `gait`, `amplitude_deg`, `frequency_hz`,
/// `phase_lag_rad`, `offset_deg`, `model`, `steady`, `cycles`, `stride_m`,
/// `stride_body_lengths`, `velocity_m_per_s`, `velocity_m_per_h`, `power_w`, `efficiency`,
/// `head_force_n`, `heading_change_deg`, `lateral_m`, `error`); `pandas.DataFrame(result)`
/// takes it as it is.
///
/// `axes` maps a parameter to its values: a dotted key of the scenario, as `nereis sweep
/// --vary` takes (`gait.amplitude_deg`, `gait.frequency_hz`, `substrate.tangential.c`,
/// `robot.links`, `robot.link[0].mass_kg`, `gait.kind`, `simulation.model`, ...), or
/// `law.ratio` (the friction ratio `c_T / c_N` or `mu_T / mu_N`, keeping the smaller
/// coefficient). Values are an array of numbers, or a list of names or tables. Points are numbered row-major (the last axis fastest). Numbers are
/// float64 (NaN where a point failed or a law has no ratio), `index`, `links` and `cycles`
/// int64, `steady` bool, names objects (`error` is None where the point ran). The first point
/// is checked before anything runs (a misspelt key raises `ValueError`); a later point that
/// fails gives a row with its `error` and NaN metrics.
///
/// The points run in Rust on `threads` workers (default: one per core; a larger number is
/// bounded by the cores the process may use and by the number of points) with the GIL released.
/// `progress(done, total)` is called from the calling thread each time `every` more points
/// have finished (and at the end). Ctrl-C (KeyboardInterrupt) stops the sweep: points already
/// running finish, no new one starts, and the exception propagates; so does an exception raised
/// by `progress`.
#[pyfunction]
#[pyo3(signature = (scenario, axes, *, threads = None, progress = None, every = 1))]
pub fn sweep<'py>(
    py: Python<'py>,
    scenario: &PyScenario,
    axes: &Bound<'py, PyDict>,
    threads: Option<usize>,
    progress: Option<Bound<'py, PyAny>>,
    every: usize,
) -> PyResult<Bound<'py, PyDict>> {
    if threads == Some(0) {
        return Err(value_error("threads = 0: expected at least 1 (or None)"));
    }
    if every == 0 {
        return Err(value_error("every = 0: expected at least 1"));
    }
    let mut grid = Vec::with_capacity(axes.len());
    for (name, values) in axes.iter() {
        let name: String = name
            .extract()
            .map_err(|_| value_error("sweep axes: keys must be parameter names (str)"))?;
        grid.push(axis(name, &values)?);
    }
    let sweep = Sweep::new(scenario.inner.clone(), Grid::new(grid)).map_err(value_error)?;
    let total = sweep.len();
    // The first point up front: a misspelt key or a value of the wrong kind fails here, as a
    // `ValueError`, instead of giving an error row at every point.
    if total > 0 {
        sweep.scenario(0).map_err(|e| {
            value_error(format!(
                "sweep: at the first point ({}): {e}",
                sweep
                    .grid
                    .entries(0)
                    .iter()
                    .map(|a| format!("{} = {}", a.parameter, a.value.to_cell()))
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
    }
    let threads = threads.map(|n| sweep_threads(n, total));
    let cancel = AtomicBool::new(false);
    let done = AtomicUsize::new(0);
    let rows = std::thread::scope(|s| -> PyResult<Vec<Row>> {
        let (tx, mut rx) = mpsc::channel();
        let (sweep, cancel, done) = (&sweep, &cancel, &done);
        s.spawn(move || {
            let _ = tx.send(run_points(sweep, threads, cancel, done));
        });
        let mut reported = 0;
        let mut failure: Option<PyErr> = None;
        let result = loop {
            // The receiver is Send but not Sync: move it through the GIL-free section.
            let (got, back) = py.detach(move || (rx.recv_timeout(POLL), rx));
            rx = back;
            if failure.is_none() {
                let mut check = || -> PyResult<()> {
                    py.check_signals()?;
                    let now = done.load(Ordering::Relaxed);
                    if let Some(cb) = &progress
                        && (now / every > reported / every || (now == total && reported < total))
                    {
                        reported = now;
                        cb.call1((now, total))?;
                    }
                    Ok(())
                };
                if let Err(e) = check() {
                    cancel.store(true, Ordering::Relaxed);
                    failure = Some(e);
                }
            }
            match got {
                Ok(r) => break r,
                Err(mpsc::RecvTimeoutError::Timeout) => continue,
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    break Err("the sweep's worker thread stopped".to_owned());
                }
            }
        };
        if let Some(e) = failure {
            return Err(e);
        }
        let rows = result.map_err(value_error)?;
        Ok(rows.into_iter().flatten().collect())
    })?;
    columns(py, &sweep, &rows)
}

fn floats<'py>(py: Python<'py>, rows: &[Row], f: impl Fn(&Row) -> f64) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, rows.iter().map(f).collect()).into_any()
}

fn ints<'py>(py: Python<'py>, rows: &[Row], f: impl Fn(&Row) -> usize) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, rows.iter().map(|r| f(r) as i64).collect()).into_any()
}

fn objects<'py>(py: Python<'py>, items: Vec<Bound<'py, PyAny>>) -> Bound<'py, PyAny> {
    PyArray1::from_vec(py, items.into_iter().map(Bound::unbind).collect()).into_any()
}

fn strings<'py>(
    py: Python<'py>,
    rows: &[Row],
    f: impl Fn(&Row) -> Option<&str>,
) -> PyResult<Bound<'py, PyAny>> {
    let items = rows
        .iter()
        .map(|r| match f(r) {
            Some(s) => PyString::new(py, s).into_any(),
            None => py.None().into_bound(py),
        })
        .collect();
    Ok(objects(py, items))
}

fn metric<'py>(py: Python<'py>, rows: &[Row], f: impl Fn(&RowMetrics) -> f64) -> Bound<'py, PyAny> {
    floats(py, rows, |r| r.metrics.as_ref().map_or(f64::NAN, &f))
}

/// The rows as numpy columns in the order of the sweep CSV's header.
fn columns<'py>(py: Python<'py>, sweep: &Sweep, rows: &[Row]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let header = sweep.header();
    d.set_item(&header[0], ints(py, rows, |r| r.index))?;
    for (a, axis) in sweep.grid.axes.iter().enumerate() {
        let numeric = axis
            .values
            .iter()
            .all(|v| matches!(v, AxisValue::Number(_)));
        let column = if numeric {
            floats(py, rows, |r| match r.axes[a].value {
                AxisValue::Number(x) => x,
                _ => f64::NAN,
            })
        } else {
            let items = rows
                .iter()
                .map(|r| to_py(py, &r.axes[a].value))
                .collect::<PyResult<Vec<_>>>()?;
            objects(py, items)
        };
        d.set_item(&axis.parameter, column)?;
    }
    d.set_item("links", ints(py, rows, |r| r.links))?;
    d.set_item("law", strings(py, rows, |r| Some(&r.law))?)?;
    d.set_item("ratio", floats(py, rows, |r| r.ratio.unwrap_or(f64::NAN)))?;
    d.set_item("gait", strings(py, rows, |r| Some(&r.gait))?)?;
    d.set_item("amplitude_deg", floats(py, rows, |r| r.amplitude_deg))?;
    d.set_item("frequency_hz", floats(py, rows, |r| r.frequency_hz))?;
    d.set_item("phase_lag_rad", floats(py, rows, |r| r.phase_lag_rad))?;
    d.set_item("offset_deg", floats(py, rows, |r| r.offset_deg))?;
    d.set_item("model", strings(py, rows, |r| Some(&r.model))?)?;
    let steady: Vec<bool> = rows.iter().map(|r| r.steady).collect();
    d.set_item("steady", PyArray1::from_vec(py, steady))?;
    d.set_item("cycles", ints(py, rows, |r| r.cycles))?;
    d.set_item("stride_m", metric(py, rows, |m| m.stride_m))?;
    d.set_item(
        "stride_body_lengths",
        metric(py, rows, |m| m.stride_body_lengths),
    )?;
    d.set_item("velocity_m_per_s", metric(py, rows, |m| m.velocity_m_per_s))?;
    d.set_item("velocity_m_per_h", metric(py, rows, |m| m.velocity_m_per_h))?;
    d.set_item("power_w", metric(py, rows, |m| m.power_w))?;
    d.set_item("efficiency", metric(py, rows, |m| m.efficiency))?;
    d.set_item("head_force_n", metric(py, rows, |m| m.head_force_n))?;
    d.set_item(
        "heading_change_deg",
        metric(py, rows, |m| m.heading_change_deg),
    )?;
    d.set_item("lateral_m", metric(py, rows, |m| m.lateral_m))?;
    d.set_item("error", strings(py, rows, |r| r.error.as_deref())?)?;
    // The CSV header is the contract: a column added to the library's rows shows up here as a
    // mismatch in the tests rather than silently missing.
    debug_assert_eq!(d.len(), header.len());
    Ok(d)
}
