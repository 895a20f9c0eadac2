//! The scenario schema: one description of a run, shared by the library, the TOML scenario
//! files, the console's JSON and the sweeps (serde; JSON Schema from [`json_schema`]).

use std::borrow::Cow;
use std::f64::consts::{PI, TAU};

use chain_dynamics::{
    Accuracy, Chain, Environment, InitialVelocity, Link, Locomotor, QuasiStatic, Simulation,
};
use gaits::{
    GaitError, GaitKind, GaitParams, PaperGait, Ramped, Serpenoid, ShapeTrajectory, WaveDirection,
    one_wavelength_phase_lag,
};
use lie_se2::Pose;
use resistive_friction::{
    ContactLaw, DirectionalLaw, FINE_SAND_BREAKAWAY_VELOCITY, GeneralLaw, Preset, Regularization,
    STANDARD_GRAVITY, StribeckParams,
};
use schemars::{JsonSchema, Schema, SchemaGenerator};
use serde::{Deserialize, Serialize};

use crate::control::{ControlSpec, CpgSpec};
use crate::error::cut;
use crate::{
    AccuracyReport, MetricsError, SteadyOptions, SteadyState, Verification, run_to_steady,
};

/// Most links a scenario may have.
pub const MAX_LINKS: usize = 1000;
/// Shortest link length and width (m): 0.1 mm.
pub const MIN_LINK_SIZE_M: f64 = 1e-4;
/// Longest link length and width (m).
pub const MAX_LINK_SIZE_M: f64 = 100.0;
/// Lightest link (kg): 1 mg.
pub const MIN_LINK_MASS_KG: f64 = 1e-6;
/// Heaviest link (kg).
pub const MAX_LINK_MASS_KG: f64 = 1e4;
/// Largest joint amplitude and largest |offset| (deg).
pub const MAX_ANGLE_DEG: f64 = 180.0;
/// Largest |phase lag| between neighbouring joints (rad): one turn.
pub const MAX_PHASE_LAG_RAD: f64 = TAU;
/// Largest |phase| `c_i` of a table gait (rad): `2 pi` times [`MAX_LINKS`], so that
/// `c_i = (N - i) phi_lag` fits for every allowed `N` and `phi_lag`.
pub const MAX_TABLE_PHASE_RAD: f64 = TAU * MAX_LINKS as f64;
/// Highest gait frequency (Hz).
pub const MAX_FREQUENCY_HZ: f64 = 100.0;
/// Largest viscous coefficient (kg/s).
pub const MAX_VISCOUS: f64 = 1e6;
/// Largest Coulomb coefficient (`mu`, `sigma`).
pub const MAX_COULOMB: f64 = 100.0;
/// Largest gravity (m/s^2).
pub const MAX_GRAVITY: f64 = 1000.0;
/// Largest |start position| (m).
pub const MAX_START_POSITION_M: f64 = 1e6;

/// A number as a message shows it: plain, or in exponent form when very large or small.
fn fmt_num(x: f64) -> String {
    if x == 0.0 || (1e-4..1e15).contains(&x.abs()) || !x.is_finite() {
        x.to_string()
    } else {
        format!("{x:e}")
    }
}

fn out_of_range(
    key: impl Into<String>,
    value: impl std::fmt::Display,
    expected: &str,
) -> MetricsError {
    MetricsError::OutOfRange {
        key: key.into(),
        value: cut(&value.to_string()),
        expected: expected.to_owned(),
    }
}

fn conflict(key: impl Into<String>, message: impl Into<String>) -> MetricsError {
    MetricsError::Conflict {
        key: key.into(),
        message: message.into(),
    }
}

fn within(key: &str, x: f64, lo: f64, hi: f64) -> Result<(), MetricsError> {
    if x.is_finite() && (lo..=hi).contains(&x) {
        Ok(())
    } else {
        Err(out_of_range(
            key,
            fmt_num(x),
            &format!("a finite number from {lo} to {hi}"),
        ))
    }
}

fn positive_within(key: &str, x: f64, lo: f64, hi: f64) -> Result<(), MetricsError> {
    if x.is_finite() && x >= lo && x <= hi {
        Ok(())
    } else {
        Err(out_of_range(
            key,
            fmt_num(x),
            &format!("a finite number > 0, from {lo:e} to {hi}"),
        ))
    }
}

fn non_negative(key: &str, x: f64, hi: f64) -> Result<(), MetricsError> {
    if x.is_finite() && (0.0..=hi).contains(&x) {
        Ok(())
    } else {
        Err(out_of_range(
            key,
            fmt_num(x),
            &format!("a finite number >= 0 (at most {hi})"),
        ))
    }
}

// ---------------------------------------------------------------------------------------------
// [robot]

/// One link of a `[[robot.link]]` robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinkSpec {
    /// Length (m; [`MIN_LINK_SIZE_M`] to [`MAX_LINK_SIZE_M`]).
    pub length_m: f64,
    /// Width (m; same range).
    pub width_m: f64,
    /// Mass (kg; [`MIN_LINK_MASS_KG`] to [`MAX_LINK_MASS_KG`]).
    pub mass_kg: f64,
    /// Moment of inertia about the centre (kg m^2; default: the uniform plate's
    /// `m (l^2 + w^2) / 12`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_kg_m2: Option<f64>,
    /// This link's substrate, replacing `[substrate]` for it (same form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub substrate: Option<Substrate>,
}

impl LinkSpec {
    /// A plate link on the scenario's substrate.
    pub fn plate(length_m: f64, width_m: f64, mass_kg: f64) -> Self {
        Self {
            length_m,
            width_m,
            mass_kg,
            inertia_kg_m2: None,
            substrate: None,
        }
    }
}

/// The robot: `links` identical plates (`[robot]`, default the paper's 11-link prototype,
/// 35 mm x 22 mm, 33 g per link), or one [`LinkSpec`] per link (`[[robot.link]]`, tail first).
///
/// With `link` non-empty the robot is the list and `links` is its length; `length_m`,
/// `width_m`, `mass_kg` are then unused (a file may not give both forms).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RobotRepr", into = "RobotRepr")]
pub struct Robot {
    /// Number of links `N` (default 11; 2 to [`MAX_LINKS`]).
    pub links: usize,
    /// Length of each identical link (m; default 0.035).
    pub length_m: f64,
    /// Width of each identical link (m; default 0.022).
    pub width_m: f64,
    /// Mass of each identical link (kg; default 0.033).
    pub mass_kg: f64,
    /// The links one by one, tail first (default empty: identical links).
    pub link: Vec<LinkSpec>,
}

/// The file form of [`Robot`]: which keys were given.
#[derive(Clone, Debug, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(rename = "Robot")]
struct RobotRepr {
    /// Number of identical links (default 11); with `link`, must equal its length.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    links: Option<usize>,
    /// Length of each identical link (m; default 0.035).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    length_m: Option<f64>,
    /// Width of each identical link (m; default 0.022).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    width_m: Option<f64>,
    /// Mass of each identical link (kg; default 0.033).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mass_kg: Option<f64>,
    /// `[[robot.link]]`: the links one by one, tail first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    link: Option<Vec<LinkSpec>>,
}

impl TryFrom<RobotRepr> for Robot {
    type Error = String;
    fn try_from(r: RobotRepr) -> Result<Self, String> {
        let d = Robot::default();
        match r.link {
            Some(list) => {
                if r.length_m.is_some() || r.width_m.is_some() || r.mass_kg.is_some() {
                    return Err(
                        "robot: give length_m, width_m and mass_kg either in [robot] \
                                (identical links) or in every [[robot.link]], not both"
                            .into(),
                    );
                }
                if let Some(n) = r.links
                    && n != list.len()
                {
                    return Err(format!(
                        "robot.links = {n}: expected the number of [[robot.link]] entries ({})",
                        list.len()
                    ));
                }
                Ok(Robot {
                    links: list.len(),
                    link: list,
                    ..d
                })
            }
            None => Ok(Robot {
                links: r.links.unwrap_or(d.links),
                length_m: r.length_m.unwrap_or(d.length_m),
                width_m: r.width_m.unwrap_or(d.width_m),
                mass_kg: r.mass_kg.unwrap_or(d.mass_kg),
                link: Vec::new(),
            }),
        }
    }
}

impl From<Robot> for RobotRepr {
    fn from(r: Robot) -> Self {
        if r.link.is_empty() {
            RobotRepr {
                links: Some(r.links),
                length_m: Some(r.length_m),
                width_m: Some(r.width_m),
                mass_kg: Some(r.mass_kg),
                link: None,
            }
        } else {
            RobotRepr {
                link: Some(r.link),
                ..RobotRepr::default()
            }
        }
    }
}

impl JsonSchema for Robot {
    fn schema_name() -> Cow<'static, str> {
        RobotRepr::schema_name()
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        RobotRepr::json_schema(generator)
    }
}

impl Default for Robot {
    /// The paper's 11-link prototype (Section IV).
    fn default() -> Self {
        Self {
            links: 11,
            length_m: 0.035,
            width_m: 0.022,
            mass_kg: 0.033,
            link: Vec::new(),
        }
    }
}

impl Robot {
    /// `links` identical plates.
    pub fn uniform(links: usize, length_m: f64, width_m: f64, mass_kg: f64) -> Self {
        Self {
            links,
            length_m,
            width_m,
            mass_kg,
            link: Vec::new(),
        }
    }

    /// A robot of these links, tail first.
    pub fn per_link(link: Vec<LinkSpec>) -> Self {
        Self {
            links: link.len(),
            link,
            ..Self::default()
        }
    }

    /// Number of links `N`.
    pub fn link_count(&self) -> usize {
        if self.link.is_empty() {
            self.links
        } else {
            self.link.len()
        }
    }

    /// Every link, tail first (the identical ones repeated for a `[robot]` robot).
    pub fn link_specs(&self) -> Vec<LinkSpec> {
        if self.link.is_empty() {
            vec![LinkSpec::plate(self.length_m, self.width_m, self.mass_kg); self.links]
        } else {
            self.link.clone()
        }
    }

