//! Synthetic camera runs -> the fitted Table I row: the tangential kinetic coefficient of the
//! single blade on fine sand (blade transverse, Table I: mu = 0.88) recovered from the tracks
//! of three markers (links 0, 5, 10 of the paper's 11-link robot) filmed at 50 frames/s for
//! 4 s of two forward gaits (A = 20 and 30 deg, f = 1 Hz) with 0.5 mm marker noise; the fit
//! compares every marker coordinate at every frame (each run's camera frame fitted too), and
//! gives a 95 % confidence interval; then the coverage over seeded noise draws (seeds from 0).
//!
//! ```text
//! cargo run --release --example identify_substrate            # 100 trials
//! cargo run --release --example identify_substrate -- --fast  # 10 trials
//! ```
//!
//! Writes `out/identify_substrate/`: `residuals.csv` (the first trial's residual table, one
//! row per marker coordinate per frame), `trials.csv` (estimate and interval per trial),
//! `fit.svg` (the measured head-marker path of each run and the fitted model's, in the
//! camera's frame).

use std::fmt::Write as _;
use std::path::Path;

use nereis::metrics::{DirectionLaw, GaitSpec, Scenario, Substrate};
use nereis::optimize::{
    FitOptions, FitParameter, MeasuredRun, add_marker_noise, fit_substrate, sample_tracks,
};
use nereis_paper::plot::{self, LineSpec, Series};

const TRUE_MU_T: f64 = 0.88;
const AMPLITUDES: [f64; 2] = [20.0, 30.0];
const MARKERS: [usize; 3] = [0, 5, 10];
const FPS: f64 = 50.0;
const DURATION_S: f64 = 4.0;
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
    let options = FitOptions::default();
    let times: Vec<f64> = (0..=(DURATION_S * FPS).round() as usize)
        .map(|k| k as f64 / FPS)
        .collect();
    // The true runs, simulated at the accuracy the fit uses.
    let clean: Vec<MeasuredRun> = AMPLITUDES
        .iter()
        .map(|&a| -> Result<MeasuredRun, Box<dyn std::error::Error>> {
            let mut s = sand(TRUE_MU_T, a)?;
            s.simulation.tolerance = options.tolerance;
            Ok(MeasuredRun {
                name: format!("A{a}"),
                tracks: sample_tracks(&s, &MARKERS, &times)?,
            })
        })
        .collect::<Result<_, _>>()?;
    let params = [FitParameter {
        name: "substrate.tangential.mu".into(),
        initial: 0.8,
    }];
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
         +- {:.5} (95 % interval [{:.5}, {:.5}]; {} residuals, noise estimate {:.3} mm; {} \
         simulations, {} steps, {} Newton iterations)",
        fit.estimate[0],
        fit.std_error[0],
        fit.ci_low[0],
        fit.ci_high[0],
        fit.residuals.len(),
        1e3 * fit.noise_m,
        fit.simulations,
        fit.steps,
        fit.newton_iterations
    );
    println!(
        "coverage: the 95 % interval holds the true value in {inside} of {trials} trials \
         ({:.0} %), marker noise {} mm",
        100.0 * inside as f64 / trials as f64,
        NOISE_M * 1e3
    );
    // The head marker's path, measured and fitted (in the camera frame), per run.
    let mut series = Vec::new();
    let head = MARKERS.len() - 1;
    for (r, run) in noisy.iter().enumerate() {
        let mut model = sand(fit.estimate[0], AMPLITUDES[r])?;
        model.simulation.tolerance = options.tolerance;
        let sim = sample_tracks(&model, &MARKERS, &run.tracks.times)?;
        let frame = fit.frames[r];
        series.push(Series {
            name: format!("{} measured", run.name),
            points: run.tracks.xy[head]
                .iter()
                .map(|p| (1e3 * p[0], 1e3 * p[1]))
                .collect(),
            markers: true,
        });
        series.push(Series {
            name: format!("{} fitted model", run.name),
            points: sim.xy[head]
                .iter()
                .map(|&p| {
                    let q = frame.act(p);
                    (1e3 * q[0], 1e3 * q[1])
                })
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
            x_label: "head marker x (mm)".into(),
            y_label: "head marker y (mm)".into(),
            series,
            legend: plot::LegendPosition::LowerRight,
            ..LineSpec::default()
        },
    )?;
    println!("wrote {}", out.display());
    Ok(())
}
