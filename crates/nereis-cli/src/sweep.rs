//! `nereis sweep`: a grid over numeric keys of a scenario file, in parallel, resumable and
//! shardable.
//!
//! Any numeric key of the file can be varied (`gait.amplitude_deg`,
//! `substrate.tangential.c`, `robot.links`, ...), so the grid is applied to the file's TOML
//! table, not to `metrics::Scenario` (whose sweep parameters cover the scenario struct's fields
//! but not the per-direction laws of a custom substrate). Each grid point is the file with its
//! keys overridden, checked and converted like `simulate` does; the rows, their CSV layout
//! (`metrics::csv_header` with the `--vary` keys as the axis columns) and the reading back
//! (`metrics::read_results`) are the metrics crate's, and the file behaves like
//! `metrics::Sweep::run_to_file`: rows appended and flushed as they finish (completion order),
//! a killed run's partial last line dropped on `--resume`, the file rewritten sorted at the end;
//! shard `K/N` is `metrics::Shard { k: K, n: N }`, a contiguous block of indices.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::{ProgressBar, ProgressStyle};
use nereis::metrics::{
    Axis, AxisEntry, AxisValue, Grid, Row, Scenario, Shard, csv_header, read_results, write_csv,
};
use serde::Deserialize;

use crate::CliError;
use crate::scenario::{ScenarioFile, read_table};

/// The arguments of `nereis sweep`.
pub struct SweepArgs {
    /// The base scenario file.
    pub scenario: PathBuf,
    /// `KEY=START:STOP:COUNT` or `KEY=V1,V2,...`, outermost first.
    pub vary: Vec<String>,
    /// The results file.
    pub out: PathBuf,
    /// `K/N`.
    pub shard: Option<String>,
    /// Keep the rows already in `out`.
    pub resume: bool,
    /// Worker threads.
    pub threads: Option<usize>,
}

/// Keys that take whole numbers.
const WHOLE_KEYS: [&str; 4] = [
    "robot.links",
    "simulation.max_cycles",
    "simulation.min_cycles",
    "simulation.steps_per_cycle",
];

/// Parses one `--vary` argument into an axis named by the key.
fn parse_vary(arg: &str) -> Result<Axis, CliError> {
    let bad = |why: &str| CliError::user(format!("--vary {arg}: {why}"));
    let (key, spec) = arg
        .split_once('=')
        .ok_or_else(|| bad("expected KEY=START:STOP:COUNT or KEY=V1,V2,..."))?;
    let key = key.trim();
    let valid_key = !key.is_empty()
        && key.split('.').all(|part| {
            !part.is_empty()
                && part
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        });
    if !valid_key {
        return Err(bad(
            "expected a dotted key of the scenario file, such as gait.amplitude_deg",
        ));
    }
    let number = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(&format!("`{}` is not a finite number", s.trim())))
    };
    if spec.contains(':') {
        let parts: Vec<&str> = spec.split(':').collect();
        let [start, stop, count] = parts[..] else {
            return Err(bad("expected START:STOP:COUNT"));
        };
        let count: usize = count
            .trim()
            .parse()
            .ok()
            .filter(|n| (1..=1_000_000).contains(n))
            .ok_or_else(|| bad("COUNT must be a whole number from 1 to 1000000"))?;
        Ok(Axis::linspace(key, number(start)?, number(stop)?, count))
    } else {
        let values = spec.split(',').map(number).collect::<Result<Vec<_>, _>>()?;
        Ok(Axis::new(key, values))
    }
}

/// Sets the dotted `key` of `table` to `x` (creating missing tables). A whole number is stored
/// as a TOML integer (which serde also reads into floating-point fields).
fn set_key(table: &mut toml::Table, key: &str, x: f64) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    let (leaf, path) = parts.split_last().ok_or("empty key")?;
    let mut t = table;
    for (depth, part) in path.iter().enumerate() {
        let entry = t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match entry {
            toml::Value::Table(inner) => inner,
            _ => {
                return Err(format!(
                    "`{}` is not a table, so it has no key `{leaf}`",
                    parts[..=depth].join(".")
                ));
            }
        };
    }
    match t.get(*leaf) {
        None | Some(toml::Value::Integer(_) | toml::Value::Float(_)) => {}
        Some(other) => {
            return Err(format!(
                "the file gives it a {}, not a number",
                other.type_str()
            ));
        }
    }
    let whole = x.fract() == 0.0 && x.abs() < 9.0e15;
    let value = if whole {
        toml::Value::Integer(x as i64)
    } else if WHOLE_KEYS.contains(&key) {
        return Err(format!("{x} is not a whole number"));
    } else {
        toml::Value::Float(x)
    };
    t.insert(leaf.to_string(), value);
    // The two spellings of the phase lag are exclusive: a varied number replaces the text.
    if key == "gait.phase_lag_rad" {
        t.remove("phase_lag");
    }
    Ok(())
}

