//! Table I, presets, calibration and validation.

use approx::assert_relative_eq;
use nalgebra::Vector2;
use proptest::prelude::*;
use resistive_friction::{
    BladeOrientation, ContactLaw, ContactModule, Direction, DirectionalLaw, FitModel,
    FrictionError, GeneralLaw, LinkEnvironment, Mounting, Parameter, Preset, Regularization,
    Requirement, Side, StribeckParams, TABLE_I_MULTI_BLADE, TABLE_I_SINGLE_BLADE, fit,
};

// ---------- Table I and presets ----------

/// Arithmetic mean, written out independently of the crate's fit.
fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

#[test]
fn table_i_numbers_are_the_papers() {
    let s = TABLE_I_SINGLE_BLADE;
    assert_eq!(s.static_coefficients, (1.08, 1.18));
    assert_eq!(s.dynamic_parallel, [0.73, 0.68, 0.71, 0.76, 0.77]);
    assert_eq!(s.dynamic_perpendicular, [0.85, 0.85, 0.89, 0.91, 0.92]);
    assert_eq!(s.quoted_means, (0.73, 0.88));
    let m = TABLE_I_MULTI_BLADE;
    assert_eq!(m.static_coefficients, (1.09, 1.22));
    assert_eq!(m.dynamic_parallel, [0.93, 0.96, 0.84, 1.07, 0.97]);
    assert_eq!(m.dynamic_perpendicular, [1.15, 1.07, 1.12, 1.26, 1.19]);
    assert_eq!(m.quoted_means, (0.95, 1.15));
    for t in [s, m] {
        assert_eq!(t.velocities, [5.8e-3, 8.0e-3, 11.0e-3, 13.4e-3, 18.2e-3]);
    }
}

#[test]
fn table_i_row_means_match_quoted_means() {
    // Three of the four printed means are the row means rounded to two decimals ...
    for (row, quoted) in [
        (TABLE_I_SINGLE_BLADE.dynamic_parallel, 0.73),
        (TABLE_I_SINGLE_BLADE.dynamic_perpendicular, 0.88),
        (TABLE_I_MULTI_BLADE.dynamic_parallel, 0.95),
    ] {
        assert!(
            (mean(&row) - quoted).abs() <= 0.005 + 1e-12,
            "{} vs {quoted}",
            mean(&row)
        );
    }
    // ... while the multi-blade perpendicular mean is 1.158, printed 1.15: all four are
    // consistent with truncation to two decimals, not with rounding.
    let mbp = mean(&TABLE_I_MULTI_BLADE.dynamic_perpendicular);
    assert_relative_eq!(mbp, 1.158, max_relative = 1e-12);
    assert!((mbp - 1.15f64).abs() > 0.005);
    for t in [TABLE_I_SINGLE_BLADE, TABLE_I_MULTI_BLADE] {
        for o in [BladeOrientation::Parallel, BladeOrientation::Perpendicular] {
            let truncated = (mean(t.dynamic(o)) * 100.0 + 1e-9).floor() / 100.0;
            assert_relative_eq!(truncated, t.quoted_mean(o), max_relative = 1e-12);
        }
    }
}

fn sides(law: &ContactLaw) -> (StribeckParams, StribeckParams) {
    match law {
        ContactLaw::Separable {
            tangential: DirectionalLaw::General(t),
            normal: DirectionalLaw::General(n),
        } => {
            assert!(t.is_symmetric() && n.is_symmetric());
            (t.positive, n.positive)
        }
        other => panic!("preset is not the general law: {other:?}"),
    }
}

#[test]
fn single_blade_transverse_is_the_papers_simulation_law() {
    // Section III-A: normal {mu 0.73, sigma 1.08, c 0}, tangential {mu 0.88, sigma 1.18, c 0},
    // v_b = 1 mm/s.
    let (t, n) = sides(&Preset::FineSandSingleBladeTransverse.contact_law());
    assert_eq!(
        t,
        StribeckParams {
            mu: 0.88,
            sigma: 1.18,
            c: 0.0,
            v_b: 1e-3
        }
    );
    assert_eq!(
        n,
        StribeckParams {
            mu: 0.73,
            sigma: 1.08,
            c: 0.0,
            v_b: 1e-3
        }
    );
}

