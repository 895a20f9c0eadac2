//! Scenario files: TOML parsed into the library's one schema, [`nereis::metrics::Scenario`].
//!
//! The reading, parsing and checking are the library's ([`Scenario::from_path`],
//! [`nereis::metrics::parse_toml`], [`nereis::metrics::read_scenario_text`],
//! [`Scenario::checked`]): the messages are [`ScenarioFileError`]'s, given as user errors.

use std::path::Path;

use nereis::metrics::{MetricsError, Scenario, ScenarioFileError};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::CliError;

/// A whole scenario file: the library's [`Scenario`], read from TOML or the console's JSON.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ScenarioFile(pub Scenario);

impl ScenarioFile {
    /// Parses a file's text; `name` (the path) goes into the messages.
    pub fn parse(name: &Path, text: &str) -> Result<Self, CliError> {
        parse(name, text).map(ScenarioFile)
    }
}

/// A library error about a scenario file: a user error (exit status 2).
fn user(e: ScenarioFileError) -> CliError {
    CliError::user(e.to_string())
}

/// `text` on one line with echoed input cut, lists of allowed values whole: the library's
/// [`nereis::metrics::message_line`].
pub fn cut_message(text: &str) -> String {
    nereis::metrics::message_line(text)
}

/// Reads a regular file of at most 1 MiB ([`nereis::metrics::read_scenario_text`]).
pub fn read_text(path: &Path) -> Result<String, CliError> {
    nereis::metrics::read_scenario_text(path).map_err(user)
}

/// Parses TOML text of a scenario-family file ([`nereis::metrics::parse_toml`]): the message
/// has `FILE:LINE:COL` and the dotted key.
pub fn parse<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, CliError> {
    nereis::metrics::parse_toml(text, Some(path)).map_err(user)
}

/// Loads, parses and checks a scenario file, returning the parsed file and the scenario.
pub fn load(path: &Path) -> Result<(ScenarioFile, Scenario), CliError> {
    let text = read_text(path)?;
    let file = ScenarioFile::parse(path, &text)?;
    let scenario = checked(path, &file)?;
    Ok((file, scenario))
}

/// Checks every range and builds the model once, so every error surfaces before any run
/// ([`Scenario::checked`]).
pub fn checked(path: &Path, file: &ScenarioFile) -> Result<Scenario, CliError> {
    file.0.clone().checked(Some(path)).map_err(user)
}

/// A build error with a hint where the file can fix it
/// ([`nereis::metrics::build_error_message`]).
pub fn build_error(e: &MetricsError) -> String {
    nereis::metrics::build_error_message(e)
}
