//! The paper's experiments (model page §6) as reusable studies.
//!
//! Each study runs a grid of steady-state simulations through [`crate::metrics`] sweeps (in
//! parallel, results in grid order), keeps the rows, writes them as CSV with units in the header,
//! draws the paper's figures with [`crate::plot`], and feeds [`claims`], which checks every item
//! of model page §6 against the numbers computed here.
//!
//! | study | paper | what varies |
//! |---|---|---|
//! | [`RatioStudy`] (viscous) | Fig. 6, items 1-2, 6-7 | `c_T / c_N` in [1/4, 4] (the smaller one 0.22 kg/s) x `A` |
//! | [`RatioStudy`] (Coulomb) | Fig. 7, items 3, 6-7 | `mu_T / mu_N` in [1/4, 4] (the smaller one 0.22) x `A` |
//! | [`SandStudy`] | Figs. 5, 14, item 4 | `A` x `f` on fine sand (Table I, single blade, transverse) |
//! | [`BladeStudy`] | item 5 | transverse vs longitudinal blades x `A` |
//! | [`TurningStudy`] | Fig. 4, item 8 | `psi` of the turning gait; rotation and parking gaits |
//!
//! All runs use the 11-link prototype, `f = 1 Hz` (except the `A x f` study),
//! `phi_lag = 2 pi / 11` and the dynamic model at its default accuracy.
//!
//! ```no_run
//! use nereis_paper::paper::{RatioLaw, RatioStudy, Resolution};
//! let study = RatioStudy::run(RatioLaw::Viscous, &Resolution::fast(), None).unwrap();
//! study.write("out/viscous_fig6").unwrap();
//! ```

use std::path::Path;

use crate::dynamics::Locomotor;
use crate::friction::{Preset, STANDARD_GRAVITY};
use crate::gaits::GaitKind;
use crate::metrics::{
    Axis, GaitSpec, Grid, Law, MetricsError, Progress, Row, RowMetrics, RunOptions, Scenario,
    SimulationSpec, SteadyOptions, Substrate, Sweep, write_csv,
};
use crate::plot::{
    self, ColorMap, ContourLevel, HeatmapSpec, LineSpec, Series, TrajectoryPath, TrajectorySpec,
};

/// What can go wrong running or writing a study.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PaperError {
    /// A sweep or scenario failed as a whole.
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    /// A figure could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    /// A simulation failed.
    #[error(transparent)]
    Dynamics(#[from] crate::dynamics::ChainError),
    /// A friction fit failed.
    #[error(transparent)]
    Friction(#[from] crate::friction::FrictionError),
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> PaperError + '_ {
    move |source| PaperError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// How finely the studies sample their grids.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resolution {
    /// Ratios per side of 1 in the ratio studies: `4^(k/n)` for `k = -n..=n` (`2n + 1` values).
    pub ratios_per_side: usize,
    /// Amplitudes from 10 to 50 deg in the ratio and blade studies.
    pub amplitudes: usize,
    /// Amplitudes of the fine-sand `A x f` study (from 10 to 50 deg).
    pub sand_amplitudes: usize,
    /// Frequencies of the fine-sand study (from 0.5 to 1.5 Hz).
    pub sand_frequencies: usize,
}

impl Resolution {
    /// The full grids of the figures: 21 ratios x 9 amplitudes, 5 x 5 on sand.
    pub fn full() -> Self {
        Self {
            ratios_per_side: 10,
            amplitudes: 9,
            sand_amplitudes: 5,
            sand_frequencies: 5,
        }
    }
    /// A coarse grid on the same code path (CI's `--fast`): 7 ratios x 5 amplitudes, 3 x 3 on sand.
    pub fn fast() -> Self {
        Self {
            ratios_per_side: 3,
            amplitudes: 5,
            sand_amplitudes: 3,
            sand_frequencies: 3,
        }
    }
}

fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![a];
    }
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect()
}

/// Cycle cap of the studies' steady-state detection. Near the `S_L = 0` boundary of the Coulomb
/// study the heading relaxes slowly (tens of cycles) although the stride settles within a few.
pub const STUDY_MAX_CYCLES: usize = 100;

/// Absolute tolerances of the fine-sand studies' steady-state detection. On fine sand some gaits
/// settle on a stick-slip pattern that repeats every 3-4 cycles: the stride agrees between cycles to
/// 3e-5 relative, but the lateral displacement alternates by up to 1.3e-5 m (3.4e-5 body lengths)
/// and the heading change by up to 3.1e-4 rad (0.018 deg, at A = 50 deg, f = 1.5 Hz), above the
/// metrics defaults (1e-6). These tolerances are still far below what the studies report (strides
/// of millimetres, turning rates of degrees per cycle). The friction-ratio studies keep the
/// defaults (their item 1 needs strides resolved to 1e-6 body lengths).
pub const SAND_STRIDE_TOLERANCE_BODY_LENGTHS: f64 = 1e-4;

/// Heading tolerance of the fine-sand studies (rad per cycle, 0.029 deg); see
/// [`SAND_STRIDE_TOLERANCE_BODY_LENGTHS`].
pub const SAND_HEADING_TOLERANCE_RAD: f64 = 5e-4;

fn study_steady() -> SteadyOptions {
    SteadyOptions {
        max_cycles: STUDY_MAX_CYCLES,
        ..SteadyOptions::default()
    }
}

fn sand_steady() -> SteadyOptions {
    SteadyOptions {
        atol_heading: SAND_HEADING_TOLERANCE_RAD,
        atol_stride: SAND_STRIDE_TOLERANCE_BODY_LENGTHS,
        ..study_steady()
    }
}

