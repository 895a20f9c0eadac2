//! # nereis-control
//!
//! Closed-loop locomotion of undulatory chain robots (issue 16; the paper's future work: "the
//! use of sensory information in closed-loop motion control schemes"). The shape comes from an
//! online source of `gaits` ([`gaits::CommandedGait`]: commands blended C2 with a continuous
//! phase; [`gaits::Cpg`]: coupled phase oscillators), the body from either model of
//! `chain-dynamics`, and this crate closes the loop:
//!
//! - **Sensing** ([`Sensor`], [`Sensed`]): what a controller reads at a tick, in the world frame
//!   (angles counter-clockwise from `+x`): the mean body-axis heading filtered over the wave (a
//!   moving average over one gait time scale of the axis of `sum_i L_i t_i`, model page §8), the
//!   centre of mass and its velocity, link poses, joint angles, rates and torques, environment
//!   forces per link.
//! - **Control** ([`Controller`]): called at its own rate with the snapshot, it returns a
//!   [`Decision`] (a new [`GaitCommand`], and whether it is done). Shipped: [`HeadingController`]
//!   (PI on the filtered heading giving a heading rate, turned into the offset psi of the
//!   turning gait (6) by inverting the plant's measured [`TurnMap`]; rate clamped to what the map
//!   reaches, conditional-integration anti-windup) and [`WaypointFollower`] (a list of points
//!   with an arrival radius, on top of it).
//! - **Turn map** ([`TurnMap::probe`]): the heading change per cycle as a function of psi for
//!   the user's robot, environment and gait, measured by a short open-loop run of their own
//!   model per sample (75 cycles at the defaults of [`TurnProbe`]).
//! - **Run loop** ([`run`]): over any [`Plant`] (a [`chain_dynamics::Simulation`] or
//!   [`chain_dynamics::QuasiStatic`] driven by a [`gaits::ShapeSource`]), it calls the
//!   controller every `1 / rate` seconds of simulated time while the integrator keeps its own
//!   step, and reports `reached`, `time_s`, `path_length_m`, `final_position_m` ([`RunSummary`]).
//!
//! **The turn reverses on fine sand.** Which way `+psi` turns depends on psi, not only on the
//! substrate. Measured by [`TurnMap::probe`] at its defaults (tests `turn_map.rs`; the 11-link
//! robot, A 30 deg, f 1 Hz, one wavelength, dynamic model at the default accuracy, single-blade
//! transverse fine sand; `map(-psi) = -map(psi)` to 1e-10 deg), heading change per cycle:
//!
//! | psi (deg) | 0 | 2.5 | 5 | 6.25 | 7.5 | 10 | 12.5 | 15 |
//! |---|---|---|---|---|---|---|---|---|
//! | fine sand (deg per cycle) | 0.00 | +0.51 | +0.81 | +1.54 | -1.51 | -7.39 | -14.6 | -26.0 |
//! | viscous `c_T / c_N = 4`, quasi-static | 0 | | +5.23 | | | +14.6 | | |
//!
//! Small offsets turn the body counter-clockwise, weakly (under 1.6 deg per cycle), and from
//! about 6.8 deg on clockwise and strongly; under viscous friction with `c_T / c_N = 4` the turn
//! is monotonic and counter-clockwise. A controller that assumes one sign settles near the
//! zero crossing at 6.8 deg, where the turn vanishes and its authority is smallest. Only these
//! cases (11 links, A 30 deg) were measured: probe the map for your robot, amplitude and
//! substrate. [`TurnSense`] is the map's dominant sense (at the largest offsets).
//!
//! # Example: hold a heading of 30 deg under viscous friction (quasi-static model, `c_T / c_N = 4`)
//! ```
//! use chain_dynamics::{Accuracy, Chain, Environment, QuasiStatic};
//! use gaits::{CommandedGait, GaitKind, GaitParams, one_wavelength_phase_lag};
//! use lie_se2::Pose;
//! use nereis_control::*;
//! use resistive_friction::ContactLaw;
//!
//! let chain = Chain::prototype_11_link();
//! let env = Environment::uniform(&chain, ContactLaw::viscous(0.88, 0.22).unwrap()).unwrap();
//! let base = GaitParams { amplitude_rad: 30f64.to_radians(), frequency_hz: 1.0,
//!     phase_lag_rad: one_wavelength_phase_lag(11), offset_rad: 0.0 };
//! // The turn map of this robot, substrate and gait: one short open-loop run per psi sample.
//! let map = TurnMap::probe(|command| -> Result<_, ControlError> {
//!     let gait = CommandedGait::paper(command.kind, 11, command.params)?;
//!     Ok(Box::new(QuasiStatic::new(chain.clone(), env.clone(), gait, Accuracy::default(),
//!         Pose::identity())?))
//! }, base, &TurnProbe::default())?;
//! assert_eq!(map.sense(), TurnSense::PositivePsiTurnsCounterClockwise);
//! let gait = CommandedGait::paper(GaitKind::Forward, 11, base)?;
//! let mut plant = QuasiStatic::new(chain, env, gait, Accuracy::default(), Pose::identity())?;
//! let target = 30f64.to_radians();
//! let mut ctl = HeadingController::new(HeadingGains::default(), map, base, target)?;
//! let mut sensor = Sensor::new(11, 1.0 / 50.0, 2.0)?;
//! let out = run(&mut plant, &mut ctl, &mut sensor, RunLimits { max_time_s: 30.0 }, |_| {})?;
//! assert!((sensor.sensed().heading_rad - target).abs() < 2f64.to_radians());
//! assert!(!out.reached && out.time_s == 30.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Out of scope
//! State estimation from noisy sensors (the snapshot is the model's exact state), actuator
//! dynamics (the shape is followed exactly), obstacle avoidance and path planning.
#![deny(missing_docs)]

mod controller;
mod error;
mod run;
mod sensing;
mod turn_map;

pub use controller::{
    Controller, Decision, GaitCommand, HeadingController, HeadingGains, WaypointFollower,
};
pub use error::ControlError;
pub use run::{ClosedLoop, Plant, RunLimits, RunSummary, run};
pub use sensing::{Sensed, Sensor, wrap};
pub use turn_map::{TurnMap, TurnProbe, TurnSense};
