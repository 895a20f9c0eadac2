//! Feeds arbitrary bytes, as the JSON body of the console's `POST /api/stream/start`, to the
//! console's own start request type and checks (`crates/nereis-cli/src/console/start.rs`, with
//! the `request.rs` it builds on, compiled here from the same files): the scenario and the
//! console's caps, the protocol and device number, the rate, the duration, the baud rate, the
//! safe pose, the capture name, a closed loop's reach against the calibration, and (for the
//! gaits whose frames are their trajectory) one cycle of frames encoded, then the streamer
//! built. Checks that nothing panics, that every refusal has a message, and that an accepted
//! request is within the limits. The calibration is the default one (hobby servos): the
//! calibration file's keys are `nereis stream`'s code (`src/stream.rs`), not the console's; any
//! JSON value is accepted in its place.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nereis::gaits::ShapeTrajectory;
use nereis::metrics::GaitName;
use nereis::pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
use nereis::pololu::stream::{SafePose, Streamer};

#[path = "../../crates/nereis-cli/src/console/request.rs"]
#[allow(dead_code)]
mod request;
#[path = "../../crates/nereis-cli/src/console/start.rs"]
#[allow(dead_code)]
mod start;

/// The server's body limit (`console::http::MAX_BODY`), checked before parsing.
const MAX_BODY: usize = 64 * 1024;

/// The frames' source, as the console's (`crate::control::FrameSource`).
type Source = Box<dyn FnMut(f64, &mut [f64]) -> Result<(), String> + Send>;

/// Any JSON as the calibration; the default calibration of hobby servos on channels 0, 1, ...
#[derive(Default, serde::Deserialize)]
struct DefaultCalibration(#[allow(dead_code)] serde::de::IgnoredAny);

impl start::CalibrationSpec for DefaultCalibration {
    fn build_for(&self, joints: usize) -> Result<(Calibration, LimitPolicy), String> {
        let cal = Calibration::uniform(joints, 0, ChannelCalibration::hobby_servo())
            .map_err(|e| e.to_string())?;
        Ok((cal, LimitPolicy::Reject))
    }
}

fuzz_target!(|data: &[u8]| {
    if data.len() > MAX_BODY {
        return;
    }
    let Ok(r) = serde_json::from_slice::<start::StartRequest<DefaultCalibration>>(data) else {
        return;
    };
    let c = match start::checked_start(&r) {
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return;
        }
        Ok(c) => c,
    };
    let s = &c.scenario;
    assert!((2..=request::MAX_LINKS).contains(&s.robot.link_count()));
    assert_eq!(c.joints, s.robot.link_count() - 1);
    assert!(r.rate_hz.is_finite());
    assert!((start::MIN_RATE_HZ..=start::MAX_RATE_HZ).contains(&r.rate_hz));
    if let Some(sec) = r.seconds {
        assert!(sec > 0.0 && sec <= start::MAX_SECONDS);
    }
    assert!((1_200..=2_000_000).contains(&r.baud));
    assert_eq!(c.safe_rad.len(), c.joints);
    assert!(c.safe_rad.iter().all(|a| a.is_finite()));
    assert!(c.period_s.is_finite() && c.period_s > 0.0, "{}", c.period_s);
    if let start::Target::Capture(name) = &r.target {
        assert!(!name.is_empty() && name.len() <= start::MAX_NAME);
        assert!(!name.contains(['/', '\\', '\0']) && !name.starts_with('.'));
    }
    // The frames of the gaits `nereis stream` sends as their trajectory (not a CPG, no
    // closed loop: those are the command's own sources).
    if s.control.is_some() || s.gait.kind == GaitName::Cpg {
        return;
    }
    let Ok(gait) = s.gait.trajectory(s.robot.link_count()) else {
        return;
    };
    let mut source: Source =
        Box::new(move |t: f64, out: &mut [f64]| gait.angles(t, out).map_err(|e| e.to_string()));
    match start::checked_cycle(&c, &mut source) {
        Err(e) => assert!(!e.to_string().is_empty()),
        Ok(()) => {
            let _ = Streamer::new(source, c.encoder, c.config, SafePose::Angles(c.safe_rad));
        }
    }
});