#[test]
fn presets_use_quoted_means_and_swap_when_longitudinal() {
    let (t, n) = sides(&Preset::FineSandSingleBladeLongitudinal.contact_law());
    assert_eq!((t.mu, t.sigma, n.mu, n.sigma), (0.73, 1.08, 0.88, 1.18));
    let (t, n) = sides(&Preset::FineSandMultiBladeTransverse.contact_law());
    assert_eq!((t.mu, t.sigma, n.mu, n.sigma), (1.15, 1.22, 0.95, 1.09));
    let (t, n) = sides(&Preset::FineSandMultiBladeLongitudinal.contact_law());
    assert_eq!((t.mu, t.sigma, n.mu, n.sigma), (0.95, 1.09, 1.15, 1.22));
    for p in Preset::ALL {
        let (t, n) = sides(&p.contact_law());
        assert_eq!((t.c, t.v_b, n.c, n.v_b), (0.0, 1e-3, 0.0, 1e-3));
        p.contact_law().validate().unwrap();
        // mu_T / mu_N: > 1 (polychaete-like) when transverse, < 1 when longitudinal.
        match p.mounting() {
            Mounting::Transverse => assert!(t.mu > n.mu),
            Mounting::Longitudinal => assert!(t.mu < n.mu),
        }
    }
    assert_eq!(
        Preset::FineSandMultiBladeLongitudinal.module(),
        ContactModule::MultiBlade
    );
}

#[test]
fn preset_names_round_trip_and_errors_list_them() {
    assert_eq!(
        Preset::FineSandSingleBladeTransverse.name(),
        "fine-sand-single-blade-transverse"
    );
    assert_eq!(
        Preset::FineSandSingleBladeLongitudinal.name(),
        "fine-sand-single-blade-longitudinal"
    );
    assert_eq!(
        Preset::FineSandMultiBladeTransverse.name(),
        "fine-sand-multi-blade-transverse"
    );
    assert_eq!(
        Preset::FineSandMultiBladeLongitudinal.name(),
        "fine-sand-multi-blade-longitudinal"
    );
    for p in Preset::ALL {
        assert_eq!(Preset::from_name(p.name()).unwrap(), p);
        assert_eq!(p.name().parse::<Preset>().unwrap(), p);
        assert_eq!(p.to_string(), p.name());
    }
    let err = Preset::from_name("Fine-Sand").unwrap_err();
    assert_eq!(
        err,
        FrictionError::UnknownPreset {
            name: "Fine-Sand".into()
        }
    );
    let msg = err.to_string();
    for p in Preset::ALL {
        assert!(msg.contains(p.name()), "{msg}");
    }
}

// ---------- calibration ----------

#[test]
fn coulomb_fit_of_single_blade_perpendicular_row_is_its_mean() {
    let samples = TABLE_I_SINGLE_BLADE.dynamic_samples(BladeOrientation::Perpendicular);
    let f = fit(&samples, FitModel::Coulomb).unwrap();
    // Least squares for a constant is the mean: 0.884, quoted as 0.88.
    assert_relative_eq!(f.mu, 0.884, max_relative = 1e-12);
    assert!((f.mu - 0.88).abs() < 0.005);
    assert_eq!(f.sigma, f.mu);
    assert_eq!(f.v_b, None);
    // Residual: sum of squared deviations from the mean, by hand:
    // (-0.034)^2 * 2 + 0.006^2 + 0.026^2 + 0.036^2 = 4.32e-3.
    assert_relative_eq!(f.sum_of_squares, 4.32e-3, max_relative = 1e-9);
    assert_relative_eq!(f.rms, (4.32e-3f64 / 5.0).sqrt(), max_relative = 1e-9);
    assert_eq!(f.samples, 5);
    assert_eq!(
        f.directional_law(1.0).unwrap(),
        DirectionalLaw::Coulomb { mu: f.mu }
    );
}

#[test]
fn coulomb_viscous_fit_is_simple_linear_regression() {
    let samples = TABLE_I_SINGLE_BLADE.dynamic_samples(BladeOrientation::Perpendicular);
    let f = fit(&samples, FitModel::CoulombViscous).unwrap();
    // Closed form: slope = S_xy / S_xx, intercept = mean(y) - slope mean(x).
    let xs: Vec<f64> = samples.iter().map(|s| s.0).collect();
    let ys: Vec<f64> = samples.iter().map(|s| s.1).collect();
    let (mx, my) = (mean(&xs), mean(&ys));
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let slope = sxy / sxx;
    assert_relative_eq!(f.c_over_weight, slope, max_relative = 1e-10);
    assert_relative_eq!(f.mu, my - slope * mx, max_relative = 1e-10);
    let sse: f64 = xs
        .iter()
        .zip(&ys)
        .map(|(x, y)| (y - f.mu - slope * x).powi(2))
        .sum();
    assert_relative_eq!(f.sum_of_squares, sse, max_relative = 1e-8);
    // The fitted line passes through the mean point and its value there is the mean 0.884.
    assert_relative_eq!(f.predict(mx), 0.884, max_relative = 1e-12);
    // As a law for a 33 g link: c = c' m g.
    let p = f.params(0.033 * 9.81).unwrap();
    assert_relative_eq!(p.c, slope * 0.033 * 9.81, max_relative = 1e-10);
}

