//! The general serpenoid wave `phi_j(t) = a_j sin(2 pi f t + p_j) + o_j`.

use core::f64::consts::TAU;

use crate::error::{finite, frequency};
use crate::trajectory::check_args;
use crate::{GaitError, Ramped, ShapeTrajectory};

/// A serpenoid travelling wave with per-joint amplitude, phase and offset and one frequency:
/// `phi_k(t) = a_k sin(2 pi f t + p_k) + o_k` for slot `k = 0..joint_count()`.
///
/// Derivatives: `phi_k' = 2 pi f a_k cos(2 pi f t + p_k)`,
/// `phi_k'' = -(2 pi f)² a_k sin(2 pi f t + p_k)`. Period `1 / f`.
///
/// Evaluation uses one `sin_cos` of the common phase `2 pi frac(f t)` (reduced to one cycle, so
/// accuracy does not degrade for large `t`) and per-joint coefficients `a_k cos p_k`,
/// `a_k sin p_k` precomputed at construction (angle addition): no per-joint trigonometry and no
/// allocation.
///
/// # Example
/// ```
/// use approx::assert_relative_eq;
/// use gaits::{Serpenoid, ShapeTrajectory};
/// let w = Serpenoid::new(2.0, &[0.5, 0.5], &[0.0, 1.0], &[0.0, 0.1])?;
/// let mut phi = [0.0; 2];
/// w.angles(0.1, &mut phi)?;
/// let theta = 2.0 * std::f64::consts::PI * 2.0 * 0.1;
/// assert_relative_eq!(phi[1], 0.5 * (theta + 1.0).sin() + 0.1, epsilon = 1e-12);
/// # Ok::<(), gaits::GaitError>(())
/// ```
///
/// With the `serde` feature it serialises as `{ frequency_hz, amplitudes_rad, phases_rad,
/// offsets_rad }` and is validated (as by [`Serpenoid::new`]) on deserialisation.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(try_from = "SerpenoidSpec", into = "SerpenoidSpec")
)]
pub struct Serpenoid {
    frequency_hz: f64,
    amplitudes: Vec<f64>,
    phases: Vec<f64>,
    offsets: Vec<f64>,
    /// Per joint: `[a cos p, a sin p, o]`.
    coefficients: Vec<[f64; 3]>,
}

/// Serialised form of a [`Serpenoid`].
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SerpenoidSpec {
    frequency_hz: f64,
    amplitudes_rad: Vec<f64>,
    phases_rad: Vec<f64>,
    offsets_rad: Vec<f64>,
}

#[cfg(feature = "serde")]
impl TryFrom<SerpenoidSpec> for Serpenoid {
    type Error = GaitError;
    fn try_from(s: SerpenoidSpec) -> Result<Self, GaitError> {
        Serpenoid::new(
            s.frequency_hz,
            &s.amplitudes_rad,
            &s.phases_rad,
            &s.offsets_rad,
        )
    }
}

#[cfg(feature = "serde")]
impl From<Serpenoid> for SerpenoidSpec {
    fn from(w: Serpenoid) -> Self {
        Self {
            frequency_hz: w.frequency_hz,
            amplitudes_rad: w.amplitudes,
            phases_rad: w.phases,
            offsets_rad: w.offsets,
        }
    }
}

impl Serpenoid {
    /// The table gait: joint `i = 1..N-1` (slot `i - 1`) follows
    /// `phi_i(t) = A_i sin(2 pi f t + c_i) + d_i`, with the amplitudes `A_i` and offsets `d_i`
    /// in degrees and the phases `c_i` in rad, as a scenario file's `kind = "table"` writes
    /// them. `c_i = (N - i) phi_lag`, `A_i = A`, `d_i = psi` is the paper's (6).
    ///
    /// # Errors
    /// As [`Serpenoid::new`].
    ///
    /// # Example
    /// ```
    /// use approx::assert_relative_eq;
    /// use gaits::{PaperGait, Serpenoid, ShapeTrajectory};
    /// let lag = 2.0 * std::f64::consts::PI / 5.0;
    /// let phases: Vec<f64> = (1..5).map(|i| (5 - i) as f64 * lag).collect();
    /// let table = Serpenoid::from_table_deg(1.0, &[30.0; 4], &phases, &[0.0; 4])?;
    /// let paper = PaperGait::forward_deg(5, 30.0, 1.0, lag)?;
    /// let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
    /// table.angles(0.3, &mut a)?;
    /// paper.angles(0.3, &mut b)?;
    /// for k in 0..4 {
    ///     assert_relative_eq!(a[k], b[k], epsilon = 1e-12);
    /// }
    /// # Ok::<(), gaits::GaitError>(())
    /// ```
    pub fn from_table_deg(
        frequency_hz: f64,
        amplitudes_deg: &[f64],
        phases_rad: &[f64],
        offsets_deg: &[f64],
    ) -> Result<Self, GaitError> {
        let amplitudes: Vec<f64> = amplitudes_deg.iter().map(|a| a.to_radians()).collect();
        let offsets: Vec<f64> = offsets_deg.iter().map(|d| d.to_radians()).collect();
        Self::new(frequency_hz, &amplitudes, phases_rad, &offsets)
    }

