//! A model package's `manifest.json` (hmd2-infer's `ModelPackage::open`, without loading any
//! graph) must never panic; graph files it names outside the package are refused.
#![no_main]

mod common;

use hmd2_infer::package::ModelPackage;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = common::scratch_file("manifest.json", data);
    let dir = p.parent().expect("scratch folder");
    // Empty stand-ins for the graphs the shipped manifests name, so validation goes past
    // "file is missing" to the declared shapes.
    for g in ["regressor.onnx", "denoiser.onnx", "denoiser_int8.onnx", "pc_encoder.onnx", "motion_encoder.onnx"] {
        let g = dir.join(g);
        if !g.exists() {
            let _ = std::fs::write(g, b"");
        }
    }
    let _ = ModelPackage::open(dir);
});
