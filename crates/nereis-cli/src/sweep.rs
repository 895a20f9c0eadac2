//! `nereis sweep`: a thin wrapper over the library's sweep engine
//! ([`nereis::metrics::Sweep::run_to_file`]): `--vary KEY=...` becomes a path axis on the
//! scenario's schema (any numeric key, array entries included: `robot.link[0].mass_kg`,
//! `gait.amplitudes_deg[2]`), and append, resume, shards, sorting, the fingerprints, the lock on
//! `--out` and the bound on `--threads` are the library's. Shard `K/N` is `metrics::Shard { k: K, n: N }`, a contiguous block of indices.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use nereis::metrics::{Axis, Grid, MetricsError, Progress, RunOptions, Shard, Sweep};

use crate::CliError;
use crate::scenario::{build_error, cut_message, load};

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
    /// With `--resume`: rerun the points whose rows are errors.
    pub retry_failed: bool,
    /// Worker threads.
    pub threads: Option<usize>,
}

/// Most points of a shard checked one by one before anything runs; past it, each axis value
/// is checked on its own (the others at their first value; for axes with more values than
/// [`MAX_VALUE_CHECKS`] shared between them, the first, the last and evenly spaced values) and a
/// point that still fails gives an error row when it runs.
pub const CHECK_EVERY_POINT_UP_TO: usize = 100_000;

/// The indices of `n` axis values to check when at most `budget` (>= 2) may be: all of them, or
/// the first, the last and evenly spaced ones between.
fn probe_values(n: usize, budget: usize) -> impl Iterator<Item = usize> {
    let k = n.min(budget);
    (0..k).map(move |i| {
        if k == n || k < 2 {
            i
        } else {
            // Spread over 0..=n-1; exact at both ends.
            ((i as u128 * (n as u128 - 1)) / (k as u128 - 1)) as usize
        }
    })
}

/// Past [`CHECK_EVERY_POINT_UP_TO`] points, at most this many axis values are checked before
/// anything runs (each check builds a scenario; 2e6 of them kept a 1e6 x 1e6 grid from starting).
pub const MAX_VALUE_CHECKS: usize = 2_000;

/// Parses one `--vary` argument into an axis named by the key.
fn parse_vary(arg: &str) -> Result<Axis, CliError> {
    let bad = |why: &str| CliError::user(cut_message(&format!("--vary {arg}: {why}")));
    let (key, spec) = arg
        .split_once('=')
        .ok_or_else(|| bad("expected KEY=START:STOP:COUNT or KEY=V1,V2,..."))?;
    let key = key.trim();
    let number = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(&format!("`{}` is not a finite number", s.trim())))
    };
    let axis = if spec.contains(':') {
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
        Axis::linspace(key, number(start)?, number(stop)?, count)
    } else {
        let values = spec.split(',').map(number).collect::<Result<Vec<_>, _>>()?;
        Axis::new(key, values)
    };
    if !axis.is_path() {
        return Err(bad(
            "expected a dotted key of the scenario file, such as gait.amplitude_deg or \
             robot.link[0].mass_kg",
        ));
    }
    Ok(axis)
}

fn parse_shard(spec: &str) -> Result<Shard, CliError> {
    let bad = || {
        CliError::user(cut_message(&format!(
            "--shard {spec}: expected K/N with whole numbers 0 <= K < N (K is 0-based)"
        )))
    };
    let (k, n) = spec.split_once('/').ok_or_else(bad)?;
    let k = k.trim().parse().map_err(|_| bad())?;
    let n = n.trim().parse().map_err(|_| bad())?;
    Shard::new(k, n).map_err(|_| bad())
}

