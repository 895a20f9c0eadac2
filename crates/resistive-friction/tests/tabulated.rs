//! The tabulated angle-of-attack law against closed forms (the box and projected laws written
//! out from their formulas), Table I's data, central differences, and its stated symmetries.

#[allow(dead_code)] // the shared helpers include a scalar one this file does not use
mod common;

use approx::assert_relative_eq;
use common::central_difference;
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;
use resistive_friction::{
    AngleFitOptions, AngleRow, AngleSample, FrictionLaw, LawContext, QuasiStaticForm,
    Regularization, RestForceSet, TABLE_I_SINGLE_BLADE, TableColumn, TableError, TabulatedLaw,
};

const G: f64 = 9.81;

fn ctx(weight: f64, reg: &Regularization) -> LawContext<'_> {
    LawContext::new(weight, weight / G, reg)
}

/// `sat(v / eps)`, written out.
fn sat(v: f64, eps: f64) -> f64 {
    (v / eps).clamp(-1.0, 1.0)
}

/// A table sampled from `f(angle_rad) -> (f_t, f_n)` every `step_deg` degrees.
fn table_of(step_deg: f64, f: impl Fn(f64) -> (f64, f64)) -> TabulatedLaw {
    let n = (90.0 / step_deg).round() as usize;
    let rows: Vec<AngleRow> = (0..=n)
        .map(|k| {
            let deg = 90.0 * k as f64 / n as f64;
            let (t, nn) = f(deg.to_radians());
            AngleRow::new(deg, t, nn)
        })
        .collect();
    TabulatedLaw::new(&rows).unwrap()
}

