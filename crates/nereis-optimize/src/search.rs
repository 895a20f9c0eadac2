//! Box-bounded gait search: a seeded particle swarm whose candidates are simulated in
//! parallel, then a Nelder-Mead polish of its best point (both from `argmin`).

use std::collections::HashMap;
use std::fmt::Display;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use argmin::solver::particleswarm::ParticleSwarm;
use nereis_metrics::Scenario;
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::{Constraint, Direction, MetricSet, Objective, OptimizeError};

/// One searched quantity: a name (for the history and the report; the CLI uses the dotted
/// scenario key) and its box bounds `min < max`, in the quantity's unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// The name (e.g. `gait.amplitude_deg`).
    pub name: String,
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
}

impl Parameter {
    /// A parameter.
    pub fn new(name: impl Into<String>, min: f64, max: f64) -> Self {
        Self {
            name: name.into(),
            min,
            max,
        }
    }

    /// Checks the name (non-empty, no comma) and the bounds (finite, `min < max`).
    ///
    /// # Errors
    /// [`OptimizeError::InvalidParameter`].
    pub fn validate(&self) -> Result<(), OptimizeError> {
        let bad = |reason: &str| OptimizeError::InvalidParameter {
            name: self.name.clone(),
            reason: reason.to_owned(),
        };
        if self.name.is_empty() || self.name.contains(',') || self.name.contains('\n') {
            return Err(bad(
                "the name must be non-empty, without commas or newlines",
            ));
        }
        if !(self.min.is_finite() && self.max.is_finite()) {
            return Err(bad("the bounds must be finite"));
        }
        if self.min >= self.max {
            return Err(bad("min must be below max"));
        }
        Ok(())
    }

    fn at_unit(&self, u: f64) -> f64 {
        self.min + u.clamp(0.0, 1.0) * (self.max - self.min)
    }
}

/// How a search runs.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchOptions {
    /// Seed of the swarm's generator (default 0): equal seeds give equal searches.
    pub seed: u64,
    /// Which way the robot should travel, relative to its wave (default
    /// [`Direction::WithWave`], polychaete-like): the objective is measured along it
    /// ([`Objective::value`]), so a gait moving the other way is never the best.
    pub direction: Direction,
    /// Most simulations (distinct candidates) to run (default 160; at least 10).
    pub max_evaluations: usize,
    /// Swarm size (default `None`: `max(8, 5 d)` for `d` parameters).
    pub particles: Option<usize>,
    /// Fraction of `max_evaluations` given to the swarm (default 0.4); Nelder-Mead gets the
    /// rest.
    pub swarm_fraction: f64,
    /// Nelder-Mead stops when the standard deviation of its simplex's costs is below this
    /// fraction of the best objective's magnitude (default 1e-4: finer than the steady
    /// criterion's 1e-3 cycle-to-cycle agreement, coarser than the ~3e-5 scatter of the speed
    /// between neighbouring fine-sand gaits near its maximum, which a finer tolerance polishes
    /// to no end).
    pub tolerance: f64,
    /// Nelder-Mead runs started (default 2), each on an equal share of the evaluations the
    /// swarm left (a start that converges early leaves its rest to the next): the first
    /// from the best point so far, each next one from the best point at least 0.25 (in the
    /// unit box) from the earlier starts, so that a second basin the swarm visited is
    /// polished too. (On fine sand the speed along the wave has its maximum, 0.0877 m/s, on
    /// a narrow ridge at f = 1.5 Hz, A = 30 deg; against the wave, a broad plateau of
    /// 0.062 m/s at A >= 45 deg, onto which a 10-particle swarm tends to collapse.)
    pub polish_starts: usize,
    /// Append every evaluation to this CSV file as it finishes (default none).
    pub history: Option<PathBuf>,
    /// Read the evaluations already in `history` and simulate only the new ones (default
    /// false; without it an existing history file is replaced).
    pub resume: bool,
    /// A candidate that hits the scenario's cycle cap without its steady criterion is
    /// judged on the mean of its last `settle_cycles` cycles (default 4; 0: such a candidate
    /// is infeasible), if the objective agrees over them to [`SearchOptions::settle_rtol`]
    /// and every constraint holds in each of them. The steady criterion compares five
    /// metrics, among them the heading change and the lateral displacement, whose means are
    /// zero on straight gaits: on fine sand at high frequencies they keep wobbling from cycle
    /// to cycle by ~1e-4 rad and ~2e-5 m (above their absolute tolerances) while the speed
    /// agrees to ~1e-4 (measured on the 41 x 41 grid, `tests/data/`).
    pub settle_cycles: usize,
    /// Largest relative spread `(max - min) / |mean|` of the objective over the last
    /// [`SearchOptions::settle_cycles`] cycles that still counts as settled (default 1e-3,
    /// the default steady criterion's relative tolerance).
    pub settle_rtol: f64,
}

