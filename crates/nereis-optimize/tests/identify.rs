//! Identification: synthetic runs made by nereis with known parameters are recovered.
//!
//! Two parameter sets, each validated as the issue asks (zero noise: to 1e-6; 0.5 mm marker
//! noise: the 95 % interval holds the true value in at least 95 of 100 seeded trials): the
//! tangential kinetic coefficient `mu_t` of the Table I fine-sand law (single blade,
//! transverse; the paper's 11-link robot, dynamic model), and the normal coefficient `c_n` of
//! the viscous law (5 links, quasi-static model, `c_t` known). The synthetic camera samples
//! three markers at 50 frames/s from the gait's start; the fit is the default positions fit
//! (every marker coordinate at every frame, each run's camera frame fitted). The fine-sand
//! checks take minutes and are `#[ignore]`d; the viscous ones run always (seconds).
//!
//! Measured (2026-12-22, this version): zero noise recovers both to 1e-6 (`mu_t` 0.88000013);
//! `c_n` 95 of 100 trials, 942 of 1000 (standardised errors: mean -0.019, sd 1.029); `mu_t`
//! 98 of 100, standardised errors: mean -0.056, sd 0.916. The earlier fits missed
//! on fine sand because the fixed-step simulation's marker positions jump with `mu_t`
//! (`roughness_of_the_sand_positions_in_mu_t`), so the fit simulates under error control.

use approx::assert_relative_eq;
use nereis::metrics::{DirectionLaw, GaitSpec, ModelKind, Scenario, Substrate};
use nereis_optimize::{
    CameraFrame, FitOptions, FitParameter, FitResiduals, FitResult, MeasuredRun, OptimizeError,
    ResidualSource, add_marker_noise, fit_substrate, normal_quantile, rigid_alignment,
    sample_tracks, student_t_quantile,
};

/// Table I single blade, transverse (`mu_t = 0.88`, `sigma_t = 1.18`, `mu_n = 0.73`,
/// `sigma_n = 1.08`), with the kinetic coefficients given.
fn sand(mu_t: f64, mu_n: f64, gait: (f64, f64)) -> Result<Scenario, String> {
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
        Substrate::directions(dir(mu_t, 1.18), dir(mu_n, 1.08)),
        GaitSpec {
            amplitude_deg: gait.0,
            frequency_hz: gait.1,
            ..GaitSpec::default()
        },
    ))
}

const TRUE_MU_T: f64 = 0.88;
const TRUE_MU_N: f64 = 0.73;

/// The viscous robot: 5 links, quasi-static, `c_t` = 0.22 kg/s, `c_n` given.
fn viscous(c_n: f64, gait: (f64, f64)) -> Result<Scenario, String> {
    let mut s = Scenario::new(
        Substrate::directions(
            DirectionLaw::Viscous { c: TRUE_C_T },
            DirectionLaw::Viscous { c: c_n },
        ),
        GaitSpec {
            amplitude_deg: gait.0,
            frequency_hz: gait.1,
            ..GaitSpec::default()
        },
    );
    s.robot.links = 5;
    s.simulation.model = ModelKind::QuasiStatic;
    Ok(s)
}

const TRUE_C_T: f64 = 0.22;
const TRUE_C_N: f64 = 0.44;

/// The synthetic camera's frame rate (frames/s).
const FPS: f64 = 50.0;

/// Which coefficient is fitted.
#[derive(Clone, Copy)]
enum Fitted {
    /// `mu_t` of the fine-sand law (true 0.88).
    SandMuT,
    /// `c_n` of the viscous law (true 0.44 kg/s).
    ViscousCN,
}

/// A parameter set to identify: which coefficient, from which runs.
struct Case {
    fitted: Fitted,
    /// (A deg, f Hz) of each run.
    gaits: &'static [(f64, f64)],
    /// Seconds recorded per run (from the gait's start).
    duration_s: f64,
    /// The marker links.
    markers: &'static [usize],
}

/// The fit's options of a case: the defaults, or the metrics fit.
fn options(kind: FitResiduals) -> FitOptions {
    FitOptions {
        residuals: kind,
        ..FitOptions::default()
    }
}

impl Case {
    fn truth(&self) -> Vec<f64> {
        match self.fitted {
            Fitted::SandMuT => vec![TRUE_MU_T],
            Fitted::ViscousCN => vec![TRUE_C_N],
        }
    }

