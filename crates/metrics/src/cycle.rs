//! Metrics of one gait cycle and the steady-state search.

use chain_dynamics::{Accuracy, Locomotor, RunStats};
use gaits::WaveDirection;
use nalgebra::Vector2;
use resistive_friction::STANDARD_GRAVITY;
use serde::{Deserialize, Serialize};

use crate::MetricsError;
use crate::torques::{JointAccumulators, JointRequirements};

/// The metrics of one gait cycle `[t0, t0 + T]` (model page §5; definitions in the crate docs).
///
/// Every quantity is per cycle or a cycle average; all are invariant under a rigid motion of the
/// whole trajectory, so a periodic steady state gives the same values every cycle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleMetrics {
    /// 0-based cycle number (cycle `k` spans `[k T, (k + 1) T]` when the run starts at `t = 0`).
    pub cycle: usize,
    /// Start time `t0` of the cycle (s).
    pub start_time_s: f64,
    /// Period `T = 1 / f` (s).
    pub period_s: f64,
    /// Net displacement `d` of the centre of mass over the cycle, world frame (m).
    pub displacement_m: [f64; 2],
    /// Mean body axis `e`: the unit vector of the cycle mean of (centre of link `N - 1` minus
    /// centre of link 0), world frame; it points towards link `N`.
    pub body_axis: [f64; 2],
    /// Wave direction `w = +e` (wave towards link `N`) or `-e` (towards link 1), world frame.
    pub wave_axis: [f64; 2],
    /// Stride length `S_L = d . w` (m): `> 0` along the wave (polychaete-like), `< 0` against
    /// it (eel-like).
    pub stride_m: f64,
    /// `S_L` in body lengths.
    pub stride_body_lengths: f64,
    /// Average mechanical power `P = (1/T) int sum_i |tau_i phi_i'| dt` (W).
    pub power_w: f64,
    /// Efficiency `eta = k S_L / P`, `k = m N g / T` (dimensionless, signed like `S_L`; 0 when
    /// `P = 0`): weight times stride over the work of a cycle, not a fraction (values above 1
    /// are ordinary: the body carries its weight farther than the work would lift it).
    pub efficiency: f64,
    /// Head-link force `F_h` (N): cycle average of the environment force on the foremost link,
    /// projected on the direction of motion; `> 0` pushes the way the body goes.
    pub head_force_n: f64,
    /// Which link is foremost (0-based): `N - 1` if `d . e > 0`, else 0.
    pub foremost_link: usize,
    /// Heading change of the central link over the cycle (rad, `> 0` counter-clockwise).
    pub heading_change_rad: f64,
    /// Lateral displacement `d . (J e)` (m, `> 0` to the left of the body axis).
    pub lateral_m: f64,
}

impl CycleMetrics {
    /// Mean velocity along the wave, `f S_L` (m/s).
    pub fn velocity_m_per_s(&self) -> f64 {
        self.stride_m / self.period_s
    }
    /// Mean velocity along the wave, `f S_L` (m/h, the paper's unit).
    pub fn velocity_m_per_h(&self) -> f64 {
        3600.0 * self.velocity_m_per_s()
    }
    /// Heading change per cycle (deg, `> 0` counter-clockwise).
    pub fn heading_change_deg(&self) -> f64 {
        self.heading_change_rad.to_degrees()
    }
    /// `|d|`, the distance the centre of mass moved over the cycle (m).
    pub fn distance_m(&self) -> f64 {
        Vector2::from(self.displacement_m).norm()
    }
}

/// The steady-state test's absolute tolerances on stride, lateral displacement and heading
/// change are at least this times the integration tolerance under error control (see
/// [`SteadyOptions::consistent_with_tolerance`]).
pub const STEADY_NOISE: f64 = 100.0;

/// When successive cycles count as the same (the steady state), and how long to look.
///
/// Two cycles agree when each of `S_L`, `P`, `F_h`, heading change and lateral displacement
/// differs by at most `atol + cycle_rtol |value|` (value of the later cycle), with the absolute
/// tolerance of that metric. These say when the *transient* has died out; they are not the
/// integration error, which `chain-dynamics`' `Accuracy::tolerance` controls. The state is steady when the last `consecutive` comparisons all
/// agree and at least `min_cycles` cycles have run; the last cycle is then the steady one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SteadyOptions {
    /// Cycle cap (default 40; the viscous transient from rest decays in a few cycles).
    pub max_cycles: usize,
    /// Fewest cycles before steady may be declared (default 3: cycle 0 starts from rest).
    pub min_cycles: usize,
    /// Relative cycle-to-cycle agreement that counts as steady (default 1e-3; not the
    /// integration tolerance). Serialised as `cycle_rtol`; `rtol` is read too.
    #[serde(alias = "rtol")]
    pub cycle_rtol: f64,
    /// Absolute tolerance on `S_L` and the lateral displacement (body lengths; default 1e-6).
    pub atol_stride: f64,
    /// Absolute tolerance on `P` (W; default 1e-9).
    pub atol_power: f64,
    /// Absolute tolerance on `F_h` (N; default 1e-9).
    pub atol_force: f64,
    /// Absolute tolerance on the heading change (rad; default 1e-6).
    pub atol_heading: f64,
    /// Successive agreeing comparisons needed (default 2).
    pub consecutive: usize,
}

impl Default for SteadyOptions {
    fn default() -> Self {
        Self {
            max_cycles: 40,
            min_cycles: 3,
            cycle_rtol: 1e-3,
            atol_stride: 1e-6,
            atol_power: 1e-9,
            atol_force: 1e-9,
            atol_heading: 1e-6,
            consecutive: 2,
        }
    }
}

