//! The Coulomb study (the paper's Fig. 7, model page §6 items 3, 7): stride length with the S_L = 0 line, power and efficiency over mu_T/mu_N x A.
//!
//! ```text
//! cargo run --release --example coulomb_fig7            # full grid
//! cargo run --release --example coulomb_fig7 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/coulomb_fig7/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis_paper::paper`], which `reproduce_paper` also uses.

use nereis_paper::paper;

fn main() -> std::process::ExitCode {
    paper::example_main("coulomb_fig7", |res, out| {
        let study = paper::RatioStudy::run(paper::RatioLaw::Coulomb, res, None)?;
        study.write(out)?;
        Ok(())
    })
}
