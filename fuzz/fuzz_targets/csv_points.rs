//! The MPS points CSV reader (`semidense_points.csv`) must never panic, whatever the bytes.
#![no_main]

use std::path::Path;

use hmd2_core::io::aria::{read_points_from_reader, ConfidenceFilter};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(pc) = read_points_from_reader(data, Path::new("fuzz.csv")) {
        let _ = pc.filtered(ConfidenceFilter::default());
    }
});