impl SteadyOptions {
    /// Checks every field.
    ///
    /// # Errors
    /// [`MetricsError::InvalidOption`] for a zero cap or count, `min_cycles > max_cycles`, or a
    /// negative or non-finite tolerance.
    pub fn validate(&self) -> Result<(), MetricsError> {
        if self.max_cycles == 0 {
            return Err(MetricsError::InvalidOption {
                name: "max_cycles",
                value: 0.0,
            });
        }
        if self.consecutive == 0 {
            return Err(MetricsError::InvalidOption {
                name: "consecutive",
                value: 0.0,
            });
        }
        if self.min_cycles > self.max_cycles {
            return Err(MetricsError::InvalidOption {
                name: "min_cycles",
                value: self.min_cycles as f64,
            });
        }
        for (name, value) in [
            ("cycle_rtol", self.cycle_rtol),
            ("atol_stride", self.atol_stride),
            ("atol_power", self.atol_power),
            ("atol_force", self.atol_force),
            ("atol_heading", self.atol_heading),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(MetricsError::InvalidOption { name, value });
            }
        }
        Ok(())
    }

    /// These options with the absolute tolerances on `S_L`, the lateral displacement (body
    /// lengths) and the heading change (rad) raised to at least [`STEADY_NOISE`] times the
    /// integration tolerance `tolerance` (`None`, fixed steps: unchanged). Under error control
    /// consecutive cycles of a periodic steady state differ by noise of the size of the
    /// integration error, since the steps differ from cycle to cycle: measured 2.5 to 5.6
    /// `tol` (rad and body lengths) on a 20-link tapered snake on fine sand (serpenoid, A 15 and
    /// 25 deg, f 1 Hz, tolerances 1e-4 to 5e-7) and 20 `tol` in issue 27's report, against the
    /// defaults 1e-6 that a tolerance of 1e-5 already exceeds (that snake never became steady
    /// in 40 cycles at 1e-5 or 1e-4). [`run_to_steady`] applies it.
    pub fn consistent_with_tolerance(&self, tolerance: Option<f64>) -> Self {
        let Some(tol) = tolerance.filter(|t| t.is_finite() && *t > 0.0) else {
            return *self;
        };
        let floor = STEADY_NOISE * tol;
        Self {
            atol_stride: self.atol_stride.max(floor),
            atol_heading: self.atol_heading.max(floor),
            ..*self
        }
    }

    /// The largest change between cycles `a` and `b` over the compared metrics, in units of its
    /// tolerance (`<= 1` means they agree). `body_length` in m.
    pub fn change(&self, a: &CycleMetrics, b: &CycleMetrics, body_length: f64) -> f64 {
        let atol_len = self.atol_stride * body_length;
        [
            (a.stride_m, b.stride_m, atol_len),
            (a.lateral_m, b.lateral_m, atol_len),
            (a.power_w, b.power_w, self.atol_power),
            (a.head_force_n, b.head_force_n, self.atol_force),
            (
                a.heading_change_rad,
                b.heading_change_rad,
                self.atol_heading,
            ),
        ]
        .into_iter()
        .map(|(x, y, atol)| {
            let diff = (y - x).abs();
            let tol = atol + self.cycle_rtol * y.abs();
            if diff == 0.0 {
                0.0
            } else if tol > 0.0 {
                diff / tol
            } else {
                f64::INFINITY
            }
        })
        .fold(
            0.0,
            |m: f64, c| if c.is_nan() { f64::INFINITY } else { m.max(c) },
        )
    }
}

/// The cycles of a run towards the steady state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SteadyState {
    /// Every cycle simulated, in order: the transient and the steady cycles.
    pub series: Vec<CycleMetrics>,
    /// Whether the steady criterion was met (if `false` the cap was hit).
    pub steady: bool,
    /// Cycles simulated (`series.len()`).
    pub cycles: usize,
    /// The largest change between the last two cycles in units of the tolerance, times the
    /// transient's [`transient_tail`] (the estimated distance to the steady state; `<= 1`
    /// agrees; infinite if only one cycle ran).
    pub last_change: f64,
    /// The model ran with a user-set fixed step coarser than the laws' automatic choice
    /// (`chain-dynamics`' `RunStats::coarse_fixed_step`): `steady` may hold while the numbers
    /// are off by more than the stated accuracy. Use error control (the default) instead.
    #[serde(default)]
    pub coarse_fixed_step: bool,
    /// The joint torque and speed requirements of the last cycle simulated (the steady one if
    /// [`steady`](Self::steady)).
    #[serde(default)]
    pub joints: Option<JointRequirements>,
    /// The model's momentum relaxation time `tau` (s; `chain-dynamics`'
    /// `Locomotor::relaxation_time`), if it has inertia and resistance (`None`: quasi-static,
    /// frictionless or not known).
    #[serde(default)]
    pub relaxation_time_s: Option<f64>,
    /// The transient from the start cannot die out within the cycle cap:
    /// `exp(-max_cycles T / tau) > cycle_rtol` (a substrate whose resistance is far below the
    /// body's inertia at this gait, e.g. viscous `c` of 1e-6 kg/s on 33 g links, `tau` 9 h). The
    /// run then coasts on its start-up momentum and is reported as not steady; a warning.
    #[serde(default)]
    pub slow_relaxation: bool,
}

