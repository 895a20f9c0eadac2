//! The [`Controller`] interface and the two shipped controllers.

use gaits::{GaitKind, GaitParams};
use nalgebra::Vector2;

use crate::error::check;
use crate::sensing::wrap;
use crate::turn_map::Branch;
use crate::{ControlError, Sensed, TurnMap};

/// A gait command: one of the paper's gaits with its parameters (amplitude, frequency, phase
/// lag, offset psi), applied to the online source with its C2 blend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaitCommand {
    /// The gait kind.
    pub kind: GaitKind,
    /// Its parameters (rad, Hz).
    pub params: GaitParams,
}

/// What a controller decided at a tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Decision {
    /// A new command, or `None` to keep the current one.
    pub command: Option<GaitCommand>,
    /// Whether the task is done (the run loop stops).
    pub done: bool,
}

/// A controller called at its own rate with the sensed state, returning new commands.
///
/// The run loop ([`run`](crate::run)) calls [`update`](Self::update) every `1 / rate_hz()`
/// seconds of simulated time (the first call at the start), applies the command at that time
/// and lets the integrator take its own steps to the next tick.
pub trait Controller {
    /// The call rate (Hz, > 0).
    fn rate_hz(&self) -> f64;
    /// One tick: read `sensed`, decide.
    fn update(&mut self, sensed: &Sensed) -> Decision;
}

/// Settings of a [`HeadingController`].
///
/// The PI law acts on the heading rate: `kp` and `ki` say how fast the heading error is taken
/// out (with an exact map the error decays as `e' = -kp e - ki int e`), independently of the
/// substrate; the [`TurnMap`] translates the rate into an offset psi.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingGains {
    /// Proportional gain (rad/s of commanded heading rate per rad of heading error, 1/s, >= 0;
    /// default 1).
    pub kp: f64,
    /// Integral gain (rad/s of heading rate per rad s of error, 1/s^2, >= 0; default 0.2,
    /// below the critical `kp^2 / 4`, so the nominal loop does not oscillate: its poles are at
    /// -0.28 and -0.72 1/s): takes out the map's error, such as its linear interpolation
    /// across the reversal.
    ///
    /// The defaults were chosen on fine sand (11 links, A 30 deg, f 1 Hz, the test
    /// `the_heading_is_held_on_fine_sand_from_start_errors_of_5_45_and_120_deg`): from start
    /// errors of 5, 45 and 120 deg the heading is within 0.25 deg of the target 11 s after the
    /// start; kp 0.5 with ki 0.05 was still up to 2.5 deg off 19 s after it.
    pub ki: f64,
    /// Call rate (Hz, > 0; default 50).
    pub rate_hz: f64,
}

impl Default for HeadingGains {
    fn default() -> Self {
        Self {
            kp: 1.0,
            ki: 0.2,
            rate_hz: 50.0,
        }
    }
}

impl HeadingGains {
    fn validate(&self) -> Result<(), ControlError> {
        check("kp", self.kp, self.kp >= 0.0, "finite, >= 0 1/s")?;
        check("ki", self.ki, self.ki >= 0.0, "finite, >= 0 1/s^2")?;
        check(
            "rate_hz",
            self.rate_hz,
            self.rate_hz > 0.0 && self.rate_hz <= 1e4,
            "in (0, 1e4] Hz",
        )?;
        Ok(())
    }
}

/// PI control of the filtered body-axis heading ([`Sensed::heading_rad`]) through the offset psi
/// of the turning gait (6), by inverting the measured [`TurnMap`] of the plant:
///
/// ```text
/// e   = wrap(target - heading)                           (rad, in (-pi, pi])
/// w   = clamp(kp e + ki I, f r_min, f r_max)              (commanded heading rate, rad/s)
/// I  += e dt  only while w is not clamped, or when e drives it back inside (anti-windup by
///             conditional integration)
/// psi = map^-1(w / f)  on one of the two branches (below) (rad)
/// ```
///
/// `f` is the base gait's frequency and `[r_min, r_max]` the turns per cycle the map reaches
/// ([`TurnMap::turn_range`]). **Across a reversal** (fine sand: small offsets turn the body
/// weakly one way, large ones strongly the other; see [`TurnMap`]) the map has no single
/// inverse. The controller inverts it on one of its two *branches* (the monotonic runs of
/// samples that end at the most clockwise and the most counter-clockwise turn), which together
/// reach every rate in `[r_min, r_max]` and overlap around zero: it keeps the branch it is on
/// while that branch reaches the commanded rate, and changes to the other only when it does not
/// (hysteresis over the overlap, so holding a heading does not chatter between the branches).
/// So it commands the offsets of largest authority for the needed sign: a heading error is
/// taken out at the rate the gains ask for, where the former sign-only controller crept along
/// the zero crossing at psi 6.8 deg on fine sand (where the turn vanishes and its authority is
/// smallest). Holding a heading, it sits at the zero crossing of its branch (on fine sand near
/// psi +-6.8 deg, where the turn changes sign steeply), not at psi 0 (where the small offsets'
/// turn has the other sign). A monotonic map is one branch: plain inversion.
///
/// The command is the turning gait with the base amplitude, frequency and phase lag and
/// `offset = psi`.
#[derive(Clone, Debug)]
pub struct HeadingController {
    gains: HeadingGains,
    map: TurnMap,
    base: GaitParams,
    target_rad: f64,
    integral: f64,
    last_time: Option<f64>,
    psi: f64,
    rate: f64,
    branch: Option<Branch>,
}