/// The Coulomb box law (4), `F_T = -mu_t W sgn(v_T)`, `F_N = -mu_n W sgn(v_N)`: on a ray of
/// angle `alpha` its magnitudes are `|F_T| / W = mu_t |cos alpha| / |cos alpha|` and
/// `|F_N| / W = mu_n |sin alpha| / |sin alpha|`, i.e. `mu_t` and `mu_n` inside the quadrant;
/// at its ends the table takes the limits from inside (the box law is set-valued on the axes).
#[test]
fn box_law_table_reproduces_the_box_law() {
    let (mu_t, mu_n) = (0.37, 0.81);
    let inside = |a: f64| a.clamp(1e-9, std::f64::consts::FRAC_PI_2 - 1e-9);
    let law = table_of(5.0, |a| {
        let a = inside(a);
        (
            mu_t * (a.cos().abs() / a.cos().abs()),
            mu_n * (a.sin().abs() / a.sin().abs()),
        )
    });
    let eps = 1e-5;
    let reg = Regularization::new(eps).unwrap();
    let w = 0.05 * G;
    let mut rng = 0x1234_5678_u64;
    let mut next = || {
        rng = rng
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..2000 {
        // Velocities from 1e-7 to 1e-1 m/s per component, inside and outside the band.
        let v = Vector2::new(
            next().signum() * 10f64.powf(-7.0 + 6.0 * next().abs()),
            next().signum() * 10f64.powf(-7.0 + 6.0 * next().abs()),
        );
        let f = law.force(&v, &ctx(w, &reg));
        // Constant data are interpolated exactly: the regularised box law to round-off.
        assert_relative_eq!(f.x, -w * mu_t * sat(v.x, eps), max_relative = 1e-14);
        assert_relative_eq!(f.y, -w * mu_n * sat(v.y, eps), max_relative = 1e-14);
    }
    assert_eq!(
        law.quasi_static_form(),
        Some(QuasiStaticForm::CoulombBox { mu_t, mu_n })
    );
    assert_eq!(
        law.rest_bounds(w),
        RestForceSet::Box {
            tangential: (-w * mu_t, w * mu_t),
            normal: (-w * mu_n, w * mu_n),
        }
    );
}

/// The projected law `F = -W (mu_t cos a, mu_n sin a)` (signed by the velocity components) is
/// smooth in the angle: tables of it reproduce it outside the band within the stated
/// interpolation error, `O(h^2)`, at most 3e-4 (relative to mu) at 5 deg spacing and 1.2e-5 at
/// 1 deg (the fit's default grid), and halving the spacing divides the error by about 4.
#[test]
fn projected_law_table_within_the_stated_interpolation_error() {
    let (mu_t, mu_n) = (0.6, 0.9);
    let reg = Regularization::default();
    let w = 1.0;
    let error = |step: f64| {
        let law = table_of(step, |a| (mu_t * a.cos(), mu_n * a.sin()));
        let mut worst: f64 = 0.0;
        for k in 0..=3600 {
            let a = (k as f64 / 3600.0) * std::f64::consts::TAU - std::f64::consts::PI;
            let v = Vector2::new(a.cos(), a.sin()) * 0.02;
            let f = law.force(&v, &ctx(w, &reg));
            // Exact outside the band |v_i| < eps, which these rays cross only near the axes.
            if v.x.abs() < 1e-5 || v.y.abs() < 1e-5 {
                continue;
            }
            let r = v.norm();
            let exact = Vector2::new(-w * mu_t * v.x / r, -w * mu_n * v.y / r);
            worst = worst.max((f.x - exact.x).abs() / mu_t);
            worst = worst.max((f.y - exact.y).abs() / mu_n);
        }
        worst
    };
    let (e10, e5, e1) = (error(10.0), error(5.0), error(1.0));
    assert!(e5 < 3e-4, "5 deg table: error {e5:e}");
    assert!(e1 < 1.2e-5, "1 deg table: error {e1:e}");
    assert!(e1 > 0.0, "a cubic cannot be exact for cos");
    let order = (e10 / e5).log2();
    assert!((1.6..2.4).contains(&order), "observed order {order}");
}

/// Table I (single-blade SCM, fine sand), blades transverse to the link: motion along the link
/// is perpendicular to the blades (mean 0.88), across it parallel (mean 0.73). Fitted from the
/// means at 0 and 90 deg, the law reproduces them there; fitted from the ten raw samples, the
/// least-squares coefficients are the rows' arithmetic means.
#[test]
fn table_i_single_blade_means_at_0_and_90_deg() {
    let (par, perp) = TABLE_I_SINGLE_BLADE.quoted_means;
    let fit = TabulatedLaw::fit(
        &[AngleSample::drag(0.0, perp), AngleSample::drag(90.0, par)],
        AngleFitOptions::default(),
    )
    .unwrap();
    assert_eq!(fit.law.magnitudes_at_deg(0.0), (perp, 0.0));
    assert_relative_eq!(fit.law.magnitudes_at_deg(90.0).1, par, max_relative = 1e-14);
    assert!(fit.law.magnitudes_at_deg(90.0).0.abs() < 1e-15);
    assert!(fit.rms_residual < 1e-15);
    // The force on a 33 g link dragged along / across itself at 10 mm/s.
    let reg = Regularization::default();
    let w = 0.033 * G;
    let f = fit.law.force(&Vector2::new(0.01, 0.0), &ctx(w, &reg));
    assert_relative_eq!(f.x, -perp * w, max_relative = 1e-14);
    let f = fit.law.force(&Vector2::new(0.0, -0.01), &ctx(w, &reg));
    assert_relative_eq!(f.y, par * w, max_relative = 1e-14);

    let raw: Vec<AngleSample> = TABLE_I_SINGLE_BLADE
        .dynamic_perpendicular
        .iter()
        .map(|&y| AngleSample::drag(0.0, y))
        .chain(
            TABLE_I_SINGLE_BLADE
                .dynamic_parallel
                .iter()
                .map(|&y| AngleSample::drag(90.0, y)),
        )
        .collect();
    let fit = TabulatedLaw::fit(&raw, AngleFitOptions::default()).unwrap();
    // (0.85 + 0.85 + 0.89 + 0.91 + 0.92) / 5 and (0.73 + 0.68 + 0.71 + 0.76 + 0.77) / 5.
    assert_relative_eq!(fit.tangential[0], 0.884, max_relative = 1e-12);
    assert_relative_eq!(fit.normal[0], 0.73, max_relative = 1e-12);
    assert_relative_eq!(
        fit.law.magnitudes_at_deg(0.0).0,
        0.884,
        max_relative = 1e-12
    );
}

/// Two-component samples from a known two-harmonic series are recovered exactly.
#[test]
fn fit_recovers_a_two_harmonic_series() {
    let (a, b) = ([0.8, 0.1], [0.7, -0.05]);
    let f = |deg: f64| {
        let t = deg.to_radians();
        (
            a[0] * t.cos() + a[1] * (3.0 * t).cos(),
            b[0] * t.sin() + b[1] * (3.0 * t).sin(),
        )
    };
    let samples: Vec<AngleSample> = [5.0, 20.0, 40.0, 55.0, 70.0, 85.0]
        .iter()
        .map(|&d| {
            let (t, n) = f(d);
            AngleSample::components(d, t, n)
        })
        .collect();
    let fit = TabulatedLaw::fit(
        &samples,
        AngleFitOptions {
            harmonics: 2,
            ..AngleFitOptions::default()
        },
    )
    .unwrap();
    for (got, want) in fit
        .tangential
        .iter()
        .chain(&fit.normal)
        .zip(a.iter().chain(&b))
    {
        assert_relative_eq!(*got, *want, epsilon = 1e-12);
    }
    let (t, n) = fit.law.magnitudes_at_deg(33.3);
    let (t0, n0) = f(33.3);
    assert!((t - t0).abs() < 1e-6 && (n - n0).abs() < 1e-6);
}

#[test]
fn fit_errors_are_typed() {
    let opts = AngleFitOptions::default();
    // Two harmonics from samples at 0 and 90 deg only: a0 + a1 and b0 - b1 are all they fix.
    let err = TabulatedLaw::fit(
        &[
            AngleSample::drag(0.0, 0.9),
            AngleSample::drag(90.0, 0.7),
            AngleSample::drag(0.0, 0.8),
            AngleSample::drag(90.0, 0.6),
        ],
        AngleFitOptions {
            harmonics: 2,
            ..opts
        },
    )
    .unwrap_err();
    assert!(
        matches!(err, TableError::Unidentifiable { parameters: 4, .. }),
        "{err}"
    );
    let err = TabulatedLaw::fit(&[AngleSample::drag(0.0, 0.9)], opts).unwrap_err();
    assert_eq!(
        err,
        TableError::TooFewSamples {
            equations: 1,
            parameters: 2
        }
    );
    let err = TabulatedLaw::fit(
        &[AngleSample::drag(0.0, 0.9), AngleSample::drag(91.0, 0.7)],
        opts,
    )
    .unwrap_err();
    assert!(matches!(
        err,
        TableError::InvalidSample {
            index: 1,
            column: TableColumn::Angle,
            ..
        }
    ));
    let err = TabulatedLaw::fit(
        &[
            AngleSample::drag(0.0, 0.9),
            AngleSample::drag(90.0, f64::NAN),
        ],
        opts,
    )
    .unwrap_err();
    assert!(matches!(
        err,
        TableError::InvalidSample {
            column: TableColumn::Drag,
            ..
        }
    ));
    // a cos^2 + b sin^2 through (30 deg, 1) and (60 deg, 0): a = 1.5, b = -0.5 < 0.
    let err = TabulatedLaw::fit(
        &[AngleSample::drag(30.0, 1.0), AngleSample::drag(60.0, 0.0)],
        opts,
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            TableError::FitNotDissipative {
                column: TableColumn::Normal,
                ..
            }
        ),
        "{err}"
    );
    for (harmonics, grid_step_deg) in [(0, 1.0), (9, 1.0), (1, 0.0), (1, f64::NAN), (1, 91.0)] {
        let err = TabulatedLaw::fit(
            &[AngleSample::drag(0.0, 0.9), AngleSample::drag(90.0, 0.7)],
            AngleFitOptions {
                harmonics,
                grid_step_deg,
            },
        )
        .unwrap_err();
        assert!(matches!(err, TableError::InvalidOption { .. }), "{err}");
    }
}

