//! A plain-data description of one run, and what it produces.

use chain_dynamics::{
    Accuracy, Chain, Environment, InitialVelocity, Link, Locomotor, QuasiStatic, Simulation,
};
use gaits::{GaitKind, GaitParams, PaperGait, WaveDirection, one_wavelength_phase_lag};
use lie_se2::Pose;
use resistive_friction::{ContactLaw, Preset};
use serde::{Deserialize, Serialize};

use crate::{MetricsError, SteadyOptions, SteadyState, run_to_steady};

/// The robot: `links` identical plates (default: the paper's 11-link prototype, 35 mm x 22 mm,
/// 33 g per link).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Robot {
    /// Number of links `N` (default 11; odd for the gaits (7)-(8)).
    pub links: usize,
    /// Length of each link (m; default 0.035).
    pub link_length_m: f64,
    /// Width of each link (m; default 0.022).
    pub link_width_m: f64,
    /// Mass of each link (kg; default 0.033).
    pub link_mass_kg: f64,
}

impl Default for Robot {
    /// The paper's 11-link prototype (Section IV).
    fn default() -> Self {
        Self {
            links: 11,
            link_length_m: 0.035,
            link_width_m: 0.022,
            link_mass_kg: 0.033,
        }
    }
}

impl Robot {
    /// The chain of this robot.
    ///
    /// # Errors
    /// [`MetricsError::Chain`] for fewer than two links or a non-positive dimension or mass.
    pub fn chain(&self) -> Result<Chain, MetricsError> {
        let link = Link::plate(self.link_length_m, self.link_width_m, self.link_mass_kg)?;
        Ok(Chain::uniform(self.links, link)?)
    }
}

/// The contact law on every link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Law {
    /// Viscous law (3), `c_t`, `c_n` in kg/s.
    Viscous {
        /// Tangential coefficient (kg/s).
        c_t: f64,
        /// Normal coefficient (kg/s).
        c_n: f64,
    },
    /// Coulomb box law (4), dimensionless coefficients.
    CoulombBox {
        /// Tangential coefficient.
        mu_t: f64,
        /// Normal coefficient.
        mu_n: f64,
    },
    /// A named preset of `resistive-friction` (e.g. `"fine-sand-single-blade-transverse"`).
    Preset {
        /// The preset's kebab-case name.
        name: String,
    },
    /// Any law of `resistive-friction`.
    Custom {
        /// The law.
        law: ContactLaw,
    },
}

impl Default for Law {
    /// Viscous with `c_t = c_n = 0.22` kg/s (the paper's base coefficient, ratio 1).
    fn default() -> Self {
        Law::Viscous {
            c_t: 0.22,
            c_n: 0.22,
        }
    }
}

impl Law {
    /// The `resistive-friction` law.
    ///
    /// # Errors
    /// [`MetricsError::Friction`] for invalid coefficients or an unknown preset name.
    pub fn contact_law(&self) -> Result<ContactLaw, MetricsError> {
        Ok(match self {
            Law::Viscous { c_t, c_n } => ContactLaw::viscous(*c_t, *c_n)?,
            Law::CoulombBox { mu_t, mu_n } => ContactLaw::coulomb_box(*mu_t, *mu_n)?,
            Law::Preset { name } => Preset::from_name(name)?.contact_law(),
            Law::Custom { law } => {
                law.validate()?;
                *law
            }
        })
    }

    /// A short label: `viscous`, `coulomb-box`, the preset's name, or `custom`.
    pub fn label(&self) -> &str {
        match self {
            Law::Viscous { .. } => "viscous",
            Law::CoulombBox { .. } => "coulomb-box",
            Law::Preset { name } => name,
            Law::Custom { .. } => "custom",
        }
    }

    /// The anisotropy ratio `c_t / c_n` or `mu_t / mu_n` (`None` for presets and custom laws).
    pub fn ratio(&self) -> Option<f64> {
        match self {
            Law::Viscous { c_t, c_n } => Some(c_t / c_n),
            Law::CoulombBox { mu_t, mu_n } => Some(mu_t / mu_n),
            _ => None,
        }
    }
}

/// One of the paper's gaits (MODEL.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitSpec {
    /// Which gait (default [`GaitKind::Forward`]).
    #[serde(default = "default_kind")]
    pub kind: GaitKind,
    /// Amplitude `A` (deg).
    pub amplitude_deg: f64,
    /// Frequency `f` (Hz; default 1).
    #[serde(default = "default_frequency")]
    pub frequency_hz: f64,
    /// Phase lag `phi_lag` (rad; `None`, the default, is `2 pi / N`, one wavelength).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase_lag_rad: Option<f64>,
    /// Offset `psi` (deg; default 0; must be 0 for the forward gait).
    #[serde(default)]
    pub offset_deg: f64,
}

fn default_kind() -> GaitKind {
    GaitKind::Forward
}
fn default_frequency() -> f64 {
    1.0
}

impl Default for GaitSpec {
    /// The paper's forward gait: A = 30 deg, f = 1 Hz, one wavelength.
    fn default() -> Self {
        Self {
            kind: GaitKind::Forward,
            amplitude_deg: 30.0,
            frequency_hz: 1.0,
            phase_lag_rad: None,
            offset_deg: 0.0,
        }
    }
}