impl Default for SearchOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            direction: Direction::WithWave,
            max_evaluations: 160,
            particles: None,
            swarm_fraction: 0.4,
            tolerance: 1e-4,
            polish_starts: 2,
            history: None,
            resume: false,
            settle_cycles: 4,
            settle_rtol: 1e-3,
        }
    }
}

/// Which stage proposed an evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// The particle swarm.
    Swarm,
    /// The Nelder-Mead polish.
    Polish,
}

impl Stage {
    fn name(self) -> &'static str {
        match self {
            Stage::Swarm => "swarm",
            Stage::Polish => "polish",
        }
    }
}

/// One simulated candidate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// 0-based number, in the order the evaluations finished.
    pub index: usize,
    /// The stage that proposed it.
    pub stage: Stage,
    /// The parameter values (in the parameters' units and order).
    pub point: Vec<f64>,
    /// The steady metrics, or the settled mean of the last cycles (see
    /// [`SearchOptions::settle_cycles`]; the note then starts with `settled:`); `None` if the
    /// scenario or the simulation failed or the run neither reached the steady state nor
    /// settled.
    pub metrics: Option<MetricSet>,
    /// The objective's value (NaN without metrics).
    pub objective: f64,
    /// Whether the metrics exist and meet every constraint.
    pub feasible: bool,
    /// Why it is infeasible (failure message or broken constraint), empty when feasible.
    pub note: String,
}

impl Evaluation {
    /// Whether the metrics are a settled mean rather than a steady cycle (see
    /// [`SearchOptions::settle_cycles`]).
    pub fn settled(&self) -> bool {
        self.note.starts_with(SETTLED)
    }
}

/// How the note of a settled evaluation starts.
const SETTLED: &str = "settled:";

/// The result of [`optimize`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchResult {
    /// The parameters searched.
    pub parameters: Vec<Parameter>,
    /// The objective.
    pub objective_kind: Objective,
    /// The direction the objective was measured along.
    pub direction: Direction,
    /// The best feasible point.
    pub best: Vec<f64>,
    /// Its objective value.
    pub objective: f64,
    /// Its steady metrics (or its settled mean: see `steady`).
    pub metrics: MetricSet,
    /// Whether the best point reached the scenario's steady criterion (`false`: its metrics
    /// are the settled mean of its last cycles, [`SearchOptions::settle_cycles`]).
    pub steady: bool,
    /// Distinct candidates simulated (including those read back from a resumed history).
    pub evaluations: usize,
    /// Every evaluation, in index order.
    pub history: Vec<Evaluation>,
}

/// The minimiser's value of an infeasible or failed candidate: above any objective.
const INFEASIBLE: f64 = 1e12;

type Builder<'a> = dyn Fn(&[f64]) -> Result<Scenario, String> + Sync + 'a;

struct Evaluator<'a> {
    parameters: &'a [Parameter],
    build: &'a Builder<'a>,
    objective: Objective,
    direction: Direction,
    constraints: &'a [Constraint],
    settle_cycles: usize,
    settle_rtol: f64,
    /// The evaluations allowed so far: `max_evaluations`, or less while a polish start runs
    /// on its share.
    budget: std::sync::atomic::AtomicUsize,
    cache: Mutex<HashMap<Vec<u64>, Evaluation>>,
    /// The distinct points asked for in this search (what the budget counts).
    visited: Mutex<std::collections::HashSet<Vec<u64>>>,
    log: Mutex<Option<File>>,
    log_path: Option<PathBuf>,
    log_error: Mutex<Option<String>>,
}