/// `key = value, ...` of grid point `index`.
fn at(sweep: &Sweep, index: usize) -> String {
    sweep
        .grid
        .entries(index)
        .iter()
        .map(|e| format!("{} = {}", e.parameter, e.value.to_cell()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Checks grid point `index` the way `simulate` checks a file.
fn check_point(path: &Path, sweep: &Sweep, index: usize) -> Result<(), CliError> {
    let fail = |m: String| {
        CliError::user(cut_message(&format!(
            "{}: at {}: {m}",
            path.display(),
            at(sweep, index)
        )))
    };
    let s = sweep.scenario(index).map_err(|e| fail(e.to_string()))?;
    s.check().map_err(|e| fail(build_error(&e)))
}

/// Runs `nereis sweep`.
pub fn run(args: &SweepArgs) -> Result<(), CliError> {
    let path = &args.scenario;
    let (_, base) = load(path)?;
    let axes = args
        .vary
        .iter()
        .map(|v| parse_vary(v))
        .collect::<Result<Vec<_>, _>>()?;
    for (i, a) in axes.iter().enumerate() {
        if axes[..i].iter().any(|b| b.parameter == a.parameter) {
            return Err(CliError::user(format!(
                "--vary {}: the key is varied twice",
                cut_message(&a.parameter)
            )));
        }
    }
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    if let Some(0) = args.threads {
        return Err(CliError::user("--threads 0: expected at least 1"));
    }
    if args.retry_failed && !args.resume {
        return Err(CliError::user(
            "--retry-failed: only with --resume (without it every point runs anyway)",
        ));
    }
    let sweep = Sweep::new(base, Grid::new(axes))
        .map_err(|e| CliError::user(cut_message(&format!("{}: --vary: {e}", path.display()))))?;
    let len = sweep.len();
    let range = shard.map_or(0..len, |s| s.range(len));

    // The output and its sidecar: absent or regular files (not a FIFO, a device, a symbolic
    // link or a directory), and not the scenario file (by device and inode: nor a link to it).
    let scenario_input = [("the scenario file", path.as_path())];
    crate::files::check_output("--out", &args.out, &scenario_input)?;
    crate::files::check_output(
        "--out",
        &nereis::metrics::fingerprint_path(&args.out),
        &scenario_input,
    )?;

    // Every point of this shard is checked before anything runs (each axis value on its own
    // for very large shards).
    if range.len() <= CHECK_EVERY_POINT_UP_TO {
        for index in range.clone() {
            check_point(path, &sweep, index)?;
        }
    } else {
        // At most MAX_VALUE_CHECKS values in all, shared by the axes: an axis with more values
        // has its first, its last and evenly spaced ones between checked.
        let per_axis = (MAX_VALUE_CHECKS / sweep.grid.axes.len().max(1)).max(2);
        let mut stride = 1usize;
        let mut probes = Vec::new();
        let mut sampled = false;
        for axis in sweep.grid.axes.iter().rev() {
            let n = axis.values.len();
            sampled |= n > per_axis;
            for j in probe_values(n, per_axis) {
                probes.push(j.saturating_mul(stride));
            }
            stride = stride.saturating_mul(n);
        }
        for index in probes {
            check_point(path, &sweep, index)?;
        }
        eprintln!(
            "nereis: {} points: {} --vary value was checked on its own; a combination that \
             fails gives an error row",
            range.len(),
            if sampled {
                "the first, the last and evenly spaced values of each"
            } else {
                "each"
            }
        );
    }

    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::user(format!("{}: {e}", args.out.display())))?;
    }
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(range.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} points  {elapsed} elapsed, eta {eta}")
    {
        bar.set_style(style);
    }
    if let Some(n) = args.threads {
        // The library bounds the threads by the machine (and the points); say so.
        let machine = nereis::metrics::sweep_threads(n, usize::MAX);
        if machine < n {
            eprintln!(
                "nereis: --threads {n}: this machine runs {machine} at once; using at most \
                 {machine} (and at most one per point)"
            );
        }
    }
    let progress = |p: Progress| bar.set_position(p.done as u64);
    let options = RunOptions {
        threads: args.threads,
        shard,
        progress: Some(&progress),
        resume: args.resume,
        retry_failed: args.retry_failed,
    };
    let done = sweep
        .run_to_file(&args.out, &options)
        .map_err(|e| match e {
            MetricsError::ResumeMismatch { .. }
            | MetricsError::UnprovenResults { .. }
            | MetricsError::OutputLocked { .. }
            | MetricsError::BadOutput { .. } => CliError::user(cut_message(&e.to_string())),
            MetricsError::HeaderMismatch { .. } => CliError::user(cut_message(&format!(
                "{}: cannot resume: its header does not match this sweep's --vary keys ({e}); use \
             another --out file",
                args.out.display()
            ))),
            MetricsError::Parse { .. } => {
                CliError::user(cut_message(&format!("cannot resume: {e}")))
            }
            e => CliError::run(cut_message(&e.to_string())),
        })?;
    bar.finish_and_clear();
    let failed = done.rows.iter().filter(|r| r.error.is_some()).count();
    let unsteady = done
        .rows
        .iter()
        .filter(|r| r.error.is_none() && !r.steady)
        .count();
    let shard_text = shard.map_or(String::new(), |s| format!(" (shard {}/{})", s.k, s.n));
    outln!(
        "{} points{shard_text} of {len}: {} run now, {} from the file; {failed} failed, \
         {unsteady} not steady -> {}",
        range.len(),
        done.ran,
        done.reused,
        args.out.display()
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::probe_values;

    #[test]
    fn probes_are_all_values_or_an_even_spread_with_both_ends() {
        assert_eq!(probe_values(5, 10).collect::<Vec<_>>(), vec![0, 1, 2, 3, 4]);
        let p: Vec<_> = probe_values(1_000_000, 50_000).collect();
        assert_eq!(p.len(), 50_000);
        assert_eq!((p[0], p[p.len() - 1]), (0, 999_999));
        assert!(p.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] <= 21));
        assert_eq!(probe_values(1, 2).collect::<Vec<_>>(), vec![0]);
    }
}
