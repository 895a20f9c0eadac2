//! Scenario files: TOML text read into the one schema, [`Scenario`], with the checks and
//! messages of `nereis simulate` (the command and the Python bindings call these; they only
//! translate the errors).
//!
//! The file's tables are the schema's (`[robot]` or `[[robot.link]]`, `[substrate]`, `[gait]`,
//! `[start]`, `[simulation]`, `[control]`, `[actuators]`; [`crate::json_schema`] is its JSON
//! Schema). Unknown keys are refused with the allowed keys and the position (line, column) and
//! dotted key of the offending line; [`Scenario::validate`] checks every range and names the
//! dotted key, and [`Scenario::check`] builds the model once. Files are read up to
//! [`MAX_SCENARIO_BYTES`] (1 MiB), and only regular files are read: a FIFO, a socket, a
//! device or a directory is refused at once, without blocking.

use std::fs::{File, Metadata};
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use crate::{MAX_SCENARIO_BYTES, MetricsError, Scenario, message_line};

/// What was wrong with a scenario file (or TOML text).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioFileError {
    /// The file could not be opened or read.
    #[error("{}: cannot read the file: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The path is not a regular file (a directory, FIFO, socket or device).
    #[error("{}: {what}", path.display())]
    NotRegular {
        /// The file.
        path: PathBuf,
        /// What it is instead, and what to give.
        what: &'static str,
    },
    /// The file is larger than [`MAX_SCENARIO_BYTES`].
    #[error(
        "{}: the file is larger than {max_bytes} bytes (1 MiB), the most a scenario file may be",
        path.display()
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The most a scenario file may be ([`MAX_SCENARIO_BYTES`]).
        max_bytes: u64,
    },
    /// The file is not UTF-8 text.
    #[error("{}: cannot read the file: not UTF-8 text ({message})", path.display())]
    NotUtf8 {
        /// The file.
        path: PathBuf,
        /// Where the text stops being UTF-8.
        message: String,
    },
    /// The TOML is malformed or does not fit the schema (an unknown key, a value of the wrong
    /// type): `FILE:LINE:COLUMN: message (key KEY)`, the message listing the allowed keys or
    /// values where there is a choice.
    #[error("{}", toml_text(file.as_deref(), *line, *column, message, key.as_deref()))]
    Toml {
        /// The file (`None` for text).
        file: Option<PathBuf>,
        /// 1-based line of the error, where TOML knows it.
        line: Option<usize>,
        /// 1-based column (bytes) of the error, where TOML knows it.
        column: Option<usize>,
        /// The dotted key of the offending line (`simulation.tolerence`), where there is one.
        key: Option<String>,
        /// What was wrong (echoed input cut, lists of allowed values whole).
        message: String,
    },
    /// A value is out of range or values conflict ([`Scenario::validate`]'s error, which names
    /// the dotted key and what is allowed).
    #[error("{}{source}", prefix(file.as_deref()))]
    Invalid {
        /// The file (`None` for text).
        file: Option<PathBuf>,
        /// The scenario's error.
        source: MetricsError,
    },
    /// The model cannot be built from the scenario ([`Scenario::check`]'s error), with a hint
    /// where the file can fix it.
    #[error("{}{}", prefix(file.as_deref()), build_error_message(source))]
    Build {
        /// The file (`None` for text).
        file: Option<PathBuf>,
        /// The build's error.
        source: MetricsError,
    },
}

fn prefix(file: Option<&Path>) -> String {
    file.map_or_else(String::new, |f| format!("{}: ", f.display()))
}

fn toml_text(
    file: Option<&Path>,
    line: Option<usize>,
    column: Option<usize>,
    message: &str,
    key: Option<&str>,
) -> String {
    let at = match (file, line, column) {
        (Some(f), Some(l), Some(c)) => format!("{}:{l}:{c}: ", f.display()),
        (Some(f), _, _) => format!("{}: ", f.display()),
        (None, Some(l), Some(c)) => format!("line {l}, column {c}: "),
        (None, _, _) => String::new(),
    };
    match key {
        Some(k) => format!("{at}{message} (key {k})"),
        None => format!("{at}{message}"),
    }
}

/// A build error ([`Scenario::check`]'s, [`Scenario::build`]'s) on one line, with a hint where
/// the scenario can fix it: the message of [`ScenarioFileError::Build`] after the file.
pub fn build_error_message(e: &MetricsError) -> String {
    let text = message_line(&e.to_string());
    match e {
        MetricsError::OutOfRange { .. } | MetricsError::Conflict { .. } => text,
        _ if text.contains("quasi-static") => {
            format!("{text} (set simulation.model = \"dynamic\")")
        }
        _ => format!("invalid scenario: {text}"),
    }
}

impl Scenario {
    /// A scenario from the TOML text of a scenario file, checked as `nereis simulate` checks
    /// it before it runs: the schema, every range ([`Scenario::validate`]) and one build of the
    /// model ([`Scenario::check`]).
    ///
    /// # Example
    /// ```
    /// use nereis_metrics::{Scenario, ScenarioFileError};
    /// let s = Scenario::from_toml_str(
    ///     "[substrate]\npreset = \"fine-sand-single-blade-transverse\"\n\
    ///      [gait]\namplitude_deg = 30.0\n",
    /// )
    /// .unwrap();
    /// assert_eq!(s.robot.link_count(), 11);
    /// let e = Scenario::from_toml_str("[gait]\namplitude_deg = 30.0\nfrequncy_hz = 1.0\n")
    ///     .unwrap_err();
    /// assert!(matches!(e, ScenarioFileError::Toml { line: Some(3), column: Some(1), .. }));
    /// assert!(e.to_string().contains("`frequency_hz`"), "{e}");
    /// ```
    ///
    /// # Errors
    /// [`ScenarioFileError::Toml`] (with the line and column), [`ScenarioFileError::Invalid`]
    /// and [`ScenarioFileError::Build`].
    pub fn from_toml_str(text: &str) -> Result<Scenario, ScenarioFileError> {
        parse_toml::<Scenario>(text, None)?.checked(None)
    }

