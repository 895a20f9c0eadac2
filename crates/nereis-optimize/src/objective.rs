//! The steady-state metrics a search reads, the objectives and the constraints.

use nereis_metrics::{CycleMetrics, Outcome, Scenario};
use resistive_friction::STANDARD_GRAVITY;
use serde::{Deserialize, Serialize};

use crate::OptimizeError;

/// The steady-state metrics of one candidate, named as `nereis simulate --json` names them,
/// plus `speed_m_per_s` and `cost_of_transport`.
///
/// Every field is a number, so a constraint can address any of them by name
/// ([`MetricSet::get`], [`MetricSet::NAMES`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricSet {
    /// Stride length `S_L` (m, `> 0` along the wave).
    pub stride_m: f64,
    /// `S_L` in body lengths.
    pub stride_body_lengths: f64,
    /// Mean velocity along the wave `f S_L` (m/s, signed).
    pub velocity_m_per_s: f64,
    /// The same in m/h.
    pub velocity_m_per_h: f64,
    /// Speed `|f S_L|` (m/s, unsigned; the [`Objective::Speed`] of a search is signed instead,
    /// along its [`Direction`]).
    pub speed_m_per_s: f64,
    /// Average mechanical power `P` (W).
    pub power_w: f64,
    /// Efficiency `eta = k S_L / P`, signed like `S_L` (dimensionless).
    pub efficiency: f64,
    /// Head-link force `F_h` (N).
    pub head_force_n: f64,
    /// Heading change per cycle (deg, `> 0` counter-clockwise).
    pub heading_change_deg_per_cycle: f64,
    /// Lateral displacement per cycle (m, `> 0` to the left).
    pub lateral_m_per_cycle: f64,
    /// Cost of transport `P / (M g |v|)` (model page §8; dimensionless; infinite when `v = 0`).
    pub cost_of_transport: f64,
    /// Period `T` (s).
    pub period_s: f64,
    /// Cycles simulated to reach the steady state.
    pub cycles: f64,
}

impl MetricSet {
    /// The names [`MetricSet::get`] accepts, in the order of the history file's columns.
    pub const NAMES: [&'static str; 13] = [
        "stride_m",
        "stride_body_lengths",
        "velocity_m_per_s",
        "velocity_m_per_h",
        "speed_m_per_s",
        "power_w",
        "efficiency",
        "head_force_n",
        "heading_change_deg_per_cycle",
        "lateral_m_per_cycle",
        "cost_of_transport",
        "period_s",
        "cycles",
    ];

    /// The metrics of a steady cycle `m` of a robot of total mass `total_mass_kg` after
    /// `cycles` cycles.
    pub fn new(m: &CycleMetrics, total_mass_kg: f64, cycles: usize) -> Self {
        let v = m.velocity_m_per_s();
        Self {
            stride_m: m.stride_m,
            stride_body_lengths: m.stride_body_lengths,
            velocity_m_per_s: v,
            velocity_m_per_h: m.velocity_m_per_h(),
            speed_m_per_s: v.abs(),
            power_w: m.power_w,
            efficiency: m.efficiency,
            head_force_n: m.head_force_n,
            heading_change_deg_per_cycle: m.heading_change_deg(),
            lateral_m_per_cycle: m.lateral_m,
            cost_of_transport: cost_of_transport(m.power_w, total_mass_kg, v),
            period_s: m.period_s,
            cycles: cycles as f64,
        }
    }

    /// The steady metrics of a run of `scenario`.
    ///
    /// # Errors
    /// [`OptimizeError::Simulation`] when the run hit the cycle cap (no steady state).
    pub fn from_outcome(scenario: &Scenario, outcome: &Outcome) -> Result<Self, OptimizeError> {
        let m = outcome.steady_metrics()?;
        let mass = scenario.robot.chain()?.total_mass();
        Ok(Self::new(m, mass, outcome.state.cycles))
    }

    /// The metrics of every cycle of `outcome`, steady or not, in order.
    ///
    /// # Errors
    /// [`OptimizeError::Simulation`] when the robot's chain cannot be built.
    pub fn per_cycle(scenario: &Scenario, outcome: &Outcome) -> Result<Vec<Self>, OptimizeError> {
        let mass = scenario.robot.chain()?.total_mass();
        Ok(outcome
            .state
            .series
            .iter()
            .enumerate()
            .map(|(i, m)| Self::new(m, mass, i + 1))
            .collect())
    }

    /// The mean of the last `k` cycles of `cycles` (each metric averaged; the speed and the
    /// cost of transport then taken from the mean velocity and power, `cycles` the last
    /// cycle's count), and each metric's spread `max - min` over those cycles. `None` when
    /// `k` is 0 or exceeds the cycles.
    pub fn mean_of_last(
        cycles: &[Self],
        k: usize,
        total_mass_kg: f64,
    ) -> Option<(Self, [f64; 13])> {
        if k == 0 || k > cycles.len() {
            return None;
        }
        let last = &cycles[cycles.len() - k..];
        let mut mean = [0.0; 13];
        let mut lo = [f64::INFINITY; 13];
        let mut hi = [f64::NEG_INFINITY; 13];
        for c in last {
            for (i, v) in c.values().into_iter().enumerate() {
                mean[i] += v / k as f64;
                lo[i] = lo[i].min(v);
                hi[i] = hi[i].max(v);
            }
        }
        let mut m = Self::from_values(mean);
        m.speed_m_per_s = m.velocity_m_per_s.abs();
        m.cost_of_transport = cost_of_transport(m.power_w, total_mass_kg, m.velocity_m_per_s);
        m.cycles = last[k - 1].cycles;
        let spread = std::array::from_fn(|i| hi[i] - lo[i]);
        Some((m, spread))
    }

