//! # nereis-paper
//!
//! The studies of M. Sfakiotakis and D. P. Tsakiris, "Polychaete-like undulatory robotic
//! locomotion in unstructured substrates", built on the `nereis` library, and the SVG figures
//! that show them. This is an application package: it owns the plotting dependency (plotters)
//! so that the `nereis` library does not.
//!
//! | module | what it is |
//! |---|---|
//! | [`paper`] | the paper's studies (Section III), their CSV and SVG output, and the check of its claims |
//! | [`plot`] | SVG figures (heat maps with contours, line plots, trajectories, body animations) from plain numbers |
//!
//! The root package's `examples/` (`cargo run --release --example reproduce_paper`) drive it.
//!
//! ## The model page
//! "Model page §N" refers to the workspace's page of conventions, equations and definitions:
//! [`nereis::model`](https://docs.rs/nereis/latest/nereis/model/index.html) on docs.rs,
//! `docs/model.md` in the repository.

#![deny(missing_docs)]

pub mod paper;
pub mod plot;

pub(crate) use nereis::{dynamics, friction, gaits, metrics};