    /// Checks every range; errors name the dotted key.
    ///
    /// # Errors
    /// [`MetricsError::OutOfRange`] or [`MetricsError::Conflict`].
    pub fn validate(&self) -> Result<(), MetricsError> {
        let n = self.link_count();
        if !(2..=MAX_LINKS).contains(&n) {
            let key = if self.link.is_empty() {
                "robot.links"
            } else {
                "robot.link"
            };
            return Err(out_of_range(
                key,
                n,
                &format!("a whole number of links from 2 to {MAX_LINKS}"),
            ));
        }
        if !self.link.is_empty() && self.links != self.link.len() {
            return Err(conflict(
                "robot.links",
                format!(
                    "{} but {} [[robot.link]] entries",
                    self.links,
                    self.link.len()
                ),
            ));
        }
        let check = |prefix: &str, l: f64, w: f64, m: f64| -> Result<(), MetricsError> {
            positive_within(
                &format!("{prefix}length_m"),
                l,
                MIN_LINK_SIZE_M,
                MAX_LINK_SIZE_M,
            )?;
            positive_within(
                &format!("{prefix}width_m"),
                w,
                MIN_LINK_SIZE_M,
                MAX_LINK_SIZE_M,
            )?;
            positive_within(
                &format!("{prefix}mass_kg"),
                m,
                MIN_LINK_MASS_KG,
                MAX_LINK_MASS_KG,
            )
        };
        if self.link.is_empty() {
            check("robot.", self.length_m, self.width_m, self.mass_kg)?;
        }
        for (i, l) in self.link.iter().enumerate() {
            let prefix = format!("robot.link[{i}].");
            check(&prefix, l.length_m, l.width_m, l.mass_kg)?;
            if let Some(j) = l.inertia_kg_m2
                && !(j.is_finite() && j > 0.0 && j <= 1e6)
            {
                return Err(out_of_range(
                    format!("{prefix}inertia_kg_m2"),
                    fmt_num(j),
                    "a finite number > 0 (at most 1e6)",
                ));
            }
            if let Some(s) = &l.substrate {
                s.validate(&format!("{prefix}substrate"))?;
            }
        }
        Ok(())
    }

    /// The chain of this robot.
    ///
    /// # Errors
    /// The range errors of [`Robot::validate`].
    pub fn chain(&self) -> Result<Chain, MetricsError> {
        self.validate()?;
        let links = self
            .link_specs()
            .into_iter()
            .map(|l| match l.inertia_kg_m2 {
                Some(j) => Link::with_inertia(l.length_m, l.width_m, l.mass_kg, j),
                None => Link::plate(l.length_m, l.width_m, l.mass_kg),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Chain::new(links)?)
    }

    /// The total length `sum L_i` (m).
    pub fn body_length_m(&self) -> f64 {
        if self.link.is_empty() {
            self.links as f64 * self.length_m
        } else {
            self.link.iter().map(|l| l.length_m).sum()
        }
    }
}

// ---------------------------------------------------------------------------------------------
// [substrate]

/// One direction's law (along each link's tangent or normal): `{ law = "viscous", c }` (3),
/// `{ law = "coulomb", mu }` (4) or `{ law = "general", mu, sigma, c, v_b }` (5), the last with
/// optional `_neg` values for `v < 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "law", rename_all = "lowercase", deny_unknown_fields)]
pub enum DirectionLaw {
    /// Viscous (3).
    Viscous {
        /// kg/s, 0 to [`MAX_VISCOUS`].
        c: f64,
    },
    /// Coulomb (4).
    Coulomb {
        /// 0 to [`MAX_COULOMB`].
        mu: f64,
    },
    /// General (5): Stribeck-weakened Coulomb plus viscous.
    General {
        /// Dynamic Coulomb coefficient (0 to [`MAX_COULOMB`]).
        mu: f64,
        /// Static (break-away) coefficient (`>= mu`).
        sigma: f64,
        /// Viscous coefficient (kg/s; default 0).
        #[serde(default)]
        c: f64,
        /// Stribeck velocity (m/s; default 0.001).
        #[serde(default = "default_v_b")]
        v_b: f64,
        /// `mu` for `v < 0` (default: `mu`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        mu_neg: Option<f64>,
        /// `sigma` for `v < 0` (default: `sigma`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sigma_neg: Option<f64>,
        /// `c` for `v < 0` (default: `c`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        c_neg: Option<f64>,
        /// `v_b` for `v < 0` (default: `v_b`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        v_b_neg: Option<f64>,
    },
}

fn default_v_b() -> f64 {
    FINE_SAND_BREAKAWAY_VELOCITY
}

impl DirectionLaw {
    /// The `resistive-friction` law, with the Coulomb-type coefficients scaled by
    /// `g / 9.81` (the laws take the weight at standard gravity, so this gives `mu m g`).
    fn law(&self, key: &str, g_scale: f64) -> Result<DirectionalLaw, MetricsError> {
        Ok(match *self {
            DirectionLaw::Viscous { c } => {
                non_negative(&format!("{key}.c"), c, MAX_VISCOUS)?;
                DirectionalLaw::Viscous { c }
            }
            DirectionLaw::Coulomb { mu } => {
                non_negative(&format!("{key}.mu"), mu, MAX_COULOMB)?;
                DirectionalLaw::Coulomb { mu: mu * g_scale }
            }
            DirectionLaw::General {
                mu,
                sigma,
                c,
                v_b,
                mu_neg,
                sigma_neg,
                c_neg,
                v_b_neg,
            } => {
                let side = |suffix: &str, mu: f64, sigma: f64, c: f64, v_b: f64| {
                    non_negative(&format!("{key}.mu{suffix}"), mu, MAX_COULOMB)?;
                    non_negative(&format!("{key}.c{suffix}"), c, MAX_VISCOUS)?;
                    positive_within(&format!("{key}.v_b{suffix}"), v_b, 1e-9, 100.0)?;
                    if !(sigma.is_finite() && sigma >= mu && sigma <= MAX_COULOMB) {
                        return Err(out_of_range(
                            format!("{key}.sigma{suffix}"),
                            fmt_num(sigma),
                            &format!("a finite number >= mu{suffix} ({mu}), at most {MAX_COULOMB}"),
                        ));
                    }
                    Ok::<_, MetricsError>(StribeckParams {
                        mu: mu * g_scale,
                        sigma: sigma * g_scale,
                        c,
                        v_b,
                    })
                };
                let positive = side("", mu, sigma, c, v_b)?;
                let negative = side(
                    "_neg",
                    mu_neg.unwrap_or(mu),
                    sigma_neg.unwrap_or(sigma),
                    c_neg.unwrap_or(c),
                    v_b_neg.unwrap_or(v_b),
                )?;
                DirectionalLaw::General(GeneralLaw { positive, negative })
            }
        })
    }
}

/// Whether a directional law resists motion at all (at gravity scale `g_scale`).
fn resists(law: &DirectionalLaw) -> bool {
    match law {
        DirectionalLaw::Viscous { c } => *c > 0.0,
        DirectionalLaw::Coulomb { mu } => *mu > 0.0,
        DirectionalLaw::General(g) => [g.positive, g.negative]
            .iter()
            .any(|p| p.mu > 0.0 || p.sigma > 0.0 || p.c > 0.0),
    }
}

fn contact_resists(law: &ContactLaw) -> bool {
    match law {
        ContactLaw::Separable { tangential, normal } => resists(tangential) || resists(normal),
        ContactLaw::FrictionCircle { mu } => *mu > 0.0,
        ContactLaw::Projected { mu_t, mu_n } => *mu_t > 0.0 || *mu_n > 0.0,
    }
}

/// `[substrate]`: a `resistive-friction` preset, or one law per direction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Substrate {
    /// A preset name (`nereis presets` lists them), e.g. `"fine-sand-single-blade-transverse"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// The law along each link's tangent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangential: Option<DirectionLaw>,
    /// The law along each link's normal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<DirectionLaw>,
    /// Accept a law with no resistance in either direction (default false). A body that no law
    /// resists starts with zero momentum, so its centre of mass stays put (zero stride).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub allow_frictionless: bool,
}

impl Default for Substrate {
    /// Viscous with `c_T = c_N = 0.22` kg/s (the paper's base coefficient, ratio 1).
    fn default() -> Self {
        Self::viscous(0.22, 0.22)
    }
}

impl Substrate {
    /// Viscous (3) in both directions (kg/s).
    pub fn viscous(c_t: f64, c_n: f64) -> Self {
        Self::directions(
            DirectionLaw::Viscous { c: c_t },
            DirectionLaw::Viscous { c: c_n },
        )
    }

    /// The Coulomb box law (4).
    pub fn coulomb_box(mu_t: f64, mu_n: f64) -> Self {
        Self::directions(
            DirectionLaw::Coulomb { mu: mu_t },
            DirectionLaw::Coulomb { mu: mu_n },
        )
    }

    /// One law per direction.
    pub fn directions(tangential: DirectionLaw, normal: DirectionLaw) -> Self {
        Self {
            preset: None,
            tangential: Some(tangential),
            normal: Some(normal),
            allow_frictionless: false,
        }
    }

    /// A named preset.
    pub fn preset(name: impl Into<String>) -> Self {
        Self {
            preset: Some(name.into()),
            tangential: None,
            normal: None,
            allow_frictionless: false,
        }
    }

    /// A short label: `viscous` or `coulomb-box` (the same law type both ways), the preset's
    /// name, or `custom`.
    pub fn label(&self) -> &str {
        match (&self.preset, &self.tangential, &self.normal) {
            (Some(name), _, _) => name,
            (None, Some(DirectionLaw::Viscous { .. }), Some(DirectionLaw::Viscous { .. })) => {
                "viscous"
            }
            (None, Some(DirectionLaw::Coulomb { .. }), Some(DirectionLaw::Coulomb { .. })) => {
                "coulomb-box"
            }
            _ => "custom",
        }
    }

