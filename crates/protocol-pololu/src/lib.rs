//! Sans-IO encoder, decoder and device model for the Pololu Serial 16-Servo Controller and Maestro servo protocols, with gait streaming.
//!
//! (Under construction.)
#![deny(missing_docs)]
