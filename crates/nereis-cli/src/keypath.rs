//! A candidate's numbers at dotted keys of a scenario (`gait.amplitude_deg`,
//! `substrate.normal.mu`, `robot.link[0].mass_kg`), set by the library's sweep engine so that
//! every check of the file runs on the new value.

use nereis::metrics::{Axis, Grid, Scenario, Sweep};

/// Keys that take whole numbers (a candidate's value is rounded to the nearest).
const WHOLE_KEYS: [&str; 4] = [
    "robot.links",
    "simulation.max_cycles",
    "simulation.min_cycles",
    "simulation.steps_per_cycle",
];

/// Checks that `key` is a dotted key: parts of letters, digits, `_` or `-`, each optionally
/// followed by `[INDEX]`.
pub fn valid_key(key: &str) -> bool {
    !key.is_empty()
        && key.split('.').all(|part| {
            let (name, index) = match part.split_once('[') {
                Some((n, rest)) => (n, Some(rest)),
                None => (part, None),
            };
            !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                && index.is_none_or(|r| {
                    r.strip_suffix(']')
                        .is_some_and(|i| !i.is_empty() && i.chars().all(|c| c.is_ascii_digit()))
                })
        })
}

/// The scenario `base` with `keys` set to `values` (whole-number keys rounded), through the
/// library's own dotted-path setter (the sweep engine's, `nereis::metrics::Axis`), checked like
/// `simulate` checks a file (and built once).
pub fn scenario_at(base: &Scenario, keys: &[String], values: &[f64]) -> Result<Scenario, String> {
    let at = || {
        keys.iter()
            .zip(values)
            .map(|(k, x)| format!("{k} = {x}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let axes = keys
        .iter()
        .zip(values)
        .map(|(k, &x)| {
            let x = if WHOLE_KEYS.contains(&k.as_str()) {
                x.round()
            } else {
                x
            };
            Axis::new(k.clone(), [x])
        })
        .collect();
    let sweep = Sweep::new(base.clone(), Grid::new(axes)).map_err(|e| e.to_string())?;
    let scenario = sweep.scenario(0).map_err(|e| format!("at {}: {e}", at()))?;
    scenario
        .build()
        .map_err(|e| format!("at {}: {}", at(), crate::scenario::build_error(&e)))?;
    Ok(scenario)
}