    /// All values in the order of [`MetricSet::NAMES`].
    pub fn values(&self) -> [f64; 13] {
        [
            self.stride_m,
            self.stride_body_lengths,
            self.velocity_m_per_s,
            self.velocity_m_per_h,
            self.speed_m_per_s,
            self.power_w,
            self.efficiency,
            self.head_force_n,
            self.heading_change_deg_per_cycle,
            self.lateral_m_per_cycle,
            self.cost_of_transport,
            self.period_s,
            self.cycles,
        ]
    }

    /// The inverse of [`MetricSet::values`].
    pub fn from_values(v: [f64; 13]) -> Self {
        Self {
            stride_m: v[0],
            stride_body_lengths: v[1],
            velocity_m_per_s: v[2],
            velocity_m_per_h: v[3],
            speed_m_per_s: v[4],
            power_w: v[5],
            efficiency: v[6],
            head_force_n: v[7],
            heading_change_deg_per_cycle: v[8],
            lateral_m_per_cycle: v[9],
            cost_of_transport: v[10],
            period_s: v[11],
            cycles: v[12],
        }
    }

    /// The metric called `name` (one of [`MetricSet::NAMES`]).
    ///
    /// # Errors
    /// [`OptimizeError::UnknownMetric`], listing the names.
    pub fn get(&self, name: &str) -> Result<f64, OptimizeError> {
        Self::index(name).map(|i| self.values()[i])
    }

    fn index(name: &str) -> Result<usize, OptimizeError> {
        Self::NAMES
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| OptimizeError::UnknownMetric {
                name: name.to_owned(),
                known: Self::NAMES.join(", "),
            })
    }

    /// The object of `nereis simulate --json`'s metric keys (and `speed_m_per_s`,
    /// `cost_of_transport`), `cycles` as a whole number, and `steady: true`.
    pub fn to_json(&self) -> serde_json::Value {
        self.to_json_steady(true)
    }

    /// [`MetricSet::to_json`] with `steady` as given (`false` for a settled mean, see
    /// `SearchOptions::settle_cycles`).
    pub fn to_json_steady(&self, steady: bool) -> serde_json::Value {
        let mut map = serde_json::Map::new();
        for (name, v) in Self::NAMES.iter().zip(self.values()) {
            let value = if *name == "cycles" {
                serde_json::json!(v as u64)
            } else if v.is_finite() {
                serde_json::json!(v)
            } else {
                serde_json::Value::Null
            };
            map.insert((*name).to_owned(), value);
        }
        map.insert("steady".to_owned(), serde_json::Value::Bool(steady));
        serde_json::Value::Object(map)
    }
}

/// Cost of transport `P / (M g |v|)` (model page §8): power `P` (W), total mass `M` (kg), mean
/// velocity `v` (m/s); `g` = [`STANDARD_GRAVITY`]. Infinite when `v = 0`.
pub fn cost_of_transport(power_w: f64, total_mass_kg: f64, velocity_m_per_s: f64) -> f64 {
    let denominator = total_mass_kg * STANDARD_GRAVITY * velocity_m_per_s.abs();
    if denominator > 0.0 {
        power_w / denominator
    } else {
        f64::INFINITY
    }
}

/// Which way a gait search wants the robot to travel, relative to its body wave (model page
/// §5: `S_L > 0` along the direction the wave travels).
///
/// The objectives are measured along it ([`Objective::value`]): a gait that moves the other
/// way has a negative speed and efficiency and no cost of transport, so the search never
/// returns it as the best.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// With the wave (`S_L > 0`): polychaete-like, the way the paper's forward gait moves on
    /// fine sand (model page §6 item 4). The default.
    #[default]
    WithWave,
    /// Against the wave (`S_L < 0`): eel-like.
    AgainstWave,
}

impl Direction {
    /// `with-wave` or `against-wave`.
    pub fn name(&self) -> &'static str {
        match self {
            Direction::WithWave => "with-wave",
            Direction::AgainstWave => "against-wave",
        }
    }

    /// The direction called `name` (`with-wave` or `against-wave`).
    ///
    /// # Errors
    /// [`OptimizeError::UnknownDirection`] listing the two names.
    pub fn from_name(name: &str) -> Result<Self, OptimizeError> {
        match name {
            "with-wave" => Ok(Direction::WithWave),
            "against-wave" => Ok(Direction::AgainstWave),
            _ => Err(OptimizeError::UnknownDirection {
                name: name.to_owned(),
            }),
        }
    }

    /// `+1` with the wave, `-1` against it: the velocity along this direction is
    /// `sign() * f S_L`.
    pub fn sign(&self) -> f64 {
        match self {
            Direction::WithWave => 1.0,
            Direction::AgainstWave => -1.0,
        }
    }
}

