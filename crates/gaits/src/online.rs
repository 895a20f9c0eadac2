//! Online shape sources: gait commands changed between integration steps, with C2 retargeting
//! ([`CommandedGait`], [`ShapeSource`], [`WaveCommand`]; also re-exported at the crate root).
//!
//! # How a source with commands fits [`ShapeTrajectory`]
//! An integrator calls [`ShapeTrajectory::evaluate`] (`&self`) at trial times inside a step, and
//! may retry a step shorter, so evaluation must not change the source. Commands therefore go
//! through `&mut self` **between** steps, at an explicit time `t_c` (the integrator's current
//! time): [`ShapeSource::command`]. From `t_c` on, the source is a closed-form function of time
//! until the next command, so every trial time inside a step sees the same trajectory. Times
//! before the latest command are not the history: they evaluate the latest closed form extended
//! backwards (an integrator never asks for them).
//!
//! # The C2 retarget ([`CommandedGait`])
//! Every commanded quantity `q` (the frequency, and per joint the amplitude, phase and offset of
//! the serpenoid `phi_k = a_k sin(theta + p_k) + o_k`) follows, over the blend window `w` after a
//! command, the quintic `q(t_c + u w)`, `u in [0, 1]`, that starts from the current value, rate
//! and acceleration `(q0, q0', q0'')` and ends at the target `q1` at rest (`q' = q'' = 0`):
//!
//! ```text
//! q(u) = q0 + V u + (Ac/2) u² + c3 u³ + c4 u⁴ + c5 u⁵,   V = q0' w,  Ac = q0'' w²,  D = q1 - q0
//! c3 = 10 D - 6 V - 1.5 Ac,   c4 = -15 D + 8 V + 1.5 Ac,   c5 = 6 D - 3 V - 0.5 Ac
//! ```
//!
//! (the minimum-jerk profile; from rest it is the quintic smoothstep [`smoothstep5`](crate::smoothstep5)
//! `q0 + D s(u)`). So `q`, `q'` and `q''` are continuous at the command and at the window's end,
//! also when a command arrives during a blend, and the joint angles are C2. The phase is the
//! integral of the frequency, `theta(t) = theta(t_c) + 2 pi int_{t_c}^t f`, in closed form (the
//! quintic's integral), so a frequency change keeps the phase continuous. Per-joint target phases
//! are taken modulo 2 pi to the value nearest the current one (the shortest way round).
//!
//! **Bound of the blend** (from rest, the usual case): `|q'| <= 15 |D| / (8 w)` and
//! `|q''| <= 10 |D| / (sqrt(3) w²)`. The joint acceleration during a blend is then bounded by the
//! product rule on `phi = a sin(theta + p) + o` (see [`CommandedGait::acceleration_bound`]).
use core::f64::consts::TAU;

use crate::error::{finite, frequency, positive};
use crate::paper::{GaitKind, GaitParams, joint_phase_offset};
use crate::trajectory::check_args;
use crate::{GaitError, ShapeTrajectory};

/// The target of a gait command: a serpenoid `phi_k = a_k sin(2 pi f t + p_k) + o_k` given by its
/// frequency (Hz) and per-joint amplitudes, phases and offsets (rad), slot `k` = joint `k + 1`.
///
/// Build it from one of the paper's gaits ([`WaveCommand::paper`]) or a per-joint table
/// ([`WaveCommand::table`]); [`WaveCommand::set_paper`] rewrites it in place (no allocation).
///
/// # Example
/// ```
/// use gaits::{GaitKind, GaitParams, WaveCommand};
/// let mut cmd = WaveCommand::paper(GaitKind::Forward, 11, GaitParams::from_degrees(30.0, 1.0, 32.7, 0.0))?;
/// cmd.set_paper(GaitKind::Turning, GaitParams::from_degrees(30.0, 1.0, 32.7, 10.0))?;
/// assert_eq!(cmd.offsets_rad()[0], 10f64.to_radians());
/// # Ok::<(), gaits::GaitError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct WaveCommand {
    frequency_hz: f64,
    amplitudes: Vec<f64>,
    phases: Vec<f64>,
    offsets: Vec<f64>,
}

