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
//! Coulomb). `--fast` runs a quarter of the grid and three tolerances; `--part K/N` runs the
//! cases whose index is K mod N and writes `grid_partKofN.csv` only (the grid in parts).
//! `--diagnose NAME` splits the head-link force error of the cases whose name contains NAME
//! into quadrature and state error (see [`diagnose`]). `--tolerance T` measures the grid at `T`
//! instead of the default (how the default was chosen).
//!
//! `cargo run --release --example accuracy_grid [-- --fast | --part K/N | --diagnose NAME |
//! --tolerance T]`

use std::error::Error;
use std::fmt::Write as _;
use std::time::Instant;

use nereis::dynamics::{
    Accuracy, Chain, Environment, InitialVelocity, Integrator, Link, RunStats, Simulation,
};
use nereis::friction::{ContactLaw, Preset};
use nereis::gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use nereis::metrics::{CycleMeter, CycleMetrics, MetricDifferences};
use nereis::nalgebra::Vector2;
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

/// Cycle 3 of a run from rest, and the wall time per cycle (s) (the default integrator: the
/// references are always BDF2's).
fn cycle3(c: &Case, accuracy: Accuracy) -> Result<(CycleMetrics, f64), Box<dyn Error>> {
    cycle3_work(c, accuracy, Integrator::Bdf2).map(|(m, t, _)| (m, t))
}

