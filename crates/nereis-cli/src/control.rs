//! `nereis simulate` of a scenario with `[control]`: the closed loop (issue 16) until the
//! controller is done (the last waypoint reached) or `control.max_time_s`.

use std::io::{BufWriter, Write};
use std::path::Path;

use nereis::control::{
    ClosedLoop, ControlError, Controller, GaitCommand, HeadingController, HeadingGains, Plant,
    RunLimits, RunSummary, Sensed, Sensor, TurnMap, TurnProbe, TurnSense, WaypointFollower,
    run as run_loop,
};
use nereis::dynamics::{Environment, InitialVelocity, QuasiStatic, Simulation};
use nereis::gaits::{
    CommandedGait, Cpg, GaitKind, GaitParams, ShapeSource, ShapeTrajectory, WaveCommand,
};
use nereis::metrics::{
    ControlKind, ControlSpec, GaitName, ModelKind, Scenario, StartVelocity, TurnSenseName,
};
use nereis::nalgebra::Vector2;

use crate::CliError;

/// One row of `--trajectory` per control tick.
struct Row {
    time_s: f64,
    com: Vector2<f64>,
    heading_rad: f64,
    body_axis_rad: f64,
    joint_angles_rad: Vec<f64>,
}

/// The closed-loop run's result.
struct Report {
    summary: RunSummary,
    reached_at: Vec<f64>,
    waypoints: usize,
    rows: Vec<Row>,
}

/// Runs the closed loop of `scenario` (which has a `[control]` section).
pub fn run(
    path: &Path,
    scenario: &Scenario,
    json: bool,
    trajectory: Option<&Path>,
    trajectory_options: &crate::simulate::TrajectoryOptions,
    verify: bool,
) -> Result<(), CliError> {
    let user = |m: String| CliError::user(format!("{}: {m}", path.display()));
    let failed =
        |m: String| CliError::run(format!("{}: the closed loop failed: {m}", path.display()));
    if verify {
        return Err(user(
            "--verify compares steady-state cycles; a [control] run has none (drop --verify)"
                .into(),
        ));
    }
    if trajectory_options.sample_hz.is_some() {
        return Err(user(
            "--sample-hz: a [control] run's trajectory has one row per control tick \
             (control.rate_hz); drop --sample-hz"
                .into(),
        ));
    }
    let control = scenario
        .control
        .as_ref()
        .ok_or_else(|| user("no [control] section".into()))?;
    scenario.validate().map_err(|e| user(e.to_string()))?;
    if scenario.gait.ramp_s.is_some() {
        return Err(user(
            "gait.ramp_s: not supported with [control] (commands are blended in; start with \
             [gait.cpg] start_steady = false for a smooth start of the CPG)"
                .into(),
        ));
    }
    let report = match scenario.gait.kind {
        GaitName::Table => {
            return Err(user(
                "gait.kind = \"table\" cannot be steered: the controller commands the turning \
                 gait (6); use forward, turning, serpenoid or cpg"
                    .into(),
            ));
        }
        GaitName::Rotation | GaitName::Parking => {
            return Err(user(format!(
                "gait.kind = \"{}\" cannot be steered: the controller commands the turning gait \
                 (6); use forward, turning, serpenoid or cpg",
                scenario.gait.kind
            )));
        }
        GaitName::Cpg => {
            let (kind, params, links) = paper(scenario).map_err(user)?;
            let cmd = WaveCommand::paper(kind, links, params).map_err(|e| user(e.to_string()))?;
            let mut cpg =
                Cpg::new(cmd, scenario.gait.cpg.params()).map_err(|e| user(e.to_string()))?;
            if scenario.gait.cpg.start_steady {
                cpg = cpg.at_steady_state();
            }
            let map = turn_map(scenario, control, params).map_err(failed)?;
            check_sense(&map, control).map_err(user)?;
            drive_source(scenario, control, cpg, params, map).map_err(failed)?
        }
        _ => {
            let (kind, params, links) = paper(scenario).map_err(user)?;
            let gait =
                CommandedGait::paper(kind, links, params).map_err(|e| user(e.to_string()))?;
            let map = turn_map(scenario, control, params).map_err(failed)?;
            check_sense(&map, control).map_err(user)?;
            drive_source(scenario, control, gait, params, map).map_err(failed)?
        }
    };
    if let Some(out) = trajectory {
        let max_rows = trajectory_options.max_rows;
        if report.rows.len() as u64 > max_rows {
            return Err(CliError::user(format!(
                "--trajectory {}: the trajectory would have {} rows (one a control tick), more \
                 than --max-rows {max_rows}; nothing was written (raise --max-rows)",
                out.display(),
                report.rows.len()
            )));
        }
        write_rows(&report.rows, out, path)?;
    }
    let s = &report.summary;
    if json {
        let value = serde_json::json!({
            "reached": s.reached,
            "time_s": s.time_s,
            "path_length_m": s.path_length_m,
            "final_position_m": [s.final_position_m.x, s.final_position_m.y],
            "ticks": s.ticks,
            "control": control.kind,
            "waypoints": report.waypoints,
            "waypoints_reached": report.reached_at.len(),
            "reached_at_s": report.reached_at,
            "final_heading_deg": report.rows.last().map(|r| r.heading_rad.to_degrees()),
        });
        outln!("{value}")?;
    } else {
        outln!("{}: closed loop ({:?})", path.display(), control.kind)?;
        outln!("reached            {}", s.reached)?;
        outln!("time               {:.3} s", s.time_s)?;
        outln!("path length        {:.4} m", s.path_length_m)?;
        outln!(
            "final position     ({:.4}, {:.4}) m",
            s.final_position_m.x,
            s.final_position_m.y
        )?;
        if let Some(r) = report.rows.last() {
            outln!("final heading      {:.2} deg", r.heading_rad.to_degrees())?;
        }
        if control.kind == ControlKind::Waypoints {
            let times: Vec<String> = report
                .reached_at
                .iter()
                .map(|t| format!("{t:.2}"))
                .collect();
            outln!(
                "waypoints reached  {} of {} (at [{}] s)",
                report.reached_at.len(),
                report.waypoints,
                times.join(", ")
            )?;
        }
    }
    Ok(())
}

