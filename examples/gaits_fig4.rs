//! The four gaits on fine sand (the paper's Fig. 4): every link's centre-of-mass path with body snapshots for the forward, turning, in-place rotation and parallel-parking gaits (psi = 10 deg), and an animated SVG of the forward gait.
//!
//! ```text
//! cargo run --release --example gaits_fig4            # full grid
//! cargo run --release --example gaits_fig4 -- --fast  # coarse grid
//! ```
//!
//! Files go to `out/gaits_fig4/`: `results.csv` (one row per grid point, units in the header) and
//! SVG figures. Built from [`nereis::paper`], which `reproduce_paper` also uses.

use std::process::ExitCode;

use nereis::paper::{self, Resolution};

fn main() -> ExitCode {
    let res = if std::env::args().any(|a| a == "--fast") {
        Resolution::fast()
    } else {
        Resolution::full()
    };
    let out = std::path::Path::new("out/gaits_fig4");
    let run = || -> Result<(), paper::PaperError> {
        let cycles = if res == Resolution::fast() { 2 } else { 5 };
        paper::gait_figures(out, cycles, 10.0)?;
        Ok(())
    };
    match run() {
        Ok(()) => {
            println!("wrote {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("gaits_fig4: {e}");
            ExitCode::from(2)
        }
    }
}