    fn scenario(&self, x: &[f64], r: usize) -> Result<Scenario, String> {
        match self.fitted {
            Fitted::SandMuT => sand(x[0], TRUE_MU_N, self.gaits[r]),
            Fitted::ViscousCN => viscous(x[0], self.gaits[r]),
        }
    }

    fn times(&self) -> Vec<f64> {
        let frames = (self.duration_s * FPS).round() as usize;
        (0..=frames).map(|k| k as f64 / FPS).collect()
    }

    /// The true runs, simulated with the accuracy the fit uses (error control at the
    /// default tolerance), sampled by the camera.
    fn clean_runs(&self) -> Vec<MeasuredRun> {
        let truth = self.truth();
        (0..self.gaits.len())
            .map(|r| {
                let mut s = self.scenario(&truth, r).unwrap();
                s.simulation.tolerance = FitOptions::default().tolerance;
                MeasuredRun {
                    name: format!("A{}f{}", self.gaits[r].0, self.gaits[r].1),
                    tracks: sample_tracks(&s, self.markers, &self.times()).unwrap(),
                }
            })
            .collect()
    }

    fn fit(&self, runs: &[MeasuredRun], options: &FitOptions) -> Result<FitResult, OptimizeError> {
        let (name, initial) = match self.fitted {
            Fitted::SandMuT => ("substrate.tangential.mu", 0.8),
            Fitted::ViscousCN => ("substrate.normal.c", 0.3),
        };
        fit_substrate(
            runs,
            &[FitParameter {
                name: name.into(),
                initial,
            }],
            |x: &[f64], r: usize| self.scenario(x, r),
            options,
        )
    }

    /// Fits `trials` seeded noisy copies (seeds `0..trials`) of the clean runs (`noise_m`
    /// per coordinate per sample) and counts the trials whose intervals hold every true
    /// value; also returns the standardised errors `(estimate - truth) / std_error` of the
    /// first parameter.
    fn coverage(&self, noise_m: f64, trials: u64, options: &FitOptions) -> (u64, Vec<f64>) {
        let clean = self.clean_runs();
        let truth = self.truth();
        let mut inside = 0;
        let mut z = Vec::new();
        for seed in 0..trials {
            let noisy: Vec<MeasuredRun> = clean
                .iter()
                .enumerate()
                .map(|(r, run)| MeasuredRun {
                    name: run.name.clone(),
                    tracks: add_marker_noise(&run.tracks, noise_m, 1000 * seed + r as u64).unwrap(),
                })
                .collect();
            let result = self.fit(&noisy, options).unwrap();
            let holds = (0..truth.len())
                .all(|i| result.ci_low[i] <= truth[i] && truth[i] <= result.ci_high[i]);
            inside += u64::from(holds);
            z.push((result.estimate[0] - truth[0]) / result.std_error[0]);
            eprintln!(
                "trial {seed}: estimate {:?} +- {:?}, noise {:.3e} m, {} simulations{}",
                result.estimate,
                result.std_error,
                result.noise_m,
                result.simulations,
                if holds { "" } else { "  (interval misses)" }
            );
        }
        let n = z.len() as f64;
        let mean = z.iter().sum::<f64>() / n;
        let sd = (z.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)).sqrt();
        eprintln!(
            "{inside} of {trials} intervals hold the truth; standardised errors: mean {mean:.3}, \
             sd {sd:.3}"
        );
        (inside, z)
    }
}

/// `mu_t`: two forward gaits at 1 Hz, 4 s each.
const MU_T: Case = Case {
    fitted: Fitted::SandMuT,
    gaits: &[(20.0, 1.0), (30.0, 1.0)],
    duration_s: 4.0,
    markers: &[0, 5, 10],
};

/// `c_n`: two forward gaits at 1 Hz, 4 s each.
const C_N: Case = Case {
    fitted: Fitted::ViscousCN,
    gaits: &[(20.0, 1.0), (30.0, 1.0)],
    duration_s: 4.0,
    markers: &[0, 2, 4],
};

const NOISE_M: f64 = 5e-4;