    /// `c_t / c_n` or `mu_t / mu_n` for the viscous and Coulomb box forms (`None` otherwise).
    pub fn ratio(&self) -> Option<f64> {
        match (&self.preset, &self.tangential, &self.normal) {
            (None, Some(DirectionLaw::Viscous { c: t }), Some(DirectionLaw::Viscous { c: n }))
            | (
                None,
                Some(DirectionLaw::Coulomb { mu: t }),
                Some(DirectionLaw::Coulomb { mu: n }),
            ) => Some(t / n),
            _ => None,
        }
    }

    /// Sets the anisotropy ratio `r` of a viscous or Coulomb box substrate keeping the smaller
    /// coefficient `s`: `(t, n) = (r s, s)` for `r >= 1`, `(s, s / r)` for `r < 1` (with a base
    /// of 0.22 both ways, the paper's study: `c_N = 0.22` above ratio 1, `c_T = 0.22` below).
    ///
    /// # Errors
    /// [`MetricsError::OutOfRange`] for a ratio that is not finite and positive,
    /// [`MetricsError::Conflict`] for another form of substrate.
    pub fn set_ratio(&mut self, r: f64) -> Result<(), MetricsError> {
        if !(r.is_finite() && r > 0.0) {
            return Err(out_of_range("law.ratio", fmt_num(r), "a finite number > 0"));
        }
        let label = self.label().to_owned();
        match (&mut self.tangential, &mut self.normal) {
            (Some(DirectionLaw::Viscous { c: t }), Some(DirectionLaw::Viscous { c: n }))
            | (Some(DirectionLaw::Coulomb { mu: t }), Some(DirectionLaw::Coulomb { mu: n }))
                if self.preset.is_none() =>
            {
                let s = t.min(*n);
                (*t, *n) = if r >= 1.0 { (r * s, s) } else { (s, s / r) };
                Ok(())
            }
            _ => Err(conflict(
                "law.ratio",
                format!("needs a viscous or Coulomb box substrate, not `{label}`"),
            )),
        }
    }

    /// Checks the form and every coefficient (at standard gravity).
    ///
    /// # Errors
    /// As [`Substrate::contact_law`].
    pub fn validate(&self, key: &str) -> Result<(), MetricsError> {
        self.contact_law(key, STANDARD_GRAVITY).map(|_| ())
    }

    /// The contact law at gravity `g` (m/s^2): the Coulomb-type coefficients are scaled by
    /// `g / 9.81` since `resistive-friction` takes the weight at standard gravity.
    ///
    /// # Errors
    /// [`MetricsError::Conflict`] for a preset together with per-direction laws, or a missing
    /// direction; [`MetricsError::OutOfRange`] for a coefficient out of its range;
    /// [`MetricsError::Friction`] for an unknown preset.
    pub fn contact_law(&self, key: &str, g: f64) -> Result<ContactLaw, MetricsError> {
        let scale = g / STANDARD_GRAVITY;
        match (&self.preset, &self.tangential, &self.normal) {
            (Some(name), None, None) => {
                let preset = Preset::from_name(name)
                    .map_err(|e| conflict(format!("{key}.preset"), e.to_string()))?;
                Ok(match preset.contact_law() {
                    ContactLaw::Separable { tangential, normal } => {
                        let sc = |d: DirectionalLaw| match d {
                            DirectionalLaw::Coulomb { mu } => {
                                DirectionalLaw::Coulomb { mu: mu * scale }
                            }
                            DirectionalLaw::General(GeneralLaw { positive, negative }) => {
                                let s = |p: StribeckParams| StribeckParams {
                                    mu: p.mu * scale,
                                    sigma: p.sigma * scale,
                                    ..p
                                };
                                DirectionalLaw::General(GeneralLaw {
                                    positive: s(positive),
                                    negative: s(negative),
                                })
                            }
                            v => v,
                        };
                        ContactLaw::Separable {
                            tangential: sc(tangential),
                            normal: sc(normal),
                        }
                    }
                    other => other,
                })
            }
            (None, Some(t), Some(n)) => {
                let tangential = t.law(&format!("{key}.tangential"), scale)?;
                let normal = n.law(&format!("{key}.normal"), scale)?;
                Ok(ContactLaw::separable(tangential, normal)?)
            }
            (Some(_), _, _) => Err(conflict(
                key,
                "expected either preset or tangential and normal, not both",
            )),
            (None, _, _) => Err(conflict(
                key,
                "expected preset = \"NAME\" (see `nereis presets`), or both \
                 tangential = { law = ... } and normal = { law = ... }",
            )),
        }
    }
}

/// Shorthand for the common substrates (converts into [`Substrate`], the schema's form).
#[derive(Clone, Debug, PartialEq)]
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
    /// A named preset of `resistive-friction`.
    Preset {
        /// The preset's kebab-case name.
        name: String,
    },
}

impl From<Law> for Substrate {
    fn from(law: Law) -> Self {
        match law {
            Law::Viscous { c_t, c_n } => Substrate::viscous(c_t, c_n),
            Law::CoulombBox { mu_t, mu_n } => Substrate::coulomb_box(mu_t, mu_n),
            Law::Preset { name } => Substrate::preset(name),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// [gait]

/// The gait kinds of a scenario, spelled one way everywhere: `forward`, `turning`, `rotation`,
/// `parking` (the paper's (6)-(8), as [`GaitKind::name`]), `serpenoid`, `table`, `cpg`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum GaitName {
    /// (6), `psi = 0`.
    #[default]
    Forward,
    /// (6), `psi != 0`.
    Turning,
    /// (7), odd N.
    Rotation,
    /// (8), odd N.
    Parking,
    /// A travelling wave of `wavelengths` body waves: (6) with `phi_lag = 2 pi k / N`.
    Serpenoid,
    /// Per-joint amplitudes, phases and offsets.
    Table,
    /// The central pattern generator (`gaits::Cpg`, constants in `[gait.cpg]`): coupled phase
    /// oscillators converging to the turning gait (6) with the amplitude, frequency, phase lag
    /// and offset given; stepped by a closed loop (`[control]`).
    Cpg,
}

impl GaitName {
    /// The one spelling.
    pub fn name(self) -> &'static str {
        match self {
            GaitName::Forward => "forward",
            GaitName::Turning => "turning",
            GaitName::Rotation => "rotation",
            GaitName::Parking => "parking",
            GaitName::Serpenoid => "serpenoid",
            GaitName::Table => "table",
            GaitName::Cpg => "cpg",
        }
    }

    /// The paper's kind, for (6)-(8).
    pub fn paper_kind(self) -> Option<GaitKind> {
        match self {
            GaitName::Forward => Some(GaitKind::Forward),
            GaitName::Turning => Some(GaitKind::Turning),
            GaitName::Rotation => Some(GaitKind::InPlaceRotation),
            GaitName::Parking => Some(GaitKind::ParallelParking),
            _ => None,
        }
    }
}

impl From<GaitKind> for GaitName {
    fn from(k: GaitKind) -> Self {
        match k {
            GaitKind::Forward => GaitName::Forward,
            GaitKind::Turning => GaitName::Turning,
            GaitKind::InPlaceRotation => GaitName::Rotation,
            GaitKind::ParallelParking => GaitName::Parking,
        }
    }
}

impl std::fmt::Display for GaitName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Which way a serpenoid's crest travels along the body.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Travel {
    /// From the tail (link 1) to the head (link N): `phi_lag > 0` in (6) (the default).
    #[default]
    TailToHead,
    /// From the head to the tail: `phi_lag < 0`.
    HeadToTail,
}

/// `[gait]`: one of [`GaitName`]'s kinds and its parameters (the fields that do not belong to
/// the kind must be absent from a file).
///
/// * `forward`, `turning`, `rotation`, `parking`: `amplitude_deg` `A`, `frequency_hz` `f`
///   (default 1), the phase lag as `phase_lag_rad` or text `phase_lag` (`"2pi/N"`, `"pi/4"`;
///   default `2 pi / N`), `offset_deg` `psi` (default 0; 0 for forward).
/// * `serpenoid`: `amplitude_deg`, `frequency_hz`, `wavelengths` `k` (body waves along the
///   chain, default 1; 0 to N/2), `direction`, `offset_deg`:
///   `phi_i = A sin(2 pi f t + (N - i) phi_lag) + psi` with `phi_lag = +-2 pi k / N`.
/// * `table`: `frequency_hz`, `amplitudes_deg` `A_i`, `phases_rad` `c_i`, `offsets_deg` `d_i`
///   (default zeros), one per joint `i = 1..N-1`: `phi_i = A_i sin(2 pi f t + c_i) + d_i`.
/// * any kind: `ramp_s`, a smooth start over that many seconds ([`gaits::Ramped`]).
///
/// Bounds: amplitudes 0 to [`MAX_ANGLE_DEG`], |offsets| up to [`MAX_ANGLE_DEG`], |phase lag| up
/// to [`MAX_PHASE_LAG_RAD`], |table phases| up to [`MAX_TABLE_PHASE_RAD`], `0 < f <=`
/// [`MAX_FREQUENCY_HZ`], `0 < ramp_s <= 1e4`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GaitRepr", into = "GaitRepr")]
pub struct GaitSpec {
    /// Which gait (default forward).
    pub kind: GaitName,
    /// Amplitude `A` (deg; paper kinds and serpenoid).
    pub amplitude_deg: f64,
    /// Frequency `f` (Hz; default 1).
    pub frequency_hz: f64,
    /// Phase lag `phi_lag` (rad; paper kinds; `None` with no `phase_lag` text is `2 pi / N`).
    pub phase_lag_rad: Option<f64>,
    /// The phase lag as text (`"2pi/N"`, `"pi/4"`, `"0.5"`), exclusive with `phase_lag_rad`.
    pub phase_lag: Option<String>,
    /// Offset `psi` (deg; paper kinds and serpenoid; default 0).
    pub offset_deg: f64,
    /// Body waves along the chain (serpenoid; default 1).
    pub wavelengths: f64,
    /// Direction of the wave (serpenoid; default tail to head).
    pub direction: Travel,
    /// Per-joint amplitudes `A_i` (deg; table).
    pub amplitudes_deg: Vec<f64>,
    /// Per-joint phases `c_i` (rad; table).
    pub phases_rad: Vec<f64>,
    /// Per-joint offsets `d_i` (deg; table; empty is zeros).
    pub offsets_deg: Vec<f64>,
    /// Smooth start over this many seconds (default none).
    pub ramp_s: Option<f64>,
    /// The CPG's constants (kind cpg; `[gait.cpg]`, defaults as [`CpgSpec`]).
    pub cpg: CpgSpec,
}

