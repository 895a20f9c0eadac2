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
    /// A turn sense given by the user disagrees with the measured turn map
    /// (`TurnMap::check_sense`).
    #[error(
        "the measured turn map turns the other way: the most counter-clockwise turn \
         ({ccw_turn_deg:+.3} deg per cycle) is at psi {ccw_psi_deg:+.2} deg and the most \
         clockwise ({cw_turn_deg:+.3}) at psi {cw_psi_deg:+.2} deg"
    )]
    TurnSenseMismatch {
        /// The most counter-clockwise turn (deg per cycle).
        ccw_turn_deg: f64,
        /// Its offset (deg).
        ccw_psi_deg: f64,
        /// The most clockwise turn (deg per cycle).
        cw_turn_deg: f64,
        /// Its offset (deg).
        cw_psi_deg: f64,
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
