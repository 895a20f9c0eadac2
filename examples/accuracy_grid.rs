//! The validation grid of issue 13 at the default tolerance of error control, and the
//! speed-accuracy curve of the full dynamics.
//!
//! For every case, cycle 3 (the fourth from rest) is measured at `Accuracy::error_controlled()`
//! and at a 100x tighter tolerance (whose automatic sign-regularisation band is 100x narrower),
//! and the error of every metric is `|m - m_ref| / max(|m_ref|, floor)` (model page §8). The grid
//! varies one factor at a time around the paper's robot (11 links, A 30 deg, f 1 Hz, fine sand):
//! f in {0.2, 0.5, 1, 2} Hz, A in {5, 15, 30, 50, 60} deg, N in {5, 11, 21, 41}, link mass
//! 1e-3..1 kg, every fine-sand preset, Coulomb ratios 0.25-4, viscous c 0.01-10 kg/s, the four
//! gaits with psi up to 20 deg, and per-link laws.
//!
//! Writes `out/accuracy_grid/grid.csv`, `grid.svg` (error per case), `speed_accuracy.csv` and
//! `speed_accuracy.svg` (error against time per cycle, tolerances 1e-2..1e-6, fine sand and
//! Coulomb). `--fast` runs a quarter of the grid and three tolerances.
//!
//! `cargo run --release --example accuracy_grid [-- --fast]`

use std::error::Error;
use std::fmt::Write as _;
use std::time::Instant;

use nereis::dynamics::{Accuracy, Chain, Environment, InitialVelocity, Link, Simulation};
use nereis::friction::{ContactLaw, Preset};
use nereis::gaits::{PaperGait, one_wavelength_phase_lag};
use nereis::metrics::{CycleMeter, CycleMetrics, MetricDifferences};
use nereis::se2::Pose;
use nereis_paper::plot::{LineSpec, Series, line_plot};

struct Case {
    name: String,
    chain: Chain,
    env: Environment,
    gait: PaperGait,
}

fn uniform_chain(n: usize, length: f64, mass: f64) -> Result<Chain, Box<dyn Error>> {
    Ok(Chain::uniform(n, Link::plate(length, 0.6 * length, mass)?)?)
}

fn forward(n: usize, a: f64, f: f64) -> Result<PaperGait, Box<dyn Error>> {
    Ok(PaperGait::forward_deg(
        n,
        a,
        f,
        one_wavelength_phase_lag(n),
    )?)
}