    /// A scenario from a scenario file (TOML), read and checked as `nereis simulate` reads and
    /// checks it ([`Scenario::from_toml_str`]; messages start with the path).
    ///
    /// # Errors
    /// [`read_scenario_text`]'s errors and [`Scenario::from_toml_str`]'s.
    pub fn from_path(path: impl AsRef<Path>) -> Result<Scenario, ScenarioFileError> {
        let path = path.as_ref();
        let text = read_scenario_text(path)?;
        parse_toml::<Scenario>(&text, Some(path))?.checked(Some(path))
    }

    /// This scenario, checked as a file's is: every range ([`Scenario::validate`]), then one
    /// build of the model ([`Scenario::check`]), so that every error surfaces before a run;
    /// `file` (if any) starts the messages.
    ///
    /// # Errors
    /// [`ScenarioFileError::Invalid`] and [`ScenarioFileError::Build`].
    pub fn checked(self, file: Option<&Path>) -> Result<Scenario, ScenarioFileError> {
        let file = || file.map(Path::to_path_buf);
        self.validate()
            .map_err(|source| ScenarioFileError::Invalid {
                file: file(),
                source,
            })?;
        self.check().map_err(|source| ScenarioFileError::Build {
            file: file(),
            source,
        })?;
        Ok(self)
    }
}

/// Reads a scenario file's text (or any input file of the same kind): a regular file of at
/// most [`MAX_SCENARIO_BYTES`], UTF-8 (a symbolic link is followed). A FIFO, socket, device or
/// directory is refused without blocking.
///
/// # Errors
/// [`ScenarioFileError::Read`], [`ScenarioFileError::NotRegular`],
/// [`ScenarioFileError::TooLarge`] and [`ScenarioFileError::NotUtf8`].
pub fn read_scenario_text(path: &Path) -> Result<String, ScenarioFileError> {
    let read = |source| ScenarioFileError::Read {
        path: path.to_path_buf(),
        source,
    };
    let file = open_regular(path)?;
    let mut bytes = Vec::new();
    file.take(MAX_SCENARIO_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(read)?;
    if bytes.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(ScenarioFileError::TooLarge {
            path: path.to_path_buf(),
            max_bytes: MAX_SCENARIO_BYTES,
        });
    }
    String::from_utf8(bytes).map_err(|e| ScenarioFileError::NotUtf8 {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Parses TOML `text` into `T` (a [`Scenario`], or another file of the same family), the error
/// with its position and the dotted key of its line; `file` (if any) starts the message.
///
/// # Errors
/// [`ScenarioFileError::Toml`].
pub fn parse_toml<T: DeserializeOwned>(
    text: &str,
    file: Option<&Path>,
) -> Result<T, ScenarioFileError> {
    toml::from_str::<T>(text).map_err(|e| toml_error(file, text, &e))
}

/// A regular file opened for reading (checked before and after the open; the open does not
/// wait for a FIFO's writer).
fn open_regular(path: &Path) -> Result<File, ScenarioFileError> {
    let read = |source| ScenarioFileError::Read {
        path: path.to_path_buf(),
        source,
    };
    let refuse = |what| ScenarioFileError::NotRegular {
        path: path.to_path_buf(),
        what,
    };
    // A symbolic link is followed: the file it points to is checked.
    let meta = std::fs::metadata(path).map_err(read)?;
    if let Some(what) = not_regular(&meta) {
        return Err(refuse(what));
    }
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        // Should the path become a FIFO between the check and the open, the open does not
        // wait for a writer (the check below then refuses it).
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path).map_err(read)?;
    let meta = file.metadata().map_err(read)?;
    if let Some(what) = not_regular(&meta) {
        return Err(refuse(what));
    }
    Ok(file)
}

/// Why `m` is not a regular file (`None` if it is).
fn not_regular(m: &Metadata) -> Option<&'static str> {
    let t = m.file_type();
    if t.is_file() {
        return None;
    }
    if t.is_dir() {
        return Some("is a directory; give a file path");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return Some("is a FIFO (named pipe), not a regular file; give a file path");
        }
        if t.is_socket() {
            return Some("is a socket, not a regular file; give a file path");
        }
        if t.is_char_device() || t.is_block_device() {
            return Some("is a device, not a regular file; give a file path");
        }
    }
    Some("is not a regular file (a FIFO, socket or device); give a file path")
}

/// The error of `toml`: position, dotted key of the offending line, message on one line.
fn toml_error(file: Option<&Path>, text: &str, e: &toml::de::Error) -> ScenarioFileError {
    let message = message_line(e.message().trim());
    let (mut line, mut column, mut key) = (None, None, None);
    if let Some(span) = e.span() {
        let start = span.start.min(text.len());
        let before = text.get(..start).unwrap_or(text);
        line = Some(before.matches('\n').count() + 1);
        column = Some(before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1);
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
        key = match (table, line_key) {
            _ if on_header => None,
            (Some(t), Some(k)) => Some(format!("{t}.{k}")),
            (None, Some(k)) => Some(k.to_owned()),
            (Some(t), None) => Some(t.to_owned()),
            (None, None) => None,
        };
    }
    ScenarioFileError::Toml {
        file: file.map(Path::to_path_buf),
        line,
        column,
        key,
        message,
    }
}
