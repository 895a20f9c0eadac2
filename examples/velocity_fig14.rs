//! Mean velocity in m/h on fine sand over amplitude x frequency (the paper's Fig. 14, MODEL.md §6 item 4): `velocity.svg` (and `stride.svg`).
//!
//! ```text
//! cargo run --release --example velocity_fig14            # full grid
//! cargo run --release --example velocity_fig14 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/velocity_fig14/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis::paper`], which `reproduce_paper` also uses.

use std::process::ExitCode;

use nereis::paper::{self, Resolution};

fn main() -> ExitCode {
    let res = if std::env::args().any(|a| a == "--fast") {
        Resolution::fast()
    } else {
        Resolution::full()
    };
    let out = std::path::Path::new("out/velocity_fig14");
    let run = || -> Result<(), paper::PaperError> {
        paper::SandStudy::run(&res, None)?.write(out)?;
        Ok(())
    };
    match run() {
        Ok(()) => {
            println!("wrote {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("velocity_fig14: {e}");
            ExitCode::from(2)
        }
    }
}