/// The file form of [`GaitSpec`].
#[derive(Clone, Debug, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(rename = "Gait")]
struct GaitRepr {
    /// forward | turning | rotation | parking | serpenoid | table (default forward).
    #[serde(default)]
    kind: GaitName,
    /// Amplitude A (deg): forward, turning, rotation, parking, serpenoid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    amplitude_deg: Option<f64>,
    /// Frequency f (Hz; default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    frequency_hz: Option<f64>,
    /// Phase lag (rad): forward, turning, rotation, parking (default 2 pi / N).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    phase_lag_rad: Option<f64>,
    /// Phase lag as text: "2pi/N", "pi/4", "0.5".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    phase_lag: Option<String>,
    /// Offset psi (deg; default 0): turning, rotation, parking, serpenoid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    offset_deg: Option<f64>,
    /// Body waves along the chain (serpenoid; default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    wavelengths: Option<f64>,
    /// "tail-to-head" (default) or "head-to-tail" (serpenoid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    direction: Option<Travel>,
    /// Per-joint amplitudes A_i (deg; table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    amplitudes_deg: Option<Vec<f64>>,
    /// Per-joint phases c_i (rad; table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    phases_rad: Option<Vec<f64>>,
    /// Per-joint offsets d_i (deg; table; default zeros).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    offsets_deg: Option<Vec<f64>>,
    /// Smooth start over this many seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ramp_s: Option<f64>,
    /// The CPG's constants (kind cpg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cpg: Option<CpgSpec>,
}

impl TryFrom<GaitRepr> for GaitSpec {
    type Error = String;
    fn try_from(g: GaitRepr) -> Result<Self, String> {
        let kind = g.kind;
        let only = |given: bool, key: &str, kinds: &str| {
            if given {
                Err(format!(
                    "gait.{key}: not a parameter of kind = \"{kind}\" (only of {kinds})"
                ))
            } else {
                Ok(())
            }
        };
        let paper = kind.paper_kind().is_some() || kind == GaitName::Cpg;
        let table = kind == GaitName::Table;
        let serpenoid = kind == GaitName::Serpenoid;
        only(kind != GaitName::Cpg && g.cpg.is_some(), "cpg", "cpg")?;
        only(
            !paper && (g.phase_lag_rad.is_some() || g.phase_lag.is_some()),
            if g.phase_lag.is_some() {
                "phase_lag"
            } else {
                "phase_lag_rad"
            },
            "forward, turning, rotation, parking",
        )?;
        only(
            !serpenoid && g.wavelengths.is_some(),
            "wavelengths",
            "serpenoid",
        )?;
        only(
            !serpenoid && g.direction.is_some(),
            "direction",
            "serpenoid",
        )?;
        for (given, key) in [
            (g.amplitudes_deg.is_some(), "amplitudes_deg"),
            (g.phases_rad.is_some(), "phases_rad"),
            (g.offsets_deg.is_some(), "offsets_deg"),
        ] {
            only(!table && given, key, "table")?;
        }
        only(
            table && g.amplitude_deg.is_some(),
            "amplitude_deg",
            "the other kinds; a table gives amplitudes_deg",
        )?;
        only(
            table && g.offset_deg.is_some(),
            "offset_deg",
            "the other kinds; a table gives offsets_deg",
        )?;
        if g.phase_lag_rad.is_some() && g.phase_lag.is_some() {
            return Err("gait: expected phase_lag_rad or phase_lag, not both".into());
        }
        let amplitude_deg = match (table, g.amplitude_deg) {
            (true, _) => 0.0,
            (false, Some(a)) => a,
            (false, None) => {
                return Err(format!(
                    "gait: missing field `amplitude_deg` (required for kind = \"{kind}\")"
                ));
            }
        };
        if table && (g.amplitudes_deg.is_none() || g.phases_rad.is_none()) {
            return Err(
                "gait: kind = \"table\" needs amplitudes_deg and phases_rad (one per joint)".into(),
            );
        }
        Ok(GaitSpec {
            kind,
            amplitude_deg,
            frequency_hz: g.frequency_hz.unwrap_or(1.0),
            phase_lag_rad: g.phase_lag_rad,
            phase_lag: g.phase_lag,
            offset_deg: g.offset_deg.unwrap_or(0.0),
            wavelengths: g.wavelengths.unwrap_or(1.0),
            direction: g.direction.unwrap_or_default(),
            amplitudes_deg: g.amplitudes_deg.unwrap_or_default(),
            phases_rad: g.phases_rad.unwrap_or_default(),
            offsets_deg: g.offsets_deg.unwrap_or_default(),
            ramp_s: g.ramp_s,
            cpg: g.cpg.unwrap_or_default(),
        })
    }
}

impl From<GaitSpec> for GaitRepr {
    fn from(g: GaitSpec) -> Self {
        let paper = g.kind.paper_kind().is_some() || g.kind == GaitName::Cpg;
        let table = g.kind == GaitName::Table;
        let serpenoid = g.kind == GaitName::Serpenoid;
        GaitRepr {
            cpg: (g.kind == GaitName::Cpg).then_some(g.cpg),
            kind: g.kind,
            amplitude_deg: (!table).then_some(g.amplitude_deg),
            frequency_hz: Some(g.frequency_hz),
            phase_lag_rad: if paper { g.phase_lag_rad } else { None },
            phase_lag: if paper { g.phase_lag } else { None },
            offset_deg: (!table).then_some(g.offset_deg),
            wavelengths: serpenoid.then_some(g.wavelengths),
            direction: serpenoid.then_some(g.direction),
            amplitudes_deg: table.then_some(g.amplitudes_deg.clone()),
            phases_rad: table.then_some(g.phases_rad.clone()),
            offsets_deg: table.then_some(g.offsets_deg),
            ramp_s: g.ramp_s,
        }
    }
}

impl JsonSchema for GaitSpec {
    fn schema_name() -> Cow<'static, str> {
        GaitRepr::schema_name()
    }
    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        GaitRepr::json_schema(generator)
    }
}

impl Default for GaitSpec {
    /// The paper's forward gait: A = 30 deg, f = 1 Hz, one wavelength.
    fn default() -> Self {
        Self::paper(GaitKind::Forward, 30.0)
    }
}

/// Parses a phase lag written as text: a number (rad), `pi`, `K pi`, `pi/D`, `K pi/D`, where
/// `D` is a number or `N` (the link count); `*` and spaces are allowed (`"2*pi/N"`). `None` for
/// anything else, a zero or non-finite divisor (`"pi/inf"`), or a result beyond
/// [`MAX_PHASE_LAG_RAD`] in magnitude (`"1e300pi"`).
pub fn parse_phase_lag(text: &str, links: usize) -> Option<f64> {
    if text.len() > 64 {
        return None;
    }
    let s: String = text
        .chars()
        .filter(|c| !c.is_whitespace() && *c != '*')
        .collect();
    let ok = |x: f64| (x.is_finite() && x.abs() <= MAX_PHASE_LAG_RAD).then_some(x);
    if let Ok(x) = s.parse::<f64>() {
        return ok(x);
    }
    let (num, den) = match s.split_once('/') {
        Some((a, b)) => (a, Some(b)),
        None => (s.as_str(), None),
    };
    let coef = num.strip_suffix("pi")?;
    let coef = match coef {
        "" | "+" => 1.0,
        "-" => -1.0,
        c => c.parse::<f64>().ok()?,
    };
    let den = match den {
        None => 1.0,
        Some("N") | Some("n") => links as f64,
        Some(d) => d.parse::<f64>().ok()?,
    };
    if !(coef.is_finite() && den.is_finite() && den != 0.0) {
        return None;
    }
    ok(coef * PI / den)
}

impl GaitSpec {
    /// One of the paper's gaits at amplitude `A` (deg), 1 Hz, one wavelength, no offset.
    pub fn paper(kind: GaitKind, amplitude_deg: f64) -> Self {
        Self {
            kind: kind.into(),
            amplitude_deg,
            frequency_hz: 1.0,
            phase_lag_rad: None,
            phase_lag: None,
            offset_deg: 0.0,
            wavelengths: 1.0,
            direction: Travel::TailToHead,
            amplitudes_deg: Vec::new(),
            phases_rad: Vec::new(),
            offsets_deg: Vec::new(),
            ramp_s: None,
            cpg: CpgSpec::default(),
        }
    }

    /// A serpenoid of `wavelengths` body waves.
    pub fn serpenoid(
        amplitude_deg: f64,
        frequency_hz: f64,
        wavelengths: f64,
        direction: Travel,
    ) -> Self {
        Self {
            kind: GaitName::Serpenoid,
            frequency_hz,
            wavelengths,
            direction,
            ..Self::paper(GaitKind::Forward, amplitude_deg)
        }
    }

    /// A table gait (amplitudes and offsets in deg, phases in rad, one per joint).
    pub fn table(
        frequency_hz: f64,
        amplitudes_deg: Vec<f64>,
        phases_rad: Vec<f64>,
        offsets_deg: Vec<f64>,
    ) -> Self {
        Self {
            kind: GaitName::Table,
            amplitude_deg: 0.0,
            frequency_hz,
            amplitudes_deg,
            phases_rad,
            offsets_deg,
            ..Self::paper(GaitKind::Forward, 0.0)
        }
    }

