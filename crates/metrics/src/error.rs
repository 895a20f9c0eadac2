//! The crate's error type.

use std::path::PathBuf;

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
    /// A sweep axis names a parameter the sweep does not know.
    #[error("unknown sweep parameter `{name}`; valid parameters are: {}", valid.join(", "))]
    UnknownParameter {
        /// The name given.
        name: String,
        /// Every valid name.
        valid: &'static [&'static str],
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