impl Evaluator<'_> {
    fn key(point: &[f64]) -> Vec<u64> {
        point.iter().map(|x| x.to_bits()).collect()
    }

    /// The metrics of a run and the cycles the constraints must hold in: the steady cycle,
    /// or (see [`SearchOptions::settle_cycles`]) the mean of the last cycles and each of them.
    fn measure(&self, point: &[f64]) -> Result<(MetricSet, Vec<MetricSet>, String), String> {
        let scenario = (self.build)(point)?;
        let outcome = scenario.run().map_err(|e| e.to_string())?;
        let not_steady = match MetricSet::from_outcome(&scenario, &outcome) {
            Ok(m) => return Ok((m, vec![m], String::new())),
            Err(e) => e.to_string(),
        };
        let k = self.settle_cycles;
        if k == 0 {
            return Err(not_steady);
        }
        let cycles = MetricSet::per_cycle(&scenario, &outcome).map_err(|e| e.to_string())?;
        let mass = scenario
            .robot
            .chain()
            .map_err(|e| e.to_string())?
            .total_mass();
        let (mean, _) = MetricSet::mean_of_last(&cycles, k, mass).ok_or_else(|| {
            format!("{not_steady}; fewer than the {k} cycles the settled mean needs")
        })?;
        let last = &cycles[cycles.len() - k..];
        let values: Vec<f64> = last
            .iter()
            .map(|m| self.objective.value(m, self.direction))
            .collect();
        let spread = values.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - values.iter().copied().fold(f64::INFINITY, f64::min);
        let relative = spread / self.objective.value(&mean, self.direction).abs();
        if relative.is_nan() || relative > self.settle_rtol {
            return Err(format!(
                "{not_steady}; the objective spreads by {relative:.2e} of its mean over the last \
                 {k} cycles (settled needs at most {:e})",
                self.settle_rtol
            ));
        }
        let mut checked = last.to_vec();
        checked.push(mean);
        Ok((
            mean,
            checked,
            format!(
                "{SETTLED} not steady after {} cycles; mean of the last {k} (objective spread \
                 {relative:.2e})",
                outcome.state.cycles
            ),
        ))
    }

    fn judge(&self, point: Vec<f64>, stage: Stage) -> Evaluation {
        let (metrics, checked, mut note) = match self.measure(&point) {
            Ok((m, checked, note)) => (Some(m), checked, note),
            Err(e) => (None, Vec::new(), e),
        };
        let objective = metrics.map_or(f64::NAN, |m| self.objective.value(&m, self.direction));
        let mut feasible = metrics.is_some() && objective.is_finite();
        if let Some(m) = metrics.filter(|_| !objective.is_finite()) {
            note = format!(
                "does not move {} (velocity along the wave {} m/s): {} is {objective}",
                self.direction.name(),
                m.velocity_m_per_s,
                self.objective.name()
            );
        }
        for m in &checked {
            for c in self.constraints {
                if c.violation(m).map_or(true, |v| v > 0.0) {
                    feasible = false;
                    note = format!("breaks {c}");
                }
            }
        }
        let note = note.replace(['\n', ','], " ");
        Evaluation {
            index: 0,
            stage,
            point,
            metrics,
            objective,
            feasible,
            note,
        }
    }

    /// The minimiser's value of the unit-cube point `u`; `None` when the budget is spent and
    /// `u` was not asked for before. The budget counts the distinct points this search asked
    /// for (from the cache or simulated), not the cache's size, so that a resumed search, whose
    /// cache holds the history's points from the start, makes the same decisions as the
    /// uninterrupted one.
    fn cost(&self, point: Vec<f64>, stage: Stage) -> Option<f64> {
        let key = Self::key(&point);
        {
            let mut visited = self.visited.lock().unwrap_or_else(|e| e.into_inner());
            if !visited.contains(&key) {
                if visited.len() >= self.limit() {
                    return None;
                }
                visited.insert(key.clone());
            }
        }
        {
            let cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(e) = cache.get(&key) {
                return Some(self.minimised(e));
            }
        }
        let mut e = self.judge(point, stage);
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(done) = cache.get(&key) {
            return Some(self.minimised(done));
        }
        e.index = cache.len();
        let value = self.minimised(&e);
        self.write(&e);
        cache.insert(key, e);
        Some(value)
    }

    fn limit(&self) -> usize {
        self.budget.load(std::sync::atomic::Ordering::SeqCst)
    }

    fn minimised(&self, e: &Evaluation) -> f64 {
        match (&e.metrics, e.feasible) {
            (Some(m), true) => self.objective.cost(m, self.direction),
            (Some(m), false) => {
                let v: f64 = self
                    .constraints
                    .iter()
                    .filter_map(|c| c.violation(m).ok())
                    .sum();
                INFEASIBLE * (1.0 + v.min(1e6))
            }
            _ => INFEASIBLE * 1e7,
        }
    }

    fn write(&self, e: &Evaluation) {
        let mut log = self.log.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(file) = log.as_mut() {
            let line = history_line(e);
            if let Err(err) = writeln!(file, "{line}").and_then(|()| file.flush()) {
                *self.log_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(err.to_string());
            }
        }
    }

    fn point(&self, u: &[f64]) -> Vec<f64> {
        self.parameters
            .iter()
            .zip(u)
            .map(|(p, &u)| p.at_unit(u))
            .collect()
    }
}