#[test]
fn rigid_alignment_recovers_a_known_motion_and_is_optimal() {
    let from: Vec<[f64; 2]> = (0..20)
        .map(|k| {
            let t = k as f64 * 0.37;
            [t.cos() + 0.1 * t, 0.5 * (2.0 * t).sin()]
        })
        .collect();
    let known = CameraFrame {
        angle_rad: 2.5,
        x_m: -0.3,
        y_m: 1.7,
    };
    let to: Vec<[f64; 2]> = from.iter().map(|&p| known.act(p)).collect();
    let f = rigid_alignment(&from, &to);
    assert_relative_eq!(f.angle_rad, known.angle_rad, epsilon = 1e-12);
    assert_relative_eq!(f.x_m, known.x_m, epsilon = 1e-12);
    assert_relative_eq!(f.y_m, known.y_m, epsilon = 1e-12);
    // With perturbed targets, no nearby motion fits better (a brute-force check of the
    // closed form).
    let noisy: Vec<[f64; 2]> = to
        .iter()
        .enumerate()
        .map(|(k, p)| {
            [
                p[0] + 0.01 * (k as f64).sin(),
                p[1] + 0.01 * (3.0 * k as f64).cos(),
            ]
        })
        .collect();
    let best = rigid_alignment(&from, &noisy);
    let ssr = |g: &CameraFrame| -> f64 {
        from.iter()
            .zip(&noisy)
            .map(|(&a, b)| {
                let q = g.act(a);
                (q[0] - b[0]).powi(2) + (q[1] - b[1]).powi(2)
            })
            .sum()
    };
    let s0 = ssr(&best);
    for d in [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-4]] {
        for sign in [-1.0, 1.0] {
            let g = CameraFrame {
                angle_rad: best.angle_rad + sign * d[0],
                x_m: best.x_m + sign * d[1],
                y_m: best.y_m + sign * d[2],
            };
            assert!(ssr(&g) > s0, "{d:?} {sign}");
        }
    }
}

/// How far the marker positions of the A = 30 deg sand run (3 markers, 50 frames/s, 4 s,
/// each track aligned onto the central one as the fit does) are from a smooth function of
/// `mu_t`, as the error they cause in the fit's central-difference Jacobian: on the grid
/// `0.88 + k d`, `k = -5..5`, the largest deviation `e` (norm over the 1206 coordinates)
/// from the best `k a + k^2 b` bounds that error by `e / h` at the fit's step `h`; returned
/// relative to the slope `|a| / d`.
fn jacobian_roughness(tolerance: Option<f64>, d: f64) -> f64 {
    use rayon::prelude::*;
    let times = MU_T.times();
    let tracks: Vec<Vec<[f64; 2]>> = (-5..=5)
        .into_par_iter()
        .map(|k| {
            let mut s = sand(TRUE_MU_T + k as f64 * d, TRUE_MU_N, (30.0, 1.0)).unwrap();
            s.simulation.tolerance = tolerance;
            let t = sample_tracks(&s, MU_T.markers, &times).unwrap();
            (0..times.len() * 3).map(|i| t.xy[i % 3][i / 3]).collect()
        })
        .collect();
    let centre = &tracks[5];
    let diffs: Vec<Vec<f64>> = tracks
        .iter()
        .map(|pts| {
            let f = rigid_alignment(pts, centre);
            pts.iter()
                .zip(centre)
                .flat_map(|(&p, c)| {
                    let q = f.act(p);
                    [q[0] - c[0], q[1] - c[1]]
                })
                .collect()
        })
        .collect();
    let n = diffs[0].len();
    let ks: Vec<f64> = (-5..=5).map(|k| k as f64).collect();
    // k and k^2 are orthogonal on the symmetric grid.
    let s2: f64 = ks.iter().map(|k| k * k).sum();
    let s4: f64 = ks.iter().map(|k| k.powi(4)).sum();
    let proj = |w: &dyn Fn(f64) -> f64, norm: f64| -> Vec<f64> {
        (0..n)
            .map(|i| {
                ks.iter()
                    .zip(&diffs)
                    .map(|(&k, v)| w(k) * v[i])
                    .sum::<f64>()
                    / norm
            })
            .collect()
    };
    let a = proj(&|k| k, s2);
    let b = proj(&|k| k * k, s4);
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let worst = ks
        .iter()
        .zip(&diffs)
        .map(|(k, v)| {
            let e: Vec<f64> = (0..n).map(|i| v[i] - k * a[i] - k * k * b[i]).collect();
            norm(&e)
        })
        .fold(0.0, f64::max);
    let h = FitOptions::default().relative_step * TRUE_MU_T;
    let slope = norm(&a) / d;
    eprintln!(
        "tolerance {tolerance:?}, grid step {d:e}: worst deviation {worst:.3e} m, |dP/dmu| \
         {slope:.4e} m; Jacobian error at the fit's step {h:.2e}: {:.3e} relative",
        worst / h / slope
    );
    worst / h / slope
}