impl HeadingController {
    /// A controller holding `target_rad` (world frame, CCW from +x) with the gait `base`
    /// (its offset is ignored) on a plant whose turn map is `map` (measured for this robot,
    /// environment and base gait by [`TurnMap::probe`]).
    ///
    /// # Errors
    /// [`ControlError::InvalidOption`] for bad gains, a non-finite target or a base frequency
    /// that is not finite and > 0.
    pub fn new(
        gains: HeadingGains,
        map: TurnMap,
        base: GaitParams,
        target_rad: f64,
    ) -> Result<Self, ControlError> {
        gains.validate()?;
        check("target_heading_rad", target_rad, true, "finite")?;
        check(
            "frequency_hz",
            base.frequency_hz,
            base.frequency_hz > 0.0,
            "finite, > 0 Hz",
        )?;
        Ok(Self {
            gains,
            map,
            base,
            target_rad,
            integral: 0.0,
            last_time: None,
            psi: 0.0,
            rate: 0.0,
            branch: None,
        })
    }

    /// Sets the target heading (rad), keeping the integral.
    pub fn set_target(&mut self, target_rad: f64) {
        if target_rad.is_finite() {
            self.target_rad = target_rad;
        }
    }

    /// The target heading (rad).
    pub fn target_rad(&self) -> f64 {
        self.target_rad
    }

    /// The last offset psi commanded (rad).
    pub fn psi_rad(&self) -> f64 {
        self.psi
    }

    /// The last heading rate commanded (rad/s, after the clamp).
    pub fn rate_rad_per_s(&self) -> f64 {
        self.rate
    }

    /// The turn map the controller inverts.
    pub fn map(&self) -> &TurnMap {
        &self.map
    }

    /// The integral state (rad s).
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Clears the integral state (a new manoeuvre starts from the proportional term alone).
    pub fn clear_integral(&mut self) {
        self.integral = 0.0;
    }

    /// One PI step at `time_s` with the measured heading; returns psi (rad).
    pub fn step(&mut self, time_s: f64, heading_rad: f64) -> f64 {
        let e = wrap(self.target_rad - heading_rad);
        let dt = self.last_time.map_or(0.0, |t| (time_s - t).max(0.0));
        self.last_time = Some(time_s);
        let f = self.base.frequency_hz;
        let (lo, hi) = self.map.turn_range();
        let (lo, hi) = (lo * f, hi * f);
        let trial = self.integral + e * dt;
        let w_trial = self.gains.kp * e + self.gains.ki * trial;
        // Conditional integration: keep the new integral unless it is what pushes the rate past
        // the clamp.
        if (lo..=hi).contains(&w_trial) || (e * self.integral < 0.0) {
            self.integral = trial;
        }
        let w = (self.gains.kp * e + self.gains.ki * self.integral).clamp(lo, hi);
        self.rate = w;
        let r = w / f;
        let branch = match self.branch {
            Some(b) if self.map.reaches(b, r) => b,
            _ => self.map.branch_for(r),
        };
        self.branch = Some(branch);
        self.psi = self.map.invert(branch, r);
        self.psi
    }

    fn command(&self) -> GaitCommand {
        GaitCommand {
            kind: GaitKind::Turning,
            params: GaitParams {
                offset_rad: self.psi,
                ..self.base
            },
        }
    }
}

impl Controller for HeadingController {
    fn rate_hz(&self) -> f64 {
        self.gains.rate_hz
    }

    fn update(&mut self, sensed: &Sensed) -> Decision {
        self.step(sensed.time_s, sensed.heading_rad);
        Decision {
            command: Some(self.command()),
            done: false,
        }
    }
}

/// Follows a list of waypoints: the target heading of an inner [`HeadingController`] is the
/// direction from the centre of mass to the current waypoint; a waypoint is reached when the
/// centre of mass comes within `arrival_radius_m` of it, and the run is done after the last.
///
/// **Orbits.** A waypoint inside the robot's smallest turning circle (at the controller's
/// largest offset) cannot be reached by steering at it: the robot would circle it for ever.
/// The follower counts how far the bearing from the centre of mass to the waypoint has turned
/// since it began the approach; after a full revolution (2 pi) without arrival it **breaks
/// off**: it holds the heading it has (target = the current heading, integral cleared) and goes
/// straight until it is `2 d_max` from the waypoint, `d_max` being the largest distance over that
/// last revolution (at least the orbit's radius, so the waypoint is then outside both turning
/// circles), and then approaches again. [`escaping`](Self::escaping) says when it is breaking
/// off.
#[derive(Clone, Debug)]
pub struct WaypointFollower {
    heading: HeadingController,
    waypoints: Vec<Vector2<f64>>,
    arrival_radius_m: f64,
    current: usize,
    reached_at: Vec<f64>,
    orbit: OrbitWatch,
}