/// The scenario at one grid point: the file with the point's keys set, checked and built.
fn point_scenario(
    path: &Path,
    base: &toml::Table,
    point: &[(&str, f64)],
) -> Result<Scenario, CliError> {
    let at = || {
        point
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut table = base.clone();
    for (key, x) in point {
        set_key(&mut table, key, *x)
            .map_err(|m| CliError::user(format!("{}: --vary {key}: {m}", path.display())))?;
    }
    let file = ScenarioFile::deserialize(toml::Value::Table(table)).map_err(|e| {
        CliError::user(format!(
            "{}: at {}: {}",
            path.display(),
            at(),
            e.message().trim().replace('\n', " ")
        ))
    })?;
    let scenario = file
        .to_scenario()
        .map_err(|m| CliError::user(format!("{}: at {}: {m}", path.display(), at())))?;
    scenario.build().map_err(|e| {
        CliError::user(format!(
            "{}: at {}: {}",
            path.display(),
            at(),
            crate::scenario::build_error(&e)
        ))
    })?;
    Ok(scenario)
}

/// Runs one point into a metrics [`Row`] (failures become the row's `error`, as in
/// `metrics::Sweep`).
fn run_point(index: usize, axes: Vec<AxisEntry>, s: &Scenario) -> Row {
    Row::from_run(index, axes, s, s.run())
}

fn csv_line(cells: &[String]) -> Result<Vec<u8>, String> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    w.write_record(cells).map_err(|e| e.to_string())?;
    w.into_inner().map_err(|e| e.to_string())
}

fn parse_shard(spec: &str) -> Result<Shard, CliError> {
    let bad = || {
        CliError::user(format!(
            "--shard {spec}: expected K/N with whole numbers 0 <= K < N (K is 0-based)"
        ))
    };
    let (k, n) = spec.split_once('/').ok_or_else(bad)?;
    let k = k.trim().parse().map_err(|_| bad())?;
    let n = n.trim().parse().map_err(|_| bad())?;
    Shard::new(k, n).map_err(|_| bad())
}

/// The rows already in `out` (for `--resume`) after checking they belong to this grid, and the
/// file cut back to its last complete line and opened for appending (header written if new).
fn open_results(out: &Path, grid: &Grid, resume: bool) -> Result<(Vec<Row>, File), CliError> {
    let header = csv_header(grid.axes.iter().map(|a| a.parameter.as_str()));
    let header_line = csv_line(&header).map_err(CliError::run)?;
    let io = |e: std::io::Error| CliError::user(format!("{}: {e}", out.display()));
    let text = if resume {
        match std::fs::read_to_string(out) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(io(e)),
        }
    } else {
        String::new()
    };
    let valid_len = text.rfind('\n').map_or(0, |i| i + 1);
    let mut rows = Vec::new();
    if valid_len > 0 {
        let found = text.lines().next().unwrap_or_default();
        let expected = String::from_utf8_lossy(&header_line).trim_end().to_owned();
        if found != expected {
            return Err(CliError::user(format!(
                "{}: cannot resume: its header does not match this sweep's --vary keys \
                 (expected `{expected}`, found `{found}`); use another --out file",
                out.display()
            )));
        }
        rows = read_results(out).map_err(|e| CliError::user(format!("cannot resume: {e}")))?;
        for row in &rows {
            let point = grid.point(row.index);
            let same = point.as_ref().is_some_and(|p| {
                p.len() == row.axes.len() && p.iter().zip(&row.axes).all(|(v, a)| **v == a.value)
            });
            if !same {
                return Err(CliError::user(format!(
                    "{}: cannot resume: row {} does not match this sweep's grid (were the \
                     --vary ranges changed?); use another --out file",
                    out.display(),
                    row.index
                )));
            }
        }
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let mut file = OpenOptions::new()
        .create(true)
        .write(true)
        .truncate(false)
        .open(out)
        .map_err(io)?;
    file.set_len(valid_len as u64).map_err(io)?;
    drop(file);
    file = OpenOptions::new().append(true).open(out).map_err(io)?;
    if valid_len == 0 {
        file.write_all(&header_line)
            .and_then(|_| file.flush())
            .map_err(io)?;
    }
    Ok((rows, file))
}

