//! # nereis
//!
//! Simulation and control of undulatory robots: planar chains of rigid links that crawl and swim
//! by travelling body waves, tail-to-head like the polychaete worm *Nereis* or head-to-tail like
//! an eel or a snake.
//!
//! This facade re-exports the workspace's small crates under short names, so one dependency
//! gives the whole system. Each module is the corresponding crate, unchanged; see its own
//! documentation for the mathematics it implements.
//!
//! The physics follows M. Sfakiotakis and D. P. Tsakiris, "Polychaete-like undulatory robotic
//! locomotion in unstructured substrates" (reduced Lagrangian dynamics on SE(2), resistive
//! environment forces, travelling-wave gaits).

#![deny(missing_docs)]

/// SVG figures (heat maps with contours, line plots, trajectories, body animations) from plain numbers.
pub mod plot;

pub mod paper;

pub use chain_dynamics as dynamics;
pub use gaits;
pub use lie_se2 as se2;
pub use metrics;
pub use protocol_pololu as pololu;
pub use resistive_friction as friction;
