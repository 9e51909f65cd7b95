//! End to end: `hmd2 infer` on the shipped Aria MPS sample and on a sequence written by
//! `hmd2 dataset`, with the tiny (untrained) package; `hmd2 demo` and `hmd2 bench --json` run.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tiny() -> PathBuf {
    root().join("crates/hmd2-infer/tests/data/tiny-diffusion")
}

fn shared(p: &str) -> Option<PathBuf> {
    let p = root().join("../shared/data").join(p);
    p.is_dir().then_some(p)
}

fn hmd2() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hmd2"))
}

#[test]
fn infer_on_the_aria_sample_writes_glb_and_npz() {
    let Some(seq) = shared("aria-mps-sample") else {
        eprintln!("skipped: ../shared/data/aria-mps-sample not found");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let glb = tmp.path().join("out/aria.glb");
    let st = hmd2()
        .arg("infer")
        .arg("--sequence")
        .arg(&seq)
        .arg("--model")
        .arg(tiny())
        .arg("--out")
        .arg(&glb)
        .arg("--quiet")
        .status()
        .unwrap();
    assert!(st.success());
    let g = gltf::Gltf::open(&glb).unwrap();
    assert!(g.animations().count() >= 1);
    let npz = tmp.path().join("aria.npz");
    let st = hmd2()
        .args(["infer", "--samples", "2", "--seed", "4", "--latency", "10", "--quiet", "--sequence"])
        .arg(&seq)
        .arg("--model")
        .arg(tiny())
        .arg("--out")
        .arg(&npz)
        .status()
        .unwrap();
    assert!(st.success());
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("aria.json")).unwrap()).unwrap();
    assert_eq!(meta["samples"], 2);
    assert_eq!(meta["latency"], 10);
    assert_eq!(meta["joint_names"].as_array().unwrap().len(), 23);
    assert!(meta["frames"].as_u64().unwrap() > 600);
    let mut z = npyz::npz::NpzArchive::open(&npz).unwrap();
    let pos = z.by_name("global_positions").unwrap().unwrap();
    assert_eq!(pos.shape()[..2], [2, meta["frames"].as_u64().unwrap()]);
}

#[test]
fn infer_on_a_dataset_sequence_and_bad_package_message() {
    let Some(src) = shared("bandai-namco/dataset-2") else {
        eprintln!("skipped: ../shared/data/bandai-namco not found");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in/dataset-2");
    std::fs::create_dir_all(input.join("data")).unwrap();
    std::os::unix::fs::symlink(src.join("cfg"), input.join("cfg")).unwrap();
    let c = "dataset-2_walk_normal_001";
    for ext in ["bvh.gz", "json"] {
        std::os::unix::fs::symlink(src.join(format!("data/{c}.{ext}")), input.join(format!("data/{c}.{ext}"))).unwrap();
    }
    let out = tmp.path().join("ds");
    let st = hmd2()
        .args(["dataset", "--no-tensors", "--bvh"])
        .arg(tmp.path().join("in"))
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let seq = out.join("sequences").join(c);
    let bvh = tmp.path().join("walk.bvh");
    let st = hmd2()
        .args(["infer", "--quiet", "--sequence"])
        .arg(&seq)
        .arg("--model")
        .arg(tiny())
        .arg("--out")
        .arg(&bvh)
        .status()
        .unwrap();
    assert!(st.success());
    assert!(std::fs::read_to_string(&bvh).unwrap().starts_with("HIERARCHY"));
    // Output safety (docs/design.md §8), checked before any work: no overwrite without --force,
    // never the sequence's own ground truth or anything inside it, never a folder.
    let infer_to = |out: &Path, force: bool| {
        let mut c = hmd2();
        c.args(["infer", "--quiet", "--sequence"]).arg(&seq).arg("--model").arg(tiny()).arg("--out").arg(out);
        if force {
            c.arg("--force");
        }
        c.output().unwrap()
    };
    let before = std::fs::read(&bvh).unwrap();
    let o = infer_to(&bvh, false);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&bvh).unwrap(), before);
    assert!(infer_to(&bvh, true).status.success());
    let gt = seq.join("body/body.bvh");
    let gt_before = std::fs::read(&gt).unwrap();
    let o = infer_to(&gt, true);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("input"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&gt).unwrap(), gt_before, "the ground truth was changed");
    let o = infer_to(&seq.join("body/prediction.glb"), true);
    assert!(!o.status.success(), "wrote inside the input sequence");
    assert!(!seq.join("body/prediction.glb").exists());
    let o = infer_to(&tmp.path().join("in.npz"), false);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The .npz's .json side file is an output too: a new .npz beside an existing .json is refused.
    std::fs::write(tmp.path().join("notes.json"), "{}").unwrap();
    let o = infer_to(&tmp.path().join("notes.npz"), false);
    assert!(!o.status.success());
    assert!(!tmp.path().join("notes.npz").exists());
    let names: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(!names.iter().any(|n| n.to_string_lossy().contains(".tmp-")), "temporary left: {names:?}");
    // A folder that is not a package is refused with a clear message.
    let not_a_package = tmp.path().join("not-a-package");
    std::fs::create_dir(&not_a_package).unwrap();
    let o = hmd2()
        .args(["infer", "--quiet", "--sequence"])
        .arg(&seq)
        .arg("--model")
        .arg(&not_a_package)
        .arg("--out")
        .arg(tmp.path().join("walk2.bvh"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("manifest.json"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn demo_and_bench_run() {
    if shared("aria-mps-sample").is_none() {
        eprintln!("skipped: ../shared/data/aria-mps-sample not found");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let o = hmd2().args(["demo", "--out"]).arg(tmp.path()).arg("--model").arg(tiny()).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tmp.path().join("demo.glb").is_file());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("summary.json")).unwrap()).unwrap();
    assert!(s["frames"].as_u64().unwrap() > 600);
    let o = hmd2()
        .args([
            "bench",
            "--json",
            "--no-torch",
            "--repeats",
            "10",
            "--stream-seconds",
            "3",
            "--offline-seconds",
            "10",
            "--model",
        ])
        .arg(tiny())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    for k in ["stream_h10_fps", "stream_h10_p99_ms", "offline_h180_fps", "denoiser_ms"] {
        assert!(j[k].as_f64().unwrap() > 0.0, "{k}: {j}");
    }
}