#[test]
fn bad_tables_are_refused_with_typed_errors() {
    let ok = |a, t, n| AngleRow::new(a, t, n);
    type Expect = fn(&TableError) -> bool;
    let cases: Vec<(Vec<AngleRow>, Expect)> = vec![
        (vec![ok(0.0, 1.0, 0.0)], |e| {
            matches!(e, TableError::TooFewRows { rows: 1 })
        }),
        (
            vec![
                ok(0.0, 1.0, 0.0),
                ok(60.0, 1.0, 1.0),
                ok(30.0, 1.0, 1.0),
                ok(90.0, 0.0, 1.0),
            ],
            |e| matches!(e, TableError::NotIncreasing { row: 2, .. }),
        ),
        (
            vec![
                ok(0.0, 1.0, 0.0),
                ok(45.0, 1.0, 1.0),
                ok(45.0, 1.0, 1.0),
                ok(90.0, 0.0, 1.0),
            ],
            |e| matches!(e, TableError::NotIncreasing { row: 2, .. }),
        ),
        (
            vec![
                ok(0.0, 1.0, 0.0),
                ok(45.0, f64::NAN, 1.0),
                ok(90.0, 0.0, 1.0),
            ],
            |e| {
                matches!(
                    e,
                    TableError::NonFinite {
                        row: 1,
                        column: TableColumn::Tangential,
                        ..
                    }
                )
            },
        ),
        (vec![ok(0.0, 1.0, 0.0), ok(f64::INFINITY, 1.0, 1.0)], |e| {
            matches!(
                e,
                TableError::NonFinite {
                    column: TableColumn::Angle,
                    ..
                }
            )
        }),
        (vec![ok(0.0, 1.0, 0.0), ok(80.0, 0.0, 1.0)], |e| {
            matches!(e, TableError::AngleRange { .. })
        }),
        (vec![ok(-10.0, 1.0, 0.0), ok(90.0, 0.0, 1.0)], |e| {
            matches!(e, TableError::AngleRange { .. })
        }),
        (
            vec![ok(0.0, 1.0, 0.0), ok(45.0, 1.0, -0.1), ok(90.0, 0.0, 1.0)],
            |e| {
                matches!(
                    e,
                    TableError::NotDissipative {
                        row: 1,
                        column: TableColumn::Normal,
                        ..
                    }
                )
            },
        ),
    ];
    for (rows, expected) in cases {
        let err = TabulatedLaw::new(&rows).unwrap_err();
        assert!(expected(&err), "{rows:?}: {err}");
        // Every message says what was wrong and what is allowed.
        assert!(err.to_string().len() > 30, "{err}");
    }
}

