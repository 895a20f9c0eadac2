//! The default tolerance of error control (`Accuracy::error_controlled`) holds on a sample of the validation grid of issue 13 (well beyond the
//! paper's robot): every metric of cycle 3 (the fourth, from rest) within 0.3 % of a converged
//! reference or within its absolute floor (1e-5 body lengths, 1e-4 rad, 1e-6 W, 1e-6 N; the
//! floors of model page §8). The reference is the same model at a 100x tighter
//! tolerance, whose automatic regularisation band is therefore 100x narrower. The full grid is
//! `examples/accuracy_grid.rs`.
//!
//! Cheap enough for the debug test profile (about 5 s on a loaded 2-core machine).

use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, Integrator, Link, Simulation};
use gaits::{PaperGait, WaveDirection, one_wavelength_phase_lag};
use lie_se2::Pose;
use nereis_metrics::{CycleMeter, CycleMetrics, MetricDifferences};
use resistive_friction::{ContactLaw, Preset};

struct Case {
    name: &'static str,
    chain: Chain,
    env: Environment,
    gait: PaperGait,
}

fn chain(n: usize, length: f64, mass: f64) -> Chain {
    Chain::uniform(n, Link::plate(length, 0.6 * length, mass).unwrap()).unwrap()
}

fn case(name: &'static str, chain: Chain, laws: Vec<ContactLaw>, gait: PaperGait) -> Case {
    let env = if laws.len() == 1 {
        Environment::uniform(&chain, laws[0]).unwrap()
    } else {
        Environment::per_link(&chain, laws).unwrap()
    };
    Case {
        name,
        chain,
        env,
        gait,
    }
}

/// Cycle 3 of a run from rest.
fn cycle3(c: &Case, accuracy: Accuracy) -> CycleMetrics {
    cycle3_with(c, accuracy, Integrator::Bdf2)
}

/// Cycle 3 of a run from rest with `integrator` (error control).
fn cycle3_with(c: &Case, accuracy: Accuracy, integrator: Integrator) -> CycleMetrics {
    let mut sim = Simulation::new(
        c.chain.clone(),
        c.env.clone(),
        c.gait.clone(),
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap()
    .with_integrator(integrator)
    .unwrap();
    let wave: Option<WaveDirection> = c.gait.wave_direction();
    let mut meter = CycleMeter::new(&sim, wave).unwrap();
    let mut last = None;
    for k in 0..4 {
        last = Some(meter.cycle(&mut sim, k).unwrap());
    }
    last.unwrap()
}

fn sample() -> Vec<Case> {
    let sand = |p: Preset| p.contact_law();
    vec![
        case(
            "paper robot, fine sand, A 30, f 1",
            Chain::prototype_11_link(),
            vec![sand(Preset::FineSandSingleBladeTransverse)],
            PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap(),
        ),
        // The head-link force here was 0.42 % off with the trapezoidal rule on the integrator's
        // steps alone (quadrature error: long steps through stick phases); the meter's
        // quadrature control holds it.
        case(
            "paper robot, fine sand, A 30, f 0.2",
            Chain::prototype_11_link(),
            vec![sand(Preset::FineSandSingleBladeTransverse)],
            PaperGait::forward_deg(11, 30.0, 0.2, one_wavelength_phase_lag(11)).unwrap(),
        ),
        // The foremost link's force here was 4.9 % off at 1e-6 (16x the allowance; 21x at
        // 5e-7) while the integrator did not cut its steps where a link sticks (enters the
        // sign-regularisation band): the other links' forces jump there, inside long steps.
        case(
            "N 21, fine sand, A 30, f 1",
            chain(21, 0.035 * 11.0 / 21.0, 0.033 * 11.0 / 21.0),
            vec![sand(Preset::FineSandSingleBladeTransverse)],
            PaperGait::forward_deg(21, 30.0, 1.0, one_wavelength_phase_lag(21)).unwrap(),
        ),
        case(
            "N 5, 1 kg links, multi-blade longitudinal sand, A 60, f 2",
            chain(5, 0.1, 1.0),
            vec![sand(Preset::FineSandMultiBladeLongitudinal)],
            PaperGait::forward_deg(5, 60.0, 2.0, one_wavelength_phase_lag(5)).unwrap(),
        ),
        case(
            "issue's light 15-link robot, Coulomb 0.12/0.49, A 20, f 0.2",
            chain(15, 0.02, 1.76e-3),
            vec![ContactLaw::coulomb_box(0.12, 0.49).unwrap()],
            PaperGait::forward_deg(15, 20.0, 0.2, one_wavelength_phase_lag(15)).unwrap(),
        ),
        case(
            "N 21, Coulomb ratio 0.25, A 50, f 0.5",
            chain(21, 0.03, 0.02),
            vec![ContactLaw::coulomb_box(0.8, 0.2).unwrap()],
            PaperGait::forward_deg(21, 50.0, 0.5, one_wavelength_phase_lag(21)).unwrap(),
        ),
        case(
            "N 41, viscous c 0.01, 1 g links, A 15, f 2",
            chain(41, 0.01, 1e-3),
            vec![ContactLaw::viscous(0.01, 0.02).unwrap()],
            PaperGait::forward_deg(41, 15.0, 2.0, one_wavelength_phase_lag(41)).unwrap(),
        ),
        case(
            "viscous c 10, A 5, f 0.2",
            Chain::prototype_11_link(),
            vec![ContactLaw::viscous(2.5, 10.0).unwrap()],
            PaperGait::forward_deg(11, 5.0, 0.2, one_wavelength_phase_lag(11)).unwrap(),
        ),
        case(
            "turning gait psi 20, single-blade longitudinal sand",
            Chain::prototype_11_link(),
            vec![sand(Preset::FineSandSingleBladeLongitudinal)],
            PaperGait::turning_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11), 20.0).unwrap(),
        ),
        // A head-link switch located late in an 8 ms step put the head-link force 1.6 % off
        // (trapezoid across the jump) before the meter placed the jump where it is.
        case(
            "parallel parking psi 20, single-blade transverse sand",
            Chain::prototype_11_link(),
            vec![sand(Preset::FineSandSingleBladeTransverse)],
            PaperGait::parallel_parking_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11), 20.0)
                .unwrap(),
        ),
        case(
            "per-link laws (sand / Coulomb 4:1 / viscous), parallel parking psi 10",
            Chain::prototype_11_link(),
            (0..11)
                .map(|i| match i % 3 {
                    0 => sand(Preset::FineSandMultiBladeTransverse),
                    1 => ContactLaw::coulomb_box(0.1, 0.4).unwrap(),
                    _ => ContactLaw::viscous(0.44, 0.22).unwrap(),
                })
                .collect(),
            PaperGait::parallel_parking_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11), 10.0)
                .unwrap(),
        ),
    ]
}

