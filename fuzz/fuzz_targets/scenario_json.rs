//! Feeds arbitrary bytes, as JSON, to the scenario schema, its validation and (for valid
//! scenarios with few links) the model's construction. Checks that nothing panics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nereis_metrics::Scenario;

fuzz_target!(|data: &[u8]| {
    let Ok(s) = serde_json::from_slice::<Scenario>(data) else {
        return;
    };
    if s.validate().is_ok() && s.robot.link_count() <= 20 {
        let _ = s.check();
    }
});
