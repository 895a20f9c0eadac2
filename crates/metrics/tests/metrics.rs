//! Metrics against closed forms, numbers measured independently, and the paper's claims.

use approx::assert_relative_eq;
use chain_dynamics::{Accuracy, Chain, Environment, InitialVelocity, Simulation};
use gaits::{GaitKind, PaperGait, one_wavelength_phase_lag};
use lie_se2::Pose;
use nereis_metrics::{
    GaitSpec, Law, MetricsError, ModelKind, Robot, Scenario, SteadyOptions, run_to_steady,
};
use resistive_friction::{ContactLaw, STANDARD_GRAVITY};

fn viscous(c_t: f64, c_n: f64, a: f64) -> Scenario {
    Scenario::new(
        Law::Viscous { c_t, c_n },
        GaitSpec {
            amplitude_deg: a,
            ..GaitSpec::default()
        },
    )
}

#[test]
fn lead_measured_strides_are_reproduced() {
    // Measured by the lead with the dynamic model (11 links, A = 30 deg, f = 1 Hz, 2 pi / 11).
    let m = *viscous(0.44, 0.22, 30.0)
        .run()
        .unwrap()
        .steady_metrics()
        .unwrap();
    assert_relative_eq!(m.stride_m, 0.0463, max_relative = 3e-3);
    assert!(
        m.displacement_m[0] > 0.0,
        "polychaete-like: towards link N (+x)"
    );
    assert_eq!(m.foremost_link, 10);
    assert!(m.head_force_n > 0.0);
    let sand = Scenario::new(
        Law::Preset {
            name: "fine-sand-single-blade-transverse".into(),
        },
        GaitSpec::default(),
    );
    let m = *sand.run().unwrap().steady_metrics().unwrap();
    assert_relative_eq!(m.stride_m, 0.0533, max_relative = 3e-3);
    // model page §6 item 4: of the order of the paper's 90-200 m/h.
    assert!(
        m.velocity_m_per_h() > 90.0 && m.velocity_m_per_h() < 300.0,
        "{}",
        m.velocity_m_per_h()
    );
}

#[test]
fn zero_amplitude_does_nothing() {
    let m = *viscous(0.44, 0.22, 0.0)
        .run()
        .unwrap()
        .steady_metrics()
        .unwrap();
    assert_eq!(m.power_w, 0.0);
    assert_eq!(m.stride_m, 0.0);
    assert_eq!(m.efficiency, 0.0);
    assert_eq!(m.heading_change_rad, 0.0);
}

#[test]
fn efficiency_and_velocity_follow_their_definitions() {
    let mut s = viscous(0.22, 0.66, 25.0);
    s.gait.frequency_hz = 2.0;
    let m = *s.run().unwrap().steady_metrics().unwrap();
    let k = 11.0 * 0.033 * 9.81 * 2.0; // m N g / T with T = 0.5 s
    assert_relative_eq!(
        m.efficiency,
        k * m.stride_m / m.power_w,
        max_relative = 1e-12
    );
    assert_relative_eq!(
        m.velocity_m_per_h(),
        3600.0 * 2.0 * m.stride_m,
        max_relative = 1e-12
    );
    assert_relative_eq!(
        m.stride_body_lengths,
        m.stride_m / 0.385,
        max_relative = 1e-12
    );
    assert!(m.stride_m < 0.0 && m.efficiency < 0.0, "eel-like");
    assert_eq!(m.foremost_link, 0, "eel-like: the tail end leads");
    assert_relative_eq!(STANDARD_GRAVITY, 9.81);
}

#[test]
fn power_bounds_the_dissipation_computed_independently() {
    // Work-energy (model page §2): over a steady cycle the kinetic energy returns, so the signed
    // joint work equals the dissipation, which |tau phi'| can only exceed. Dissipation from the
    // link velocities and the law, by the midpoint rule on a fine grid.
    let chain = Chain::prototype_11_link();
    let env = Environment::uniform(&chain, ContactLaw::viscous(0.44, 0.22).unwrap()).unwrap();
    let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    let acc = Accuracy {
        steps_per_cycle: Some(400),
        ..Accuracy::default()
    };
    let mut sim = Simulation::new(
        chain,
        env,
        gait,
        acc,
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let state = run_to_steady(&mut sim, None, &SteadyOptions::default()).unwrap();
    let p = state.steady_metrics().unwrap().power_w;
    let (mut diss, steps) = (0.0, 400);
    let mut torques = [0.0; 10];
    let mut signed = 0.0;
    for _ in 0..steps {
        sim.step().unwrap();
        for i in 0..11 {
            let link = sim.link_pose(i).unwrap();
            let (t, v) = (
                nalgebra::Vector2::new(link.theta().cos(), link.theta().sin()),
                sim.link_velocity(i).unwrap(),
            );
            let (vt, vn) = (v.dot(&t), v.perp(&t));
            diss += (0.44 * vt * vt + 0.22 * vn * vn) / steps as f64;
        }
        sim.joint_torques(&mut torques).unwrap();
        signed += torques
            .iter()
            .zip(sim.data().joint_rates())
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / steps as f64;
    }
    assert_relative_eq!(signed, diss, max_relative = 1e-3);
    assert!(p >= diss * (1.0 - 1e-3), "P = {p}, dissipation {diss}");
}

#[test]
fn quasi_static_agrees_with_light_dynamic_chain() {
    // Inertia-free limit: the dynamic model with 100x lighter links approaches the quasi-static
    // one (independent solvers).
    let mut light = viscous(0.44, 0.22, 30.0);
    light.robot = Robot {
        mass_kg: 0.00033,
        ..Robot::default()
    };
    let mut qs = light.clone();
    qs.simulation.model = ModelKind::QuasiStatic;
    let d = *light.run().unwrap().steady_metrics().unwrap();
    let q = *qs.run().unwrap().steady_metrics().unwrap();
    assert_relative_eq!(d.stride_m, q.stride_m, max_relative = 1e-2);
    assert_relative_eq!(d.power_w, q.power_w, max_relative = 1e-2);
}

#[test]
fn cap_is_reported_never_a_transient() {
    let mut s = viscous(0.44, 0.22, 30.0);
    s.simulation = s.simulation.with_steady(SteadyOptions {
        max_cycles: 2,
        min_cycles: 1,
        ..SteadyOptions::default()
    });
    let o = s.run().unwrap();
    assert!(!o.state.steady);
    assert_eq!(o.state.cycles, 2);
    assert!(
        matches!(o.steady_metrics(), Err(MetricsError::NotSteady { cycles: 2, last_change }) if last_change > 1.0)
    );
    // The transient is visible in the series: cycle 0 (from rest) differs from cycle 1.
    let full = viscous(0.44, 0.22, 30.0).run().unwrap();
    assert!(full.state.steady && full.state.cycles >= 3);
    let first = full.state.series[0].stride_m;
    let last = full.state.last().unwrap().stride_m;
    assert!((first - last).abs() > 1e-3 * last.abs());
    let bad = SteadyOptions {
        consecutive: 0,
        ..SteadyOptions::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(MetricsError::InvalidOption {
            name: "consecutive",
            ..
        })
    ));
}

