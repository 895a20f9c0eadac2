//! Table I of the paper (fine sand, segment contact modules) and the presets built from it.

use crate::contact::ContactLaw;
use crate::directional::{DirectionalLaw, GeneralLaw, StribeckParams};
use crate::error::FrictionError;

/// Orientation of an SCM's blades relative to the traction (drag) direction of the test bed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum BladeOrientation {
    /// Blades parallel to the traction direction (Table I's "||" columns): lower resistance.
    Parallel,
    /// Blades perpendicular to the traction direction (Table I's "⊥" columns): higher resistance.
    Perpendicular,
}

/// Which segment contact module (SCM) design.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum ContactModule {
    /// One Delrin blade.
    SingleBlade,
    /// Five aluminium blades.
    MultiBlade,
}

/// How the SCM is mounted on the link.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Mounting {
    /// Blades transverse to the link axis (the paper's polychaete-like setup): moving along the
    /// tangent drags the blades perpendicular to their plane, so tangential = "⊥".
    Transverse,
    /// Blades along the link axis: tangential = "||", normal = "⊥".
    Longitudinal,
}

/// One SCM design's columns of Table I: force divided by `m g` measured on fine sand by
/// dragging a segment at constant traction velocity (static: at break-away).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScmMeasurements {
    /// The module design.
    pub module: ContactModule,
    /// Static coefficients `(parallel, perpendicular)`.
    pub static_coefficients: (f64, f64),
    /// The five traction velocities (m/s): 5.8, 8.0, 11.0, 13.4, 18.2 mm/s.
    pub velocities: [f64; 5],
    /// Dynamic coefficients with blades parallel, at [`velocities`](Self::velocities).
    pub dynamic_parallel: [f64; 5],
    /// Dynamic coefficients with blades perpendicular, at [`velocities`](Self::velocities).
    pub dynamic_perpendicular: [f64; 5],
    /// The row means as printed in Table I `(parallel, perpendicular)`; the presets use these.
    pub quoted_means: (f64, f64),
}

/// Table I's traction velocities (m/s).
pub const TABLE_I_VELOCITIES: [f64; 5] = [5.8e-3, 8.0e-3, 11.0e-3, 13.4e-3, 18.2e-3];

/// Table I, single-blade SCM on fine sand.
pub const TABLE_I_SINGLE_BLADE: ScmMeasurements = ScmMeasurements {
    module: ContactModule::SingleBlade,
    static_coefficients: (1.08, 1.18),
    velocities: TABLE_I_VELOCITIES,
    dynamic_parallel: [0.73, 0.68, 0.71, 0.76, 0.77],
    dynamic_perpendicular: [0.85, 0.85, 0.89, 0.91, 0.92],
    quoted_means: (0.73, 0.88),
};

/// Table I, multi-blade SCM on fine sand.
///
/// Note: the perpendicular row's arithmetic mean is 1.158, printed as 1.15 (consistent with
/// truncation rather than rounding, as are the other three means). The presets use the printed
/// value.
pub const TABLE_I_MULTI_BLADE: ScmMeasurements = ScmMeasurements {
    module: ContactModule::MultiBlade,
    static_coefficients: (1.09, 1.22),
    velocities: TABLE_I_VELOCITIES,
    dynamic_parallel: [0.93, 0.96, 0.84, 1.07, 0.97],
    dynamic_perpendicular: [1.15, 1.07, 1.12, 1.26, 1.19],
    quoted_means: (0.95, 1.15),
};

impl ScmMeasurements {
    /// Static coefficient for the given blade orientation.
    pub fn static_coefficient(&self, orientation: BladeOrientation) -> f64 {
        match orientation {
            BladeOrientation::Parallel => self.static_coefficients.0,
            BladeOrientation::Perpendicular => self.static_coefficients.1,
        }
    }

    /// Printed mean dynamic coefficient for the given blade orientation.
    pub fn quoted_mean(&self, orientation: BladeOrientation) -> f64 {
        match orientation {
            BladeOrientation::Parallel => self.quoted_means.0,
            BladeOrientation::Perpendicular => self.quoted_means.1,
        }
    }

    /// The dynamic row for the given blade orientation.
    pub fn dynamic(&self, orientation: BladeOrientation) -> &[f64; 5] {
        match orientation {
            BladeOrientation::Parallel => &self.dynamic_parallel,
            BladeOrientation::Perpendicular => &self.dynamic_perpendicular,
        }
    }

    /// The dynamic row as calibration samples `(v (m/s), F/(m g))` for [`fit`](crate::fit).
    pub fn dynamic_samples(&self, orientation: BladeOrientation) -> [(f64, f64); 5] {
        let row = self.dynamic(orientation);
        core::array::from_fn(|i| (self.velocities[i], row[i]))
    }

    /// The static value as a sample at `v = 0` followed by the dynamic row: the input for a
    /// fit with a Stribeck term (see [`fit`](crate::fit)).
    pub fn samples_with_static(&self, orientation: BladeOrientation) -> [(f64, f64); 6] {
        let dynamic = self.dynamic_samples(orientation);
        core::array::from_fn(|i| {
            if i == 0 {
                (0.0, self.static_coefficient(orientation))
            } else {
                dynamic[i - 1]
            }
        })
    }
}

/// The paper's break-away velocity for the fine-sand law, 1 mm/s (Section III-A). The paper
/// gives it for the single-blade SCM; the multi-blade presets use it too (an assumption).
pub const FINE_SAND_BREAKAWAY_VELOCITY: f64 = 1e-3;