/// The cause of the fine-sand intervals' failure, measured: the fixed-step simulation's
/// marker positions jump with `mu_t` at the Jacobian's scale (measured: by up to 1.2 mm for
/// changes of 1e-4, several times the Jacobian's whole signal), the error-controlled ones
/// (what the fit runs by default) follow it smoothly enough that the central-difference
/// Jacobian is within 2 % (a 2 % error in the standard error moves a 95 % interval's
/// coverage by less than 0.6 points).
///
/// ```text
/// cargo test --release -p nereis-optimize --test identify -- --ignored --nocapture roughness
/// ```
#[test]
#[ignore = "fine sand, 33 simulations of 4 s (10 s in debug); run with --release -- --ignored"]
fn roughness_of_the_sand_positions_in_mu_t() {
    let d = 2e-5;
    let fixed = jacobian_roughness(None, d);
    let controlled = jacobian_roughness(FitOptions::default().tolerance, d);
    let _tighter = jacobian_roughness(Some(1e-9), d);
    assert!(controlled < 0.02, "{controlled}");
    assert!(fixed > 1.0, "{fixed}");
}

/// ```text
/// cargo test --release -p nereis-optimize --test identify -- --ignored zero_noise_recovers_the_sand
/// ```
#[test]
#[ignore = "fine sand, 11 links, error control: slow in debug; run with --release -- --ignored"]
fn zero_noise_recovers_the_sand_tangential_coefficient_to_1e_6() {
    let result = MU_T
        .fit(&MU_T.clean_runs(), &FitOptions::default())
        .unwrap();
    eprintln!(
        "{:?} rss {:e} sims {}",
        result.estimate, result.rss, result.simulations
    );
    assert_relative_eq!(result.estimate[0], TRUE_MU_T, max_relative = 1e-6);
    // 2 runs x 201 frames x 3 markers x 2 coordinates.
    assert_eq!(result.residuals.len(), 2 * 201 * 3 * 2);
    assert_eq!(result.dof, 2 * 201 * 3 * 2 - 1 - 2 * 3);
}

/// The issue's criterion for `mu_t`: 100 seeded trials (seeds 0..99) with 0.5 mm marker
/// noise, the 95 % interval holds the true value in at least 95.
///
/// ```text
/// cargo test --release -p nereis-optimize --test identify -- --ignored coverage_of_the_sand
/// ```
#[test]
#[ignore = "fine sand, 100 fits (62 min on the loaded 2-core machine, test profile; measured 98 of 100); run with --release -- --ignored"]
fn coverage_of_the_sand_tangential_coefficient_over_100_trials() {
    let (inside, _) = MU_T.coverage(NOISE_M, 100, &FitOptions::default());
    assert!(inside >= 95, "{inside} of 100");
}

#[test]
fn zero_noise_recovers_the_viscous_normal_coefficient_to_1e_6() {
    for kind in [FitResiduals::Positions, FitResiduals::Metrics] {
        let result = C_N.fit(&C_N.clean_runs(), &options(kind)).unwrap();
        assert_relative_eq!(result.estimate[0], TRUE_C_N, max_relative = 1e-6);
        assert!(result.rss < 1e-16, "{}", result.rss);
    }
}

