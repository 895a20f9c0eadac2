//! The waypoint follower on a kinematic unicycle (an independent plant with a known smallest
//! turning circle): a waypoint inside that circle is reached by breaking off the orbit, and an
//! ordinary approach is untouched (its arrival time is the closed-form straight-line time).

use gaits::GaitParams;
use nalgebra::Vector2;
use nereis_control::{
    Controller, HeadingController, HeadingGains, Sensed, TurnMap, TurnSense, WaypointFollower,
};

/// Forward speed (m/s) and turn rate per rad of psi (1/s): at the default 15 deg clamp the
/// smallest turning radius is `V / (K * 15 deg)` = 0.2 m.
const V: f64 = 0.05;
const K: f64 = V / (0.2 * 0.261_799_387_799_149_4);
const DT: f64 = 0.02;

struct Unicycle {
    p: Vector2<f64>,
    heading: f64,
}

fn sensed(u: &Unicycle, t: f64) -> Sensed {
    Sensed {
        time_s: t,
        heading_rad: u.heading,
        heading_settled: true,
        body_axis_rad: u.heading,
        com_m: u.p,
        com_velocity_m_per_s: V * Vector2::new(u.heading.cos(), u.heading.sin()),
        link_poses: Vec::new(),
        joint_angles_rad: Vec::new(),
        joint_velocities_rad_per_s: Vec::new(),
        joint_torques_nm: Vec::new(),
        link_forces_n: Vec::new(),
    }
}

/// Runs the follower on the unicycle (psi turns it counter-clockwise) for at most `max_s`;
/// returns the arrival times and the number of ticks spent breaking off.
fn follow(waypoints: Vec<Vector2<f64>>, radius: f64, max_s: f64) -> (Vec<f64>, usize) {
    let base = GaitParams {
        amplitude_rad: 0.5,
        frequency_hz: 1.0,
        phase_lag_rad: 0.6,
        offset_rad: 0.0,
    };
    let heading = HeadingController::new(
        HeadingGains::default(),
        // The unicycle's exact map: K psi rad/s, K psi / f per cycle.
        TurnMap::linear(
            TurnSense::PositivePsiTurnsCounterClockwise,
            K * 15f64.to_radians() / base.frequency_hz,
            15f64.to_radians(),
        )
        .unwrap(),
        base,
        0.0,
    )
    .unwrap();
    let mut f = WaypointFollower::new(heading, waypoints, radius).unwrap();
    let mut u = Unicycle {
        p: Vector2::zeros(),
        heading: 0.0,
    };
    let mut escaping = 0;
    let ticks = (max_s / DT).round() as usize;
    for k in 0..=ticks {
        let t = k as f64 * DT;
        let d = f.update(&sensed(&u, t));
        if d.done {
            break;
        }
        escaping += usize::from(f.escaping());
        let psi = d.command.map_or(0.0, |c| c.params.offset_rad);
        // Exact integration over the tick at constant psi (an arc).
        let w = K * psi;
        let h0 = u.heading;
        u.heading += w * DT;
        u.p += if w.abs() > 1e-12 {
            V / w * Vector2::new(u.heading.sin() - h0.sin(), h0.cos() - u.heading.cos())
        } else {
            V * DT * Vector2::new(h0.cos(), h0.sin())
        };
    }
    (f.reached_at().to_vec(), escaping)
}

#[test]
fn a_waypoint_inside_the_turning_circle_is_reached_by_breaking_off_the_orbit() {
    // 0.15 m to the left: 0.05 m from the centre of the 0.2 m left turning circle, so steering
    // at it circles it at 0.15-0.25 m for ever (one orbit is 25 s).
    let (reached, escaping) = follow(vec![Vector2::new(0.0, 0.15)], 0.02, 300.0);
    assert_eq!(reached.len(), 1, "the waypoint was never reached");
    assert!(escaping > 0, "reached without breaking off");
    // One orbit (about 25 s), a straight run to 2 d_max (<= 0.5 m) and back: well under 120 s.
    assert!(reached[0] < 120.0, "reached only at {} s", reached[0]);
}

#[test]
fn an_ordinary_approach_is_the_straight_line() {
    // Dead ahead: arrival when the distance first falls to the radius, (1 - 0.02) / V = 19.6 s,
    // at the first tick at or after it.
    let (reached, escaping) = follow(vec![Vector2::new(1.0, 0.0)], 0.02, 60.0);
    assert_eq!(escaping, 0);
    assert_eq!(reached.len(), 1);
    assert!((reached[0] - 19.6).abs() <= DT + 1e-9, "{}", reached[0]);
    // A waypoint behind and to the side: a U-turn sweeps the bearing by less than a revolution.
    let (reached, escaping) = follow(vec![Vector2::new(-1.0, 0.6)], 0.02, 120.0);
    assert_eq!(escaping, 0);
    assert_eq!(reached.len(), 1);
}
