//! hmd2's motion `.npz` reader (what `hmd2 infer --out X.npz` writes) must never panic.
#![no_main]

mod common;

use hmd2_core::io::motion_npz::read_motions_npz;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = common::scratch_file("motion.npz", data);
    if let Ok(ms) = read_motions_npz(&p) {
        for m in ms.iter().take(2) {
            let _ = m.global_positions();
        }
    }
});
