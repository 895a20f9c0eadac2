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
    // An unknown key (issue 30, 5: `Sweep::new` took it and every row was an error): refused
    // before the first point, the key named and the allowed keys listed whole.
    let err = Sweep::new(
        cheap_base(),
        Grid::new(vec![Axis::new("gait.amplitude", [1.0])]),
    )
    .unwrap_err();
    assert!(matches!(err, MetricsError::InvalidPath { .. }), "{err}");
    let text = err.to_string();
    for want in [
        "gait.amplitude",
        "`amplitude_deg`",
        "`frequency_hz`",
        "`kind`",
    ] {
        assert!(text.contains(want), "{want} in {err}");
    }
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

/// Issue 28, defect 3. The 5-link sweep with 7 links: another scenario, the same grid.
fn seven_links() -> Sweep {
    let mut base = cheap_base();
    base.robot.links = 7;
    Sweep::new(base, sweep().grid).unwrap()
}

/// A results file and its sidecar, both removed.
fn fresh(name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let path = temp(name);
    let meta = nereis_metrics::fingerprint_path(&path);
    let _ = std::fs::remove_file(&meta);
    (path, meta)
}

/// Without its `.meta.json`, a resume took another scenario's rows (5- and 7-link rows mixed,
/// and a fresh fingerprint written over the mix). Now every row carries its sweep's
/// fingerprint: the file alone decides.
#[test]
fn resume_without_the_sidecar_refuses_another_scenarios_rows() {
    let (a, b) = (sweep(), seven_links());
    let (path, meta) = fresh("unproven.csv");
    let half = RunOptions {
        shard: Some(Shard::new(0, 2).unwrap()),
        ..RunOptions::default()
    };
    a.run_to_file(&path, &half).unwrap();
    std::fs::remove_file(&meta).unwrap();
    let before = std::fs::read_to_string(&path).unwrap();
    let err = b.run_to_file(&path, &RunOptions::default()).unwrap_err();
    assert!(
        matches!(err, MetricsError::ResumeMismatch { .. }) && err.to_string().contains("scenario"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        before,
        "nothing mixed in"
    );
    assert!(!meta.exists(), "no fingerprint written over the file");
    // The rows prove their own sweep: it resumes without the sidecar and runs only the rest.
    let done = a.run_to_file(&path, &RunOptions::default()).unwrap();
    assert_eq!((done.ran, done.reused), (5, 4));
    assert_eq!(done.rows, a.run(&RunOptions::default()).unwrap());
    assert!(meta.exists());
    // One row of the other sweep in the file (as a writer without the lock could leave) is
    // found and named, sidecar or not.
    let (other, _) = fresh("unproven-other.csv");
    b.run_to_file(&other, &RunOptions::default()).unwrap();
    let foreign = std::fs::read_to_string(&other).unwrap();
    let mut mixed = std::fs::read_to_string(&path).unwrap();
    mixed.push_str(foreign.lines().nth(3).unwrap());
    mixed.push('\n');
    std::fs::write(&path, &mixed).unwrap();
    let err = a.run_to_file(&path, &RunOptions::default()).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("row 2 (line 11)") && text.contains("scenario"),
        "{text}"
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), mixed);
}