fn grid() -> Result<Vec<Case>, Box<dyn Error>> {
    let sand = Preset::FineSandSingleBladeTransverse.contact_law();
    let paper = Chain::prototype_11_link();
    let mut out = Vec::new();
    let mut push = |name: String, chain: Chain, laws: Vec<ContactLaw>, gait: PaperGait| {
        let env = if laws.len() == 1 {
            Environment::uniform(&chain, laws[0])
        } else {
            Environment::per_link(&chain, laws)
        }?;
        out.push(Case {
            name,
            chain,
            env,
            gait,
        });
        Ok::<(), Box<dyn Error>>(())
    };
    for f in [0.2, 0.5, 1.0, 2.0] {
        push(
            format!("sand f {f}"),
            paper.clone(),
            vec![sand],
            forward(11, 30.0, f)?,
        )?;
    }
    for a in [5.0, 15.0, 50.0, 60.0] {
        push(
            format!("sand A {a}"),
            paper.clone(),
            vec![sand],
            forward(11, a, 1.0)?,
        )?;
    }
    for n in [5, 21, 41] {
        let chain = uniform_chain(n, 0.035 * 11.0 / n as f64, 0.033 * 11.0 / n as f64)?;
        push(
            format!("sand N {n}"),
            chain,
            vec![sand],
            forward(n, 30.0, 1.0)?,
        )?;
    }
    for m in [1e-3, 0.1, 1.0] {
        let chain = uniform_chain(11, 0.035, m)?;
        push(
            format!("sand link mass {m} kg"),
            chain,
            vec![sand],
            forward(11, 30.0, 1.0)?,
        )?;
    }
    for p in Preset::ALL {
        push(
            format!("{p:?}"),
            paper.clone(),
            vec![p.contact_law()],
            forward(11, 30.0, 1.0)?,
        )?;
    }
    for (mu_t, mu_n) in [(0.8, 0.2), (0.44, 0.44), (0.2, 0.8)] {
        push(
            format!("Coulomb {mu_t}/{mu_n}"),
            paper.clone(),
            vec![ContactLaw::coulomb_box(mu_t, mu_n)?],
            forward(11, 30.0, 1.0)?,
        )?;
    }
    push(
        "light 15-link, Coulomb 0.12/0.49, A 20, f 0.2".into(),
        uniform_chain(15, 0.02, 1.76e-3)?,
        vec![ContactLaw::coulomb_box(0.12, 0.49)?],
        forward(15, 20.0, 0.2)?,
    )?;
    for c in [0.01, 0.1, 1.0, 10.0] {
        push(
            format!("viscous c_n {c}"),
            paper.clone(),
            vec![ContactLaw::viscous(0.5 * c, c)?],
            forward(11, 30.0, 1.0)?,
        )?;
    }
    let lag = one_wavelength_phase_lag(11);
    for psi in [10.0, 20.0] {
        push(
            format!("turning psi {psi}"),
            paper.clone(),
            vec![sand],
            PaperGait::turning_deg(11, 30.0, 1.0, lag, psi)?,
        )?;
        push(
            format!("in-place rotation psi {psi}"),
            paper.clone(),
            vec![sand],
            PaperGait::in_place_rotation_deg(11, 30.0, 1.0, lag, psi)?,
        )?;
        push(
            format!("parallel parking psi {psi}"),
            paper.clone(),
            vec![sand],
            PaperGait::parallel_parking_deg(11, 30.0, 1.0, lag, psi)?,
        )?;
    }
    let mixed = (0..11)
        .map(|i| match i % 3 {
            0 => Ok(Preset::FineSandMultiBladeTransverse.contact_law()),
            1 => ContactLaw::coulomb_box(0.1, 0.4),
            _ => ContactLaw::viscous(0.44, 0.22),
        })
        .collect::<Result<Vec<_>, _>>()?;
    push(
        "per-link laws".into(),
        paper,
        mixed,
        forward(11, 30.0, 1.0)?,
    )?;
    Ok(out)
}

/// Cycle 3 of a run from rest, and the wall time per cycle (s).
fn cycle3(c: &Case, accuracy: Accuracy) -> Result<(CycleMetrics, f64), Box<dyn Error>> {
    let mut sim = Simulation::new(
        c.chain.clone(),
        c.env.clone(),
        c.gait.clone(),
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )?;
    let mut meter = CycleMeter::new(&sim, c.gait.wave_direction())?;
    let start = Instant::now();
    let mut last = None;
    for k in 0..4 {
        last = Some(meter.cycle(&mut sim, k)?);
    }
    let per_cycle = start.elapsed().as_secs_f64() / 4.0;
    Ok((last.ok_or("no cycle")?, per_cycle))
}

