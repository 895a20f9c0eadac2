//! Gait search: against dense grid sweeps (the issue's validation), seeds, resume, constraints.

use std::sync::atomic::{AtomicUsize, Ordering};

use nereis::metrics::{GaitSpec, Law, ModelKind, Scenario};
use nereis_optimize::{
    Constraint, Direction, MetricSet, Objective, OptimizeError, Parameter, SearchOptions, optimize,
    read_history,
};
use rayon::prelude::*;

fn gait(base: &Scenario, x: &[f64]) -> Scenario {
    let mut s = base.clone();
    s.gait.amplitude_deg = x[0];
    if let Some(f) = x.get(1) {
        s.gait.frequency_hz = *f;
    }
    s
}

fn grid_best(base: &Scenario, points: &[Vec<f64>], objective: Objective) -> f64 {
    points
        .par_iter()
        .filter_map(|x| {
            // A point that does not reach the steady state is infeasible for the search too.
            let s = gait(base, x);
            let o = s.run().unwrap();
            MetricSet::from_outcome(&s, &o)
                .ok()
                .map(|m| objective.value(&m, Direction::WithWave))
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max)
}

fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect()
}

/// The fine-sand scenario file the stored grid was swept from (11 links, the fine-sand preset,
/// A = 30 deg, f = 1 Hz, cycle cap 50).
fn sand_file() -> Scenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/forward-fine-sand.toml"
    );
    toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// One row of the stored grid: A (deg), f (Hz), steady, cycles, velocity (m/s).
struct GridPoint {
    amplitude_deg: f64,
    frequency_hz: f64,
    steady: bool,
    velocity_m_per_s: f64,
}

/// `tests/data/fine-sand-41x41.csv`: the sweep engine's 41 x 41 grid (1681 points), made by
///
/// ```text
/// cargo run --release -p nereis-cli -- sweep scenarios/forward-fine-sand.toml \
///     --vary gait.amplitude_deg=10:50:41 --vary gait.frequency_hz=0.5:1.5:41 \
///     --out crates/nereis-optimize/tests/data/fine-sand-41x41.csv --threads 1
/// ```
fn stored_grid() -> Vec<GridPoint> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/fine-sand-41x41.csv"
    );
    let mut reader = csv::Reader::from_path(path).unwrap();
    let header = reader.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (a, f, steady, v) = (
        col("gait.amplitude_deg"),
        col("gait.frequency_hz"),
        col("steady"),
        col("velocity_m_per_s"),
    );
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            GridPoint {
                amplitude_deg: r[a].parse().unwrap(),
                frequency_hz: r[f].parse().unwrap(),
                steady: &r[steady] == "true",
                velocity_m_per_s: r[v].parse().unwrap_or(f64::NAN),
            }
        })
        .collect()
}

/// The issue's validation: the fine-sand preset, speed over A in [10, 50] deg and f in
/// [0.5, 1.5] Hz. The search, with at most 168 evaluations (1/10 of the 41 x 41 grid), is
/// within 0.5 % of the best steady speed along the wave of the stored grid (the sweep
/// engine's, not the optimiser's), and not above the grid's best by more than 0.5 % either.
///
/// ```text
/// cargo test --release -p nereis-optimize --test search -- --ignored fine_sand
/// ```
#[test]
#[ignore = "about a minute in release (168 fine-sand runs); run with --release -- --ignored"]
fn fine_sand_speed_matches_the_41_by_41_grid_with_a_tenth_of_the_evaluations() {
    let grid = stored_grid();
    assert_eq!(grid.len(), 41 * 41);
    let best = grid
        .iter()
        .filter(|p| p.steady)
        .max_by(|p, q| p.velocity_m_per_s.total_cmp(&q.velocity_m_per_s))
        .unwrap();
    let grid_best = best.velocity_m_per_s;
    assert!(grid_best > 0.0);
    let base = sand_file();
    let params = [
        Parameter::new("gait.amplitude_deg", 10.0, 50.0),
        Parameter::new("gait.frequency_hz", 0.5, 1.5),
    ];
    let budget = grid.len() / 10;
    for seed in [7, 8] {
        let result = optimize(
            &params,
            |x: &[f64]| Ok::<_, String>(gait(&base, x)),
            Objective::Speed,
            &[],
            &SearchOptions {
                seed,
                max_evaluations: budget,
                history: Some(std::env::temp_dir().join(format!("nereis-fine-sand-{seed}.csv"))),
                ..SearchOptions::default()
            },
        )
        .unwrap();
        assert!(result.evaluations <= budget, "{}", result.evaluations);
        assert!(
            (result.objective - grid_best).abs() <= 0.005 * grid_best,
            "seed {seed}: search {} m/s at {:?} vs grid {} m/s at A = {} deg, f = {} Hz",
            result.objective,
            result.best,
            grid_best,
            best.amplitude_deg,
            best.frequency_hz
        );
    }
}

