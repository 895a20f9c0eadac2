//! Sensing, the turn sense of +psi, the heading controller and the waypoint follower.
//!
//! The fine-sand runs use the dynamic model at its default accuracy (fixed steps from the laws,
//! 6400 per cycle: the setting whose strides are within 0.5 % of converged for this robot and
//! gait, `chain-dynamics`' convergence test), with no coarsening: they take about 4 s each in a
//! debug build (measured: 7.8 s for the two). The viscous variants use the quasi-static model
//! (32 steps per cycle) and take well under a second.

use std::f64::consts::PI;

use approx::assert_relative_eq;
use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, QuasiStatic, Simulation};
use gaits::{CommandedGait, GaitKind, GaitParams, one_wavelength_phase_lag};
use lie_se2::Pose;
use nalgebra::Vector2;
use nereis_control::*;
use resistive_friction::{ContactLaw, Preset};

fn base(a_deg: f64) -> GaitParams {
    GaitParams {
        amplitude_rad: a_deg.to_radians(),
        frequency_hz: 1.0,
        phase_lag_rad: one_wavelength_phase_lag(11),
        offset_rad: 0.0,
    }
}

fn sand(chain: &Chain) -> Environment {
    Environment::uniform(chain, Preset::FineSandSingleBladeTransverse.contact_law()).unwrap()
}

fn viscous(chain: &Chain, c_t: f64, c_n: f64) -> Environment {
    Environment::uniform(chain, ContactLaw::viscous(c_t, c_n).unwrap()).unwrap()
}

fn gait(kind: GaitKind, p: GaitParams) -> CommandedGait {
    CommandedGait::paper(kind, 11, p).unwrap()
}

/// The measured turn map of the 11-link robot at A 30 deg, f 1 Hz on fine sand (dynamic model,
/// default accuracy), probed once.
fn sand_map() -> TurnMap {
    static MAP: std::sync::OnceLock<TurnMap> = std::sync::OnceLock::new();
    MAP.get_or_init(|| {
        TurnMap::probe(
            |c| -> Result<_, ControlError> {
                let chain = Chain::prototype_11_link();
                let env = sand(&chain);
                let gait = CommandedGait::paper(c.kind, 11, c.params)?;
                Ok(Box::new(Simulation::new(
                    chain,
                    env,
                    gait,
                    Accuracy::default(),
                    Pose::identity(),
                    InitialVelocity::Rest,
                )?))
            },
            base(30.0),
            &TurnProbe::default(),
        )
        .unwrap()
    })
    .clone()
}

/// The same under viscous friction with `c_T / c_N = 4` (quasi-static model).
fn viscous_map() -> TurnMap {
    TurnMap::probe(
        |c| -> Result<_, ControlError> {
            let chain = Chain::prototype_11_link();
            let env = viscous(&chain, 0.88, 0.22);
            let gait = CommandedGait::paper(c.kind, 11, c.params)?;
            Ok(Box::new(QuasiStatic::new(
                chain,
                env,
                gait,
                Accuracy::default(),
                Pose::identity(),
            )?))
        },
        base(30.0),
        &TurnProbe::default(),
    )
    .unwrap()
}

/// Heading change over cycles 1..3 (rad) of gait `kind` at psi = +10 deg.
fn turn_over_two_cycles<P: Plant>(plant: &mut P, sensor: &mut Sensor) -> f64 {
    let mut at = |t: f64, plant: &mut P| {
        plant.advance_to(t).unwrap();
        // The mean axis over one cycle, sampled at 50 Hz.
        let mut sum = 0.0;
        for k in 0..50 {
            plant.advance_to(t + k as f64 / 50.0).unwrap();
            sum += sensor.read(&*plant, 1.0).unwrap().body_axis_rad;
        }
        sum / 50.0
    };
    let h1 = at(1.0, plant);
    let h3 = at(3.0, plant);
    h3 - h1
}

