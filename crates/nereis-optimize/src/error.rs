//! The errors of the crate.

use thiserror::Error;

/// What went wrong in an optimisation or an identification.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum OptimizeError {
    /// A search parameter is malformed.
    #[error("parameter `{name}`: {reason} (a parameter needs a name and finite bounds min < max)")]
    InvalidParameter {
        /// The parameter's name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// An option is out of range.
    #[error("option `{name}` = {value}: {allowed}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A metric name that the steady-state metrics do not report.
    #[error("unknown metric `{name}`; the metrics are: {known}")]
    UnknownMetric {
        /// The name given.
        name: String,
        /// The valid names, comma-separated.
        known: String,
    },
    /// A travel direction name that [`crate::Direction::from_name`] does not know.
    #[error(
        "unknown direction `{name}`; the directions are: with-wave (polychaete-like, the \
         default), against-wave (eel-like)"
    )]
    UnknownDirection {
        /// The name given.
        name: String,
    },
    /// A constraint that does not parse.
    #[error("constraint `{text}`: expected METRIC<=VALUE or METRIC>=VALUE with a finite VALUE")]
    InvalidConstraint {
        /// The text given.
        text: String,
    },
    /// No candidate met the constraints and ran to a steady state.
    #[error(
        "no feasible point among {evaluations} evaluations (every candidate failed, hit the \
         cycle cap, broke a constraint or did not move along the search's direction); last \
         problem: {last}"
    )]
    NoFeasiblePoint {
        /// Evaluations made.
        evaluations: usize,
        /// The last failure or violation seen.
        last: String,
    },
    /// Marker tracks that cannot be measured.
    #[error("marker tracks: {0}")]
    InvalidTracks(String),
    /// The data do not cover the cycles asked for.
    #[error(
        "the tracks span {start_s} s to {end_s} s, which holds no whole cycle of {period_s} s \
         from cycle {first_cycle} on"
    )]
    TooShort {
        /// First time (s).
        start_s: f64,
        /// Last time (s).
        end_s: f64,
        /// Gait period (s).
        period_s: f64,
        /// First cycle asked for.
        first_cycle: usize,
    },
    /// A simulation or scenario error.
    #[error("simulation: {0}")]
    Simulation(String),
    /// Building a candidate's scenario failed.
    #[error("candidate {point:?}: {message}")]
    Scenario {
        /// The parameter values.
        point: Vec<f64>,
        /// The builder's message.
        message: String,
    },
    /// The least-squares problem is degenerate or the solver failed.
    #[error("least squares: {0}")]
    Fit(String),
    /// The optimiser failed.
    #[error("optimiser: {0}")]
    Solver(String),
    /// A history file could not be read or written.
    #[error("history `{path}`: {message}")]
    History {
        /// The file.
        path: String,
        /// What failed.
        message: String,
    },
}

impl From<nereis_metrics::MetricsError> for OptimizeError {
    fn from(e: nereis_metrics::MetricsError) -> Self {
        OptimizeError::Simulation(e.to_string())
    }
}

impl From<chain_dynamics::ChainError> for OptimizeError {
    fn from(e: chain_dynamics::ChainError) -> Self {
        OptimizeError::Simulation(e.to_string())
    }
}
