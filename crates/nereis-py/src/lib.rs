//! # nereis-py
//!
//! The Python bindings of `nereis` (`import nereis`), built with pyo3 and maturin against the
//! stable ABI (one wheel for every CPython >= 3.9). This crate is a thin layer over the `nereis`
//! facade: Python dicts and TOML files become the library's serde types (through serde, so new
//! schema fields need no binding change; NaN and infinities reach the library's checks as they
//! are), results become Python objects and
//! numpy arrays. SI units throughout (m, s, kg, N, W, rad), degrees where a name says `_deg`.
//!
//! | Python | Rust |
//! |---|---|
//! | `nereis.Scenario` | [`nereis::metrics::Scenario`]: `from_file`, `from_dict`, `simulate` |
//! | `nereis.SimulationResult`, `nereis.Trajectory` | [`nereis::metrics::Outcome`]'s last cycle, a replay of the run |
//! | `nereis.sweep` | [`nereis::metrics::Sweep`]: points in parallel (rayon), GIL released |
//! | `nereis.FrictionLaw` | [`nereis::friction::LinkEnvironment`] on arrays of velocities |
//! | `nereis.Gait` | [`nereis::gaits::PaperGait`] on arrays of times |
//! | `nereis.Simulation` | [`nereis::dynamics::Simulation`] / `QuasiStatic` under a commanded gait |
//! | `nereis.ServoEncoder` | [`nereis::pololu::frame::FrameEncoder`], `bytes` out |
//!
//! The extension module needs the cargo feature `extension-module` (maturin turns it on, see
//! `pyproject.toml`); without it the crate links libpython, so `cargo test` works.

#![deny(missing_docs)]

use pyo3::prelude::*;

mod commanded;
mod convert;
mod friction;
mod gait;
mod interrupt;
mod scenario;
mod servo;
mod simulation;
mod sweep;

pub use commanded::{Command, CommandError, CommandedGait, MAX_OVERLAPPING_BLENDS};

/// The compiled part of the `nereis` Python package.
#[pymodule]
fn _nereis(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<scenario::SimulationResult>()?;
    m.add_class::<scenario::Trajectory>()?;
    m.add_function(wrap_pyfunction!(sweep::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(friction::presets, m)?)?;
    m.add_class::<friction::FrictionLaw>()?;
    m.add_class::<gait::Gait>()?;
    m.add_class::<simulation::PySimulation>()?;
    m.add_class::<servo::ServoEncoder>()?;
    Ok(())
}
