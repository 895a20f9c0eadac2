//! `nereis optimize`: the best gait within a box of scenario keys (`nereis_optimize`).

use std::path::{Path, PathBuf};

use nereis_optimize::{Constraint, Direction, Objective, Parameter, SearchOptions, optimize};

use crate::CliError;
use crate::keypath::{scenario_at, valid_key};
use crate::scenario::checked;

/// The arguments of `nereis optimize`.
#[derive(Debug, clap::Args)]
pub struct OptimizeArgs {
    /// The base scenario file (TOML).
    pub scenario: PathBuf,
    /// speed (maximise the velocity f S_L along --direction), efficiency (maximise k S_L / P
    /// along it) or cost-of-transport (minimise P / (M g |v|) of gaits moving along it).
    #[arg(long)]
    pub objective: String,
    /// with-wave (polychaete-like, S_L > 0; the default) or against-wave (eel-like, S_L < 0):
    /// the way the robot should travel relative to its body wave. A gait moving the other way
    /// counts as negative speed and efficiency, and has no cost of transport.
    #[arg(
        long,
        value_name = "with-wave|against-wave",
        default_value = "with-wave"
    )]
    pub direction: String,
    /// KEY=MIN:MAX, a numeric key of the file and its bounds (repeat for more keys).
    #[arg(long = "vary", value_name = "KEY=MIN:MAX", required = true)]
    pub vary: Vec<String>,
    /// METRIC<=VALUE or METRIC>=VALUE on a reported metric (repeatable).
    #[arg(long = "constraint", value_name = "METRIC<=VALUE")]
    pub constraint: Vec<String>,
    /// Seed of the search (default 0).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Most simulations to run (default 160).
    #[arg(long, default_value_t = 160)]
    pub evaluations: usize,
    /// Print exactly one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write every evaluation to this CSV file as it finishes.
    #[arg(long, value_name = "FILE.csv")]
    pub history: Option<PathBuf>,
    /// Keep the evaluations already in the history file (retrace, simulate only new points).
    #[arg(long, requires = "history")]
    pub resume: bool,
}

fn parse_vary(arg: &str) -> Result<Parameter, CliError> {
    let bad = |why: &str| CliError::user(format!("--vary {arg}: {why}"));
    let (key, spec) = arg
        .split_once('=')
        .ok_or_else(|| bad("expected KEY=MIN:MAX"))?;
    let key = key.trim();
    if !valid_key(key) {
        return Err(bad(
            "expected a dotted key of the scenario file, such as gait.amplitude_deg",
        ));
    }
    let (lo, hi) = spec
        .split_once(':')
        .ok_or_else(|| bad("expected KEY=MIN:MAX"))?;
    let number = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(&format!("`{}` is not a finite number", s.trim())))
    };
    let p = Parameter::new(key, number(lo)?, number(hi)?);
    p.validate().map_err(|e| bad(&e.to_string()))?;
    Ok(p)
}

/// Runs `nereis optimize`.
pub fn run(args: &OptimizeArgs) -> Result<(), CliError> {
    let path: &Path = &args.scenario;
    let objective = Objective::from_name(&args.objective)
        .map_err(|e| CliError::user(format!("--objective: {e}")))?;
    let direction = Direction::from_name(&args.direction)
        .map_err(|e| CliError::user(format!("--direction: {e}")))?;
    let params = args
        .vary
        .iter()
        .map(|v| parse_vary(v))
        .collect::<Result<Vec<_>, _>>()?;
    let constraints = args
        .constraint
        .iter()
        .map(|c| Constraint::parse(c).map_err(|e| CliError::user(format!("--constraint: {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let file = crate::scenario::ScenarioFile::parse(path, &crate::scenario::read_text(path)?)?;
    let base = checked(path, &file)?;
    if let Some(history) = &args.history {
        // Appended to (and read back by --resume): a regular file, not the scenario.
        crate::files::check_output("--history", history, &[("the scenario file", path)])?;
    }
    let keys: Vec<String> = params.iter().map(|p| p.name.clone()).collect();
    // Every key must be settable: try the box's corners' midpoint.
    let mid: Vec<f64> = params.iter().map(|p| 0.5 * (p.min + p.max)).collect();
    scenario_at(&base, &keys, &mid)
        .map_err(|m| CliError::user(format!("{}: --vary: {m}", path.display())))?;
    let options = SearchOptions {
        seed: args.seed,
        direction,
        max_evaluations: args.evaluations,
        history: args.history.clone(),
        resume: args.resume,
        ..SearchOptions::default()
    };
    let result = optimize(
        &params,
        |x: &[f64]| scenario_at(&base, &keys, x),
        objective,
        &constraints,
        &options,
    )
    .map_err(|e| match e {
        nereis_optimize::OptimizeError::InvalidOption { .. }
        | nereis_optimize::OptimizeError::History { .. } => CliError::user(e.to_string()),
        other => CliError::run(format!("{}: {other}", path.display())),
    })?;
    if args.json {
        let best: serde_json::Map<String, serde_json::Value> = keys
            .iter()
            .zip(&result.best)
            .map(|(k, v)| (k.clone(), serde_json::json!(v)))
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "best": best,
                "objective": result.objective,
                "objective_name": objective.name(),
                "direction": direction.name(),
                "metrics": result.metrics.to_json_steady(result.steady),
                "evaluations": result.evaluations,
            })
        )?;
    } else {
        outln!("{}", path.display())?;
        outln!(
            "  {} ({}) over {} after {} evaluations: {}",
            objective.name(),
            direction.name(),
            keys.join(", "),
            result.evaluations,
            result.objective
        )?;
        for (k, v) in keys.iter().zip(&result.best) {
            outln!("  {k:<28} {v}")?;
        }
        let m = &result.metrics;
        outln!(
            "  velocity {:.3} m/h, power {:.6e} W, efficiency {:.6e}, cost of transport {:.6e}",
            m.velocity_m_per_h,
            m.power_w,
            m.efficiency,
            m.cost_of_transport
        )?;
        if !result.steady {
            outln!(
                "  not steady within the cycle cap: the mean of its last {} cycles, whose \
                 objective agrees to {:e}",
                options.settle_cycles,
                options.settle_rtol
            )?;
        }
    }
    Ok(())
}
