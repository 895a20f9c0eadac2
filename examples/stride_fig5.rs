//! Stride length on fine sand (Table I, single blade, transverse) over amplitude x frequency (the paper's Fig. 5): `stride.svg` (and `velocity.svg`).
//!
//! ```text
//! cargo run --release --example stride_fig5            # full grid
//! cargo run --release --example stride_fig5 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/stride_fig5/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis::paper`], which `reproduce_paper` also uses.

use std::process::ExitCode;

use nereis::paper::{self, Resolution};

fn main() -> ExitCode {
    let res = if std::env::args().any(|a| a == "--fast") {
        Resolution::fast()
    } else {
        Resolution::full()
    };
    let out = std::path::Path::new("out/stride_fig5");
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
            eprintln!("stride_fig5: {e}");
            ExitCode::from(2)
        }
    }
}
