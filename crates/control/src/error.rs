//! The crate's error type.

use chain_dynamics::ChainError;
use gaits::GaitError;

/// What can go wrong in a closed-loop run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A setting is out of its allowed range.
    #[error("{name} = {value} is not allowed; allowed: {allowed}")]
    InvalidOption {
        /// The setting.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A waypoint list is empty or holds a non-finite coordinate.
    #[error("waypoints: {reason}")]
    InvalidWaypoints {
        /// What is wrong.
        reason: &'static str,
    },
    /// A turn map cannot steer (see `TurnMap::from_table`).
    #[error("turn map: {reason}")]
    InvalidTurnMap {
        /// What is wrong.
        reason: &'static str,
    },
    /// The model failed.
    #[error(transparent)]
    Chain(#[from] ChainError),
    /// The gait source refused a command.
    #[error(transparent)]
    Gait(#[from] GaitError),
}

pub(crate) fn check(
    name: &'static str,
    value: f64,
    ok: bool,
    allowed: &'static str,
) -> Result<f64, ControlError> {
    if value.is_finite() && ok {
        Ok(value)
    } else {
        Err(ControlError::InvalidOption {
            name,
            value,
            allowed,
        })
    }
}