fn sweep(
    base: Scenario,
    axes: Vec<Axis>,
    progress: Option<&(dyn Fn(Progress) + Sync)>,
) -> Result<(Grid, Vec<Row>), PaperError> {
    let grid = Grid::new(axes);
    let sweep = Sweep::new(base, grid.clone())?;
    let rows = sweep.run(&RunOptions {
        threads: None,
        shard: None,
        progress,
        ..RunOptions::default()
    })?;
    Ok((grid, rows))
}

fn write_rows(dir: &Path, name: &str, grid: &Grid, rows: &[Row]) -> Result<(), PaperError> {
    let path = dir.join(name);
    let file = std::fs::File::create(&path).map_err(io(&path))?;
    write_csv(grid, rows, std::io::BufWriter::new(file))?;
    Ok(())
}

fn metric(row: &Row, f: impl Fn(&RowMetrics) -> f64) -> f64 {
    match (&row.metrics, row.steady) {
        (Some(m), true) => f(m),
        _ => f64::NAN,
    }
}

/// The friction family of a [`RatioStudy`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RatioLaw {
    /// Viscous law (3); the smaller coefficient is 0.22 kg/s.
    Viscous,
    /// Coulomb box law (4); the smaller coefficient is 0.22.
    Coulomb,
}

impl RatioLaw {
    fn name(self) -> &'static str {
        match self {
            Self::Viscous => "viscous",
            Self::Coulomb => "Coulomb",
        }
    }
    fn symbol(self) -> &'static str {
        match self {
            Self::Viscous => "c_T / c_N",
            Self::Coulomb => "mu_T / mu_N",
        }
    }
}

/// Stride, power, efficiency and head-link force over friction ratio x amplitude (Figs. 6-8).
#[derive(Clone, Debug)]
pub struct RatioStudy {
    /// The law family.
    pub law: RatioLaw,
    /// Ratios, ascending, symmetric in log about 1 (index `n` is the ratio 1).
    pub ratios: Vec<f64>,
    /// Amplitudes (deg), ascending.
    pub amplitudes_deg: Vec<f64>,
    grid: Grid,
    /// Rows in grid order: ratio-major, `index = ratio_index * amplitudes + amplitude_index`.
    pub rows: Vec<Row>,
}

impl RatioStudy {
    /// Run the study on the 11-link robot at 1 Hz, one wavelength along the body.
    pub fn run(
        law: RatioLaw,
        res: &Resolution,
        progress: Option<&(dyn Fn(Progress) + Sync)>,
    ) -> Result<Self, PaperError> {
        let n = res.ratios_per_side as i32;
        let ratios: Vec<f64> = (-n..=n)
            .map(|k| 4f64.powf(k as f64 / n.max(1) as f64))
            .collect();
        let amplitudes_deg = linspace(10.0, 50.0, res.amplitudes);
        let base = Scenario {
            substrate: match law {
                RatioLaw::Viscous => Law::Viscous {
                    c_t: 0.22,
                    c_n: 0.22,
                },
                RatioLaw::Coulomb => Law::CoulombBox {
                    mu_t: 0.22,
                    mu_n: 0.22,
                },
            }
            .into(),
            // The default steps resolve strides and power to < 0.2 %; the head-link force is the
            // small mean of a large oscillating force and needs finer steps (viscous: 1.6 % off
            // at the default 32 steps, 0.02 % at 256).
            simulation: SimulationSpec {
                steps_per_cycle: Some(RATIO_STUDY_STEPS),
                ..SimulationSpec::default()
            }
            .with_steady(study_steady()),
            ..Scenario::default()
        };
        let (grid, rows) = sweep(
            base,
            vec![
                Axis::closure("law.ratio", ratios.clone(), |s, r| s.substrate.set_ratio(r)),
                Axis::new("gait.amplitude_deg", amplitudes_deg.clone()),
            ],
            progress,
        )?;
        Ok(Self {
            law,
            ratios,
            amplitudes_deg,
            grid,
            rows,
        })
    }

    /// Index of the ratio 1.
    pub fn unit_index(&self) -> usize {
        self.ratios.len() / 2
    }

    /// The row at ratio index `r` and amplitude index `a`.
    pub fn row(&self, r: usize, a: usize) -> &Row {
        &self.rows[r * self.amplitudes_deg.len() + a]
    }

    /// A steady metric at `(r, a)`, NaN where the point failed or did not settle.
    pub fn value(&self, r: usize, a: usize, f: impl Fn(&RowMetrics) -> f64) -> f64 {
        metric(self.row(r, a), f)
    }

    /// `z[a][r]` of a metric, for a heat map.
    pub fn table(&self, f: impl Fn(&RowMetrics) -> f64 + Copy) -> Vec<Vec<f64>> {
        (0..self.amplitudes_deg.len())
            .map(|a| {
                (0..self.ratios.len())
                    .map(|r| self.value(r, a, f))
                    .collect()
            })
            .collect()
    }

    /// Write `results.csv` and the figures (stride with the `S_L = 0` line, power, efficiency,
    /// head-link force) into `dir`.
    pub fn write(&self, dir: impl AsRef<Path>) -> Result<(), PaperError> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        write_rows(dir, "results.csv", &self.grid, &self.rows)?;
        let x_label = format!("friction ratio {}", self.law.symbol());
        let name = self.law.name();
        let map = |file: &str,
                   title: String,
                   label: &str,
                   z: Vec<Vec<f64>>,
                   color_map: ColorMap,
                   zero: bool| {
            let spec = HeatmapSpec {
                title,
                x_label: x_label.clone(),
                y_label: "amplitude A (deg)".into(),
                colorbar_label: label.into(),
                x: self.ratios.clone(),
                y: self.amplitudes_deg.clone(),
                z,
                log_x: true,
                color_map,
                contours: if zero {
                    vec![ContourLevel {
                        level: 0.0,
                        label: Some("S_L = 0".into()),
                    }]
                } else {
                    vec![]
                },
                ..HeatmapSpec::default()
            };
            plot::heatmap(dir.join(file), &spec)
        };
        map(
            "stride.svg",
            format!("Stride length, {name} friction"),
            "stride S_L (mm/cycle)",
            self.table(|m| m.stride_m * 1e3),
            ColorMap::Diverging,
            true,
        )?;
        map(
            "power.svg",
            format!("Average power, {name} friction"),
            "power P (mW)",
            self.table(|m| m.power_w * 1e3),
            ColorMap::Sequential,
            false,
        )?;
        map(
            "efficiency.svg",
            format!("Efficiency k|S_L|/P, {name} friction"),
            "efficiency (-)",
            self.table(|m| m.efficiency.abs()),
            ColorMap::Sequential,
            false,
        )?;
        map(
            "head_force.svg",
            format!("Head-link force, {name} friction"),
            "F_h (mN)",
            self.table(|m| m.head_force_n * 1e3),
            ColorMap::Diverging,
            false,
        )?;
        Ok(())
    }
}

