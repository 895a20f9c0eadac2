//! Error against steps per cycle of exact stick-slip fixed steps ([`StickSlip::Exact`]) and of
//! the regularised fixed steps (the band's default 1e-5 m/s), for the 11-link robot (A 30 deg,
//! f 1 Hz, one wavelength) on Coulomb 0.44/0.22 and on fine sand (the paper's preset, blades
//! transverse): stride, power and head-link force of cycle 4 (t = 3..4 s from rest), each as
//! model page §8's error `|m - m_ref| / max(|m_ref|, floor)` (floors 1e-5 body lengths, 1e-6 W,
//! 1e-6 N; the stride as the displacement vector's error) against the error-controlled model at
//! tolerance 5e-9 (band 1e-2 tol L / T). Also the work per cycle: steps, Newton (outer)
//! iterations, friction-solver iterations, force and line-search evaluations; and the
//! error-controlled model at tolerances 5e-5 to 5e-8 for comparison. The wall-clock
//! column is indicative only (a loaded machine; speed claims come from criterion benches).
//!
//! `cargo run --release -p chain-dynamics --example exact_stick_convergence [coulomb|sand]`;
//! `... -- probe coulomb|sand exact|regularised STEPS` runs one case (for callgrind).

use std::time::Instant;

use chain_dynamics::*;
use gaits::{PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use nalgebra::Vector2;
use resistive_friction::{ContactLaw, Preset};

/// Cycle 4's metrics and work.
#[derive(Clone, Copy, Debug)]
struct Cycle {
    displacement: Vector2<f64>,
    power: f64,
    head_force: f64,
    work: Work,
    millis: f64,
}

/// Work per cycle (differences of [`RunStats`]).
#[derive(Clone, Copy, Debug)]
struct Work {
    steps: u64,
    newton_iterations: u64,
    force_evaluations: u64,
    line_search_evaluations: u64,
    friction_solver_iterations: u64,
}

fn run(law: ContactLaw, accuracy: Accuracy, exact: bool) -> Result<Cycle, ChainError> {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, law)?;
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11))?;
    let mut sim = Simulation::new(
        chain,
        env,
        gait,
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )?;
    if exact {
        sim = sim.with_stick_slip(StickSlip::Exact)?;
    }
    sim.advance_to(3.0)?;
    let before = sim.run_stats();
    let start = sim.centre_of_mass();
    let n = sim.chain().link_count();
    let mut torques = vec![0.0; n - 1];
    let sample = |sim: &Simulation<PaperGait>, torques: &mut [f64]| -> (f64, Vector2<f64>) {
        sim.joint_torques(torques).expect("torques");
        let rates = sim.data().joint_rates();
        let p: f64 = torques.iter().zip(rates).map(|(t, r)| (t * r).abs()).sum();
        (p, sim.link_force(n - 1).expect("head"))
    };
    let (mut p0, mut f0) = sample(&sim, &mut torques);
    let (mut energy, mut impulse) = (0.0, Vector2::zeros());
    let clock = Instant::now();
    while sim.time() < 4.0 - 1e-12 {
        let t = sim.time();
        sim.step_towards(4.0)?;
        let h = sim.time() - t;
        let (p1, f1) = sample(&sim, &mut torques);
        energy += 0.5 * h * (p0 + p1);
        impulse += (f0 + f1) * (0.5 * h);
        (p0, f0) = (p1, f1);
    }
    let millis = clock.elapsed().as_secs_f64() * 1e3;
    let after = sim.run_stats();
    let displacement = sim.centre_of_mass() - start;
    let direction = displacement / displacement.norm();
    let work = Work {
        steps: after.steps_accepted + after.steps_rejected
            - before.steps_accepted
            - before.steps_rejected,
        newton_iterations: after.newton_iterations - before.newton_iterations,
        force_evaluations: after.force_evaluations - before.force_evaluations,
        line_search_evaluations: after.line_search_evaluations - before.line_search_evaluations,
        friction_solver_iterations: after.friction_solver_iterations
            - before.friction_solver_iterations,
    };
    Ok(Cycle {
        displacement,
        power: energy,
        head_force: impulse.dot(&direction),
        work,
        millis,
    })
}

