//! The scenario file (TOML) and its conversion into [`metrics::Scenario`].
//!
//! The file's key names are the ones users type (`[robot] length_m`, `[substrate] preset`,
//! `[gait] kind = "rotation"`); [`ScenarioFile::to_scenario`] checks every value's range and
//! names the dotted key when one is wrong. Unknown keys are rejected by serde
//! (`deny_unknown_fields`), and toml's error carries the key and the line.

use std::path::Path;

use nereis::friction::{
    ContactLaw, DirectionalLaw, FINE_SAND_BREAKAWAY_VELOCITY, GeneralLaw, Preset, StribeckParams,
};
use nereis::gaits::GaitKind;
use nereis::metrics::{GaitSpec, Law, ModelKind, Robot, Scenario, SteadyOptions};
use serde::Deserialize;

use crate::CliError;

/// A whole scenario file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// `[robot]` (default: the paper's 11-link prototype).
    #[serde(default)]
    pub robot: RobotSection,
    /// `[substrate]` (required).
    pub substrate: SubstrateSection,
    /// `[gait]` (required).
    pub gait: GaitSection,
    /// `[simulation]` (default: dynamic model, metrics' steady-state defaults).
    #[serde(default)]
    pub simulation: SimulationSection,
}

/// `[robot]`: identical links.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// Number of links (default 11).
    pub links: usize,
    /// Length of each link (m; default 0.035).
    pub length_m: f64,
    /// Width of each link (m; default 0.022).
    pub width_m: f64,
    /// Mass of each link (kg; default 0.033).
    pub mass_kg: f64,
    /// `[[robot.link]]`: links one by one (not supported by `nereis-metrics` yet).
    pub link: Option<Vec<toml::Value>>,
}

impl Default for RobotSection {
    fn default() -> Self {
        let r = Robot::default();
        Self {
            links: r.links,
            length_m: r.link_length_m,
            width_m: r.link_width_m,
            mass_kg: r.link_mass_kg,
            link: None,
        }
    }
}

/// `[substrate]`: a preset, or one law per direction.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubstrateSection {
    /// A `resistive-friction` preset name.
    pub preset: Option<String>,
    /// The law along each link's tangent.
    pub tangential: Option<DirectionSection>,
    /// The law along each link's normal.
    pub normal: Option<DirectionSection>,
}

/// One direction's law: `{ law = "viscous", c = ... }`, `{ law = "coulomb", mu = ... }` or
/// `{ law = "general", mu, sigma, c, v_b }` (with optional `_neg` values for `v < 0`).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(tag = "law", rename_all = "lowercase", deny_unknown_fields)]
pub enum DirectionSection {
    /// Viscous (3), `c` in kg/s.
    Viscous {
        /// kg/s, >= 0.
        c: f64,
    },
    /// Coulomb (4).
    Coulomb {
        /// >= 0.
        mu: f64,
    },
    /// General (5).
    General {
        /// Dynamic Coulomb coefficient.
        mu: f64,
        /// Static (breakaway) coefficient, >= mu.
        sigma: f64,
        /// Viscous coefficient (kg/s; default 0).
        #[serde(default)]
        c: f64,
        /// Stribeck velocity (m/s; default 0.001).
        #[serde(default = "default_v_b")]
        v_b: f64,
        /// `mu` for `v < 0` (default: `mu`).
        mu_neg: Option<f64>,
        /// `sigma` for `v < 0` (default: `sigma`).
        sigma_neg: Option<f64>,
        /// `c` for `v < 0` (default: `c`).
        c_neg: Option<f64>,
        /// `v_b` for `v < 0` (default: `v_b`).
        v_b_neg: Option<f64>,
    },
}

fn default_v_b() -> f64 {
    FINE_SAND_BREAKAWAY_VELOCITY
}

/// Gait names of the file.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KindName {
    /// (6), `psi = 0`.
    Forward,
    /// (6), `psi != 0`.
    Turning,
    /// (7).
    #[serde(alias = "in-place-rotation")]
    Rotation,
    /// (8).
    #[serde(alias = "parallel-parking")]
    Parking,
}

