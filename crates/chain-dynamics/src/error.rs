//! The crate's error type.

/// What went wrong building or simulating a chain.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ChainError {
    /// A chain needs at least two links.
    #[error("a chain needs at least 2 links, got {links}")]
    TooFewLinks {
        /// Links given.
        links: usize,
    },
    /// A link parameter is not finite and positive.
    #[error("link {}: {field} must be finite and positive, got {value}", index.map_or("?".to_string(), |i| i.to_string()))]
    InvalidLink {
        /// The link (0-based), when known.
        index: Option<usize>,
        /// Which parameter.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A shape trajectory or buffer has another number of joints than the chain.
    #[error("the chain has {chain} joints but the shape trajectory or buffer has {other}")]
    JointCountMismatch {
        /// Joints of the chain, `N - 1`.
        chain: usize,
        /// Joints of the other party.
        other: usize,
    },
    /// An environment or force buffer is for another number of links than the chain.
    #[error("the chain has {links} links but {laws} laws or forces were given")]
    LawCountMismatch {
        /// Links of the chain.
        links: usize,
        /// Laws or forces given.
        laws: usize,
    },
    /// A joint actuation drives another number of joints than the chain has.
    #[error(
        "the joint actuation drives {actuation} joints but the chain has {chain}; allowed: exactly {chain} (one per joint)"
    )]
    ActuationJointCount {
        /// Joints of the chain, `N - 1`.
        chain: usize,
        /// Joints the actuation drives ([`JointActuation::joint_count`](crate::JointActuation::joint_count)).
        actuation: usize,
    },
    /// A torque feed's samples do not form a table of one row of joint torques per time.
    #[error(
        "torque feed: {times} sample times and {torques} torques for {joints} joints; allowed: at least 1 time, at least 1 joint, and one row of {joints} torques per time ({} torques)",
        .times.saturating_mul(*.joints)
    )]
    TorqueFeedShape {
        /// Sample times given.
        times: usize,
        /// Torques given (all rows).
        torques: usize,
        /// Joints per row.
        joints: usize,
    },
    /// A buffer handed to a torque feed is for another number of joints than the feed's.
    #[error("torque feed: the output buffer has {given} entries but the feed has {joints} joints")]
    TorqueFeedBuffer {
        /// Entries of the buffer.
        given: usize,
        /// Joints of the feed.
        joints: usize,
    },
    /// An accuracy or step setting is out of range.
    #[error("invalid setting {name} = {value}")]
    InvalidOption {
        /// Which setting.
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A value handed in is not finite.
    #[error("{quantity} is not finite ({value})")]
    NonFinite {
        /// What it was.
        quantity: &'static str,
        /// The value.
        value: f64,
    },
    /// The shape trajectory produced a non-finite joint angle, rate or acceleration.
    #[error("the shape trajectory gave a non-finite value ({value}) at t = {time} s")]
    NonFiniteShape {
        /// Time (s).
        time: f64,
        /// The value.
        value: f64,
    },
    /// The state became non-finite during integration.
    #[error("the simulation diverged (non-finite state) at t = {time} s")]
    Diverged {
        /// Time (s).
        time: f64,
    },
    /// The implicit step's Newton iteration did not converge.
    #[error(
        "the implicit step did not converge at t = {time} s (residual {residual:e}); try more steps per cycle"
    )]
    NewtonDidNotConverge {
        /// Time (s) at the end of the failed step.
        time: f64,
        /// Residual norm left.
        residual: f64,
    },
    /// The adaptive step size fell below the smallest step allowed without meeting the tolerance.
    #[error(
        "the step size fell to {step:e} s at t = {time} s without meeting the tolerance; loosen Accuracy::tolerance or check the law"
    )]
    StepTooSmall {
        /// Time (s) at the start of the failed step.
        time: f64,
        /// The last step tried (s).
        step: f64,
    },
    /// The quasi-static force balance has no unique solution for this law and shape.
    #[error("the quasi-static model does not apply: {reason}")]
    QuasiStaticUnsupported {
        /// Why.
        reason: &'static str,
    },
    /// Exact stick-slip ([`StickSlip::Exact`](crate::StickSlip::Exact)) cannot be used with
    /// these settings.
    #[error("exact stick-slip is not available here: {reason}")]
    ExactStickUnsupported {
        /// Why, and what is allowed.
        reason: &'static str,
    },
    /// The chosen integrator ([`Integrator`](crate::Integrator)) cannot be used with these
    /// settings.
    #[error("this integrator is not available here: {reason}")]
    IntegratorUnsupported {
        /// Why, and what is allowed.
        reason: &'static str,
    },
    /// The shape trajectory reported an error.
    #[error(transparent)]
    Gait(#[from] gaits::GaitError),
    /// A friction law rejected its parameters.
    #[error(transparent)]
    Friction(#[from] resistive_friction::FrictionError),
}
