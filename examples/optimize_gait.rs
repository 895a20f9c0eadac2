//! The fastest and the most efficient forward gait (A, f) for each Table I preset, and the
//! issue's check of the search against the dense 41 x 41 grid on the fine-sand preset.
//!
//! ```text
//! cargo run --release --example optimize_gait            # 41 x 41 grid (1681 runs)
//! cargo run --release --example optimize_gait -- --fast  # 11 x 11 grid
//! ```
//!
//! Writes `out/optimize_gait/`: `optima.csv` (the table), `optima.svg` (the optima in the
//! (A, f) plane), `history-PRESET-OBJECTIVE.csv` (every evaluation), `grid.csv`,
//! `speed_grid.svg` (the grid's speed), `search_path.svg` (the search's points over the same
//! box), `convergence.svg` (best speed over evaluations).

use std::fmt::Write as _;
use std::path::Path;

use nereis::friction::Preset;
use nereis::metrics::{Axis, GaitSpec, Grid, Law, RunOptions, Scenario, Sweep};
use nereis::optimize::{Objective, Parameter, SearchOptions, SearchResult, optimize};
use nereis_paper::plot::{self, HeatmapSpec, LineSpec, Series};

fn base(preset: Preset) -> Scenario {
    Scenario::new(
        Law::Preset {
            name: preset.name().into(),
        },
        GaitSpec::default(),
    )
}

