//! Sweeps: grid order, setters, error rows, CSV/JSON, resume after a kill, shards.

use std::sync::atomic::{AtomicUsize, Ordering};

use nereis_metrics::{
    Axis, AxisValue, GaitSpec, Grid, MetricsError, Progress, RunOptions, Scenario, Shard,
    SteadyOptions, Substrate, Sweep, read_results,
};
use proptest::prelude::*;

fn cheap_base() -> Scenario {
    let mut s = Scenario::new(Substrate::viscous(0.22, 0.22), GaitSpec::default());
    s.robot.links = 5;
    s.simulation = s.simulation.with_steady(SteadyOptions {
        max_cycles: 6,
        ..SteadyOptions::default()
    });
    s
}

fn ratio_axis(values: [f64; 3]) -> Axis {
    Axis::closure("law.ratio", values, |s, r| s.substrate.set_ratio(r))
}

fn sweep() -> Sweep {
    let grid = Grid::new(vec![
        ratio_axis([0.5, 1.0, 2.0]),
        Axis::new("gait.amplitude_deg", [-5.0, 20.0, 40.0]), // -5 deg is invalid: an error row
    ]);
    Sweep::new(cheap_base(), grid).unwrap()
}

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("nereis-metrics-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

#[test]
fn rows_come_in_grid_order_whatever_the_threads() {
    let s = sweep();
    let one = s
        .run(&RunOptions {
            threads: Some(1),
            ..RunOptions::default()
        })
        .unwrap();
    let two = s
        .run(&RunOptions {
            threads: Some(2),
            ..RunOptions::default()
        })
        .unwrap();
    assert_eq!(one, two);
    assert_eq!(one.len(), 9);
    for (i, row) in one.iter().enumerate() {
        assert_eq!(row.index, i);
        // Row-major: the last axis varies fastest.
        assert_eq!(row.axes[0].value, AxisValue::Number([0.5, 1.0, 2.0][i / 3]));
        assert_eq!(
            row.axes[1].value,
            AxisValue::Number([-5.0, 20.0, 40.0][i % 3])
        );
        assert_eq!(row.error.is_some(), i % 3 == 0, "{row:?}");
        if let Some(m) = row.metrics {
            let ratio = row.ratio.unwrap();
            assert!(row.steady);
            assert_eq!(m.stride_m > 1e-9, ratio > 1.0);
            assert_eq!(m.stride_m < -1e-9, ratio < 1.0);
        }
    }
}

#[test]
fn setters_and_unknown_parameters() {
    let s = sweep();
    assert_eq!(
        s.scenario(8).unwrap().substrate,
        Substrate::viscous(0.44, 0.22)
    );
    assert_eq!(
        s.scenario(1).unwrap().substrate,
        Substrate::viscous(0.22, 0.44)
    );
    assert!(
        s.scenario(0)
            .unwrap_err()
            .to_string()
            .contains("gait.amplitude_deg = -5")
    );
    // An unknown key: the schema rejects it and names it.
    let err = Sweep::new(
        cheap_base(),
        Grid::new(vec![Axis::new("gait.amplitude", [1.0])]),
    )
    .unwrap()
    .scenario(0)
    .unwrap_err();
    assert!(err.to_string().contains("amplitude"), "{err}");
    // A path into a table the scenario does not have.
    let err = Sweep::new(
        cheap_base(),
        Grid::new(vec![Axis::new("substrate.nothing.c", [1.0])]),
    )
    .unwrap_err();
    assert!(matches!(err, MetricsError::InvalidPath { .. }), "{err}");
    assert!(
        Sweep::new(
            cheap_base(),
            Grid::new(vec![Axis::names("robot.links", ["five"])])
        )
        .is_err()
    );
    // A coefficient the substrate does not have at some points gives an error row, not an
    // abort: a Coulomb substrate has no `c`.
    let mixed = Sweep::new(
        cheap_base(),
        Grid::new(vec![
            Axis::values(
                "substrate",
                vec![
                    AxisValue::Value(
                        serde_json::to_value(Substrate::coulomb_box(0.4, 0.2)).unwrap(),
                    ),
                    AxisValue::Value(serde_json::to_value(Substrate::viscous(0.2, 0.2)).unwrap()),
                ],
            ),
            Axis::new("substrate.tangential.c", [0.3]),
        ]),
    )
    .unwrap();
    let rows = mixed.run(&RunOptions::default()).unwrap();
    assert!(
        rows[0].error.as_deref().unwrap().contains("c"),
        "{:?}",
        rows[0].error
    );
    assert!(rows[1].error.is_none());
    assert_eq!(
        mixed.scenario(1).unwrap().substrate,
        Substrate::viscous(0.3, 0.2)
    );
    let n = Sweep::new(
        cheap_base(),
        Grid::new(vec![
            Axis::new("robot.links", [7.0]),
            Axis::names("gait.kind", ["turning"]),
        ]),
    )
    .unwrap()
    .scenario(0)
    .unwrap();
    assert_eq!(n.robot.links, 7);
    assert_eq!(n.gait.kind, nereis_metrics::GaitName::Turning);
    assert_eq!(n.gait.phase_lag_for(7), std::f64::consts::TAU / 7.0);
}

#[test]
fn csv_and_json_round_trip_and_progress() {
    let s = sweep();
    let path = temp("full.csv");
    let calls = AtomicUsize::new(0);
    let last = AtomicUsize::new(0);
    let cb = |p: Progress| {
        calls.fetch_add(1, Ordering::Relaxed);
        last.fetch_max(p.done, Ordering::Relaxed);
        assert_eq!(p.total, 9);
    };
    let rows = s
        .run_to_file(
            &path,
            &RunOptions {
                progress: Some(&cb),
                ..RunOptions::default()
            },
        )
        .unwrap()
        .rows;
    assert_eq!(
        (calls.load(Ordering::Relaxed), last.load(Ordering::Relaxed)),
        (9, 9)
    );
    assert_eq!(read_results(&path).unwrap(), rows);
    assert_eq!(rows, s.run(&RunOptions::default()).unwrap());
    let text = std::fs::read_to_string(&path).unwrap();
    let header = text.lines().next().unwrap();
    for col in [
        "index",
        "law.ratio",
        "stride_m",
        "power_w",
        "efficiency",
        "head_force_n",
        "heading_change_deg",
        "lateral_m",
        "velocity_m_per_h",
        "steady",
        "cycles",
        "error",
    ] {
        assert!(header.split(',').any(|c| c == col), "{col} in {header}");
    }
    let json = nereis_metrics::to_json(&rows).unwrap();
    assert_eq!(
        serde_json::from_str::<Vec<nereis_metrics::Row>>(&json).unwrap(),
        rows
    );
    // A file of another sweep is refused.
    let other = Sweep::new(
        cheap_base(),
        Grid::new(vec![Axis::new("gait.frequency_hz", [1.0])]),
    )
    .unwrap();
    assert!(matches!(
        other.run_to_file(&path, &RunOptions::default()),
        Err(MetricsError::HeaderMismatch { .. })
    ));
}

#[test]
fn resume_after_a_kill_computes_only_the_missing_points() {
    let s = sweep();
    let full = s.run(&RunOptions::default()).unwrap();
    let path = temp("killed.csv");
    s.run_to_file(&path, &RunOptions::default()).unwrap();
    // Keep the header, rows 0-3 (out of order) and half of row 5: a kill mid-write.
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut killed = format!(
        "{}\n{}\n{}\n{}\n{}\n",
        lines[0], lines[3], lines[1], lines[4], lines[2]
    );
    killed.push_str(&lines[6][..lines[6].len() / 2]);
    std::fs::write(&path, killed).unwrap();
    assert_eq!(
        read_results(&path).unwrap().len(),
        4,
        "the partial line is dropped"
    );
    let computed = AtomicUsize::new(0);
    let first_done = AtomicUsize::new(usize::MAX);
    let cb = |p: Progress| {
        computed.fetch_add(1, Ordering::Relaxed);
        first_done.fetch_min(p.done, Ordering::Relaxed);
        assert!(p.index >= 4);
    };
    let rows = s
        .run_to_file(
            &path,
            &RunOptions {
                progress: Some(&cb),
                ..RunOptions::default()
            },
        )
        .unwrap()
        .rows;
    assert_eq!(computed.load(Ordering::Relaxed), 5);
    assert_eq!(first_done.load(Ordering::Relaxed), 5);
    assert_eq!(rows, full);
    assert_eq!(read_results(&path).unwrap(), full);
    // A rerun of a complete file computes nothing.
    let again = s.run_to_file(
        &path,
        &RunOptions {
            progress: Some(&|_| panic!("recomputed")),
            ..RunOptions::default()
        },
    );
    assert_eq!(again.unwrap().rows, full);
}

#[test]
fn shards_concatenate_to_the_full_result() {
    let s = sweep();
    let full = s.run(&RunOptions::default()).unwrap();
    let mut all = String::new();
    for k in 0..4 {
        let path = temp(&format!("shard-{k}.csv"));
        let opts = RunOptions {
            shard: Some(Shard::new(k, 4).unwrap()),
            threads: Some(1),
            ..RunOptions::default()
        };
        let rows = s.run_to_file(&path, &opts).unwrap().rows;
        assert_eq!(rows, full[Shard::new(k, 4).unwrap().range(9)].to_vec());
        let text = std::fs::read_to_string(&path).unwrap();
        // As `tail -n +2` would: keep the first header only.
        all.push_str(if k == 0 {
            &text
        } else {
            text.split_once('\n').unwrap().1
        });
    }
    let path = temp("merged.csv");
    std::fs::write(&path, &all).unwrap();
    assert_eq!(read_results(&path).unwrap(), full);
    assert!(matches!(
        Shard::new(4, 4),
        Err(MetricsError::InvalidShard { k: 4, n: 4 })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    /// Shards are contiguous, disjoint and cover the grid in order.
    #[test]
    fn shards_partition_the_grid(len in 0usize..500, n in 1usize..40) {
        let mut next = 0;
        for k in 0..n {
            let r = Shard::new(k, n).unwrap().range(len);
            prop_assert_eq!(r.start, next);
            prop_assert!(r.len() <= len / n + 1);
            next = r.end;
        }
        prop_assert_eq!(next, len);
    }
}

/// A grid without axes is the base scenario alone: one point, no axis values, no panic.
#[test]
fn grid_without_axes_is_the_base_scenario() {
    let grid = nereis_metrics::Grid::new(vec![]);
    assert_eq!(grid.len(), 1);
    assert_eq!(grid.point(0), Some(vec![]));
    assert_eq!(grid.point(1), None);
}