impl WaveCommand {
    /// A command of no joints (a placeholder while the target is being rewritten in place).
    pub(crate) fn empty() -> Self {
        Self {
            frequency_hz: 1.0,
            amplitudes: Vec::new(),
            phases: Vec::new(),
            offsets: Vec::new(),
        }
    }

    /// The paper's gait `kind` (6)-(8) on `links` links with `params` (as [`crate::PaperGait::new`],
    /// except that a forward gait with an offset is accepted and is the turning gait).
    ///
    /// # Errors
    /// As [`crate::PaperGait::new`] (too few links, even links for (7)-(8), bad numbers).
    pub fn paper(kind: GaitKind, links: usize, params: GaitParams) -> Result<Self, GaitError> {
        if links < 2 {
            return Err(GaitError::TooFewLinks { links });
        }
        let n = links - 1;
        let mut cmd = Self {
            frequency_hz: 1.0,
            amplitudes: vec![0.0; n],
            phases: vec![0.0; n],
            offsets: vec![0.0; n],
        };
        cmd.set_paper(kind, params)?;
        Ok(cmd)
    }

    /// A per-joint table (all of length `N - 1`, amplitudes >= 0).
    ///
    /// # Errors
    /// [`GaitError::ParameterLength`] for mismatched lengths, [`GaitError::NonFinite`],
    /// [`GaitError::NegativeAmplitude`], [`GaitError::NonPositiveFrequency`].
    pub fn table(
        frequency_hz: f64,
        amplitudes_rad: &[f64],
        phases_rad: &[f64],
        offsets_rad: &[f64],
    ) -> Result<Self, GaitError> {
        let n = amplitudes_rad.len();
        let mut cmd = Self {
            frequency_hz: 1.0,
            amplitudes: vec![0.0; n],
            phases: vec![0.0; n],
            offsets: vec![0.0; n],
        };
        cmd.set_table(frequency_hz, amplitudes_rad, phases_rad, offsets_rad)?;
        Ok(cmd)
    }

    /// Rewrites the command as the paper's gait `kind` on the same chain, in place.
    ///
    /// # Errors
    /// As [`WaveCommand::paper`]; on error the command is unchanged.
    pub fn set_paper(&mut self, kind: GaitKind, params: GaitParams) -> Result<(), GaitError> {
        let links = self.amplitudes.len() + 1;
        if kind.needs_odd_links() && links.is_multiple_of(2) {
            return Err(GaitError::EvenLinks { links, kind });
        }
        let a = finite("amplitude_rad", params.amplitude_rad)?;
        if a < 0.0 {
            return Err(GaitError::NegativeAmplitude { value: a });
        }
        frequency(params.frequency_hz)?;
        let lag = finite("phase_lag_rad", params.phase_lag_rad)?;
        let psi = finite("offset_rad", params.offset_rad)?;
        self.frequency_hz = params.frequency_hz;
        for k in 0..self.amplitudes.len() {
            let (p, o) = joint_phase_offset(kind, links, k + 1, lag, psi);
            self.amplitudes[k] = a;
            self.phases[k] = p;
            self.offsets[k] = o;
        }
        Ok(())
    }

    /// Rewrites the command from a per-joint table of this command's length, in place.
    ///
    /// # Errors
    /// As [`WaveCommand::table`]; on error the command is unchanged.
    pub fn set_table(
        &mut self,
        frequency_hz: f64,
        amplitudes_rad: &[f64],
        phases_rad: &[f64],
        offsets_rad: &[f64],
    ) -> Result<(), GaitError> {
        let n = self.amplitudes.len();
        for (name, len) in [
            ("amplitudes_rad", amplitudes_rad.len()),
            ("phases_rad", phases_rad.len()),
            ("offsets_rad", offsets_rad.len()),
        ] {
            if len != n {
                return Err(GaitError::ParameterLength {
                    name,
                    expected: n,
                    found: len,
                });
            }
        }
        frequency(frequency_hz)?;
        for &a in amplitudes_rad {
            if finite("amplitude_rad", a)? < 0.0 {
                return Err(GaitError::NegativeAmplitude { value: a });
            }
        }
        for (&p, &o) in phases_rad.iter().zip(offsets_rad) {
            finite("phase_rad", p)?;
            finite("offset_rad", o)?;
        }
        self.frequency_hz = frequency_hz;
        self.amplitudes.copy_from_slice(amplitudes_rad);
        self.phases.copy_from_slice(phases_rad);
        self.offsets.copy_from_slice(offsets_rad);
        Ok(())
    }

