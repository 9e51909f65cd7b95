//! The builder on a few real Bandai-Namco clips: the written sequences read back consistently
//! with the engine's readers (head trajectory = GT head, heading = walking direction, floor
//! points at the feet), the style hold-out split, the tensors, per-clip determinism, the stoop
//! pairing, and typed errors for bad options and files.

use std::path::{Path, PathBuf};

use hmd2_core::glam::{Quat, Vec3};
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{Iso3, Sequence};
use hmd2_data::{build_dataset, DataError, DatasetOptions, NoProgress, Progress, SequenceMeta};

fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bandai-namco/dataset-2");
    p.is_dir().then_some(p)
}

const WALK_NORMAL: &str = "dataset-2_walk_normal_001";
const CLIPS: [&str; 4] = [
    WALK_NORMAL,
    "dataset-2_walk_elderly_001",
    "dataset-2_walk_youthful_001",
    "dataset-2_raise-up-left-hand_normal_001",
];

/// A Bandai-Namco-layout folder under `root` linking `clips` (and the label lists) of `src`.
fn link_clips(src: &Path, root: &Path, clips: &[&str]) -> PathBuf {
    let input = root.join("in/dataset-2");
    std::fs::create_dir_all(input.join("data")).unwrap();
    std::os::unix::fs::symlink(src.join("cfg"), input.join("cfg")).unwrap();
    for c in clips {
        for ext in ["bvh.gz", "json"] {
            std::os::unix::fs::symlink(src.join(format!("data/{c}.{ext}")), input.join(format!("data/{c}.{ext}")))
                .unwrap();
        }
    }
    root.join("in")
}

/// Records what the builder reports.
#[derive(Default)]
struct Recorder {
    stages: Vec<(String, usize, usize)>,
    lines: Vec<String>,
}

impl Progress for Recorder {
    fn begin(&mut self, label: &str, total: usize) {
        self.stages.push((label.to_string(), total, 0));
    }
    fn advance(&mut self) {
        if let Some(s) = self.stages.last_mut() {
            s.2 += 1;
        }
    }
    fn info(&mut self, line: &str) {
        self.lines.push(line.to_string());
    }
}

