//! Instruction counts of the hot paths, under valgrind's callgrind (through `gungraun`): unlike
//! wall-clock medians they do not move with the load of a shared machine, so CI can gate on them.
//!
//! Each benchmark body runs once; its setup (building the model, the warm-up) is not counted.
//! Cases (the 11-link reference robot, forward gait A = 30 deg, f = 1 Hz, phi_lag = 2 pi / 11,
//! default accuracy, the same as `benches/dynamics.rs` and the other criterion benches):
//! - `cycle_*`: one simulated cycle, from t = 2 s to t = 3 s (start-up excluded), of the dynamic
//!   model with viscous (3) (c_T = 0.44, c_N = 0.22 kg/s), Coulomb box (4) (mu_T = 0.44,
//!   mu_N = 0.22) and fine-sand (5) (Table I, single blade, transverse) laws, and of the
//!   quasi-static model with the viscous and Coulomb laws; `cycle_error_controlled_viscous` and
//!   `cycle_radau_viscous` run the viscous cycle at the default tolerance of error control
//!   (5e-7) with BDF2 and with Radau IIA (`Integrator::Radau5`);
//! - `friction_11_links`: the fine-sand law's force on 11 links, one velocity state;
//! - `gait_10_joints`: the 10 joint angles, velocities and accelerations at one instant;
//! - `frame_10_channels`: one Maestro multi-target frame (compact framing) of 10 channels;
//! - `sweep_point_viscous`: one point of the viscous sweep (c_T = 0.44, c_N = 0.22 kg/s), run
//!   from rest to the steady state.
//!
//! Run: `benches/instructions.sh` (the gate against `benches/baseline/`) or
//! `cargo bench --bench instructions` (needs valgrind and `gungraun-runner`, see
//! `benches/README.md`).

// gungraun's macros generate public modules and constants without docs.
#![allow(missing_docs)]

use std::hint::black_box;

use gungraun::{library_benchmark, library_benchmark_group, main};
use nereis::dynamics::{
    Accuracy, Chain, Environment, InitialVelocity, Integrator, Locomotor, QuasiStatic, Simulation,
};
use nereis::friction::{ContactLaw, LinkEnvironment, Preset, Regularization};
use nereis::gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
use nereis::metrics::{GaitSpec, Law, Scenario};
use nereis::nalgebra::Vector2;
use nereis::pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::maestro::Framing;
use nereis::se2::Pose;

fn gait() -> PaperGait {
    PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).expect("valid gait")
}

fn law(name: &str) -> ContactLaw {
    match name {
        "viscous" => ContactLaw::viscous(0.44, 0.22).expect("law"),
        "coulomb" => ContactLaw::coulomb_box(0.44, 0.22).expect("law"),
        _ => Preset::FineSandSingleBladeTransverse.contact_law(),
    }
}

/// A model of `kind` ("dynamic", "error_controlled" (BDF2 at the default tolerance), "radau"
/// (Radau IIA at the default tolerance) or "quasi_static") past its first two cycles (t = 2 s).
fn warmed(kind: &str, law_name: &str) -> Box<dyn Locomotor> {
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, law(law_name)).expect("env");
    let (acc, start) = (Accuracy::default(), Pose::identity());
    let ec = Accuracy::error_controlled();
    let mut model: Box<dyn Locomotor> = match kind {
        "dynamic" => Box::new(
            Simulation::new(chain, env, gait(), acc, start, InitialVelocity::Rest).expect("sim"),
        ),
        "error_controlled" => Box::new(
            Simulation::new(chain, env, gait(), ec, start, InitialVelocity::Rest).expect("sim"),
        ),
        "radau" => Box::new(
            Simulation::new(chain, env, gait(), ec, start, InitialVelocity::Rest)
                .expect("sim")
                .with_integrator(Integrator::Radau5)
                .expect("radau"),
        ),
        _ => Box::new(QuasiStatic::new(chain, env, gait(), acc, start).expect("qs")),
    };
    model.advance_to(2.0).expect("warm-up");
    model
}

#[library_benchmark]
#[bench::dynamic_viscous(args = ("dynamic", "viscous"), setup = warmed)]
#[bench::dynamic_coulomb(args = ("dynamic", "coulomb"), setup = warmed)]
#[bench::dynamic_fine_sand(args = ("dynamic", "fine_sand"), setup = warmed)]
#[bench::error_controlled_viscous(args = ("error_controlled", "viscous"), setup = warmed)]
#[bench::radau_viscous(args = ("radau", "viscous"), setup = warmed)]
#[bench::quasi_static_viscous(args = ("quasi_static", "viscous"), setup = warmed)]
#[bench::quasi_static_coulomb(args = ("quasi_static", "coulomb"), setup = warmed)]
fn cycle(mut model: Box<dyn Locomotor>) -> Vector2<f64> {
    let t = model.time();
    model.advance_to(t + 1.0).expect("cycle");
    black_box(model.centre_of_mass())
}

/// The fine-sand links and the travelling-wave velocity state of `benches/friction.rs`.
fn sand_links() -> ([LinkEnvironment; 11], [Vector2<f64>; 11]) {
    let link = LinkEnvironment::new(law("fine_sand"), 0.033).expect("link");
    let v = core::array::from_fn(|i| {
        let phase = 2.0 * std::f64::consts::PI * i as f64 / 10.0;
        Vector2::new(3e-3 * (1.0 + phase.cos()) + 3e-4, 5e-3 * phase.sin())
    });
    (core::array::from_fn(|_| link.clone()), v)
}

#[library_benchmark]
#[bench::fine_sand(setup = sand_links)]
fn friction_11_links(
    (links, v): ([LinkEnvironment; 11], [Vector2<f64>; 11]),
) -> [Vector2<f64>; 11] {
    let reg = Regularization::default();
    black_box(core::array::from_fn(|i| links[i].force(&v[i], &reg)))
}

#[library_benchmark]
#[bench::forward(setup = gait)]
fn gait_10_joints(gait: PaperGait) -> [[f64; 10]; 3] {
    let mut out = [[0.0; 10]; 3];
    let [p, v, a] = &mut out;
    gait.evaluate(black_box(0.37), p, v, a).expect("fits");
    black_box(out)
}

fn encoder() -> FrameEncoder {
    let cal = Calibration::uniform(10, 0, ChannelCalibration::hobby_servo()).expect("cal");
    let protocol = FrameProtocol::MaestroMultipleTargets(Framing::COMPACT);
    FrameEncoder::new(cal, protocol, LimitPolicy::Reject).expect("encoder")
}

#[library_benchmark]
#[bench::maestro_compact(setup = encoder)]
fn frame_10_channels(enc: FrameEncoder) -> usize {
    let angles = [
        0.31, 0.45, 0.52, 0.49, 0.35, 0.14, -0.09, -0.30, -0.45, -0.52,
    ];
    let mut buf = [0u8; 64];
    black_box(
        enc.encode_frame(black_box(&angles), &mut buf)
            .expect("frame")
            .len,
    )
}

fn viscous_scenario() -> Scenario {
    let law = Law::Viscous {
        c_t: 0.44,
        c_n: 0.22,
    };
    Scenario::new(law, GaitSpec::default())
}

#[library_benchmark]
#[bench::viscous(setup = viscous_scenario)]
fn sweep_point(scenario: Scenario) -> f64 {
    let outcome = scenario.run().expect("run");
    black_box(outcome.steady_metrics().expect("steady").stride_m)
}

library_benchmark_group!(
    name = hot_paths;
    benchmarks = cycle, friction_11_links, gait_10_joints, frame_10_channels, sweep_point
);

main!(library_benchmark_groups = hot_paths);