/// `[gait]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitSection {
    /// Which gait (default forward).
    #[serde(default = "default_kind")]
    pub kind: KindName,
    /// Amplitude (deg).
    pub amplitude_deg: f64,
    /// Frequency (Hz; default 1).
    #[serde(default = "default_frequency")]
    pub frequency_hz: f64,
    /// Phase lag (rad).
    pub phase_lag_rad: Option<f64>,
    /// Phase lag as text: `"2pi/N"`, `"pi/4"`, `"0.5"`.
    pub phase_lag: Option<String>,
    /// Offset (deg; default 0).
    #[serde(default)]
    pub offset_deg: f64,
}

fn default_kind() -> KindName {
    KindName::Forward
}
fn default_frequency() -> f64 {
    1.0
}

/// `[simulation]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSection {
    /// `dynamic` or `quasi-static` (default dynamic).
    pub model: ModelKind,
    /// Cycle cap (default 40).
    pub max_cycles: usize,
    /// Fewest cycles before steady (default 3).
    pub min_cycles: usize,
    /// Relative steady-state tolerance (default 1e-3).
    pub rtol: f64,
    /// Time steps per gait cycle (default: chosen from the law).
    pub steps_per_cycle: Option<usize>,
}

impl Default for SimulationSection {
    fn default() -> Self {
        let s = SteadyOptions::default();
        Self {
            model: ModelKind::Dynamic,
            max_cycles: s.max_cycles,
            min_cycles: s.min_cycles,
            rtol: s.cycle_rtol,
            steps_per_cycle: None,
        }
    }
}

/// A range error naming the key.
fn range(key: &str, value: impl std::fmt::Display, expected: &str) -> String {
    format!("{key} = {value}: expected {expected}")
}

fn positive(key: &str, x: f64) -> Result<(), String> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(range(key, x, "a finite number > 0"))
    }
}

fn non_negative(key: &str, x: f64) -> Result<(), String> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(range(key, x, "a finite number >= 0"))
    }
}

/// Parses a phase lag written as text: a number (rad), `pi`, `K pi`, `pi/D`, `K pi/D`, where
/// `D` is a number or `N` (the link count); `*` and spaces are allowed (`"2*pi/N"`).
pub fn parse_phase_lag(text: &str, links: usize) -> Option<f64> {
    let s: String = text
        .chars()
        .filter(|c| !c.is_whitespace() && *c != '*')
        .collect();
    if let Ok(x) = s.parse::<f64>() {
        return x.is_finite().then_some(x);
    }
    let (num, den) = match s.split_once('/') {
        Some((a, b)) => (a, Some(b)),
        None => (s.as_str(), None),
    };
    let coef = num.strip_suffix("pi")?;
    let coef = if coef.is_empty() {
        1.0
    } else {
        coef.parse::<f64>().ok()?
    };
    let den = match den {
        None => 1.0,
        Some("N") | Some("n") => links as f64,
        Some(d) => d.parse::<f64>().ok()?,
    };
    let x = coef * std::f64::consts::PI / den;
    (x.is_finite() && den != 0.0).then_some(x)
}

fn direction(key: &str, d: &DirectionSection) -> Result<DirectionalLaw, String> {
    let law = match *d {
        DirectionSection::Viscous { c } => {
            non_negative(&format!("{key}.c"), c)?;
            DirectionalLaw::Viscous { c }
        }
        DirectionSection::Coulomb { mu } => {
            non_negative(&format!("{key}.mu"), mu)?;
            DirectionalLaw::Coulomb { mu }
        }
        DirectionSection::General {
            mu,
            sigma,
            c,
            v_b,
            mu_neg,
            sigma_neg,
            c_neg,
            v_b_neg,
        } => {
            let side = |suffix: &str, mu: f64, sigma: f64, c: f64, v_b: f64| {
                non_negative(&format!("{key}.mu{suffix}"), mu)?;
                non_negative(&format!("{key}.c{suffix}"), c)?;
                positive(&format!("{key}.v_b{suffix}"), v_b)?;
                if !(sigma.is_finite() && sigma >= mu) {
                    return Err(range(
                        &format!("{key}.sigma{suffix}"),
                        sigma,
                        &format!("a finite number >= mu{suffix} ({mu})"),
                    ));
                }
                Ok::<_, String>(StribeckParams { mu, sigma, c, v_b })
            };
            let positive = side("", mu, sigma, c, v_b)?;
            let negative = side(
                "_neg",
                mu_neg.unwrap_or(mu),
                sigma_neg.unwrap_or(sigma),
                c_neg.unwrap_or(c),
                v_b_neg.unwrap_or(v_b),
            )?;
            DirectionalLaw::General(GeneralLaw { positive, negative })
        }
    };
    Ok(law)
}