/// The bearing sweep of the current approach (see [`WaypointFollower`]).
#[derive(Clone, Copy, Debug, Default)]
struct OrbitWatch {
    /// Bearing at the last tick (rad).
    last_bearing: Option<f64>,
    /// Bearing turned since the approach began (rad, signed).
    swept: f64,
    /// Half revolutions completed in `swept` (`floor(|swept| / pi)`).
    halves: u32,
    /// Largest distance (m) in the previous half revolution and in the current one.
    previous_half_max: f64,
    current_half_max: f64,
    /// Breaking off: the heading held (rad) and the distance (m) to reach before approaching again.
    escape: Option<(f64, f64)>,
}

impl OrbitWatch {
    /// Records a tick at `bearing` and `distance`; returns the escape distance when this tick
    /// completes a revolution.
    fn observe(&mut self, bearing: f64, distance: f64) -> Option<f64> {
        if let Some(last) = self.last_bearing {
            self.swept += wrap(bearing - last);
        }
        self.last_bearing = Some(bearing);
        let halves = (self.swept.abs() / core::f64::consts::PI).floor() as u32;
        if halves != self.halves {
            self.halves = halves;
            self.previous_half_max = self.current_half_max;
            self.current_half_max = 0.0;
        }
        self.current_half_max = self.current_half_max.max(distance);
        (halves >= 2).then(|| 2.0 * self.previous_half_max.max(self.current_half_max))
    }
}

impl WaypointFollower {
    /// A follower of `waypoints` (world frame, m; at least one) with arrival radius
    /// `arrival_radius_m` (> 0) on top of `heading` (its target is overwritten).
    ///
    /// # Errors
    /// [`ControlError::InvalidWaypoints`], [`ControlError::InvalidOption`].
    pub fn new(
        heading: HeadingController,
        waypoints: Vec<Vector2<f64>>,
        arrival_radius_m: f64,
    ) -> Result<Self, ControlError> {
        if waypoints.is_empty() {
            return Err(ControlError::InvalidWaypoints {
                reason: "the list is empty; give at least one [x, y] point",
            });
        }
        if waypoints
            .iter()
            .any(|w| !(w.x.is_finite() && w.y.is_finite()))
        {
            return Err(ControlError::InvalidWaypoints {
                reason: "a coordinate is not finite",
            });
        }
        check(
            "arrival_radius_m",
            arrival_radius_m,
            arrival_radius_m > 0.0,
            "finite, > 0 m",
        )?;
        let n = waypoints.len();
        Ok(Self {
            heading,
            waypoints,
            arrival_radius_m,
            current: 0,
            reached_at: Vec::with_capacity(n),
            orbit: OrbitWatch::default(),
        })
    }

    /// Whether the follower is breaking off an orbit (going straight to approach again; see
    /// [`WaypointFollower`]).
    pub fn escaping(&self) -> bool {
        self.orbit.escape.is_some()
    }

    /// Index of the waypoint being approached (`== len` when all are reached).
    pub fn current(&self) -> usize {
        self.current
    }

    /// The waypoints.
    pub fn waypoints(&self) -> &[Vector2<f64>] {
        &self.waypoints
    }

    /// Times (s) at which the waypoints were reached, in order.
    pub fn reached_at(&self) -> &[f64] {
        &self.reached_at
    }

    /// The inner heading controller.
    pub fn heading(&self) -> &HeadingController {
        &self.heading
    }
}

impl Controller for WaypointFollower {
    fn rate_hz(&self) -> f64 {
        self.heading.rate_hz()
    }

    fn update(&mut self, sensed: &Sensed) -> Decision {
        while let Some(w) = self.waypoints.get(self.current) {
            if (w - sensed.com_m).norm() <= self.arrival_radius_m {
                self.reached_at.push(sensed.time_s);
                self.current += 1;
                self.orbit = OrbitWatch::default();
            } else {
                break;
            }
        }
        let Some(w) = self.waypoints.get(self.current) else {
            return Decision {
                command: None,
                done: true,
            };
        };
        let d = w - sensed.com_m;
        let distance = d.norm();
        let bearing = d.y.atan2(d.x);
        if let Some((held, escape_distance)) = self.orbit.escape {
            if distance < escape_distance {
                self.heading.set_target(held);
                return self.heading.update(sensed);
            }
            // Far enough: approach again, with a fresh sweep.
            self.orbit = OrbitWatch::default();
        }
        if let Some(escape_distance) = self.orbit.observe(bearing, distance) {
            self.orbit.escape = Some((sensed.heading_rad, escape_distance));
            self.heading.clear_integral();
            self.heading.set_target(sensed.heading_rad);
            return self.heading.update(sensed);
        }
        // Keep the target near the unwrapped heading so that the error is the short way round.
        let target = sensed.heading_rad + wrap(bearing - sensed.heading_rad);
        self.heading.set_target(target);
        self.heading.update(sensed)
    }
}
