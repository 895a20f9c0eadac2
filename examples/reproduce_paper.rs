//! Reproduce the paper's results: every study of model page §6, its CSV files and figures under
//! `out/reproduce_paper/`, and a summary table of every claim with the figure computed here and
//! whether it holds.
//!
//! ```text
//! cargo run --release --example reproduce_paper            # full grids
//! cargo run --release --example reproduce_paper -- --fast  # coarse grids, same code path (CI)
//! ```
//!
//! Exits with status 1 if an asserted item (1-6) does not hold.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use nereis::metrics::Progress;
use nereis_paper::paper::{
    self, BladeStudy, RatioLaw, RatioStudy, Resolution, SandStudy, TurningStudy,
};

fn bar(label: &str) -> ProgressBar {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>28} [{bar:30}] {pos}/{len} points ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    bar
}

fn run() -> Result<bool, paper::PaperError> {
    let fast = std::env::args().any(|a| a == "--fast");
    let res = if fast {
        Resolution::fast()
    } else {
        Resolution::full()
    };
    let out = PathBuf::from("out/reproduce_paper");
    let start = Instant::now();
    println!(
        "nereis: reproducing the paper ({} grids) into {}",
        if fast { "fast" } else { "full" },
        out.display()
    );

    let with_bar = |label: &str| {
        let b = bar(label);
        let b2 = b.clone();
        (b, move |p: Progress| {
            b2.set_length(p.total as u64);
            b2.set_position(p.done as u64);
        })
    };
    let (b, cb) = with_bar("viscous ratio x amplitude");
    let viscous = RatioStudy::run(RatioLaw::Viscous, &res, Some(&cb))?;
    b.finish();
    let (b, cb) = with_bar("Coulomb ratio x amplitude");
    let coulomb = RatioStudy::run(RatioLaw::Coulomb, &res, Some(&cb))?;
    b.finish();
    let (b, cb) = with_bar("fine sand amplitude x freq");
    let sand = SandStudy::run(&res, Some(&cb))?;
    b.finish();
    let (b, cb) = with_bar("blade orientation");
    let blades = BladeStudy::run(&res, Some(&cb))?;
    b.finish();
    println!("{:>28} ...", "turning, rotation, parking");
    let turning = TurningStudy::run(&res, 10.0)?;

    viscous.write(out.join("viscous_fig6"))?;
    coulomb.write(out.join("coulomb_fig7"))?;
    sand.write(out.join("stride_fig5"))?;
    blades.write(out.join("blade_orientation"))?;
    paper::gait_figures(out.join("gaits_fig4"), if fast { 2 } else { 5 }, 10.0)?;
    let fits = paper::friction_fits(out.join("friction_fit"))?;

    let claims = paper::claims(&viscous, &coulomb, &sand, &blades, &turning);
    let table = paper::summary_table(&claims);
    println!("\nmodel page §6, computed here:\n\n{table}");
    let single_perp = fits
        .iter()
        .find(|f| {
            f.module == "single-blade" && f.orientation == "perpendicular" && f.model == "coulomb"
        })
        .map(|f| f.fit.mu);
    if let Some(mu) = single_perp {
        println!(
            "Table I fit: single-blade perpendicular Coulomb mu = {mu:.3} (Table I mean 0.88)"
        );
    }
    let summary = out.join("summary.txt");
    std::fs::write(&summary, &table).map_err(|source| paper::PaperError::Io {
        path: summary.display().to_string(),
        source,
    })?;
    let asserted_hold = claims.iter().filter(|c| c.asserted).all(|c| c.holds);
    println!(
        "\n{} in {:.1} s; figures and CSV under {}",
        if asserted_hold {
            "All asserted items (1-6) hold"
        } else {
            "SOME ASSERTED ITEMS DO NOT HOLD"
        },
        start.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(asserted_hold)
}

fn main() -> ExitCode {
    match run() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("reproduce_paper: {e}");
            ExitCode::from(2)
        }
    }
}