/// Cycle 3 of a run from rest, the wall time per cycle (s), and the run's work (4 cycles).
fn cycle3_work(
    c: &Case,
    accuracy: Accuracy,
    integrator: Integrator,
) -> Result<(CycleMetrics, f64, RunStats), Box<dyn Error>> {
    let mut sim = Simulation::new(
        c.chain.clone(),
        c.env.clone(),
        c.gait.clone(),
        accuracy,
        Pose::identity(),
        InitialVelocity::Rest,
    )?;
    if !accuracy.is_fixed_step() {
        sim = sim.with_integrator(integrator)?;
    }
    let mut meter = CycleMeter::new(&sim, c.gait.wave_direction())?;
    let start = Instant::now();
    let mut last = None;
    for k in 0..4 {
        last = Some(meter.cycle(&mut sim, k)?);
    }
    let per_cycle = start.elapsed().as_secs_f64() / 4.0;
    Ok((last.ok_or("no cycle")?, per_cycle, sim.run_stats()))
}

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
    };
    if let Some(filter) = value("--diagnose") {
        return diagnose(&grid()?, filter);
    }
    let fast = args.iter().any(|a| a == "--fast");
    // `--part K/N`: only the cases whose index is K mod N (to run the grid in parts).
    let part = value("--part").and_then(|p| {
        let (k, n) = p.split_once('/')?;
        Some((k.parse::<usize>().ok()?, n.parse::<usize>().ok()?.max(1)))
    });
    // `--tolerance T`: the grid at another tolerance than the default (to choose the default).
    let tolerance = match value("--tolerance") {
        Some(t) => Some(
            t.parse::<f64>()
                .ok()
                .filter(|t| t.is_finite() && *t > 0.0 && *t <= 0.1)
                .ok_or_else(|| format!("--tolerance {t}: give a number in (0, 0.1]"))?,
        ),
        None => None,
    };
    // `--integrator radau5`: the grid with Radau IIA (the references stay BDF2's).
    let integrator = match value("--integrator").map(String::as_str) {
        None | Some("bdf2") => Integrator::Bdf2,
        Some("radau5") => Integrator::Radau5,
        Some(other) => return Err(format!("--integrator {other}: give bdf2 or radau5").into()),
    };
    // `--only NAME`: the cases whose name contains NAME.
    let only = value("--only");
    let dir = std::path::Path::new("out/accuracy_grid");
    std::fs::create_dir_all(dir)?;

    let mut csv = String::from(
        "case,allowance_ratio,max_error,stride_m,stride_err,power_w,power_err,head_force_n,head_err,heading_rad,heading_err,lateral_m,lateral_err,time_per_cycle_s,steps_accepted,steps_rejected,force_evaluations\n",
    );
    let mut points = Vec::new();
    let cases = grid()?;
    let step = if fast { 4 } else { 1 };
    let mut worst: f64 = 0.0;
    for (i, c) in cases.iter().enumerate().step_by(step) {
        let acc = tolerance.map_or_else(Accuracy::error_controlled, Accuracy::with_tolerance);
        if part.is_some_and(|(k, n)| i % n != k)
            || only.is_some_and(|f| !c.name.contains(f.as_str()))
        {
            continue;
        }
        let (m, time, work) = cycle3_work(c, acc, integrator)?;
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
            "\"{}\",{ratio:.3e},{err:.3e},{:.6e},{:.3e},{:.6e},{:.3e},{:.6e},{:.3e},{:.6e},{:.3e},{:.6e},{:.3e},{time:.4e},{},{},{}",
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
            work.steps_accepted,
            work.steps_rejected,
            work.force_evaluations,
        )?;
        println!(
            "{:<50} allowance ratio {ratio:.2e} (max error {err:.2e})",
            c.name
        );
        points.push((i as f64, ratio.max(1e-9).log10()));
    }
    let grid_csv = match part {
        Some((k, n)) => format!("grid_part{k}of{n}.csv"),
        None => "grid.csv".into(),
    };
    std::fs::write(dir.join(grid_csv), &csv)?;
    if part.is_some() {
        println!("worst allowance ratio on this part: {worst:.2e} (<= 1 holds)");
        return Ok(());
    }
    line_plot(
        dir.join("grid.svg"),
        &LineSpec {
            title: format!(
                "Error of the worst metric per case at tolerance {:e}{}",
                tolerance.unwrap_or(Accuracy::DEFAULT_TOLERANCE),
                if tolerance.is_none() {
                    " (the default)"
                } else {
                    ""
                }
            ),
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

/// One sample of a run along cycle 3 (diagnosis).
#[derive(Clone, Copy)]
struct Point {
    t: f64,
    head: Vector2<f64>,
    tail: Vector2<f64>,
    power: f64,
    /// Local (tangential, normal) velocity of the head and the tail link (m/s).
    v_head: Vector2<f64>,
    v_tail: Vector2<f64>,
    /// The head link's force re-evaluated from its law at the step's final velocity (world, N).
    head_re: Vector2<f64>,
}

fn point(sim: &Simulation<PaperGait>, torques: &mut [f64]) -> Result<Point, Box<dyn Error>> {
    let n = sim.chain().link_count();
    sim.joint_torques(torques)?;
    let power = torques
        .iter()
        .zip(sim.data().joint_rates())
        .map(|(tau, rate)| (tau * rate).abs())
        .sum();
    let local = |i: usize| -> Result<Vector2<f64>, Box<dyn Error>> {
        let v = sim.link_velocity(i).ok_or("link")?;
        let th = sim.link_pose(i).ok_or("link")?.theta();
        let (s, c) = th.sin_cos();
        Ok(Vector2::new(c * v.x + s * v.y, -s * v.x + c * v.y))
    };
    let v_head = local(n - 1)?;
    let law = &sim.environment().links()[n - 1];
    let fl = law.force(&v_head, sim.regularization());
    let (s, c) = sim.link_pose(n - 1).ok_or("link")?.theta().sin_cos();
    let head_re = Vector2::new(c * fl.x - s * fl.y, s * fl.x + c * fl.y);
    Ok(Point {
        head_re,
        t: sim.time(),
        head: sim.link_force(n - 1).ok_or("link")?,
        tail: sim.link_force(0).ok_or("link")?,
        power,
        v_head: local(n - 1)?,
        v_tail: local(0)?,
    })
}

/// A run's cycle 3 as metered (if measured), its samples, and the run's work.
type Trace = (Option<CycleMetrics>, Vec<Point>, RunStats);

/// Cycles 0-2 of a run from rest with the meter, then cycle 3 sampled at every step; with
/// `landings`, cycle 3's steps are also made to land on each of those times. Returns the meter's
/// cycle 3 (without landings), the samples, and the run's work.
fn trace(c: &Case, accuracy: Accuracy, landings: Option<&[f64]>) -> Result<Trace, Box<dyn Error>> {
    let mk = || {
        Simulation::new(
            c.chain.clone(),
            c.env.clone(),
            c.gait.clone(),
            accuracy,
            Pose::identity(),
            InitialVelocity::Rest,
        )
    };
    let mut sim = mk()?;
    let mut meter = CycleMeter::new(&sim, c.gait.wave_direction())?;
    for k in 0..3 {
        meter.cycle(&mut sim, k)?;
    }
    let mut torques = vec![0.0; c.chain.joint_count()];
    let period = c.gait.period().ok_or("period")?;
    let t0 = sim.time();
    let t_end = t0 + period;
    let mut points = vec![point(&sim, &mut torques)?];
    let own = [t_end];
    for &target in landings.unwrap_or(&own) {
        while sim.time() < target {
            let before = sim.time();
            sim.step_towards(target)?;
            if sim.time() <= before {
                break;
            }
            points.push(point(&sim, &mut torques)?);
        }
    }
    let metrics = if landings.is_none() {
        // The meter's own cycle 3 of an identical run, to check the trace against.
        let mut sim = mk()?;
        let mut meter = CycleMeter::new(&sim, c.gait.wave_direction())?;
        let mut last = None;
        for k in 0..4 {
            last = Some(meter.cycle(&mut sim, k)?);
        }
        last
    } else {
        None
    };
    Ok((metrics, points, sim.run_stats()))
}

/// Trapezoidal cycle means (head force, tail force, power) over `points`.
fn trapezoid(points: &[Point]) -> (Vector2<f64>, Vector2<f64>, f64) {
    let (mut h, mut t, mut p) = (Vector2::zeros(), Vector2::zeros(), 0.0);
    for w in points.windows(2) {
        let dt = w[1].t - w[0].t;
        h += (0.5 * dt) * (w[0].head + w[1].head);
        t += (0.5 * dt) * (w[0].tail + w[1].tail);
        p += 0.5 * dt * (w[0].power + w[1].power);
    }
    let span = points.last().map_or(1.0, |l| l.t) - points[0].t;
    (h / span, t / span, p / span)
}

/// Splits the head-link force error of the default tolerance into quadrature and state error
/// for the cases whose name contains `filter`.
///
/// Runs D (default tolerance) and R (100x tighter): "total" is the meter's cycle-3 `F_h` of D
/// minus R's. Cycle 3 of D is then also sampled at its own steps only (no quadrature control),
/// and a run R' at R's tolerance is made to land on each of those times: "quadrature" is the
/// trapezoid of R' over D's times minus R' over all its steps (the accurate trajectory, D's
/// grid), "state" is D's trapezoid minus R' over D's times (the same grid, D's samples). The
/// reference's own error is R minus the run at 1000x. The force re-evaluated from the law at
/// each sample's final velocity tests whether the samples lag the Newton iteration. Then the
/// intervals of D's grid with the largest quadrature error, with the head and tail links' local
/// velocities (tangential, normal) at their ends.
fn diagnose(cases: &[Case], filter: &str) -> Result<(), Box<dyn Error>> {
    println!(
        "case | F_h ref 100x (N) | total D-R | quadrature | state | ref 100x-1000x | power: total, quadrature, state | steps D, R' (shares of the reference)"
    );
    for c in cases.iter().filter(|c| c.name.contains(filter)) {
        let acc = Accuracy::error_controlled();
        let (dm, d, dstats) = trace(c, acc, None)?;
        let dm = dm.ok_or("metrics")?;
        let (rm, r, _) = trace(c, acc.tightened(100.0), None)?;
        let rm = rm.ok_or("metrics")?;
        let (r3m, _, _) = trace(c, acc.tightened(1000.0), None)?;
        let r3m = r3m.ok_or("metrics")?;
        let grid: Vec<f64> = d[1..].iter().map(|p| p.t).collect();
        let (_, rl, _) = trace(c, acc.tightened(100.0), Some(&grid))?;
        // R' at D's grid only (both lists are increasing).
        let mut next = 0;
        let mut on_grid = vec![rl[0]];
        for p in &rl[1..] {
            while next < grid.len() && grid[next] < p.t {
                next += 1;
            }
            if grid.get(next) == Some(&p.t) {
                on_grid.push(*p);
            }
        }
        let n = c.chain.link_count();
        let u = Vector2::from(rm.displacement_m).normalize();
        let fore = |m: &(Vector2<f64>, Vector2<f64>, f64)| {
            if rm.foremost_link == n - 1 {
                m.0.dot(&u)
            } else {
                m.1.dot(&u)
            }
        };
        let dd = trapezoid(&d);
        let d_re: Vec<Point> = d
            .iter()
            .map(|p| Point {
                head: p.head_re,
                ..*p
            })
            .collect();
        let dre = trapezoid(&d_re);
        let rr = trapezoid(&r);
        let rf = trapezoid(&rl);
        let rg = trapezoid(&on_grid);
        let fr = rm.head_force_n;
        let rel = |x: f64| x / fr.abs();
        let relp = |x: f64| x / rm.power_w.abs();
        println!(
            "{} | {:.6e} | {:+.3e} | {:+.3e} | {:+.3e} | {:+.3e} | {:+.2e} {:+.2e} {:+.2e} | {} {} (R {} pts, grid {} of {})",
            c.name,
            fr,
            rel(dm.head_force_n - fr),
            rel(fore(&rg) - fore(&rf)),
            rel(fore(&dd) - fore(&rg)),
            rel(fr - r3m.head_force_n),
            relp(dm.power_w - rm.power_w),
            relp(rg.2 - rf.2),
            relp(dd.2 - rg.2),
            d.len() - 1,
            rl.len() - 1,
            r.len() - 1,
            on_grid.len() - 1,
            grid.len(),
        );
        println!(
            "    head force re-evaluated at D's final velocities: state error {:+.3e} (D {:.6e}); R' on grid re-evaluated {:+.3e}",
            rel(fore(&dre) - fore(&rg)),
            fore(&dre),
            rel(fore(&trapezoid(
                &on_grid
                    .iter()
                    .map(|p| Point {
                        head: p.head_re,
                        ..*p
                    })
                    .collect::<Vec<_>>()
            )) - fore(&rg)),
        );
        println!(
            "    check: meter D {:.6e} trace D {:.6e}; meter R {:.6e} trace R {:.6e} R' full {:.6e}; D steps rejected {} / accepted {}",
            dm.head_force_n,
            fore(&dd),
            fr,
            fore(&rr),
            fore(&rf),
            dstats.steps_rejected,
            dstats.steps_accepted
        );
        // The largest per-interval quadrature errors on D's grid.
        let mut contrib = Vec::new();
        let mut j = 0;
        for w in on_grid.windows(2) {
            let start = j;
            while rl[j].t < w[1].t {
                j += 1;
            }
            let fine = trapezoid(&rl[start..=j]);
            let coarse = trapezoid(w);
            let span = w[1].t - w[0].t;
            let e = (fore(&coarse) - fore(&fine)) * span / period_of(c);
            contrib.push((e, w[0], w[1], j - start));
        }
        contrib.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
        let total: f64 = contrib.iter().map(|x| x.0).sum();
        println!(
            "    quadrature error by interval (share of F_h), sum {:+.3e}:",
            rel(total)
        );
        for (e, a, b, pts) in contrib.iter().take(8) {
            println!(
                "      t {:.5} h {:.3e} ({} R' steps): {:+.3e}; head v (t,n) {:+.2e},{:+.2e} -> {:+.2e},{:+.2e}; tail v {:+.2e},{:+.2e} -> {:+.2e},{:+.2e}",
                a.t,
                b.t - a.t,
                pts,
                rel(*e),
                a.v_head.x,
                a.v_head.y,
                b.v_head.x,
                b.v_head.y,
                a.v_tail.x,
                a.v_tail.y,
                b.v_tail.x,
                b.v_tail.y
            );
        }
    }
    Ok(())
}

fn period_of(c: &Case) -> f64 {
    c.gait.period().unwrap_or(1.0)
}