#[test]
fn csv_round_trips_and_bad_csv_is_refused() {
    let text = "# single-blade SCM, blades transverse\n\
                angle_deg, f_t_over_mg, f_n_over_mg\n\
                \n\
                0, 0.88, 0\n\
                30, 0.8, 0.41\n\
                60, 0.52, 0.66\n\
                90, 0, 0.73\n";
    let law = TabulatedLaw::from_csv(text).unwrap();
    assert_eq!(
        law.rows(),
        vec![
            AngleRow::new(0.0, 0.88, 0.0),
            AngleRow::new(30.0, 0.8, 0.41),
            AngleRow::new(60.0, 0.52, 0.66),
            AngleRow::new(90.0, 0.0, 0.73),
        ]
    );
    assert_eq!(TabulatedLaw::from_csv(&law.to_csv()).unwrap(), law);
    // The table's values at its knots, whatever the folding of the angle.
    for deg in [30.0, -30.0, 150.0, -150.0, 390.0] {
        let (t, n) = law.magnitudes_at_deg(deg);
        assert_relative_eq!(t, 0.8, max_relative = 1e-12);
        assert_relative_eq!(n, 0.41, max_relative = 1e-12);
    }

    let header = "angle_deg,f_t_over_mg,f_n_over_mg\n";
    assert_eq!(
        TabulatedLaw::from_csv("# nothing\n\n"),
        Err(TableError::MissingHeader)
    );
    assert!(matches!(
        TabulatedLaw::from_csv("angle,ft,fn\n0,1,0\n90,0,1\n"),
        Err(TableError::WrongHeader { line: 1, .. })
    ));
    assert_eq!(
        TabulatedLaw::from_csv(&format!("{header}0,1\n90,0,1\n")),
        Err(TableError::WrongFieldCount { line: 2, found: 2 })
    );
    assert_eq!(
        TabulatedLaw::from_csv(&format!("{header}0,1,0\n90,zero,1\n")),
        Err(TableError::NotANumber {
            line: 3,
            column: TableColumn::Tangential,
            text: "zero".into()
        })
    );
    assert!(matches!(
        TabulatedLaw::from_csv(&format!("{header}0,1,0\n90,0,1\n45,1,1\n")),
        Err(TableError::NotIncreasing { row: 2, .. })
    ));
}