    /// Number of joints, N - 1.
    pub fn joint_count(&self) -> usize {
        self.amplitudes.len()
    }
    /// Frequency (Hz).
    pub fn frequency_hz(&self) -> f64 {
        self.frequency_hz
    }
    /// Per-joint amplitudes (rad).
    pub fn amplitudes_rad(&self) -> &[f64] {
        &self.amplitudes
    }
    /// Per-joint phases (rad).
    pub fn phases_rad(&self) -> &[f64] {
        &self.phases
    }
    /// Per-joint offsets (rad).
    pub fn offsets_rad(&self) -> &[f64] {
        &self.offsets
    }
}

/// A shape trajectory whose command can change between integration steps (see the module docs
/// of how this fits [`ShapeTrajectory`]).
pub trait ShapeSource: ShapeTrajectory {
    /// Sets a new target at time `t` (s), normally the integrator's current time. Joint angles
    /// stay C2 through the change (each source states how).
    ///
    /// # Errors
    /// [`GaitError::CommandInPast`] if `t` is before the latest command or advance;
    /// [`GaitError::ParameterLength`] for a command of another joint count.
    fn command(&mut self, t: f64, command: &WaveCommand) -> Result<(), GaitError>;

    /// The current target (the latest command).
    fn target(&self) -> &WaveCommand;

    /// Commands the paper's gait `kind` with `params` at `t` (s) on the same chain. Default: a
    /// copy of the target rewritten by [`WaveCommand::set_paper`] (allocates); the shipped
    /// sources override it without allocation.
    ///
    /// # Errors
    /// As [`WaveCommand::set_paper`] and [`command`](Self::command); on error nothing changes.
    fn command_paper(
        &mut self,
        t: f64,
        kind: GaitKind,
        params: GaitParams,
    ) -> Result<(), GaitError> {
        let mut target = self.target().clone();
        target.set_paper(kind, params)?;
        self.command(t, &target)
    }

    /// Moves the source's internal state to time `t` (s) without changing what it evaluates to
    /// (a stateful source, e.g. [`Cpg`](crate::Cpg), re-anchors its integration there, making
    /// later evaluation cheaper). Default: nothing.
    ///
    /// # Errors
    /// As [`command`](Self::command) for a `t` in the past.
    fn advance_to(&mut self, t: f64) -> Result<(), GaitError> {
        let _ = t;
        Ok(())
    }
}

/// A C2 retarget of one quantity: the quintic from `(q0, q0', q0'')` at `t0` to `q1` at rest at
/// `t0 + w` (module docs), constant `q1` after.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Quintic {
    t0: f64,
    w: f64,
    q0: f64,
    v: f64,
    a: f64,
    c3: f64,
    c4: f64,
    c5: f64,
    q1: f64,
    /// A retarget that moves nothing (`q0 == q1`, all coefficients zero): `q` is `q1` at
    /// every `t`, at rest.
    still: bool,
}

impl Quintic {
    /// The constant `q`.
    pub(crate) fn constant(t0: f64, q: f64) -> Self {
        Self {
            t0,
            w: 1.0,
            q0: q,
            v: 0.0,
            a: 0.0,
            c3: 0.0,
            c4: 0.0,
            c5: 0.0,
            q1: q,
            still: true,
        }
    }