/// Viscous law, ratio 2: the efficiency optimum over A in [10, 50] deg agrees with an 81-point
/// grid to 0.5 %, with at most 40 evaluations.
#[test]
fn viscous_efficiency_over_amplitude_matches_a_grid() {
    let base = Scenario::new(
        Law::Viscous {
            c_t: 0.44,
            c_n: 0.22,
        },
        GaitSpec::default(),
    );
    let points: Vec<Vec<f64>> = linspace(10.0, 50.0, 81)
        .into_iter()
        .map(|a| vec![a])
        .collect();
    let grid = grid_best(&base, &points, Objective::Efficiency);
    let result = optimize(
        &[Parameter::new("gait.amplitude_deg", 10.0, 50.0)],
        |x: &[f64]| Ok::<_, String>(gait(&base, x)),
        Objective::Efficiency,
        &[],
        &SearchOptions {
            max_evaluations: 40,
            ..SearchOptions::default()
        },
    )
    .unwrap();
    assert!(result.evaluations <= 40);
    assert!(
        (result.objective - grid).abs() <= 0.005 * grid,
        "search {} at {:?} vs grid {}",
        result.objective,
        result.best,
        grid
    );
}

/// The fine-sand file's gait at `A` (deg), f = 1 Hz: its steady velocity along the wave (m/s).
fn sand_velocity(base: &Scenario, amplitude_deg: f64) -> f64 {
    let s = gait(base, &[amplitude_deg]);
    s.run()
        .unwrap()
        .steady_metrics()
        .unwrap()
        .velocity_m_per_s()
}

/// The small search of the two tests below: 12 evaluations, 4 particles, seed 3.
fn small_search() -> SearchOptions {
    SearchOptions {
        seed: 3,
        max_evaluations: 12,
        particles: Some(4),
        ..SearchOptions::default()
    }
}

/// A small-budget speed search (12 evaluations) of the fine-sand file over A in [30, 50] deg
/// at f = 1 Hz, where the fastest travel either way is backwards (eel-like, about -0.060 m/s
/// at A = 50 deg) and the fastest forward one (polychaete-like, with the wave, about
/// 0.053 m/s) at A = 30 deg: by default the search returns a forward gait (velocity along the
/// wave > 0, the objective that velocity), at least 90 % as fast as the best forward point of
/// a 5-point grid and faster than every other gait of the grid (A >= 35 deg). The old
/// objective, `|f S_L|`, returned the backward gait at A = 50 deg (-216 m/h).
#[test]
fn a_small_speed_search_on_fine_sand_returns_a_forward_gait() {
    let base = sand_file();
    let grid: Vec<(f64, f64)> = linspace(30.0, 50.0, 5)
        .into_par_iter()
        .map(|a| (a, sand_velocity(&base, a)))
        .collect();
    let forward = grid.iter().map(|g| g.1).fold(f64::NEG_INFINITY, f64::max);
    let backward = grid.iter().map(|g| g.1).fold(f64::INFINITY, f64::min);
    // The box this test is about: the fastest gait either way goes backwards.
    assert!(forward > 0.0 && -backward > forward, "{grid:?}");
    let result = optimize(
        &[Parameter::new("gait.amplitude_deg", 30.0, 50.0)],
        |x: &[f64]| Ok::<_, String>(gait(&base, x)),
        Objective::Speed,
        &[],
        &small_search(),
    )
    .unwrap();
    let v = result.metrics.velocity_m_per_s;
    assert_eq!(result.direction, Direction::WithWave);
    assert!(v > 0.0, "backwards: {v} m/s at A = {:?} deg", result.best);
    assert_eq!(result.objective, v);
    assert!(v >= 0.9 * forward, "{v} m/s vs the grid's {forward} m/s");
    for (a, g) in grid.iter().filter(|g| g.0 >= 35.0) {
        assert!(v > *g, "{v} m/s at {:?} vs {g} m/s at A = {a}", result.best);
    }
}

