//! Smoke test of `hmd2 dataset` and `hmd2 eval`: every flag is accepted and reaches the
//! library (hmd2-data and hmd2-eval test the results themselves), the printed lines, and bad
//! flag values are refused with a message.

use std::path::{Path, PathBuf};
use std::process::Command;

fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bandai-namco/dataset-2");
    p.is_dir().then_some(p)
}

/// Links a few Bandai-Namco clips (with their labels and the label lists) into `root/in/dataset-2`.
fn link_clips(src: &Path, root: &Path, clips: &[&str]) {
    let input = root.join("in/dataset-2");
    std::fs::create_dir_all(input.join("data")).unwrap();
    std::os::unix::fs::symlink(src.join("cfg"), input.join("cfg")).unwrap();
    for c in clips {
        for ext in ["bvh.gz", "json"] {
            std::os::unix::fs::symlink(src.join(format!("data/{c}.{ext}")), input.join(format!("data/{c}.{ext}")))
                .unwrap();
        }
    }
}

fn hmd2() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hmd2"))
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn dataset_and_eval_flags_work() {
    let Some(src) = shared() else {
        eprintln!("skipped: ../shared/data/bandai-namco not found");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    link_clips(
        &src,
        tmp.path(),
        &["dataset-2_walk_normal_001", "dataset-2_walk_elderly_001", "dataset-2_walk_exhausted_001"],
    );
    let out = tmp.path().join("out");
    let o = hmd2()
        .args(["dataset", "--bvh"])
        .arg(tmp.path().join("in"))
        .arg("--out")
        .arg(&out)
        .args(["--seed", "3", "--limit", "2", "--trajectory-noise", "--window", "60", "--stride", "20"])
        .args(["--stoop-max-deg", "10", "--stoop-min-deg", "5", "--split", "v2"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert!(lines[0].starts_with("head frame (R_joint_head, xyzw) from the reference walks: ["), "{stdout}");
    // --limit 2 spreads over the styles: elderly (test) and exhausted (val in split v2).
    let split_path = out.join("split.json");
    assert_eq!(lines[1], format!("wrote 2 sequences (0 train, 1 val, 1 test) and {}", split_path.display()));
    assert!(lines[2].starts_with("tensors/val: 1 sequences, ") && lines[2].contains(" windows of 60, "), "{stdout}");
    assert!(lines[3].starts_with("tensors/test: 1 sequences, "), "{stdout}");
    let split = json(&split_path);
    assert_eq!(split["version"], "v2");
    assert_eq!(split["val"], serde_json::json!(["dataset-2_walk_exhausted_001"]));
    let meta = json(&out.join("sequences/dataset-2_walk_elderly_001/hmd2.json"));
    assert_eq!(meta["trajectory_noise"], true);
    assert!((5.0..=10.0).contains(&meta["stoop_deg"].as_f64().unwrap()), "{}", meta["stoop_deg"]);
    let bytes = std::fs::read(out.join("tensors/test/head_features.npy")).unwrap();
    assert_eq!(npyz::NpyFile::new(&bytes[..]).unwrap().shape()[1..], [60, 18]);

    // --no-tensors, and a bad value refused by the library with the flag's name.
    let o = hmd2()
        .args(["dataset", "--no-tensors", "--bvh"])
        .arg(tmp.path().join("in"))
        .arg("--out")
        .arg(tmp.path().join("plain"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tmp.path().join("plain/split.json").is_file() && !tmp.path().join("plain/tensors").exists());
    let o = hmd2()
        .args(["dataset", "--stoop-max-deg", "95", "--bvh", "x", "--out"])
        .arg(tmp.path().join("x"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("--stoop-max-deg") && stderr.contains("need 0 ≤ min ≤ max ≤ 90, got 0 and 95"), "{stderr}");

    // Every `hmd2 eval` flag, with a tiny random package (its numbers mean nothing).
    let pkg = Path::new(env!("CARGO_MANIFEST_DIR")).join("../hmd2-eval/tests/data/tiny-bandai");
    let rep = tmp.path().join("report");
    let eval = |extra: &[&str]| {
        hmd2()
            .args(["eval", "--sequences"])
            .arg(&out)
            .arg("--split")
            .arg(&split_path)
            .arg("--model")
            .arg(&pkg)
            .arg("--report")
            .arg(&rep)
            .args(["--motion-encoder", "absent", "--samples", "2", "--latency", "30"])
            .args(extra)
            .output()
            .unwrap()
    };
    let o = eval(&[
        "--subset",
        "test",
        "--style",
        "dataset-2_elderly",
        "--limit",
        "1",
        "--mean-of-samples",
        "--precision",
        "fp32",
        "--steps",
        "2",
        "--guidance",
        "1.5",
        "--temperature",
        "0.9",
        "--floor-contact",
        "--sweep-sequences",
        "1",
        "--sweep-samples",
        "1",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("warning: no FID/Diversity ("), "{stderr}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines[0], format!("loading 1 sequences from {}", out.join("sequences").display()));
    assert!(
        lines[1].starts_with("tiny-random-diffusion: 2 samples (their mean scored), h = 30, S = 2, w = 1.5, τ = 0.9"),
        "{stdout}"
    );
    assert_eq!(
        lines.last().copied(),
        Some(format!("wrote {}/report.json, report.md and plots", rep.display()).as_str())
    );
    let r = json(&rep.join("report.json"));
    let s = &r["settings"];
    assert_eq!(
        (s["precision"].as_str(), s["steps"].as_u64(), s["style"].as_str()),
        (Some("fp32"), Some(2), Some("dataset-2_elderly"))
    );
    assert_eq!(r["sweeps"]["latency"].as_array().unwrap().len(), 6);
    assert!(r["command"].as_str().unwrap().contains("--sweep-samples 1"));
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("## Sweep: steps"));

    let o = eval(&["--precision", "fp16"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--precision"));
}

/// A SAMP-derived build: two real clips (a sofa and a table) beside two Bandai-Namco clips, with
/// bodies of varied stature; the sequences carry their props, seat heights and actions, and
/// `hmd2 inspect` reads one as it reads a recording.
#[test]
fn samp_clips_build_into_sequences_with_their_props() {
    let (Some(src), samp) = (shared(), Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/samp")) else {
        eprintln!("skipped: ../shared/data/bandai-namco not found");
        return;
    };
    if !samp.is_dir() {
        eprintln!("skipped: ../shared/data/samp not found");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    link_clips(&src, tmp.path(), &["dataset-2_walk_normal_001", "dataset-2_walk_elderly_001"]);
    let samp_in = tmp.path().join("samp");
    for d in ["motion", "scene", "labels"] {
        std::fs::create_dir_all(samp_in.join(d)).unwrap();
    }
    for c in ["CapSession_1_v2_sofa020", "CapSession_1_v2_table017"] {
        for f in [
            format!("motion/{c}.bvh.gz"),
            format!("scene/{c}.json"),
            format!("scene/{c}_points.npz"),
            format!("labels/{c}.csv.gz"),
        ] {
            std::os::unix::fs::symlink(samp.join(&f), samp_in.join(&f)).unwrap();
        }
    }
    let out = tmp.path().join("out");
    let o = hmd2()
        .args(["dataset", "--bvh"])
        .arg(tmp.path().join("in"))
        .arg("--samp")
        .arg(&samp_in)
        .arg("--out")
        .arg(&out)
        .args(["--trajectory-noise", "--stature-range", "1.45", "2.0", "--window", "60", "--stride", "60"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("wrote 4 sequences"), "{stdout}");
    for c in ["dataset-2_walk_normal_001", "dataset-2_walk_elderly_001"] {
        let s = json(&out.join(format!("sequences/{c}/hmd2.json")))["stature_m"].as_f64().unwrap();
        assert!((1.449..=2.001).contains(&s), "{c}: stature {s}");
    }
    let meta = json(&out.join("sequences/samp_CapSession_1_v2_sofa020/hmd2.json"));
    let scene = &meta["scene"];
    assert_eq!((scene["kind"].as_str(), scene["category"].as_str()), (Some("samp"), Some("sofa")));
    assert!(meta.get("stature_m").is_none(), "SAMP bodies keep their own stature");
    let above = scene["seat_above_floor_m"].as_f64().unwrap();
    assert!((0.3..0.6).contains(&above), "seat {above} m above the floor");
    assert!(scene["prop_points"].as_u64().unwrap() > 200);
    assert!(scene["actions"]["labels"].as_array().unwrap().iter().any(|l| l == "Sit"));
    // The tensors hold the SAMP windows too.
    let split = json(&out.join("split.json"));
    let all: Vec<&serde_json::Value> =
        ["train", "val", "test"].iter().flat_map(|k| split[*k].as_array().unwrap()).collect();
    assert_eq!(all.len(), 4);
    // hmd2 reads a SAMP sequence like a recording.
    let o = hmd2().args(["inspect"]).arg(out.join("sequences/samp_CapSession_1_v2_sofa020")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
