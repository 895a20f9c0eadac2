//! Work and state error of the error-controlled integrators over four cycles from rest
//! (11-link robot, A 30 deg, f 1 Hz), without cycle metrics: the integrator's own steps, and
//! the centre of mass and heading after four cycles against BDF2 at 1e-10.
//!
//! `cargo run --release -p chain-dynamics --example integrator_work [-- TOL ... [--all]
//! [--viscous]]` (default tolerance 5e-7; `--viscous`: the viscous laws only). Radau IIA runs on the set-valued laws (Coulomb, fine sand) only
//! with `--all`: without switch location its steps there are counted in the hundreds of
//! thousands per cycle (measured: Coulomb 0.44/0.22 406 372 accepted and 611 240 rejected steps
//! a cycle at 5e-7, fine sand 3.3 million), minutes per run.

use std::error::Error;
use std::time::Instant;

use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, Integrator, Simulation};
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use resistive_friction::{ContactLaw, Preset};

fn run(
    env: &Environment,
    tol: f64,
    integrator: Integrator,
) -> Result<(Simulation<PaperGait>, f64), Box<dyn Error>> {
    let chain = Chain::prototype_11_link();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11))?;
    let mut sim = Simulation::new(
        chain,
        env.clone(),
        gait,
        Accuracy::with_tolerance(tol),
        Pose::identity(),
        InitialVelocity::Rest,
    )?
    .with_integrator(integrator)?;
    let start = Instant::now();
    sim.advance_to(4.0)?;
    Ok((sim, start.elapsed().as_secs_f64() / 4.0))
}

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let all = args.iter().any(|a| a == "--all");
    let viscous_only = args.iter().any(|a| a == "--viscous");
    let mut tolerances = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .map(|t| t.parse::<f64>())
        .collect::<Result<Vec<_>, _>>()?;
    if tolerances.is_empty() {
        tolerances.push(Accuracy::DEFAULT_TOLERANCE);
    }
    let chain = Chain::prototype_11_link();
    for (name, law) in [
        ("viscous 0.5/1", ContactLaw::viscous(0.5, 1.0)?),
        ("viscous 0.44/0.22", ContactLaw::viscous(0.44, 0.22)?),
        ("Coulomb 0.44/0.22", ContactLaw::coulomb_box(0.44, 0.22)?),
        (
            "fine sand",
            Preset::FineSandSingleBladeTransverse.contact_law(),
        ),
    ] {
        let env = Environment::uniform(&chain, law)?;
        let (reference, _) = run(&env, 1e-10, Integrator::Bdf2)?;
        let (rp, rh) = (reference.centre_of_mass(), reference.heading());
        let smooth = name.starts_with("viscous");
        if viscous_only && !smooth {
            continue;
        }
        for (&tol, integrator) in tolerances
            .iter()
            .flat_map(|t| [(t, Integrator::Bdf2), (t, Integrator::Radau5)])
        {
            if integrator == Integrator::Radau5 && !smooth && !all {
                continue;
            }
            let (sim, per_cycle) = run(&env, tol, integrator)?;
            let w = sim.run_stats();
            let dp = (sim.centre_of_mass() - rp).norm() / chain.body_length();
            println!(
                "{name:<18} {integrator:?} tol {tol:e}: per cycle {:>6.0} steps {:>5.0} rejected \
                 {:>6.0} Newton {:>6.0} force evaluations, {:.3} ms; after 4 cycles |dc|/L {dp:.2e}, \
                 |dth| {:.2e}",
                w.steps_accepted as f64 / 4.0,
                w.steps_rejected as f64 / 4.0,
                w.newton_iterations as f64 / 4.0,
                w.force_evaluations as f64 / 4.0,
                per_cycle * 1e3,
                (sim.heading() - rh).abs(),
            );
        }
    }
    Ok(())
}
