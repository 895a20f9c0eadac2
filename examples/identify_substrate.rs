//! Synthetic camera runs -> the fitted Table I row: the tangential kinetic coefficient of the
//! single blade on fine sand (blade transverse, Table I: mu = 0.88) recovered from marker
//! tracks of two forward gaits (A = 20 and 30 deg, f = 1 Hz) with 0.5 mm marker noise, its
//! 95 % confidence interval, and the coverage over 100 seeded noise draws.
//!
//! ```text
//! cargo run --release --example identify_substrate            # 100 trials
//! cargo run --release --example identify_substrate -- --fast  # 10 trials
//! ```
//!
//! Writes `out/identify_substrate/`: `residuals.csv` (the first trial's residual table),
//! `trials.csv` (estimate and interval per trial), `fit.svg` (measured strides per cycle and
//! the fitted model's).

use std::fmt::Write as _;
use std::path::Path;

use nereis::metrics::{DirectionLaw, GaitSpec, Scenario, Substrate};
use nereis_optimize::{
    FitOptions, FitParameter, MeasuredRun, add_marker_noise, fit_substrate, measure_cycles,
    simulate_tracks,
};
use nereis_paper::plot::{self, LineSpec, Series};

const TRUE_MU_T: f64 = 0.88;
const AMPLITUDES: [f64; 2] = [20.0, 30.0];
const MARKERS: [usize; 3] = [0, 5, 10];
const CYCLES: usize = 8;
const NOISE_M: f64 = 5e-4;

fn sand(mu_t: f64, amplitude_deg: f64) -> Result<Scenario, String> {
    // The fine-sand law of Table I with blades across the link, tangential mu varied.
    let dir = |mu: f64, sigma: f64| DirectionLaw::General {
        mu,
        sigma: sigma.max(mu),
        c: 0.0,
        v_b: 0.001,
        mu_neg: None,
        sigma_neg: None,
        c_neg: None,
        v_b_neg: None,
    };
    Ok(Scenario::new(
        Substrate::directions(dir(mu_t, 1.18), dir(0.73, 1.08)),
        GaitSpec {
            amplitude_deg,
            ..GaitSpec::default()
        },
    ))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let trials: u64 = if std::env::args().any(|a| a == "--fast") {
        10
    } else {
        100
    };
    let out = Path::new("out/identify_substrate");
    std::fs::create_dir_all(out)?;
    let clean: Vec<MeasuredRun> = AMPLITUDES
        .iter()
        .map(|&a| -> Result<MeasuredRun, Box<dyn std::error::Error>> {
            Ok(MeasuredRun {
                name: format!("A{a}"),
                tracks: simulate_tracks(&sand(TRUE_MU_T, a)?, &MARKERS, CYCLES)?.0,
            })
        })
        .collect::<Result<_, _>>()?;
    let params = [FitParameter {
        name: "substrate.tangential.mu".into(),
        initial: 0.8,
    }];
    let options = FitOptions::default();
    let mut inside = 0;
    let mut csv = String::from("trial,estimate,std_error,ci_low,ci_high,inside\n");
    let mut first = None;
    for seed in 0..trials {
        let noisy: Vec<MeasuredRun> = clean
            .iter()
            .enumerate()
            .map(
                |(r, run)| -> Result<MeasuredRun, Box<dyn std::error::Error>> {
                    Ok(MeasuredRun {
                        name: run.name.clone(),
                        tracks: add_marker_noise(&run.tracks, NOISE_M, 1000 * seed + r as u64)?,
                    })
                },
            )
            .collect::<Result<_, _>>()?;
        let fit = fit_substrate(
            &noisy,
            &params,
            |x: &[f64], r: usize| sand(x[0], AMPLITUDES[r]),
            &options,
        )?;
        let ok = fit.ci_low[0] <= TRUE_MU_T && TRUE_MU_T <= fit.ci_high[0];
        inside += usize::from(ok);
        writeln!(
            csv,
            "{seed},{},{},{},{},{ok}",
            fit.estimate[0], fit.std_error[0], fit.ci_low[0], fit.ci_high[0]
        )?;
        if first.is_none() {
            first = Some((noisy, fit));
        }
    }
    std::fs::write(out.join("trials.csv"), csv)?;
    let (noisy, fit) = first.ok_or("no trial")?;
    std::fs::write(out.join("residuals.csv"), fit.residual_csv())?;
    println!(
        "Table I, single blade, transverse, tangential mu: true {TRUE_MU_T}; trial 0 fit {:.5} \
         +- {:.5} (95 % interval [{:.5}, {:.5}], {} residuals, {} simulations)",
        fit.estimate[0],
        fit.std_error[0],
        fit.ci_low[0],
        fit.ci_high[0],
        fit.residuals.len(),
        fit.simulations
    );
    println!(
        "coverage: the 95 % interval holds the true value in {inside} of {trials} trials \
         ({:.0} %), marker noise {} mm",
        100.0 * inside as f64 / trials as f64,
        NOISE_M * 1e3
    );
    // Measured strides per cycle (all cycles) and the fitted model's, per run.
    let mut series = Vec::new();
    for (r, run) in noisy.iter().enumerate() {
        let model = sand(fit.estimate[0], AMPLITUDES[r])?;
        let (tracks, period, wave) = simulate_tracks(&model, &MARKERS, CYCLES)?;
        let sim = measure_cycles(&tracks, period, wave, 0)?;
        let meas = measure_cycles(&run.tracks, period, wave, 0)?;
        series.push(Series {
            name: format!("{} measured", run.name),
            points: meas
                .iter()
                .map(|k| (k.cycle as f64, 1e3 * k.stride_m))
                .collect(),
            markers: true,
        });
        series.push(Series {
            name: format!("{} fitted model", run.name),
            points: sim
                .iter()
                .map(|k| (k.cycle as f64, 1e3 * k.stride_m))
                .collect(),
            markers: false,
        });
    }
    plot::line_plot(
        out.join("fit.svg"),
        &LineSpec {
            title: format!(
                "Fitted tangential mu = {:.4} (true {TRUE_MU_T}), 0.5 mm marker noise",
                fit.estimate[0]
            ),
            x_label: "cycle".into(),
            y_label: "stride S_L (mm/cycle)".into(),
            series,
            legend: plot::LegendPosition::LowerRight,
            ..LineSpec::default()
        },
    )?;
    println!("wrote {}", out.display());
    Ok(())
}