#[test]
fn stribeck_fit_with_static_sample_pins_sigma() {
    // With v_b = 1 mm/s the Stribeck term is below 1e-280 at Table I's velocities, so sigma is
    // the static value and mu the dynamic mean.
    let samples = TABLE_I_SINGLE_BLADE.samples_with_static(BladeOrientation::Perpendicular);
    assert_eq!(samples[0], (0.0, 1.18));
    let f = fit(
        &samples,
        FitModel::Stribeck {
            v_b: 1e-3,
            viscous: false,
        },
    )
    .unwrap();
    assert_relative_eq!(f.sigma, 1.18, max_relative = 1e-12);
    assert_relative_eq!(f.mu, 0.884, max_relative = 1e-12);
    assert_relative_eq!(f.sum_of_squares, 4.32e-3, max_relative = 1e-9);
    assert_eq!(f.v_b, Some(1e-3));
    let law = f.directional_law(0.3).unwrap();
    assert_eq!(law.rest_bounds(1.0).1, f.sigma);
}

/// Synthetic test-bed data from (5) divided by the weight, in closed form.
fn synthetic(mu: f64, sigma: f64, cw: f64, v_b: f64, vs: &[f64]) -> Vec<(f64, f64)> {
    vs.iter()
        .map(|&v| {
            (
                v,
                mu + cw * v + (sigma - mu) * (-(1.5 * v / v_b).powi(3)).exp(),
            )
        })
        .collect()
}

const VS: [f64; 10] = [0.0, 3e-4, 6e-4, 1e-3, 1.5e-3, 2e-3, 3e-3, 5e-3, 1e-2, 2e-2];

#[test]
fn stribeck_fit_recovers_synthetic_parameters() {
    let data = synthetic(0.7, 1.1, 2.0, 2e-3, &VS);
    let f = fit(
        &data,
        FitModel::Stribeck {
            v_b: 2e-3,
            viscous: true,
        },
    )
    .unwrap();
    assert_relative_eq!(f.mu, 0.7, max_relative = 1e-10);
    assert_relative_eq!(f.sigma, 1.1, max_relative = 1e-10);
    assert_relative_eq!(f.c_over_weight, 2.0, max_relative = 1e-8);
    assert!(f.rms < 1e-12);
    for &(v, y) in &data {
        assert_relative_eq!(f.predict(v), y, max_relative = 1e-10);
    }
}

#[test]
fn searched_break_away_velocity_is_recovered() {
    let data = synthetic(0.7, 1.1, 2.0, 2e-3, &VS);
    let f = fit(
        &data,
        FitModel::StribeckSearch {
            v_b_min: 1e-4,
            v_b_max: 1e-1,
            viscous: true,
        },
    )
    .unwrap();
    assert_relative_eq!(f.v_b.unwrap(), 2e-3, max_relative = 1e-6);
    assert_relative_eq!(f.mu, 0.7, max_relative = 1e-6);
    assert_relative_eq!(f.sigma, 1.1, max_relative = 1e-6);
    assert!(f.rms < 1e-8);
    // Without the viscous term, on data without one.
    let data = synthetic(0.5, 0.9, 0.0, 4e-4, &VS);
    let f = fit(
        &data,
        FitModel::StribeckSearch {
            v_b_min: 1e-4,
            v_b_max: 1e-2,
            viscous: false,
        },
    )
    .unwrap();
    assert_relative_eq!(f.v_b.unwrap(), 4e-4, max_relative = 1e-6);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Fixed-v_b fits recover any parameters used to generate noise-free data.
    #[test]
    fn fixed_vb_fit_recovers_any_parameters(
        mu in 0.0..2.0f64, extra in 0.0..1.0f64, cw in 0.0..10.0f64, v_b in 2e-4..1e-2f64
    ) {
        let vs: Vec<f64> = (0..12).map(|i| v_b * 0.3 * i as f64).collect();
        let data = synthetic(mu, mu + extra, cw, v_b, &vs);
        let f = fit(&data, FitModel::Stribeck { v_b, viscous: true }).unwrap();
        prop_assert!((f.mu - mu).abs() <= 1e-9);
        prop_assert!((f.sigma - mu - extra).abs() <= 1e-9);
        prop_assert!((f.c_over_weight - cw).abs() <= 1e-9 * (1.0 + cw) / v_b);
    }
}