/// Stride length and mean velocity on fine sand over amplitude x frequency (Figs. 5 and 14).
#[derive(Clone, Debug)]
pub struct SandStudy {
    /// Amplitudes (deg).
    pub amplitudes_deg: Vec<f64>,
    /// Frequencies (Hz).
    pub frequencies_hz: Vec<f64>,
    grid: Grid,
    /// Rows, amplitude-major.
    pub rows: Vec<Row>,
}

impl SandStudy {
    /// Run on the single-blade transverse fine-sand preset.
    pub fn run(
        res: &Resolution,
        progress: Option<&(dyn Fn(Progress) + Sync)>,
    ) -> Result<Self, PaperError> {
        let amplitudes_deg = if res.sand_amplitudes == 3 {
            vec![20.0, 30.0, 40.0]
        } else {
            linspace(10.0, 50.0, res.sand_amplitudes)
        };
        let frequencies_hz = linspace(0.5, 1.5, res.sand_frequencies);
        let base = Scenario {
            substrate: Substrate::preset(Preset::FineSandSingleBladeTransverse.name()),
            simulation: SimulationSpec::default().with_steady(sand_steady()),
            ..Scenario::default()
        };
        let (grid, rows) = sweep(
            base,
            vec![
                Axis::new("gait.amplitude_deg", amplitudes_deg.clone()),
                Axis::new("gait.frequency_hz", frequencies_hz.clone()),
            ],
            progress,
        )?;
        Ok(Self {
            amplitudes_deg,
            frequencies_hz,
            grid,
            rows,
        })
    }

    /// A steady metric at amplitude index `a`, frequency index `f`.
    pub fn value(&self, a: usize, f: usize, m: impl Fn(&RowMetrics) -> f64) -> f64 {
        metric(&self.rows[a * self.frequencies_hz.len() + f], m)
    }

    fn table(&self, m: impl Fn(&RowMetrics) -> f64 + Copy) -> Vec<Vec<f64>> {
        (0..self.amplitudes_deg.len())
            .map(|a| {
                (0..self.frequencies_hz.len())
                    .map(|f| self.value(a, f, m))
                    .collect()
            })
            .collect()
    }

    /// Write `results.csv`, `stride.svg` (Fig. 5) and `velocity.svg` (Fig. 14) into `dir`.
    pub fn write(&self, dir: impl AsRef<Path>) -> Result<(), PaperError> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        write_rows(dir, "results.csv", &self.grid, &self.rows)?;
        let map = |file: &str, title: &str, label: &str, z: Vec<Vec<f64>>| {
            let spec = HeatmapSpec {
                title: title.into(),
                x_label: "frequency f (Hz)".into(),
                y_label: "amplitude A (deg)".into(),
                colorbar_label: label.into(),
                x: self.frequencies_hz.clone(),
                y: self.amplitudes_deg.clone(),
                z,
                color_map: ColorMap::Diverging,
                contours: vec![ContourLevel {
                    level: 0.0,
                    label: Some("S_L = 0".into()),
                }],
                ..HeatmapSpec::default()
            };
            plot::heatmap(dir.join(file), &spec)
        };
        map(
            "stride.svg",
            "Stride length on fine sand (single blade, transverse)",
            "stride S_L (mm/cycle)",
            self.table(|m| m.stride_m * 1e3),
        )?;
        map(
            "velocity.svg",
            "Mean velocity on fine sand (single blade, transverse)",
            "velocity f S_L (m/h)",
            self.table(|m| m.velocity_m_per_h),
        )?;
        Ok(())
    }
}

/// Transverse versus longitudinal blades over amplitude (model page §6 item 5).
#[derive(Clone, Debug)]
pub struct BladeStudy {
    /// Amplitudes (deg).
    pub amplitudes_deg: Vec<f64>,
    grid: Grid,
    /// Rows: transverse first (all amplitudes), then longitudinal.
    pub rows: Vec<Row>,
}

impl BladeStudy {
    /// Run both single-blade mountings at 1 Hz.
    pub fn run(
        res: &Resolution,
        progress: Option<&(dyn Fn(Progress) + Sync)>,
    ) -> Result<Self, PaperError> {
        let amplitudes_deg = linspace(10.0, 50.0, res.amplitudes);
        let presets = [
            Preset::FineSandSingleBladeTransverse.name(),
            Preset::FineSandSingleBladeLongitudinal.name(),
        ];
        let (grid, rows) = sweep(
            Scenario {
                substrate: Substrate::preset(presets[0]),
                simulation: SimulationSpec::default().with_steady(sand_steady()),
                ..Scenario::default()
            },
            vec![
                Axis::names("substrate.preset", presets),
                Axis::new("gait.amplitude_deg", amplitudes_deg.clone()),
            ],
            progress,
        )?;
        Ok(Self {
            amplitudes_deg,
            grid,
            rows,
        })
    }

