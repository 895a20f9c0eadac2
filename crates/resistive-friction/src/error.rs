//! The crate's error type.

use core::fmt;

/// Which link-frame direction a parameter belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Direction {
    /// Along the link tangent `t` (component `v_T`, `F_T`).
    Tangential,
    /// Along the link normal `n` (component `v_N`, `F_N`).
    Normal,
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Direction::Tangential => "tangential",
            Direction::Normal => "normal",
        })
    }
}

/// Which half of the velocity axis a parameter set of the general law (5) governs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Side {
    /// The set used for `v > 0`; its sigma bounds the static force resisting the start of
    /// motion towards `+` (see [`DirectionalLaw::rest_bounds`](crate::DirectionalLaw::rest_bounds)).
    Positive,
    /// The set used for `v < 0`.
    Negative,
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Side::Positive => "v > 0",
            Side::Negative => "v < 0",
        })
    }
}

/// Names a rejected parameter: its symbol plus, where it applies, the direction and side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Parameter {
    /// The parameter's symbol as used in the docs: `"mu"`, `"sigma"`, `"c"`, `"v_b"`, `"mass"`,
    /// `"gravity"`, `"velocity_scale"`, `"mu_t"`, `"mu_n"`, ...
    pub name: &'static str,
    /// The link-frame direction, when the parameter belongs to one direction of a separable law.
    pub direction: Option<Direction>,
    /// The side of the velocity axis, when the parameter belongs to a general law (5).
    pub side: Option<Side>,
}

impl Parameter {
    /// A parameter with no direction or side context.
    pub const fn named(name: &'static str) -> Self {
        Self {
            name,
            direction: None,
            side: None,
        }
    }
}

impl fmt::Display for Parameter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(d) = self.direction {
            write!(f, "{d} ")?;
        }
        f.write_str(self.name)?;
        if let Some(s) = self.side {
            write!(f, " (side {s})")?;
        }
        Ok(())
    }
}

/// What a rejected number failed to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Requirement {
    /// The value must be finite (not NaN, not infinite).
    Finite,
    /// The value must be `>= 0`.
    NonNegative,
    /// The value must be `> 0`.
    Positive,
}

impl fmt::Display for Requirement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Requirement::Finite => "finite",
            Requirement::NonNegative => "finite and >= 0",
            Requirement::Positive => "finite and > 0",
        })
    }
}

/// Everything that can go wrong when building a law, an environment or a fit.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FrictionError {
    /// A coefficient, mass, gravity or velocity scale is NaN, infinite, negative or zero where
    /// that is not allowed.
    #[error("parameter {parameter} = {value} is invalid: it must be {requirement}")]
    InvalidParameter {
        /// Which parameter.
        parameter: Parameter,
        /// The rejected value.
        value: f64,
        /// What it must be.
        requirement: Requirement,
    },
    /// A general law (5) parameter set with static coefficient below the dynamic one.
    #[error(
        "static coefficient sigma = {sigma} is below the dynamic coefficient mu = {mu} \
         ({}side {side}); the general law (5) requires sigma >= mu \
         (model a rising force-velocity curve with the viscous coefficient c instead)",
        direction.map(|d| format!("{d}, ")).unwrap_or_default()
    )]
    StaticBelowDynamic {
        /// The direction, when known.
        direction: Option<Direction>,
        /// The side of the velocity axis.
        side: Side,
        /// The static coefficient sigma.
        sigma: f64,
        /// The dynamic (Coulomb) coefficient mu.
        mu: f64,
    },
    /// [`Preset::from_name`](crate::Preset::from_name) got a name it does not know.
    #[error("unknown preset `{name}`; valid names are: {}", crate::Preset::ALL.map(|p| p.name()).join(", "))]
    UnknownPreset {
        /// The name that was given (its first 64 characters and its length if longer).
        name: String,
    },
    /// A calibration sample is NaN/infinite or has a negative traction velocity.
    #[error(
        "calibration sample {index} = (v {velocity} m/s, F/(m g) {force_ratio}) is invalid: \
         both must be finite and the velocity must be >= 0 (samples are speed/force magnitudes)"
    )]
    InvalidSample {
        /// Index of the sample in the slice.
        index: usize,
        /// Its traction velocity (m/s).
        velocity: f64,
        /// Its force divided by the weight (dimensionless).
        force_ratio: f64,
    },
    /// Fewer calibration samples than fitted parameters.
    #[error("the fit has {parameters} parameters but only {samples} samples were given")]
    TooFewSamples {
        /// Number of samples given.
        samples: usize,
        /// Number of parameters fitted (including a searched v_b).
        parameters: usize,
    },
    /// The samples cannot determine the parameters (e.g. all at one velocity, or no sample
    /// close enough to `v = 0` to see the static coefficient).
    #[error(
        "the samples do not determine the {parameters} fitted parameters \
         (condition number {condition:e}): {hint}"
    )]
    Unidentifiable {
        /// Number of linear parameters fitted.
        parameters: usize,
        /// Ratio of the largest to the smallest singular value of the scaled design matrix.
        condition: f64,
        /// What is usually missing.
        hint: &'static str,
    },
    /// A break-away velocity search range with `v_b_max < v_b_min`.
    #[error("v_b search range is empty: v_b_min = {v_b_min} m/s > v_b_max = {v_b_max} m/s")]
    InvalidSearchRange {
        /// Lower end (m/s).
        v_b_min: f64,
        /// Upper end (m/s).
        v_b_max: f64,
    },
    /// Slices passed to [`chain_forces`](crate::chain_forces) have different lengths.
    #[error("length mismatch: {links} links, {velocities} velocities, {out} output slots")]
    LengthMismatch {
        /// Number of link environments.
        links: usize,
        /// Number of velocities.
        velocities: usize,
        /// Number of output slots.
        out: usize,
    },
}

/// Checks one number against a requirement, with the parameter's name for the error.
pub(crate) fn check(
    parameter: Parameter,
    value: f64,
    requirement: Requirement,
) -> Result<(), FrictionError> {
    let ok = match requirement {
        Requirement::Finite => value.is_finite(),
        Requirement::NonNegative => value.is_finite() && value >= 0.0,
        Requirement::Positive => value.is_finite() && value > 0.0,
    };
    if ok {
        Ok(())
    } else {
        Err(FrictionError::InvalidParameter {
            parameter,
            value,
            requirement,
        })
    }
}