#[test]
fn which_way_positive_psi_turns() {
    let chain = Chain::prototype_11_link();
    let psi = GaitParams {
        offset_rad: 10f64.to_radians(),
        ..base(30.0)
    };
    let mut sensor = Sensor::new(11, 0.02, 1.0).unwrap();
    // Polychaete-like viscous at the paper's largest differential (c_T / c_N = 4):
    // counter-clockwise.
    let mut qs = QuasiStatic::new(
        chain.clone(),
        viscous(&chain, 0.88, 0.22),
        gait(GaitKind::Turning, psi),
        Accuracy::default(),
        Pose::identity(),
    )
    .unwrap();
    let d = turn_over_two_cycles(&mut qs, &mut sensor);
    eprintln!(
        "viscous c_T/c_N = 4, turning psi +10 deg: {} deg per cycle",
        d.to_degrees() / 2.0
    );
    assert!(d > 1e-3, "viscous polychaete-like: {d}");
    // Eel-like viscous (c_T / c_N = 1/2): clockwise.
    let mut sensor = Sensor::new(11, 0.02, 1.0).unwrap();
    let mut qs = QuasiStatic::new(
        chain.clone(),
        viscous(&chain, 0.22, 0.44),
        gait(GaitKind::Turning, psi),
        Accuracy::default(),
        Pose::identity(),
    )
    .unwrap();
    let d = turn_over_two_cycles(&mut qs, &mut sensor);
    eprintln!(
        "viscous c_T/c_N = 1/2, turning psi +10 deg: {} deg per cycle",
        d.to_degrees() / 2.0
    );
    assert!(d < -1e-3, "viscous eel-like: {d}");
    // Fine sand, dynamic model: clockwise; the issue measured -7.4 deg per cycle.
    let mut sensor = Sensor::new(11, 0.02, 1.0).unwrap();
    let mut sim = Simulation::new(
        chain.clone(),
        sand(&chain),
        gait(GaitKind::Turning, psi),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let d = turn_over_two_cycles(&mut sim, &mut sensor);
    eprintln!(
        "fine sand, turning psi +10 deg: {} deg per cycle",
        d.to_degrees() / 2.0
    );
    assert!(d < -1e-3, "fine sand turning: {d}");
    // In-place rotation on fine sand, psi +10 deg: counter-clockwise.
    let mut sensor = Sensor::new(11, 0.02, 1.0).unwrap();
    let mut sim = Simulation::new(
        chain.clone(),
        sand(&chain),
        gait(GaitKind::InPlaceRotation, psi),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let d = turn_over_two_cycles(&mut sim, &mut sensor);
    eprintln!(
        "fine sand, rotation psi +10 deg: {} deg per cycle",
        d.to_degrees() / 2.0
    );
    assert!(d > 1e-3, "fine sand rotation: {d}");
}

#[test]
fn the_sensed_state_matches_independent_readings() {
    let chain = Chain::prototype_11_link();
    let start = Pose::new(0.3, -0.2, 0.7);
    let mut qs = QuasiStatic::new(
        chain.clone(),
        viscous(&chain, 0.88, 0.22),
        gait(GaitKind::Forward, base(30.0)),
        Accuracy::default(),
        start,
    )
    .unwrap();
    let mut sensor = Sensor::new(11, 0.02, 2.0).unwrap();
    let mut t = 0.0;
    let mut axes = Vec::new();
    while t < 3.0 - 1e-9 {
        let s = sensor.read(&qs, 1.0).unwrap();
        axes.push(s.body_axis_rad);
        t += 0.02;
        qs.advance_to(t).unwrap();
    }
    let s = sensor.read(&qs, 1.0).unwrap().clone();
    assert!(s.heading_settled);
    // The filtered heading is the mean of the last 50 instantaneous axes.
    axes.push(s.body_axis_rad);
    let mean: f64 = axes[axes.len() - 50..].iter().sum::<f64>() / 50.0;
    assert_relative_eq!(s.heading_rad, mean, epsilon = 1e-12);
    // The forward gait keeps its mean axis: the start heading, 0.7 rad (the chain starts with
    // the central link at 0.7 rad; the mean axis differs from it by the axis of the initial
    // shape), and the filter removes the wave's oscillation of the instantaneous axis.
    let spread = axes[axes.len() - 50..]
        .iter()
        .fold(0.0f64, |m, a| m.max((a - mean).abs()));
    assert!(spread > 0.05, "the instantaneous axis oscillates: {spread}");
    // Body axis from the link poses: the angle of sum L_i t_i, recomputed here.
    let (mut x, mut y) = (0.0, 0.0);
    for p in &s.link_poses {
        x += 0.035 * p.theta().cos();
        y += 0.035 * p.theta().sin();
    }
    assert_relative_eq!(
        crate::wrap(s.body_axis_rad - y.atan2(x)),
        0.0,
        epsilon = 1e-12
    );
    // Centre-of-mass velocity against the centre of mass's finite difference.
    let c0 = qs.centre_of_mass();
    let h = qs.nominal_step();
    qs.step().unwrap();
    let c1 = qs.centre_of_mass();
    let s1 = sensor.read(&qs, 1.0).unwrap();
    let fd = (c1 - c0) / h;
    let mean_v = (s.com_velocity_m_per_s + s1.com_velocity_m_per_s) * 0.5;
    assert!(
        (fd - mean_v).norm() <= 1e-3 * fd.norm().max(1e-3),
        "{fd:?} vs {mean_v:?}"
    );
    assert_eq!(s.joint_angles_rad.len(), 10);
    assert_eq!(s.link_forces_n.len(), 11);
}

fn hold_heading<P: Plant>(
    plant: &mut P,
    map: TurnMap,
    target_deg: f64,
    settle_s: f64,
    end_s: f64,
) -> f64 {
    let target = target_deg.to_radians();
    let mut ctl = HeadingController::new(HeadingGains::default(), map, base(30.0), target).unwrap();
    let mut sensor = Sensor::new(11, 0.02, 2.0).unwrap();
    let mut worst = 0.0f64;
    run(
        plant,
        &mut ctl,
        &mut sensor,
        RunLimits { max_time_s: end_s },
        |s| {
            if s.time_s >= settle_s {
                worst = worst.max((s.heading_rad - target).abs());
            }
        },
    )
    .unwrap();
    worst.to_degrees()
}

#[test]
fn the_heading_controller_holds_a_heading_under_viscous_friction() {
    let chain = Chain::prototype_11_link();
    for target in [40.0, -60.0] {
        let mut qs = QuasiStatic::new(
            chain.clone(),
            viscous(&chain, 0.88, 0.22),
            gait(GaitKind::Forward, base(30.0)),
            Accuracy::default(),
            Pose::identity(),
        )
        .unwrap();
        let worst = hold_heading(&mut qs, viscous_map(), target, 20.0, 40.0);
        eprintln!("viscous, target {target} deg: worst error after 20 s {worst} deg");
        assert!(worst < 2.0, "target {target}: {worst} deg");
    }
}

/// Fine sand, dynamic model: the heading is held within 2 deg after settling (20 s); measured
/// worst error 1.68 deg over 20-40 s.
#[test]
fn the_heading_controller_holds_a_heading_on_fine_sand() {
    let chain = Chain::prototype_11_link();
    let mut sim = Simulation::new(
        chain.clone(),
        sand(&chain),
        gait(GaitKind::Forward, base(30.0)),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let worst = hold_heading(&mut sim, sand_map(), 40.0, 20.0, 40.0);
    eprintln!("fine sand: worst error after 20 s {worst} deg");
    assert!(worst < 2.0, "{worst} deg");
}

fn square() -> Vec<Vector2<f64>> {
    vec![
        Vector2::new(0.5, 0.0),
        Vector2::new(0.5, 0.5),
        Vector2::new(0.0, 0.5),
        Vector2::new(0.0, 0.0),
    ]
}

fn follow<P: Plant>(
    plant: &mut P,
    map: TurnMap,
    max_time_s: f64,
) -> (RunSummary, WaypointFollower) {
    let heading = HeadingController::new(HeadingGains::default(), map, base(30.0), 0.0).unwrap();
    let mut wp = WaypointFollower::new(heading, square(), 0.05).unwrap();
    let mut sensor = Sensor::new(11, 0.02, 2.0).unwrap();
    let out = run(
        plant,
        &mut wp,
        &mut sensor,
        RunLimits { max_time_s },
        |_| {},
    )
    .unwrap();
    (out, wp)
}

#[test]
fn the_waypoint_follower_goes_round_a_square_under_viscous_friction() {
    let chain = Chain::prototype_11_link();
    // The start pose puts the chain's centre of mass near the origin, facing +x.
    let mut qs = QuasiStatic::new(
        chain.clone(),
        viscous(&chain, 0.88, 0.22),
        gait(GaitKind::Forward, base(30.0)),
        Accuracy::default(),
        Pose::identity(),
    )
    .unwrap();
    let (out, wp) = follow(&mut qs, viscous_map(), 200.0);
    eprintln!("viscous square: {out:?}, reached at {:?}", wp.reached_at());
    assert!(out.reached, "{out:?}");
    assert_eq!(wp.reached_at().len(), 4);
    assert!((out.final_position_m - Vector2::new(0.0, 0.0)).norm() <= 0.05);
    // The path is at least the square's perimeter less the arrival radii.
    assert!(
        out.path_length_m >= 2.0 - 8.0 * 0.05,
        "{}",
        out.path_length_m
    );
}

/// Fine sand, dynamic model: all four waypoints of the 0.5 m square (measured: reached at 9.7,
/// 22.7, 33.3 and 43.9 s).
#[test]
fn the_waypoint_follower_goes_round_a_square_on_fine_sand() {
    let chain = Chain::prototype_11_link();
    let mut sim = Simulation::new(
        chain.clone(),
        sand(&chain),
        gait(GaitKind::Forward, base(30.0)),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let (out, wp) = follow(&mut sim, sand_map(), 400.0);
    eprintln!(
        "fine sand square: {out:?}, reached at {:?}",
        wp.reached_at()
    );
    assert!(out.reached, "{out:?}");
    assert_eq!(wp.reached_at().len(), 4);
}

#[test]
fn bad_settings_are_typed_errors() {
    let bad = HeadingGains {
        kp: -1.0,
        ..HeadingGains::default()
    };
    let map = TurnMap::linear(TurnSense::default(), 0.1, 15f64.to_radians()).unwrap();
    let e = HeadingController::new(bad, map.clone(), base(30.0), 0.0).unwrap_err();
    assert!(e.to_string().contains("kp"), "{e}");
    let e = TurnMap::linear(TurnSense::default(), 0.1, PI).unwrap_err();
    assert!(e.to_string().contains("max_offset_rad"), "{e}");
    let probe = TurnProbe {
        samples_per_side: 0,
        ..TurnProbe::default()
    };
    let e = TurnMap::probe(
        |_| -> Result<Box<QuasiStatic<CommandedGait>>, ControlError> { unreachable!() },
        base(30.0),
        &probe,
    )
    .unwrap_err();
    assert!(e.to_string().contains("samples_per_side"), "{e}");
    // A map that turns one way only cannot steer.
    assert!(matches!(
        TurnMap::from_table(vec![-0.1, 0.1], vec![0.01, 0.02]),
        Err(ControlError::InvalidTurnMap { .. })
    ));
    assert!(matches!(
        TurnMap::from_table(vec![0.1, -0.1], vec![0.01, -0.02]),
        Err(ControlError::InvalidTurnMap { .. })
    ));
    let h = HeadingController::new(HeadingGains::default(), map, base(30.0), 0.0).unwrap();
    assert!(matches!(
        WaypointFollower::new(h.clone(), vec![], 0.05),
        Err(ControlError::InvalidWaypoints { .. })
    ));
    assert!(WaypointFollower::new(h, square(), 0.0).is_err());
    assert!(Sensor::new(11, 0.0, 1.0).is_err());
}

#[test]
fn the_pi_output_is_clamped_and_does_not_wind_up() {
    let max = 15f64.to_radians();
    let gains = HeadingGains {
        kp: 1.0,
        ki: 0.5,
        rate_hz: 50.0,
    };
    // A clockwise map reaching 0.2 rad per cycle at |psi| = 15 deg (f = 1 Hz: 0.2 rad/s).
    let map = TurnMap::linear(TurnSense::PositivePsiTurnsClockwise, 0.2, max).unwrap();
    let mut c = HeadingController::new(gains, map, base(30.0), 1.0).unwrap();
    // A large error for 100 s: the rate is clamped at the map's 0.2 rad/s, psi at -15 deg
    // (clockwise sense: a counter-clockwise turn needs -psi), the integral stays bounded by
    // what the clamp allows.
    for k in 0..5000 {
        let psi = c.step(k as f64 * 0.02, 0.0);
        assert!(psi.abs() <= max + 1e-15);
    }
    assert_relative_eq!(c.psi_rad(), -max, epsilon = 1e-15);
    assert_relative_eq!(c.rate_rad_per_s(), 0.2, epsilon = 1e-15);
    assert!(c.integral().abs() <= 0.02 + (0.2 / 0.5), "{}", c.integral());
    // The error changes sign: psi leaves the clamp at once (no wound-up integral to unwind).
    let psi = c.step(100.02, 1.2);
    assert!(psi > -max, "{psi}");
}

/// The controller inverts a reversing map on its two branches, with hysteresis: a table shaped
/// like fine sand's (weakly counter-clockwise for small +psi, strongly clockwise beyond).
#[test]
fn a_reversing_map_is_inverted_on_its_outer_branches() {
    let d = |x: f64| x.to_radians();
    let psi: Vec<f64> = [-15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0].map(d).to_vec();
    let turn: Vec<f64> = [26.0, 7.0, -1.0, 0.0, 1.0, -7.0, -26.0].map(d).to_vec();
    let map = TurnMap::from_table(psi, turn).unwrap();
    assert!(map.reverses());
    assert_eq!(map.sense(), TurnSense::PositivePsiTurnsClockwise);
    let gains = HeadingGains {
        kp: 1.0,
        ki: 0.0,
        rate_hz: 50.0,
    };
    let mut c = HeadingController::new(gains, map.clone(), base(30.0), 0.0).unwrap();
    // Heading 0.1 rad below the target: a counter-clockwise rate of 0.1 rad/s (5.73 deg per
    // cycle), found on the branch from -15 deg (never on the weak one near 0).
    let psi = c.step(0.0, -0.1);
    assert!(psi < d(-5.0), "{}", psi.to_degrees());
    assert_relative_eq!(map.turn_at(psi), 0.1, epsilon = 1e-12);
    // A small clockwise need (0.5 deg per cycle) stays on that branch, which reaches it.
    let psi = c.step(0.02, d(0.5));
    assert!(psi < d(-5.0) && psi > d(-10.0), "{}", psi.to_degrees());
    assert_relative_eq!(map.turn_at(psi), d(-0.5), epsilon = 1e-12);
    // A larger clockwise need leaves it for the branch from +15 deg.
    let psi = c.step(0.04, d(3.0));
    assert!(psi > d(5.0), "{}", psi.to_degrees());
    assert_relative_eq!(map.turn_at(psi), d(-3.0), epsilon = 1e-12);
    // A map that folds back towards its ends (a 5-link robot under viscous friction turns most
    // at 7.5 deg): the branches stop at the extremes, and the rate is clamped to them.
    let psi: Vec<f64> = [-10.0, -7.5, 0.0, 7.5, 10.0].map(d).to_vec();
    let turn: Vec<f64> = [0.53, 0.64, 0.0, -0.64, -0.53].map(d).to_vec();
    let map = TurnMap::from_table(psi, turn).unwrap();
    assert_eq!(map.branch_offsets(false), (d(-7.5), d(7.5)));
    assert_eq!(map.branch_offsets(true), (d(-7.5), d(7.5)));
    assert_eq!(map.turn_range(), (d(-0.64), d(0.64)));
    // +psi turns clockwise here: a counter-clockwise claim is refused, naming the extremes.
    assert!(
        map.check_sense(TurnSense::PositivePsiTurnsClockwise)
            .is_ok()
    );
    let e = map
        .check_sense(TurnSense::PositivePsiTurnsCounterClockwise)
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("(+0.640 deg per cycle) is at psi -7.50 deg"),
        "{e}"
    );
    let mut c = HeadingController::new(gains, map, base(30.0), 0.0).unwrap();
    assert_relative_eq!(c.step(0.0, -1.0), d(-7.5), epsilon = 1e-15);
    assert_relative_eq!(c.step(0.02, 1.0), d(7.5), epsilon = 1e-15);
}

/// The start-pose helper puts the sensed heading (the Sensor's body axis, computed from the link
/// poses) on the asked angle at `t = 0`, for either model, and it is the pose a scenario's closed
/// loop starts from; `Pose::identity()` leaves the start shape's body axis off `+x`.
#[test]
fn the_start_pose_helper_puts_the_sensed_heading_on_the_asked_angle() {
    let chain = Chain::prototype_11_link();
    let g = gait(GaitKind::Forward, base(30.0));
    let mut sensor = Sensor::new(11, 0.02, 1.0).unwrap();
    let identity = Simulation::new(
        chain.clone(),
        sand(&chain),
        g.clone(),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let off = sensor.read(&identity, 1.0).unwrap().body_axis_rad;
    eprintln!("Pose::identity(): sensed heading {} deg", off.to_degrees());
    assert!(off.abs() > 0.5, "{off}");
    for heading in [0.0, 0.3, -2.0] {
        let pose = chain.body_axis_start(&g, 0.1, -0.2, heading).unwrap();
        let sim = Simulation::new(
            chain.clone(),
            sand(&chain),
            g.clone(),
            Accuracy::default(),
            pose,
            InitialVelocity::Rest,
        )
        .unwrap();
        let mut sensor = Sensor::new(11, 0.02, 1.0).unwrap();
        let s = sensor.read(&sim, 1.0).unwrap();
        assert_relative_eq!(wrap(s.body_axis_rad - heading), 0.0, epsilon = 1e-12);
        assert_relative_eq!(s.heading_rad, s.body_axis_rad, epsilon = 1e-15);
        let centre = s.link_poses[chain.central_link()].translation();
        assert_relative_eq!(centre.x, 0.1, epsilon = 1e-15);
        assert_relative_eq!(centre.y, -0.2, epsilon = 1e-15);
        let qs = QuasiStatic::new(
            chain.clone(),
            viscous(&chain, 0.88, 0.22),
            g.clone(),
            Accuracy::default(),
            pose,
        )
        .unwrap();
        let mut sensor = Sensor::new(11, 0.02, 1.0).unwrap();
        let b = sensor.read(&qs, 1.0).unwrap().body_axis_rad;
        assert_relative_eq!(wrap(b - heading), 0.0, epsilon = 1e-12);
    }
}