#[test]
fn default_tolerance_holds_on_the_sampled_grid() {
    let mut failures = Vec::new();
    for c in sample() {
        let default = Accuracy::error_controlled();
        let m = cycle3(&c, default);
        let r = cycle3(&c, default.tightened(100.0));
        let d = MetricDifferences::between(&m, &r);
        let err = d.worst_ratio(&r, c.chain.body_length(), 3e-3);
        println!(
            "{:<70} err {:.2e}  stride {:.4e} power {:.4e} head {:.4e} heading {:.4e} lateral {:.4e}",
            c.name, err, r.stride_m, r.power_w, r.head_force_n, r.heading_change_rad, r.lateral_m
        );
        if err.is_nan() || err > 1.0 {
            failures.push(format!("{}: {err:.2e} ({d:?})", c.name));
        }
    }
    assert!(
        failures.is_empty(),
        "over 0.3 % and the floor: {failures:#?}"
    );
}

/// Radau IIA ([`Integrator::Radau5`], opt-in, smooth laws) at the default tolerance against
/// BDF2 at a 100x tighter one (an independent formulation of the same model), on viscous
/// cases of the grid: the paper's robot at c_n 1 and 10 kg/s and the 41-link snake of 1 g
/// links. The cycle means are integrated by Simpson's rule on the step's dense output (with
/// the trapezoidal rule over Radau's long steps the head-link force was 0.5 % off at c_n 10,
/// 1.8x the allowance).
#[test]
fn radau_holds_the_viscous_cases_at_the_default_tolerance() {
    let paper = Chain::prototype_11_link();
    let cases = [
        case(
            "viscous c_n 1",
            paper.clone(),
            vec![ContactLaw::viscous(0.5, 1.0).unwrap()],
            PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap(),
        ),
        case(
            "viscous c_n 10",
            paper,
            vec![ContactLaw::viscous(5.0, 10.0).unwrap()],
            PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap(),
        ),
        case(
            "N 41, viscous c 0.01, 1 g links, A 15, f 2",
            chain(41, 0.01, 1e-3),
            vec![ContactLaw::viscous(0.01, 0.02).unwrap()],
            PaperGait::forward_deg(41, 15.0, 2.0, one_wavelength_phase_lag(41)).unwrap(),
        ),
    ];
    let mut failures = Vec::new();
    for c in &cases {
        let default = Accuracy::error_controlled();
        let m = cycle3_with(c, default, Integrator::Radau5);
        let r = cycle3(c, default.tightened(100.0));
        let d = MetricDifferences::between(&m, &r);
        let err = d.worst_ratio(&r, c.chain.body_length(), 3e-3);
        println!("{:<50} Radau err {err:.2e}", c.name);
        if err.is_nan() || err > 1.0 {
            failures.push(format!("{}: {err:.2e} ({d:?})", c.name));
        }
    }
    assert!(
        failures.is_empty(),
        "over 0.3 % and the floor: {failures:#?}"
    );
}
