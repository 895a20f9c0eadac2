//! Identification: synthetic runs made by nereis with known parameters are recovered.

use approx::assert_relative_eq;
use nereis::metrics::{DirectionLaw, GaitSpec, Scenario, Substrate};
use nereis_optimize::{
    FitOptions, FitParameter, MeasuredRun, OptimizeError, add_marker_noise, fit_substrate,
    normal_quantile, simulate_tracks, student_t_quantile,
};

/// Table I single blade, transverse; `mu_t` the fitted tangential kinetic coefficient.
fn sand(mu_t: f64, amplitude_deg: f64) -> Result<Scenario, String> {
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

const TRUE_MU_T: f64 = 0.88;
const AMPLITUDES: [f64; 2] = [20.0, 30.0];
const MARKERS: [usize; 3] = [0, 5, 10];
const CYCLES: usize = 4;

fn clean_runs() -> Vec<MeasuredRun> {
    AMPLITUDES
        .iter()
        .map(|&a| MeasuredRun {
            name: format!("A{a}"),
            tracks: simulate_tracks(&sand(TRUE_MU_T, a).unwrap(), &MARKERS, CYCLES)
                .unwrap()
                .0,
        })
        .collect()
}

fn fit(runs: &[MeasuredRun], initial: f64) -> Result<nereis_optimize::FitResult, OptimizeError> {
    fit_substrate(
        runs,
        &[FitParameter {
            name: "substrate.tangential.mu".into(),
            initial,
        }],
        |x: &[f64], r: usize| sand(x[0], AMPLITUDES[r]),
        &FitOptions::default(),
    )
}

#[test]
fn zero_noise_recovers_the_parameter_to_1e_6() {
    let result = fit(&clean_runs(), 0.8).unwrap();
    assert_relative_eq!(result.estimate[0], TRUE_MU_T, max_relative = 1e-6);
    assert!(result.rss < 1e-16, "{}", result.rss);
    assert_eq!(result.residuals.len(), 2 * 2 * 2); // 2 runs x cycles 1, 3 x 2 metrics
}

/// 0.5 mm marker noise (each coordinate of each sample), 20 seeded trials in CI (the example
/// runs 100): the 95 % interval holds the true value in at least 19 of them (95 %).
#[test]
fn noisy_runs_are_recovered_within_their_confidence_intervals() {
    let clean = clean_runs();
    let mut inside = 0;
    let trials = 20;
    for seed in 0..trials {
        let noisy: Vec<MeasuredRun> = clean
            .iter()
            .enumerate()
            .map(|(r, run)| MeasuredRun {
                name: run.name.clone(),
                tracks: add_marker_noise(&run.tracks, 5e-4, 1000 * seed + r as u64).unwrap(),
            })
            .collect();
        let result = fit(&noisy, 0.8).unwrap();
        if result.ci_low[0] <= TRUE_MU_T && TRUE_MU_T <= result.ci_high[0] {
            inside += 1;
        }
    }
    assert!(inside * 100 >= 95 * trials, "{inside} of {trials}");
}

#[test]
fn quantiles_match_the_tables() {
    // Standard normal and Student-t 0.975 quantiles (Abramowitz and Stegun, Tables 26.1, 26.10).
    assert_relative_eq!(normal_quantile(0.975), 1.959964, max_relative = 1e-6);
    assert_relative_eq!(normal_quantile(0.995), 2.575829, max_relative = 1e-6);
    for (nu, t) in [
        (1, 12.7062),
        (2, 4.302653),
        (5, 2.570582),
        (10, 2.228139),
        (20, 2.085963),
        (60, 2.000298),
    ] {
        assert_relative_eq!(student_t_quantile(0.975, nu), t, max_relative = 1e-6);
    }
    assert_relative_eq!(student_t_quantile(0.995, 9), 3.249836, max_relative = 1e-6);
}

#[test]
fn an_undetermined_fit_is_refused() {
    let runs = clean_runs();
    let e = fit_substrate(
        &runs[..1],
        &[FitParameter {
            name: "x".into(),
            initial: 0.8,
        }],
        // The parameter does nothing: J^T J = 0.
        |_x: &[f64], _r: usize| sand(TRUE_MU_T, AMPLITUDES[0]),
        &FitOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(e, OptimizeError::Fit(_)), "{e}");
    let e = fit(&runs, f64::NAN).unwrap_err();
    assert!(matches!(e, OptimizeError::InvalidParameter { .. }), "{e}");
}
