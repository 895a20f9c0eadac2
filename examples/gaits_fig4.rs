//! The four gaits on fine sand (the paper's Fig. 4): every link's centre-of-mass path with body snapshots for the forward, turning, in-place rotation and parallel-parking gaits (psi = 10 deg), and an animated SVG of the forward gait.
//!
//! ```text
//! cargo run --release --example gaits_fig4            # full grid
//! cargo run --release --example gaits_fig4 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/gaits_fig4/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis_paper::paper`], which `reproduce_paper` also uses.

use nereis_paper::paper::{self, Resolution};

fn main() -> std::process::ExitCode {
    paper::example_main("gaits_fig4", |res, out| {
        let cycles = if *res == Resolution::fast() { 2 } else { 5 };
        paper::gait_figures(out, cycles, 10.0)?;
        Ok(())
    })
}