/// What a gait search optimises, measured along the search's [`Direction`]
/// ([`SearchOptions::direction`](crate::SearchOptions::direction)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// Maximise the velocity along the direction, `s f S_L` (m/s; `s = +1` with the wave,
    /// `-1` against it): signed, so a gait going the other way counts as negative, never as
    /// fast.
    Speed,
    /// Maximise the efficiency along the direction, `s k S_L / P` (dimensionless, signed like
    /// the speed).
    Efficiency,
    /// Minimise the cost of transport `P / (M g |v|)` (dimensionless) of a gait that moves
    /// along the direction (`s f S_L > 0`); infinite (so infeasible) for one that does not.
    CostOfTransport,
}

impl Objective {
    /// `speed`, `efficiency` or `cost-of-transport`.
    pub fn name(&self) -> &'static str {
        match self {
            Objective::Speed => "speed",
            Objective::Efficiency => "efficiency",
            Objective::CostOfTransport => "cost-of-transport",
        }
    }

    /// The objective called `name`.
    ///
    /// # Errors
    /// [`OptimizeError::UnknownMetric`] listing the three names.
    pub fn from_name(name: &str) -> Result<Self, OptimizeError> {
        match name {
            "speed" => Ok(Objective::Speed),
            "efficiency" => Ok(Objective::Efficiency),
            "cost-of-transport" => Ok(Objective::CostOfTransport),
            _ => Err(OptimizeError::UnknownMetric {
                name: name.to_owned(),
                known: "speed, efficiency, cost-of-transport".to_owned(),
            }),
        }
    }

    /// The objective's value at `m` along `direction`: the velocity `s f S_L` (m/s), the
    /// efficiency `s eta`, or the cost of transport (infinite unless `s f S_L > 0`), with
    /// `s` = [`Direction::sign`].
    pub fn value(&self, m: &MetricSet, direction: Direction) -> f64 {
        let s = direction.sign();
        match self {
            Objective::Speed => s * m.velocity_m_per_s,
            Objective::Efficiency => s * m.efficiency,
            Objective::CostOfTransport => {
                if s * m.velocity_m_per_s > 0.0 {
                    m.cost_of_transport
                } else {
                    f64::INFINITY
                }
            }
        }
    }

    /// Whether larger is better (speed, efficiency) or smaller (cost of transport).
    pub fn maximise(&self) -> bool {
        !matches!(self, Objective::CostOfTransport)
    }

    /// The value the minimiser sees: `-value` when maximising, `value` when minimising.
    pub fn cost(&self, m: &MetricSet, direction: Direction) -> f64 {
        let v = self.value(m, direction);
        if self.maximise() { -v } else { v }
    }
}

/// The sense of a [`Constraint`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Bound {
    /// `metric <= value`.
    AtMost,
    /// `metric >= value`.
    AtLeast,
}

/// A bound on one reported metric: `metric <= value` or `metric >= value`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Constraint {
    /// One of [`MetricSet::NAMES`].
    pub metric: String,
    /// The sense.
    pub bound: Bound,
    /// The bound, in the metric's unit.
    pub value: f64,
}

impl Constraint {
    /// Parses `METRIC<=VALUE` or `METRIC>=VALUE` (spaces allowed).
    ///
    /// # Errors
    /// [`OptimizeError::InvalidConstraint`] for other text or a non-finite value,
    /// [`OptimizeError::UnknownMetric`] for a metric not in [`MetricSet::NAMES`].
    pub fn parse(text: &str) -> Result<Self, OptimizeError> {
        let bad = || OptimizeError::InvalidConstraint {
            text: text.to_owned(),
        };
        let (metric, bound, value) = if let Some((m, v)) = text.split_once("<=") {
            (m, Bound::AtMost, v)
        } else if let Some((m, v)) = text.split_once(">=") {
            (m, Bound::AtLeast, v)
        } else {
            return Err(bad());
        };
        let value: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(bad)?;
        let metric = metric.trim().to_owned();
        MetricSet::index(&metric)?;
        Ok(Self {
            metric,
            bound,
            value,
        })
    }

    /// How far `m` breaks the constraint (0 when it holds; NaN metrics count as infinitely far).
    ///
    /// # Errors
    /// [`OptimizeError::UnknownMetric`].
    pub fn violation(&self, m: &MetricSet) -> Result<f64, OptimizeError> {
        let x = m.get(&self.metric)?;
        let v = match self.bound {
            Bound::AtMost => x - self.value,
            Bound::AtLeast => self.value - x,
        };
        Ok(if v.is_nan() {
            f64::INFINITY
        } else {
            v.max(0.0)
        })
    }
}

impl std::fmt::Display for Constraint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let op = match self.bound {
            Bound::AtMost => "<=",
            Bound::AtLeast => ">=",
        };
        write!(f, "{}{op}{}", self.metric, self.value)
    }
}
