//! Issue 27 (hostile input) in hmd2-infer: graph files confined to the package, the sample
//! limit, the default model's lookup, and the `manifest` fuzz corpus replayed on stable.

use std::path::{Path, PathBuf};

use hmd2_infer::package::{default_model, ModelPackage, MODELS_DIR_ENV};
use hmd2_infer::InferError;

fn shipped_regressor() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/head-regressor")
}

#[test]
fn a_graph_outside_the_package_is_refused() {
    let src = shipped_regressor();
    let Ok(text) = std::fs::read_to_string(src.join("manifest.json")) else { return };
    let d = tempfile::tempdir().unwrap();
    let pkg = d.path().join("pkg");
    std::fs::create_dir(&pkg).unwrap();
    // The graph exists one folder up: before, `../regressor.onnx` opened it.
    std::fs::write(d.path().join("regressor.onnx"), b"").unwrap();
    for bad in ["../regressor.onnx", "/tmp/regressor.onnx", ""] {
        std::fs::write(pkg.join("manifest.json"), text.replace("\"regressor.onnx\"", &format!("{bad:?}"))).unwrap();
        let e = ModelPackage::open(&pkg).unwrap_err();
        assert!(matches!(e, InferError::Package { .. }), "{e}");
        assert!(e.to_string().contains("not a path inside the package"), "{e}");
    }
}

#[test]
fn samples_beyond_the_limit_are_refused_before_any_work() {
    let e = hmd2_infer::engine::check_samples(10_000).unwrap_err();
    assert!(matches!(e, InferError::Limit { value: 10_000, max: 100, .. }), "{e}");
    assert!(e.to_string().contains("--max-samples"), "{e}");
    assert!(hmd2_infer::engine::check_samples(0).is_err());
    hmd2_infer::engine::check_samples(100).unwrap();
}

/// One test for the process-wide state (environment, working directory) the lookup reads.
#[test]
fn the_default_model_comes_from_hmd2_models_or_the_checkout_only() {
    let d = tempfile::tempdir().unwrap();
    // A stray `models/` above the working directory with one package: never taken.
    let stray = d.path().join("models/other");
    std::fs::create_dir_all(&stray).unwrap();
    std::fs::write(stray.join("manifest.json"), "{}").unwrap();
    let work = d.path().join("work");
    std::fs::create_dir(&work).unwrap();
    let before = std::env::current_dir().unwrap();
    std::env::set_current_dir(&work).unwrap();
    std::env::remove_var(MODELS_DIR_ENV);
    let found = default_model();
    // $HMD2_MODELS: used as it is; DEFAULT must name a folder inside it.
    std::env::set_var(MODELS_DIR_ENV, d.path().join("models"));
    let from_env = default_model();
    std::fs::write(d.path().join("models/DEFAULT"), "../other\n").unwrap();
    let escaping = default_model();
    std::env::remove_var(MODELS_DIR_ENV);
    std::env::set_current_dir(before).unwrap();

    // The test binary is inside the checkout, whose models/ is the one found (when it has one).
    if let Ok(Some(p)) = &found {
        assert!(!p.starts_with(d.path()), "took the stray {}", p.display());
    }
    assert_eq!(from_env.unwrap(), Some(d.path().join("models/other")));
    let e = escaping.unwrap_err();
    assert!(e.to_string().contains("not a folder name"), "{e}");
}

#[test]
fn manifest_fuzz_corpus_replays_without_panic() {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz");
    let d = tempfile::tempdir().unwrap();
    for g in ["regressor.onnx", "denoiser.onnx", "denoiser_int8.onnx", "pc_encoder.onnx", "motion_encoder.onnx"] {
        std::fs::write(d.path().join(g), b"").unwrap();
    }
    for dir in [fuzz.join("corpus/manifest"), fuzz.join("regressions/manifest")] {
        let Ok(rd) = std::fs::read_dir(&dir) else { continue };
        for f in rd.filter_map(|e| e.ok().map(|e| e.path())) {
            std::fs::write(d.path().join("manifest.json"), std::fs::read(&f).unwrap()).unwrap();
            let r = std::panic::catch_unwind(|| drop(ModelPackage::open(d.path())));
            assert!(r.is_ok(), "fuzz input {} panicked ModelPackage::open", f.display());
        }
    }
}