/// The gait's paper kind (forward or turning), parameters and link count.
fn paper(scenario: &Scenario) -> Result<(GaitKind, GaitParams, usize), String> {
    let links = scenario.robot.link_count();
    let g = scenario.gait.gait(links).map_err(|e| e.to_string())?;
    Ok((g.kind(), g.params(), links))
}

fn drive_source<S: ShapeSource + Send + 'static>(
    scenario: &Scenario,
    control: &ControlSpec,
    source: S,
    base: GaitParams,
    map: TurnMap,
) -> Result<Report, String> {
    let links = scenario.robot.link_count();
    let scale = source.time_scale().unwrap_or(1.0);
    let mut plant = boxed_plant(scenario, source)?;
    drive(&mut *plant, control, base, map, links, scale)
}

/// An error of the turn map's probe: the model's message.
struct ProbeError(String);

impl From<ControlError> for ProbeError {
    fn from(e: ControlError) -> Self {
        Self(e.to_string())
    }
}

/// The turn map of `scenario`'s robot, substrate and base gait `base` (the library's probe,
/// `TurnMap::probe`, on the scenario's own model, psi up to `control.max_offset_deg`).
fn turn_map(
    scenario: &Scenario,
    control: &ControlSpec,
    base: GaitParams,
) -> Result<TurnMap, String> {
    let links = scenario.robot.link_count();
    let probe = TurnProbe {
        max_offset_rad: control.max_offset_deg.to_radians(),
        ..TurnProbe::default()
    };
    TurnMap::probe(
        |c: GaitCommand| {
            let gait = CommandedGait::paper(c.kind, links, c.params)
                .map_err(|e| ProbeError(e.to_string()))?;
            boxed_plant(scenario, gait).map_err(ProbeError)
        },
        base,
        &probe,
    )
    .map_err(|ProbeError(e)| format!("measuring the turn map: {e}"))
}

