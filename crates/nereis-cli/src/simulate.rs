//! `nereis simulate`: one scenario to the steady state; metrics as text or JSON; trajectory CSV.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use nereis::metrics::{CycleMeter, CycleMetrics, Outcome, Scenario, gait_kind_name};

use crate::{CliError, scenario};

/// Runs `nereis simulate`.
pub fn run(path: &Path, json: bool, trajectory: Option<&Path>) -> Result<(), CliError> {
    let (_, scenario) = scenario::load(path)?;
    let outcome = scenario
        .run()
        .map_err(|e| CliError::run(format!("{}: the simulation failed: {e}", path.display())))?;
    let last = outcome
        .state
        .last()
        .ok_or_else(|| CliError::run(format!("{}: no cycle was simulated", path.display())))?;
    if let Some(out) = trajectory {
        write_trajectory(&scenario, outcome.state.cycles, out)?;
    }
    if json {
        let value = to_json(&scenario, &outcome, last);
        println!("{value}");
    } else {
        print_text(path, &scenario, &outcome, last);
    }
    if !outcome.state.steady {
        eprintln!(
            "nereis: warning: {}: no steady state within simulation.max_cycles = {} \
             (last cycle-to-cycle change {:.3e} times the tolerance); the numbers are the last \
             cycle's",
            path.display(),
            scenario.simulation.max_cycles,
            outcome.state.last_change
        );
    }
    Ok(())
}

/// The one JSON object of `simulate --json`.
fn to_json(s: &Scenario, o: &Outcome, m: &CycleMetrics) -> serde_json::Value {
    serde_json::json!({
        "stride_m": m.stride_m,
        "stride_body_lengths": m.stride_body_lengths,
        "velocity_m_per_s": m.velocity_m_per_s(),
        "velocity_m_per_h": m.velocity_m_per_h(),
        "power_w": m.power_w,
        "efficiency": m.efficiency,
        "head_force_n": m.head_force_n,
        "foremost_link": m.foremost_link,
        "heading_change_deg_per_cycle": m.heading_change_deg(),
        "lateral_m_per_cycle": m.lateral_m,
        "displacement_m": m.displacement_m,
        "period_s": m.period_s,
        "steady": o.state.steady,
        "cycles": o.state.cycles,
        "last_change": if o.state.last_change.is_finite() {
            serde_json::json!(o.state.last_change)
        } else {
            serde_json::Value::Null
        },
        "links": s.robot.link_count(),
        "law": s.substrate.label(),
        "gait": gait_kind_name(s.gait.kind),
        "model": s.simulation.model.name(),
    })
}

fn print_text(path: &Path, s: &Scenario, o: &Outcome, m: &CycleMetrics) {
    let state = if o.state.steady {
        format!("steady after {} cycles", o.state.cycles)
    } else {
        format!(
            "NOT steady after {} cycles (last cycle shown)",
            o.state.cycles
        )
    };
    println!("{}", path.display());
    println!(
        "  {} links, {}, {} gait A = {} deg, f = {} Hz, {} model: {state}",
        s.robot.link_count(),
        s.substrate.label(),
        gait_kind_name(s.gait.kind),
        s.gait.summary_amplitude_deg(),
        s.gait.frequency_hz,
        s.simulation.model.name()
    );
    let rows: [(&str, String); 8] = [
        (
            "stride",
            format!(
                "{:.6} m ({:.4} body lengths; > 0 along the wave)",
                m.stride_m, m.stride_body_lengths
            ),
        ),
        (
            "velocity",
            format!(
                "{:.3} m/h ({:.6} m/s)",
                m.velocity_m_per_h(),
                m.velocity_m_per_s()
            ),
        ),
        ("power", format!("{:.6e} W", m.power_w)),
        ("efficiency", format!("{:.6e}", m.efficiency)),
        (
            "head-link force",
            format!("{:.6e} N (link {})", m.head_force_n, m.foremost_link),
        ),
        (
            "heading change",
            format!("{:.4} deg per cycle", m.heading_change_deg()),
        ),
        ("lateral", format!("{:.6} m per cycle", m.lateral_m)),
        ("cycles", o.state.cycles.to_string()),
    ];
    for (name, value) in rows {
        println!("  {name:<16} {value}");
    }
}

/// Replays the run on a fresh model (the models are deterministic) on the meter's step grid and
/// writes every step: `time_s,x_m,y_m,theta_rad,link0_x_m,link0_y_m,...`.
fn write_trajectory(s: &Scenario, cycles: usize, out: &Path) -> Result<(), CliError> {
    let fail = |e: &dyn std::fmt::Display| {
        CliError::run(format!(
            "{}: cannot write the trajectory: {e}",
            out.display()
        ))
    };
    let (mut model, wave) = s
        .build()
        .map_err(|e| CliError::run(format!("trajectory: {e}")))?;
    let meter = CycleMeter::new(model.as_ref(), wave)
        .map_err(|e| CliError::run(format!("trajectory: {e}")))?;
    let steps = meter.steps_per_cycle();
    let period = model
        .period()
        .ok_or_else(|| CliError::run("trajectory: the gait has no period"))?;
    let h = period / steps as f64;
    let n = model.chain().link_count();
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| fail(&e))?;
    }
    let file = File::create(out).map_err(|e| fail(&e))?;
    let mut w = BufWriter::new(file);
    let mut header = String::from("time_s,x_m,y_m,theta_rad");
    for i in 0..n {
        header.push_str(&format!(",link{i}_x_m,link{i}_y_m"));
    }
    writeln!(w, "{header}").map_err(|e| fail(&e))?;
    let mut line = String::new();
    let mut sample = |model: &dyn nereis::dynamics::Locomotor,
                      w: &mut BufWriter<File>|
     -> Result<(), CliError> {
        use std::fmt::Write as _;
        line.clear();
        let pose = model.pose();
        let _ = write!(
            line,
            "{},{},{},{}",
            model.time(),
            pose.x(),
            pose.y(),
            model.heading()
        );
        for i in 0..n {
            let p = model
                .link_pose(i)
                .ok_or_else(|| CliError::run(format!("trajectory: no link {i}")))?
                .translation();
            let _ = write!(line, ",{},{}", p.x, p.y);
        }
        writeln!(w, "{line}").map_err(|e| fail(&e))
    };
    sample(model.as_ref(), &mut w)?;
    for _ in 0..cycles {
        let t0 = model.time();
        for j in 1..=steps {
            model
                .advance_to(t0 + j as f64 * h)
                .map_err(|e| CliError::run(format!("trajectory: {e}")))?;
            sample(model.as_ref(), &mut w)?;
        }
    }
    w.flush().map_err(|e| fail(&e))
}
