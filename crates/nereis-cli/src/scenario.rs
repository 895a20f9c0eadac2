//! Scenario files: TOML parsed into the library's one schema, [`nereis::metrics::Scenario`].
//!
//! The file's tables are the schema's (`[robot]` or `[[robot.link]]`, `[substrate]`, `[gait]`,
//! `[start]`, `[simulation]`; `nereis schema` prints its JSON Schema). Unknown keys are rejected
//! by serde and toml's error carries the key and the line; [`nereis::metrics::Scenario::validate`]
//! checks every range and names the dotted key. Files are read up to
//! [`nereis::metrics::MAX_SCENARIO_BYTES`] (1 MiB), and only regular files are read
//! ([`crate::files::open_input`]): `simulate /dev/zero` or a FIFO is refused at once.

use std::io::Read;
use std::path::Path;

use nereis::metrics::{MAX_SCENARIO_BYTES, MetricsError, Scenario};
use serde::{Deserialize, Serialize};

use crate::CliError;

/// A whole scenario file: the library's [`Scenario`], read from TOML or the console's JSON.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ScenarioFile(pub Scenario);

impl ScenarioFile {
    /// Parses a file's text; `name` (the path) goes into the messages.
    pub fn parse(name: &Path, text: &str) -> Result<Self, CliError> {
        toml::from_str::<Scenario>(text)
            .map(ScenarioFile)
            .map_err(|e| toml_error(name, text, &e))
    }

    /// The scenario, every value checked; a message names the dotted key.
    pub fn to_scenario(&self) -> Result<Scenario, String> {
        self.0.validate().map_err(|e| cut_message(&e.to_string()))?;
        Ok(self.0.clone())
    }
}

/// `text` on one line with echoed input cut, lists of allowed values whole: the library's
/// [`nereis::metrics::message_line`].
pub fn cut_message(text: &str) -> String {
    nereis::metrics::message_line(text)
}

/// Reads a regular file of at most [`MAX_SCENARIO_BYTES`], with a one-line message on failure.
pub fn read_text(path: &Path) -> Result<String, CliError> {
    let fail = |e: &dyn std::fmt::Display| {
        CliError::user(format!("{}: cannot read the file: {e}", path.display()))
    };
    // A regular file only: a FIFO, socket or device is refused without blocking.
    let file = crate::files::open_input(path)?;
    let mut bytes = Vec::new();
    file.take(MAX_SCENARIO_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| fail(&e))?;
    if bytes.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(CliError::user(format!(
            "{}: the file is larger than {} bytes (1 MiB), the most a scenario file may be",
            path.display(),
            MAX_SCENARIO_BYTES
        )));
    }
    String::from_utf8(bytes).map_err(|e| fail(&format!("not UTF-8 text ({e})")))
}

/// Loads, parses and checks a scenario file, returning the parsed file and the scenario.
pub fn load(path: &Path) -> Result<(ScenarioFile, Scenario), CliError> {
    let text = read_text(path)?;
    let file = ScenarioFile::parse(path, &text)?;
    let scenario = checked(path, &file)?;
    Ok((file, scenario))
}

/// Checks every range and builds the model once, so every error surfaces before any run.
pub fn checked(path: &Path, file: &ScenarioFile) -> Result<Scenario, CliError> {
    let scenario = file
        .to_scenario()
        .map_err(|m| CliError::user(format!("{}: {m}", path.display())))?;
    scenario
        .check()
        .map_err(|e| CliError::user(format!("{}: {}", path.display(), build_error(&e))))?;
    Ok(scenario)
}

/// A build error with a hint where the file can fix it.
pub fn build_error(e: &MetricsError) -> String {
    let text = cut_message(&e.to_string());
    match e {
        MetricsError::OutOfRange { .. } | MetricsError::Conflict { .. } => text,
        _ if text.contains("quasi-static") => {
            format!("{text} (set simulation.model = \"dynamic\")")
        }
        _ => format!("invalid scenario: {text}"),
    }
}

/// One line from a toml error: `FILE:LINE:COL: message (key KEY)`.
pub fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> CliError {
    let message = cut_message(e.message().trim());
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
            .filter(|k| !k.is_empty() && !k.starts_with('[') && k.len() <= 64);
        let table = before
            .lines()
            .rev()
            .map(|l| l.split('#').next().unwrap_or_default().trim())
            .find(|l| l.starts_with('[') && l.ends_with(']'))
            .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim())
            .filter(|t| t.len() <= 64);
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
