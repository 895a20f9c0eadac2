//! The trajectory of a scenario's run (issue 30, 1): one row per step of the measured run, or
//! rows at a set rate, and a bound refused before any row.

use nereis_metrics::{
    GaitSpec, MetricsError, ModelKind, Sampling, Scenario, Substrate, Trajectory, TrajectoryRow,
};

fn error_controlled(cycles: usize) -> Scenario {
    let mut s = Scenario::new(Substrate::viscous(0.44, 0.22), GaitSpec::default());
    s.robot.links = 5;
    s.simulation.model = ModelKind::Dynamic;
    s.simulation.tolerance = Some(1e-5);
    s.simulation.max_cycles = cycles;
    s.simulation.min_cycles = 1;
    s
}

fn rows(t: &Trajectory<'_>) -> Vec<TrajectoryRow> {
    let mut all = Vec::new();
    t.rows(|r: &TrajectoryRow| -> Result<(), MetricsError> {
        all.push(r.clone());
        Ok(())
    })
    .unwrap();
    all
}

/// Under error control: the start and one row per accepted step of the measured run (the
/// `mean-axis` start's rotation applied: the centre of mass moves the reported displacement),
/// where the old replay sampled every cycle at the first error-control step.
#[test]
fn an_error_controlled_run_has_a_row_per_accepted_step() {
    let s = error_controlled(2);
    let outcome = s.run().unwrap();
    let steps = outcome.accuracy.unwrap().steps_accepted;
    let plan = Trajectory::plan(&s, &outcome, Sampling::Steps, 100_000).unwrap();
    assert_eq!(plan.len(), steps + 1);
    let all = rows(&plan);
    assert_eq!(all.len() as u64, steps + 1);
    assert!(steps < 5_000, "{steps} steps for two cycles");
    let com = |r: &TrajectoryRow| {
        let n = r.link_centres_m.len() as f64;
        r.link_centres_m
            .iter()
            .fold([0.0, 0.0], |a, c| [a[0] + c[0] / n, a[1] + c[1] / n])
    };
    // The last cycle's displacement (equal links: the centre of mass is the mean centre).
    let last = outcome.state.last().unwrap();
    let start = all
        .iter()
        .find(|r| r.time_s == last.start_time_s)
        .expect("a row at the last cycle's start");
    let (a, b) = (com(start), com(all.last().unwrap()));
    for k in 0..2 {
        let moved = b[k] - a[k];
        assert!(
            (moved - last.displacement_m[k]).abs() < 1e-12,
            "{moved} vs {}",
            last.displacement_m[k]
        );
    }
}

/// A bound below the row count is refused before any row is produced; a rate gives
/// `floor(cycles T hz) + 1` rows at `k / hz`.
#[test]
fn the_bound_is_refused_before_any_row_and_a_rate_sets_the_rows() {
    let s = error_controlled(1);
    let outcome = s.run().unwrap();
    let steps = outcome.accuracy.unwrap().steps_accepted;
    match Trajectory::plan(&s, &outcome, Sampling::Steps, steps) {
        Err(MetricsError::TrajectoryTooLong { rows, max_rows }) => {
            assert_eq!((rows, max_rows), (steps + 1, steps));
        }
        other => panic!("{:?}", other.map(|t| t.len())),
    }
    let plan = Trajectory::plan(&s, &outcome, Sampling::Rate(40.0), 41).unwrap();
    let all = rows(&plan);
    assert_eq!(all.len(), 41);
    for (k, r) in all.iter().enumerate() {
        assert!((r.time_s - k as f64 / 40.0).abs() < 1e-12);
    }
    assert!(matches!(
        Trajectory::plan(&s, &outcome, Sampling::Rate(f64::NAN), 1000),
        Err(MetricsError::OutOfRange { .. })
    ));
}