    /// From the current value, rate, acceleration at `t0` to `q1` at rest over `w` (> 0) s.
    pub(crate) fn retarget(t0: f64, w: f64, (q0, dq0, ddq0): (f64, f64, f64), q1: f64) -> Self {
        let v = dq0 * w;
        let a = ddq0 * w * w;
        let d = q1 - q0;
        let (c3, c4, c5) = (
            10.0 * d - 6.0 * v - 1.5 * a,
            -15.0 * d + 8.0 * v + 1.5 * a,
            6.0 * d - 3.0 * v - 0.5 * a,
        );
        Self {
            t0,
            w,
            q0,
            v,
            a,
            c3,
            c4,
            c5,
            q1,
            still: v == 0.0 && a == 0.0 && c3 == 0.0 && c4 == 0.0 && c5 == 0.0 && q0 == q1,
        }
    }

    /// `(q, q', q'')` at `t` (s).
    #[inline]
    pub(crate) fn eval(&self, t: f64) -> (f64, f64, f64) {
        if self.still {
            // What the polynomial gives (`q0 + u 0`, `0 / w`), but for the sign of a zero.
            return (self.q1, 0.0, 0.0);
        }
        let u = (t - self.t0) / self.w;
        if u >= 1.0 {
            return (self.q1, 0.0, 0.0);
        }
        let (v, a, c3, c4, c5) = (self.v, self.a, self.c3, self.c4, self.c5);
        let q = self.q0 + u * (v + u * (0.5 * a + u * (c3 + u * (c4 + u * c5))));
        let dq = v + u * (a + u * (3.0 * c3 + u * (4.0 * c4 + u * 5.0 * c5)));
        let ddq = a + u * (6.0 * c3 + u * (12.0 * c4 + u * 20.0 * c5));
        (q, dq / self.w, ddq / (self.w * self.w))
    }

    /// `int_{t0}^{t} q` (s times the unit of `q`).
    pub(crate) fn integral(&self, t: f64) -> f64 {
        let poly = |u: f64| {
            u * (self.q0
                + u * (0.5 * self.v
                    + u * (self.a / 6.0
                        + u * (0.25 * self.c3 + u * (0.2 * self.c4 + u * self.c5 / 6.0)))))
        };
        let u = (t - self.t0) / self.w;
        if u >= 1.0 {
            self.w * poly(1.0) + self.q1 * (t - self.t0 - self.w)
        } else {
            self.w * poly(u)
        }
    }

    /// The target.
    pub(crate) fn target(&self) -> f64 {
        self.q1
    }

    /// Whether `q` at `t` is the target `q1` at rest, as [`eval`](Self::eval) gives it: past the
    /// window's end (the same test as `eval`'s), or a retarget that moves nothing (all
    /// coefficients zero and `q0 == q1`, so the polynomial is `q1` exactly at every `t`).
    #[inline]
    pub(crate) fn settled(&self, t: f64) -> bool {
        self.still || (t - self.t0) / self.w >= 1.0
    }
}

/// The value of `target + 2 pi m` nearest `current`.
pub(crate) fn nearest_turn(current: f64, target: f64) -> f64 {
    target + TAU * ((current - target) / TAU).round()
}

