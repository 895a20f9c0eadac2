//! `nereis identify RUNS.toml`: fit substrate parameters to tracked robot runs
//! (`nereis_optimize::fit_substrate`).
//!
//! RUNS.toml:
//! ```toml
//! residuals = "positions"          # optional: positions (default) or metrics
//! confidence = 0.95                # optional (default 0.95)
//! tolerance = 1e-8                 # optional: error control of the fit's simulations (default 1e-8)
//! skip_cycles = 1                  # metrics only, optional (default 1)
//! metrics = ["stride", "lateral"]  # metrics only, optional: stride, lateral, heading
//! [[fit]]                          # one per fitted key
//! key = "substrate.tangential.mu"
//! initial = 0.8
//! [[run]]                          # one per recorded run (paths relative to RUNS.toml)
//! name = "A20"                     # optional (default: the markers file's name)
//! scenario = "a20.toml"            # the commanded gait, robot and substrate
//! markers = "a20.csv"              # time_s,link,x_m,y_m
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nereis_optimize::{
    FitMetric, FitOptions, FitParameter, FitResiduals, MarkerTracks, MeasuredRun, ResidualSource,
    fit_substrate,
};
use serde::Deserialize;

use crate::CliError;
use crate::keypath::{scenario_at, valid_key};
use crate::scenario::{checked, parse, read_text};

/// The arguments of `nereis identify`.
#[derive(Debug, clap::Args)]
pub struct IdentifyArgs {
    /// The runs file (TOML).
    pub runs: PathBuf,
    /// Print exactly one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write the residual table to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    pub residuals: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunsFile {
    #[serde(default)]
    residuals: FitResiduals,
    #[serde(default)]
    tolerance: Option<f64>,
    #[serde(default = "one")]
    skip_cycles: usize,
    #[serde(default = "ninety_five")]
    confidence: f64,
    #[serde(default)]
    metrics: Option<Vec<FitMetric>>,
    fit: Vec<FitEntry>,
    run: Vec<RunEntry>,
}

fn one() -> usize {
    1
}
fn ninety_five() -> f64 {
    0.95
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FitEntry {
    key: String,
    initial: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunEntry {
    name: Option<String>,
    scenario: PathBuf,
    markers: PathBuf,
}

/// Reads a `time_s,link,x_m,y_m` file into tracks (every link sampled at the same times).
pub fn read_markers(path: &Path) -> Result<MarkerTracks, CliError> {
    let bad = |m: String| CliError::user(format!("{}: {m}", path.display()));
    let mut reader = csv::Reader::from_reader(crate::files::open_input(path)?);
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .map(|s| s.trim().to_owned())
        .collect();
    if header != ["time_s", "link", "x_m", "y_m"] {
        return Err(bad(format!(
            "the header is `{}`; expected time_s,link,x_m,y_m",
            header.join(",")
        )));
    }
    let mut per_link: BTreeMap<usize, Vec<(f64, [f64; 2])>> = BTreeMap::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        let line = i + 2;
        let num = |k: usize| {
            rec.get(k)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    bad(format!(
                        "line {line}: column {} is not a finite number",
                        header[k]
                    ))
                })
        };
        let link = rec
            .get(1)
            .and_then(|s| s.trim().parse::<usize>().ok())
            .ok_or_else(|| bad(format!("line {line}: link must be a whole number >= 0")))?;
        per_link
            .entry(link)
            .or_default()
            .push((num(0)?, [num(2)?, num(3)?]));
    }
    let mut links = Vec::new();
    let mut xy = Vec::new();
    let mut times: Option<Vec<f64>> = None;
    for (link, mut samples) in per_link {
        samples.sort_by(|a, b| a.0.total_cmp(&b.0));
        let t: Vec<f64> = samples.iter().map(|s| s.0).collect();
        match &times {
            None => times = Some(t),
            Some(t0) if *t0 == t => {}
            Some(_) => {
                return Err(bad(format!(
                    "link {link} is sampled at other times than the first link: every marker \
                     needs a row at every time"
                )));
            }
        }
        links.push(link);
        xy.push(samples.iter().map(|s| s.1).collect());
    }
    let tracks = MarkerTracks {
        links,
        times: times.unwrap_or_default(),
        xy,
    };
    tracks.validate().map_err(|e| bad(e.to_string()))?;
    Ok(tracks)
}