impl SteadyState {
    /// The steady cycle (the last one).
    ///
    /// # Errors
    /// [`MetricsError::NotSteady`] when the cap was hit: a transient's numbers are never
    /// returned as steady. (Use [`SteadyState::last`] to look at them anyway.)
    pub fn steady_metrics(&self) -> Result<&CycleMetrics, MetricsError> {
        match self.series.last() {
            Some(m) if self.steady => Ok(m),
            _ => Err(MetricsError::NotSteady {
                cycles: self.cycles,
                last_change: self.last_change,
            }),
        }
    }

    /// The last cycle simulated, steady or not.
    pub fn last(&self) -> Option<&CycleMetrics> {
        self.series.last()
    }
}

/// One sample of the integrands at the current time.
#[derive(Clone, Copy, Debug)]
struct Sample {
    power: f64,
    tail_force: Vector2<f64>,
    head_force: Vector2<f64>,
    axis: Vector2<f64>,
    tail_link: LinkState,
    head_link: LinkState,
}

/// A link's frame and velocity at a sample, to locate its switches.
#[derive(Clone, Copy, Debug)]
struct LinkState {
    /// Unit tangent (world frame).
    tangent: Vector2<f64>,
    /// Velocity of the link's centre in its own frame, (tangential, normal) (m/s).
    velocity: Vector2<f64>,
}

impl LinkState {
    fn of<L: Locomotor + ?Sized>(model: &L, i: usize) -> Option<Self> {
        let (s, c) = model.link_pose(i)?.theta().sin_cos();
        let v = model.link_velocity(i)?;
        Some(Self {
            tangent: Vector2::new(c, s),
            velocity: Vector2::new(c * v.x + s * v.y, -s * v.x + c * v.y),
        })
    }
}

/// Where, as a fraction of the interval from `a` to `b`, each local velocity component
/// (tangential, normal) changes sign from outside the band `|v| <= band` to outside it (linear
/// interpolation), if it does (a sticking link's velocity changes sign within the band by
/// rounding, with no jump).
fn crossings(a: &LinkState, b: &LinkState, band: f64) -> [Option<f64>; 2] {
    let cross = |va: f64, vb: f64| {
        (va * vb < 0.0 && va.abs() > band && vb.abs() > band)
            .then(|| va.abs() / (va.abs() + vb.abs()))
    };
    [
        cross(a.velocity.x, b.velocity.x),
        cross(a.velocity.y, b.velocity.y),
    ]
}

/// The integrands of the cycle means at `model`'s current time, with its joint torques written
/// into `torques`; `link_states`: whether the head and tail links' states are recorded (for the
/// switch location of error-controlled runs; zeros otherwise, where they are not used).
fn integrands<L: Locomotor + ?Sized>(
    model: &L,
    torques: &mut [f64],
    link_states: bool,
) -> Result<Sample, MetricsError> {
    model.joint_torques(torques)?;
    let power = torques
        .iter()
        .zip(model.data().joint_rates())
        .map(|(tau, rate)| (tau * rate).abs())
        .sum();
    let n = model.chain().link_count();
    let missing = || MetricsError::InvalidOption {
        name: "link index",
        value: n as f64,
    };
    let state = |i: usize| {
        if link_states {
            LinkState::of(model, i)
        } else {
            Some(LinkState {
                tangent: Vector2::zeros(),
                velocity: Vector2::zeros(),
            })
        }
    };
    let tail = model.link_pose(0).ok_or_else(missing)?.translation();
    let head = model.link_pose(n - 1).ok_or_else(missing)?.translation();
    Ok(Sample {
        power,
        tail_force: model.link_force(0).ok_or_else(missing)?,
        head_force: model.link_force(n - 1).ok_or_else(missing)?,
        axis: head - tail,
        tail_link: state(0).ok_or_else(missing)?,
        head_link: state(n - 1).ok_or_else(missing)?,
    })
}

/// The correction to the trapezoid `h (f_a + f_b) / 2` of a link's force over an interval in
/// which a local velocity component changes sign at fraction `theta` (the force component jumps
/// there): the jump `J` is the change not explained by the previous interval's rate, and the
/// trapezoid gives it half the interval where it acts for `1 - theta` of it, so the correction
/// is `(1/2 - theta) h J` along that component's axis. `before`: the previous sample and
/// interval (its rate is used only if no component switched in it).
fn switch_correction(
    band: f64,
    before: Option<(&Sample, f64)>,
    a: &Sample,
    b: &Sample,
    h: f64,
    pick: impl Fn(&Sample) -> (Vector2<f64>, LinkState),
) -> Vector2<f64> {
    let ((fa, la), (fb, lb)) = (pick(a), pick(b));
    let theta = crossings(&la, &lb, band);
    if theta.iter().all(Option::is_none) {
        return Vector2::zeros();
    }
    let rate = match before {
        Some((p, h0)) => {
            let (fp, lp) = pick(p);
            if crossings(&lp, &la, band).iter().all(Option::is_none) && h0 > 0.0 {
                (fa - fp) / h0
            } else {
                Vector2::zeros()
            }
        }
        None => Vector2::zeros(),
    };
    let jump = fb - fa - rate * h;
    let t = (la.tangent + lb.tangent)
        .try_normalize(0.0)
        .unwrap_or(lb.tangent);
    let n = Vector2::new(-t.y, t.x);
    let mut correction = Vector2::zeros();
    for (axis, theta) in [t, n].into_iter().zip(theta) {
        if let Some(theta) = theta {
            correction += axis * ((0.5 - theta) * h * jump.dot(&axis));
        }
    }
    correction
}