#[test]
fn fit_errors_are_typed() {
    assert_eq!(
        fit(&[(1e-3, 0.5)], FitModel::CoulombViscous).unwrap_err(),
        FrictionError::TooFewSamples {
            samples: 1,
            parameters: 2
        }
    );
    assert_eq!(
        fit(&[], FitModel::Coulomb).unwrap_err(),
        FrictionError::TooFewSamples {
            samples: 0,
            parameters: 1
        }
    );
    assert!(matches!(
        fit(&[(1e-3, 0.5), (2e-3, f64::NAN)], FitModel::Coulomb),
        Err(FrictionError::InvalidSample { index: 1, .. })
    ));
    assert!(matches!(
        fit(&[(-1e-3, 0.5)], FitModel::Coulomb),
        Err(FrictionError::InvalidSample { index: 0, .. })
    ));
    assert!(matches!(
        fit(&[(f64::INFINITY, 0.5)], FitModel::Coulomb),
        Err(FrictionError::InvalidSample { index: 0, .. })
    ));
    // All samples at one velocity: c is not identifiable.
    assert!(matches!(
        fit(
            &[(1e-3, 0.5), (1e-3, 0.6), (1e-3, 0.55)],
            FitModel::CoulombViscous
        ),
        Err(FrictionError::Unidentifiable { parameters: 2, .. })
    ));
    // No sample near v = 0: sigma is not identifiable.
    let dynamic = TABLE_I_SINGLE_BLADE.dynamic_samples(BladeOrientation::Parallel);
    assert!(matches!(
        fit(
            &dynamic,
            FitModel::Stribeck {
                v_b: 1e-3,
                viscous: false
            }
        ),
        Err(FrictionError::Unidentifiable { .. })
    ));
    assert!(matches!(
        fit(
            &dynamic,
            FitModel::Stribeck {
                v_b: 0.0,
                viscous: false
            }
        ),
        Err(FrictionError::InvalidParameter { value: 0.0, .. })
    ));
    assert_eq!(
        fit(
            &dynamic,
            FitModel::StribeckSearch {
                v_b_min: 1e-2,
                v_b_max: 1e-3,
                viscous: false
            }
        )
        .unwrap_err(),
        FrictionError::InvalidSearchRange {
            v_b_min: 1e-2,
            v_b_max: 1e-3
        }
    );
    // A static value below the dynamic ones fits, but is refused as a law.
    let mut low_static = TABLE_I_SINGLE_BLADE.samples_with_static(BladeOrientation::Parallel);
    low_static[0].1 = 0.5;
    let f = fit(
        &low_static,
        FitModel::Stribeck {
            v_b: 1e-3,
            viscous: false,
        },
    )
    .unwrap();
    assert!(f.sigma < f.mu);
    assert!(matches!(
        f.params(1.0),
        Err(FrictionError::StaticBelowDynamic { .. })
    ));
}

// ---------- validation ----------