fn error(m: f64, reference: f64, floor: f64) -> f64 {
    (m - reference).abs() / reference.abs().max(floor)
}

fn main() -> Result<(), ChainError> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("probe") {
        // `probe coulomb|sand exact|regularised STEPS`: one run (4 cycles) for callgrind.
        let law = match args.get(1).map(String::as_str) {
            Some("coulomb") => ContactLaw::coulomb_box(0.44, 0.22)?,
            _ => Preset::FineSandSingleBladeTransverse.contact_law(),
        };
        let exact = args.get(2).map(String::as_str) == Some("exact");
        let steps = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(256);
        let c = run(law, Accuracy::fixed_steps_per_cycle(steps), exact)?;
        println!("{c:?}");
        return Ok(());
    }
    let which = args.first().cloned();
    let cases = [
        ("coulomb", ContactLaw::coulomb_box(0.44, 0.22)?),
        ("sand", Preset::FineSandSingleBladeTransverse.contact_law()),
    ];
    let body_length = Chain::prototype_11_link().body_length();
    for (name, law) in cases {
        if which.as_deref().is_some_and(|w| w != name) {
            continue;
        }
        let reference = run(law, Accuracy::with_tolerance(5e-9), false)?;
        // The reference's own error, against a run at a 10x tighter tolerance.
        let tighter = run(law, Accuracy::with_tolerance(5e-10), false)?;
        println!(
            "## {name}: reference at 5e-9 against 5e-10: stride {:.2e}, power {:.2e}, head force {:.2e}",
            (reference.displacement - tighter.displacement).norm()
                / tighter.displacement.norm().max(1e-5 * body_length),
            error(reference.power, tighter.power, 1e-6),
            error(reference.head_force, tighter.head_force, 1e-6),
        );
        println!(
            "## {name}: reference (error control 5e-9): stride {:.6e} m, power {:.6e} W, head force {:.6e} N; {} steps, {:.0} ms",
            reference.displacement.norm(),
            reference.power,
            reference.head_force,
            reference.work.steps,
            reference.millis
        );
        println!(
            "| scheme | steps/cycle (tried) | stride err | power err | head force err | Newton (outer) it | solver it | force evals | line-search evals | ms (indicative) |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|");
        let mut rows: Vec<(String, Accuracy, bool)> = Vec::new();
        for exact in [true, false] {
            for steps in [64usize, 128, 256, 512, 1024, 2048, 4096, 6400, 12800] {
                let label = if exact { "exact" } else { "regularised 1e-5" };
                rows.push((
                    format!("{label} | {steps}"),
                    Accuracy::fixed_steps_per_cycle(steps),
                    exact,
                ));
            }
        }
        for tol in [5e-5, 5e-6, 5e-7, 5e-8] {
            rows.push((
                format!("error control {tol:e} | -"),
                Accuracy::with_tolerance(tol),
                false,
            ));
        }
        {
            for (label, accuracy, exact) in rows {
                match run(law, accuracy, exact) {
                    Ok(c) => {
                        let stride = (c.displacement - reference.displacement).norm()
                            / reference.displacement.norm().max(1e-5 * body_length);
                        println!(
                            "| {label} ({}) | {:.2e} | {:.2e} | {:.2e} | {} | {} | {} | {} | {:.1} |",
                            c.work.steps,
                            stride,
                            error(c.power, reference.power, 1e-6),
                            error(c.head_force, reference.head_force, 1e-6),
                            c.work.newton_iterations,
                            c.work.friction_solver_iterations,
                            c.work.force_evaluations,
                            c.work.line_search_evaluations,
                            c.millis
                        );
                    }
                    Err(e) => println!("| {label} | failed: {e} |"),
                }
            }
        }
    }
    Ok(())
}