/// The same search asked for travel against the wave returns the backward gait: velocity
/// along the wave < 0, the objective its magnitude, at least 90 % of the grid's fastest
/// backward point (A = 50 deg, the box's edge), at an amplitude above every forward gait of
/// the grid (A >= 45 deg).
#[test]
fn a_speed_search_against_the_wave_returns_a_backward_gait() {
    let base = sand_file();
    let backward = sand_velocity(&base, 50.0);
    assert!(backward < 0.0, "{backward}");
    let result = optimize(
        &[Parameter::new("gait.amplitude_deg", 30.0, 50.0)],
        |x: &[f64]| Ok::<_, String>(gait(&base, x)),
        Objective::Speed,
        &[],
        &SearchOptions {
            direction: Direction::AgainstWave,
            ..small_search()
        },
    )
    .unwrap();
    let v = result.metrics.velocity_m_per_s;
    assert_eq!(result.direction, Direction::AgainstWave);
    assert!(v < 0.0, "forwards: {v} m/s at A = {:?} deg", result.best);
    assert_eq!(result.objective, -v);
    assert!(
        v <= 0.9 * backward,
        "{v} m/s vs {backward} m/s at A = 50 deg"
    );
    assert!(result.best[0] >= 45.0, "{:?}", result.best);
}

/// The cost of transport is only defined along the asked direction: a gait that goes the
/// other way is infeasible (noted), so minimising it never returns a backward gait, and the
/// efficiency is signed like the velocity.
#[test]
fn the_objectives_are_measured_along_the_direction() {
    let forward = MetricSet::from_values({
        let mut v = [0.0; 13];
        v[2] = 0.05; // velocity_m_per_s
        v[4] = 0.05; // speed
        v[6] = 2.0; // efficiency
        v[10] = 3.0; // cost of transport
        v
    });
    let mut backward = forward;
    backward.velocity_m_per_s = -0.05;
    backward.efficiency = -2.0;
    let (with, against) = (Direction::WithWave, Direction::AgainstWave);
    assert_eq!(Objective::Speed.value(&forward, with), 0.05);
    assert_eq!(Objective::Speed.value(&backward, with), -0.05);
    assert_eq!(Objective::Speed.value(&backward, against), 0.05);
    assert_eq!(Objective::Efficiency.value(&backward, with), -2.0);
    assert_eq!(Objective::Efficiency.value(&backward, against), 2.0);
    assert_eq!(Objective::CostOfTransport.value(&forward, with), 3.0);
    assert!(
        Objective::CostOfTransport
            .value(&backward, with)
            .is_infinite()
    );
    assert_eq!(Objective::CostOfTransport.value(&backward, against), 3.0);
    assert_eq!(Direction::default(), with);
    for d in [with, against] {
        assert_eq!(Direction::from_name(d.name()).unwrap(), d);
    }
    let e = Direction::from_name("forwards").unwrap_err();
    assert!(
        matches!(e, OptimizeError::UnknownDirection { .. })
            && e.to_string().contains("with-wave")
            && e.to_string().contains("against-wave"),
        "{e}"
    );
}

fn quick() -> Scenario {
    let mut s = Scenario::new(
        Law::Viscous {
            c_t: 0.44,
            c_n: 0.22,
        },
        GaitSpec::default(),
    );
    s.robot.links = 5;
    s.simulation.model = ModelKind::QuasiStatic;
    s
}

/// On the viscous law with `c_T = 2 c_N` every gait travels with its wave, so asking for the
/// cheapest gait against it finds none: each candidate is infeasible, and the error says why.
#[test]
fn no_gait_moving_the_asked_way_is_a_typed_error_that_says_so() {
    let base = quick();
    let err = optimize(
        &[Parameter::new("a", 10.0, 50.0)],
        |x: &[f64]| Ok::<_, String>(gait(&base, x)),
        Objective::CostOfTransport,
        &[],
        &SearchOptions {
            direction: Direction::AgainstWave,
            max_evaluations: 10,
            particles: Some(4),
            ..SearchOptions::default()
        },
    )
    .unwrap_err();
    match &err {
        OptimizeError::NoFeasiblePoint { last, .. } => {
            assert!(
                last.contains("cost-of-transport") && last.contains("against-wave"),
                "{err}"
            );
        }
        other => panic!("{other}"),
    }
}