/// A coupled law: off the axes the Jacobian has off-diagonal terms; at rest it is the stated
/// axis limits.
#[test]
fn jacobian_is_coupled_and_defined_at_rest() {
    let law = TabulatedLaw::from_csv(
        "angle_deg,f_t_over_mg,f_n_over_mg\n0,0.88,0\n45,0.7,0.6\n90,0,0.73\n",
    )
    .unwrap();
    let eps = 1e-5;
    let reg = Regularization::new(eps).unwrap();
    let w = 2.0;
    let (_, j) = law.force_and_jacobian(&Vector2::new(0.01, 0.004), &ctx(w, &reg));
    assert!(j[(0, 1)].abs() > 1.0 && j[(1, 0)].abs() > 1.0, "{j}");
    let (f, j) = law.force_and_jacobian(&Vector2::zeros(), &ctx(w, &reg));
    assert_eq!(f, Vector2::zeros());
    let want = Matrix2::new(-w * 0.88 / eps, 0.0, 0.0, -w * 0.73 / eps);
    assert_relative_eq!(j, want, max_relative = 1e-14);
    assert!(law.is_set_valued_at_rest());
    assert!(law.quasi_static_form().is_none());
    assert!(law.validate().is_ok());
    assert!(law.stiction().is_none());
}

fn table() -> impl Strategy<Value = TabulatedLaw> {
    (
        prop::collection::vec((0.5..10.0f64, 0.0..1.5f64, 0.0..1.5f64), 1..12),
        0.0..1.5f64,
        0.0..1.5f64,
    )
        .prop_map(|(steps, t0, n0)| {
            let total: f64 = steps.iter().map(|s| s.0).sum();
            let mut rows = vec![AngleRow::new(0.0, t0, n0)];
            let mut acc = 0.0;
            for (k, &(s, t, n)) in steps.iter().enumerate() {
                acc += s;
                let deg = if k + 1 == steps.len() {
                    90.0
                } else {
                    90.0 * acc / total
                };
                rows.push(AngleRow::new(deg, t, n));
            }
            TabulatedLaw::new(&rows).unwrap()
        })
}