/// The quadrature control of [`CycleMeter`] under error-controlled integration: the trapezoidal
/// error per unit time of a cycle mean's integrand over the next interval, `h^2 |f''| / 12`, is
/// kept below `QUADRATURE_FACTOR sqrt(tol)` times the integrand's size (`tol` the integration
/// tolerance). The trapezoidal rule's error is second order in the interval, so its tolerance
/// follows `sqrt(tol)`: a 100x tighter reference integrates its means 10x more accurately. (0.3
/// also held the fine-sand cases, but cut steps so short that the light 15-link Coulomb robot's
/// head-link force, a constraint force read off the implicit step, got 1.7 % off.)
const QUADRATURE_FACTOR: f64 = 1.0;

/// The quadrature control shortens the next interval to at least this fraction of the last.
const QUADRATURE_MIN_SHRINK: f64 = 0.25;

/// The quadrature control never asks for intervals shorter than this times its tolerance times
/// the period: at a jump of an integrand (a stick-slip switch) its curvature estimate has no
/// bound, and an interval of `0.1 q T` leaves at most `0.05 q` of the jump in the mean.
const QUADRATURE_MIN_STEP: f64 = 0.1;

/// The sample before the last one and the interval between them, for the quadrature control.
#[derive(Clone, Copy, Debug)]
struct History {
    /// The sample before the last, and the interval (s) from it to the last sample.
    before: Sample,
    step: f64,
}

/// Measures whole cycles of a [`Locomotor`], reusing its buffers (no allocation per step).
///
/// # Quadrature
/// The cycle means (power, head-link force, body axis) are trapezoidal sums over the model's
/// steps. Under error-controlled integration (`chain-dynamics`' `Accuracy::tolerance`) the
/// steps resolve the state, but not necessarily the means' integrands: while a link sticks its
/// force is a constraint force that bends within steps the state's error control lets grow long
/// (on fine sand at f 0.2 Hz, the paper's robot at A 30 deg, such steps left the head-link force
/// 0.42 % off at tolerance 1e-6). So the meter controls its own quadrature error: after every step it estimates the integrands' second
/// derivative from the last three samples and makes the next step end where the trapezoidal
/// error per unit time, `h^2 |f''| / 12`, stays below `sqrt(tol)` times the integrand's size
/// (floors 1e-6 N, 1e-6 W), shortening at most 4x per step. And where a velocity component of
/// the head or tail link changes sign inside a step (from outside the sign-regularisation band
/// to outside it), its force component jumps there: the meter locates the switch by linear
/// interpolation of the velocity and credits the jump (the change not explained by the
/// previous interval's rate) to the part of the step after it, instead of the trapezoid's half
/// (parallel parking at psi 20 deg on fine sand: a switch located late in an 8 ms step had put
/// the head-link force 1.6 % off). Fixed-step and quasi-static runs are sampled at their own
/// steps, unchanged.
#[derive(Clone, Debug)]
pub struct CycleMeter {
    wave: Option<WaveDirection>,
    torques: Vec<f64>,
    /// The joint torques and rates at a step's midpoint (dense output).
    mid_torques: Vec<f64>,
    mid_rates: Vec<f64>,
    /// Per-joint accumulators of the cycle being measured.
    joints: JointAccumulators,
    period: f64,
    steps: usize,
    weight_per_period: f64,
    body_length: f64,
    last: Option<(f64, Sample)>,
    /// The interval before the last sample (quadrature control).
    history: Option<History>,
    /// Steps the quadrature control cut short in the last cycle measured.
    quadrature_cuts: usize,
    /// The model integrates under error control (the quadrature control is on).
    error_controlled: bool,
}

impl CycleMeter {
    /// A meter for `model`, whose gait's wave travels in `wave` (`None`, for standing waves and
    /// the two-wave gaits (7)-(8), measures `S_L` along `+e`, towards link `N`).
    ///
    /// # Errors
    /// [`MetricsError::NoPeriod`] if the model's trajectory has no (finite, positive) period.
    pub fn new<L: Locomotor + ?Sized>(
        model: &L,
        wave: Option<WaveDirection>,
    ) -> Result<Self, MetricsError> {
        let period = model
            .period()
            .filter(|t| t.is_finite() && *t > 0.0)
            .ok_or(MetricsError::NoPeriod)?;
        let steps = ((period / model.nominal_step()).round() as usize).max(1);
        let chain = model.chain();
        Ok(Self {
            wave,
            torques: vec![0.0; chain.joint_count()],
            mid_torques: vec![0.0; chain.joint_count()],
            mid_rates: vec![0.0; chain.joint_count()],
            joints: JointAccumulators::new(chain.joint_count()),
            period,
            steps,
            weight_per_period: chain.total_mass() * STANDARD_GRAVITY / period,
            body_length: chain.body_length(),
            last: None,
            history: None,
            quadrature_cuts: 0,
            error_controlled: model
                .run_stats()
                .is_some_and(|s| s.fixed_step.is_none() && s.tolerance.is_some()),
        })
    }

    /// The joint torque and speed requirements of the last cycle measured (all zero before
    /// any).
    pub fn joint_requirements(&self) -> JointRequirements {
        self.joints.requirements(self.period)
    }

    /// Steps per cycle: those of the last cycle measured, or before any, the period over the
    /// model's nominal step (under error control the steps vary from cycle to cycle).
    pub fn steps_per_cycle(&self) -> usize {
        self.steps
    }

    /// Steps of the last cycle measured that the quadrature control ended early (see the type's
    /// docs; 0 in fixed-step mode).
    pub fn quadrature_cuts(&self) -> usize {
        self.quadrature_cuts
    }