/// Named substrate/contact presets: the four Table I configurations on fine sand, as the
/// general law (5) with `mu` = the quoted row mean, `sigma` = the static value, `c = 0`,
/// `v_b` = [`FINE_SAND_BREAKAWAY_VELOCITY`], odd-symmetric.
///
/// # Example
/// ```
/// use resistive_friction::Preset;
/// let p = Preset::from_name("fine-sand-single-blade-transverse").unwrap();
/// assert_eq!(p, Preset::FineSandSingleBladeTransverse);
/// assert!(Preset::from_name("mud").unwrap_err().to_string().contains(p.name()));
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Preset {
    /// Single blade, mounted transversely: tangential {mu 0.88, sigma 1.18}, normal
    /// {mu 0.73, sigma 1.08} (the paper's simulation parameters, Section III-A).
    FineSandSingleBladeTransverse,
    /// Single blade, mounted longitudinally: tangential {0.73, 1.08}, normal {0.88, 1.18}.
    FineSandSingleBladeLongitudinal,
    /// Multi-blade, mounted transversely: tangential {1.15, 1.22}, normal {0.95, 1.09}.
    FineSandMultiBladeTransverse,
    /// Multi-blade, mounted longitudinally: tangential {0.95, 1.09}, normal {1.15, 1.22}.
    FineSandMultiBladeLongitudinal,
}

impl Preset {
    /// Every preset, in declaration order.
    pub const ALL: [Preset; 4] = [
        Preset::FineSandSingleBladeTransverse,
        Preset::FineSandSingleBladeLongitudinal,
        Preset::FineSandMultiBladeTransverse,
        Preset::FineSandMultiBladeLongitudinal,
    ];

    /// The kebab-case name, e.g. `"fine-sand-single-blade-transverse"`.
    pub fn name(&self) -> &'static str {
        match self {
            Preset::FineSandSingleBladeTransverse => "fine-sand-single-blade-transverse",
            Preset::FineSandSingleBladeLongitudinal => "fine-sand-single-blade-longitudinal",
            Preset::FineSandMultiBladeTransverse => "fine-sand-multi-blade-transverse",
            Preset::FineSandMultiBladeLongitudinal => "fine-sand-multi-blade-longitudinal",
        }
    }

    /// The preset with this kebab-case name (exact match).
    ///
    /// # Errors
    /// [`FrictionError::UnknownPreset`], whose message lists every valid name (the name given
    /// is quoted up to 64 characters).
    pub fn from_name(name: &str) -> Result<Preset, FrictionError> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| FrictionError::UnknownPreset {
                // The echoed input is cut (a name is a few dozen characters); the list of
                // valid names in the message never is.
                name: if name.chars().count() <= 64 {
                    name.to_owned()
                } else {
                    let head: String = name.chars().take(64).collect();
                    format!("{head}... ({} bytes)", name.len())
                },
            })
    }

    /// The module design.
    pub fn module(&self) -> ContactModule {
        match self {
            Preset::FineSandSingleBladeTransverse | Preset::FineSandSingleBladeLongitudinal => {
                ContactModule::SingleBlade
            }
            Preset::FineSandMultiBladeTransverse | Preset::FineSandMultiBladeLongitudinal => {
                ContactModule::MultiBlade
            }
        }
    }

    /// The mounting.
    pub fn mounting(&self) -> Mounting {
        match self {
            Preset::FineSandSingleBladeTransverse | Preset::FineSandMultiBladeTransverse => {
                Mounting::Transverse
            }
            Preset::FineSandSingleBladeLongitudinal | Preset::FineSandMultiBladeLongitudinal => {
                Mounting::Longitudinal
            }
        }
    }

    /// The Table I columns this preset is built from.
    pub fn measurements(&self) -> &'static ScmMeasurements {
        match self.module() {
            ContactModule::SingleBlade => &TABLE_I_SINGLE_BLADE,
            ContactModule::MultiBlade => &TABLE_I_MULTI_BLADE,
        }
    }

    /// The blade orientation felt by motion along `(tangent, normal)`.
    pub fn orientations(&self) -> (BladeOrientation, BladeOrientation) {
        match self.mounting() {
            Mounting::Transverse => (BladeOrientation::Perpendicular, BladeOrientation::Parallel),
            Mounting::Longitudinal => (BladeOrientation::Parallel, BladeOrientation::Perpendicular),
        }
    }

    /// The symmetric general-law parameters for one blade orientation.
    fn params(&self, orientation: BladeOrientation) -> StribeckParams {
        let m = self.measurements();
        StribeckParams {
            mu: m.quoted_mean(orientation),
            sigma: m.static_coefficient(orientation),
            c: 0.0,
            v_b: FINE_SAND_BREAKAWAY_VELOCITY,
        }
    }

    /// The law: general (5) in both directions, symmetric (see the type's doc).
    pub fn contact_law(&self) -> ContactLaw {
        let (t, n) = self.orientations();
        let (pt, pn) = (self.params(t), self.params(n));
        ContactLaw::Separable {
            tangential: DirectionalLaw::General(GeneralLaw {
                positive: pt,
                negative: pt,
            }),
            normal: DirectionalLaw::General(GeneralLaw {
                positive: pn,
                negative: pn,
            }),
        }
    }
}

impl core::fmt::Display for Preset {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for Preset {
    type Err = FrictionError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Preset::from_name(s)
    }
}
