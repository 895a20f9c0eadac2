//! The measured turn map: its probe against direct open-loop runs and the mirror symmetry, and
//! the heading controller across the reversal on fine sand.
//!
//! Every fine-sand run uses the dynamic model at its default accuracy (fixed steps from the
//! laws); a probe is 39 cycles, about 0.5 s in the test build.

use std::sync::OnceLock;

use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, QuasiStatic, Simulation};
use gaits::{CommandedGait, GaitKind, GaitParams, one_wavelength_phase_lag};
use lie_se2::Pose;
use nereis_control::*;
use resistive_friction::{ContactLaw, Preset};

fn base() -> GaitParams {
    GaitParams {
        amplitude_rad: 30f64.to_radians(),
        frequency_hz: 1.0,
        phase_lag_rad: one_wavelength_phase_lag(11),
        offset_rad: 0.0,
    }
}

fn sand(command: GaitCommand) -> Result<Box<Simulation<CommandedGait>>, ControlError> {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, Preset::FineSandSingleBladeTransverse.contact_law())?;
    let gait = CommandedGait::paper(command.kind, 11, command.params)?;
    Ok(Box::new(Simulation::new(
        chain,
        env,
        gait,
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )?))
}

fn viscous(command: GaitCommand) -> Result<Box<QuasiStatic<CommandedGait>>, ControlError> {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.88, 0.22).unwrap())?;
    let gait = CommandedGait::paper(command.kind, 11, command.params)?;
    Ok(Box::new(QuasiStatic::new(
        chain,
        env,
        gait,
        Accuracy::default(),
        Pose::identity(),
    )?))
}

/// The fine-sand map at the probe's defaults, measured once for the tests of this file.
fn sand_map() -> &'static TurnMap {
    static MAP: OnceLock<TurnMap> = OnceLock::new();
    MAP.get_or_init(|| TurnMap::probe(sand, base(), &TurnProbe::default()).unwrap())
}

fn turning(psi_deg: f64) -> GaitCommand {
    GaitCommand {
        kind: GaitKind::Turning,
        params: GaitParams {
            offset_rad: psi_deg.to_radians(),
            ..base()
        },
    }
}

/// Direct open-loop measurement, independent of the probe's code: the heading change of the
/// cycle-mean body axis read by the `Sensor` (instantaneous axis, 50 samples over cycle 3 minus
/// over cycle 1, halved), per cycle (deg).
fn direct_turn_deg<L: chain_dynamics::Locomotor + ?Sized>(model: &mut L) -> f64 {
    let mut sensor = Sensor::new(11, 0.02, 1.0).unwrap();
    let mut mean = |c: f64, model: &mut L| {
        let mut sum = 0.0;
        for k in 0..50 {
            model.advance_to(c + k as f64 / 50.0).unwrap();
            sum += sensor.read(&*model, 1.0).unwrap().body_axis_rad;
        }
        sum / 50.0
    };
    let a = mean(1.0, model);
    model.advance_to(3.0).unwrap();
    let b = mean(3.0, model);
    (b - a).to_degrees() / 2.0
}

#[test]
fn the_turn_map_reverses_on_fine_sand() {
    let map = sand_map();
    for (p, m) in map.samples() {
        eprintln!(
            "psi {:6.2} deg: {:+8.3} deg per cycle",
            p.to_degrees(),
            m.to_degrees()
        );
    }
    assert!(map.reverses());
    assert_eq!(map.sense(), TurnSense::PositivePsiTurnsClockwise);
    // The direct runs: small offsets turn counter-clockwise, large ones clockwise.
    let at = |deg: f64| map.turn_at(deg.to_radians()).to_degrees();
    assert!(at(2.5) > 0.2 && at(5.0) > 0.2, "{} {}", at(2.5), at(5.0));
    assert!(
        at(10.0) < -5.0 && at(15.0) < -20.0,
        "{} {}",
        at(10.0),
        at(15.0)
    );
    // Mirror symmetry of a symmetric robot: the -psi gait is the mirror image of the +psi one
    // (half a period later), so map(-psi) = -map(psi); the two are independent runs.
    for (p, m) in map.samples() {
        let mirrored = map.turn_at(-p);
        eprintln!(
            "psi {:6.2}: map(psi) + map(-psi) = {:+.2e} deg",
            p.to_degrees(),
            (m + mirrored).to_degrees()
        );
        assert!(
            (m + mirrored).abs() <= (1e-6 * m.abs()).max(1e-2f64.to_radians()),
            "psi {}: {m} vs {mirrored}",
            p.to_degrees()
        );
    }
}

