#![allow(dead_code)]
use std::path::{Path, PathBuf};

use hmd2_core::Iso3;

pub fn checkout() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The tiny test package; points the engine at ONNX Runtime (`ORT_DYLIB_PATH`, else the venv).
pub fn tiny() -> PathBuf {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os(hmd2_infer::runtime::ORT_DYLIB_ENV).is_none() {
            if let Some(lib) = hmd2_infer::runtime::find_in_venv(&checkout().join(".venv")) {
                hmd2_infer::runtime::set_library_path(lib).unwrap();
            }
        }
    });
    checkout().join("crates/hmd2-infer/tests/data/tiny-diffusion")
}

/// A synthetic walk as `T_world_device` at 60 Hz, and the scene around it.
pub fn walk(frames: usize, seed: u64) -> (Vec<Iso3>, Vec<glam::Vec3>) {
    let n = 20_000;
    let side = hmd2_voxel::synthetic::building_side_m(n);
    #[allow(non_snake_case)]
    let T_head_device = hmd2_core::calibration::default_T_device_head().inverse();
    let heads = hmd2_voxel::synthetic::walk(side, frames, seed);
    (heads.iter().map(|h| *h * T_head_device).collect(), hmd2_voxel::synthetic::building(n, seed))
}