    /// Builds a serpenoid from per-joint amplitudes (rad, >= 0), phases (rad) and offsets (rad),
    /// all of the same length (the joint count, >= 1), and a frequency (Hz, > 0).
    ///
    /// # Errors
    /// [`GaitError::TooFewLinks`] for empty lists, [`GaitError::ParameterLength`] for lists of
    /// different lengths, [`GaitError::NonPositiveFrequency`], [`GaitError::NonFinite`],
    /// [`GaitError::NegativeAmplitude`].
    pub fn new(
        frequency_hz: f64,
        amplitudes_rad: &[f64],
        phases_rad: &[f64],
        offsets_rad: &[f64],
    ) -> Result<Self, GaitError> {
        frequency(frequency_hz)?;
        let n = amplitudes_rad.len();
        if n == 0 {
            return Err(GaitError::TooFewLinks { links: 1 });
        }
        for (name, list) in [("phases_rad", phases_rad), ("offsets_rad", offsets_rad)] {
            if list.len() != n {
                return Err(GaitError::ParameterLength {
                    name,
                    expected: n,
                    found: list.len(),
                });
            }
        }
        for k in 0..n {
            let a = finite("amplitude_rad", amplitudes_rad[k])?;
            if a < 0.0 {
                return Err(GaitError::NegativeAmplitude { value: a });
            }
            finite("phase_rad", phases_rad[k])?;
            finite("offset_rad", offsets_rad[k])?;
        }
        let coefficients = (0..n)
            .map(|k| {
                let (s, c) = phases_rad[k].sin_cos();
                let a = amplitudes_rad[k];
                [a * c, a * s, offsets_rad[k]]
            })
            .collect();
        Ok(Self {
            frequency_hz,
            amplitudes: amplitudes_rad.to_vec(),
            phases: phases_rad.to_vec(),
            offsets: offsets_rad.to_vec(),
            coefficients,
        })
    }

    /// Wave frequency f (Hz).
    pub fn frequency_hz(&self) -> f64 {
        self.frequency_hz
    }

    /// Per-joint amplitudes a_k (rad).
    pub fn amplitudes_rad(&self) -> &[f64] {
        &self.amplitudes
    }

    /// Per-joint phases p_k (rad).
    pub fn phases_rad(&self) -> &[f64] {
        &self.phases
    }

    /// Per-joint offsets o_k (rad).
    pub fn offsets_rad(&self) -> &[f64] {
        &self.offsets
    }

    /// Exact range `(o_k - a_k, o_k + a_k)` (rad) of joint slot `k` over a period, or `None`
    /// if `k` is out of range. Both ends are attained.
    pub fn angle_range(&self, k: usize) -> Option<(f64, f64)> {
        let a = *self.amplitudes.get(k)?;
        let o = self.offsets[k];
        Some((o - a, o + a))
    }

    /// Exact peak speed `2 pi f a_k` (rad/s) of joint slot `k`, or `None` if out of range.
    pub fn peak_speed(&self, k: usize) -> Option<f64> {
        Some(TAU * self.frequency_hz * *self.amplitudes.get(k)?)
    }

    /// Wraps this wave in a smooth start over `cycles` periods (see [`Ramped`]).
    ///
    /// # Errors
    /// [`GaitError::NonPositive`] / [`GaitError::NonFinite`] for a bad `cycles`.
    pub fn with_ramp(self, cycles: f64) -> Result<Ramped<Self>, GaitError> {
        Ramped::over_cycles(self, cycles)
    }

    /// Common phase `2 pi f t`, reduced to `[0, 2 pi)`.
    #[inline]
    fn phase(&self, t: f64) -> f64 {
        let cycles = self.frequency_hz * t;
        TAU * (cycles - cycles.floor())
    }
}

impl ShapeTrajectory for Serpenoid {
    fn joint_count(&self) -> usize {
        self.coefficients.len()
    }

    fn period(&self) -> Option<f64> {
        Some(1.0 / self.frequency_hz)
    }

    #[inline]
    fn evaluate(
        &self,
        t: f64,
        angles: &mut [f64],
        velocities: &mut [f64],
        accelerations: &mut [f64],
    ) -> Result<(), GaitError> {
        check_args(
            self.coefficients.len(),
            t,
            angles,
            velocities,
            accelerations,
        )?;
        let w = TAU * self.frequency_hz;
        let w2 = w * w;
        let (s, c) = self.phase(t).sin_cos();
        let n = self.coefficients.len();
        let (angles, velocities, accelerations) = (
            &mut angles[..n],
            &mut velocities[..n],
            &mut accelerations[..n],
        );
        for (j, k) in self.coefficients.iter().enumerate() {
            let wave = k[0] * s + k[1] * c;
            let dwave = k[0] * c - k[1] * s;
            angles[j] = wave + k[2];
            velocities[j] = w * dwave;
            accelerations[j] = -w2 * wave;
        }
        Ok(())
    }

    #[inline]
    fn angles(&self, t: f64, angles: &mut [f64]) -> Result<(), GaitError> {
        finite("t", t)?;
        crate::error::buffer(self.coefficients.len(), angles.len())?;
        let (s, c) = self.phase(t).sin_cos();
        for (k, phi) in self.coefficients.iter().zip(angles.iter_mut()) {
            *phi = k[0] * s + k[1] * c + k[2];
        }
        Ok(())
    }
}