fn meta(out: &Path, clip: &str) -> SequenceMeta {
    let text = std::fs::read_to_string(out.join("sequences").join(clip).join("hmd2.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn dataset_sequences_are_consistent() {
    let Some(src) = shared() else {
        eprintln!("skipped: ../shared/data/bandai-namco not found");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let mut options = DatasetOptions::new(link_clips(&src, tmp.path(), &CLIPS), &out);
    options.seed = 3;
    let mut rec = Recorder::default();
    let summary = build_dataset(&options, &mut rec).unwrap();

    // The style hold-out, in the summary and in split.json.
    assert_eq!(summary.test, ["dataset-2_walk_elderly_001"]);
    assert_eq!(summary.val, ["dataset-2_walk_youthful_001"]);
    assert_eq!(summary.train.len(), 2);
    let split: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("split.json")).unwrap()).unwrap();
    assert_eq!(split["test"], serde_json::json!(["dataset-2_walk_elderly_001"]));
    assert_eq!(split["val"], serde_json::json!(["dataset-2_walk_youthful_001"]));
    assert_eq!(split["train"].as_array().unwrap().len(), 2);
    assert_eq!(split["version"], "v1");
    assert_eq!(summary.split_path, out.join("split.json"));
    // Progress: one step per clip, then per sequence of each split; the printed lines.
    assert_eq!(rec.stages[0], ("sequences".to_string(), 4, 4));
    assert_eq!(
        &rec.stages[1..],
        [("tensors/train".into(), 2, 2), ("tensors/val".into(), 1, 1), ("tensors/test".into(), 1, 1)]
    );
    assert!(
        rec.lines[0].starts_with("head frame (R_joint_head, xyzw) from the reference walks: ["),
        "{}",
        rec.lines[0]
    );
    assert_eq!(
        rec.lines[1],
        format!("wrote 4 sequences (2 train, 1 val, 1 test) and {}", out.join("split.json").display())
    );
    assert!(rec.lines[2].starts_with("tensors/train: 2 sequences, "), "{}", rec.lines[2]);

    let dir = out.join("sequences").join(WALK_NORMAL);
    let m = meta(&out, WALK_NORMAL);
    assert_eq!(m.head_frame_xyzw, summary.head_frame_xyzw);
    assert_eq!((m.content.as_str(), m.style.as_str()), ("dataset-2_walk", "dataset-2_normal"));
    let [x, y, z, w] = m.head_frame_xyzw;
    let seq = Sequence::load(&dir).unwrap();
    let mut body = seq.body.clone().unwrap();
    body.skeleton.head_frame = Quat::from_xyzw(x, y, z, w).normalize();

    // The trajectory the engine reads (device × calibration) is the GT head at 60 Hz.
    let (_, heads) = seq.T_world_head_at(60.0).unwrap();
    assert_eq!(heads.len(), m.frames_60hz);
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
    let floor = m.floor_z_world;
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

    // Tensors: shapes agree with each other and with the summary.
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
    let train = &summary.tensors[0];
    assert_eq!((train.split.as_str(), train.sequences, train.window), ("train", 2, 120));
    assert_eq!(train.windows as u64, hs[0]);
    assert_eq!(train.frames as u64, shape("voxels_u8.npy")[0]);
    assert_eq!(summary.tensors.iter().map(|s| s.split.as_str()).collect::<Vec<_>>(), ["train", "val", "test"]);
}

#[test]
fn a_clip_does_not_depend_on_the_other_clips_and_a_stoop_pairs_with_the_plain_build() {
    let Some(src) = shared() else {
        eprintln!("skipped: ../shared/data/bandai-namco not found");
        return;
    };
    let build = |clips: &[&str], stoop: f32| {
        let tmp = tempfile::tempdir().unwrap();
        let mut options = DatasetOptions::new(link_clips(&src, tmp.path(), clips), tmp.path().join("out"));
        options.seed = 11;
        options.tensors = false;
        options.trajectory_noise = true;
        options.stoop_min_deg = stoop / 2.0;
        options.stoop_max_deg = stoop;
        build_dataset(&options, &mut NoProgress).unwrap();
        tmp
    };
    let alone = build(&[WALK_NORMAL, "dataset-2_walk_elderly_001"], 0.0);
    let with_others =
        build(&[WALK_NORMAL, "dataset-2_walk_youthful_001", "dataset-2_raise-up-left-hand_normal_001"], 0.0);
    let file = |t: &tempfile::TempDir, p: &str| {
        std::fs::read(t.path().join("out/sequences").join(WALK_NORMAL).join(p)).unwrap()
    };
    for p in [
        "recording_head/mps/slam/closed_loop_trajectory.csv",
        "recording_head/mps/slam/semidense_points.csv.gz",
        "body/body.bvh",
    ] {
        assert!(file(&alone, p) == file(&with_others, p), "{p} differs");
    }
    let (a, b) = (meta(&alone.path().join("out"), WALK_NORMAL), meta(&with_others.path().join("out"), WALK_NORMAL));
    assert_eq!(a.seed, b.seed);
    assert_eq!(serde_json::to_value(a.T_world_clip).unwrap(), serde_json::to_value(b.T_world_clip).unwrap());
    assert_eq!(a.scene, b.scene);
    assert_eq!(a.stoop_deg, 0.0);

    // Stooped: the same draws (yaw, first head position, room, furniture), the trunk bent by an
    // angle in the range.
    let stooped = build(&[WALK_NORMAL, "dataset-2_walk_elderly_001"], 40.0);
    let s = meta(&stooped.path().join("out"), WALK_NORMAL);
    assert!((20.0..=40.0).contains(&s.stoop_deg), "{}", s.stoop_deg);
    assert_eq!(s.T_world_clip.xyzw, a.T_world_clip.xyzw);
    for k in ["room_min", "room_max", "wall_height", "furniture"] {
        assert_eq!(s.scene[k], a.scene[k], "{k}");
    }
    let first_head = |t: &tempfile::TempDir| {
        let seq = Sequence::load(&t.path().join("out/sequences").join(WALK_NORMAL)).unwrap();
        seq.T_world_head_at(60.0).unwrap().1[0].translation
    };
    assert!((first_head(&stooped) - first_head(&alone)).length() < 1e-2);
    assert!(file(&stooped, "body/body.bvh") != file(&alone, "body/body.bvh"));
}

#[test]
fn bad_options_and_files_are_typed_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // No clips.
    std::fs::create_dir_all(tmp.path().join("empty")).unwrap();
    match build_dataset(&DatasetOptions::new(tmp.path().join("empty"), &out), &mut NoProgress) {
        Err(DataError::NoClips { root }) => assert_eq!(root, tmp.path().join("empty")),
        other => panic!("expected NoClips, got {other:?}"),
    }
    // A folder that does not exist.
    let missing = tmp.path().join("missing");
    assert!(
        matches!(build_dataset(&DatasetOptions::new(&missing, &out), &mut NoProgress), Err(DataError::Io { path, .. }) if path == missing)
    );
    // Options out of range, refused before any file is read.
    let mut o = DatasetOptions::new(&missing, &out);
    o.stoop_max_deg = 95.0;
    let e = build_dataset(&o, &mut NoProgress).unwrap_err();
    assert!(matches!(e, DataError::InvalidOption { .. }) && e.to_string().contains("got 0 and 95"), "{e}");
    o.stoop_max_deg = 20.0;
    o.stoop_min_deg = 30.0;
    assert!(matches!(build_dataset(&o, &mut NoProgress), Err(DataError::InvalidOption { .. })));
    let mut o = DatasetOptions::new(&missing, &out);
    o.window = 0;
    assert!(
        matches!(build_dataset(&o, &mut NoProgress), Err(DataError::InvalidOption { option, .. }) if option.starts_with("window"))
    );
    o.tensors = false;
    assert!(
        matches!(build_dataset(&o, &mut NoProgress), Err(DataError::Io { .. })),
        "window is unused without tensors"
    );
    // A clip that is not BVH: the error names the file.
    let bad = tmp.path().join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("broken.bvh"), "HIERARCHY\nROOT").unwrap();
    match build_dataset(&DatasetOptions::new(&bad, &out), &mut NoProgress) {
        Err(e @ DataError::Core { .. }) => assert!(e.to_string().contains("broken.bvh"), "{e}"),
        other => panic!("expected a Core error, got {other:?}"),
    }
}