impl ScenarioFile {
    /// Parses a file's text; `name` (the path) goes into the messages.
    pub fn parse(name: &Path, text: &str) -> Result<Self, CliError> {
        toml::from_str(text).map_err(|e| toml_error(name, text, &e))
    }

    /// The metrics scenario, every value checked; a message names the dotted key.
    pub fn to_scenario(&self) -> Result<Scenario, String> {
        let r = &self.robot;
        if r.link.is_some() {
            return Err(
                "robot.link: per-link robots are not supported yet (nereis-metrics takes \
                 identical links); give links, length_m, width_m, mass_kg in [robot]"
                    .into(),
            );
        }
        if !(2..=1000).contains(&r.links) {
            return Err(range(
                "robot.links",
                r.links,
                "a whole number from 2 to 1000",
            ));
        }
        positive("robot.length_m", r.length_m)?;
        positive("robot.width_m", r.width_m)?;
        positive("robot.mass_kg", r.mass_kg)?;
        let robot = Robot {
            links: r.links,
            link_length_m: r.length_m,
            link_width_m: r.width_m,
            link_mass_kg: r.mass_kg,
        };

        let s = &self.substrate;
        let law = match (&s.preset, &s.tangential, &s.normal) {
            (Some(name), None, None) => {
                Preset::from_name(name).map_err(|e| format!("substrate.preset: {e}"))?;
                Law::Preset { name: name.clone() }
            }
            (None, Some(t), Some(n)) => {
                let tangential = direction("substrate.tangential", t)?;
                let normal = direction("substrate.normal", n)?;
                let law = ContactLaw::separable(tangential, normal)
                    .map_err(|e| format!("substrate: {e}"))?;
                Law::Custom { law }
            }
            (Some(_), _, _) => {
                return Err(
                    "substrate: expected either preset or tangential and normal, \
                            not both"
                        .into(),
                );
            }
            (None, _, _) => {
                return Err(
                    "substrate: expected preset = \"NAME\" (see `nereis presets`), or \
                            both tangential = { law = ... } and normal = { law = ... }"
                        .into(),
                );
            }
        };

        let g = &self.gait;
        if !(g.amplitude_deg.is_finite() && (0.0..=180.0).contains(&g.amplitude_deg)) {
            return Err(range(
                "gait.amplitude_deg",
                g.amplitude_deg,
                "a number from 0 to 180",
            ));
        }
        positive("gait.frequency_hz", g.frequency_hz)?;
        if !g.offset_deg.is_finite() {
            return Err(range("gait.offset_deg", g.offset_deg, "a finite number"));
        }
        let kind = match g.kind {
            KindName::Forward => GaitKind::Forward,
            KindName::Turning => GaitKind::Turning,
            KindName::Rotation => GaitKind::InPlaceRotation,
            KindName::Parking => GaitKind::ParallelParking,
        };
        if kind == GaitKind::Forward && g.offset_deg != 0.0 {
            return Err(range(
                "gait.offset_deg",
                g.offset_deg,
                "0 for kind = \"forward\" (use kind = \"turning\" for an offset)",
            ));
        }
        if matches!(kind, GaitKind::InPlaceRotation | GaitKind::ParallelParking)
            && r.links.is_multiple_of(2)
        {
            return Err(range(
                "robot.links",
                r.links,
                "an odd number for the rotation and parking gaits",
            ));
        }
        let phase_lag_rad = match (g.phase_lag_rad, &g.phase_lag) {
            (Some(_), Some(_)) => {
                return Err("gait: expected phase_lag_rad or phase_lag, not both".into());
            }
            (Some(x), None) if x.is_finite() => Some(x),
            (Some(x), None) => return Err(range("gait.phase_lag_rad", x, "a finite number")),
            (None, Some(text)) => Some(parse_phase_lag(text, r.links).ok_or_else(|| {
                range(
                    "gait.phase_lag",
                    format!("{text:?}"),
                    "a number (rad) or a multiple of pi such as \"2pi/N\" or \"pi/4\"",
                )
            })?),
            (None, None) => None,
        };
        let gait = GaitSpec {
            kind,
            amplitude_deg: g.amplitude_deg,
            frequency_hz: g.frequency_hz,
            phase_lag_rad,
            offset_deg: g.offset_deg,
        };

        let sim = &self.simulation;
        if sim.max_cycles < 1 {
            return Err(range("simulation.max_cycles", sim.max_cycles, "at least 1"));
        }
        if !(1..=sim.max_cycles).contains(&sim.min_cycles) {
            return Err(range(
                "simulation.min_cycles",
                sim.min_cycles,
                &format!("from 1 to max_cycles ({})", sim.max_cycles),
            ));
        }
        positive("simulation.rtol", sim.rtol)?;
        if let Some(n) = sim.steps_per_cycle
            && !(4..=1_000_000).contains(&n)
        {
            return Err(range(
                "simulation.steps_per_cycle",
                n,
                "a whole number from 4 to 1000000",
            ));
        }
        let steady = SteadyOptions {
            max_cycles: sim.max_cycles,
            min_cycles: sim.min_cycles,
            cycle_rtol: sim.rtol,
            ..SteadyOptions::default()
        };
        Ok(Scenario {
            robot,
            law,
            gait,
            model: sim.model,
            steps_per_cycle: sim.steps_per_cycle,
            steady,
        })
    }
}

