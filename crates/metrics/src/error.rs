//! The crate's error type.

use std::path::PathBuf;

/// Longest text a message quotes from the input; longer text is cut (with its length).
pub const MAX_QUOTED_CHARS: usize = 64;

/// `text`, or its first [`MAX_QUOTED_CHARS`] characters and how long it was.
pub(crate) fn cut(text: &str) -> String {
    if text.chars().count() <= MAX_QUOTED_CHARS {
        text.to_owned()
    } else {
        let head: String = text.chars().take(MAX_QUOTED_CHARS).collect();
        format!("{head}... ({} bytes)", text.len())
    }
}

/// Longest message [`message_line`] prints whole (characters): far above any message listing
/// allowed values (the longest, a misspelt `[simulation]` key's, is about 360), a safety net
/// against unquoted input (a long path) only.
pub const MAX_MESSAGE_CHARS: usize = 4000;

/// A message for a terminal or an exception: on one line, each backtick-quoted span (an echoed
/// key, name or value) longer than [`MAX_QUOTED_CHARS`] cut to its start and its length, and
/// the whole cut at [`MAX_MESSAGE_CHARS`]. Lists of allowed values (short names, quoted or not)
/// are never cut; the command and the Python bindings print every message through it.
///
/// # Example
/// ```
/// use nereis_metrics::message_line;
/// let long = "x".repeat(500);
/// let m = message_line(&format!("unknown field `{long}`, expected one of `model`, `tolerance`"));
/// assert!(m.ends_with("expected one of `model`, `tolerance`"), "{m}");
/// assert!(m.len() < 150, "{m}");
/// ```
pub fn message_line(text: &str) -> String {
    let one = text.replace(['\n', '\r'], " ");
    let mut out = String::with_capacity(one.len().min(MAX_MESSAGE_CHARS + 32));
    // Even pieces are outside backticks, odd ones inside (an unmatched last one is left as is).
    let pieces: Vec<&str> = one.split('`').collect();
    let last = pieces.len() - 1;
    for (i, piece) in pieces.iter().enumerate() {
        if i > 0 {
            out.push('`');
        }
        if i % 2 == 1 && i < last {
            out.push_str(&cut(piece));
        } else {
            out.push_str(piece);
        }
    }
    if out.chars().count() <= MAX_MESSAGE_CHARS {
        out
    } else {
        let head: String = out.chars().take(MAX_MESSAGE_CHARS).collect();
        format!("{head}... (message cut)")
    }
}

