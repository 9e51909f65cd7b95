//! The runtime lookup: ORT_DYLIB_PATH wins and must name a file; the project's venv is found
//! from the current directory. (Own test binary: it changes the process environment.)

use hmd2_infer::runtime::{find_onnxruntime, ORT_DYLIB_ENV};

#[test]
fn lookup_order_and_messages() {
    std::env::remove_var(ORT_DYLIB_ENV);
    match find_onnxruntime() {
        Ok(l) => assert!(l.path.to_string_lossy().contains("libonnxruntime"), "{l:?}"),
        Err(e) => assert!(e.to_string().contains("make venv"), "{e}"),
    }
    std::env::set_var(ORT_DYLIB_ENV, "/nonexistent/libonnxruntime.so.1.32.0");
    let e = find_onnxruntime().unwrap_err();
    assert!(e.to_string().contains("ORT_DYLIB_PATH=/nonexistent"), "{e}");
    let real = std::env::current_dir().unwrap();
    std::env::set_var(ORT_DYLIB_ENV, real.join("Cargo.toml"));
    let l = find_onnxruntime().unwrap();
    assert_eq!(l.source, ORT_DYLIB_ENV);
    std::env::remove_var(ORT_DYLIB_ENV);
}