    /// The phase lag between neighbouring joints on a `links`-link robot (rad): the paper kinds'
    /// setting (default `2 pi / N`), the serpenoid's `+-2 pi k / N`, or for a table
    /// `c_1 - c_2` (0 with one joint). An unparsable text gives NaN ([`GaitSpec::validate`]
    /// reports it).
    pub fn phase_lag_for(&self, links: usize) -> f64 {
        match self.kind {
            GaitName::Serpenoid => {
                let lag = TAU * self.wavelengths / links as f64;
                match self.direction {
                    Travel::TailToHead => lag,
                    Travel::HeadToTail => -lag,
                }
            }
            GaitName::Table => match self.phases_rad.as_slice() {
                [c1, c2, ..] => c1 - c2,
                _ => 0.0,
            },
            _ => match (&self.phase_lag_rad, &self.phase_lag) {
                (Some(x), _) => *x,
                (None, Some(text)) => parse_phase_lag(text, links).unwrap_or(f64::NAN),
                (None, None) => one_wavelength_phase_lag(links),
            },
        }
    }

    /// The amplitude shown in results (deg): `A`, or a table's largest `A_i`.
    pub fn summary_amplitude_deg(&self) -> f64 {
        if self.kind == GaitName::Table {
            self.amplitudes_deg.iter().copied().fold(0.0, f64::max)
        } else {
            self.amplitude_deg
        }
    }

    /// The offset shown in results (deg): `psi`, or a table's mean `d_i`.
    pub fn summary_offset_deg(&self) -> f64 {
        if self.kind == GaitName::Table {
            if self.offsets_deg.is_empty() {
                0.0
            } else {
                self.offsets_deg.iter().sum::<f64>() / self.offsets_deg.len() as f64
            }
        } else {
            self.offset_deg
        }
    }

    /// Checks every range for a `links`-link robot; errors name the dotted key.
    ///
    /// # Errors
    /// [`MetricsError::OutOfRange`] or [`MetricsError::Conflict`].
    pub fn validate(&self, links: usize) -> Result<(), MetricsError> {
        positive_within(
            "gait.frequency_hz",
            self.frequency_hz,
            1e-6,
            MAX_FREQUENCY_HZ,
        )?;
        if let Some(r) = self.ramp_s {
            positive_within("gait.ramp_s", r, 1e-6, 1e4)?;
        }
        if self.kind == GaitName::Cpg {
            self.cpg.validate()?;
        }
        let joints = links.saturating_sub(1);
        match self.kind {
            GaitName::Table => {
                for (key, list, bound, unit) in [
                    ("amplitudes_deg", &self.amplitudes_deg, MAX_ANGLE_DEG, "deg"),
                    ("phases_rad", &self.phases_rad, MAX_TABLE_PHASE_RAD, "rad"),
                    ("offsets_deg", &self.offsets_deg, MAX_ANGLE_DEG, "deg"),
                ] {
                    if key == "offsets_deg" && list.is_empty() {
                        continue;
                    }
                    if list.len() != joints {
                        return Err(conflict(
                            format!("gait.{key}"),
                            format!(
                                "{} values, expected one per joint: {joints} for {links} links",
                                list.len()
                            ),
                        ));
                    }
                    for (i, &x) in list.iter().enumerate() {
                        let k = format!("gait.{key}[{i}]");
                        if key == "amplitudes_deg" {
                            within(&k, x, 0.0, bound)?;
                        } else if !(x.is_finite() && x.abs() <= bound) {
                            return Err(out_of_range(
                                k,
                                fmt_num(x),
                                &format!("a finite number from -{bound} to {bound} {unit}"),
                            ));
                        }
                    }
                }
            }
            _ => {
                within("gait.amplitude_deg", self.amplitude_deg, 0.0, MAX_ANGLE_DEG)?;
                if !(self.offset_deg.is_finite() && self.offset_deg.abs() <= MAX_ANGLE_DEG) {
                    return Err(out_of_range(
                        "gait.offset_deg",
                        fmt_num(self.offset_deg),
                        &format!("a finite number from -{MAX_ANGLE_DEG} to {MAX_ANGLE_DEG} deg"),
                    ));
                }
            }
        }
        match self.kind {
            GaitName::Serpenoid => {
                within(
                    "gait.wavelengths",
                    self.wavelengths,
                    0.0,
                    links as f64 / 2.0,
                )?;
            }
            GaitName::Table => {}
            _ => {
                if let Some(text) = &self.phase_lag
                    && parse_phase_lag(text, links).is_none()
                {
                    return Err(out_of_range(
                        "gait.phase_lag",
                        format!("{text:?}"),
                        &format!(
                            "a number (rad) or a multiple of pi such as \"2pi/N\" or \"pi/4\", \
                             within +-{MAX_PHASE_LAG_RAD:.4} rad"
                        ),
                    ));
                }
                if let Some(x) = self.phase_lag_rad
                    && !(x.is_finite() && x.abs() <= MAX_PHASE_LAG_RAD)
                {
                    return Err(out_of_range(
                        "gait.phase_lag_rad",
                        fmt_num(x),
                        &format!(
                            "a finite number from -{MAX_PHASE_LAG_RAD:.4} to {MAX_PHASE_LAG_RAD:.4}"
                        ),
                    ));
                }
                if self.kind == GaitName::Forward && self.offset_deg != 0.0 {
                    return Err(out_of_range(
                        "gait.offset_deg",
                        fmt_num(self.offset_deg),
                        "0 for kind = \"forward\" (use kind = \"turning\" for an offset)",
                    ));
                }
                if matches!(self.kind, GaitName::Rotation | GaitName::Parking)
                    && links.is_multiple_of(2)
                {
                    return Err(out_of_range(
                        "robot.links",
                        links,
                        "an odd number for the rotation and parking gaits",
                    ));
                }
            }
        }
        Ok(())
    }

    /// One of the paper's gaits (6)-(8) on a `links`-link robot, without the ramp. A serpenoid
    /// is (6) with its phase lag, so it is returned as the turning (or forward) gait.
    ///
    /// # Errors
    /// [`MetricsError::Conflict`] for a table gait (use [`GaitSpec::trajectory`]), the range
    /// errors of [`GaitSpec::validate`], and [`MetricsError::Gait`].
    pub fn gait(&self, links: usize) -> Result<PaperGait, MetricsError> {
        self.validate(links)?;
        let kind = match self.kind.paper_kind() {
            Some(k) => k,
            None if matches!(self.kind, GaitName::Serpenoid | GaitName::Cpg) => {
                if self.offset_deg == 0.0 {
                    GaitKind::Forward
                } else {
                    GaitKind::Turning
                }
            }
            None => {
                return Err(conflict(
                    "gait.kind",
                    "a table gait is not one of the paper's gaits (6)-(8)",
                ));
            }
        };
        let params = GaitParams {
            amplitude_rad: self.amplitude_deg.to_radians(),
            frequency_hz: self.frequency_hz,
            phase_lag_rad: self.phase_lag_for(links),
            offset_rad: self.offset_deg.to_radians(),
        };
        Ok(PaperGait::new(kind, links, params)?)
    }

    /// The gait's wave direction, `S_L`'s sign reference: (6)-(8) and the serpenoid as
    /// [`PaperGait::wave_direction`]; a table by the sign of the mean wrapped phase difference
    /// `c_i - c_{i+1}` (> 0: towards link N; `None` if 0 or a single joint).
    pub fn wave_direction(&self, links: usize) -> Result<Option<WaveDirection>, MetricsError> {
        if self.kind != GaitName::Table {
            return Ok(self.gait(links)?.wave_direction());
        }
        let diffs: Vec<f64> = self
            .phases_rad
            .windows(2)
            .map(|w| {
                let d = (w[0] - w[1]).rem_euclid(TAU);
                if d > PI { d - TAU } else { d }
            })
            .collect();
        if diffs.is_empty() {
            return Ok(None);
        }
        let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
        Ok(if mean > 1e-12 {
            Some(WaveDirection::TowardsLinkN)
        } else if mean < -1e-12 {
            Some(WaveDirection::TowardsLink1)
        } else {
            None
        })
    }

    /// The whole shape trajectory on a `links`-link robot, the ramp included. A ramped gait
    /// reports the period of the wave it ramps into (it is periodic once the ramp is over), so
    /// cycle metrics apply; the steady-state detection discards the ramp's cycles.
    ///
    /// # Errors
    /// As [`GaitSpec::gait`] and [`GaitSpec::validate`].
    pub fn trajectory(
        &self,
        links: usize,
    ) -> Result<Box<dyn ShapeTrajectory + Send + Sync>, MetricsError> {
        self.validate(links)?;
        if self.kind == GaitName::Cpg {
            return Err(conflict(
                "gait.kind",
                "\"cpg\" is stepped by a closed loop: add a [control] section and run it with \
                 `nereis simulate` (steady-state cycles need a periodic gait)",
            ));
        }
        let base: Box<dyn ShapeTrajectory + Send + Sync> = if self.kind == GaitName::Table {
            let offsets = if self.offsets_deg.is_empty() {
                vec![0.0; links - 1]
            } else {
                self.offsets_deg.clone()
            };
            Box::new(Serpenoid::from_table_deg(
                self.frequency_hz,
                &self.amplitudes_deg,
                &self.phases_rad,
                &offsets,
            )?)
        } else {
            Box::new(self.gait(links)?)
        };
        Ok(match self.ramp_s {
            None => base,
            Some(r) => {
                let period = base.period();
                Box::new(Periodic {
                    inner: Ramped::over_seconds(base, r)?,
                    period,
                })
            }
        })
    }
}

/// A ramped trajectory that reports the period of the wave it ramps into.
struct Periodic<T> {
    inner: Ramped<T>,
    period: Option<f64>,
}

impl<T: ShapeTrajectory> ShapeTrajectory for Periodic<T> {
    fn joint_count(&self) -> usize {
        self.inner.joint_count()
    }
    fn period(&self) -> Option<f64> {
        self.period
    }
    fn evaluate(
        &self,
        t: f64,
        angles: &mut [f64],
        velocities: &mut [f64],
        accelerations: &mut [f64],
    ) -> Result<(), GaitError> {
        self.inner.evaluate(t, angles, velocities, accelerations)
    }
    fn angles(&self, t: f64, angles: &mut [f64]) -> Result<(), GaitError> {
        self.inner.angles(t, angles)
    }
}

