#![allow(dead_code)]
use std::path::{Path, PathBuf};

use hmd2_core::Iso3;
use hmd2_infer::package::ModelPackage;
use hmd2_infer::tracker::HeadSample;
use hmd2_infer::{Engine, EngineOptions};

/// A test package folder; also points the engine at ONNX Runtime (see [`runtime`]).
pub fn data(name: &str) -> PathBuf {
    runtime();
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// When `ORT_DYLIB_PATH` is not set (`make test` sets it), the checkout's `.venv` runtime, so
/// that a plain `cargo test` works after `make venv`. The library itself never searches.
pub fn runtime() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os(hmd2_infer::runtime::ORT_DYLIB_ENV).is_none() {
            let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv");
            if let Some(lib) = hmd2_infer::runtime::find_in_venv(&venv) {
                hmd2_infer::runtime::set_library_path(lib).expect("the venv's runtime library");
            }
        }
    });
}

pub fn tiny() -> ModelPackage {
    ModelPackage::open(&data("tiny-diffusion")).unwrap()
}

pub fn engine(samples: usize) -> Engine {
    Engine::new(tiny(), &EngineOptions { samples, ..Default::default() }).unwrap()
}

/// A synthetic walk (60 Hz `T_world_head`) and the scene around it.
pub fn walk(frames: usize, seed: u64) -> (Vec<Iso3>, Vec<glam::Vec3>) {
    let n = 20_000;
    let side = hmd2_voxel::synthetic::building_side_m(n);
    (hmd2_voxel::synthetic::walk(side, frames, seed), hmd2_voxel::synthetic::building(n, seed))
}

/// Head samples at exactly 60 Hz whose `T_world_device · T_device_head` is `poses`.
#[allow(non_snake_case)]
pub fn samples(poses: &[Iso3]) -> Vec<HeadSample> {
    let T_head_device = hmd2_core::calibration::default_T_device_head().inverse();
    poses.iter().enumerate().map(|(i, p)| HeadSample::new(i as f64 / 60.0, *p * T_head_device)).collect()
}