/// Checks a `turn_sense` the file gives against the measured `map` (`TurnMap::check_sense`).
fn check_sense(map: &TurnMap, control: &ControlSpec) -> Result<(), String> {
    let Some(given) = control.turn_sense else {
        return Ok(());
    };
    let (sense, name) = match given {
        TurnSenseName::Clockwise => (TurnSense::PositivePsiTurnsClockwise, "clockwise"),
        TurnSenseName::CounterClockwise => (
            TurnSense::PositivePsiTurnsCounterClockwise,
            "counter-clockwise",
        ),
    };
    map.check_sense(sense).map_err(|e| {
        format!(
            "control.turn_sense = \"{name}\" disagrees with the measured turn map: {e}; drop \
             turn_sense (the map is measured) or check the substrate"
        )
    })
}

/// The heading controller of `control` on the base gait `base`, inverting `map`.
fn heading_controller(
    control: &ControlSpec,
    base: GaitParams,
    map: TurnMap,
) -> Result<HeadingController, String> {
    let gains = HeadingGains {
        kp: control.kp,
        ki: control.ki,
        rate_hz: control.rate_hz,
    };
    let target = control.target_heading_deg.unwrap_or(0.0).to_radians();
    HeadingController::new(gains, map, base, target).map_err(|e| e.to_string())
}

/// The sensor at `control`'s rate: the heading filter spans one gait time scale, with room for
/// a 4x slower gait.
fn sensor(control: &ControlSpec, links: usize, time_scale: f64) -> Result<Sensor, String> {
    let tick = 1.0 / control.rate_hz;
    Sensor::new(links, tick, (4.0 * time_scale).max(tick)).map_err(|e| e.to_string())
}

fn drive<P: Plant + ?Sized>(
    plant: &mut P,
    control: &ControlSpec,
    base: GaitParams,
    map: TurnMap,
    links: usize,
    time_scale: f64,
) -> Result<Report, String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let heading = heading_controller(control, base, map)?;
    let mut sensor = sensor(control, links, time_scale)?;
    let limits = RunLimits {
        max_time_s: control.max_time_s,
    };
    let mut rows = Vec::new();
    let mut record = |s: &Sensed| {
        rows.push(Row {
            time_s: s.time_s,
            com: s.com_m,
            heading_rad: s.heading_rad,
            body_axis_rad: s.body_axis_rad,
            joint_angles_rad: s.joint_angles_rad.clone(),
        })
    };
    let (summary, reached_at, waypoints) = match control.kind {
        ControlKind::Heading => {
            let mut c = heading;
            let summary = loop_with(plant, &mut c, &mut sensor, limits, &mut record)?;
            (summary, Vec::new(), 0)
        }
        ControlKind::Waypoints => {
            let points = control
                .waypoints
                .iter()
                .map(|[x, y]| Vector2::new(*x, *y))
                .collect();
            let mut c = WaypointFollower::new(heading, points, control.arrival_radius_m)
                .map_err(|e| err(&e))?;
            let summary = loop_with(plant, &mut c, &mut sensor, limits, &mut record)?;
            (summary, c.reached_at().to_vec(), c.waypoints().len())
        }
    };
    Ok(Report {
        summary,
        reached_at,
        waypoints,
        rows,
    })
}

/// The closed loop of a `[control]` scenario, ready to tick.
pub(crate) struct Looping {
    /// The model driven by the online gait.
    pub(crate) plant: Box<dyn Plant + Send>,
    /// The controller and the sensor at the controller's rate.
    pub(crate) lp: ClosedLoop<Box<dyn Controller + Send>, Box<Sensor>>,
    /// The turn map the heading controller inverts.
    pub(crate) map: TurnMap,
}

/// Builds the model, the online gait, the controller and the sensor of `scenario` as `nereis
/// simulate` does (the turn map measured first).
pub(crate) fn looping(scenario: &Scenario) -> Result<Looping, String> {
    looping_with(scenario, None)
}