// ---------------------------------------------------------------------------------------------
// [start]

/// What `[start] pose`'s angle sets.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Heading {
    /// The heading of the central link (`Pose` of `chain-dynamics`).
    CentralLink,
    /// The heading of the body axis at `t = 0`, the unit vector of `sum_i L_i t_i` (model page
    /// §8); the default. A straight-line gait then crawls along the angle given (the paper
    /// robot along +x for `pose = [0, 0, 0]`).
    #[default]
    MeanAxis,
}

/// How the body moves at `t = 0`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum StartVelocity {
    /// The central link at rest (the default).
    #[default]
    Rest,
    /// Zero body momentum (the shape's motion does not push the body).
    ZeroMomentum,
}

/// `[start]`: where and how the robot starts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Start {
    /// `[x, y, theta]` (m, m, rad; default `[0, 0, 0]`): the central link's centre and the
    /// angle of `heading`.
    #[serde(default, deserialize_with = "crate::fixed::array")]
    pub pose: [f64; 3],
    /// What the angle sets (default mean-axis).
    #[serde(default)]
    pub heading: Heading,
    /// Initial velocity (default rest; the quasi-static model has none).
    #[serde(default)]
    pub velocity: StartVelocity,
}

impl Default for Start {
    fn default() -> Self {
        Self {
            pose: [0.0; 3],
            heading: Heading::MeanAxis,
            velocity: StartVelocity::Rest,
        }
    }
}

impl Start {
    fn validate(&self) -> Result<(), MetricsError> {
        for (i, x) in self.pose[..2].iter().enumerate() {
            within(
                &format!("start.pose[{i}]"),
                *x,
                -MAX_START_POSITION_M,
                MAX_START_POSITION_M,
            )?;
        }
        within("start.pose[2]", self.pose[2], -1e3 * TAU, 1e3 * TAU)
    }
}

/// The angle of `sum_i L_i t_i` at `t = 0` in the central link's frame (rad).
fn body_axis_angle(chain: &Chain, gait: &dyn ShapeTrajectory) -> Result<f64, MetricsError> {
    let mut phi = vec![0.0; chain.link_count() - 1];
    gait.angles(0.0, &mut phi)?;
    Ok(chain.body_axis_angle(&phi)?)
}

// ---------------------------------------------------------------------------------------------
// [simulation]

/// Which model of the dynamics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    /// Full dynamics ([`Simulation`]; the default).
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

/// `[simulation]`: the model, its accuracy (every field of `chain-dynamics`' [`Accuracy`]),
/// the steady-state options ([`SteadyOptions`]) and gravity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSpec {
    /// `dynamic` or `quasi-static` (default dynamic).
    pub model: ModelKind,
    /// Relative tolerance of the error-controlled integrator (1e-12 to 0.1; default: none, fixed
    /// steps). Set it (e.g. 5e-7, [`Accuracy::DEFAULT_TOLERANCE`]) for robots and gaits far from
    /// the paper's, where the fixed-step defaults were not tuned; see [`Accuracy`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// Fixed time steps per gait cycle (default: chosen from the law, see [`Accuracy`]; 4 to 1e6).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps_per_cycle: Option<usize>,
    /// Fixed time step for gaits without a period (s; default: from the gait's time scale).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_step: Option<f64>,
    /// Half-width of the linear ramp replacing `sgn` at zero velocity (m/s; default 1e-5 with
    /// fixed steps, scaled with the tolerance under error control).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub regularization: Option<f64>,
    /// Newton stopping tolerance on the velocity update (m/s; default 1e-9).
    pub newton_tolerance: f64,
    /// Newton iterations allowed per step (default 60).
    pub max_newton_iterations: usize,
    /// Cycle cap (default 40).
    pub max_cycles: usize,
    /// Fewest cycles before steady (default 3).
    pub min_cycles: usize,
    /// Relative cycle-to-cycle agreement that counts as the steady state (default 1e-3; not an
    /// integration error: see `tolerance`). The key `rtol` is read too.
    #[serde(alias = "rtol")]
    pub cycle_rtol: f64,
    /// Absolute tolerance on the stride and lateral displacement (body lengths; default 1e-6).
    pub atol_stride: f64,
    /// Absolute tolerance on the power (W; default 1e-9).
    pub atol_power: f64,
    /// Absolute tolerance on the head-link force (N; default 1e-9).
    pub atol_force: f64,
    /// Absolute tolerance on the heading change (rad; default 1e-6).
    pub atol_heading: f64,
    /// Successive agreeing comparisons needed (default 2).
    pub consecutive: usize,
    /// Gravity (m/s^2; default 9.81; 0 to [`MAX_GRAVITY`]): the weight `m g` the Coulomb-type
    /// laws take. The efficiency's `k = m N g / T` keeps standard gravity.
    pub gravity_m_per_s2: f64,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        let a = Accuracy::default();
        let s = SteadyOptions::default();
        Self {
            model: ModelKind::Dynamic,
            tolerance: a.tolerance,
            steps_per_cycle: a.steps_per_cycle,
            time_step: a.time_step,
            regularization: a.regularization.map(|r| r.velocity_scale()),
            newton_tolerance: a.newton_tolerance,
            max_newton_iterations: a.max_newton_iterations,
            max_cycles: s.max_cycles,
            min_cycles: s.min_cycles,
            cycle_rtol: s.cycle_rtol,
            atol_stride: s.atol_stride,
            atol_power: s.atol_power,
            atol_force: s.atol_force,
            atol_heading: s.atol_heading,
            consecutive: s.consecutive,
            gravity_m_per_s2: STANDARD_GRAVITY,
        }
    }
}

impl SimulationSpec {
    /// The chain-dynamics accuracy settings (the one place `[simulation]` maps onto
    /// [`Accuracy`]).
    ///
    /// # Errors
    /// [`MetricsError::OutOfRange`] naming the key.
    pub fn accuracy(&self) -> Result<Accuracy, MetricsError> {
        if let Some(n) = self.steps_per_cycle
            && !(4..=1_000_000).contains(&n)
        {
            return Err(out_of_range(
                "simulation.steps_per_cycle",
                n,
                "a whole number from 4 to 1000000",
            ));
        }
        if let Some(tol) = self.tolerance {
            positive_within("simulation.tolerance", tol, 1e-12, 0.1)?;
        }
        if let Some(h) = self.time_step {
            positive_within("simulation.time_step", h, 1e-9, 10.0)?;
        }
        if let Some(eps) = self.regularization {
            positive_within("simulation.regularization", eps, 1e-12, 1.0)?;
        }
        positive_within(
            "simulation.newton_tolerance",
            self.newton_tolerance,
            1e-15,
            1.0,
        )?;
        if !(1..=10_000).contains(&self.max_newton_iterations) {
            return Err(out_of_range(
                "simulation.max_newton_iterations",
                self.max_newton_iterations,
                "a whole number from 1 to 10000",
            ));
        }
        Ok(Accuracy {
            tolerance: self.tolerance,
            steps_per_cycle: self.steps_per_cycle,
            time_step: self.time_step,
            regularization: self.regularization.map(Regularization::new).transpose()?,
            newton_tolerance: self.newton_tolerance,
            max_newton_iterations: self.max_newton_iterations,
        })
    }

    /// The steady-state options.
    pub fn steady(&self) -> SteadyOptions {
        SteadyOptions {
            max_cycles: self.max_cycles,
            min_cycles: self.min_cycles,
            cycle_rtol: self.cycle_rtol,
            atol_stride: self.atol_stride,
            atol_power: self.atol_power,
            atol_force: self.atol_force,
            atol_heading: self.atol_heading,
            consecutive: self.consecutive,
        }
    }

    /// These settings with the steady-state options `s`.
    pub fn with_steady(self, s: SteadyOptions) -> Self {
        Self {
            max_cycles: s.max_cycles,
            min_cycles: s.min_cycles,
            cycle_rtol: s.cycle_rtol,
            atol_stride: s.atol_stride,
            atol_power: s.atol_power,
            atol_force: s.atol_force,
            atol_heading: s.atol_heading,
            consecutive: s.consecutive,
            ..self
        }
    }

    fn validate(&self) -> Result<(), MetricsError> {
        self.accuracy()?;
        if !(1..=100_000).contains(&self.max_cycles) {
            return Err(out_of_range(
                "simulation.max_cycles",
                self.max_cycles,
                "a whole number from 1 to 100000",
            ));
        }
        if !(1..=self.max_cycles).contains(&self.min_cycles) {
            return Err(out_of_range(
                "simulation.min_cycles",
                self.min_cycles,
                &format!("from 1 to max_cycles ({})", self.max_cycles),
            ));
        }
        positive_within("simulation.cycle_rtol", self.cycle_rtol, 1e-15, 1.0)?;
        for (key, x) in [
            ("simulation.atol_stride", self.atol_stride),
            ("simulation.atol_power", self.atol_power),
            ("simulation.atol_force", self.atol_force),
            ("simulation.atol_heading", self.atol_heading),
        ] {
            non_negative(key, x, 1e6)?;
        }
        if !(1..=1000).contains(&self.consecutive) {
            return Err(out_of_range(
                "simulation.consecutive",
                self.consecutive,
                "a whole number from 1 to 1000",
            ));
        }
        within(
            "simulation.gravity_m_per_s2",
            self.gravity_m_per_s2,
            0.0,
            MAX_GRAVITY,
        )?;
        self.steady().validate()
    }
}

// ---------------------------------------------------------------------------------------------
// The scenario