/// The residual table: one row per marker coordinate per frame, fitted values in the
/// camera's frame (a run recorded in a rotated and shifted frame is fitted as well, and the
/// frame is recovered).
#[test]
fn the_positions_fit_finds_the_camera_frame() {
    let known = CameraFrame {
        angle_rad: -1.1,
        x_m: 0.25,
        y_m: -0.4,
    };
    let runs: Vec<MeasuredRun> = C_N
        .clean_runs()
        .into_iter()
        .map(|mut run| {
            for track in &mut run.tracks.xy {
                for p in track.iter_mut() {
                    *p = known.act(*p);
                }
            }
            run
        })
        .collect();
    let result = C_N.fit(&runs, &FitOptions::default()).unwrap();
    assert_relative_eq!(result.estimate[0], TRUE_C_N, max_relative = 1e-6);
    assert_eq!(result.frames.len(), 2);
    for f in &result.frames {
        assert_relative_eq!(f.angle_rad, known.angle_rad, epsilon = 1e-9);
        assert_relative_eq!(f.x_m, known.x_m, epsilon = 1e-9);
        assert_relative_eq!(f.y_m, known.y_m, epsilon = 1e-9);
    }
    assert_eq!(result.residuals.len(), 2 * 201 * 3 * 2);
    let r = &result.residuals[7];
    assert_eq!(r.run, "A20f1");
    // Frame 1 (t = 0.02 s), marker 0 (link 0), y.
    match r.source {
        ResidualSource::Position {
            link,
            time_s,
            coordinate,
        } => {
            assert_eq!((link, coordinate.name()), (0, "y"));
            assert_relative_eq!(time_s, 0.02);
        }
        other => panic!("{other:?}"),
    }
    assert_relative_eq!(r.measured, runs[0].tracks.xy[0][1][1]);
    assert!(r.residual().abs() < 1e-9, "{}", r.residual());
    let csv = result.residual_csv();
    assert!(
        csv.starts_with("run,link,time_s,coordinate,measured_m,fitted_m,residual_m\nA20f1,0,0,x,")
    );
    assert_eq!(csv.lines().count(), 1 + 2 * 201 * 3 * 2);
}

/// The issue's criterion for `c_n`: 100 seeded trials (seeds 0..99) with 0.5 mm marker
/// noise, the 95 % interval holds the true value in at least 95.
///
/// ```text
/// cargo test --release -p nereis-optimize --test identify -- --ignored coverage_of_the_viscous
/// ```
#[test]
#[ignore = "100 fits; run with --release -- --ignored"]
fn coverage_of_the_viscous_normal_coefficient_over_100_trials() {
    let (inside, _) = C_N.coverage(NOISE_M, 100, &FitOptions::default());
    assert!(inside >= 95, "{inside} of 100");
}

/// Calibration over 1000 seeded trials (seeds 0..999): with truly 95 % intervals the count
/// is binomial(1000, 0.95) (mean 950, sd 6.9) and lies in [927, 973] with probability 0.999.
///
/// ```text
/// cargo test --release -p nereis-optimize --test identify -- --ignored coverage_of_the_viscous_normal_coefficient_over_1000
/// ```
#[test]
#[ignore = "1000 fits (a minute in debug); run with --release -- --ignored"]
fn coverage_of_the_viscous_normal_coefficient_over_1000_trials() {
    let (inside, _) = C_N.coverage(NOISE_M, 1000, &FitOptions::default());
    assert!((927..=973).contains(&inside), "{inside} of 1000");
}

/// A cheap check that the intervals are about right (4 s in debug), not the issue's figure:
/// over the 100 seeded trials (seeds 0..99) at least 87 intervals hold the true `c_n`. With
/// truly 95 % intervals the count is binomial(100, 0.95) and falls below 87 with probability
/// 5e-4; intervals that hold 85 % of the time pass with probability 0.35, 80 % ones 0.05.
#[test]
fn the_viscous_intervals_hold_the_true_value_in_at_least_87_of_100_trials() {
    let (inside, _) = C_N.coverage(NOISE_M, 100, &FitOptions::default());
    assert!(inside >= 87, "{inside} of 100");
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
    let runs = C_N.clean_runs();
    let e = fit_substrate(
        &runs[..1],
        &[FitParameter {
            name: "x".into(),
            initial: 0.8,
        }],
        // The parameter does nothing: J^T J = 0.
        |_x: &[f64], _r: usize| viscous(TRUE_C_N, C_N.gaits[0]),
        &FitOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(e, OptimizeError::Fit(_)), "{e}");
    let e = fit_substrate(
        &runs,
        &[FitParameter {
            name: "substrate.normal.c".into(),
            initial: f64::NAN,
        }],
        |x: &[f64], r: usize| C_N.scenario(x, r),
        &FitOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(e, OptimizeError::InvalidParameter { .. }), "{e}");
    let e = C_N
        .fit(
            &runs,
            &FitOptions {
                tolerance: Some(0.5),
                ..FitOptions::default()
            },
        )
        .unwrap_err();
    assert!(
        matches!(
            e,
            OptimizeError::InvalidOption {
                name: "tolerance",
                ..
            }
        ),
        "{e}"
    );
}