fn component() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        (-7.0..-1.0f64, prop::bool::ANY).prop_map(|(e, s)| if s {
            10f64.powf(e)
        } else {
            -10f64.powf(e)
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Each component opposes its velocity component, so the law dissipates; and the forces lie
    /// in the rest bounds.
    #[test]
    fn dissipates_everywhere(law in table(), vt in component(), vn in component(),
                             eps in 1e-7..1e-3f64, w in 1e-3..50.0f64) {
        let reg = Regularization::new(eps).unwrap();
        let v = Vector2::new(vt, vn);
        let f = law.force(&v, &ctx(w, &reg));
        prop_assert!(f.x * v.x <= 0.0 && f.y * v.y <= 0.0);
        prop_assert!(f.dot(&v) <= 0.0);
        prop_assert!(law.rest_bounds(w).contains(&f, 1e-12 * w));
        let (fj, _) = law.force_and_jacobian(&v, &ctx(w, &reg));
        prop_assert_eq!(f, fj);
    }

    /// The stated symmetries, exactly: `F_T` odd in `v_T` and even in `v_N`, `F_N` odd in `v_N`
    /// and even in `v_T`.
    #[test]
    fn symmetries_hold_exactly(law in table(), vt in component(), vn in component(),
                               eps in 1e-7..1e-3f64) {
        let reg = Regularization::new(eps).unwrap();
        let c = ctx(1.0, &reg);
        let f = law.force(&Vector2::new(vt, vn), &c);
        let f_t_flip = law.force(&Vector2::new(-vt, vn), &c);
        let f_n_flip = law.force(&Vector2::new(vt, -vn), &c);
        prop_assert_eq!(f_t_flip.x, -f.x);
        prop_assert_eq!(f_t_flip.y, f.y);
        prop_assert_eq!(f_n_flip.x, f.x);
        prop_assert_eq!(f_n_flip.y, -f.y);
    }

    /// The analytic Jacobian against central differences, away from the kinks of the
    /// regularisation at `|v_T| = eps`, `|v_N| = eps`.
    #[test]
    fn jacobian_matches_central_difference(law in table(), vt in component(), vn in component(),
                                           eps in 1e-7..1e-3f64, w in 1e-2..10.0f64) {
        let reg = Regularization::new(eps).unwrap();
        let c = ctx(w, &reg);
        let v = Vector2::new(vt, vn);
        let r = v.norm();
        prop_assume!(r > 0.0);
        let h = 1e-6 * r.min(eps);
        prop_assume!((vt.abs() - eps).abs() > 4.0 * h && (vn.abs() - eps).abs() > 4.0 * h);
        let (_, j) = law.force_and_jacobian(&v, &c);
        let num = central_difference(|x| law.force(x, &c), &v, h);
        let (ft, fnn) = law.max_magnitudes();
        // |F| <= W max f; |dF/dv| <= W (max f / eps + max f' / r), max f' <= 3 max |delta f|,
        // |delta f| <= max f / (smallest table interval >= 0.5 deg).
        let fmax = ft.max(fnn).max(1e-3);
        let scale = w * fmax * (1.0 / eps + 3.0 * 115.0 / r);
        prop_assert!((j - num).amax() <= 1e-4 * scale, "analytic {} numeric {} scale {:e}", j, num, scale);
    }
}

/// Usable as a trait object (how a simulator holds per-link laws); a NaN velocity gives a NaN
/// force, not a panic.
#[test]
fn works_as_a_trait_object_and_propagates_nan() {
    let law: Box<dyn FrictionLaw> = Box::new(
        TabulatedLaw::new(&[AngleRow::new(0.0, 0.5, 0.0), AngleRow::new(90.0, 0.0, 0.9)]).unwrap(),
    );
    let reg = Regularization::default();
    let c = ctx(1.0, &reg);
    let (f, j) = law.force_and_jacobian(&Vector2::new(f64::NAN, 0.01), &c);
    assert!(f.x.is_nan() && j.iter().any(|v| v.is_nan()));
    let f = law.force(&Vector2::new(0.01, 0.01), &c);
    // Two rows: linear-in-angle cubic with the symmetric end slopes, f_t(45) = f_n(45)/0.9*0.5 ...
    // checked only for sign and bounds here.
    assert!(f.x < 0.0 && f.y < 0.0 && f.x >= -0.5 && f.y >= -0.9);
}

/// The exact (unregularised) law: equal to the regularised one outside the bands, `None` where
/// it is set-valued (at rest, and on the axes a box-like table leaves set-valued).
#[test]
fn exact_force_outside_the_band_and_none_where_set_valued() {
    let eps = 1e-4;
    let reg = Regularization::new(eps).unwrap();
    let c = ctx(0.5, &reg);
    let smooth =
        TabulatedLaw::new(&[AngleRow::new(0.0, 0.5, 0.0), AngleRow::new(90.0, 0.0, 0.9)]).unwrap();
    let boxy =
        TabulatedLaw::new(&[AngleRow::new(0.0, 0.5, 0.9), AngleRow::new(90.0, 0.5, 0.9)]).unwrap();
    for law in [&smooth, &boxy] {
        assert_eq!(law.exact_force(&Vector2::zeros(), &c), None);
        let v = Vector2::new(-3e-3, 2e-3);
        assert_eq!(law.exact_force(&v, &c), Some(law.force(&v, &c)));
        // Inside the band the exact law has the full magnitude, the regularised one a ramp.
        let v = Vector2::new(3e-5, 2e-3);
        let exact = law.exact_force(&v, &c).unwrap();
        assert!(exact.x.abs() > law.force(&v, &c).x.abs());
    }
    // On the axes: the smooth table is single-valued (its magnitude vanishes there) ...
    assert_eq!(
        smooth.exact_force(&Vector2::new(0.0, 1e-2), &c),
        Some(Vector2::new(0.0, -0.5 * 0.9))
    );
    // ... the box-like one is not.
    assert_eq!(boxy.exact_force(&Vector2::new(0.0, 1e-2), &c), None);
    assert_eq!(boxy.exact_force(&Vector2::new(1e-2, 0.0), &c), None);
}
