//! The Aria trajectory CSV reader and its limit check must never panic, whatever the bytes:
//! errors are fine.
#![no_main]

use std::path::Path;

use hmd2_core::io::aria::{check_trajectory_limits, read_trajectory_from_reader, TrajectoryLimits};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.csv");
    if let Ok(t) = read_trajectory_from_reader(data, path) {
        let _ = check_trajectory_limits(&t, path, &TrajectoryLimits::default());
        let _ = (t.duration_s(), t.rate_hz(), t.times_s());
    }
});
