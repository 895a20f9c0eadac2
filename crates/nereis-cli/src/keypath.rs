//! Setting a number at a dotted key of a scenario file through its serde JSON value
//! (`gait.amplitude_deg`, `substrate.normal.mu`, `robot.link[0].mass_kg`), then deserialising
//! it back into a [`ScenarioFile`], so that every check of the file runs on the new value.

use nereis::metrics::Scenario;
use serde::Deserialize;

use crate::scenario::ScenarioFile;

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

/// Sets `key` of `value` (the file as JSON) to `x`, creating missing tables.
pub fn set_number(value: &mut serde_json::Value, key: &str, x: f64) -> Result<(), String> {
    let mut at = value;
    let parts: Vec<&str> = key.split('.').collect();
    for (depth, part) in parts.iter().enumerate() {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (
                n,
                Some(
                    rest.trim_end_matches(']')
                        .parse::<usize>()
                        .map_err(|_| format!("`{part}`: bad index"))?,
                ),
            ),
            None => (*part, None),
        };
        let map = at.as_object_mut().ok_or_else(|| {
            format!(
                "`{}` is not a table, so it has no key `{name}`",
                parts[..depth].join(".")
            )
        })?;
        let last = depth + 1 == parts.len();
        let slot = if last && index.is_none() {
            match map.get(name) {
                None | Some(serde_json::Value::Number(_)) => {}
                Some(other) => {
                    return Err(format!(
                        "the file gives `{key}` a {}, not a number",
                        kind(other)
                    ));
                }
            }
            let whole = WHOLE_KEYS.contains(&key);
            let number = if whole {
                serde_json::json!(x.round() as i64)
            } else if x.fract() == 0.0 && x.abs() < 9.0e15 {
                serde_json::json!(x as i64)
            } else {
                serde_json::json!(x)
            };
            map.insert(name.to_owned(), number);
            if key == "gait.phase_lag_rad" {
                map.remove("phase_lag");
            }
            return Ok(());
        } else {
            map.entry(name.to_owned())
                .or_insert_with(|| serde_json::Value::Object(serde_json::Map::new()))
        };
        at = match index {
            None => slot,
            Some(i) => {
                let len = slot.as_array().map(Vec::len);
                let arr = slot
                    .as_array_mut()
                    .ok_or_else(|| format!("`{name}` is not an array"))?;
                let item = arr.get_mut(i).ok_or_else(|| {
                    format!("`{name}[{i}]`: the array has {} items", len.unwrap_or(0))
                })?;
                if last {
                    if !matches!(item, serde_json::Value::Number(_)) {
                        return Err(format!("`{name}[{i}]` is not a number"));
                    }
                    *item = serde_json::json!(x);
                    return Ok(());
                }
                item
            }
        };
    }
    Ok(())
}

fn kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "boolean",
        serde_json::Value::Number(_) => "number",
        serde_json::Value::String(_) => "string",
        serde_json::Value::Array(_) => "array",
        serde_json::Value::Object(_) => "table",
    }
}

/// The scenario of `base` (a file's JSON value) with `keys` set to `values`, checked like
/// `simulate` checks a file (and built once).
pub fn scenario_at(
    base: &serde_json::Value,
    keys: &[String],
    values: &[f64],
) -> Result<Scenario, String> {
    let mut v = base.clone();
    for (k, x) in keys.iter().zip(values) {
        set_number(&mut v, k, *x).map_err(|m| format!("{k}: {m}"))?;
    }
    let at = || {
        keys.iter()
            .zip(values)
            .map(|(k, x)| format!("{k} = {x}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let file = ScenarioFile::deserialize(v).map_err(|e| format!("at {}: {e}", at()))?;
    let scenario = file
        .to_scenario()
        .map_err(|m| format!("at {}: {m}", at()))?;
    scenario
        .build()
        .map_err(|e| format!("at {}: {}", at(), crate::scenario::build_error(&e)))?;
    Ok(scenario)
}

/// A scenario file's TOML table as a JSON value.
pub fn to_json(table: &toml::Table) -> Result<serde_json::Value, String> {
    serde_json::to_value(table).map_err(|e| e.to_string())
}
