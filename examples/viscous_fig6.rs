//! The viscous study (the paper's Fig. 6, model page §6 items 1-2): stride length with the S_L = 0 line, power and efficiency over c_T/c_N x A.
//!
//! ```text
//! cargo run --release --example viscous_fig6            # full grid
//! cargo run --release --example viscous_fig6 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/viscous_fig6/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis_paper::paper`], which `reproduce_paper` also uses.

use nereis_paper::paper;

fn main() -> std::process::ExitCode {
    paper::example_main("viscous_fig6", |res, out| {
        let study = paper::RatioStudy::run(paper::RatioLaw::Viscous, res, None)?;
        study.write(out)?;
        Ok(())
    })
}