#[test]
fn paper_viscous_claims() {
    // model page §6 items 1, 2 and 6 at A = 30 deg, differential 2.
    let run = |c_t, c_n| {
        *viscous(c_t, c_n, 30.0)
            .run()
            .unwrap()
            .steady_metrics()
            .unwrap()
    };
    let (poly, eel, iso) = (run(0.44, 0.22), run(0.22, 0.44), run(0.22, 0.22));
    assert!(poly.stride_m > 0.0 && eel.stride_m < 0.0 && iso.stride_body_lengths.abs() < 1e-6);
    assert!(iso.power_w < poly.power_w && iso.power_w < eel.power_w);
    assert!(eel.efficiency.abs() > poly.efficiency.abs());
    assert!(poly.head_force_n > eel.head_force_n);
}

#[test]
fn turning_rotation_and_parking_gaits() {
    let law = Law::Viscous {
        c_t: 0.44,
        c_n: 0.22,
    };
    let gait = |kind: GaitKind, psi| GaitSpec {
        kind: kind.into(),
        offset_deg: psi,
        ..GaitSpec::default()
    };
    let turn = *Scenario::new(law.clone(), gait(GaitKind::Turning, 5.0))
        .run()
        .unwrap()
        .steady_metrics()
        .unwrap();
    assert!(
        turn.heading_change_deg().abs() > 0.1,
        "the turning gait turns: {}",
        turn.heading_change_deg()
    );
    let rot = *Scenario::new(law.clone(), gait(GaitKind::InPlaceRotation, 10.0))
        .run()
        .unwrap()
        .steady_metrics()
        .unwrap();
    assert!(rot.heading_change_rad.abs() > 1e-3 && rot.distance_m() < 0.1 * turn.distance_m());
    let park = *Scenario::new(law, gait(GaitKind::ParallelParking, 10.0))
        .run()
        .unwrap()
        .steady_metrics()
        .unwrap();
    assert!(
        park.lateral_m.abs() > 10.0 * park.stride_m.abs(),
        "{park:?}"
    );
}

#[test]
fn scenario_is_plain_data() {
    let s: Scenario = serde_json::from_str(
        r#"{"substrate": {"preset": "fine-sand-single-blade-transverse"},
            "gait": {"amplitude_deg": 20}, "simulation": {"model": "quasi-static"}}"#,
    )
    .unwrap();
    assert_eq!(s.simulation.model, ModelKind::QuasiStatic);
    assert_eq!(s.gait.frequency_hz, 1.0);
    assert!(
        serde_json::from_str::<Scenario>(
            r#"{"substrate": {}, "gait": {"amplitude_deg": 20}, "speed": 1}"#
        )
        .is_err()
    );
    let s = Scenario {
        simulation: nereis_metrics::SimulationSpec {
            model: ModelKind::QuasiStatic,
            ..Default::default()
        },
        ..Scenario::default()
    };
    let back: Scenario = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
    assert_eq!(back, s);
    let bad = Scenario::new(Law::Preset { name: "mud".into() }, GaitSpec::default());
    assert!(
        matches!(bad.run(), Err(MetricsError::Conflict { ref key, .. }) if key == "substrate.preset")
    );
    // The quasi-static model refuses stiction laws with a typed error.
    let mut sand = Scenario::new(
        Law::Preset {
            name: "fine-sand-single-blade-transverse".into(),
        },
        GaitSpec::default(),
    );
    sand.simulation.model = ModelKind::QuasiStatic;
    assert!(matches!(sand.run(), Err(MetricsError::Chain(_))));
    let model = s.build().unwrap().0;
    assert_eq!(model.chain().link_count(), 11);
}