    /// Steady stride (m) at amplitude index `a`, transverse (`longitudinal = false`) or not.
    pub fn stride(&self, longitudinal: bool, a: usize) -> f64 {
        metric(
            &self.rows[usize::from(longitudinal) * self.amplitudes_deg.len() + a],
            |m| m.stride_m,
        )
    }

    /// Write `results.csv` and `stride.svg` into `dir`.
    pub fn write(&self, dir: impl AsRef<Path>) -> Result<(), PaperError> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        write_rows(dir, "results.csv", &self.grid, &self.rows)?;
        let series = |name: &str, longitudinal: bool| Series {
            name: name.into(),
            points: self
                .amplitudes_deg
                .iter()
                .enumerate()
                .map(|(a, &x)| (x, self.stride(longitudinal, a) * 1e3))
                .collect(),
            markers: true,
        };
        let spec = LineSpec {
            title: "Blade orientation on fine sand (single blade, f = 1 Hz)".into(),
            x_label: "amplitude A (deg)".into(),
            y_label: "stride S_L (mm/cycle)".into(),
            series: vec![
                series("transverse (mu_T/mu_N = 0.88/0.73)", false),
                series("longitudinal (mu_T/mu_N = 0.73/0.88)", true),
            ],
            ..LineSpec::default()
        };
        plot::line_plot(dir.join("stride.svg"), &spec)?;
        Ok(())
    }
}

/// The turning, rotation and parking gaits on fine sand (Fig. 4, model page §6 item 8).
#[derive(Clone, Debug)]
pub struct TurningStudy {
    /// `(psi in deg, heading change in deg per cycle)` of the turning gait, as sampled.
    pub turning: Vec<(f64, f64)>,
    /// The smallest offset `psi` (deg) at which the heading change reaches 3.2 deg per cycle in
    /// magnitude (linear interpolation of the signed heading change between samples), if the
    /// samples bracket it.
    pub psi_for_paper_turn_deg: Option<f64>,
    /// The offset used for rotation and parking (deg).
    pub psi_deg: f64,
    /// In-place rotation: heading change (deg/cycle) and centre-of-mass displacement (m/cycle).
    pub rotation: (f64, f64),
    /// Parallel parking: lateral displacement (m/cycle), displacement along the body (m/cycle) and
    /// heading change (deg/cycle).
    pub parking: (f64, f64, f64),
}

/// Steps per cycle of the ratio studies (both laws), chosen for the head-link force.
pub const RATIO_STUDY_STEPS: usize = 256;

/// The smallest friction differential at which item 6 (head-link force) is judged: below it
/// both modes barely move (at 1.15 the stride is 1.5 mm per cycle against 46 mm at 2).
pub const HEAD_FORCE_MIN_DIFFERENTIAL: f64 = 1.5;

/// The paper's turning rate on fine sand (deg per cycle).
pub const PAPER_TURN_DEG_PER_CYCLE: f64 = 3.2;

fn sand_run(kind: GaitKind, psi_deg: f64) -> Result<RowMetrics, PaperError> {
    let scenario = Scenario {
        substrate: Substrate::preset(Preset::FineSandSingleBladeTransverse.name()),
        gait: GaitSpec {
            kind: kind.into(),
            offset_deg: psi_deg,
            ..GaitSpec::default()
        },
        simulation: SimulationSpec::default().with_steady(sand_steady()),
        ..Scenario::default()
    };
    let outcome = scenario.run()?;
    Ok(RowMetrics::from(outcome.steady_metrics()?))
}

impl TurningStudy {
    /// Sample the turning gait at a few offsets, and run rotation and parking at `psi_deg`.
    pub fn run(res: &Resolution, psi_deg: f64) -> Result<Self, PaperError> {
        let offsets: Vec<f64> = if res.amplitudes <= 5 {
            vec![2.0, 5.0, 10.0]
        } else {
            vec![1.0, 2.0, 3.0, 5.0, 7.5, 10.0, 15.0]
        };
        let mut turning = Vec::with_capacity(offsets.len());
        for &psi in &offsets {
            turning.push((psi, sand_run(GaitKind::Turning, psi)?.heading_change_deg));
        }
        // The first psi, by linear interpolation of the signed heading change between samples,
        // where it reaches +3.2 or -3.2 deg per cycle (its sign can change with psi).
        let psi_for_paper_turn_deg = turning.windows(2).find_map(|w| {
            let ((p0, h0), (p1, h1)) = (w[0], w[1]);
            [PAPER_TURN_DEG_PER_CYCLE, -PAPER_TURN_DEG_PER_CYCLE]
                .into_iter()
                .find_map(|target| {
                    let (a0, a1) = (h0 - target, h1 - target);
                    (a0 * a1 <= 0.0 && a0 != a1).then(|| p0 + (p1 - p0) * a0 / (a0 - a1))
                })
        });
        let rot = sand_run(GaitKind::InPlaceRotation, psi_deg)?;
        let park = sand_run(GaitKind::ParallelParking, psi_deg)?;
        Ok(Self {
            turning,
            psi_for_paper_turn_deg,
            psi_deg,
            rotation: (rot.heading_change_deg, rot.stride_m.hypot(rot.lateral_m)),
            parking: (park.lateral_m, park.stride_m, park.heading_change_deg),
        })
    }
}