/// The header of a history file for `parameters`: `evaluation,stage,<names>,objective,
/// feasible,note,<MetricSet::NAMES>`.
pub fn history_header(parameters: &[Parameter]) -> Vec<String> {
    let mut h = vec!["evaluation".to_owned(), "stage".to_owned()];
    h.extend(parameters.iter().map(|p| p.name.clone()));
    h.extend(["objective", "feasible", "note"].map(str::to_owned));
    h.extend(MetricSet::NAMES.map(str::to_owned));
    h
}

fn history_line(e: &Evaluation) -> String {
    let mut cells = vec![e.index.to_string(), e.stage.name().to_owned()];
    cells.extend(e.point.iter().map(|x| x.to_string()));
    cells.push(e.objective.to_string());
    cells.push(e.feasible.to_string());
    cells.push(e.note.replace([',', '\n', '"'], " "));
    match &e.metrics {
        Some(m) => cells.extend(m.values().iter().map(|x| x.to_string())),
        None => cells.extend(MetricSet::NAMES.map(|_| String::new())),
    }
    cells.join(",")
}

/// Reads a history file written for `parameters` (by [`optimize`] with
/// [`SearchOptions::history`]), dropping a truncated last line.
///
/// # Errors
/// [`OptimizeError::History`] if the file cannot be read or its header is not the one of
/// these parameters.
pub fn read_history(
    path: impl AsRef<Path>,
    parameters: &[Parameter],
) -> Result<Vec<Evaluation>, OptimizeError> {
    let path = path.as_ref();
    let bad = |message: String| OptimizeError::History {
        path: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let mut lines = text.lines();
    let header = history_header(parameters).join(",");
    match lines.next() {
        Some(h) if h == header => {}
        Some(h) => {
            return Err(bad(format!(
                "its header `{h}` is not the one of this search `{header}` (same parameters, \
                 same order)"
            )));
        }
        None => return Ok(Vec::new()),
    }
    let d = parameters.len();
    let width = 2 + d + 3 + MetricSet::NAMES.len();
    let complete = text.ends_with('\n');
    let rows: Vec<&str> = lines.collect();
    let mut out = Vec::new();
    for (i, line) in rows.iter().enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let last = i + 1 == rows.len();
        let parse = || -> Option<Evaluation> {
            if cells.len() != width {
                return None;
            }
            let num = |s: &str| s.parse::<f64>().ok();
            let stage = match cells[1] {
                "swarm" => Stage::Swarm,
                "polish" => Stage::Polish,
                _ => return None,
            };
            let point = cells[2..2 + d]
                .iter()
                .map(|s| num(s))
                .collect::<Option<Vec<_>>>()?;
            let metrics = if cells[2 + d + 3].is_empty() {
                None
            } else {
                let v = cells[2 + d + 3..]
                    .iter()
                    .map(|s| num(s))
                    .collect::<Option<Vec<_>>>()?;
                Some(MetricSet::from_values(v.try_into().ok()?))
            };
            Some(Evaluation {
                index: cells[0].parse().ok()?,
                stage,
                point,
                metrics,
                objective: num(cells[2 + d])?,
                feasible: cells[2 + d + 1].parse().ok()?,
                note: cells[2 + d + 2].to_owned(),
            })
        };
        match parse() {
            Some(e) => out.push(e),
            None if last && !complete => {} // a killed run's partial line
            None => return Err(bad(format!("line {} is malformed", i + 2))),
        }
    }
    Ok(out)
}

