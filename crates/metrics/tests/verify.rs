//! `verify`: a run and its re-run at a 10x tighter tolerance, with the work of each.

use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, Simulation};
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use nereis_metrics::{MetricsError, SteadyOptions, Verification, verify};
use resistive_friction::ContactLaw;

#[test]
fn verify_reports_differences_that_shrink_with_the_tolerance() {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.44, 0.22).unwrap()).unwrap();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let build = |acc: Accuracy| {
        Simulation::new(
            chain.clone(),
            env.clone(),
            gait.clone(),
            acc,
            Pose::identity(),
            InitialVelocity::Rest,
        )
        .map_err(MetricsError::from)
    };
    let options = SteadyOptions::default();
    let loose = verify(
        build,
        Accuracy::with_tolerance(1e-3),
        10.0,
        gait.wave_direction(),
        &options,
    )
    .unwrap();
    let tight = verify(
        build,
        Accuracy::with_tolerance(1e-5),
        10.0,
        gait.wave_direction(),
        &options,
    )
    .unwrap();
    // The difference is the reference minus the run, metric by metric.
    assert_eq!(
        loose.differences.stride_m,
        loose.reference.stride_m - loose.metrics.stride_m
    );
    let (a, r) = (loose.accuracy.unwrap(), loose.reference_accuracy.unwrap());
    assert_eq!(a.tolerance, Some(1e-3));
    assert_eq!(r.tolerance, Some(1e-4));
    assert!(r.steps_accepted > a.steps_accepted);
    assert!(!a.coarse_fixed_step);
    // A 100x tighter tolerance: a smaller difference to its own 10x tighter reference.
    assert!(
        tight.differences.stride_m.abs() < loose.differences.stride_m.abs(),
        "{:?} vs {:?}",
        tight.differences,
        loose.differences
    );
    assert!(tight.max_error < loose.max_error);
    assert!(loose.metrics.stride_m > 0.04);
}

#[test]
fn a_metric_near_zero_is_measured_against_its_floor() {
    // Issue 27: a straight run's lateral displacement differing by 0.65 um from its reference
    // (inside the 1e-5 L floor of a 0.385 m body, 3.85 um) read as `max_error` 0.17, far above
    // the 3e-3 that `max_error` is compared with; over its allowance it is 0.17 (<= 1 holds).
    let chain = Chain::prototype_11_link();
    let l = chain.body_length();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.44, 0.22).unwrap()).unwrap();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let build = |acc: Accuracy| {
        Simulation::new(
            chain.clone(),
            env.clone(),
            gait.clone(),
            acc,
            Pose::identity(),
            InitialVelocity::Rest,
        )
        .map_err(MetricsError::from)
    };
    let v = verify(
        build,
        Accuracy::error_controlled(),
        10.0,
        gait.wave_direction(),
        &SteadyOptions::default(),
    )
    .unwrap();
    let mut reference = v.reference;
    reference.lateral_m = 1e-9;
    let mut metrics = reference;
    metrics.lateral_m = 1e-9 + 0.65e-6;
    let w = Verification::new(10.0, metrics, reference, l, None, None);
    assert!(w.max_error > 0.1, "{}", w.max_error);
    let expected = 0.65e-6 / (1e-5 * l);
    approx::assert_relative_eq!(w.allowance_ratios.lateral, expected, max_relative = 1e-6);
    approx::assert_relative_eq!(w.allowance_ratio, expected, max_relative = 1e-6);
    // A relative metric: 0.3 % of the stride is exactly the allowance.
    let mut off = reference;
    off.stride_m *= 1.0 + 3e-3;
    let s = Verification::new(10.0, off, reference, l, None, None);
    approx::assert_relative_eq!(s.allowance_ratios.stride, 1.0, max_relative = 1e-9);
    // The run's own verification holds at the default tolerance.
    assert!(v.allowance_ratio <= 1.0, "{:?}", v.allowance_ratios);
    assert_eq!(v.allowance_ratio, v.allowance_ratios.worst());
}