/// Run each of the four gaits on fine sand for `cycles` cycles and draw every link's centre-of-mass
/// path with body snapshots (Fig. 4) into `dir/NAME.svg`, and an animation of the forward gait
/// into `dir/forward_animation.svg`.
pub fn gait_figures(dir: impl AsRef<Path>, cycles: usize, psi_deg: f64) -> Result<(), PaperError> {
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    for (kind, name) in [
        (GaitKind::Forward, "forward"),
        (GaitKind::Turning, "turning"),
        (GaitKind::InPlaceRotation, "in_place_rotation"),
        (GaitKind::ParallelParking, "parallel_parking"),
    ] {
        let offset = if kind == GaitKind::Forward {
            0.0
        } else {
            psi_deg
        };
        let scenario = Scenario {
            substrate: Substrate::preset(Preset::FineSandSingleBladeTransverse.name()),
            gait: GaitSpec {
                kind: kind.into(),
                offset_deg: offset,
                ..GaitSpec::default()
            },
            ..Scenario::default()
        };
        let (mut model, _) = scenario.build()?;
        let n = model.chain().link_count();
        let period = model.period().unwrap_or(1.0);
        let mut paths = vec![Vec::new(); n];
        let mut snapshots = Vec::new();
        let mut frames = Vec::new();
        let samples_per_cycle = 40;
        for k in 0..=cycles * samples_per_cycle {
            model.advance_to(k as f64 * period / samples_per_cycle as f64)?;
            for (i, path) in paths.iter_mut().enumerate() {
                if let Some(p) = model.link_pose(i) {
                    path.push((p.x(), p.y()));
                }
            }
            let body = body_polyline(model.as_ref());
            if k % (samples_per_cycle * cycles.max(1) / 2).max(1) == 0 {
                snapshots.push(plot::BodySnapshot {
                    joints: body.clone(),
                    widths: None,
                    label: format!("t = {:.1} s", model.time()),
                });
            }
            if kind == GaitKind::Forward && k <= 2 * samples_per_cycle {
                frames.push(body);
            }
        }
        let spec = TrajectorySpec {
            title: format!(
                "{} gait on fine sand, {} cycles: link centres of mass",
                name.replace('_', " "),
                cycles
            ),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            paths: paths
                .into_iter()
                .enumerate()
                .filter(|(i, _)| i % 2 == 0 || *i == n - 1)
                .map(|(i, points)| TrajectoryPath {
                    name: format!("link {}", i + 1),
                    points,
                })
                .collect(),
            snapshots,
            ..TrajectorySpec::default()
        };
        plot::trajectories(dir.join(format!("{name}.svg")), &spec)?;
        if kind == GaitKind::Forward {
            let anim = plot::AnimationSpec {
                title: "Forward gait on fine sand (2 cycles)".into(),
                frames,
                duration_s: 4.0,
                ..plot::AnimationSpec::default()
            };
            plot::body_animation_svg(dir.join("forward_animation.svg"), &anim)?;
        }
    }
    Ok(())
}

/// The body as a polyline: tail end, every joint, head end (world, m).
fn body_polyline(model: &dyn Locomotor) -> Vec<(f64, f64)> {
    let links = model.chain().links();
    let mut out = Vec::with_capacity(links.len() + 1);
    for (i, link) in links.iter().enumerate() {
        if let Some(p) = model.link_pose(i) {
            let h = 0.5 * link.length();
            if i == 0 {
                out.push((p.x() - h * p.cos(), p.y() - h * p.sin()));
            }
            out.push((p.x() + h * p.cos(), p.y() + h * p.sin()));
        }
    }
    out
}

/// One item of model page §6 with the figure computed here and the verdict.
#[derive(Clone, Debug, PartialEq)]
pub struct Claim {
    /// Item number in model page §6 (1-8).
    pub item: u8,
    /// Asserted (must hold) or only reported.
    pub asserted: bool,
    /// What the paper says.
    pub claim: String,
    /// What was computed here.
    pub figure: String,
    /// Whether it holds on the computed grid.
    pub holds: bool,
}

fn count(items: impl IntoIterator<Item = bool>) -> (usize, usize) {
    items
        .into_iter()
        .fold((0, 0), |(ok, n), b| (ok + usize::from(b), n + 1))
}

fn frac((ok, n): (usize, usize)) -> String {
    format!("{ok}/{n}")
}