/// Searches the box of `parameters` for the best `objective` among the candidates meeting
/// `constraints`.
///
/// `build` makes the scenario of a candidate (its values in the order of `parameters`); each
/// candidate is run to the steady state ([`Scenario::run`]) and judged on its [`MetricSet`],
/// the objective measured along [`SearchOptions::direction`] (by default with the wave,
/// polychaete-like: a gait that travels the other way has a negative speed and is never the
/// fastest; see [`Objective`]).
/// A candidate whose scenario or simulation fails is infeasible (noted in its
/// [`Evaluation`]), as is one that breaks a constraint; one that hits the cycle cap is judged
/// on the mean of its last cycles if its objective has settled
/// ([`SearchOptions::settle_cycles`], noted `settled: ...`), and is infeasible otherwise.
///
/// The search: a particle swarm (argmin's `ParticleSwarm`, on the unit cube, seeded with
/// `options.seed`) of [`SearchOptions::particles`] for as many generations as
/// `swarm_fraction * max_evaluations` allows, each generation's candidates simulated in
/// parallel on rayon's pool; then argmin's `NelderMead` from a simplex of 5 % of the box
/// around the swarm's best, until its costs agree to `tolerance` or its share of the budget
/// is spent, and again from the best point of another basin
/// ([`SearchOptions::polish_starts`]).
/// Points outside the box are clamped onto it (and penalised by their distance, so the
/// simplex returns inside). Every distinct point is simulated once: revisits are read from
/// a cache, and with [`SearchOptions::resume`] from the history file, so a resumed search
/// retraces the killed one without simulating again and ends where an uninterrupted one does
/// (resume with the same objective, direction and constraints: the file does not record them).
///
/// # Errors
/// [`OptimizeError::InvalidParameter`] / [`OptimizeError::InvalidOption`] for bad inputs,
/// [`OptimizeError::History`] for an unreadable or mismatched history file,
/// [`OptimizeError::NoFeasiblePoint`] when no candidate is feasible.
pub fn optimize<F, E>(
    parameters: &[Parameter],
    build: F,
    objective: Objective,
    constraints: &[Constraint],
    options: &SearchOptions,
) -> Result<SearchResult, OptimizeError>
where
    F: Fn(&[f64]) -> Result<Scenario, E> + Sync,
    E: Display,
{
    if parameters.is_empty() {
        return Err(OptimizeError::InvalidParameter {
            name: String::new(),
            reason: "no parameter to vary: give at least one".to_owned(),
        });
    }
    for p in parameters {
        p.validate()?;
    }
    for (i, p) in parameters.iter().enumerate() {
        if parameters[..i].iter().any(|q| q.name == p.name) {
            return Err(OptimizeError::InvalidParameter {
                name: p.name.clone(),
                reason: "given twice".to_owned(),
            });
        }
    }
    for c in constraints {
        MetricSet::NAMES
            .iter()
            .position(|n| *n == c.metric)
            .ok_or_else(|| OptimizeError::UnknownMetric {
                name: c.metric.clone(),
                known: MetricSet::NAMES.join(", "),
            })?;
    }
    if options.max_evaluations < 10 {
        return Err(OptimizeError::InvalidOption {
            name: "max_evaluations",
            value: options.max_evaluations as f64,
            allowed: "at least 10",
        });
    }
    if !(options.swarm_fraction > 0.0 && options.swarm_fraction <= 1.0) {
        return Err(OptimizeError::InvalidOption {
            name: "swarm_fraction",
            value: options.swarm_fraction,
            allowed: "in (0, 1]",
        });
    }
    if !(options.settle_rtol.is_finite() && options.settle_rtol >= 0.0) {
        return Err(OptimizeError::InvalidOption {
            name: "settle_rtol",
            value: options.settle_rtol,
            allowed: "finite and >= 0",
        });
    }
    if !(options.tolerance.is_finite() && options.tolerance > 0.0) {
        return Err(OptimizeError::InvalidOption {
            name: "tolerance",
            value: options.tolerance,
            allowed: "finite and positive",
        });
    }
    let d = parameters.len();
    let particles = options.particles.unwrap_or((5 * d).max(8));
    if particles < 2 {
        return Err(OptimizeError::InvalidOption {
            name: "particles",
            value: particles as f64,
            allowed: "at least 2",
        });
    }
    let swarm_budget = (options.swarm_fraction * options.max_evaluations as f64) as usize;
    if swarm_budget < particles {
        return Err(OptimizeError::InvalidOption {
            name: "max_evaluations",
            value: options.max_evaluations as f64,
            allowed: "enough for one swarm generation: swarm_fraction * max_evaluations >= \
                      particles",
        });
    }
    let generations = swarm_budget / particles - 1;

    let build_dyn = |x: &[f64]| build(x).map_err(|e| e.to_string());
    let mut cache = HashMap::new();
    let mut log = None;
    if let Some(path) = &options.history {
        let history_err = |e: std::io::Error| OptimizeError::History {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(history_err)?;
        }
        let previous = if options.resume && path.exists() {
            read_history(path, parameters)?
        } else {
            Vec::new()
        };
        // Rewrite the complete rows (a partial last line is dropped), then append.
        let mut file = File::create(path).map_err(history_err)?;
        writeln!(file, "{}", history_header(parameters).join(",")).map_err(history_err)?;
        for (i, mut e) in previous.into_iter().enumerate() {
            e.index = i;
            writeln!(file, "{}", history_line(&e)).map_err(history_err)?;
            cache.insert(Evaluator::key(&e.point), e);
        }
        file.flush().map_err(history_err)?;
        drop(file);
        log = Some(
            OpenOptions::new()
                .append(true)
                .open(path)
                .map_err(history_err)?,
        );
    }
    let evaluator = Evaluator {
        parameters,
        build: &build_dyn,
        objective,
        direction: options.direction,
        constraints,
        settle_cycles: options.settle_cycles,
        settle_rtol: options.settle_rtol,
        budget: std::sync::atomic::AtomicUsize::new(options.max_evaluations),
        cache: Mutex::new(cache),
        visited: Mutex::new(std::collections::HashSet::new()),
        log: Mutex::new(log),
        log_path: options.history.clone(),
        log_error: Mutex::new(None),
    };

    // Stage 1: the swarm on the unit cube.
    let swarm = ParticleSwarm::new((vec![0.0; d], vec![1.0; d]), particles)
        .with_rng_generator(Xoshiro256PlusPlus::seed_from_u64(options.seed));
    let problem = UnitProblem {
        evaluator: &evaluator,
        stage: Stage::Swarm,
    };
    Executor::new(problem, swarm)
        .configure(|s| s.max_iters(generations as u64))
        .run()
        .map_err(|e| OptimizeError::Solver(e.to_string()))?;

    // Stage 2: Nelder-Mead from the best feasible point so far, then from the best point
    // away from the earlier starts (another basin), each on its share of the rest.
    let mut starts: Vec<Vec<f64>> = Vec::new();
    for i in 0..options.polish_starts {
        let done = evaluated(&evaluator);
        let remaining = options.max_evaluations.saturating_sub(done);
        if remaining == 0 {
            break;
        }
        let unit = |x: &[f64]| -> Vec<f64> {
            parameters
                .iter()
                .zip(x)
                .map(|(p, x)| (x - p.min) / (p.max - p.min))
                .collect()
        };
        let Some(start) = best_away_from(&evaluator, &starts, &unit) else {
            break;
        };
        let u0 = unit(&start.point);
        starts.push(u0.clone());
        let mut simplex = vec![u0.clone()];
        for i in 0..d {
            let mut u = u0.clone();
            u[i] = if u[i] + 0.05 <= 1.0 {
                u[i] + 0.05
            } else {
                u[i] - 0.05
            };
            simplex.push(u);
        }
        let best_value = start
            .metrics
            .map_or(0.0, |m| evaluator.objective.value(&m, options.direction));
        let tol = options.tolerance * best_value.abs().max(f64::MIN_POSITIVE);
        let nm = NelderMead::new(simplex)
            .with_sd_tolerance(tol)
            .map_err(|e| OptimizeError::Solver(e.to_string()))?;
        let share = remaining / (options.polish_starts - i);
        evaluator
            .budget
            .store(done + share.max(1), std::sync::atomic::Ordering::SeqCst);
        let problem = UnitProblem {
            evaluator: &evaluator,
            stage: Stage::Polish,
        };
        Executor::new(problem, nm)
            .configure(|s| s.max_iters(share.max(1) as u64))
            .run()
            .map_err(|e| OptimizeError::Solver(e.to_string()))?;
    }
    evaluator
        .budget
        .store(options.max_evaluations, std::sync::atomic::Ordering::SeqCst);

    if let Some(message) = evaluator
        .log_error
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take()
    {
        return Err(OptimizeError::History {
            path: evaluator
                .log_path
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            message,
        });
    }
    let mut history: Vec<Evaluation> = evaluator
        .cache
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_values()
        .collect();
    history.sort_by_key(|e| e.index);
    let best = pick_best(&history, objective, options.direction).cloned();
    match best {
        Some(e) => Ok(SearchResult {
            parameters: parameters.to_vec(),
            objective_kind: objective,
            direction: options.direction,
            best: e.point.clone(),
            objective: e.objective,
            steady: !e.settled(),
            metrics: e
                .metrics
                .ok_or_else(|| OptimizeError::Solver("no metrics".into()))?,
            evaluations: history.len(),
            history,
        }),
        None => Err(OptimizeError::NoFeasiblePoint {
            evaluations: history.len(),
            last: history.last().map(|e| e.note.clone()).unwrap_or_default(),
        }),
    }
}

