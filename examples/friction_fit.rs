//! Fit the friction law to every row of Table I (fine sand): Coulomb; Coulomb + viscous; and the
//! Stribeck law (5) with the static value, at the paper's `v_b = 1 mm/s`. Writes
//! `out/friction_fit/fits.csv` and `fits.svg` (the table's points and the fitted curves) and
//! prints every fit with its residual.
//!
//! ```text
//! cargo run --release --example friction_fit
//! ```

use std::process::ExitCode;

use nereis_paper::paper;

fn main() -> ExitCode {
    let out = std::path::Path::new("out/friction_fit");
    match paper::friction_fits(out) {
        Ok(rows) => {
            for r in rows {
                println!(
                    "{:12} {:13} {:15} mu = {:.3} (Table I mean {:.2}), sigma = {:.3}, c/(m g) = {:.2} s/m, rms = {:.3}",
                    r.module,
                    r.orientation,
                    r.model,
                    r.fit.mu,
                    r.quoted_mean,
                    r.fit.sigma,
                    r.fit.c_over_weight,
                    r.fit.rms
                );
            }
            println!("wrote {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("friction_fit: {e}");
            ExitCode::from(2)
        }
    }
}
