//! The `.glb` files hmd2 writes pass the Khronos glTF validator (npm `gltf-validator`, pinned in
//! `tools/gltf-validator/package.json`) with no errors: `hmd2 infer` output on the real Aria
//! sample, and `motion_to_glb` of a real Bandai-Namco BVH clip in both axis layouts.
//!
//! Needs `node` on PATH and `npm ci --prefix tools/gltf-validator` (`.ci/run` does both). Without
//! them the tests fail when `CI` (or `HMD2_REQUIRE_GLTF_VALIDATOR=1`) is set, and are skipped with
//! a printed reason otherwise.

use std::path::{Path, PathBuf};
use std::process::Command;

use hmd2_core::io::gltf::{motion_to_glb, GltfOptions};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn shared(p: &str) -> Option<PathBuf> {
    let p = root().join("../shared/data").join(p);
    p.exists().then_some(p)
}

/// `Some(reason)` when `node` or the validator package is missing.
fn validator_missing() -> Option<String> {
    let dir = root().join("tools/gltf-validator");
    if !dir.join("node_modules/gltf-validator/package.json").is_file() {
        return Some(format!("{} has no node_modules: run `npm ci --prefix tools/gltf-validator`", dir.display()));
    }
    match Command::new("node").arg("--version").output() {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!("`node --version` failed: {}", String::from_utf8_lossy(&o.stderr))),
        Err(e) => Some(format!("no `node` on PATH ({e})")),
    }
}

/// True when the test may run; panics when it cannot but must (`CI` set, or
/// `HMD2_REQUIRE_GLTF_VALIDATOR=1` as `.ci/run` sets).
fn validator_available() -> bool {
    let required = std::env::var_os("CI").is_some_and(|v| !v.is_empty() && v != "false")
        || std::env::var_os("HMD2_REQUIRE_GLTF_VALIDATOR").is_some_and(|v| v != "0");
    match validator_missing() {
        None => true,
        Some(why) if required => panic!("the glTF validator is required here (CI) but cannot run: {why}"),
        Some(why) => {
            eprintln!("skipped: {why}");
            false
        }
    }
}

/// Runs the validator on `files`; returns one JSON report per file.
fn validate(files: &[PathBuf]) -> Vec<serde_json::Value> {
    let o = Command::new("node")
        .arg(root().join("tools/gltf-validator/validate.js"))
        .args(files)
        .output()
        .expect("node runs");
    let stdout = String::from_utf8_lossy(&o.stdout);
    // Exit 1 means errors were found, which the reports show; 2 is a failure of the script.
    assert!(o.status.code() != Some(2), "validate.js failed: {}", String::from_utf8_lossy(&o.stderr));
    let reports: Vec<serde_json::Value> =
        stdout.lines().map(|l| serde_json::from_str(l).expect("a JSON line")).collect();
    assert_eq!(reports.len(), files.len(), "{stdout}");
    reports
}

fn assert_no_errors(reports: &[serde_json::Value]) {
    for r in reports {
        eprintln!(
            "{}: {} errors, {} warnings, {} infos, {} hints (validator {})",
            r["file"], r["errors"], r["warnings"], r["infos"], r["hints"], r["validator"]
        );
        assert_eq!(r["errors"], 0, "the glTF validator found errors: {r:#}");
        assert_eq!(r["warnings"], 0, "the glTF validator found warnings: {r:#}");
    }
}

#[test]
fn the_validator_finds_errors_in_a_broken_file() {
    if !validator_available() {
        return;
    }
    let Some(clip) = shared("bandai-namco/dataset-1/data/dataset-1_walk_active_001.bvh.gz") else {
        return eprintln!("skipped: ../shared/data/bandai-namco not found");
    };
    let motion = hmd2_core::io::bvh::read_bvh_motion(&clip, &Default::default()).unwrap();
    let mut bytes = motion_to_glb(&motion, &GltfOptions::default()).unwrap();
    // Shorten the binary chunk's declared length: the accessors now overrun their buffer.
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let bin_len_at = 20 + json_len;
    let bin_len = u32::from_le_bytes(bytes[bin_len_at..bin_len_at + 4].try_into().unwrap());
    bytes[bin_len_at..bin_len_at + 4].copy_from_slice(&(bin_len / 2).to_le_bytes());
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("broken.glb");
    std::fs::write(&path, bytes).unwrap();
    let r = validate(&[path]);
    assert!(r[0]["errors"].as_u64().unwrap() > 0, "{:#}", r[0]);
}

#[test]
fn motion_to_glb_of_a_bandai_clip_is_valid() {
    if !validator_available() {
        return;
    }
    let Some(clip) = shared("bandai-namco/dataset-1/data/dataset-1_walk_active_001.bvh.gz") else {
        return eprintln!("skipped: ../shared/data/bandai-namco not found");
    };
    let motion = hmd2_core::io::bvh::read_bvh_motion(&clip, &Default::default()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for (name, opts) in [
        ("default.glb", GltfOptions::default()),
        ("z-up.glb", GltfOptions { y_up: false, ..Default::default() }),
        ("no-mesh.glb", GltfOptions { mesh: false, ..Default::default() }),
    ] {
        let path = tmp.path().join(name);
        std::fs::write(&path, motion_to_glb(&motion, &opts).unwrap()).unwrap();
        files.push(path);
    }
    assert_no_errors(&validate(&files));
}

#[test]
fn hmd2_infer_output_is_valid() {
    if !validator_available() {
        return;
    }
    let Some(seq) = shared("aria-mps-sample") else {
        return eprintln!("skipped: ../shared/data/aria-mps-sample not found");
    };
    let tmp = tempfile::tempdir().unwrap();
    let glb = tmp.path().join("aria.glb");
    let o = Command::new(env!("CARGO_BIN_EXE_hmd2"))
        .args(["infer", "--quiet", "--samples", "2", "--sequence"])
        .arg(&seq)
        .arg("--model")
        .arg(root().join("crates/hmd2-infer/tests/data/tiny-diffusion"))
        .arg("--out")
        .arg(&glb)
        .output()
        .unwrap();
    assert!(o.status.success(), "hmd2 infer failed: {}", String::from_utf8_lossy(&o.stderr));
    // `--samples 2` writes the second sample beside the first.
    let files = vec![glb.clone(), tmp.path().join("aria_sample1.glb")];
    assert!(files.iter().all(|f| f.is_file()), "{:?}", std::fs::read_dir(tmp.path()).unwrap().collect::<Vec<_>>());
    let reports = validate(&files);
    assert_no_errors(&reports);
    // The body mesh is there: the validator counts one skinned mesh with its animation.
    let g = gltf::Gltf::open(&glb).unwrap();
    assert_eq!(g.meshes().count(), 1);
    assert!(g.nodes().any(|n| n.skin().is_some() && n.mesh().is_some()));
}
