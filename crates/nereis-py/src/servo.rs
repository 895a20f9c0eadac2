//! `nereis.ServoEncoder`: joint angles to the bytes of the Pololu servo controllers.

use nereis::pololu::calibration::{Calibration, ChannelCalibration, Direction, LimitPolicy};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::maestro::Framing;
use numpy::PyReadonlyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::convert::value_error;

/// Encodes joint angles into the exact bytes a Pololu servo controller reads (the protocols of
/// `nereis stream`): joint j (0-based, joint j + 1 of the paper) drives channel
/// `first_channel + j`, with `pulse_us = neutral_us + direction * us_per_rad * angle_rad`
/// checked against `[min_us, max_us]`.
///
/// Protocols: `maestro-compact` (Set Multiple Targets, Mini Maestro; the default),
/// `maestro-pololu` (the same with Pololu addressing, `device`, default 12),
/// `maestro-set-target` (one Set Target per joint, every Maestro), `ssc` (the paper's Serial
/// 16-Servo Controller, absolute positions). `crc=True` appends the Maestro's CRC-7.
/// `limit="reject"` raises `ValueError` for an angle outside the limits, `"saturate"` clamps it.
/// Defaults are hobby servos: 1500 us neutral, 2000/pi us per rad, 992-2000 us.
#[pyclass(module = "nereis", frozen)]
pub struct ServoEncoder {
    encoder: FrameEncoder,
}

fn protocol(name: &str, device: u8, crc: bool) -> PyResult<FrameProtocol> {
    Ok(match name {
        "maestro-compact" => FrameProtocol::MaestroMultipleTargets(Framing::COMPACT.with_crc(crc)),
        "maestro-pololu" => {
            FrameProtocol::MaestroMultipleTargets(Framing::pololu(device).with_crc(crc))
        }
        "maestro-set-target" => FrameProtocol::MaestroSetTarget(Framing::COMPACT.with_crc(crc)),
        "ssc" => FrameProtocol::SscAbsolute,
        _ => {
            return Err(value_error(format!(
                "protocol = {name:?}: expected maestro-compact, maestro-pololu, \
                 maestro-set-target or ssc"
            )));
        }
    })
}

#[pymethods]
impl ServoEncoder {
    #[new]
    #[pyo3(signature = (
        joints, protocol = "maestro-compact", *, first_channel = 0, device = 12, crc = false,
        neutral_us = 1500.0, us_per_rad = 2000.0 / std::f64::consts::PI,
        direction = "forward", min_us = 992.0, max_us = 2000.0, limit = "reject"
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        joints: usize,
        protocol: &str,
        first_channel: u8,
        device: u8,
        crc: bool,
        neutral_us: f64,
        us_per_rad: f64,
        direction: &str,
        min_us: f64,
        max_us: f64,
        limit: &str,
    ) -> PyResult<Self> {
        let direction = match direction {
            "forward" => Direction::Forward,
            "reversed" => Direction::Reversed,
            _ => {
                return Err(value_error(format!(
                    "direction = {direction:?}: expected forward or reversed"
                )));
            }
        };
        let policy = match limit {
            "reject" => LimitPolicy::Reject,
            "saturate" => LimitPolicy::Saturate,
            _ => {
                return Err(value_error(format!(
                    "limit = {limit:?}: expected reject or saturate"
                )));
            }
        };
        let channel = ChannelCalibration::new(neutral_us, us_per_rad, direction, min_us, max_us)
            .map_err(value_error)?;
        let cal = Calibration::uniform(joints, first_channel, channel).map_err(value_error)?;
        let encoder = FrameEncoder::new(cal, self::protocol(protocol, device, crc)?, policy)
            .map_err(value_error)?;
        Ok(Self { encoder })
    }

    /// Bytes of one frame.
    #[getter]
    fn frame_len(&self) -> usize {
        self.encoder.frame_len()
    }

    /// The bytes for `angles` (rad): one frame of shape (joints,), or frames of shape
    /// (frames, joints) concatenated in order.
    fn encode<'py>(
        &self,
        py: Python<'py>,
        angles: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let a = angles.as_array();
        let joints = self.encoder.calibration().joint_count();
        let frames = match a.shape() {
            [n] if *n == joints => 1,
            [f, n] if *n == joints => *f,
            s => {
                return Err(value_error(format!(
                    "angles of shape {s:?}: expected ({joints},) or (frames, {joints})"
                )));
            }
        };
        let flat: Vec<f64> = a.iter().copied().collect();
        let mut out = Vec::with_capacity(frames * self.encoder.frame_len());
        for (k, frame) in flat.chunks(joints).enumerate() {
            self.encoder
                .encode_frame_vec(frame, &mut out)
                .map_err(|e| value_error(format!("frame {k}: {e}")))?;
        }
        Ok(PyBytes::new(py, &out))
    }
}