/// Everything one run needs: `[robot]`, `[substrate]`, `[gait]`, `[start]`, `[simulation]`.
///
/// The same schema is read from TOML scenario files, the console's JSON and sweep points;
/// unknown keys are rejected, every field but `substrate` and `gait` has a default, and
/// [`Scenario::validate`] checks every range with errors that name the dotted key.
/// [`json_schema`] describes it for editors.
///
/// # Example
/// ```
/// let s: nereis_metrics::Scenario = serde_json::from_str(
///     r#"{ "substrate": { "tangential": { "law": "viscous", "c": 0.44 },
///                         "normal": { "law": "viscous", "c": 0.22 } },
///          "gait": { "amplitude_deg": 30 } }"#,
/// ).unwrap();
/// assert_eq!(s.robot.links, 11);
/// assert_eq!(s.substrate.ratio(), Some(2.0));
/// s.validate().unwrap();
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The robot (default the 11-link prototype).
    #[serde(default)]
    pub robot: Robot,
    /// The substrate on every link without its own.
    pub substrate: Substrate,
    /// The gait.
    pub gait: GaitSpec,
    /// The start (default: at the origin, body axis along +x, at rest).
    #[serde(default)]
    pub start: Start,
    /// Model, accuracy, steady state, gravity.
    #[serde(default)]
    pub simulation: SimulationSpec,
    /// Closed-loop steering (default none: open loop, steady-state cycles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control: Option<ControlSpec>,
    /// How the joints are driven (default: ideal, the gait followed exactly).
    #[serde(default)]
    pub actuators: crate::actuators::ActuatorsSpec,
}

impl Default for Scenario {
    /// The 11-link prototype, viscous 0.22 kg/s both ways, forward gait at 30 deg, 1 Hz.
    fn default() -> Self {
        Self {
            robot: Robot::default(),
            substrate: Substrate::default(),
            gait: GaitSpec::default(),
            start: Start::default(),
            simulation: SimulationSpec::default(),
            control: None,
            actuators: crate::actuators::ActuatorsSpec::default(),
        }
    }
}

/// The JSON Schema (draft 2020-12) of [`Scenario`], for editors completing scenario files.
pub fn json_schema() -> serde_json::Value {
    serde_json::to_value(schemars::schema_for!(Scenario)).unwrap_or_default()
}

