//! Travelling-wave joint-angle trajectories (serpenoid, forward, turning, in-place rotation, parallel parking) for undulatory chain robots.
//!
//! (Under construction.)
#![deny(missing_docs)]