/// An online serpenoid gait, `phi_k(t) = a_k(t) sin(theta(t) + p_k(t)) + o_k(t)` with
/// `theta' = 2 pi f(t)`, whose target ([`WaveCommand`]: frequency, amplitude, phase lag, offset,
/// gait kind or a per-joint table) changes between steps through [`ShapeSource::command`] or the
/// shortcuts ([`set_params`](Self::set_params)), each quantity following the C2 quintic retarget
/// of the module docs over the blend window.
///
/// Away from blends it is exactly the [`Serpenoid`](crate::Serpenoid) of the target (with the
/// phase `theta` carried over from the past). [`period`](ShapeTrajectory::period) is `None`;
/// [`time_scale`](ShapeTrajectory::time_scale) is the shorter of `1 / f` of the target and of the
/// frequency at the latest command. Evaluation is closed form and does not allocate.
///
/// # Example
/// ```
/// use gaits::{CommandedGait, GaitKind, GaitParams, ShapeTrajectory};
/// let lag = gaits::one_wavelength_phase_lag(11);
/// let mut gait = CommandedGait::paper(GaitKind::Forward, 11, GaitParams { amplitude_rad: 0.5,
///     frequency_hz: 1.0, phase_lag_rad: lag, offset_rad: 0.0 })?;
/// // At t = 2.3 s steer: psi = 10 deg, blended in over the window (default half a period).
/// gait.set_params(2.3, GaitKind::Turning, GaitParams { offset_rad: 10f64.to_radians(),
///     ..*gait.params() })?;
/// let mut phi = [0.0; 10];
/// gait.angles(2.3 + gait.blend_s(), &mut phi)?;
/// assert_eq!(gait.time_scale(), Some(1.0));
/// # Ok::<(), gaits::GaitError>(())
/// ```
#[derive(Clone, Debug)]
pub struct CommandedGait {
    blend_s: f64,
    last_command_s: f64,
    phase_at_t0: f64,
    frequency: Quintic,
    amplitudes: Vec<Quintic>,
    phases: Vec<Quintic>,
    offsets: Vec<Quintic>,
    /// Per joint: `(sin, cos)` of its target phase, for the settled phases' angle addition.
    phase_sin_cos: Vec<(f64, f64)>,
    target: WaveCommand,
    params: GaitParams,
    kind: Option<GaitKind>,
}

impl CommandedGait {
    /// The online gait that starts at `t = 0` on `command` (reached, no blend), with the blend
    /// window half a period of its frequency (change it with [`with_blend_s`](Self::with_blend_s)).
    pub fn new(command: WaveCommand) -> Self {
        let n = command.joint_count();
        let mut amplitudes = Vec::with_capacity(n);
        let mut phases = Vec::with_capacity(n);
        let mut offsets = Vec::with_capacity(n);
        for k in 0..n {
            amplitudes.push(Quintic::constant(0.0, command.amplitudes[k]));
            phases.push(Quintic::constant(0.0, command.phases[k]));
            offsets.push(Quintic::constant(0.0, command.offsets[k]));
        }
        Self {
            blend_s: 0.5 / command.frequency_hz,
            last_command_s: 0.0,
            phase_at_t0: 0.0,
            frequency: Quintic::constant(0.0, command.frequency_hz),
            amplitudes,
            phase_sin_cos: phases.iter().map(|p| p.target().sin_cos()).collect(),
            phases,
            offsets,
            params: GaitParams {
                amplitude_rad: command.amplitudes.first().copied().unwrap_or(0.0),
                frequency_hz: command.frequency_hz,
                phase_lag_rad: 0.0,
                offset_rad: 0.0,
            },
            kind: None,
            target: command,
        }
    }

    /// The online gait starting on the paper's gait `kind` with `params` (see [`WaveCommand::paper`]).
    ///
    /// # Errors
    /// As [`WaveCommand::paper`].
    pub fn paper(kind: GaitKind, links: usize, params: GaitParams) -> Result<Self, GaitError> {
        let mut g = Self::new(WaveCommand::paper(kind, links, params)?);
        g.params = params;
        g.kind = Some(kind);
        Ok(g)
    }

    /// The same gait with blend window `blend_s` (s, > 0) for later commands.
    ///
    /// # Errors
    /// [`GaitError::NonPositive`] or [`GaitError::NonFinite`].
    pub fn with_blend_s(mut self, blend_s: f64) -> Result<Self, GaitError> {
        self.set_blend_s(blend_s)?;
        Ok(self)
    }

    /// Sets the blend window (s, > 0) for later commands.
    ///
    /// # Errors
    /// [`GaitError::NonPositive`] or [`GaitError::NonFinite`].
    pub fn set_blend_s(&mut self, blend_s: f64) -> Result<(), GaitError> {
        self.blend_s = positive("blend_s", blend_s)?;
        Ok(())
    }

    /// The blend window (s).
    pub fn blend_s(&self) -> f64 {
        self.blend_s
    }