/// The result of [`Scenario::run`]: the cycles and the gait's wave direction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The cycles run and whether they reached the steady state.
    pub state: SteadyState,
    /// The wave direction `S_L` is signed against (`None`: measured along `+e`).
    pub wave: Option<WaveDirection>,
    /// The integrator's work and settings over the whole run (`None` for the quasi-static
    /// model, which has no error control).
    pub accuracy: Option<AccuracyReport>,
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
    /// A scenario with this substrate (or [`Law`] shorthand) and gait, defaults elsewhere.
    pub fn new(substrate: impl Into<Substrate>, gait: GaitSpec) -> Self {
        Self {
            substrate: substrate.into(),
            gait,
            ..Self::default()
        }
    }

    /// The per-link contact laws, tail first, and whether no link has any resistance.
    pub fn laws(&self) -> Result<(Vec<ContactLaw>, bool), MetricsError> {
        let g = self.simulation.gravity_m_per_s2;
        let base = self.substrate.contact_law("substrate", g)?;
        let n = self.robot.link_count();
        let mut laws = Vec::with_capacity(n);
        let mut none_resist = true;
        let masses: Vec<f64> = self.robot.link_specs().iter().map(|l| l.mass_kg).collect();
        // One body length a cycle: the speed scale of the resistance check.
        let speed = self.robot.body_length_m() * self.gait.frequency_hz;
        for i in 0..n {
            let (law, allow, key) = match self.robot.link.get(i).and_then(|l| l.substrate.as_ref())
            {
                Some(s) => {
                    let key = format!("robot.link[{i}].substrate");
                    (s.contact_law(&key, g)?, s.allow_frictionless, key)
                }
                None => (
                    base,
                    self.substrate.allow_frictionless,
                    "substrate".to_owned(),
                ),
            };
            // At zero gravity the Coulomb-type parts vanish: only viscous terms resist. And a
            // coefficient so small that its force underflows at the body's speed (a denormal
            // c or mu) resists nothing either.
            let resists = if g > 0.0 {
                contact_resists(&law)
            } else {
                has_viscous(&law)
            } && force_registers(&law, masses.get(i).copied(), speed);
            if !resists && !allow {
                return Err(conflict(
                    key,
                    format!(
                        "no resistance in either direction on link {i} (every coefficient is 0, \
                         or too small for a force at one body length a cycle{}); set \
                         allow_frictionless = true to simulate a frictionless body",
                        if g == 0.0 { ", or gravity is 0" } else { "" }
                    ),
                ));
            }
            none_resist &= !resists;
            laws.push(law);
        }
        Ok((laws, none_resist))
    }

    /// Checks the whole scenario: every range, the substrate(s), the gait against the robot.
    ///
    /// # Errors
    /// [`MetricsError::OutOfRange`], [`MetricsError::Conflict`] (both name the dotted key) and
    /// [`MetricsError::Friction`].
    pub fn validate(&self) -> Result<(), MetricsError> {
        self.robot.validate()?;
        self.laws()?;
        self.gait.validate(self.robot.link_count())?;
        self.start.validate()?;
        if let Some(c) = &self.control {
            c.validate()?;
        } else if self.gait.kind == GaitName::Cpg {
            return Err(conflict(
                "gait.kind",
                "\"cpg\" needs a [control] section (the CPG is stepped by the control loop)",
            ));
        }
        self.simulation.validate()
    }

    /// The start pose of the central link for a model whose shape at `t = 0` is `gait`: the
    /// `[start]` pose, with `heading = "mean-axis"` turned so that the body axis at `t = 0` is
    /// along the angle (for a closed loop; [`Scenario::build`] also corrects by the first
    /// cycle's mean axis, which needs a periodic gait).
    ///
    /// # Errors
    /// [`MetricsError::Gait`] if the gait cannot be evaluated at `t = 0`.
    pub fn start_pose(
        &self,
        chain: &Chain,
        gait: &dyn ShapeTrajectory,
    ) -> Result<Pose, MetricsError> {
        (self.first_pose())(chain, gait)
    }

    /// Builds the model at `t = 0` placed with the pose `pose` for the central link (the
    /// `[start]` angle is not applied), and the gait's wave direction.
    pub(crate) fn build_at(
        &self,
        pose: impl Fn(&Chain, &dyn ShapeTrajectory) -> Result<Pose, MetricsError>,
    ) -> Result<(Box<dyn Locomotor + Send>, Option<WaveDirection>), MetricsError> {
        self.validate()?;
        let chain = self.robot.chain()?;
        let (laws, frictionless) = self.laws()?;
        let env = Environment::per_link(&chain, laws)?;
        let links = chain.link_count();
        let gait = self.gait.trajectory(links)?;
        let wave = self.gait.wave_direction(links)?;
        let accuracy = self.simulation.accuracy()?;
        let pose = pose(&chain, gait.as_ref())?;
        let velocity = match self.start.velocity {
            // A body no law resists keeps its initial momentum: start it with none.
            _ if frictionless => InitialVelocity::ZeroMomentum,
            StartVelocity::Rest => InitialVelocity::Rest,
            StartVelocity::ZeroMomentum => InitialVelocity::ZeroMomentum,
        };
        let model: Box<dyn Locomotor + Send> = match self.simulation.model {
            _ if self.actuators.is_servo() => Box::new(self.servo_model_with(
                chain,
                env,
                gait,
                pose,
                velocity == InitialVelocity::ZeroMomentum,
            )?),
            ModelKind::Dynamic => {
                Box::new(Simulation::new(chain, env, gait, accuracy, pose, velocity)?)
            }
            ModelKind::QuasiStatic => Box::new(QuasiStatic::new(chain, env, gait, accuracy, pose)?),
        };
        Ok((model, wave))
    }

    /// The actuated model of a servo-driven scenario (`[actuators] model = "servo"`), concretely
    /// typed (so its servos' tracking can be read), started at the first guess of the pose.
    ///
    /// # Errors
    /// As [`build`](Self::build), and [`MetricsError::Conflict`] if the scenario is not servo
    /// driven.
    #[allow(clippy::type_complexity)]
    pub fn servo_model(
        &self,
    ) -> Result<
        chain_dynamics::ActuatedSimulation<
            nereis_servo::ServoActuation<Box<dyn ShapeTrajectory + Send + Sync>>,
        >,
        MetricsError,
    > {
        self.validate()?;
        let chain = self.robot.chain()?;
        let (laws, frictionless) = self.laws()?;
        let env = Environment::per_link(&chain, laws)?;
        let gait = self.gait.trajectory(chain.link_count())?;
        let pose = self.first_pose()(&chain, gait.as_ref())?;
        let zero = frictionless || self.start.velocity == StartVelocity::ZeroMomentum;
        self.servo_model_with(chain, env, gait, pose, zero)
    }

    fn servo_model_with(
        &self,
        chain: Chain,
        env: Environment,
        gait: Box<dyn ShapeTrajectory + Send + Sync>,
        pose: Pose,
        zero_momentum: bool,
    ) -> Result<
        chain_dynamics::ActuatedSimulation<
            nereis_servo::ServoActuation<Box<dyn ShapeTrajectory + Send + Sync>>,
        >,
        MetricsError,
    > {
        if !self.actuators.is_servo() {
            return Err(MetricsError::Conflict {
                key: "actuators.model".into(),
                message: "the actuated model needs model = \"servo\"".into(),
            });
        }
        if self.simulation.model == ModelKind::QuasiStatic {
            return Err(MetricsError::Conflict {
                key: "actuators.model".into(),
                message: "servo actuators need simulation.model = \"dynamic\" (the quasi-static \
                          model has no inertia for the servos to drive)"
                    .into(),
            });
        }
        let params = self.actuators.servo_params(chain.joint_count())?;
        let accuracy = self.simulation.accuracy()?;
        crate::actuators::servo_model(chain, env, gait, &params, accuracy, pose, zero_momentum)
    }

    /// The first guess of the start pose: the `[start]` pose for `central-link`; for
    /// `mean-axis`, the body axis at `t = 0` along the angle.
    pub(crate) fn first_pose(
        &self,
    ) -> impl Fn(&Chain, &dyn ShapeTrajectory) -> Result<Pose, MetricsError> + '_ {
        |chain, gait| {
            let [x, y, theta] = self.start.pose;
            Ok(match self.start.heading {
                Heading::CentralLink => Pose::new(x, y, theta),
                Heading::MeanAxis => Pose::new(x, y, theta - body_axis_angle(chain, gait)?),
            })
        }
    }

    /// The rotation (rad) that turns the first cycle's mean body axis `e` (a unit vector) onto
    /// the `[start]` angle: 0 for `central-link`.
    pub(crate) fn mean_axis_correction(&self, first_cycle_axis: [f64; 2]) -> f64 {
        match self.start.heading {
            Heading::CentralLink => 0.0,
            Heading::MeanAxis => {
                let [ex, ey] = first_cycle_axis;
                if ex == 0.0 && ey == 0.0 {
                    0.0
                } else {
                    self.start.pose[2] - ey.atan2(ex)
                }
            }
        }
    }

    /// Builds the model once without running it (the start pose's first guess), so that every
    /// error a build can give surfaces: [`Scenario::validate`]'s and a law the quasi-static
    /// model does not support.
    ///
    /// # Errors
    /// As [`Scenario::build`].
    pub fn check(&self) -> Result<(), MetricsError> {
        if self.gait.kind == GaitName::Cpg && self.control.is_some() {
            // Built by the closed loop (`nereis-control`), not as an open-loop model.
            return self.validate();
        }
        self.build_at(self.first_pose()).map(|_| ())
    }

    /// Builds the model at `t = 0`, placed as `[start]` says, and the gait's wave direction.
    ///
    /// With `heading = "mean-axis"` the body is placed so that the mean body axis `e` of its
    /// first cycle (the cycle mean of the centre of link `N - 1` minus that of link 0, as the
    /// metrics define it) points along the `[start]` angle: a throwaway model runs that cycle
    /// first (the dynamics are invariant under rotations of the plane, so rotating the start
    /// pose about the central link's centre rotates the whole run). The default forward gait
    /// then moves along +x to within 0.5 deg (the transient turns the body a little after the
    /// first cycle): 0.22 deg measured for the 11-link robot on viscous c_T = 2 c_N and
    /// 0.21 deg on fine sand (`tests/scenario.rs`), against 36 and 31.6 deg with the central
    /// link placed along x.
    ///
    /// # Errors
    /// [`Scenario::validate`]'s errors and a law the quasi-static model does not support.
    pub fn build(
        &self,
    ) -> Result<(Box<dyn Locomotor + Send>, Option<WaveDirection>), MetricsError> {
        self.build_probed(|probe, wave| match crate::CycleMeter::new(probe, wave) {
            Ok(mut meter) => Ok(Some(meter.cycle(probe, 0)?)),
            // No period: the axis at t = 0 is all there is.
            Err(MetricsError::NoPeriod) => Ok(None),
            Err(e) => Err(e),
        })
    }

    /// [`build`](Self::build) with the caller running the `mean-axis` probe's first cycle:
    /// `first_cycle` gets the probe model (started at the first guess) and its wave direction
    /// and returns that cycle's metrics (`None`: no period, keep the guess). A caller with a
    /// time cap or a cancel flag wraps the probe so that they hold during the probe too.
    ///
    /// # Errors
    /// As [`build`](Self::build), and any error of `first_cycle`.
    pub fn build_probed(
        &self,
        mut first_cycle: impl FnMut(
            &mut dyn Locomotor,
            Option<WaveDirection>,
        ) -> Result<Option<crate::CycleMetrics>, MetricsError>,
    ) -> Result<(Box<dyn Locomotor + Send>, Option<WaveDirection>), MetricsError> {
        let first = self.first_pose();
        if self.start.heading == Heading::CentralLink {
            return self.build_at(first);
        }
        let (mut probe, wave) = self.build_at(&first)?;
        let delta = match first_cycle(probe.as_mut(), wave)? {
            Some(m) => self.mean_axis_correction(m.body_axis),
            None => 0.0,
        };
        self.build_at(|chain, gait| {
            let p = first(chain, gait)?;
            Ok(Pose::new(p.x(), p.y(), p.theta() + delta))
        })
    }

    /// Runs whole cycles from the start to the steady state (or the cap).
    ///
    /// The same as [`Scenario::build`] then [`run_to_steady`] (to rounding) without the extra
    /// cycle `mean-axis` costs there: the run starts from the first guess and its vectors
    /// (displacement, body and wave axes) are rotated afterwards, by the rotation invariance of
    /// the dynamics.
    ///
    /// # Errors
    /// As [`Scenario::build`] and [`run_to_steady`]. Hitting the cycle cap is not an error here:
    /// it shows in [`SteadyState::steady`] and in [`Outcome::steady_metrics`].
    pub fn run(&self) -> Result<Outcome, MetricsError> {
        self.run_with(|model, wave, options| run_to_steady(model, wave, options))
    }

    /// [`run`](Self::run) with the caller running the cycles: `cycles` gets the model at the
    /// start, its wave direction and the scenario's steady-state options, and returns what
    /// [`run_to_steady`] on them returns (`run` is `run_with(run_to_steady)`). A caller with a
    /// cancel flag runs `run_to_steady` on a wrapper of the model that checks the flag before
    /// every step, so the run stops within one step and is otherwise the same run.
    ///
    /// # Errors
    /// As [`run`](Self::run), and any error of `cycles`.
    pub fn run_with(
        &self,
        cycles: impl FnOnce(
            &mut dyn Locomotor,
            Option<WaveDirection>,
            &SteadyOptions,
        ) -> Result<SteadyState, MetricsError>,
    ) -> Result<Outcome, MetricsError> {
        let (mut model, wave) = self.build_at(self.first_pose())?;
        let mut state = cycles(model.as_mut(), wave, &self.simulation.steady())?;
        if let Some(first) = state.series.first() {
            let delta = self.mean_axis_correction(first.body_axis);
            if delta != 0.0 {
                let (s, c) = delta.sin_cos();
                let rot = |v: &mut [f64; 2]| *v = [c * v[0] - s * v[1], s * v[0] + c * v[1]];
                for m in &mut state.series {
                    rot(&mut m.displacement_m);
                    rot(&mut m.body_axis);
                    rot(&mut m.wave_axis);
                }
            }
        }
        let accuracy = model.run_stats().map(AccuracyReport::from);
        Ok(Outcome {
            state,
            wave,
            accuracy,
        })
    }

    /// This scenario's accuracy settings tightened by `factor` (> 1): the tolerance (under error
    /// control), or the fixed step (the explicit or automatic steps per cycle, or the aperiodic
    /// step), divided by `factor`, and the sign's regularisation band narrowed by `factor`
    /// (default band 1e-5 m/s with fixed steps).
    ///
    /// # Errors
    /// Any error of [`build`](Self::build) (the automatic step count is read from the model).
    pub fn tightened(&self, factor: f64) -> Result<Scenario, MetricsError> {
        let mut reference = self.clone();
        let sim = &mut reference.simulation;
        match sim.tolerance {
            Some(t) if sim.steps_per_cycle.is_none() && sim.time_step.is_none() => {
                sim.tolerance = Some((t / factor).max(1e-12));
                sim.regularization = sim.regularization.map(|r| r / factor);
            }
            _ => {
                let (model, _) = self.build_at(self.first_pose())?;
                let h = model.nominal_step();
                match model.period() {
                    Some(period) if period.is_finite() && period > 0.0 => {
                        let n = (period / h).round().max(1.0);
                        sim.steps_per_cycle = Some((n * factor).ceil() as usize);
                    }
                    _ => sim.time_step = Some(h / factor),
                }
                let band = sim
                    .regularization
                    .unwrap_or(resistive_friction::Regularization::DEFAULT_VELOCITY_SCALE);
                sim.regularization = Some(band / factor);
            }
        }
        Ok(reference)
    }

    /// Runs the scenario and its [`tightened`](Self::tightened) copy to the steady state and
    /// reports each metric's difference (`nereis simulate --verify`): the error of a metric is
    /// `|m - m_ref| / max(|m_ref|, floor)` with the floors of the model page §8, and
    /// `allowance_ratio` (`<= 1`: every metric within 0.3 % or its floor of the tighter run)
    /// the largest difference over its allowance.
    ///
    /// # Errors
    /// [`MetricsError::NotSteady`] if either run hit its cycle cap; any error of the runs.
    pub fn verify(&self, factor: f64) -> Result<Verification, MetricsError> {
        let outcome = self.run()?;
        let metrics = *outcome.steady_metrics()?;
        let reference_outcome = self.tightened(factor)?.run()?;
        let reference = *reference_outcome.steady_metrics()?;
        let body_length = self.robot.chain()?.body_length();
        Ok(Verification::new(
            factor,
            metrics,
            reference,
            body_length,
            outcome.accuracy,
            reference_outcome.accuracy,
        ))
    }
}

/// Whether `law` on a link of `mass` (kg) gives a nonzero force at `speed` (m/s) in some
/// direction (a coefficient whose force underflows, e.g. a denormal `c` or `mu`, does not; the
/// body would coast for ever). `true` when it cannot be evaluated (the range checks report it).
fn force_registers(law: &ContactLaw, mass: Option<f64>, speed: f64) -> bool {
    let (Some(mass), true) = (mass, speed.is_finite() && speed > 0.0) else {
        return true;
    };
    let Ok(link) = resistive_friction::LinkEnvironment::new(*law, mass) else {
        return true;
    };
    let reg = Regularization::default();
    [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]
        .into_iter()
        .any(|(x, y)| {
            let f = link.force(&nalgebra::Vector2::new(x * speed, y * speed), &reg);
            f.x != 0.0 || f.y != 0.0
        })
}

fn has_viscous(law: &ContactLaw) -> bool {
    let v = |d: &DirectionalLaw| match d {
        DirectionalLaw::Viscous { c } => *c > 0.0,
        DirectionalLaw::General(g) => g.positive.c > 0.0 || g.negative.c > 0.0,
        DirectionalLaw::Coulomb { .. } => false,
    };
    match law {
        ContactLaw::Separable { tangential, normal } => v(tangential) || v(normal),
        _ => false,
    }
}