#[test]
fn the_probe_agrees_with_direct_open_loop_runs() {
    // Fine sand on both sides of the reversal, and the monotonic viscous map (c_T / c_N = 4):
    // the probe's samples against direct runs that read the body axis through the Sensor and
    // measure over other cycles (1 and 3 instead of 1 and 2).
    let map = sand_map();
    for psi in [5.0, 10.0] {
        let d = direct_turn_deg(sand(turning(psi)).unwrap().as_mut());
        let m = map.turn_at(psi.to_radians()).to_degrees();
        eprintln!("fine sand psi {psi}: probe {m} direct {d} deg per cycle");
        assert_eq!(m.signum(), d.signum(), "psi {psi}: probe {m}, direct {d}");
        assert!(
            (m - d).abs() <= 0.1 * d.abs() + 0.05,
            "psi {psi}: {m} vs {d}"
        );
    }
    let vmap = TurnMap::probe(viscous, base(), &TurnProbe::default()).unwrap();
    assert!(!vmap.reverses());
    assert_eq!(vmap.sense(), TurnSense::PositivePsiTurnsCounterClockwise);
    for psi in [5.0, 10.0] {
        let d = direct_turn_deg(viscous(turning(psi)).unwrap().as_mut());
        let m = vmap.turn_at(psi.to_radians()).to_degrees();
        eprintln!("viscous psi {psi}: probe {m} direct {d} deg per cycle");
        assert!(d > 0.0 && m > 0.0, "psi {psi}: probe {m}, direct {d}");
        assert!(
            (m - d).abs() <= 0.1 * d.abs() + 0.05,
            "psi {psi}: {m} vs {d}"
        );
    }
}

/// Runs the heading controller on fine sand with a target `error_deg` away from the start
/// heading; returns the worst |error| (deg) from `settle_s` to `end_s`.
fn hold_from(error_deg: f64, settle_s: f64, end_s: f64) -> f64 {
    let mut plant = sand(turning(0.0)).unwrap();
    let mut sensor = Sensor::new(11, 0.02, 2.0).unwrap();
    // The first cycle open loop (psi = 0) fills the heading filter; the start heading is the
    // filtered heading then.
    for k in 0..50 {
        plant.advance_to(k as f64 * 0.02).unwrap();
        sensor.read(plant.as_ref(), 1.0).unwrap();
    }
    plant.advance_to(1.0).unwrap();
    let start = sensor.read(plant.as_ref(), 1.0).unwrap().heading_rad;
    let target = start + error_deg.to_radians();
    let mut ctl =
        HeadingController::new(HeadingGains::default(), sand_map().clone(), base(), target)
            .unwrap();
    let mut worst = 0.0f64;
    run(
        plant.as_mut(),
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

/// The start error is taken out and the heading then held: within 1 deg of the target from 15
/// to 40 s (the controller starts at 1 s). Measured: worst 0.07, 0.15 and 0.07 deg over 15-40 s.
/// The former controller (PI on psi with one sign, `TurnSense::PositivePsiTurnsClockwise`), run
/// the same way on the code before the turn map, crept along the zero crossing at psi 6.8 deg:
/// worst 1.67, 2.32 and 3.75 deg over 15-40 s.
#[test]
fn the_heading_is_held_on_fine_sand_from_start_errors_of_5_45_and_120_deg() {
    for error in [5.0, -45.0, 120.0] {
        let worst = hold_from(error, 15.0, 40.0);
        eprintln!("start error {error} deg: worst error over 15-40 s {worst} deg");
        assert!(worst < 1.0, "start error {error} deg: {worst} deg");
    }
}
