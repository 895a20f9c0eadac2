//! A 20-link snake with non-identical links, a serpenoid gait and a user-defined friction law,
//! simulated in both models through the `nereis` facade.

use std::f64::consts::TAU;
use std::sync::Arc;

use nereis::dynamics::{
    Accuracy, Chain, Environment, InitialVelocity, Link, QuasiStatic, Simulation,
};
use nereis::friction::{ContactLaw, FrictionLaw};
use nereis::gaits::Serpenoid;
use nereis::nalgebra::Vector2;
use nereis::se2::Pose;
use nereis_downstream_test::AnisotropicDrag;

const N: usize = 20;

/// Links tapering from the tail (40 mm, 30 g) to the head (25 mm, 15 g).
fn tapered_snake(mass_scale: f64) -> Chain {
    let links = (0..N)
        .map(|i| {
            let s = i as f64 / (N - 1) as f64;
            Link::plate(0.040 - 0.015 * s, 0.02, mass_scale * (0.030 - 0.015 * s)).unwrap()
        })
        .collect();
    Chain::new(links).unwrap()
}

/// One body wave travelling from the head to the tail (snake-like), 25 deg, 1 Hz.
fn serpenoid() -> Serpenoid {
    let amp = [25f64.to_radians(); N - 1];
    // Joint k's phase grows towards the tail, so the crest moves from head to tail.
    let phases: Vec<f64> = (0..N - 1)
        .map(|k| TAU * k as f64 / (N - 1) as f64)
        .collect();
    Serpenoid::new(1.0, &amp, &phases, &[0.0; N - 1]).unwrap()
}

fn env(chain: &Chain, law: AnisotropicDrag) -> Environment {
    let law: Arc<dyn FrictionLaw> = Arc::new(law);
    Environment::uniform_law(chain, law).unwrap()
}

/// Centre-of-mass displacement over cycle 5 (after four cycles from rest).
fn stride(mut advance: impl FnMut(f64) -> Vector2<f64>) -> Vector2<f64> {
    let a = advance(4.0);
    advance(5.0) - a
}

/// The mean body axis at the start, to express the stride along the body.
fn body_axis(chain: &Chain, sim: &Simulation<Serpenoid>) -> Vector2<f64> {
    let head = sim.link_pose(N - 1).unwrap();
    let tail = sim.link_pose(0).unwrap();
    let _ = chain;
    (Vector2::new(head.x(), head.y()) - Vector2::new(tail.x(), tail.y())).normalize()
}

#[test]
fn user_law_runs_like_the_library_law_and_moves_the_snake_forward() {
    let chain = tapered_snake(1.0);
    let drag = AnisotropicDrag {
        c_t: 0.05,
        c_n: 0.5,
    };
    let mut user = Simulation::new(
        chain.clone(),
        env(&chain, drag),
        serpenoid(),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let axis = body_axis(&chain, &user);
    let s_user = stride(|t| {
        user.advance_to(t).unwrap();
        user.centre_of_mass()
    });
    // The same drag from the library's own viscous law (3): an independent implementation.
    let builtin = Environment::uniform(&chain, ContactLaw::viscous(0.05, 0.5).unwrap()).unwrap();
    let mut lib = Simulation::new(
        chain.clone(),
        builtin,
        serpenoid(),
        Accuracy::default(),
        Pose::identity(),
        InitialVelocity::Rest,
    )
    .unwrap();
    let s_lib = stride(|t| {
        lib.advance_to(t).unwrap();
        lib.centre_of_mass()
    });
    assert!(
        (s_user - s_lib).norm() <= 1e-9 * s_lib.norm(),
        "user law {s_user:?} vs library law {s_lib:?}"
    );
    // Normal drag 10x the tangential and a head-to-tail wave: the snake moves head first,
    // against the wave (eel/snake-like), by a visible fraction of its 0.65 m length per cycle.
    let along = s_user.dot(&axis);
    assert!(along > 0.01, "stride along the body {along} m ({s_user:?})");
}

#[test]
fn dynamic_model_tends_to_the_quasi_static_one_as_the_links_get_light() {
    // At the 32 steps per cycle that `Accuracy::default()` gives viscous laws, the two models'
    // strides of this 20-link snake differ by 1.2 % (its stride is half a body length per
    // cycle, far beyond the paper robot's on which that default was tuned); at 256 they agree.
    let fine = Accuracy {
        steps_per_cycle: Some(256),
        ..Accuracy::default()
    };
    let drag = AnisotropicDrag {
        c_t: 0.05,
        c_n: 0.5,
    };
    // Relaxation time m / c of the heaviest link: 3e-5 kg / 0.05 kg/s = 0.6 ms << 1 s period.
    let chain = tapered_snake(1e-3);
    let mut qs = QuasiStatic::new(
        chain.clone(),
        env(&chain, drag),
        serpenoid(),
        fine,
        Pose::identity(),
    )
    .unwrap();
    let s_qs = stride(|t| {
        qs.advance_to(t).unwrap();
        qs.centre_of_mass()
    });
    let mut dynamic = Simulation::new(
        chain.clone(),
        env(&chain, drag),
        serpenoid(),
        fine,
        Pose::identity(),
        InitialVelocity::ZeroMomentum,
    )
    .unwrap();
    let s_dyn = stride(|t| {
        dynamic.advance_to(t).unwrap();
        dynamic.centre_of_mass()
    });
    assert!(s_qs.norm() > 0.01, "quasi-static stride {s_qs:?}");
    let rel = (s_dyn - s_qs).norm() / s_qs.norm();
    assert!(
        rel < 1e-2,
        "dynamic {s_dyn:?} vs quasi-static {s_qs:?}: {rel:.2e}"
    );
}
