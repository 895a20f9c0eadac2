//! The head-link force (the paper's Fig. 8, model page §6 item 6) over the viscous and Coulomb ratio studies: `viscous/head_force.svg` and `coulomb/head_force.svg` (with the other figures of each study beside them).
//!
//! ```text
//! cargo run --release --example head_force_fig8            # full grid
//! cargo run --release --example head_force_fig8 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/head_force_fig8/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis_paper::paper`], which `reproduce_paper` also uses.

use nereis_paper::paper;

fn main() -> std::process::ExitCode {
    paper::example_main("head_force_fig8", |res, out| {
        for (law, dir) in [
            (paper::RatioLaw::Viscous, "viscous"),
            (paper::RatioLaw::Coulomb, "coulomb"),
        ] {
            paper::RatioStudy::run(law, res, None)?.write(out.join(dir))?;
        }
        Ok(())
    })
}