fn search(
    preset: Preset,
    objective: Objective,
    out: &Path,
) -> Result<SearchResult, Box<dyn std::error::Error>> {
    let b = base(preset);
    let params = [
        Parameter::new("gait.amplitude_deg", 10.0, 50.0),
        Parameter::new("gait.frequency_hz", 0.5, 1.5),
    ];
    Ok(optimize(
        &params,
        |x: &[f64]| -> Result<Scenario, String> {
            let mut s = b.clone();
            s.gait.amplitude_deg = x[0];
            s.gait.frequency_hz = x[1];
            Ok(s)
        },
        objective,
        &[],
        &SearchOptions {
            seed: 1,
            max_evaluations: 168,
            history: Some(out.join(format!(
                "history-{}-{}.csv",
                preset.name(),
                objective.name()
            ))),
            ..SearchOptions::default()
        },
    )?)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let fast = std::env::args().any(|a| a == "--fast");
    let out = Path::new("out/optimize_gait");
    std::fs::create_dir_all(out)?;
    let mut table = String::from(
        "preset,objective,amplitude_deg,frequency_hz,velocity_m_per_h,efficiency,cost_of_transport,evaluations\n",
    );
    println!(
        "{:<38} {:<11} {:>7} {:>7} {:>9} {:>10} {:>8} {:>5}",
        "preset", "objective", "A deg", "f Hz", "v m/h", "eta", "COT", "evals"
    );
    let mut fastest = Vec::new();
    let mut efficient = Vec::new();
    let mut sand_speed = None;
    for preset in Preset::ALL {
        for objective in [Objective::Speed, Objective::Efficiency] {
            let r = search(preset, objective, out)?;
            let m = &r.metrics;
            println!(
                "{:<38} {:<11} {:>7.2} {:>7.3} {:>9.2} {:>10.4e} {:>8.3} {:>5}",
                preset.name(),
                objective.name(),
                r.best[0],
                r.best[1],
                m.velocity_m_per_h,
                m.efficiency,
                m.cost_of_transport,
                r.evaluations
            );
            writeln!(
                table,
                "{},{},{},{},{},{},{},{}",
                preset.name(),
                objective.name(),
                r.best[0],
                r.best[1],
                m.velocity_m_per_h,
                m.efficiency,
                m.cost_of_transport,
                r.evaluations
            )?;
            let p = (r.best[0], r.best[1]);
            match objective {
                Objective::Speed => fastest.push(p),
                _ => efficient.push(p),
            }
            if preset == Preset::FineSandSingleBladeTransverse && objective == Objective::Speed {
                sand_speed = Some(r);
            }
        }
    }
    std::fs::write(out.join("optima.csv"), table)?;
    plot::line_plot(
        out.join("optima.svg"),
        &LineSpec {
            title: "Optimal forward gaits on the Table I presets".into(),
            x_label: "amplitude A (deg)".into(),
            y_label: "frequency f (Hz)".into(),
            series: vec![
                Series {
                    name: "fastest".into(),
                    points: fastest,
                    markers: true,
                },
                Series {
                    name: "most efficient".into(),
                    points: efficient,
                    markers: true,
                },
            ],
            x_range: Some((10.0, 50.0)),
            y_range: Some((0.5, 1.5)),
            ..LineSpec::default()
        },
    )?;

    // The check against the dense grid (fine sand, single blade, transverse; speed).
    let r = sand_speed.ok_or("no fine-sand search")?;
    let n = if fast { 11 } else { 41 };
    let sweep = Sweep::new(
        base(Preset::FineSandSingleBladeTransverse),
        Grid::new(vec![
            Axis::linspace("gait.frequency_hz", 0.5, 1.5, n),
            Axis::linspace("gait.amplitude_deg", 10.0, 50.0, n),
        ]),
    )?;
    let rows = sweep.run(&RunOptions::default())?;
    let mut csv = Vec::new();
    nereis::metrics::write_csv(&sweep.grid, &rows, &mut csv)?;
    std::fs::write(out.join("grid.csv"), csv)?;
    let speed = |i: usize| {
        rows[i]
            .metrics
            .filter(|_| rows[i].steady)
            .map_or(f64::NAN, |m| m.velocity_m_per_s.abs())
    };
    let grid_best = (0..rows.len())
        .map(speed)
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let gap = (grid_best - r.objective) / grid_best;
    println!(
        "fine sand, speed: search {:.6} m/s at A = {:.3} deg, f = {:.4} Hz in {} evaluations; \
         {n} x {n} grid best {:.6} m/s ({} runs); the search is {:.3} % {} the grid's best \
         with {:.1} % of its evaluations",
        r.objective,
        r.best[0],
        r.best[1],
        r.evaluations,
        grid_best,
        rows.len(),
        100.0 * gap.abs(),
        if gap > 0.0 { "below" } else { "above" },
        100.0 * r.evaluations as f64 / rows.len() as f64
    );
    let amps: Vec<f64> = (0..n)
        .map(|i| 10.0 + 40.0 * i as f64 / (n - 1) as f64)
        .collect();
    let freqs: Vec<f64> = (0..n).map(|i| 0.5 + i as f64 / (n - 1) as f64).collect();
    let z: Vec<Vec<f64>> = (0..n)
        .map(|j| (0..n).map(|i| 3600.0 * speed(j * n + i)).collect())
        .collect();
    plot::heatmap(
        out.join("speed_grid.svg"),
        &HeatmapSpec {
            title: format!("Fine sand: speed over the {n} x {n} grid"),
            x_label: "amplitude A (deg)".into(),
            y_label: "frequency f (Hz)".into(),
            colorbar_label: "speed (m/h)".into(),
            x: amps,
            y: freqs,
            z,
            ..HeatmapSpec::default()
        },
    )?;
    let path: Vec<(f64, f64)> = r.history.iter().map(|e| (e.point[0], e.point[1])).collect();
    plot::line_plot(
        out.join("search_path.svg"),
        &LineSpec {
            title: "Search path (same box as speed_grid.svg)".into(),
            x_label: "amplitude A (deg)".into(),
            y_label: "frequency f (Hz)".into(),
            series: vec![
                Series {
                    name: "evaluations, in order".into(),
                    points: path,
                    markers: true,
                },
                Series {
                    name: "best".into(),
                    points: vec![(r.best[0], r.best[1])],
                    markers: true,
                },
            ],
            x_range: Some((10.0, 50.0)),
            y_range: Some((0.5, 1.5)),
            ..LineSpec::default()
        },
    )?;
    let mut best = f64::NEG_INFINITY;
    let conv: Vec<(f64, f64)> = r
        .history
        .iter()
        .map(|e| {
            if e.feasible {
                best = best.max(3600.0 * e.objective);
            }
            (e.index as f64 + 1.0, best)
        })
        .filter(|p| p.1.is_finite())
        .collect();
    plot::line_plot(
        out.join("convergence.svg"),
        &LineSpec {
            title: "Best speed over evaluations (fine sand)".into(),
            x_label: "evaluations".into(),
            y_label: "best speed (m/h)".into(),
            series: vec![
                Series {
                    name: "search".into(),
                    points: conv,
                    markers: false,
                },
                Series {
                    name: format!("{n} x {n} grid best"),
                    points: vec![
                        (1.0, 3600.0 * grid_best),
                        (r.evaluations as f64, 3600.0 * grid_best),
                    ],
                    markers: false,
                },
            ],
            legend: plot::LegendPosition::LowerRight,
            ..LineSpec::default()
        },
    )?;
    println!("wrote {}", out.display());
    Ok(())
}