    /// The paper parameters of the latest [`set_params`](Self::set_params) (or construction by
    /// [`paper`](Self::paper)); after a table command their amplitude and frequency are the
    /// table's first amplitude and its frequency.
    pub fn params(&self) -> &GaitParams {
        &self.params
    }

    /// The paper gait kind of the latest paper command, `None` after a table command.
    pub fn kind(&self) -> Option<GaitKind> {
        self.kind
    }

    /// Time of the latest command (s).
    pub fn last_command_s(&self) -> f64 {
        self.last_command_s
    }

    /// Commands the paper's gait `kind` with `params` at time `t` (s); no allocation.
    ///
    /// # Errors
    /// As [`WaveCommand::set_paper`] and [`ShapeSource::command`]; on error nothing changes.
    pub fn set_params(
        &mut self,
        t: f64,
        kind: GaitKind,
        params: GaitParams,
    ) -> Result<(), GaitError> {
        self.check_time(t)?;
        let mut target = core::mem::replace(&mut self.target, WaveCommand::empty());
        let result = target.set_paper(kind, params);
        if result.is_ok() {
            self.retarget(t, &target);
            self.params = params;
            self.kind = Some(kind);
        }
        // On error set_paper left the target unchanged: put it back as it was.
        self.target = target;
        result
    }

    /// The bound on `|phi_k''|` (rad/s²) during and after a blend that starts at rest, from the
    /// product rule on `phi = a sin(theta + p) + o` with the blend's peak rates: with
    /// `A = max(a0, a1)`, `W = 2 pi max(f0, f1) + max |p'|`, the bound is
    /// `max|o''| + max|a''| + 2 max|a'| W + A (W² + 2 pi max|f'| + max|p''|)`, each blend peak from
    /// the module docs (`15 |D| / (8 w)`, `10 |D| / (sqrt(3) w²)`).
    pub fn acceleration_bound(
        from: &WaveCommand,
        to: &WaveCommand,
        blend_s: f64,
        joint: usize,
    ) -> f64 {
        let w = blend_s;
        let rate = |d: f64| 15.0 * d.abs() / (8.0 * w);
        let acc = |d: f64| 10.0 * d.abs() / (3f64.sqrt() * w * w);
        let (a0, a1) = (from.amplitudes[joint], to.amplitudes[joint]);
        let dp = nearest_turn(from.phases[joint], to.phases[joint]) - from.phases[joint];
        let df = to.frequency_hz - from.frequency_hz;
        let big_w = TAU * from.frequency_hz.max(to.frequency_hz) + rate(dp);
        acc(to.offsets[joint] - from.offsets[joint])
            + acc(a1 - a0)
            + 2.0 * rate(a1 - a0) * big_w
            + a0.max(a1) * (big_w * big_w + TAU * rate(df) + acc(dp))
    }

    fn check_time(&self, t: f64) -> Result<(), GaitError> {
        finite("command time", t)?;
        if t < self.last_command_s {
            return Err(GaitError::CommandInPast {
                time: t,
                last: self.last_command_s,
            });
        }
        Ok(())
    }

    fn retarget(&mut self, t: f64, target: &WaveCommand) {
        let w = self.blend_s;
        let phase = self.phase(t).0;
        // Keep the phase reduced to one turn (accuracy for long runs); the per-joint phases
        // absorb nothing, so theta stays continuous modulo 2 pi, and sin(theta + p) exactly.
        self.phase_at_t0 = phase.rem_euclid(TAU);
        self.frequency = Quintic::retarget(t, w, self.frequency.eval(t), target.frequency_hz);
        for k in 0..self.amplitudes.len() {
            self.amplitudes[k] =
                Quintic::retarget(t, w, self.amplitudes[k].eval(t), target.amplitudes[k]);
            let current = self.phases[k].eval(t);
            let goal = nearest_turn(current.0, target.phases[k]);
            self.phases[k] = Quintic::retarget(t, w, current, goal);
            self.phase_sin_cos[k] = goal.sin_cos();
            self.offsets[k] = Quintic::retarget(t, w, self.offsets[k].eval(t), target.offsets[k]);
        }
        self.last_command_s = t;
    }

