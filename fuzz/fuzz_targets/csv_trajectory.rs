//! The Aria trajectory CSV reader must never panic, whatever the bytes: errors are fine.
#![no_main]

use std::path::Path;

use hmd2_core::io::aria::read_trajectory_from_reader;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = read_trajectory_from_reader(data, Path::new("fuzz.csv"));
});