    /// The integrands at the model's current time; `step`: the step (s) since the previous
    /// sample, for the joint accumulators' trapezoids (`None` at a cycle's first sample), or
    /// with `midpoint` their Simpson's rule on the midpoint sample in `mid_torques` and
    /// `mid_rates`.
    fn sample<L: Locomotor + ?Sized>(
        &mut self,
        model: &L,
        step: Option<f64>,
        midpoint: bool,
    ) -> Result<Sample, MetricsError> {
        let s = integrands(model, &mut self.torques, self.error_controlled)?;
        let rates = model.data().joint_rates();
        match step {
            Some(h) if midpoint => self.joints.sample_simpson(
                &self.mid_torques,
                &self.mid_rates,
                &self.torques,
                rates,
                h,
            ),
            _ => self.joints.sample(&self.torques, rates, step),
        }
        Ok(s)
    }

    /// The integrands at time `t` inside the model's last step, from its dense output, with
    /// the joint torques and rates there in `mid_torques` and `mid_rates`; `None` if the model
    /// has no dense output.
    fn midpoint<L: Locomotor + ?Sized>(
        &mut self,
        model: &mut L,
        t: f64,
    ) -> Result<Option<Sample>, MetricsError> {
        let mut out = None;
        let (torques, rates) = (&mut self.mid_torques, &mut self.mid_rates);
        let flag = self.error_controlled;
        let dense = model.within_last_step(t, &mut |m: &dyn Locomotor| {
            out = Some(integrands(m, torques, flag));
            rates.copy_from_slice(m.data().joint_rates());
        })?;
        if !dense {
            return Ok(None);
        }
        out.transpose()
    }

    /// Simulates one whole cycle from the model's current time and returns its metrics,
    /// `cycle` being the number to label it with. Integrals use the trapezoidal rule over every
    /// step.
    ///
    /// # Errors
    /// Any error of the simulation.
    pub fn cycle<L: Locomotor + ?Sized>(
        &mut self,
        model: &mut L,
        cycle: usize,
    ) -> Result<CycleMetrics, MetricsError> {
        let t0 = model.time();
        let start = match self.last {
            // The previous cycle's last sample starts this one (the accumulators hold it).
            Some((t, s)) if t == t0 => s,
            _ => {
                self.history = None;
                self.sample(model, None, false)?
            }
        };
        self.joints.restart();
        let com0 = model.centre_of_mass();
        let heading0 = model.heading();
        let mut prev = start;
        let (mut power, mut tail, mut head, mut axis) =
            (0.0, Vector2::zeros(), Vector2::zeros(), Vector2::zeros());
        // Integrals by the trapezoidal rule over the model's own steps: under error control the
        // steps are those the error control chose (short through stick-slip switches), ended
        // early where the integrands bend more than the quadrature tolerance allows.
        let t_end = t0 + self.period;
        let band = model.run_stats().map_or(0.0, |s| s.regularization);
        let quadrature_tol = model
            .run_stats()
            .filter(|s| s.fixed_step.is_none())
            .and_then(|s| s.tolerance)
            .map(|tol| QUADRATURE_FACTOR * tol.sqrt());
        let mut t_prev = t0;
        let mut steps = 0;
        let mut cuts = 0;
        let mut limit = f64::INFINITY;
        let mut dense = true;
        while model.time() < t_end {
            let target = if t_prev + limit < t_end {
                t_prev + limit
            } else {
                t_end
            };
            model.step_towards(target)?;
            let t = model.time();
            if t <= t_prev {
                if target < t_end {
                    // The cut was below the model's resolution: step freely.
                    limit = f64::INFINITY;
                    continue;
                }
                // No progress (the model is already at t_end to rounding).
                break;
            }
            if target < t_end && t == target {
                cuts += 1;
            }
            let h = t - t_prev;
            // The model's dense output, where it has one: Simpson's rule on the step's
            // midpoint, and no quadrature control (the integrator's steps resolve the
            // integrands at its order).
            let mid = if dense {
                self.midpoint(model, t_prev + 0.5 * h)?
            } else {
                None
            };
            dense = mid.is_some();
            let s = self.sample(model, Some(h), dense)?;
            if let Some(m) = mid {
                let w = h / 6.0;
                power += w * (prev.power + 4.0 * m.power + s.power);
                tail += w * (prev.tail_force + 4.0 * m.tail_force + s.tail_force);
                head += w * (prev.head_force + 4.0 * m.head_force + s.head_force);
                axis += w * (prev.axis + 4.0 * m.axis + s.axis);
            } else {
                power += 0.5 * h * (prev.power + s.power);
                tail += (0.5 * h) * (prev.tail_force + s.tail_force);
                head += (0.5 * h) * (prev.head_force + s.head_force);
                axis += (0.5 * h) * (prev.axis + s.axis);
            }
            if let Some(q) = quadrature_tol.filter(|_| !dense) {
                // A head or tail link switch inside the step: the jump where it is.
                let before = self.history.as_ref().map(|hist| (&hist.before, hist.step));
                head +=
                    switch_correction(band, before, &prev, &s, h, |x| (x.head_force, x.head_link));
                tail +=
                    switch_correction(band, before, &prev, &s, h, |x| (x.tail_force, x.tail_link));
                limit = match self.history {
                    Some(hist) => quadrature_step(&hist.before, &prev, &s, hist.step, h, q)
                        .max(QUADRATURE_MIN_SHRINK * h)
                        .max(QUADRATURE_MIN_STEP * q * self.period),
                    None => f64::INFINITY,
                };
                self.history = Some(History {
                    before: prev,
                    step: h,
                });
            }
            prev = s;
            t_prev = t;
            steps += 1;
        }
        self.quadrature_cuts = cuts;
        self.steps = steps.max(1);
        self.last = Some((model.time(), prev));
        let t = self.period;
        let (power, tail, head) = (power / t, tail / t, head / t);
        let e = axis
            .try_normalize(0.0)
            .unwrap_or_else(|| Vector2::new(1.0, 0.0));
        let w = match self.wave {
            Some(WaveDirection::TowardsLink1) => -e,
            _ => e,
        };
        let d = model.centre_of_mass() - com0;
        let stride = d.dot(&w);
        let still = d.norm() <= self.body_length * STILL_FRACTION;
        let u = if still { w } else { d.normalize() };
        let forward = if still {
            w.dot(&e) > 0.0
        } else {
            d.dot(&e) > 0.0
        };
        let n = model.chain().link_count();
        let (foremost_link, f) = if forward { (n - 1, head) } else { (0, tail) };
        let efficiency = if power > 0.0 {
            self.weight_per_period * stride / power
        } else {
            0.0
        };
        Ok(CycleMetrics {
            cycle,
            start_time_s: t0,
            period_s: t,
            displacement_m: [d.x, d.y],
            body_axis: [e.x, e.y],
            wave_axis: [w.x, w.y],
            stride_m: stride,
            stride_body_lengths: stride / self.body_length,
            power_w: power,
            efficiency,
            head_force_n: f.dot(&u),
            foremost_link,
            heading_change_rad: model.heading() - heading0,
            lateral_m: d.dot(&Vector2::new(-e.y, e.x)),
        })
    }
}

