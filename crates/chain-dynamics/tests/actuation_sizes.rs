//! Issue 28 (#9): sizes handed to the actuated model are checked when it is built, so no
//! combination of feed shape, buffer length and chain size panics later.

use chain_dynamics::{
    Accuracy, ActuatedSimulation, ActuatedStart, Chain, ChainError, Environment, JointActuation,
    Link, TorqueFeed,
};
use proptest::prelude::*;
use resistive_friction::ContactLaw;

fn chain(links: usize) -> Chain {
    Chain::uniform(links, Link::plate(0.035, 0.022, 0.033).unwrap()).unwrap()
}

#[test]
fn the_reported_cases_are_typed_errors() {
    // One time, no torques, zero joints: refused at construction, not a panic in `sample`.
    let e = TorqueFeed::new(vec![0.0], vec![], 0, None).unwrap_err();
    assert!(
        matches!(
            e,
            ChainError::TorqueFeedShape {
                times: 1,
                torques: 0,
                joints: 0
            }
        ),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("0 joints") && text.contains("at least 1 joint"),
        "{text}"
    );
    // A 3-joint feed on the 11-link chain (10 joints): refused by the model.
    let feed = TorqueFeed::new(vec![0.0, 1.0], vec![0.0; 6], 3, None).unwrap();
    let c = chain(11);
    let env = Environment::uniform(&c, ContactLaw::viscous(0.22, 0.22).unwrap()).unwrap();
    let start = ActuatedStart::rest(&c);
    let e = ActuatedSimulation::new(c, env, feed, Accuracy::default(), Some(1.0), start)
        .err()
        .unwrap();
    assert_eq!(
        e,
        ChainError::ActuationJointCount {
            chain: 10,
            actuation: 3
        }
    );
    assert!(
        e.to_string()
            .contains("drives 3 joints but the chain has 10"),
        "{e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn no_size_panics(
        times in 0usize..4,
        joints in 0usize..6,
        extra in -2i64..3,
        links in 2usize..7,
        buffer in 0usize..8,
        t in -1.0f64..3.0,
    ) {
        let count = (times * joints) as i64 + extra;
        let torques: Vec<f64> = (0..count.max(0)).map(|k| 0.01 * k as f64).collect();
        let sample_times: Vec<f64> = (0..times).map(|k| 0.5 * k as f64).collect();
        let feed = TorqueFeed::new(sample_times, torques.clone(), joints, None);
        let shape_ok = times >= 1 && joints >= 1 && torques.len() == times * joints;
        prop_assert_eq!(feed.is_ok(), shape_ok);
        let Ok(feed) = feed else {
            let shape_error = matches!(feed, Err(ChainError::TorqueFeedShape { .. }));
            prop_assert!(shape_error);
            return Ok(());
        };
        prop_assert_eq!(feed.joint_count(), Some(joints));
        let mut out = vec![0.0; buffer];
        let sampled = feed.sample(t, &mut out);
        prop_assert_eq!(sampled.is_ok(), buffer == joints);
        let c = chain(links);
        let env = Environment::uniform(&c, ContactLaw::viscous(0.22, 0.44).unwrap()).unwrap();
        let start = ActuatedStart::rest(&c);
        let sim = ActuatedSimulation::new(c, env, feed, Accuracy::default(), Some(1.0), start);
        prop_assert_eq!(sim.is_ok(), joints == links - 1);
        match sim {
            Ok(mut sim) => {
                for _ in 0..3 {
                    sim.step().unwrap();
                }
            }
            Err(e) => prop_assert_eq!(
                e,
                ChainError::ActuationJointCount { chain: links - 1, actuation: joints }
            ),
        }
    }
}
