//! Configuring the runtime library: an explicit path wins over ORT_DYLIB_PATH, which must name a
//! file; with neither, a clear error and no search. (Own test binary: it changes the process
//! environment and the process-wide setting.)

use hmd2_infer::runtime::{find_in_venv, library_location, set_library_path, RuntimeSource, ORT_DYLIB_ENV};
use hmd2_infer::InferError;

#[test]
fn explicit_path_then_environment_then_a_clear_error() {
    std::env::remove_var(ORT_DYLIB_ENV);
    // Even inside the checkout (whose .venv may hold the library) the library does not search.
    let e = library_location().unwrap_err();
    assert!(matches!(e, InferError::RuntimeNotFound(_)), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("ORT_DYLIB_PATH") && msg.contains("set_library_path"), "{msg}");

    std::env::set_var(ORT_DYLIB_ENV, "/nonexistent/libonnxruntime.so.1.32.0");
    let e = library_location().unwrap_err();
    assert!(e.to_string().contains("ORT_DYLIB_PATH=/nonexistent"), "{e}");
    let a_file = std::env::current_dir().unwrap().join("Cargo.toml");
    std::env::set_var(ORT_DYLIB_ENV, &a_file);
    let l = library_location().unwrap();
    assert_eq!((l.path.as_path(), l.source), (a_file.as_path(), RuntimeSource::Environment));

    let e = set_library_path("/nonexistent/libonnxruntime.so").unwrap_err();
    assert!(matches!(e, InferError::RuntimeNotFound(_)) && e.to_string().contains("/nonexistent"), "{e}");
    let other = std::env::current_dir().unwrap().join("README.md");
    set_library_path(&other).unwrap();
    let l = library_location().unwrap();
    assert_eq!((l.path.as_path(), l.source), (other.as_path(), RuntimeSource::Explicit), "explicit wins");
    std::env::remove_var(ORT_DYLIB_ENV);
}

#[test]
fn finds_the_highest_version_in_a_venv() {
    let d = tempfile::tempdir().unwrap();
    let capi = d.path().join(".venv/lib/python3.11/site-packages/onnxruntime/capi");
    std::fs::create_dir_all(&capi).unwrap();
    for n in ["libonnxruntime.so.1.9.0", "libonnxruntime.so.1.32.0", "libonnxruntime_providers_shared.so"] {
        std::fs::write(capi.join(n), b"").unwrap();
    }
    let p = find_in_venv(&d.path().join(".venv")).unwrap();
    assert!(p.ends_with("libonnxruntime.so.1.32.0"), "{}", p.display());
    assert!(find_in_venv(&d.path().join("nothing")).is_none());
}