/// The longest next interval (s) over which the trapezoidal error per unit time of every cycle
/// mean's integrand, `h^2 |f''| / 12`, stays below `q` times its size, `f''` from the samples
/// `a`, `b`, `c` (intervals `h0`, `h1`; the second divided difference).
fn quadrature_step(a: &Sample, b: &Sample, c: &Sample, h0: f64, h1: f64, q: f64) -> f64 {
    let second = |fa: f64, fb: f64, fc: f64| 2.0 * ((fc - fb) / h1 - (fb - fa) / h0) / (h0 + h1);
    let bound = |curvature: f64, size: f64| {
        let curvature = curvature.abs();
        if curvature > 0.0 {
            (12.0 * q * size / curvature).sqrt()
        } else {
            f64::INFINITY
        }
    };
    let vector = |fa: Vector2<f64>, fb: Vector2<f64>, fc: Vector2<f64>| {
        let curvature = Vector2::new(second(fa.x, fb.x, fc.x), second(fa.y, fb.y, fc.y)).norm();
        let size = fa.norm().max(fb.norm()).max(fc.norm()).max(FORCE_FLOOR);
        bound(curvature, size)
    };
    let power = bound(
        second(a.power, b.power, c.power),
        a.power
            .abs()
            .max(b.power.abs())
            .max(c.power.abs())
            .max(POWER_FLOOR),
    );
    power
        .min(vector(a.head_force, b.head_force, c.head_force))
        .min(vector(a.tail_force, b.tail_force, c.tail_force))
}

/// The absolute floors of the quadrature control's integrand sizes (model page §8's floors).
const FORCE_FLOOR: f64 = 1e-6;
const POWER_FLOOR: f64 = 1e-6;

/// Displacements per cycle below this fraction of the body length count as no motion when
/// choosing the direction of motion for `F_h` (then the wave direction is used).
pub const STILL_FRACTION: f64 = 1e-9;

/// How far the transient still has to go, in units of its last cycle-to-cycle change: a
/// transient that decays like `exp(-t / tau)` (`tau` the momentum relaxation time, s) shrinks by
/// `r = exp(-T / tau)` a cycle of period `T` (s), so after a change `d` the rest of its way is
/// `d r / (1 - r) = d / expm1(T / tau)` (the geometric tail). At least 1: two cycles agree when
/// what is left is within the tolerance, and for `tau` up to `T / ln 2` (every shipped and paper
/// case: `tau` 0.1-0.6 s at `T` 1 s) the test is the plain change `<= 1`. `None`, an infinite or a
/// non-positive `tau` (no inertia, or a frictionless body whose momentum is conserved, not a
/// transient) give 1.
///
/// # Example
/// ```
/// use nereis_metrics::transient_tail;
/// assert_eq!(transient_tail(1.0, Some(0.15)), 1.0);
/// let tail = transient_tail(1.0, Some(0.033 / 1e-6)); // 33 g on c = 1e-6 kg/s
/// assert!((tail - 33_000.0).abs() < 1.0);
/// ```
pub fn transient_tail(period: f64, relaxation_time: Option<f64>) -> f64 {
    match relaxation_time {
        Some(tau) if tau.is_finite() && tau > 0.0 => (1.0 / (period / tau).exp_m1()).max(1.0),
        _ => 1.0,
    }
}