/// What went wrong measuring a simulation or running a sweep.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MetricsError {
    /// The steady state was not reached within the cycle cap.
    #[error(
        "no steady state after {cycles} cycles (last cycle-to-cycle change {last_change:e}, \
         in units of the tolerance; raise max_cycles or loosen the tolerance)"
    )]
    NotSteady {
        /// Cycles simulated.
        cycles: usize,
        /// The largest change between the last two cycles, over all metrics, divided by its
        /// tolerance `atol + rtol |value|` (steady needs `<= 1`; infinite if fewer than two
        /// cycles were run).
        last_change: f64,
    },
    /// The model's shape trajectory has no period, so there are no cycles to measure.
    #[error("the shape trajectory has no period; cycle metrics need a periodic gait")]
    NoPeriod,
    /// An option is out of range.
    #[error("invalid option {name} = {value}")]
    InvalidOption {
        /// Which option.
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A scenario value is out of its range.
    #[error("{key} = {value}: expected {expected}")]
    OutOfRange {
        /// The dotted key (`robot.link[2].mass_kg`).
        key: String,
        /// The value given, as text (cut to 64 characters).
        value: String,
        /// What is allowed.
        expected: String,
    },
    /// Scenario values that do not fit together (a preset and per-direction laws, a table of
    /// the wrong length, a law with no resistance, ...).
    #[error("{key}: {message}")]
    Conflict {
        /// The dotted key.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// A scenario could not be read into the schema (an unknown key, a wrong type).
    #[error("invalid scenario: {message}")]
    Deserialize {
        /// The deserialiser's message (cut).
        message: String,
    },
    /// A sweep axis path is not a dotted path of the scenario (`gait.amplitudes_deg[2]`).
    #[error("sweep axis `{path}`: {reason}")]
    InvalidPath {
        /// The path given (cut).
        path: String,
        /// Why not.
        reason: String,
    },
    /// The grid has more points than a `usize` counts (or than [`crate::MAX_GRID_POINTS`]).
    #[error("the grid has too many points ({sizes}); at most {max} are allowed")]
    GridTooLarge {
        /// The axis lengths, `a x b x ...`.
        sizes: String,
        /// The largest grid allowed.
        max: u64,
    },
    /// A results file was written by another sweep: `what` names the difference.
    #[error("{path}: cannot resume: {what}; use another output file or start afresh")]
    ResumeMismatch {
        /// The file.
        path: PathBuf,
        /// What differs (scenario, grid, nereis version, a row's axis values).
        what: String,
    },
    /// A results file without the `fingerprint` column (written by an older nereis, or by
    /// [`write_csv`](crate::write_csv)) holds rows: nothing proves they are this sweep's.
    #[error(
        "{path}: cannot resume: the file has no `fingerprint` column (an older nereis wrote it), \
         so nothing proves its rows are this sweep's; run without --resume to start it afresh, \
         or move it away (its rows stay readable) and run again"
    )]
    UnprovenResults {
        /// The file.
        path: PathBuf,
    },
    /// Another sweep is writing this output (it holds the lock on `lock`).
    #[error(
        "{path}: another sweep is writing this file (it holds the lock on {lock}); wait for it \
         to end or use another output file"
    )]
    OutputLocked {
        /// The results file.
        path: PathBuf,
        /// The file whose lock is held (the sidecar `FILE.meta.json` or the file itself).
        lock: PathBuf,
    },
    /// An output path that must not be written (a FIFO, a symbolic link, a directory, the
    /// scenario file itself).
    #[error("{path}: {reason}")]
    BadOutput {
        /// The path.
        path: PathBuf,
        /// Why it is refused.
        reason: String,
    },
    /// A sweep axis value does not fit its parameter (a name for a numeric parameter, a law
    /// parameter the base scenario's law does not have, ...).
    #[error("sweep parameter `{parameter}` cannot take the value {value}: {reason}")]
    InvalidAxisValue {
        /// The parameter.
        parameter: String,
        /// The value, as text.
        value: String,
        /// Why not.
        reason: String,
    },
    /// A shard specification `k of n` with `n = 0` or `k >= n`.
    #[error("invalid shard {k} of {n}: need n >= 1 and 0 <= k < n")]
    InvalidShard {
        /// Shard index (0-based).
        k: usize,
        /// Number of shards.
        n: usize,
    },
    /// A results file does not have the header this sweep writes.
    #[error(
        "{path}: header does not match this sweep's columns (expected `{expected}`, found `{found}`)"
    )]
    HeaderMismatch {
        /// The file.
        path: PathBuf,
        /// The expected header line.
        expected: String,
        /// The header line found.
        found: String,
    },
    /// A line of a results file could not be parsed (other than a truncated last line, which is
    /// dropped).
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was wrong.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Serialising results failed.
    #[error("serialisation failed: {message}")]
    Serialize {
        /// The serialiser's message.
        message: String,
    },
    /// The thread pool could not be built.
    #[error("could not build a thread pool: {message}")]
    ThreadPool {
        /// rayon's message.
        message: String,
    },
    /// A trajectory would have more rows than its bound allows ([`crate::Trajectory::plan`]);
    /// refused before any row.
    #[error(
        "the trajectory would have {rows} rows, more than the bound of {max_rows} rows \
         (sample at a lower rate, or raise the bound)"
    )]
    TrajectoryTooLong {
        /// The rows the trajectory would have.
        rows: u64,
        /// The bound.
        max_rows: u64,
    },
    /// The simulation failed.
    #[error(transparent)]
    Chain(#[from] chain_dynamics::ChainError),
    /// The gait's parameters were rejected.
    #[error(transparent)]
    Gait(#[from] gaits::GaitError),
    /// The contact law's parameters were rejected.
    #[error(transparent)]
    Friction(#[from] resistive_friction::FrictionError),
}