/// Check every item of model page §6 on the studies' numbers.
pub fn claims(
    viscous: &RatioStudy,
    coulomb: &RatioStudy,
    sand: &SandStudy,
    blades: &BladeStudy,
    turning: &TurningStudy,
) -> Vec<Claim> {
    let mut out = Vec::new();
    let body_length = 11.0 * 0.035;
    let total_weight = 11.0 * 0.033 * STANDARD_GRAVITY;
    let _ = total_weight;
    let amps = viscous.amplitudes_deg.len();
    let u = viscous.unit_index();
    let nr = viscous.ratios.len();
    let s = |st: &RatioStudy, r, a| st.value(r, a, |m| m.stride_m);
    let p = |st: &RatioStudy, r, a| st.value(r, a, |m| m.power_w);
    let eta = |st: &RatioStudy, r, a| st.value(r, a, |m| m.efficiency.abs());
    let fh = |st: &RatioStudy, r, a| st.value(r, a, |m| m.head_force_n);
    // Pairs at equal differential: (polychaete index u + k, eel index u - k).
    let pairs: Vec<(usize, usize)> = (1..=u).map(|k| (u + k, u - k)).collect();
    let outward = |st: &RatioStudy, a: usize, f: &dyn Fn(&RatioStudy, usize, usize) -> f64| {
        // Along each side, moving away from ratio 1, the metric increases.
        (u..nr - 1).all(|r| f(st, r + 1, a) > f(st, r, a))
            && (1..=u).all(|r| f(st, r - 1, a) > f(st, r, a))
    };

    // 1.
    let zero = (0..amps)
        .map(|a| s(viscous, u, a).abs() / body_length)
        .fold(0.0, f64::max);
    let signs = count(
        (0..nr)
            .filter(|&r| r != u)
            .flat_map(|r| (0..amps).map(move |a| (r, a)))
            .map(|(r, a)| (s(viscous, r, a) > 0.0) == (r > u)),
    );
    let grows = count((0..amps).map(|a| outward(viscous, a, &|st, r, a| s(st, r, a).abs())));
    out.push(Claim {
        item: 1,
        asserted: true,
        claim: "viscous: S_L = 0 at c_T/c_N = 1, > 0 above, < 0 below; |S_L| grows with the differential".into(),
        figure: format!("max |S_L| at ratio 1: {zero:.1e} body lengths; sign right at {}; |S_L| monotone in the differential for {} amplitudes", frac(signs), frac(grows)),
        holds: zero < 1e-6 && signs.0 == signs.1 && grows.0 == grows.1,
    });

    // 2.
    let p_diff = count((0..amps).map(|a| outward(viscous, a, &p)));
    let p_amp = count((0..nr).map(|r| (1..amps).all(|a| p(viscous, r, a) > p(viscous, r, a - 1))));
    let p_min =
        count((0..amps).map(|a| (0..nr).all(|r| r == u || p(viscous, r, a) > p(viscous, u, a))));
    let eta_eel = count(
        pairs
            .iter()
            .flat_map(|&(pp, e)| (0..amps).map(move |a| (pp, e, a)))
            .map(|(pp, e, a)| eta(viscous, e, a) > eta(viscous, pp, a)),
    );
    let eta_diff = count((0..amps).map(|a| {
        (u + 1..nr - 1).all(|r| eta(viscous, r + 1, a) > eta(viscous, r, a))
            && (2..=u).all(|r| eta(viscous, r - 1, a) > eta(viscous, r, a))
    }));
    let eta_amp = count(
        (0..nr)
            .filter(|&r| r != u)
            .map(|r| (1..amps).all(|a| eta(viscous, r, a) < eta(viscous, r, a - 1))),
    );
    let eel_wins = |a: usize| {
        pairs
            .iter()
            .all(|&(pp, e)| s(viscous, e, a).abs() > s(viscous, pp, a).abs())
    };
    let low: Vec<usize> = (0..amps)
        .filter(|&a| viscous.amplitudes_deg[a] <= 35.0 + 1e-9)
        .collect();
    let top = amps - 1;
    let eel_low = count(low.iter().map(|&a| eel_wins(a)));
    let eel_top = pairs
        .iter()
        .filter(|&&(pp, e)| s(viscous, e, top).abs() > s(viscous, pp, top).abs())
        .count();
    out.push(Claim {
        item: 2,
        asserted: true,
        claim: "viscous: P grows with the differential and with A, least at ratio 1; efficiency eel > polychaete, grows with the differential, falls with A; eel |S_L| > polychaete |S_L| up to A ~ 35-40 deg, not at 50 deg".into(),
        figure: format!(
            "P monotone in differential {}, in A {}, least at 1 {}; eta eel > poly {}; eta grows with differential {}, falls with A {}; eel |S_L| larger at all differentials for A <= 35 deg {}, at A = {:.0} deg for {}/{} differentials",
            frac(p_diff), frac(p_amp), frac(p_min), frac(eta_eel), frac(eta_diff), frac(eta_amp), frac(eel_low), viscous.amplitudes_deg[top], eel_top, pairs.len()
        ),
        holds: [p_diff, p_amp, p_min, eta_eel, eta_diff, eta_amp, eel_low].iter().all(|(ok, n)| ok == n) && eel_top < pairs.len(),
    });

    // 3.
    let ca = coulomb.amplitudes_deg.clone();
    let at_one = count(
        (0..ca.len())
            .filter(|&a| ca[a] <= 30.0 + 1e-9)
            .map(|a| s(coulomb, u, a) > 0.0),
    );
    let above = count(
        (0..ca.len())
            .filter(|&a| ca[a] <= 40.0 + 1e-9)
            .flat_map(|a| (u + 1..nr).map(move |r| (r, a)))
            .map(|(r, a)| s(coulomb, r, a) > 0.0),
    );
    // Zero boundary: log-interpolated ratio where S_L changes sign from - to + (first crossing from the eel side).
    let boundary: Vec<Option<f64>> = (0..ca.len())
        .map(|a| {
            (0..nr - 1).find_map(|r| {
                let (s0, s1) = (s(coulomb, r, a), s(coulomb, r + 1, a));
                (s0 <= 0.0 && s1 > 0.0).then(|| {
                    let (l0, l1) = (coulomb.ratios[r].ln(), coulomb.ratios[r + 1].ln());
                    (l0 + (l1 - l0) * s0 / (s0 - s1)).exp()
                })
            })
        })
        .collect();
    let known: Vec<f64> = boundary.iter().flatten().copied().collect();
    let moves = known.windows(2).all(|w| w[1] >= w[0] - 1e-12)
        && known.len() >= 2
        && known.last() > known.first();
    out.push(Claim {
        item: 3,
        asserted: true,
        claim: "Coulomb: S_L > 0 at mu_T/mu_N = 1 for A <= 30 deg; S_L > 0 above 1 for A <= 40 deg; the S_L = 0 boundary moves to larger ratios as A grows".into(),
        figure: format!(
            "S_L > 0 at ratio 1: {}; above 1: {}; boundary ratio by A: {}",
            frac(at_one),
            frac(above),
            boundary.iter().zip(&ca).map(|(b, a)| format!("{a:.0}:{}", b.map_or("-".into(), |b| format!("{b:.2}")))).collect::<Vec<_>>().join(" ")
        ),
        holds: at_one.0 == at_one.1 && above.0 == above.1 && moves,
    });

    // 4.
    let band: Vec<(usize, usize)> = (0..sand.amplitudes_deg.len())
        .filter(|&a| (20.0 - 1e-9..=30.0 + 1e-9).contains(&sand.amplitudes_deg[a]))
        .flat_map(|a| (0..sand.frequencies_hz.len()).map(move |f| (a, f)))
        .collect();
    let v: Vec<f64> = band
        .iter()
        .map(|&(a, f)| sand.value(a, f, |m| m.velocity_m_per_h))
        .collect();
    let vmin = v.iter().copied().fold(f64::INFINITY, f64::min);
    let vmax = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    out.push(Claim {
        item: 4,
        asserted: true,
        claim: "fine sand, blades transverse: polychaete-like, mean velocity of the order of 90-200 m/h for A = 20-30 deg, f = 0.5-1.5 Hz".into(),
        figure: format!("{} points: {vmin:.0} to {vmax:.0} m/h", v.len()),
        holds: !v.is_empty() && vmin > 0.0 && vmin >= 90.0 / 2.0 && vmax <= 200.0 * 2.0,
    });

    // 5.
    let ba: Vec<usize> = (0..blades.amplitudes_deg.len())
        .filter(|&a| blades.amplitudes_deg[a] <= 30.0 + 1e-9)
        .collect();
    let poly = count(ba.iter().map(|&a| blades.stride(true, a) > 0.0));
    let slower = count(
        ba.iter()
            .map(|&a| blades.stride(true, a) < blades.stride(false, a)),
    );
    let ratio: Vec<String> = ba
        .iter()
        .map(|&a| {
            format!(
                "{:.0}:{:.2}",
                blades.amplitudes_deg[a],
                blades.stride(true, a) / blades.stride(false, a)
            )
        })
        .collect();
    out.push(Claim {
        item: 5,
        asserted: true,
        claim: "blades longitudinal (mu_T/mu_N = 0.73/0.88): still polychaete-like at A <= 30 deg, at reduced speed".into(),
        figure: format!("S_L > 0 {}; slower than transverse {}; longitudinal/transverse stride by A: {}", frac(poly), frac(slower), ratio.join(" ")),
        holds: poly.0 == poly.1 && slower.0 == slower.1,
    });

    // 6. The paper: "greater forces are, in general, generated on the head link ... when forward
    // locomotion is by tail-to-head body waves". Near the ratio 1 both modes barely move and
    // their head forces tend to the same value, so the verdict is taken over the differentials
    // of established locomotion (>= HEAD_FORCE_MIN_DIFFERENTIAL); every pair is still counted.
    let established: Vec<(usize, usize)> = pairs
        .iter()
        .copied()
        .filter(|&(pp, _)| viscous.ratios[pp] >= HEAD_FORCE_MIN_DIFFERENTIAL - 1e-9)
        .collect();
    let fh_count = |st: &RatioStudy, set: &[(usize, usize)]| {
        count(
            set.iter()
                .flat_map(|&(pp, e)| (0..st.amplitudes_deg.len()).map(move |a| (pp, e, a)))
                .map(|(pp, e, a)| fh(st, pp, a) > fh(st, e, a)),
        )
    };
    let (fh_v, fh_c) = (
        fh_count(viscous, &established),
        fh_count(coulomb, &established),
    );
    let (all_v, all_c) = (fh_count(viscous, &pairs), fh_count(coulomb, &pairs));
    out.push(Claim {
        item: 6,
        asserted: true,
        claim: "head-link force F_h larger for polychaete-like than eel-like at equal differential, viscous and Coulomb".into(),
        figure: format!(
            "differential >= {HEAD_FORCE_MIN_DIFFERENTIAL}: viscous {}, Coulomb {}; all differentials: viscous {}, Coulomb {}",
            frac(fh_v), frac(fh_c), frac(all_v), frac(all_c)
        ),
        holds: !established.is_empty() && fh_v.0 == fh_v.1 && fh_c.0 == fh_c.1,
    });

    // 7 (reported).
    let all = |st: &RatioStudy, f: &dyn Fn(&RatioStudy, usize, usize, usize) -> bool| {
        count(
            pairs
                .iter()
                .flat_map(|&(pp, e)| (0..st.amplitudes_deg.len()).map(move |a| (pp, e, a)))
                .map(|(pp, e, a)| f(st, pp, e, a)),
        )
    };
    let less_power_v = all(viscous, &|st, pp, e, a| p(st, e, a) < p(st, pp, a));
    let less_power_c = all(coulomb, &|st, pp, e, a| p(st, e, a) < p(st, pp, a));
    let longer_c = all(coulomb, &|st, pp, e, a| {
        s(st, e, a).abs() > s(st, pp, a).abs()
    });
    let eff_c = all(coulomb, &|st, pp, e, a| eta(st, e, a) > eta(st, pp, a));
    out.push(Claim {
        item: 7,
        asserted: false,
        claim: "eel-like needs less power than polychaete-like (viscous, Coulomb); eel-like strides considerably larger under Coulomb; Coulomb efficiency higher for eel-like".into(),
        figure: format!(
            "less power: viscous {}, Coulomb {}; larger Coulomb stride {}; higher Coulomb efficiency {}",
            frac(less_power_v), frac(less_power_c), frac(longer_c), frac(eff_c)
        ),
        holds: [less_power_v, less_power_c, longer_c, eff_c].iter().all(|(ok, n)| ok == n),
    });

    // 8 (reported).
    let (rot_turn, rot_move) = turning.rotation;
    let (lat, along, park_turn) = turning.parking;
    let rotates = rot_turn.abs() > 1.0 && rot_move < 0.1 * body_length;
    let parks = lat.abs() > along.abs() && park_turn.abs() < 1.0;
    let found = turning.psi_for_paper_turn_deg.is_some();
    out.push(Claim {
        item: 8,
        asserted: false,
        claim: format!("fine sand: turning about {PAPER_TURN_DEG_PER_CYCLE} deg/cycle (psi not stated); in-place rotation turns in place; parallel parking moves sideways"),
        figure: format!(
            "turning deg/cycle by psi: {}; psi for {PAPER_TURN_DEG_PER_CYCLE} deg/cycle: {}; rotation (psi = {:.0} deg): {rot_turn:.2} deg/cycle, CoM {:.1} mm/cycle; parking: lateral {:.1} mm/cycle, along {:.1} mm/cycle, heading {park_turn:.2} deg/cycle",
            turning.turning.iter().map(|(p, h)| format!("{p:.1}:{h:.2}")).collect::<Vec<_>>().join(" "),
            turning.psi_for_paper_turn_deg.map_or("not bracketed".into(), |p| format!("{p:.2} deg")),
            turning.psi_deg,
            rot_move * 1e3,
            lat * 1e3,
            along * 1e3,
        ),
        holds: found && rotates && parks,
    });
    out
}