    /// The common phase `theta` (rad) and its first two derivatives at `t`.
    fn phase(&self, t: f64) -> (f64, f64, f64) {
        let (f, df, _) = self.frequency.eval(t);
        let theta = self.phase_at_t0 + TAU * self.frequency.integral(t);
        (theta, TAU * f, TAU * df)
    }

    /// `(sin, cos)` of `theta + p_k` for joint `k` at `t`, given `(sin, cos)` of `theta` and
    /// `p_k(t)`: by angle addition with the target phase's precomputed `(sin, cos)` when the
    /// phase is settled (the usual case: a paper command moves amplitudes and offsets, not the
    /// phases), which agrees with `sin_cos(theta + p)` to rounding; else directly.
    #[inline]
    fn wave_sin_cos(&self, k: usize, t: f64, theta: f64, sc: (f64, f64), p: f64) -> (f64, f64) {
        if self.phases[k].settled(t) {
            let (sp, cp) = self.phase_sin_cos[k];
            (sc.0 * cp + sc.1 * sp, sc.1 * cp - sc.0 * sp)
        } else {
            (theta + p).sin_cos()
        }
    }
}

impl ShapeTrajectory for CommandedGait {
    fn joint_count(&self) -> usize {
        self.amplitudes.len()
    }

    fn period(&self) -> Option<f64> {
        None
    }

    fn time_scale(&self) -> Option<f64> {
        let f = self
            .frequency
            .target()
            .max(self.frequency.eval(self.last_command_s).0);
        Some(1.0 / f)
    }

    fn evaluate(
        &self,
        t: f64,
        angles: &mut [f64],
        velocities: &mut [f64],
        accelerations: &mut [f64],
    ) -> Result<(), GaitError> {
        check_args(self.joint_count(), t, angles, velocities, accelerations)?;
        let (theta, dtheta, ddtheta) = self.phase(t);
        let sc = theta.sin_cos();
        for k in 0..self.amplitudes.len() {
            let (a, da, dda) = self.amplitudes[k].eval(t);
            let (p, dp, ddp) = self.phases[k].eval(t);
            let (o, d_o, dd_o) = self.offsets[k].eval(t);
            let (s, c) = self.wave_sin_cos(k, t, theta, sc, p);
            let w = dtheta + dp;
            let dw = ddtheta + ddp;
            angles[k] = a * s + o;
            velocities[k] = da * s + a * c * w + d_o;
            accelerations[k] = dda * s + 2.0 * da * c * w - a * s * w * w + a * c * dw + dd_o;
        }
        Ok(())
    }

    fn angles(&self, t: f64, angles: &mut [f64]) -> Result<(), GaitError> {
        finite("t", t)?;
        crate::error::buffer(self.joint_count(), angles.len())?;
        let theta = self.phase(t).0;
        let sc = theta.sin_cos();
        for (k, phi) in angles.iter_mut().enumerate() {
            let a = self.amplitudes[k].eval(t).0;
            let p = self.phases[k].eval(t).0;
            let s = self.wave_sin_cos(k, t, theta, sc, p).0;
            *phi = a * s + self.offsets[k].eval(t).0;
        }
        Ok(())
    }
}

impl ShapeSource for CommandedGait {
    fn command(&mut self, t: f64, command: &WaveCommand) -> Result<(), GaitError> {
        self.check_time(t)?;
        if command.joint_count() != self.joint_count() {
            return Err(GaitError::ParameterLength {
                name: "command joints",
                expected: self.joint_count(),
                found: command.joint_count(),
            });
        }
        self.retarget(t, command);
        self.target.clone_from(command);
        self.kind = None;
        self.params.amplitude_rad = command.amplitudes.first().copied().unwrap_or(0.0);
        self.params.frequency_hz = command.frequency_hz;
        Ok(())
    }

    fn target(&self) -> &WaveCommand {
        &self.target
    }

    fn command_paper(
        &mut self,
        t: f64,
        kind: GaitKind,
        params: GaitParams,
    ) -> Result<(), GaitError> {
        self.set_params(t, kind, params)
    }
}