impl GaitSpec {
    /// The phase lag used on an `links`-link robot (rad).
    pub fn phase_lag_for(&self, links: usize) -> f64 {
        self.phase_lag_rad
            .unwrap_or_else(|| one_wavelength_phase_lag(links))
    }

    /// The gait on an `links`-link robot.
    ///
    /// # Errors
    /// [`MetricsError::Gait`] for invalid parameters.
    pub fn gait(&self, links: usize) -> Result<PaperGait, MetricsError> {
        let params = GaitParams {
            amplitude_rad: self.amplitude_deg.to_radians(),
            frequency_hz: self.frequency_hz,
            phase_lag_rad: self.phase_lag_for(links),
            offset_rad: self.offset_deg.to_radians(),
        };
        Ok(PaperGait::new(self.kind, links, params)?)
    }
}

/// Which model of the dynamics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    /// Full dynamics ([`Simulation`], from rest; the default).
    #[default]
    Dynamic,
    /// Inertia-free ([`QuasiStatic`]; viscous or Coulomb box law only).
    QuasiStatic,
}

impl ModelKind {
    /// `"dynamic"` or `"quasi-static"`.
    pub fn name(&self) -> &'static str {
        match self {
            ModelKind::Dynamic => "dynamic",
            ModelKind::QuasiStatic => "quasi-static",
        }
    }
}

/// Everything one run needs: robot, law, gait, model, accuracy, steady-state options.
///
/// Plain data, so a TOML or JSON file maps onto it (unknown fields are rejected); every field but
/// `gait` has a default.
///
/// # Example
/// ```
/// let s: nereis_metrics::Scenario = serde_json::from_str(
///     r#"{ "law": { "kind": "viscous", "c_t": 0.44, "c_n": 0.22 }, "gait": { "amplitude_deg": 30 } }"#,
/// ).unwrap();
/// assert_eq!(s.robot.links, 11);
/// assert_eq!(s.law.ratio(), Some(2.0));
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The robot (default the 11-link prototype).
    #[serde(default)]
    pub robot: Robot,
    /// The contact law on every link (default viscous, 0.22 kg/s both ways).
    #[serde(default)]
    pub law: Law,
    /// The gait.
    pub gait: GaitSpec,
    /// The model (default dynamic).
    #[serde(default)]
    pub model: ModelKind,
    /// Steps per cycle (default `None`: chosen from the law, see [`Accuracy`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps_per_cycle: Option<usize>,
    /// Steady-state options (default [`SteadyOptions::default`]).
    #[serde(default)]
    pub steady: SteadyOptions,
}

impl Default for Scenario {
    /// The 11-link prototype, viscous 0.22 kg/s both ways, forward gait at 30 deg, 1 Hz.
    fn default() -> Self {
        Self {
            robot: Robot::default(),
            law: Law::default(),
            gait: GaitSpec::default(),
            model: ModelKind::Dynamic,
            steps_per_cycle: None,
            steady: SteadyOptions::default(),
        }
    }
}

/// The result of [`Scenario::run`]: the cycles and the gait's wave direction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The cycles run and whether they reached the steady state.
    pub state: SteadyState,
    /// The wave direction `S_L` is signed against (`None`: measured along `+e`).
    pub wave: Option<WaveDirection>,
}

impl Outcome {
    /// The steady cycle's metrics.
    ///
    /// # Errors
    /// [`MetricsError::NotSteady`] if the cycle cap was hit.
    pub fn steady_metrics(&self) -> Result<&crate::CycleMetrics, MetricsError> {
        self.state.steady_metrics()
    }
}

impl Scenario {
    /// A scenario with this law and gait, defaults elsewhere.
    pub fn new(law: Law, gait: GaitSpec) -> Self {
        Self {
            law,
            gait,
            ..Self::default()
        }
    }

    /// Builds the model at `t = 0`, the central link at the origin, and the gait's wave
    /// direction.
    ///
    /// # Errors
    /// Invalid robot, law or gait parameters, or a law the quasi-static model does not support.
    pub fn build(
        &self,
    ) -> Result<(Box<dyn Locomotor + Send>, Option<WaveDirection>), MetricsError> {
        let chain = self.robot.chain()?;
        let env = Environment::uniform(&chain, self.law.contact_law()?)?;
        let gait = self.gait.gait(self.robot.links)?;
        let wave = gait.wave_direction();
        let accuracy = Accuracy {
            steps_per_cycle: self.steps_per_cycle,
            ..Accuracy::default()
        };
        let model: Box<dyn Locomotor + Send> = match self.model {
            ModelKind::Dynamic => Box::new(Simulation::new(
                chain,
                env,
                gait,
                accuracy,
                Pose::identity(),
                InitialVelocity::Rest,
            )?),
            ModelKind::QuasiStatic => Box::new(QuasiStatic::new(
                chain,
                env,
                gait,
                accuracy,
                Pose::identity(),
            )?),
        };
        Ok((model, wave))
    }

    /// Runs whole cycles from rest to the steady state (or the cap).
    ///
    /// # Errors
    /// As [`Scenario::build`] and [`run_to_steady`]. Hitting the cycle cap is not an error here:
    /// it shows in [`SteadyState::steady`] and in [`Outcome::steady_metrics`].
    pub fn run(&self) -> Result<Outcome, MetricsError> {
        let (mut model, wave) = self.build()?;
        let state = run_to_steady(model.as_mut(), wave, &self.steady)?;
        Ok(Outcome { state, wave })
    }
}
