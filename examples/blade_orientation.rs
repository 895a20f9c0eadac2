//! Blades mounted transversely versus longitudinally on fine sand (model page §6 item 5): stride over amplitude for both, `stride.svg`.
//!
//! ```text
//! cargo run --release --example blade_orientation            # full grid
//! cargo run --release --example blade_orientation -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/blade_orientation/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis_paper::paper`], which `reproduce_paper` also uses.

use nereis_paper::paper;

fn main() -> std::process::ExitCode {
    paper::example_main("blade_orientation", |res, out| {
        paper::BladeStudy::run(res, None)?.write(out)?;
        Ok(())
    })
}