/// Runs `nereis identify`.
pub fn run(args: &IdentifyArgs) -> Result<(), CliError> {
    let path = &args.runs;
    // `--residuals` may be none of the files read (checked before each is read, and again
    // when the table is renamed into place).
    let mut inputs: Vec<(&str, PathBuf)> = vec![("the identify file", path.clone())];
    let check_residuals = |inputs: &[(&str, PathBuf)]| match &args.residuals {
        Some(out) => {
            let list: Vec<crate::files::Input<'_>> =
                inputs.iter().map(|(w, p)| (*w, p.as_path())).collect();
            crate::files::check_output("--residuals", out, &list)
        }
        None => Ok(()),
    };
    check_residuals(&inputs)?;
    let text = read_text(path)?;
    let file: RunsFile = parse(path, &text)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    if file.fit.is_empty() || file.run.is_empty() {
        return Err(CliError::user(format!(
            "{}: give at least one [[fit]] and one [[run]]",
            path.display()
        )));
    }
    for f in &file.fit {
        if !valid_key(&f.key) {
            return Err(CliError::user(format!(
                "{}: fit key `{}` is not a dotted key of a scenario file",
                path.display(),
                f.key
            )));
        }
    }
    let keys: Vec<String> = file.fit.iter().map(|f| f.key.clone()).collect();
    let x0: Vec<f64> = file.fit.iter().map(|f| f.initial).collect();
    let mut bases = Vec::new();
    let mut runs = Vec::new();
    for r in &file.run {
        let scenario_path = dir.join(&r.scenario);
        let markers = dir.join(&r.markers);
        inputs.push(("the scenario file", scenario_path.clone()));
        inputs.push(("the marker file", markers.clone()));
        check_residuals(&inputs)?;
        let parsed =
            crate::scenario::ScenarioFile::parse(&scenario_path, &read_text(&scenario_path)?)?;
        let base = checked(&scenario_path, &parsed)?;
        scenario_at(&base, &keys, &x0).map_err(|m| {
            CliError::user(format!(
                "{}: the fit keys at their initial values: {m}",
                scenario_path.display()
            ))
        })?;
        bases.push(base);
        runs.push(MeasuredRun {
            name: r
                .name
                .clone()
                .unwrap_or_else(|| r.markers.display().to_string()),
            tracks: read_markers(&markers)?,
        });
    }
    let defaults = FitOptions::default();
    let options = FitOptions {
        residuals: file.residuals,
        tolerance: file.tolerance.or(defaults.tolerance),
        skip_cycles: file.skip_cycles,
        confidence: file.confidence,
        metrics: file
            .metrics
            .clone()
            .unwrap_or_else(|| defaults.metrics.clone()),
        ..defaults
    };
    let params: Vec<FitParameter> = file
        .fit
        .iter()
        .map(|f| FitParameter {
            name: f.key.clone(),
            initial: f.initial,
        })
        .collect();
    let result = fit_substrate(
        &runs,
        &params,
        |x: &[f64], r: usize| scenario_at(&bases[r], &keys, x),
        &options,
    )
    .map_err(|e| match e {
        nereis_optimize::OptimizeError::Fit(_) | nereis_optimize::OptimizeError::Simulation(_) => {
            CliError::run(format!("{}: {e}", path.display()))
        }
        other => CliError::user(format!("{}: {other}", path.display())),
    })?;
    if let Some(out) = &args.residuals {
        let list: Vec<crate::files::Input<'_>> =
            inputs.iter().map(|(w, p)| (*w, p.as_path())).collect();
        let mut table = crate::files::Replacement::create("--residuals", out, &list)?;
        std::io::Write::write_all(table.file(), result.residual_csv().as_bytes())
            .map_err(|e| CliError::run(format!("{}: cannot write: {e}", out.display())))?;
        table.commit()?;
    }
    if args.json {
        let params: Vec<serde_json::Value> = (0..keys.len())
            .map(|i| {
                serde_json::json!({
                    "key": keys[i],
                    "estimate": result.estimate[i],
                    "std_error": result.std_error[i],
                    "ci_low": result.ci_low[i],
                    "ci_high": result.ci_high[i],
                })
            })
            .collect();
        let residuals: Vec<serde_json::Value> = result
            .residuals
            .iter()
            .map(|r| match r.source {
                ResidualSource::Position {
                    link,
                    time_s,
                    coordinate,
                } => serde_json::json!({
                    "run": r.run, "link": link, "time_s": time_s,
                    "coordinate": coordinate.name(),
                    "measured": r.measured, "fitted": r.fitted, "residual": r.residual(),
                }),
                ResidualSource::Metric { cycle, metric } => serde_json::json!({
                    "run": r.run, "cycle": cycle, "metric": metric.name(),
                    "measured": r.measured, "fitted": r.fitted, "residual": r.residual(),
                }),
            })
            .collect();
        let frames: Vec<serde_json::Value> = result
            .frames
            .iter()
            .zip(&runs)
            .map(|(f, run)| {
                serde_json::json!({
                    "run": run.name, "angle_rad": f.angle_rad, "x_m": f.x_m, "y_m": f.y_m,
                })
            })
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "parameters": params,
                "residual_kind": result.kind.name(),
                "confidence": result.confidence,
                "rss": result.rss,
                "dof": result.dof,
                "noise_m": result.noise_m,
                "simulations": result.simulations,
                "steps": result.steps,
                "newton_iterations": result.newton_iterations,
                "frames": frames,
                "residuals": residuals,
            })
        )?;
    } else {
        outln!(
            "{}: {} runs, {} {} residuals, {:.0} % intervals (t = {:.4}, {} dof), noise {:.3e} m",
            path.display(),
            runs.len(),
            result.residuals.len(),
            result.kind.name(),
            100.0 * result.confidence,
            result.t_quantile,
            result.dof,
            result.noise_m
        )?;
        for (i, key) in keys.iter().enumerate() {
            outln!(
                "  {:<28} {:.6} +- {:.6}  [{:.6}, {:.6}]",
                key,
                result.estimate[i],
                result.std_error[i],
                result.ci_low[i],
                result.ci_high[i]
            )?;
        }
        for (f, run) in result.frames.iter().zip(&runs) {
            outln!(
                "  camera frame of {}: angle {:.6} rad, shift ({:.6}, {:.6}) m",
                run.name,
                f.angle_rad,
                f.x_m,
                f.y_m
            )?;
        }
        match result.kind {
            FitResiduals::Metrics => {
                outln!("  run,cycle,metric,measured_m,fitted_m,residual_m")?;
                for r in &result.residuals {
                    if let ResidualSource::Metric { cycle, metric } = r.source {
                        outln!(
                            "  {},{},{},{:.6e},{:.6e},{:.3e}",
                            r.run,
                            cycle,
                            metric.name(),
                            r.measured,
                            r.fitted,
                            r.residual()
                        )?;
                    }
                }
            }
            FitResiduals::Positions if args.residuals.is_none() => {
                outln!("  (--residuals FILE.csv writes the residual table: one row per residual)")?;
            }
            FitResiduals::Positions => {}
        }
    }
    Ok(())
}
