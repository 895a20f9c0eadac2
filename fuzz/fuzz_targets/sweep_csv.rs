//! Feeds arbitrary text to the sweep results reader (the one `--resume` uses). Checks that
//! nothing panics and that every row it accepts has finite metrics.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(rows) = nereis_metrics::parse_results_text(std::path::Path::new("fuzz.csv"), text) {
        for r in rows {
            if let Some(m) = r.metrics {
                assert!(m.stride_m.is_finite() && m.power_w.is_finite());
            }
        }
    }
});
