//! The viscous study (the paper's Fig. 6, MODEL.md §6 items 1-2): stride length with the S_L = 0 line, power and efficiency over c_T/c_N x A.
//!
//! ```text
//! cargo run --release --example viscous_fig6            # full grid
//! cargo run --release --example viscous_fig6 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/viscous_fig6/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis::paper`], which `reproduce_paper` also uses.

use std::process::ExitCode;

use nereis::paper::{self, Resolution};

fn main() -> ExitCode {
    let res = if std::env::args().any(|a| a == "--fast") {
        Resolution::fast()
    } else {
        Resolution::full()
    };
    let out = std::path::Path::new("out/viscous_fig6");
    let run = || -> Result<(), paper::PaperError> {
        let study = paper::RatioStudy::run(paper::RatioLaw::Viscous, &res, None)?;
        study.write(out)?;
        Ok(())
    };
    match run() {
        Ok(()) => {
            println!("wrote {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("viscous_fig6: {e}");
            ExitCode::from(2)
        }
    }
}
