//! `verify`: a run and its re-run at a 10x tighter tolerance, with the work of each.

use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, Simulation};
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use nereis_metrics::{MetricsError, SteadyOptions, verify};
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