/// Files without the fingerprint column (older ones; `write_csv` exports) are read, but a
/// resume refuses them when they have rows, even with a matching sidecar.
#[test]
fn files_without_fingerprints_are_read_but_never_resumed() {
    let s = sweep();
    let full = s.run(&RunOptions::default()).unwrap();
    let (path, meta) = fresh("old-format.csv");
    let mut old = Vec::new();
    nereis_metrics::write_csv(&s.grid, &full[..4], &mut old).unwrap();
    std::fs::write(&path, &old).unwrap();
    std::fs::write(&meta, serde_json::to_vec(&s.fingerprint()).unwrap()).unwrap();
    assert_eq!(read_results(&path).unwrap(), full[..4].to_vec());
    let err = s.run_to_file(&path, &RunOptions::default()).unwrap_err();
    assert!(matches!(err, MetricsError::UnprovenResults { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains(&path.display().to_string()) && text.contains("without --resume"),
        "{text}"
    );
    assert_eq!(std::fs::read(&path).unwrap(), old);
    // Started afresh, it is written in the new format: every row ends with the fingerprint.
    let fresh_run = RunOptions {
        resume: false,
        ..RunOptions::default()
    };
    assert_eq!(s.run_to_file(&path, &fresh_run).unwrap().ran, 9);
    let text = std::fs::read_to_string(&path).unwrap();
    let cell = s.fingerprint().cell();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().ends_with(",error,fingerprint"));
    assert!(lines.all(|l| l.ends_with(&format!(",{cell}"))), "{text}");
    assert_eq!(read_results(&path).unwrap(), full);
    // An older header without rows has nothing to prove: the resume starts it afresh.
    std::fs::write(
        &path,
        &old[..=old.iter().position(|&b| b == b'\n').unwrap()],
    )
    .unwrap();
    assert_eq!(s.run_to_file(&path, &RunOptions::default()).unwrap().ran, 9);
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
}

/// Issue 28, defect 4: two sweeps of one output left one's rows and the other's fingerprint.
/// Now a sweep holds an exclusive lock on its output for its life, and a second one (of the
/// same path, or of a hard link to the file) fails at once, naming the file.
#[test]
fn a_second_sweep_of_a_locked_output_fails_at_once() {
    let (a, b) = (sweep(), seven_links());
    let (path, meta) = fresh("locked.csv");
    let (link, link_meta) = fresh("locked-link.csv");
    let seen = std::sync::Mutex::new(Vec::new());
    let cb = |p: Progress| {
        if p.done == 1 {
            let afresh = RunOptions {
                resume: false,
                ..RunOptions::default()
            };
            let mut seen = seen.lock().unwrap();
            seen.push(b.run_to_file(&path, &afresh).map(|_| ()));
            std::fs::hard_link(&path, &link).unwrap();
            seen.push(b.run_to_file(&link, &afresh).map(|_| ()));
        }
    };
    let opts = RunOptions {
        progress: Some(&cb),
        threads: Some(1),
        ..RunOptions::default()
    };
    let rows = a.run_to_file(&path, &opts).unwrap().rows;
    let seen = seen.into_inner().unwrap();
    assert_eq!(seen.len(), 2);
    match &seen[0] {
        Err(e @ MetricsError::OutputLocked { path: p, lock }) => {
            assert_eq!((p, lock), (&path, &meta));
            assert!(e.to_string().contains(&path.display().to_string()), "{e}");
        }
        other => panic!("{other:?}"),
    }
    match &seen[1] {
        Err(MetricsError::OutputLocked { path: p, lock }) => assert_eq!((p, lock), (&link, &link)),
        other => panic!("{other:?}"),
    }
    assert!(!link_meta.exists(), "the refused sweep leaves no sidecar");
    // The file and its sidecar are the first sweep's alone.
    assert_eq!(rows, a.run(&RunOptions::default()).unwrap());
    assert_eq!(read_results(&path).unwrap(), rows);
    let found: nereis_metrics::Fingerprint =
        serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
    assert_eq!(found, a.fingerprint());
    // The lock ends with the sweep.
    assert_eq!(a.run_to_file(&path, &RunOptions::default()).unwrap().ran, 0);
}

/// Issue 28, defect 12: `threads: Some(4000)` built a pool of 4,000 threads for 3 points.
/// Requests are bounded by the machine's parallelism and by the points to run.
#[test]
fn thread_requests_are_bounded_by_the_machine_and_the_points() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let s = Sweep::new(
        cheap_base(),
        Grid::new(vec![Axis::new("gait.amplitude_deg", [20.0, 30.0, 40.0])]),
    )
    .unwrap();
    let most = AtomicUsize::new(0);
    let cb = |_: Progress| {
        most.fetch_max(rayon::current_num_threads(), Ordering::Relaxed);
    };
    let opts = RunOptions {
        threads: Some(64),
        progress: Some(&cb),
        ..RunOptions::default()
    };
    s.run(&opts).unwrap();
    assert_eq!(most.load(Ordering::Relaxed), cores.min(3));
    // A resume with one point missing runs it on one thread.
    let (path, _) = fresh("threads.csv");
    s.run_to_file(&path, &RunOptions::default()).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let kept: Vec<&str> = text.lines().take(3).collect();
    std::fs::write(&path, kept.join("\n") + "\n").unwrap();
    most.store(0, Ordering::Relaxed);
    assert_eq!(s.run_to_file(&path, &opts).unwrap().ran, 1);
    assert_eq!(most.load(Ordering::Relaxed), 1);
    for (asked, points, used) in [
        (4000, 3, cores.min(3)),
        (1, 0, 1),
        (2, 1000, cores.min(2)),
        (0, 5, 1),
    ] {
        assert_eq!(nereis_metrics::sweep_threads(asked, points), used);
    }
}

/// The fuzz target's seeds (`fuzz/seeds/sweep_csv`), in the format before the fingerprint
/// column and in the current one, read alike: the 16-point files give their 16 rows, equal
/// between the formats up to the metrics (written by different builds), the cut files a prefix.
#[test]
fn fuzz_seeds_of_both_formats_are_read() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/sweep_csv");
    let read = |name: &str| read_results(dir.join(name)).unwrap();
    let (old, new) = (read("grid-16.csv"), read("grid-16-fingerprint.csv"));
    assert_eq!((old.len(), new.len()), (16, 16));
    for (a, b) in old.iter().zip(&new) {
        assert_eq!((a.index, &a.axes, a.links), (b.index, &b.axes, b.links));
    }
    for (name, whole) in [
        ("grid-partial.csv", &old),
        ("grid-partial-fingerprint.csv", &new),
    ] {
        let part = read(name);
        assert!(!part.is_empty() && part.len() < 16, "{name}");
        assert_eq!(part[..], whole[..part.len()], "{name}");
    }
}
