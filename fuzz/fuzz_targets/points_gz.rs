//! `semidense_points.csv.gz` through the file reader (gunzip, then CSV): never a panic, and
//! memory bounded by the line-length limit however the bytes decompress.
#![no_main]

mod common;

use hmd2_core::io::aria::read_points;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = common::scratch_file("semidense_points.csv.gz", data);
    let _ = read_points(&p);
});