#[test]
fn invalid_coefficients_are_rejected_with_their_names() {
    for bad in [f64::NAN, f64::INFINITY, -1e-3] {
        let err = ContactLaw::viscous(bad, 0.1).unwrap_err();
        match err {
            FrictionError::InvalidParameter {
                parameter,
                requirement,
                ..
            } => {
                assert_eq!(parameter.name, "c");
                assert_eq!(parameter.direction, Some(Direction::Tangential));
                assert_eq!(requirement, Requirement::NonNegative);
            }
            e => panic!("{e:?}"),
        }
        assert!(ContactLaw::coulomb_box(0.1, bad).is_err());
        assert!(ContactLaw::friction_circle(bad).is_err());
        assert!(ContactLaw::projected(bad, 0.1).is_err());
        assert!(StribeckParams::new(bad, 1.0, 0.0, 1e-3).is_err());
        assert!(StribeckParams::new(0.5, bad, 0.0, 1e-3).is_err());
        assert!(StribeckParams::new(0.5, 1.0, bad, 1e-3).is_err());
        assert!(StribeckParams::new(0.5, 1.0, 0.0, bad).is_err());
        assert!(Regularization::new(bad).is_err());
        assert!(LinkEnvironment::new(ContactLaw::viscous(0.1, 0.1).unwrap(), bad).is_err());
        assert!(
            LinkEnvironment::with_gravity(ContactLaw::viscous(0.1, 0.1).unwrap(), 1.0, bad)
                .is_err()
        );
    }
    // Zero is allowed for coefficients, not for v_b, eps, mass or gravity.
    assert!(ContactLaw::viscous(0.0, 0.0).is_ok());
    assert!(StribeckParams::new(0.0, 0.0, 0.0, 1e-3).is_ok());
    assert!(matches!(
        StribeckParams::new(0.5, 1.0, 0.0, 0.0),
        Err(FrictionError::InvalidParameter {
            requirement: Requirement::Positive,
            ..
        })
    ));
    assert!(Regularization::new(0.0).is_err());
    assert!(Regularization::new(1e-320).is_err(), "1/eps overflows");
    let law = ContactLaw::viscous(0.1, 0.1).unwrap();
    let err = LinkEnvironment::new(law, 0.0).unwrap_err();
    assert_eq!(
        err,
        FrictionError::InvalidParameter {
            parameter: Parameter::named("mass"),
            value: 0.0,
            requirement: Requirement::Positive
        }
    );
    assert!(err.to_string().contains("mass"));
    assert!(LinkEnvironment::with_gravity(law, 1.0, 0.0).is_err());
    assert!(
        LinkEnvironment::with_gravity(law, 1e300, 1e300).is_err(),
        "m g overflows"
    );
}

#[test]
fn static_below_dynamic_names_direction_and_side() {
    let good = StribeckParams::new(0.5, 1.0, 0.0, 1e-3).unwrap();
    let bad = StribeckParams {
        mu: 0.9,
        sigma: 0.8,
        c: 0.0,
        v_b: 1e-3,
    };
    assert!(matches!(
        bad.validate(),
        Err(FrictionError::StaticBelowDynamic { .. })
    ));
    // Hand-built (unvalidated) laws are caught by ContactLaw::general and LinkEnvironment::new.
    let g = GeneralLaw {
        positive: good,
        negative: bad,
    };
    let err = ContactLaw::general(GeneralLaw::symmetric(good).unwrap(), g).unwrap_err();
    assert_eq!(
        err,
        FrictionError::StaticBelowDynamic {
            direction: Some(Direction::Normal),
            side: Side::Negative,
            sigma: 0.8,
            mu: 0.9
        }
    );
    let msg = err.to_string();
    assert!(
        msg.contains("normal") && msg.contains("v < 0") && msg.contains("sigma >= mu"),
        "{msg}"
    );
    let raw = ContactLaw::Separable {
        tangential: DirectionalLaw::General(g),
        normal: DirectionalLaw::Coulomb { mu: 0.1 },
    };
    assert!(LinkEnvironment::new(raw, 1.0).is_err());
    let raw = ContactLaw::FrictionCircle { mu: -0.1 };
    assert!(LinkEnvironment::new(raw, 1.0).is_err());
    // Negative v_b with its context.
    let vb = GeneralLaw::new(good, StribeckParams { v_b: -1.0, ..good }).unwrap_err();
    match vb {
        FrictionError::InvalidParameter { parameter, .. } => {
            assert_eq!(parameter.name, "v_b");
            assert_eq!(parameter.side, Some(Side::Negative));
            assert!(parameter.to_string().contains("v_b"));
        }
        e => panic!("{e:?}"),
    }
}

#[test]
fn regularization_default_and_accessors() {
    let r = Regularization::default();
    assert_eq!(r.velocity_scale(), 1e-5);
    assert_eq!(
        r,
        Regularization::new(Regularization::DEFAULT_VELOCITY_SCALE).unwrap()
    );
    let r = Regularization::new(2e-3).unwrap();
    assert_eq!(r.sat_and_derivative(1e-3), (0.5, 500.0));
    assert_eq!(r.sat_and_derivative(-5e-3), (-1.0, 0.0));
    let link =
        LinkEnvironment::new(Preset::FineSandSingleBladeTransverse.contact_law(), 0.033).unwrap();
    let f = link.force(&Vector2::new(1.0, 1.0), &r);
    assert!(f.x < f.y && f.y < 0.0);
}