/// Runs `nereis sweep`.
pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    let path = &args.scenario;
    let (_, base) = read_table(path)?;
    let axes = args
        .vary
        .iter()
        .map(|v| parse_vary(v))
        .collect::<Result<Vec<_>, _>>()?;
    for (i, a) in axes.iter().enumerate() {
        if axes[..i].iter().any(|b| b.parameter == a.parameter) {
            return Err(CliError::user(format!(
                "--vary {}: the key is varied twice",
                a.parameter
            )));
        }
    }
    let grid = Grid::new(axes);
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let range = shard.map_or(0..grid.len(), |s| s.range(grid.len()));
    if let Some(0) = args.threads {
        return Err(CliError::user("--threads 0: expected at least 1"));
    }

    // Every point of this shard is checked before anything runs.
    let numbers = |index: usize| -> Vec<(&str, f64)> {
        grid.point(index)
            .unwrap_or_default()
            .into_iter()
            .zip(&grid.axes)
            .map(|(v, a)| {
                let x = match v {
                    AxisValue::Number(x) => *x,
                    _ => f64::NAN,
                };
                (a.parameter.as_str(), x)
            })
            .collect()
    };
    let mut scenarios = BTreeMap::new();
    for index in range.clone() {
        scenarios.insert(index, point_scenario(path, &base, &numbers(index))?);
    }

    let (existing, file) = open_results(&args.out, &grid, args.resume)?;
    let have: std::collections::BTreeSet<usize> = existing.iter().map(|r| r.index).collect();
    let missing: Vec<usize> = range.clone().filter(|i| !have.contains(i)).collect();
    let total = range.len();

    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(total as u64)
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} points  {elapsed} elapsed, eta {eta}")
    {
        bar.set_style(style);
    }
    bar.set_position((total - missing.len()) as u64);

    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, missing.len().max(1));
    let next = AtomicUsize::new(0);
    let writer = Mutex::new(file);
    let fresh = Mutex::new(Vec::with_capacity(missing.len()));
    let write_error = Mutex::new(None::<String>);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&index) = missing.get(k) else { break };
                    if write_error.lock().is_ok_and(|e| e.is_some()) {
                        break;
                    }
                    let entries = grid
                        .point(index)
                        .unwrap_or_default()
                        .into_iter()
                        .zip(&grid.axes)
                        .map(|(v, a)| AxisEntry {
                            parameter: a.parameter.clone(),
                            value: v.clone(),
                        })
                        .collect();
                    let row = run_point(index, entries, &scenarios[&index]);
                    let written = csv_line(&row.to_cells()).and_then(|line| {
                        let mut w = writer.lock().unwrap_or_else(|p| p.into_inner());
                        w.write_all(&line)
                            .and_then(|_| w.flush())
                            .map_err(|e| e.to_string())
                    });
                    if let Err(e) = written {
                        *write_error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                        break;
                    }
                    bar.inc(1);
                    fresh.lock().unwrap_or_else(|p| p.into_inner()).push(row);
                }
            });
        }
    });
    bar.finish_and_clear();
    if let Some(e) = write_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(CliError::run(format!("{}: {e}", args.out.display())));
    }
    let fresh = fresh.into_inner().unwrap_or_else(|p| p.into_inner());
    let ran = fresh.len();
    drop(writer);

    // Rewrite the file sorted by index (atomically, through a temporary file).
    let mut rows: BTreeMap<usize, Row> = existing.into_iter().map(|r| (r.index, r)).collect();
    rows.extend(fresh.into_iter().map(|r| (r.index, r)));
    let rows: Vec<Row> = rows.into_values().collect();
    let tmp = args.out.with_extension("csv.tmp");
    let fail = |e: &dyn std::fmt::Display| {
        CliError::run(format!("{}: cannot write: {e}", args.out.display()))
    };
    {
        let f = File::create(&tmp).map_err(|e| fail(&e))?;
        write_csv(&grid, &rows, BufWriter::new(f)).map_err(|e| fail(&e))?;
    }
    std::fs::rename(&tmp, &args.out).map_err(|e| fail(&e))?;

    let in_shard = |r: &&Row| range.contains(&r.index);
    let failed = rows
        .iter()
        .filter(in_shard)
        .filter(|r| r.error.is_some())
        .count();
    let unsteady = rows
        .iter()
        .filter(in_shard)
        .filter(|r| r.error.is_none() && !r.steady)
        .count();
    let shard_text = shard.map_or(String::new(), |s| format!(" (shard {}/{})", s.k, s.n));
    println!(
        "{total} points{shard_text} of {}: {ran} run now, {} from the file; {failed} failed, \
         {unsteady} not steady -> {}",
        grid.len(),
        total - missing.len(),
        args.out.display()
    );
    Ok(())
}