#[test]
fn equal_seeds_give_equal_searches_and_a_resumed_search_ends_where_a_whole_one_does() {
    let base = quick();
    let params = [
        Parameter::new("a", 10.0, 50.0),
        Parameter::new("f", 0.5, 1.5),
    ];
    let dir = std::env::temp_dir().join(format!("nereis-optimize-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("history.csv");
    let sims = AtomicUsize::new(0);
    let build = |x: &[f64]| {
        sims.fetch_add(1, Ordering::SeqCst);
        Ok::<_, String>(gait(&base, x))
    };
    let options = SearchOptions {
        seed: 3,
        max_evaluations: 60,
        history: Some(path.clone()),
        ..SearchOptions::default()
    };
    let first = optimize(&params, build, Objective::CostOfTransport, &[], &options).unwrap();
    let whole = sims.swap(0, Ordering::SeqCst);
    assert_eq!(whole, first.evaluations);
    let again = optimize(&params, build, Objective::CostOfTransport, &[], &options).unwrap();
    assert_eq!(first.best, again.best);
    assert_eq!(first.objective, again.objective);
    sims.store(0, Ordering::SeqCst);

    // Kill the log halfway (and leave a partial line), then resume.
    let rows = read_history(&path, &params).unwrap();
    assert_eq!(rows.len(), first.evaluations);
    let text = std::fs::read_to_string(&path).unwrap();
    let keep = 1 + rows.len() / 2;
    let mut cut: String = text.lines().take(keep).collect::<Vec<_>>().join("\n");
    cut.push_str("\n17,swarm,0.3");
    std::fs::write(&path, cut).unwrap();
    let resumed = optimize(
        &params,
        build,
        Objective::CostOfTransport,
        &[],
        &SearchOptions {
            resume: true,
            ..options.clone()
        },
    )
    .unwrap();
    assert_eq!(resumed.best, first.best);
    assert_eq!(resumed.objective, first.objective);
    assert_eq!(resumed.evaluations, first.evaluations);
    // Only the points missing from the log were simulated.
    assert_eq!(sims.load(Ordering::SeqCst), first.evaluations - (keep - 1));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_best_point_meets_the_constraints_and_impossible_ones_are_reported() {
    let base = quick();
    let params = [Parameter::new("a", 10.0, 50.0)];
    let free = optimize(
        &params,
        |x: &[f64]| Ok::<_, String>(gait(&base, x)),
        Objective::Speed,
        &[],
        &SearchOptions::default(),
    )
    .unwrap();
    let cap = 0.5 * free.metrics.power_w;
    let c = Constraint::parse(&format!("power_w <= {cap}")).unwrap();
    let bound = optimize(
        &params,
        |x: &[f64]| Ok::<_, String>(gait(&base, x)),
        Objective::Speed,
        std::slice::from_ref(&c),
        &SearchOptions::default(),
    )
    .unwrap();
    assert!(bound.metrics.power_w <= cap);
    assert!(bound.objective < free.objective);
    let impossible = Constraint::parse("power_w<=-1").unwrap();
    let err = optimize(
        &params,
        |x: &[f64]| Ok::<_, String>(gait(&base, x)),
        Objective::Speed,
        &[impossible],
        &SearchOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(err, OptimizeError::NoFeasiblePoint { .. }),
        "{err}"
    );
}

#[test]
fn bad_inputs_are_typed_errors() {
    let base = quick();
    let build = |x: &[f64]| Ok::<_, String>(gait(&base, x));
    let o = SearchOptions::default();
    let e = optimize(
        &[Parameter::new("a", 5.0, 5.0)],
        build,
        Objective::Speed,
        &[],
        &o,
    );
    assert!(matches!(e, Err(OptimizeError::InvalidParameter { .. })));
    let e = optimize(&[], build, Objective::Speed, &[], &o);
    assert!(matches!(e, Err(OptimizeError::InvalidParameter { .. })));
    assert!(matches!(
        Constraint::parse("speed < 3"),
        Err(OptimizeError::InvalidConstraint { .. })
    ));
    let e = Constraint::parse("warp_factor <= 3").unwrap_err();
    assert!(e.to_string().contains("power_w"), "{e}");
    assert!(Objective::from_name("fastest").is_err());
}

#[test]
fn cost_of_transport_is_power_over_weight_times_speed() {
    // model page §8 by hand: 11 links of 33 g, P = 1 mW, v = 1 cm/s.
    let cot = nereis_optimize::cost_of_transport(1e-3, 11.0 * 0.033, -0.01);
    approx::assert_relative_eq!(cot, 1e-3 / (0.363 * 9.81 * 0.01), max_relative = 1e-12);
    assert!(nereis_optimize::cost_of_transport(1e-3, 0.363, 0.0).is_infinite());
}

/// A run that hits the cycle cap with a settled objective is judged on the mean of its last
/// cycles (noted, `steady: false`), which agrees with the same gait's steady cycle; with
/// `settle_cycles = 0` such runs are infeasible. (The steady criterion is made unreachable:
/// 100 agreeing comparisons within an 8-cycle cap.)
#[test]
fn a_capped_run_with_a_settled_objective_is_judged_on_its_last_cycles() {
    let steady = quick();
    let mut capped = quick();
    capped.simulation.max_cycles = 8;
    capped.simulation.consecutive = 100;
    let params = [Parameter::new("a", 20.0, 40.0)];
    let options = SearchOptions {
        max_evaluations: 10,
        particles: Some(5),
        swarm_fraction: 1.0,
        ..SearchOptions::default()
    };
    let result = optimize(
        &params,
        |x: &[f64]| Ok::<_, String>(gait(&capped, x)),
        Objective::Speed,
        &[],
        &options,
    )
    .unwrap();
    assert!(!result.steady);
    assert!(result.history.iter().all(|e| e.settled() && e.feasible));
    assert_eq!(result.metrics.cycles, 8.0);
    let s = gait(&steady, &result.best);
    let reference = MetricSet::from_outcome(&s, &s.run().unwrap()).unwrap();
    approx::assert_relative_eq!(
        result.objective,
        reference.velocity_m_per_s,
        max_relative = 1e-3
    );
    approx::assert_relative_eq!(
        result.metrics.power_w,
        reference.power_w,
        max_relative = 1e-3
    );
    let err = optimize(
        &params,
        |x: &[f64]| Ok::<_, String>(gait(&capped, x)),
        Objective::Speed,
        &[],
        &SearchOptions {
            settle_cycles: 0,
            ..options.clone()
        },
    )
    .unwrap_err();
    assert!(
        matches!(err, OptimizeError::NoFeasiblePoint { .. }),
        "{err}"
    );
    let err = optimize(
        &params,
        |x: &[f64]| Ok::<_, String>(gait(&capped, x)),
        Objective::Speed,
        &[],
        &SearchOptions {
            settle_rtol: f64::NAN,
            ..options
        },
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            OptimizeError::InvalidOption {
                name: "settle_rtol",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn the_mean_of_the_last_cycles_averages_and_spreads_each_metric() {
    let cycle = |v: f64, p: f64| {
        let mut values = [0.0; 13];
        values[2] = v;
        values[5] = p;
        values[12] = 1.0;
        MetricSet::from_values(values)
    };
    let cycles = [cycle(9.0, 9.0), cycle(-0.01, 1.0), cycle(-0.03, 3.0)];
    let (mean, spread) = MetricSet::mean_of_last(&cycles, 2, 0.5).unwrap();
    approx::assert_relative_eq!(mean.velocity_m_per_s, -0.02, max_relative = 1e-12);
    approx::assert_relative_eq!(mean.speed_m_per_s, 0.02, max_relative = 1e-12);
    approx::assert_relative_eq!(mean.power_w, 2.0, max_relative = 1e-12);
    approx::assert_relative_eq!(
        mean.cost_of_transport,
        2.0 / (0.5 * nereis::friction::STANDARD_GRAVITY * 0.02),
        max_relative = 1e-12
    );
    approx::assert_relative_eq!(spread[2], 0.02, max_relative = 1e-12);
    approx::assert_relative_eq!(spread[5], 2.0, max_relative = 1e-12);
    assert!(MetricSet::mean_of_last(&cycles, 0, 0.5).is_none());
    assert!(MetricSet::mean_of_last(&cycles, 4, 0.5).is_none());
}