/// Simulates whole cycles of `model` from its current time until the steady state of `options`
/// is reached or `options.max_cycles` cycles have run.
///
/// Under error control the absolute tolerances follow the integration tolerance
/// ([`SteadyOptions::consistent_with_tolerance`]).
///
/// A change between cycles counts in units of the tolerance times the [`transient_tail`] of the
/// model's momentum relaxation time (`Locomotor::relaxation_time`): on a substrate that barely
/// resists the body, cycles agree while it coasts on the momentum of its start, and that is not
/// a steady state. [`SteadyState::slow_relaxation`] flags a run whose transient cannot die out
/// within the cap.
///
/// Check [`SteadyState::steady`] or call [`SteadyState::steady_metrics`], which refuses a run
/// that hit the cap.
///
/// # Errors
/// [`MetricsError::InvalidOption`] for bad options, [`MetricsError::NoPeriod`] for an aperiodic
/// gait, and any error of the simulation.
pub fn run_to_steady<L: Locomotor + ?Sized>(
    model: &mut L,
    wave: Option<WaveDirection>,
    options: &SteadyOptions,
) -> Result<SteadyState, MetricsError> {
    options.validate()?;
    let tolerance = model
        .run_stats()
        .filter(|s| s.fixed_step.is_none())
        .and_then(|s| s.tolerance);
    let options = &options.consistent_with_tolerance(tolerance);
    let mut meter = CycleMeter::new(model, wave)?;
    let body_length = model.chain().body_length();
    let mut series: Vec<CycleMetrics> = Vec::with_capacity(options.max_cycles.min(64));
    let mut agreeing = 0;
    let mut last_change = f64::INFINITY;
    let mut steady = false;
    let relaxation_time_s = model
        .relaxation_time()
        .filter(|t| t.is_finite() && *t > 0.0);
    let period = meter.period;
    let tail = transient_tail(period, relaxation_time_s);
    let slow_relaxation = relaxation_time_s.is_some_and(|tau| {
        (-(options.max_cycles as f64) * period / tau).exp() > options.cycle_rtol
    });
    for k in 0..options.max_cycles {
        let m = meter.cycle(model, k)?;
        if let Some(prev) = series.last() {
            let change = options.change(prev, &m, body_length);
            // No change at all agrees whatever the tail (0 times an infinite tail).
            last_change = if change == 0.0 { 0.0 } else { change * tail };
            agreeing = if last_change <= 1.0 { agreeing + 1 } else { 0 };
        }
        series.push(m);
        if agreeing >= options.consecutive && series.len() >= options.min_cycles {
            steady = true;
            break;
        }
    }
    Ok(SteadyState {
        cycles: series.len(),
        series,
        steady,
        last_change,
        coarse_fixed_step: model.run_stats().is_some_and(|s| s.coarse_fixed_step),
        joints: Some(meter.joint_requirements()),
        relaxation_time_s,
        slow_relaxation,
    })
}

/// How a run's numbers were obtained: the integration settings and work, for reports (a CLI's
/// `accuracy` object). Built from `chain-dynamics`' [`RunStats`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AccuracyReport {
    /// Relative tolerance of error-controlled integration (`None` in fixed-step mode).
    pub tolerance: Option<f64>,
    /// The fixed step (s) in fixed-step mode.
    pub fixed_step_s: Option<f64>,
    /// The sign regularisation half-width used (m/s).
    pub regularization_m_per_s: f64,
    /// Steps accepted over the whole run.
    pub steps_accepted: u64,
    /// Steps rejected and retried shorter.
    pub steps_rejected: u64,
    /// Newton iterations.
    pub newton_iterations: u64,
    /// Whole-chain force-law evaluations.
    pub force_evaluations: u64,
    /// A user-set fixed step coarser than the laws' automatic choice (a warning).
    pub coarse_fixed_step: bool,
}

impl From<RunStats> for AccuracyReport {
    fn from(s: RunStats) -> Self {
        Self {
            tolerance: s.tolerance,
            fixed_step_s: s.fixed_step,
            regularization_m_per_s: s.regularization,
            steps_accepted: s.steps_accepted,
            steps_rejected: s.steps_rejected,
            newton_iterations: s.newton_iterations,
            force_evaluations: s.force_evaluations,
            coarse_fixed_step: s.coarse_fixed_step,
        }
    }
}

/// The difference of each metric between a run and its re-run at a tighter tolerance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricDifferences {
    /// `S_L` (m).
    pub stride_m: f64,
    /// `P` (W).
    pub power_w: f64,
    /// `F_h` (N).
    pub head_force_n: f64,
    /// Heading change (rad).
    pub heading_change_rad: f64,
    /// Lateral displacement (m).
    pub lateral_m: f64,
}

impl MetricDifferences {
    /// `reference - value` for each metric.
    pub fn between(value: &CycleMetrics, reference: &CycleMetrics) -> Self {
        Self {
            stride_m: reference.stride_m - value.stride_m,
            power_w: reference.power_w - value.power_w,
            head_force_n: reference.head_force_n - value.head_force_n,
            heading_change_rad: reference.heading_change_rad - value.heading_change_rad,
            lateral_m: reference.lateral_m - value.lateral_m,
        }
    }

    /// The largest error in the sense of model page §8, `|m - m_ref| / max(|m_ref|, floor)` with
    /// floors 1e-5 body lengths (displacements), 1e-4 rad, 1e-6 W and 1e-6 N.
    pub fn max_error(&self, reference: &CycleMetrics, body_length: f64) -> f64 {
        let len = 1e-5 * body_length;
        [
            (self.stride_m, reference.stride_m, len),
            (self.lateral_m, reference.lateral_m, len),
            (self.power_w, reference.power_w, 1e-6),
            (self.head_force_n, reference.head_force_n, 1e-6),
            (self.heading_change_rad, reference.heading_change_rad, 1e-4),
        ]
        .into_iter()
        .map(|(d, r, floor): (f64, f64, f64)| d.abs() / r.abs().max(floor))
        .fold(0.0, f64::max)
    }
}

impl MetricDifferences {
    /// The largest difference over the metrics in units of what issue 13's validation allows:
    /// `|d| / max(rtol |m_ref|, floor)` with the floors of [`max_error`](Self::max_error); `<= 1`
    /// means every metric is within `rtol` relative or within its absolute floor.
    pub fn worst_ratio(&self, reference: &CycleMetrics, body_length: f64, rtol: f64) -> f64 {
        self.allowance_ratios(reference, body_length, rtol).worst()
    }

