//! `nereis simulate`: one scenario to the steady state; metrics as text or JSON; trajectory CSV.

use std::io::{BufWriter, Write};
use std::path::Path;

use nereis::metrics::{
    CycleMetrics, MetricDifferences, MetricsError, Outcome, Sampling, Scenario, Trajectory,
    TrajectoryRow, gait_kind_name,
};

use crate::{CliError, scenario};

/// Runs `nereis simulate`.
pub fn run(
    path: &Path,
    json: bool,
    trajectory: Option<&Path>,
    trajectory_options: &TrajectoryOptions,
    verify: bool,
    torques: bool,
) -> Result<(), CliError> {
    if let Some(hz) = trajectory_options.sample_hz
        && !(hz.is_finite() && hz > 0.0)
    {
        return Err(CliError::user(format!(
            "--sample-hz {hz}: expected a positive, finite rate (Hz)"
        )));
    }
    let (_, scenario) = scenario::load(path)?;
    // Checked before the run (and again when the file is renamed into place).
    if let Some(out) = trajectory {
        crate::files::check_output("--trajectory", out, &[("the scenario file", path)])?;
    }
    if scenario.control.is_some() {
        return crate::control::run(
            path,
            &scenario,
            json,
            trajectory,
            trajectory_options,
            verify,
        );
    }
    let failed =
        |e: MetricsError| CliError::run(format!("{}: the simulation failed: {e}", path.display()));
    let outcome = scenario.run().map_err(failed)?;
    let verification = if verify {
        // The tighter re-run of `Scenario::verify`; the first run is the one above.
        let reference = scenario
            .tightened(VERIFY_FACTOR)
            .and_then(|s| s.run())
            .map_err(failed)?;
        Some((
            reference,
            scenario.robot.chain().map_err(failed)?.body_length(),
        ))
    } else {
        None
    };
    // Servo-driven joints: how the servos followed their commands (a re-run of the model).
    let tracking = if scenario.actuators.is_servo() {
        Some(nereis::metrics::servo_tracking(&scenario).map_err(failed)?)
    } else {
        None
    };
    let last = outcome
        .state
        .last()
        .ok_or_else(|| CliError::run(format!("{}: no cycle was simulated", path.display())))?;
    if let Some(out) = trajectory {
        write_trajectory(&scenario, &outcome, trajectory_options, out, path)?;
    }
    let verified = verification
        .as_ref()
        .map(|(r, body_length)| verify_json(last, r, *body_length));
    if json {
        let mut value = to_json(&scenario, &outcome, last);
        if let Some(v) = &verified {
            value["verify"] = v.clone();
        }
        if let (Some(out), Some(t)) = (value.as_object_mut(), &tracking)
            && let serde_json::Value::Object(extra) = nereis::metrics::servo_tracking_json(t)
        {
            out.extend(extra);
        }
        outln!("{value}")?;
    } else {
        print_text(path, &scenario, &outcome, last)?;
        if let Some(j) = outcome.state.joints.as_ref().filter(|_| torques) {
            crate::torques::print_table(j)?;
        }
        if let Some(t) = &tracking {
            crate::torques::print_tracking(t)?;
        }
        if let Some(v) = &verified {
            match (v["allowance_ratio"].as_f64(), v["max_error"].as_f64()) {
                (Some(ratio), Some(e)) => outln!(
                    "verified against {VERIFY_FACTOR}x tighter accuracy: largest metric error \
                     {ratio:.2} of its allowance (0.3 % or the metric's floor; <= 1 holds; \
                     relative error {e:.2e})"
                )?,
                _ => outln!(
                    "verified against {VERIFY_FACTOR}x tighter accuracy: the re-run did not \
                     reach a steady state"
                )?,
            }
        }
    }
    if outcome.state.coarse_fixed_step {
        eprintln!(
            "nereis: warning: {}: simulation.steps_per_cycle / time_step is coarser than the step \
             the laws need; the numbers may be off by more than the defaults' accuracy (use \
             --verify, or set simulation.tolerance)",
            path.display()
        );
    }
    if outcome.state.slow_relaxation && !outcome.state.steady {
        eprintln!(
            "nereis: warning: {}: the substrate barely resists the body: its momentum relaxes in \
             about {:.3e} s, far longer than simulation.max_cycles = {} cycles of {} s, so the \
             body coasts on its start-up momentum and the run cannot reach the steady state \
             (raise the coefficients or gravity, or start with start.velocity = \"zero-momentum\")",
            path.display(),
            outcome.state.relaxation_time_s.unwrap_or(f64::INFINITY),
            scenario.simulation.max_cycles,
            last.period_s
        );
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

/// How much tighter `--verify`'s re-run is.
const VERIFY_FACTOR: f64 = 10.0;

/// The `verify` object: the tighter run's metrics, each metric's difference and the largest
/// error (model page §8 floors).
fn verify_json(m: &CycleMetrics, reference: &Outcome, body_length: f64) -> serde_json::Value {
    let Ok(r) = reference.steady_metrics() else {
        return serde_json::json!({
            "factor": VERIFY_FACTOR,
            "steady": false,
            "max_error": serde_json::Value::Null,
            "allowance_ratio": serde_json::Value::Null,
        });
    };
    let d = MetricDifferences::between(m, r);
    let ratios = d.allowance_ratios(r, body_length, nereis::metrics::VERIFY_RTOL);
    serde_json::json!({
        "factor": VERIFY_FACTOR,
        "steady": true,
        "max_error": d.max_error(r, body_length),
        "allowance_ratio": ratios.worst(),
        "allowance_ratios": ratios,
        "differences": d,
        "reference": {
            "stride_m": r.stride_m,
            "power_w": r.power_w,
            "head_force_n": r.head_force_n,
            "heading_change_deg_per_cycle": r.heading_change_deg(),
            "lateral_m_per_cycle": r.lateral_m,
        },
        "accuracy": reference.accuracy,
    })
}

/// The steady cycle's metrics under the names of `simulate --json` (also the console's
/// `metrics` object): the library's [`nereis::metrics::metrics_json`].
pub(crate) fn metrics_json(m: &CycleMetrics) -> serde_json::Value {
    nereis::metrics::metrics_json(m)
}

/// The one JSON object of `simulate --json`: the library's [`nereis::metrics::simulate_json`].
fn to_json(s: &Scenario, o: &Outcome, m: &CycleMetrics) -> serde_json::Value {
    nereis::metrics::simulate_json(s, o, m)
}

fn print_text(path: &Path, s: &Scenario, o: &Outcome, m: &CycleMetrics) -> Result<(), CliError> {
    let state = if o.state.steady {
        format!("steady after {} cycles", o.state.cycles)
    } else {
        format!(
            "NOT steady after {} cycles (last cycle shown)",
            o.state.cycles
        )
    };
    outln!("{}", path.display())?;
    outln!(
        "  {} links, {}, {} gait A = {} deg, f = {} Hz, {} model: {state}",
        s.robot.link_count(),
        s.substrate.label(),
        gait_kind_name(s.gait.kind),
        s.gait.summary_amplitude_deg(),
        s.gait.frequency_hz,
        s.simulation.model.name()
    )?;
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
        (
            "efficiency",
            format!(
                "{:.6e} (k S_L / P, k = m N g / T: weight times stride over work, not a \
                 fraction; model page §5)",
                m.efficiency
            ),
        ),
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
        outln!("  {name:<16} {value}")?;
    }
    Ok(())
}

/// Writes the run's trajectory (the library's [`Trajectory`]: every step of the run, or rows at
/// `--sample-hz`): `time_s,x_m,y_m,theta_rad,link0_x_m,link0_y_m,...`, into a temporary file
/// renamed onto `out` when complete (a failed write leaves an existing `out` as it was). A
/// trajectory of more than `--max-rows` rows is refused before the file is made.
fn write_trajectory(
    s: &Scenario,
    outcome: &Outcome,
    options: &TrajectoryOptions,
    out: &Path,
    scenario_path: &Path,
) -> Result<(), CliError> {
    let fail = |e: &dyn std::fmt::Display| {
        CliError::run(format!(
            "{}: cannot write the trajectory: {e}",
            out.display()
        ))
    };
    let sampling = options.sample_hz.map_or(Sampling::Steps, Sampling::Rate);
    let plan = Trajectory::plan(s, outcome, sampling, options.max_rows).map_err(|e| match e {
        MetricsError::TrajectoryTooLong { rows, max_rows } => CliError::user(format!(
            "--trajectory {}: the trajectory would have {rows} rows ({}), more than \
             --max-rows {max_rows}; nothing was written (raise --max-rows, or sample fewer \
             rows with --sample-hz HZ)",
            out.display(),
            match sampling {
                Sampling::Steps => "one a step of the run".to_owned(),
                Sampling::Rate(hz) => format!("{hz} a second"),
            }
        )),
        e => CliError::run(format!("trajectory: {e}")),
    })?;
    let n = s.robot.link_count();
    let mut replacement = crate::files::Replacement::create(
        "--trajectory",
        out,
        &[("the scenario file", scenario_path)],
    )?;
    let mut w = BufWriter::new(replacement.file());
    let mut header = String::from("time_s,x_m,y_m,theta_rad");
    for i in 0..n {
        header.push_str(&format!(",link{i}_x_m,link{i}_y_m"));
    }
    writeln!(w, "{header}").map_err(|e| fail(&e))?;
    let mut line = String::new();
    plan.rows(|r: &TrajectoryRow| -> Result<(), RowError> {
        use std::fmt::Write as _;
        line.clear();
        let [x, y, theta] = r.pose;
        let _ = write!(line, "{},{x},{y},{theta}", r.time_s);
        for [px, py] in &r.link_centres_m {
            let _ = write!(line, ",{px},{py}");
        }
        writeln!(w, "{line}").map_err(RowError::Io)
    })
    .map_err(|e| match e {
        RowError::Io(e) => fail(&e),
        RowError::Run(e) => CliError::run(format!("trajectory: {e}")),
    })?;
    w.flush().map_err(|e| fail(&e))?;
    drop(w);
    replacement.commit()
}

/// `--trajectory`'s sampling and bound.
#[derive(Clone, Copy, Debug)]
pub struct TrajectoryOptions {
    /// Rows at this rate (Hz) instead of one a step.
    pub sample_hz: Option<f64>,
    /// The most rows written.
    pub max_rows: u64,
}

/// A failure while writing the trajectory's rows.
enum RowError {
    Io(std::io::Error),
    Run(MetricsError),
}

impl From<MetricsError> for RowError {
    fn from(e: MetricsError) -> Self {
        RowError::Run(e)
    }
}
