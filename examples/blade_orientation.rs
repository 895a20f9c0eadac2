//! Blades mounted transversely versus longitudinally on fine sand (MODEL.md §6 item 5): stride over amplitude for both, `stride.svg`.
//!
//! ```text
//! cargo run --release --example blade_orientation            # full grid
//! cargo run --release --example blade_orientation -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/blade_orientation/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis::paper`], which `reproduce_paper` also uses.

use std::process::ExitCode;

use nereis::paper::{self, Resolution};

fn main() -> ExitCode {
    let res = if std::env::args().any(|a| a == "--fast") {
        Resolution::fast()
    } else {
        Resolution::full()
    };
    let out = std::path::Path::new("out/blade_orientation");
    let run = || -> Result<(), paper::PaperError> {
        paper::BladeStudy::run(&res, None)?.write(out)?;
        Ok(())
    };
    match run() {
        Ok(()) => {
            println!("wrote {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("blade_orientation: {e}");
            ExitCode::from(2)
        }
    }
}