    /// Each metric's difference over its allowance, `|d| / max(rtol |m_ref|, floor)` (floors
    /// 1e-5 body lengths, 1e-6 W, 1e-6 N, 1e-4 rad; model page §8): `<= 1` holds. A metric near
    /// zero (a straight gait's lateral displacement) is measured against its floor, so a
    /// sub-micrometre difference does not read as a large relative error.
    pub fn allowance_ratios(
        &self,
        reference: &CycleMetrics,
        body_length: f64,
        rtol: f64,
    ) -> AllowanceRatios {
        let len = 1e-5 * body_length;
        let ratio = |d: f64, r: f64, floor: f64| d.abs() / (rtol * r.abs()).max(floor);
        AllowanceRatios {
            stride: ratio(self.stride_m, reference.stride_m, len),
            lateral: ratio(self.lateral_m, reference.lateral_m, len),
            power: ratio(self.power_w, reference.power_w, 1e-6),
            head_force: ratio(self.head_force_n, reference.head_force_n, 1e-6),
            heading_change: ratio(self.heading_change_rad, reference.heading_change_rad, 1e-4),
        }
    }
}

/// Each metric's difference from a reference over its allowance
/// ([`MetricDifferences::allowance_ratios`]): `<= 1` holds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AllowanceRatios {
    /// `S_L`.
    pub stride: f64,
    /// Lateral displacement.
    pub lateral: f64,
    /// `P`.
    pub power: f64,
    /// `F_h`.
    pub head_force: f64,
    /// Heading change.
    pub heading_change: f64,
}

impl AllowanceRatios {
    /// The largest ratio (infinite if one is NaN).
    pub fn worst(&self) -> f64 {
        [
            self.stride,
            self.lateral,
            self.power,
            self.head_force,
            self.heading_change,
        ]
        .into_iter()
        .fold(
            0.0,
            |m: f64, r| if r.is_nan() { f64::INFINITY } else { m.max(r) },
        )
    }
}

/// The relative allowance of a `verify` (model page §8: 0.3 %).
pub const VERIFY_RTOL: f64 = 3e-3;

/// A steady-state run and its re-run at a tighter tolerance: what `--verify` reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    /// The tightening factor (10 for `verify`).
    pub factor: f64,
    /// The steady cycle of the run as asked for.
    pub metrics: CycleMetrics,
    /// The steady cycle of the tighter run.
    pub reference: CycleMetrics,
    /// `reference - metrics`, per metric.
    pub differences: MetricDifferences,
    /// [`MetricDifferences::max_error`] of the run against the reference.
    pub max_error: f64,
    /// Each metric's difference over its allowance ([`VERIFY_RTOL`] relative or its floor;
    /// [`MetricDifferences::allowance_ratios`]): `<= 1` holds.
    pub allowance_ratios: AllowanceRatios,
    /// The largest of `allowance_ratios`.
    pub allowance_ratio: f64,
    /// How the run was integrated.
    pub accuracy: Option<AccuracyReport>,
    /// How the reference was integrated.
    pub reference_accuracy: Option<AccuracyReport>,
}

/// Runs `build(accuracy)` and `build(accuracy.tightened(factor))` to the steady state and reports
/// each metric's difference (`factor` 10 for a `verify`; model page §8's converged reference is
/// 100). `build` makes a fresh model for the given accuracy (for a [`crate::Scenario`], set its
/// accuracy and build it).
///
/// # Errors
/// [`MetricsError::NotSteady`] if either run hit its cycle cap; any error of `build` or of the
/// runs.
pub fn verify<L, F>(
    mut build: F,
    accuracy: Accuracy,
    factor: f64,
    wave: Option<WaveDirection>,
    options: &SteadyOptions,
) -> Result<Verification, MetricsError>
where
    L: Locomotor,
    F: FnMut(Accuracy) -> Result<L, MetricsError>,
{
    let mut run =
        |acc: Accuracy| -> Result<(CycleMetrics, Option<AccuracyReport>, f64), MetricsError> {
            let mut model = build(acc)?;
            let state = run_to_steady(&mut model, wave, options)?;
            let m = *state.steady_metrics()?;
            Ok((
                m,
                model.run_stats().map(AccuracyReport::from),
                model.chain().body_length(),
            ))
        };
    let (metrics, accuracy_report, body_length) = run(accuracy)?;
    let (reference, reference_accuracy, _) = run(accuracy.tightened(factor))?;
    Ok(Verification::new(
        factor,
        metrics,
        reference,
        body_length,
        accuracy_report,
        reference_accuracy,
    ))
}

impl Verification {
    /// The verification of `metrics` against `reference` (the run at `factor` times tighter
    /// accuracy) for a body of `body_length` (m): the differences, `max_error` and the
    /// allowance ratios.
    pub fn new(
        factor: f64,
        metrics: CycleMetrics,
        reference: CycleMetrics,
        body_length: f64,
        accuracy: Option<AccuracyReport>,
        reference_accuracy: Option<AccuracyReport>,
    ) -> Self {
        let differences = MetricDifferences::between(&metrics, &reference);
        let allowance_ratios = differences.allowance_ratios(&reference, body_length, VERIFY_RTOL);
        Self {
            factor,
            metrics,
            reference,
            max_error: differences.max_error(&reference, body_length),
            allowance_ratio: allowance_ratios.worst(),
            allowance_ratios,
            differences,
            accuracy,
            reference_accuracy,
        }
    }
}
