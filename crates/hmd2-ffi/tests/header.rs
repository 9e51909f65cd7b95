//! `include/hmd2.h` is what cbindgen makes of the crate now: the test regenerates it in memory
//! (cbindgen 0.29.4 as a library, `crates/hmd2-ffi/cbindgen.toml`) and fails on any difference,
//! so a change of the C API without regenerating the committed header fails CI.
//! Regenerate: `HMD2_BLESS_HEADER=1 cargo test -p hmd2-ffi --test header`.

use std::path::Path;

#[test]
fn committed_header_matches_the_code() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let header = crate_dir.join("../../include/hmd2.h");
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let bindings = cbindgen::Builder::new()
        .with_crate(crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen could not generate the header");
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let generated = String::from_utf8(generated).unwrap();
    if std::env::var_os("HMD2_BLESS_HEADER").is_some() {
        std::fs::write(&header, &generated).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(&header).unwrap_or_default();
    if committed != generated {
        let line = committed.lines().zip(generated.lines()).position(|(a, b)| a != b);
        panic!(
            "include/hmd2.h is stale (first difference at line {}); regenerate it with \
             `HMD2_BLESS_HEADER=1 cargo test -p hmd2-ffi --test header` and commit it",
            line.map_or("<end>".into(), |l| (l + 1).to_string())
        );
    }
    for f in ["hmd2_tracker_create", "hmd2_locate", "hmd2_push_head_pose", "hmd2_get_skeleton"] {
        assert!(generated.contains(f), "{f} is not in the header");
    }
}