/// The distinct points this search asked for so far.
fn evaluated(ev: &Evaluator<'_>) -> usize {
    ev.visited.lock().unwrap_or_else(|e| e.into_inner()).len()
}

/// The best feasible evaluation at least [`START_SEPARATION`] (unit-cube distance) from
/// every point of `starts` (unit cube).
fn best_away_from(
    ev: &Evaluator<'_>,
    starts: &[Vec<f64>],
    unit: &dyn Fn(&[f64]) -> Vec<f64>,
) -> Option<Evaluation> {
    let cache = ev.cache.lock().unwrap_or_else(|e| e.into_inner());
    let mut all: Vec<Evaluation> = cache
        .values()
        .filter(|e| {
            let u = unit(&e.point);
            starts.iter().all(|s| {
                s.iter()
                    .zip(&u)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    >= START_SEPARATION
            })
        })
        .cloned()
        .collect();
    all.sort_by_key(|e| e.index);
    pick_best(&all, ev.objective, ev.direction).cloned()
}

/// Least unit-cube distance of a polish start from the earlier ones.
const START_SEPARATION: f64 = 0.25;

/// The best feasible evaluation (ties: the earliest).
fn pick_best(
    history: &[Evaluation],
    objective: Objective,
    direction: Direction,
) -> Option<&Evaluation> {
    history
        .iter()
        .filter(|e| e.feasible)
        .fold(None, |best: Option<&Evaluation>, e| match best {
            Some(b)
                if objective.cost(b.metrics.as_ref()?, direction)
                    <= objective.cost(e.metrics.as_ref()?, direction) =>
            {
                Some(b)
            }
            _ => Some(e),
        })
}

struct UnitProblem<'a, 'b> {
    evaluator: &'a Evaluator<'b>,
    stage: Stage,
}

impl CostFunction for UnitProblem<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Self::Param) -> Result<f64, argmin::core::Error> {
        let clamped: Vec<f64> = u.iter().map(|x| x.clamp(0.0, 1.0)).collect();
        let outside: f64 = u
            .iter()
            .zip(&clamped)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        let point = self.evaluator.point(&clamped);
        let value = self
            .evaluator
            .cost(point, self.stage)
            .unwrap_or(INFEASIBLE * 1e8);
        Ok(value + outside * (value.abs() + f64::MIN_POSITIVE))
    }
}
