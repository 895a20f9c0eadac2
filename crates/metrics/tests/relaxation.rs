//! Issue 28 (#7): a steady state is one of the locomotion, not the coasting of the start-up
//! momentum on a substrate that barely resists the body. The transient from rest decays like
//! `exp(-t / tau)`, `tau` the momentum relaxation time (`m / c` for the viscous law, `v / (mu
//! g)` for Coulomb); cycles that agree while `tau` is far longer than a cycle are not steady.

use approx::assert_relative_eq;
use nereis_metrics::{MetricsError, ModelKind, Robot, Scenario, Substrate, transient_tail};

/// The paper's 11-link robot (33 g links), forward gait A = 30 deg, f = 1 Hz.
fn paper(substrate: Substrate) -> Scenario {
    Scenario {
        robot: Robot::uniform(11, 0.035, 0.022, 0.033),
        substrate,
        ..Scenario::default()
    }
}

#[test]
fn coasting_on_a_barely_viscous_substrate_is_not_steady() {
    // Isotropic viscous c = 1e-6 kg/s: the steady stride is 0 (model page §6, 1.), and the
    // body's momentum relaxes in m / c = 33,000 s. Before the fix: steady after 3 cycles at
    // 0.026 body lengths a cycle.
    let s = paper(Substrate::viscous(1e-6, 1e-6));
    let o = s.run().unwrap();
    assert!(!o.state.steady, "{:?}", o.state.last());
    assert!(o.state.slow_relaxation);
    assert_eq!(o.state.cycles, s.simulation.max_cycles);
    assert_relative_eq!(
        o.state.relaxation_time_s.unwrap(),
        0.033 / 1e-6,
        max_relative = 1e-12
    );
    assert!(matches!(
        o.steady_metrics(),
        Err(MetricsError::NotSteady { .. })
    ));
    let json = nereis_metrics::simulate_json(&s, &o, o.state.last().unwrap());
    assert_eq!(json["steady"], serde_json::json!(false));
    assert_eq!(json["slow_relaxation"], serde_json::json!(true));
}

#[test]
fn coasting_under_vanishing_gravity_is_not_steady() {
    // Coulomb mu = 0.22 with g = 1e-9 m/s^2: tau = v / (mu g) with v one body length a cycle.
    let mut s = paper(Substrate::coulomb_box(0.22, 0.22));
    s.simulation.gravity_m_per_s2 = 1e-9;
    s.simulation.max_cycles = 6;
    let o = s.run().unwrap();
    assert!(!o.state.steady);
    assert!(o.state.slow_relaxation);
    let v = 11.0 * 0.035;
    assert_relative_eq!(
        o.state.relaxation_time_s.unwrap(),
        v / (0.22 * 1e-9),
        max_relative = 1e-9
    );
}

#[test]
fn coefficients_whose_force_underflows_are_no_resistance() {
    // Denormal c or mu: no force registers at the body's speed, so the body would coast for
    // ever; refused like a zero coefficient (a typed error naming the substrate), unless the
    // user asks for a frictionless body, which then starts with zero momentum and stays put.
    for sub in [
        Substrate::viscous(5e-324, 5e-324),
        Substrate::coulomb_box(5e-324, 5e-324),
    ] {
        let s = paper(sub.clone());
        match s.validate() {
            Err(MetricsError::Conflict { key, message }) => {
                assert_eq!(key, "substrate");
                assert!(message.contains("no resistance"), "{message}");
            }
            other => panic!("{sub:?}: {other:?}"),
        }
        let mut free = paper(sub);
        free.substrate.allow_frictionless = true;
        let o = free.run().unwrap();
        let m = o.steady_metrics().unwrap();
        assert!(m.stride_body_lengths.abs() < 1e-9, "{m:?}");
    }
}

#[test]
fn the_paper_cases_keep_the_plain_agreement_test() {
    // Viscous c_N = 0.22 with c_T / c_N from 1 to 4, c_T = 0.22 with c_T / c_N from 1/4 to 1,
    // Coulomb mu_N = 0.22 likewise, and fine sand: tau at most 0.6 s against T = 1 s, so the
    // tail factor is 1 and the steady test (and every cycle count) is what it was.
    let mut substrates = Vec::new();
    for r in [0.25, 0.5, 1.0, 2.0, 4.0] {
        let (ct, cn) = if r >= 1.0 {
            (0.22 * r, 0.22)
        } else {
            (0.22, 0.22 / r)
        };
        substrates.push(Substrate::viscous(ct, cn));
        substrates.push(Substrate::coulomb_box(ct, cn));
    }
    substrates.push(Substrate::preset("fine-sand-single-blade-transverse"));
    for sub in substrates {
        let s = paper(sub.clone());
        let (model, _) = s.build().unwrap();
        let tau = model.relaxation_time().unwrap();
        assert!(tau < 0.7, "{sub:?}: {tau}");
        assert_eq!(transient_tail(1.0, Some(tau)), 1.0, "{sub:?}");
    }
    // The quasi-static model has no inertia and no momentum transient.
    let mut q = paper(Substrate::viscous(0.44, 0.22));
    q.simulation.model = ModelKind::QuasiStatic;
    assert_eq!(q.build().unwrap().0.relaxation_time(), None);
}

#[test]
fn the_tail_is_the_geometric_sum_of_the_remaining_changes() {
    // A transient x_k = r^k shrinks by r a cycle; after the change x_{k-1} - x_k the rest is
    // x_k = (x_{k-1} - x_k) r / (1 - r), r = exp(-T / tau).
    for tau in [2.0f64, 10.0, 1e3] {
        let r: f64 = (-1.0 / tau).exp();
        let (a, b) = (r.powi(4), r.powi(5));
        assert_relative_eq!(
            transient_tail(1.0, Some(tau)) * (a - b),
            b,
            max_relative = 1e-9
        );
    }
    assert_eq!(transient_tail(1.0, None), 1.0);
    assert_eq!(transient_tail(1.0, Some(f64::INFINITY)), 1.0);
}