/// [`looping`] with the turn map measured already (`None`: measure it).
fn looping_with(scenario: &Scenario, map: Option<&TurnMap>) -> Result<Looping, String> {
    let control = scenario
        .control
        .as_ref()
        .ok_or_else(|| "no [control] section".to_string())?;
    let (kind, params, links) = paper(scenario)?;
    let map = match map {
        Some(m) => m.clone(),
        None => {
            let m = turn_map(scenario, control, params)?;
            check_sense(&m, control)?;
            m
        }
    };
    let cmd = WaveCommand::paper(kind, links, params).map_err(|e| e.to_string())?;
    let plant = match scenario.gait.kind {
        GaitName::Cpg => {
            let mut cpg = Cpg::new(cmd, scenario.gait.cpg.params()).map_err(|e| e.to_string())?;
            if scenario.gait.cpg.start_steady {
                cpg = cpg.at_steady_state();
            }
            boxed_plant(scenario, cpg)?
        }
        GaitName::Forward | GaitName::Turning | GaitName::Serpenoid => boxed_plant(
            scenario,
            CommandedGait::paper(kind, links, params).map_err(|e| e.to_string())?,
        )?,
        other => {
            return Err(format!(
                "gait.kind = \"{other}\" cannot be steered: use forward, turning, serpenoid or cpg"
            ));
        }
    };
    let heading = heading_controller(control, params, map.clone())?;
    let controller: Box<dyn Controller + Send> = match control.kind {
        ControlKind::Heading => Box::new(heading),
        ControlKind::Waypoints => Box::new(
            WaypointFollower::new(
                heading,
                control
                    .waypoints
                    .iter()
                    .map(|[x, y]| Vector2::new(*x, *y))
                    .collect(),
                control.arrival_radius_m,
            )
            .map_err(|e| e.to_string())?,
        ),
    };
    let sensor = Box::new(sensor(control, links, plant.time_scale())?);
    let limits = RunLimits {
        max_time_s: control.max_time_s,
    };
    let lp = ClosedLoop::new(&*plant, controller, sensor, limits).map_err(|e| e.to_string())?;
    Ok(Looping { plant, lp, map })
}

fn boxed_plant<S: ShapeSource + Send + 'static>(
    scenario: &Scenario,
    source: S,
) -> Result<Box<dyn Plant + Send>, String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let chain = scenario.robot.chain().map_err(|e| err(&e))?;
    let (laws, _) = scenario.laws().map_err(|e| err(&e))?;
    let env = Environment::per_link(&chain, laws).map_err(|e| err(&e))?;
    let accuracy = scenario.simulation.accuracy().map_err(|e| err(&e))?;
    let pose = scenario.start_pose(&chain, &source).map_err(|e| err(&e))?;
    let velocity = match scenario.start.velocity {
        StartVelocity::Rest => InitialVelocity::Rest,
        StartVelocity::ZeroMomentum => InitialVelocity::ZeroMomentum,
    };
    Ok(match scenario.simulation.model {
        ModelKind::Dynamic => Box::new(
            Simulation::new(chain, env, source, accuracy, pose, velocity).map_err(|e| err(&e))?,
        ),
        ModelKind::QuasiStatic => {
            Box::new(QuasiStatic::new(chain, env, source, accuracy, pose).map_err(|e| err(&e))?)
        }
    })
}

/// The joint angles of `scenario`'s closed loop as a stream source (`nereis stream` of a
/// scenario with `[control]`): at source time `t` the loop has ticked up to `t` (the model and
/// the controller run as `nereis simulate` runs them) and the angles are the online gait's at
/// `t`, under the commands of the ticks so far. After the controller is done (the last waypoint
/// reached) or `control.max_time_s`, the gait keeps its last command. A time before the last
/// one (the stream checks every frame before it starts) starts the loop afresh.
pub(crate) fn stream_source(
    scenario: &Scenario,
) -> Result<impl FnMut(f64, &mut [f64]) -> Result<(), String> + Send + use<>, String> {
    scenario.validate().map_err(|e| e.to_string())?;
    let scenario = scenario.clone();
    let mut state = looping(&scenario)?;
    // Measured once: a restart reuses it.
    let map = state.map.clone();
    let mut last_t = f64::NEG_INFINITY;
    Ok(move |t: f64, out: &mut [f64]| {
        if t < last_t {
            state = looping_with(&scenario, Some(&map))?;
        }
        last_t = t;
        let failed =
            |e: &dyn std::fmt::Display| format!("the closed loop failed at t = {t} s: {e}");
        while !state.lp.finished() && state.plant.time() <= t {
            state
                .lp
                .tick(&mut *state.plant, |_| {})
                .map_err(|e| failed(&e))?;
        }
        if state.lp.finished() && state.plant.time() < t {
            // The robot goes on under the last command; the source's state (a CPG's) follows.
            state.plant.advance_to(t).map_err(|e| failed(&e))?;
            state.plant.sync_source().map_err(|e| failed(&e))?;
        }
        state.plant.source_angles(t, out).map_err(|e| e.to_string())
    })
}