/// Reads and parses a scenario file into its TOML table (for sweeps, which override keys).
pub fn read_table(path: &Path) -> Result<(String, toml::Table), CliError> {
    let text = read_text(path)?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| toml_error(path, &text, &e))?;
    Ok((text, table))
}

/// Reads a file, with a one-line message on failure.
pub fn read_text(path: &Path) -> Result<String, CliError> {
    std::fs::read_to_string(path)
        .map_err(|e| CliError::user(format!("{}: cannot read the file: {e}", path.display())))
}

/// Loads, parses and checks a scenario file, returning the parsed file and the scenario.
pub fn load(path: &Path) -> Result<(ScenarioFile, Scenario), CliError> {
    let text = read_text(path)?;
    let file = ScenarioFile::parse(path, &text)?;
    let scenario = checked(path, &file)?;
    Ok((file, scenario))
}

/// Converts and builds the model once, so every range error surfaces before any run.
pub fn checked(path: &Path, file: &ScenarioFile) -> Result<Scenario, CliError> {
    let scenario = file
        .to_scenario()
        .map_err(|m| CliError::user(format!("{}: {m}", path.display())))?;
    scenario
        .build()
        .map_err(|e| CliError::user(format!("{}: {}", path.display(), build_error(&e))))?;
    Ok(scenario)
}

/// A build error with a hint where the file can fix it.
pub fn build_error(e: &nereis::metrics::MetricsError) -> String {
    let text = e.to_string().replace('\n', " ");
    if text.contains("quasi-static") {
        format!("{text} (set simulation.model = \"dynamic\")")
    } else {
        format!("invalid scenario: {text}")
    }
}

/// One line from a toml error: `FILE:LINE:COL: message (in [table])`.
pub fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> CliError {
    let message = e.message().trim().replace('\n', " ");
    let mut at = String::new();
    if let Some(span) = e.span() {
        let start = span.start.min(text.len());
        let before = text.get(..start).unwrap_or(text);
        let line = before.matches('\n').count() + 1;
        let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
        at = format!(":{line}:{col}");
        // The dotted key of the offending line ("robot.lenght_m", "substrate.tangential").
        let line_text = text[before.rfind('\n').map_or(0, |i| i + 1)..]
            .lines()
            .next()
            .unwrap_or_default();
        let line_key = line_text
            .split_once('=')
            .map(|(k, _)| k.trim())
            .filter(|k| !k.is_empty() && !k.starts_with('['));
        let table = before
            .lines()
            .rev()
            .map(|l| l.split('#').next().unwrap_or_default().trim())
            .find(|l| l.starts_with('[') && l.ends_with(']'))
            .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim());
        let on_header = line_text.trim_start().starts_with('[');
        let key = match (table, line_key) {
            _ if on_header => None,
            (Some(t), Some(k)) => Some(format!("{t}.{k}")),
            (None, Some(k)) => Some(k.to_owned()),
            (Some(t), None) => Some(t.to_owned()),
            (None, None) => None,
        };
        if let Some(key) = key {
            return CliError::user(format!("{}{at}: {message} (key {key})", path.display()));
        }
    }
    CliError::user(format!("{}{at}: {message}", path.display()))
}
