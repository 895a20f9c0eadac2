//! Mean velocity in m/h on fine sand over amplitude x frequency (the paper's Fig. 14, model page §6 item 4): `velocity.svg` (and `stride.svg`).
//!
//! ```text
//! cargo run --release --example velocity_fig14            # full grid
//! cargo run --release --example velocity_fig14 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/velocity_fig14/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis_paper::paper`], which `reproduce_paper` also uses.

use nereis_paper::paper;

fn main() -> std::process::ExitCode {
    paper::example_main("velocity_fig14", |res, out| {
        paper::SandStudy::run(res, None)?.write(out)?;
        Ok(())
    })
}
