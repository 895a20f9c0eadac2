//! Stride length on fine sand (Table I, single blade, transverse) over amplitude x frequency (the paper's Fig. 5): `stride.svg` (and `velocity.svg`).
//!
//! ```text
//! cargo run --release --example stride_fig5            # full grid
//! cargo run --release --example stride_fig5 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/stride_fig5/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis_paper::paper`], which `reproduce_paper` also uses.

use nereis_paper::paper;

fn main() -> std::process::ExitCode {
    paper::example_main("stride_fig5", |res, out| {
        paper::SandStudy::run(res, None)?.write(out)?;
        Ok(())
    })
}
