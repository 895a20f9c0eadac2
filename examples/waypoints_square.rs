//! Closed-loop waypoint following on fine sand (issue 16): the paper's 11-link robot (forward
//! gait A 30 deg, f 1 Hz, one wavelength, single-blade transverse fine-sand preset, dynamic
//! model at the default accuracy) steered by `nereis::control`'s waypoint follower around a
//! square of four waypoints 0.5 m apart (arrival radius 5 cm; PI heading control at 50 Hz
//! through the turning gait's offset psi, |psi| <= 15 deg, inverting the turn map measured by
//! `TurnMap::probe`: the turn reverses on fine sand).
//!
//! ```text
//! cargo run --release --example waypoints_square
//! ```
//!
//! Writes `out/waypoints_square/path.csv` (per 50 Hz tick: time, centre of mass, filtered
//! heading, commanded psi) and `out/waypoints_square/path.svg` (the centre-of-mass path with the
//! waypoints and the body at the end).

use std::io::Write;
use std::path::Path;

use nereis::control::{
    HeadingController, HeadingGains, RunLimits, Sensor, TurnMap, TurnProbe, WaypointFollower, run,
};
use nereis::dynamics::{Accuracy, Chain, Environment, InitialVelocity, Simulation};
use nereis::friction::Preset;
use nereis::gaits::{CommandedGait, GaitKind, GaitParams, one_wavelength_phase_lag};
use nereis::nalgebra::Vector2;
use nereis::se2::Pose;
use nereis_paper::plot::{BodySnapshot, TrajectoryPath, TrajectorySpec, trajectories};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = Path::new("out").join("waypoints_square");
    std::fs::create_dir_all(&out)?;
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law())?;
    let base = GaitParams {
        amplitude_rad: 30f64.to_radians(),
        frequency_hz: 1.0,
        phase_lag_rad: one_wavelength_phase_lag(11),
        offset_rad: 0.0,
    };
    let gait = CommandedGait::paper(GaitKind::Forward, 11, base)?;
    let mut sim = Simulation::new(
        chain.clone(),
        env.clone(),
        gait,
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )?;
    let waypoints = vec![
        Vector2::new(0.5, 0.0),
        Vector2::new(0.5, 0.5),
        Vector2::new(0.0, 0.5),
        Vector2::new(0.0, 0.0),
    ];
    // The turn map of this robot, substrate and gait: a short open-loop probe (the turn reverses
    // on fine sand; the controller inverts the measured map).
    let map = TurnMap::probe(
        |command| -> Result<_, Box<dyn std::error::Error>> {
            let gait = CommandedGait::paper(command.kind, 11, command.params)?;
            Ok(Box::new(Simulation::new(
                chain.clone(),
                env.clone(),
                gait,
                Accuracy::default(),
                Pose::identity(),
                InitialVelocity::Rest,
            )?))
        },
        base,
        &TurnProbe::default(),
    )?;
    let heading = HeadingController::new(HeadingGains::default(), map, base, 0.0)?;
    let mut follower = WaypointFollower::new(heading, waypoints.clone(), 0.05)?;
    let mut sensor = Sensor::new(11, 0.02, 2.0)?;
    let mut rows = Vec::new();
    let summary = run(
        &mut sim,
        &mut follower,
        &mut sensor,
        RunLimits { max_time_s: 300.0 },
        |s| rows.push((s.time_s, s.com_m, s.heading_rad)),
    )?;
    let mut csv = std::io::BufWriter::new(std::fs::File::create(out.join("path.csv"))?);
    writeln!(csv, "time_s,com_x_m,com_y_m,heading_deg")?;
    for (t, c, h) in &rows {
        writeln!(csv, "{t},{},{},{}", c.x, c.y, h.to_degrees())?;
    }
    csv.flush()?;
    // The body at the end: joint positions from the link poses.
    let mut joints = Vec::new();
    for (i, link) in chain.links().iter().enumerate() {
        let p = sim.link_pose(i).ok_or("link pose")?;
        let (s, c) = p.theta().sin_cos();
        let half = 0.5 * link.length();
        if i == 0 {
            joints.push((p.x() - half * c, p.y() - half * s));
        }
        joints.push((p.x() + half * c, p.y() + half * s));
    }
    let mut square = vec![(0.0, 0.0)];
    square.extend(waypoints.iter().map(|w| (w.x, w.y)));
    trajectories(
        out.join("path.svg"),
        &TrajectorySpec {
            title: format!(
                "waypoints on fine sand: {} of 4 reached in {:.1} s, path {:.2} m",
                follower.reached_at().len(),
                summary.time_s,
                summary.path_length_m
            ),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            paths: vec![
                TrajectoryPath {
                    name: "waypoints (from the start)".into(),
                    points: square,
                },
                TrajectoryPath {
                    name: "centre of mass".into(),
                    points: rows.iter().map(|(_, c, _)| (c.x, c.y)).collect(),
                },
            ],
            snapshots: vec![BodySnapshot {
                joints,
                widths: None,
                label: format!("t = {:.1} s", summary.time_s),
            }],
            ..TrajectorySpec::default()
        },
    )?;
    println!(
        "reached {} (waypoints at {:?} s), time {:.2} s, path {:.3} m, final position ({:.3}, {:.3}) m",
        summary.reached,
        follower.reached_at(),
        summary.time_s,
        summary.path_length_m,
        summary.final_position_m.x,
        summary.final_position_m.y
    );
    println!("wrote {}", out.display());
    Ok(())
}
