//! The Xsens MVNX reader (XML) and its conversion to a motion must never panic.
#![no_main]

mod common;

use hmd2_core::io::mvnx::read_mvnx;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = common::scratch_file("fuzz.mvnx", data);
    if let Ok(rec) = read_mvnx(&p) {
        let _ = rec.bone_offsets_from_points();
        if let Ok(m) = rec.to_motion() {
            let _ = m.global_positions();
        }
    }
});