/// A frame source: the joint angles (rad) at a source time (s).
pub(crate) type FrameSource = Box<dyn FnMut(f64, &mut [f64]) -> Result<(), String> + Send>;

/// What `nereis stream` and the console's stream send for `scenario`: with `[control]` its
/// closed loop ([`stream_source`]); a `kind = "cpg"` gait without it the pattern generator
/// itself (its own transient unless `start_steady`, stepped to each frame's time; a time
/// before the last one starts it afresh); any other gait its trajectory
/// ([`GaitSpec::trajectory`](nereis::metrics::GaitSpec::trajectory): the paper's kinds,
/// serpenoid and table, `ramp_s` included).
pub(crate) fn frame_source(scenario: &Scenario) -> Result<FrameSource, String> {
    if scenario.control.is_some() {
        return Ok(Box::new(stream_source(scenario)?));
    }
    scenario.validate().map_err(|e| e.to_string())?;
    if scenario.gait.kind == GaitName::Cpg {
        let (kind, params, links) = paper(scenario)?;
        let spec = scenario.gait.cpg;
        let build = move || -> Result<Cpg, String> {
            let cmd = WaveCommand::paper(kind, links, params).map_err(|e| e.to_string())?;
            let cpg = Cpg::new(cmd, spec.params()).map_err(|e| e.to_string())?;
            Ok(if spec.start_steady {
                cpg.at_steady_state()
            } else {
                cpg
            })
        };
        let mut cpg = build()?;
        let mut last_t = f64::NEG_INFINITY;
        return Ok(Box::new(move |t: f64, out: &mut [f64]| {
            if t < last_t {
                cpg = build()?;
            }
            last_t = t;
            cpg.advance_to(t).map_err(|e| e.to_string())?;
            cpg.angles(t, out).map_err(|e| e.to_string())
        }));
    }
    let gait = scenario
        .gait
        .trajectory(scenario.robot.link_count())
        .map_err(|e| e.to_string())?;
    Ok(Box::new(move |t: f64, out: &mut [f64]| {
        gait.angles(t, out).map_err(|e| e.to_string())
    }))
}

fn loop_with<P: Plant + ?Sized, C: Controller>(
    plant: &mut P,
    controller: &mut C,
    sensor: &mut Sensor,
    limits: RunLimits,
    record: &mut impl FnMut(&Sensed),
) -> Result<RunSummary, String> {
    run_loop(plant, controller, sensor, limits, record).map_err(|e| e.to_string())
}

/// Writes the `--trajectory` rows into a temporary file renamed onto `out` when complete.
fn write_rows(rows: &[Row], out: &Path, scenario_path: &Path) -> Result<(), CliError> {
    let fail = |e: std::io::Error| CliError::run(format!("{}: {e}", out.display()));
    let mut replacement = crate::files::Replacement::create(
        "--trajectory",
        out,
        &[("the scenario file", scenario_path)],
    )?;
    let mut w = BufWriter::new(replacement.file());
    let mut header = String::from("time_s,com_x_m,com_y_m,heading_deg,body_axis_deg");
    for j in 1..=rows.first().map_or(0, |r| r.joint_angles_rad.len()) {
        header.push_str(&format!(",phi{j}_rad"));
    }
    writeln!(w, "{header}").map_err(fail)?;
    for r in rows {
        write!(
            w,
            "{},{},{},{},{}",
            r.time_s,
            r.com.x,
            r.com.y,
            r.heading_rad.to_degrees(),
            r.body_axis_rad.to_degrees()
        )
        .map_err(fail)?;
        for phi in &r.joint_angles_rad {
            write!(w, ",{phi}").map_err(fail)?;
        }
        writeln!(w).map_err(fail)?;
    }
    w.flush().map_err(fail)?;
    drop(w);
    replacement.commit()
}
