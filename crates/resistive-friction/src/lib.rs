//! Resistive environment force laws (viscous, Coulomb, Stribeck/stiction, anisotropic) and substrate presets for locomotion on sand and other media.
//!
//! (Under construction.)
#![deny(missing_docs)]
