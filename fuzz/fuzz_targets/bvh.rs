//! BVH parsing and conversion must never panic, whatever the bytes: errors are fine.
#![no_main]

use std::path::Path;

use hmd2_core::io::bvh::{parse_bvh, write_bvh_file_to, write_bvh_to, BvhOptions, BvhWriteOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(file) = parse_bvh(&text, Path::new("fuzz.bvh")) {
        let _ = write_bvh_file_to(std::io::sink(), &file);
        if let Ok(motion) = file.to_motion(&BvhOptions::default()) {
            let _ = motion.global_positions();
            let _ = write_bvh_to(std::io::sink(), &motion, &BvhWriteOptions::default());
        }
    }
});