/// The summary table of [`claims`] as plain text (one block per item).
pub fn summary_table(claims: &[Claim]) -> String {
    let mut s = String::new();
    for c in claims {
        let verdict = match (c.asserted, c.holds) {
            (true, true) => "HOLDS",
            (true, false) => "FAILS",
            (false, true) => "holds (reported)",
            (false, false) => "does not hold uniformly (reported)",
        };
        s.push_str(&format!(
            "[{}] {}\n    claim:  {}\n    here:   {}\n",
            c.item, verdict, c.claim, c.figure
        ));
    }
    s
}

/// One calibration of [`friction_fits`].
#[derive(Clone, Debug, PartialEq)]
pub struct FitRow {
    /// `single-blade` or `multi-blade`.
    pub module: &'static str,
    /// `parallel` or `perpendicular` (to the traction direction).
    pub orientation: &'static str,
    /// `coulomb`, `coulomb+viscous` or `stribeck` (with the static value, at `v_b = 1 mm/s`: the
    /// table has no velocity below 5.8 mm/s, so `v_b` itself is not identifiable from it).
    pub model: &'static str,
    /// The fit.
    pub fit: crate::friction::Fit,
    /// The row mean Table I quotes.
    pub quoted_mean: f64,
}

/// Fit the friction law to every row of Table I (Coulomb; Coulomb + viscous; and, with the static
/// value as a sample at v = 0, the Stribeck law (5) at the paper's `v_b = 1 mm/s`), write
/// `fits.csv` and `fits.svg` (data and fitted curves) into `dir`, and return the fits.
pub fn friction_fits(dir: impl AsRef<Path>) -> Result<Vec<FitRow>, PaperError> {
    use crate::friction::{
        BladeOrientation, FitModel, TABLE_I_MULTI_BLADE, TABLE_I_SINGLE_BLADE, fit,
    };
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for (module, table) in [
        ("single-blade", &TABLE_I_SINGLE_BLADE),
        ("multi-blade", &TABLE_I_MULTI_BLADE),
    ] {
        for (orientation, o, quoted) in [
            ("parallel", BladeOrientation::Parallel, table.quoted_means.0),
            (
                "perpendicular",
                BladeOrientation::Perpendicular,
                table.quoted_means.1,
            ),
        ] {
            let dynamic = table.dynamic_samples(o);
            let with_static = table.samples_with_static(o);
            for (model, samples, fm) in [
                ("coulomb", &dynamic[..], FitModel::Coulomb),
                ("coulomb+viscous", &dynamic[..], FitModel::CoulombViscous),
                (
                    "stribeck",
                    &with_static[..],
                    FitModel::Stribeck {
                        v_b: crate::friction::FINE_SAND_BREAKAWAY_VELOCITY,
                        viscous: false,
                    },
                ),
            ] {
                let f = fit(samples, fm)?;
                if model == "stribeck" {
                    series.push(Series {
                        name: format!("{module} {orientation}: fit"),
                        points: (0..=60)
                            .map(|k| k as f64 * 20e-3 / 60.0)
                            .map(|v| (v * 1e3, f.predict(v)))
                            .collect(),
                        markers: false,
                    });
                    series.push(Series {
                        name: format!("{module} {orientation}: Table I"),
                        points: samples.iter().map(|&(v, y)| (v * 1e3, y)).collect(),
                        markers: true,
                    });
                }
                rows.push(FitRow {
                    module,
                    orientation,
                    model,
                    fit: f,
                    quoted_mean: quoted,
                });
            }
        }
    }
    let mut csv = String::from(
        "module,orientation,model,mu,c_over_weight_s_per_m,sigma,v_b_m_per_s,rms,quoted_mean\n",
    );
    for r in &rows {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{}\n",
            r.module,
            r.orientation,
            r.model,
            r.fit.mu,
            r.fit.c_over_weight,
            r.fit.sigma,
            r.fit.v_b.map_or(String::new(), |v| v.to_string()),
            r.fit.rms,
            r.quoted_mean
        ));
    }
    let path = dir.join("fits.csv");
    std::fs::write(&path, csv).map_err(io(&path))?;
    let spec = LineSpec {
        title: "Table I on fine sand and the fitted law (5)".into(),
        x_label: "traction velocity (mm/s)".into(),
        y_label: "force / (m g) (-)".into(),
        series,
        ..LineSpec::default()
    };
    plot::line_plot(dir.join("fits.svg"), &spec)?;
    Ok(rows)
}

/// The command-line shell of the figure examples: `--fast` among the arguments selects
/// [`Resolution::fast`] (else [`Resolution::full`]), `study` writes into `out/NAME`, and the
/// outcome is printed (`wrote out/NAME`, or the error with exit status 2).
pub fn example_main(
    name: &str,
    study: impl FnOnce(&Resolution, &Path) -> Result<(), PaperError>,
) -> std::process::ExitCode {
    let res = if std::env::args().any(|a| a == "--fast") {
        Resolution::fast()
    } else {
        Resolution::full()
    };
    let out = Path::new("out").join(name);
    match study(&res, &out) {
        Ok(()) => {
            println!("wrote {}", out.display());
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{name}: {e}");
            std::process::ExitCode::from(2)
        }
    }
}
