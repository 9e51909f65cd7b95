//! End to end: `hmd2 dataset` on a few real Bandai-Namco clips writes sequences that the engine's
//! readers load back consistently (head trajectory = GT head, heading = walking direction, floor
//! points at the feet), a style hold-out split and the tensors.

use std::path::{Path, PathBuf};
use std::process::Command;

use hmd2_core::glam::{Quat, Vec3};
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{Iso3, Sequence};

fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bandai-namco/dataset-2");
    p.is_dir().then_some(p)
}

const CLIPS: [&str; 4] = [
    "dataset-2_walk_normal_001",
    "dataset-2_walk_elderly_001",
    "dataset-2_walk_youthful_001",
    "dataset-2_raise-up-left-hand_normal_001",
];

#[test]
fn dataset_sequences_are_consistent() {
    let Some(src) = shared() else {
        eprintln!("skipped: ../shared/data/bandai-namco not found");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in/dataset-2");
    std::fs::create_dir_all(input.join("data")).unwrap();
    std::os::unix::fs::symlink(src.join("cfg"), input.join("cfg")).unwrap();
    for c in CLIPS {
        for ext in ["bvh.gz", "json"] {
            std::os::unix::fs::symlink(src.join(format!("data/{c}.{ext}")), input.join(format!("data/{c}.{ext}")))
                .unwrap();
        }
    }
    let out = tmp.path().join("out");
    let status = Command::new(env!("CARGO_BIN_EXE_hmd2"))
        .args(["dataset", "--bvh"])
        .arg(tmp.path().join("in"))
        .arg("--out")
        .arg(&out)
        .args(["--seed", "3"])
        .status()
        .unwrap();
    assert!(status.success());

    let split: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("split.json")).unwrap()).unwrap();
    assert_eq!(split["test"], serde_json::json!(["dataset-2_walk_elderly_001"]));
    assert_eq!(split["val"], serde_json::json!(["dataset-2_walk_youthful_001"]));
    assert_eq!(split["train"].as_array().unwrap().len(), 2);

    let dir = out.join("sequences/dataset-2_walk_normal_001");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("hmd2.json")).unwrap()).unwrap();
    let hf: Vec<f32> = meta["head_frame_xyzw"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
    let seq = Sequence::load(&dir).unwrap();
    let mut body = seq.body.clone().unwrap();
    body.skeleton.head_frame = Quat::from_xyzw(hf[0], hf[1], hf[2], hf[3]).normalize();

    // The trajectory the engine reads (device × calibration) is the GT head at 60 Hz.
    let (_, heads) = seq.T_world_head_at(60.0).unwrap();
    let (rots, roots) = hmd2_core::resample::resample_motion(
        &body.local_rotations,
        &body.root_translations,
        body.joints(),
        body.fps,
        60.0,
    )
    .unwrap();
    let body60 = hmd2_core::Motion::new(body.skeleton.clone(), body.offsets.clone(), 60.0, rots, roots).unwrap();
    let gt_heads = body60.T_world_head();
    let n = heads.len().min(gt_heads.len());
    assert!(n > 100);
    for (a, b) in heads[..n].iter().zip(&gt_heads[..n]) {
        assert!((a.translation - b.translation).length() < 2e-3, "{a:?} vs {b:?}");
        assert!(hmd2_core::rotation::angle_between_rad(a.rotation, b.rotation) < 0.2f32.to_radians());
    }

    // Walking: the head's heading follows the walking direction.
    let mut errs = Vec::new();
    for i in 15..n - 15 {
        let v = heads[i + 15].translation - heads[i - 15].translation;
        let v = Vec3::new(v.x, v.y, 0.0) * 2.0;
        if v.length() > 0.5 {
            let h = hmd2_core::features::heading(heads[i].rotation);
            errs.push(h.angle_to(v.truncate().normalize()).abs().to_degrees());
        }
    }
    assert!(errs.len() > 30, "{} walking frames", errs.len());
    let median = hmd2_core::metrics::percentile(&errs, 50.0);
    assert!(median < 20.0, "median heading error {median}°");

    // The floor points sit at the feet.
    let floor = meta["floor_z_world"].as_f64().unwrap() as f32;
    let pts = seq.points.as_ref().unwrap().filtered(ConfidenceFilter::default());
    let near = pts.iter().filter(|p| (p.z - floor).abs() < 0.03).count();
    assert!(near as f32 > 0.2 * pts.len() as f32, "{near} of {} filtered points within 3 cm of the floor", pts.len());
    let feet = &body.skeleton.groups.feet;
    let j = body.joints();
    let low = body
        .global_positions()
        .chunks(j)
        .map(|f| feet.iter().map(|&k| f[k].z).fold(f32::INFINITY, f32::min))
        .fold(f32::INFINITY, f32::min);
    assert!((low - floor).abs() < 0.05, "lowest foot {low}, floor {floor}");

    // The first head is where the world starts (within [-1, 1]³).
    let h0: &Iso3 = &heads[0];
    assert!(h0.translation.abs().max_element() <= 1.0 + 1e-3);

    // Tensors: shapes agree.
    let t = out.join("tensors/train");
    let shape = |name: &str| -> Vec<u64> {
        let bytes = std::fs::read(t.join(name)).unwrap();
        npyz::NpyFile::new(&bytes[..]).unwrap().shape().to_vec()
    };
    let hs = shape("head_features.npy");
    let ms = shape("motion_6d.npy");
    assert_eq!(hs[1..], [120, 18]);
    assert_eq!(ms[..2], hs[..2]);
    assert_eq!(ms[2], 6 * body.joints() as u64);
    assert_eq!(shape("voxels_u8.npy")[1..], [10, 10, 10]);

    // `hmd2 eval` on the test split with a tiny random package of this skeleton: the report has
    // the documented schema. (The numbers of a random model mean nothing.)
    let pkg = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny-bandai");
    let eval = |extra: &[&str], rep: &Path| {
        Command::new(env!("CARGO_BIN_EXE_hmd2"))
            .args(["eval", "--samples", "2", "--latency", "30", "--motion-encoder", "absent", "--sequences"])
            .arg(&out)
            .arg("--model")
            .arg(&pkg)
            .arg("--report")
            .arg(rep)
            .args(extra)
            .output()
            .unwrap()
    };
    let rep = tmp.path().join("report");
    let o = eval(&[], &rep);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap()).unwrap();
    let m = &r["models"][0];
    assert_eq!(m["samples"], 2);
    for k in ["mpjpe_cm", "hand_pe_cm", "upper_pe_cm", "lower_pe_cm", "top5_mpjpe_cm", "floor_pen_cm", "foot_sliding"] {
        let v = &m["overall"][k];
        assert!(v["mean"].as_f64().unwrap().is_finite() && v["std"].as_f64().unwrap() >= 0.0, "{k}: {v}");
    }
    assert!(m["overall"]["mpjpe_cm"]["mean"].as_f64().unwrap() > 0.0);
    assert_eq!(m["per_sequence"].as_array().unwrap().len(), 1);
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    assert!(md.contains("| model |") && md.contains("## Per style"));
    let styles = m["per_style"].as_object().unwrap();
    assert!(!styles.is_empty());
    for style in styles.keys() {
        assert!(md.contains(&format!("| {style} | ")), "no row for style {style}");
    }

    // `--style` keeps the sequences of one style (an unknown one is refused), and
    // `--mean-of-samples` scores one body, the mean of the K samples.
    let style = styles.keys().next().unwrap().clone();
    let rep2 = tmp.path().join("report-mean");
    let o = eval(&["--style", &style, "--mean-of-samples"], &rep2);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep2.join("report.json")).unwrap()).unwrap();
    let m2 = &r2["models"][0];
    assert_eq!((m2["samples"].as_u64(), m2["mean_of_samples"].as_bool()), (Some(2), Some(true)));
    assert_eq!(m2["overall"]["mpjpe_cm"]["std"].as_f64(), Some(0.0), "one body: no spread over samples");
    assert_eq!(m2["per_sequence"].as_array().unwrap().len(), 1);
    let o = eval(&["--style", "no-such-style"], &tmp.path().join("report-none"));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such-style"));
}
