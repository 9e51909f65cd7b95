//! The glTF binary reader (`--motion X.glb` in the viewer) must never panic.
#![no_main]

use std::path::Path;

use hmd2_core::io::gltf::glb_to_motion;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = glb_to_motion(data, Path::new("fuzz.glb")) {
        let _ = m.global_positions();
    }
});