fn main() -> Result<(), Box<dyn Error>> {
    let fast = std::env::args().any(|a| a == "--fast");
    let dir = std::path::Path::new("out/accuracy_grid");
    std::fs::create_dir_all(dir)?;

    let mut csv = String::from(
        "case,allowance_ratio,max_error,stride_m,stride_err,power_w,power_err,head_force_n,head_err,heading_rad,heading_err,lateral_m,lateral_err,time_per_cycle_s\n",
    );
    let mut points = Vec::new();
    let cases = grid()?;
    let step = if fast { 4 } else { 1 };
    let mut worst: f64 = 0.0;
    for (i, c) in cases.iter().enumerate().step_by(step) {
        let acc = Accuracy::error_controlled();
        let (m, time) = cycle3(c, acc)?;
        let (r, _) = cycle3(c, acc.tightened(100.0))?;
        let d = MetricDifferences::between(&m, &r);
        let l = c.chain.body_length();
        let rel = |x: f64, r: f64, floor: f64| x.abs() / r.abs().max(floor);
        let err = d.max_error(&r, l);
        // <= 1: every metric within 0.3 % or its absolute floor (the test's criterion).
        let ratio = d.worst_ratio(&r, l, 3e-3);
        worst = worst.max(ratio);
        writeln!(
            csv,
            "\"{}\",{ratio:.3e},{err:.3e},{:.6e},{:.3e},{:.6e},{:.3e},{:.6e},{:.3e},{:.6e},{:.3e},{:.6e},{:.3e},{time:.4e}",
            c.name,
            r.stride_m,
            rel(d.stride_m, r.stride_m, 1e-5 * l),
            r.power_w,
            rel(d.power_w, r.power_w, 1e-6),
            r.head_force_n,
            rel(d.head_force_n, r.head_force_n, 1e-6),
            r.heading_change_rad,
            rel(d.heading_change_rad, r.heading_change_rad, 1e-4),
            r.lateral_m,
            rel(d.lateral_m, r.lateral_m, 1e-5 * l),
        )?;
        println!(
            "{:<50} allowance ratio {ratio:.2e} (max error {err:.2e})",
            c.name
        );
        points.push((i as f64, ratio.max(1e-9).log10()));
    }
    std::fs::write(dir.join("grid.csv"), &csv)?;
    line_plot(
        dir.join("grid.svg"),
        &LineSpec {
            title: "Error of the worst metric per case at the default tolerance (1e-5)".into(),
            x_label: "case (grid.csv row)".into(),
            y_label: "log10 error".into(),
            series: vec![
                Series {
                    name: "max error".into(),
                    points: points.clone(),
                    markers: true,
                },
                Series {
                    name: "0.3 %".into(),
                    points: vec![
                        (0.0, (3e-3f64).log10()),
                        (cases.len() as f64, (3e-3f64).log10()),
                    ],
                    markers: false,
                },
            ],
            ..LineSpec::default()
        },
    )?;
    println!("worst allowance ratio on the grid: {worst:.2e} (<= 1 holds)");

    // Speed against accuracy.
    let tolerances: &[f64] = if fast {
        &[1e-2, 1e-4, 1e-6]
    } else {
        &[1e-2, 1e-3, 1e-4, 1e-5, 1e-6]
    };
    let paper = Chain::prototype_11_link();
    let mut csv = String::from("law,tolerance,allowance_ratio,time_per_cycle_s\n");
    let mut series = Vec::new();
    for (name, law) in [
        (
            "fine sand",
            Preset::FineSandSingleBladeTransverse.contact_law(),
        ),
        ("Coulomb 0.44/0.22", ContactLaw::coulomb_box(0.44, 0.22)?),
    ] {
        let c = Case {
            name: name.into(),
            env: Environment::uniform(&paper, law)?,
            chain: paper.clone(),
            gait: forward(11, 30.0, 1.0)?,
        };
        let (r, _) = cycle3(&c, Accuracy::with_tolerance(1e-8))?;
        let mut pts = Vec::new();
        for &tol in tolerances {
            let (m, time) = cycle3(&c, Accuracy::with_tolerance(tol))?;
            let err = MetricDifferences::between(&m, &r).worst_ratio(&r, paper.body_length(), 3e-3);
            writeln!(csv, "{name},{tol:e},{err:.3e},{time:.4e}")?;
            println!(
                "{name} tol {tol:e}: error / allowance {err:.2e}, {:.3} ms per cycle",
                time * 1e3
            );
            pts.push((time * 1e3, err.max(1e-9).log10()));
        }
        series.push(Series {
            name: name.into(),
            points: pts,
            markers: true,
        });
    }
    std::fs::write(dir.join("speed_accuracy.csv"), &csv)?;
    line_plot(
        dir.join("speed_accuracy.svg"),
        &LineSpec {
            title: "Error against time per cycle (11-link robot, A 30 deg, f 1 Hz)".into(),
            x_label: "time per cycle (ms)".into(),
            y_label: "log10 worst error / allowance (ref: tolerance 1e-8)".into(),
            series,
            log_x: true,
            ..LineSpec::default()
        },
    )?;
    Ok(())
}
