//! SAMP clips (Hassan et al., *Stochastic Scene-Aware Motion Prediction*, ICCV 2021) as training
//! sequences: real Vicon capture of one person walking up to a prop and sitting on it (armchair,
//! chair, high stool, sofa, a low table), stepping onto a platform, or lying down on a sofa,
//! with the prop as surface points (docs/dataset.md, "SAMP").
//!
//! The layout read (`../shared/data/samp`, see its README; **non-commercial research use, no
//! redistribution**: never copy it into the repository, and models trained on it say so):
//! ```text
//! <root>/motion/<clip>.bvh.gz        55-joint SMPL-X-named BVH, cm, Y up, 30 fps
//! <root>/scene/<clip>.json           the prop: name, category, transform, colliders (cm, Y up)
//! <root>/scene/<clip>_points.npz     `points` (N×3 float32, cm, Y up): the prop's surface samples
//! <root>/labels/<clip>.csv.gz        per-frame action weights (Idle, Walk, Sit, Run, Liedown)
//! ```
//!
//! What the builder does with a clip (`sequence.rs`): the motion is retargeted onto the training
//! skeleton with the subject's own proportions ([`hmd2_core::retarget`]), so the retargeted
//! body sits where the subject sat; the floor is placed as for every mocap clip (the 5th
//! percentile of the lowest foot joint: 0–3 cm below the capture's z = 0, since SAMP's SMPL-X
//! foot joints dip below it), the prop where it was captured; the prop's
//! points are seen as a head-worn SLAM would see them ([`crate::scene`], the same noise and
//! confidence model as the floor and walls). Units here: points are returned in metres, Z up
//! (`(x, y, z)_Y-up → (x, −z, y)`, as the BVH reader turns the motion).

use std::io::Read;
use std::path::{Path, PathBuf};

use hmd2_core::glam::Vec3;
use hmd2_core::retarget::{Reference, Retargeter};
use hmd2_core::{Motion, Skeleton};
use npyz::npz::NpzArchive;
use serde::Serialize;

use crate::error::{DataError, Result};
use crate::sequence::ClipMotion;

/// One SAMP clip on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SampClip {
    /// `<session>_<clip>`, the file stem (the sequence's name is `samp_` + this).
    pub name: String,
    /// The motion (`motion/<name>.bvh.gz`).
    pub motion: PathBuf,
    /// The prop description (`scene/<name>.json`).
    pub scene: PathBuf,
    /// The prop's surface points (`scene/<name>_points.npz`).
    pub points: PathBuf,
    /// The per-frame action weights (`labels/<name>.csv.gz`), if present.
    pub labels: Option<PathBuf>,
    /// The prop's category (`armchair`, `chair`, `platform`, `sofa`, `stool`, `table`).
    pub category: String,
}

/// The most points a prop file may hold (the README's cap is 200k; real files hold 5k–78k).
pub const MAX_PROP_POINTS: u64 = 1_000_000;

/// Finds the SAMP clips under `root` (sorted by name): every `motion/*.bvh[.gz]` with its
/// `scene/<name>.json` and `scene/<name>_points.npz`; a clip missing either is an error naming it.
pub fn find_samp_clips(root: &Path) -> Result<Vec<SampClip>> {
    let motion_dir = root.join("motion");
    let entries = std::fs::read_dir(&motion_dir).map_err(DataError::io(&motion_dir))?;
    let mut clips = Vec::new();
    for e in entries {
        let p = e.map_err(DataError::io(&motion_dir))?.path();
        let file = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let Some(name) = file.strip_suffix(".bvh.gz").or_else(|| file.strip_suffix(".bvh")) else { continue };
        let scene = root.join("scene").join(format!("{name}.json"));
        let points = root.join("scene").join(format!("{name}_points.npz"));
        for f in [&scene, &points] {
            if !f.is_file() {
                return Err(DataError::Content {
                    path: p.clone(),
                    detail: format!("no {} for this clip", f.display()),
                });
            }
        }
        let text = std::fs::read_to_string(&scene).map_err(DataError::io(&scene))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(DataError::json(&scene))?;
        let category = v["objects"][0]["category"]
            .as_str()
            .ok_or_else(|| DataError::Field { path: scene.clone(), detail: "no `objects[0].category`".into() })?
            .to_string();
        let labels = root.join("labels").join(format!("{name}.csv.gz"));
        clips.push(SampClip {
            name: name.to_string(),
            motion: p,
            scene,
            points,
            labels: labels.is_file().then_some(labels),
            category,
        });
    }
    clips.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(clips)
}

/// Takes `n` clips round-robin over the prop categories (sorted by name), so a small build still
/// has every kind of prop.
pub fn spread(clips: Vec<SampClip>, n: usize) -> Vec<SampClip> {
    let mut by_category: std::collections::BTreeMap<String, Vec<SampClip>> = Default::default();
    for c in clips {
        by_category.entry(c.category.clone()).or_default().push(c);
    }
    let mut out = Vec::new();
    for round in 0.. {
        let before = out.len();
        for v in by_category.values() {
            if out.len() < n {
                if let Some(c) = v.get(round) {
                    out.push(c.clone());
                }
            }
        }
        if out.len() == before || out.len() >= n {
            break;
        }
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// Reads a prop's surface points (`points`, N×3, cm, Y up) as metres, Z up.
pub fn read_prop_points(path: &Path) -> Result<Vec<Vec3>> {
    let content = |detail: String| DataError::Content { path: path.into(), detail };
    let file = std::fs::File::open(path).map_err(DataError::io(path))?;
    let mut archive =
        NpzArchive::new(std::io::BufReader::new(file)).map_err(|e| content(format!("not an npz archive: {e}")))?;
    let npy = archive
        .by_name("points")
        .map_err(|e| content(format!("array `points`: {e}")))?
        .ok_or_else(|| content("no array `points`".into()))?;
    let shape = npy.shape().to_vec();
    let [n, 3] = shape[..] else { return Err(content(format!("`points` has shape {shape:?}, expected [N, 3]"))) };
    if n > MAX_PROP_POINTS {
        return Err(content(format!("`points` claims {n} points, more than the limit {MAX_PROP_POINTS}")));
    }
    if npy.order() != npyz::Order::C {
        return Err(content("`points` is in Fortran order; expected C order".into()));
    }
    let values: Vec<f32> = npy
        .try_data::<f32>()
        .map_err(|_| content("`points` is not float32".into()))?
        .collect::<std::io::Result<_>>()
        .map_err(|e| content(format!("`points`: {e}")))?;
    if values.len() as u64 != n * 3 {
        return Err(content(format!("`points` holds {} values for shape [{n}, 3]", values.len())));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(content(format!("point {} is not finite", i / 3)));
    }
    Ok(values.chunks_exact(3).map(|p| Vec3::new(p[0], -p[2], p[1]) * 0.01).collect())
}

/// Per-frame action weights of a clip.
#[derive(Debug, Clone, PartialEq)]
pub struct Actions {
    /// The action names (the CSV's columns after `frame,time_s`).
    pub names: Vec<String>,
    /// Frame times (s).
    pub times_s: Vec<f64>,
    /// `frames × names` weights in [0, 1].
    pub weights: Vec<f32>,
}

/// One run of frames with the same dominant action.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActionSegment {
    /// The action (`Idle`, `Walk`, `Sit`, `Run`, `Liedown`).
    pub label: String,
    /// Start time (s from the clip's first frame).
    pub start_s: f64,
    /// End time (s, the last frame of the run).
    pub end_s: f64,
}

/// Reads `labels/<clip>.csv.gz` (`frame,time_s,<action>…`).
pub fn read_actions(path: &Path) -> Result<Actions> {
    let mut text = String::new();
    hmd2_core::io::open_maybe_gz(path)
        .map_err(DataError::core(path))?
        .take(64 << 20)
        .read_to_string(&mut text)
        .map_err(DataError::io(path))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    if header.len() < 3 || header[0] != "frame" || header[1] != "time_s" {
        return Err(DataError::Content {
            path: path.into(),
            detail: format!("header {header:?}, expected frame,time_s,…"),
        });
    }
    let names: Vec<String> = header[2..].iter().map(|s| s.to_string()).collect();
    let (mut times_s, mut weights) = (Vec::new(), Vec::new());
    for (i, line) in lines.enumerate() {
        let cols: Vec<&str> = line.split(',').collect();
        let bad = |what: &str| DataError::Content { path: path.into(), detail: format!("line {}: {what}", i + 2) };
        if cols.len() != header.len() {
            return Err(bad(&format!("{} columns, expected {}", cols.len(), header.len())));
        }
        times_s.push(cols[1].parse::<f64>().map_err(|_| bad("time_s is not a number"))?);
        for c in &cols[2..] {
            let w: f32 = c.parse().map_err(|_| bad("a weight is not a number"))?;
            if !w.is_finite() {
                return Err(bad("a weight is not finite"));
            }
            weights.push(w);
        }
    }
    Ok(Actions { names, times_s, weights })
}

impl Actions {
    /// The dominant action of frame `f` (the largest weight), `None` past the end.
    pub fn dominant(&self, f: usize) -> Option<&str> {
        let k = self.names.len();
        let row = self.weights.get(f * k..(f + 1) * k)?;
        let best = (0..k).max_by(|&a, &b| row[a].total_cmp(&row[b]))?;
        Some(&self.names[best])
    }

    /// Runs of frames with the same dominant action.
    pub fn segments(&self) -> Vec<ActionSegment> {
        let mut out: Vec<ActionSegment> = Vec::new();
        for (f, &t) in self.times_s.iter().enumerate() {
            let Some(label) = self.dominant(f) else { break };
            match out.last_mut() {
                Some(s) if s.label == label => s.end_s = t,
                _ => out.push(ActionSegment { label: label.to_string(), start_s: t, end_s: t }),
            }
        }
        out
    }
}

/// The split of SAMP clips, whole clips held out, chosen by name and never by score: within
/// each prop category, clips sorted by name, the 3rd of every 5 (index % 5 == 2) is `test`, the
/// 5th (index % 5 == 4) is `val`, the rest `train` (so each category with ≥ 3 clips has a test
/// clip; 20 % test and 20 % val of the larger categories).
pub fn split_of(clips: &[SampClip], name: &str) -> &'static str {
    let Some(clip) = clips.iter().find(|c| c.name == name) else { return "train" };
    let mut same: Vec<&str> = clips.iter().filter(|c| c.category == clip.category).map(|c| c.name.as_str()).collect();
    same.sort_unstable();
    match same.iter().position(|&n| n == name).map(|i| i % 5) {
        Some(2) => "test",
        Some(4) => "val",
        _ => "train",
    }
}

/// The seat surface under the pelvis (m, the clip frame): over the frames whose dominant action
/// is `Sit` or `Liedown`, the highest prop point within 12 cm horizontally of the pelvis and
/// below it; the median over those frames. `None` without such frames or points.
pub fn seat_height(pelvis: &[Vec3], actions: &Actions, fps: f64, props: &[Vec3]) -> Option<f32> {
    let mut heights = Vec::new();
    for (f, p) in pelvis.iter().enumerate() {
        // The labels are at the motion's own rate; `pelvis` may be at another.
        let t = f as f64 / fps;
        let row = actions.times_s.partition_point(|&x| x < t - 1e-6).min(actions.times_s.len().saturating_sub(1));
        if !matches!(actions.dominant(row), Some("Sit" | "Liedown")) {
            continue;
        }
        let top = props
            .iter()
            .filter(|q| q.z < p.z && (q.x - p.x).hypot(q.y - p.y) < 0.12)
            .map(|q| q.z)
            .fold(f32::NEG_INFINITY, f32::max);
        if top.is_finite() {
            heights.push(top);
        }
    }
    (!heights.is_empty()).then(|| hmd2_core::metrics::percentile(&heights, 50.0))
}

/// What every SAMP clip of a build shares: the retargeter onto the training skeleton.
pub(crate) struct SampContext {
    retargeter: Retargeter,
    target: Skeleton,
}

/// The reference pair of the retargeting (docs/design.md §4.4): the first frame of the first
/// SAMP clip (the subject stands idle before walking to the prop) against the most upright,
/// stillest frame of the training skeleton's reference motion; the head keeps the source's head
/// pose as [`Motion::estimate_head_frame`] defines it on both skeletons.
pub(crate) fn context(clips: &[SampClip], target_reference: &Motion) -> Result<SampContext> {
    let first = clips.first().ok_or_else(|| DataError::NoClips { root: PathBuf::from("samp/motion") })?;
    let source = load_motion(&first.motion)?;
    let core = DataError::core;
    let target = target_reference.skeleton.clone();
    let f = stillest_frame(target_reference);
    let mut retargeter = Retargeter::new(
        &source.skeleton,
        &target,
        Reference::Poses { source: source.frame_rotations(0), target: target_reference.frame_rotations(f) },
    )
    .map_err(core(&first.motion))?;
    let hf_source = source.estimate_head_frame().map_err(core(&first.motion))?;
    retargeter.align_head(hf_source, target.head_frame);
    Ok(SampContext { retargeter, target })
}

/// The frame where the head moves least over ±5 frames (a standing pose).
fn stillest_frame(m: &Motion) -> usize {
    let heads: Vec<Vec3> = m.T_world_head().iter().map(|t| t.translation).collect();
    let n = heads.len();
    (5..n.saturating_sub(5))
        .min_by(|&a, &b| {
            let speed = |f: usize| heads[f - 5].distance(heads[f + 5]);
            speed(a).total_cmp(&speed(b))
        })
        .unwrap_or(0)
}

fn load_motion(path: &Path) -> Result<Motion> {
    hmd2_core::io::bvh::read_bvh_motion(path, &hmd2_core::io::bvh::BvhOptions::default()).map_err(DataError::core(path))
}

/// One SAMP clip as a [`ClipMotion`]: retargeted, the floor at the capture's z = 0, the prop's
/// points, and `scene` extras (`kind`, `category`, `prop`, `seat_height_m`, `actions`).
pub(crate) fn clip_motion(clip: &SampClip, ctx: &SampContext) -> Result<ClipMotion> {
    let source = load_motion(&clip.motion)?;
    let mut motion = ctx.retargeter.retarget(&source).map_err(DataError::core(&clip.motion))?;
    motion.skeleton = ctx.target.clone();
    let props = read_prop_points(&clip.points)?;
    let actions = clip.labels.as_deref().map(read_actions).transpose()?;
    let j = motion.joints();
    let pelvis: Vec<Vec3> = motion.global_positions().chunks(j).map(|f| f[motion.skeleton.groups.pelvis]).collect();
    let seat = actions.as_ref().and_then(|a| seat_height(&pelvis, a, motion.fps, &props));
    // The floor as for every mocap clip (the 5th percentile of the lowest foot joint, which the
    // engine's floor metrics use too); SAMP's capture floor is z = 0, and its SMPL-X foot joints
    // reach a few cm below it, so the two differ by that much.
    let floor_clip = crate::sequence::floor_height(&motion);
    let text = std::fs::read_to_string(&clip.scene).map_err(DataError::io(&clip.scene))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(DataError::json(&clip.scene))?;
    let extra = serde_json::json!({
        "kind": "samp",
        "category": clip.category,
        "prop": v["objects"][0]["name"],
        "seat_height_m": seat,
        "seat_above_floor_m": seat.map(|h| h - floor_clip),
        "capture_floor_m": 0.0,
        "action_segments": actions.as_ref().map(|a| a.segments()).unwrap_or_default(),
        // Per source frame (30 fps), the dominant action: what hmd2-eval's seat metric reads.
        "actions": actions.as_ref().map(|a| serde_json::json!({
            "fps": motion.fps,
            "labels": (0..a.times_s.len()).map(|f| a.dominant(f).unwrap_or("Idle")).collect::<Vec<_>>(),
        })),
        "licence": "SAMP: non-commercial research use only, no redistribution",
    });
    Ok(ClipMotion {
        name: format!("samp_{}", clip.name),
        source: clip.motion.clone(),
        content: format!("samp_{}", clip.category),
        style: "samp".into(),
        motion,
        floor_clip,
        props,
        scene_extra: Some(extra),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(name: &str, category: &str) -> SampClip {
        SampClip {
            name: name.into(),
            motion: name.into(),
            scene: name.into(),
            points: name.into(),
            labels: None,
            category: category.into(),
        }
    }

    #[test]
    fn the_split_holds_out_a_fixed_share_of_each_category_by_name() {
        let clips: Vec<SampClip> =
            (0..10).map(|i| clip(&format!("s{i:02}"), "sofa")).chain([clip("c0", "chair")]).collect();
        let of = |n: &str| split_of(&clips, n);
        assert_eq!((of("s02"), of("s07"), of("s04"), of("s09")), ("test", "test", "val", "val"));
        assert_eq!(of("s00"), "train");
        assert_eq!(of("c0"), "train");
        let test = clips.iter().filter(|c| of(&c.name) == "test").count();
        assert_eq!(test, 2);
    }

    #[test]
    fn segments_follow_the_dominant_action_and_the_seat_is_under_the_pelvis() {
        let a = Actions {
            names: vec!["Idle".into(), "Walk".into(), "Sit".into()],
            times_s: vec![0.0, 0.5, 1.0, 1.5],
            weights: vec![1.0, 0.0, 0.0, 0.2, 0.8, 0.0, 0.0, 0.1, 0.9, 0.0, 0.0, 1.0],
        };
        let s = a.segments();
        assert_eq!(s.iter().map(|s| s.label.as_str()).collect::<Vec<_>>(), ["Idle", "Walk", "Sit"]);
        assert_eq!((s[2].start_s, s[2].end_s), (1.0, 1.5));
        // A seat at 0.45 m under the pelvis, a backrest higher up behind it, a far table top.
        let mut props = vec![Vec3::new(0.02, 0.0, 0.45), Vec3::new(-0.05, 0.05, 0.44), Vec3::new(-0.3, 0.0, 0.9)];
        props.push(Vec3::new(2.0, 0.0, 0.7));
        let pelvis = vec![
            Vec3::new(0.0, 0.0, 0.9),
            Vec3::new(0.0, 0.0, 0.9),
            Vec3::new(0.0, 0.0, 0.56),
            Vec3::new(0.0, 0.0, 0.55),
        ];
        let h = seat_height(&pelvis, &a, 2.0, &props).unwrap();
        assert!((h - 0.45).abs() < 1e-6, "{h}");
    }

    /// A real sofa clip onto the Bandai-Namco skeleton: the retargeted joints lie on the
    /// subject's, the head keeps its pose, and the sitting pelvis rests a few cm above the seat.
    #[test]
    fn a_real_sofa_clip_retargets_onto_the_bandai_skeleton_and_sits_on_its_seat() {
        let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
        let (root, bandai) = (shared.join("samp"), shared.join("bandai-namco/dataset-2"));
        if !root.is_dir() || !bandai.is_dir() {
            return;
        }
        let clips = find_samp_clips(&root).unwrap();
        let bandai_clips = crate::clips::find_clips(&bandai).unwrap();
        let reference = crate::clips::reference_clip(&bandai_clips).unwrap();
        let mut target = crate::clips::load_clip(&reference.path).unwrap();
        target.skeleton.head_frame = crate::clips::reference_head_frame(&bandai_clips[..8]).unwrap();
        let ctx = context(&clips, &target).unwrap();
        let sofa = clips
            .iter()
            .find(|c| c.name == "CapSession_1_v2_sofa")
            .unwrap_or_else(|| clips.iter().find(|c| c.category == "sofa").unwrap());
        let source = load_motion(&sofa.motion).unwrap();
        let out = clip_motion(sofa, &ctx).unwrap();
        assert_eq!(out.motion.frames(), source.frames());
        // Joint positions: every matched target joint within 3 cm of its source joint (mean).
        let (js, jt) = (source.joints(), out.motion.joints());
        let (ps, pt) = (source.global_positions(), out.motion.global_positions());
        let map = ctx.retargeter.joint_map();
        let mut err = Vec::new();
        for f in (0..source.frames()).step_by(10) {
            for (t, s) in map.iter().enumerate() {
                if let Some(s) = s {
                    err.push(ps[f * js + s].distance(pt[f * jt + t]));
                }
            }
        }
        let mean = err.iter().sum::<f32>() / err.len() as f32;
        assert!(mean < 0.01, "mean joint distance {mean} m");
        // The head pose: the source's under the head frame the context estimated (on the first
        // clip; per-clip estimates differ by a few degrees).
        let hs = load_motion(&clips[0].motion).unwrap().estimate_head_frame().unwrap();
        let (gs, gt) = (source.T_world_head(), out.motion.T_world_head());
        let src_head = source.global_transforms();
        let angle = (0..source.frames())
            .step_by(10)
            .map(|f| {
                hmd2_core::rotation::angle_between_rad(
                    src_head[f * js + source.skeleton.head()].rotation * hs,
                    gt[f].rotation,
                )
            })
            .fold(0.0f32, f32::max);
        assert!(angle < 2e-3, "head rotation differs by {angle} rad");
        assert!(gs[0].translation.distance(gt[0].translation) < 0.05);
        // Seated: the pelvis joint 3–20 cm above the seat surface (SAMP's own: 3–19 cm).
        let extra = out.scene_extra.unwrap();
        let seat = extra["seat_height_m"].as_f64().unwrap() as f32;
        assert!((0.3..0.6).contains(&seat), "seat {seat}");
        let actions = read_actions(sofa.labels.as_ref().unwrap()).unwrap();
        let pelvis = out.motion.skeleton.groups.pelvis;
        let sit: Vec<f32> = (0..out.motion.frames())
            .filter(|&f| actions.dominant(f) == Some("Sit"))
            .map(|f| pt[f * jt + pelvis].z - seat)
            .collect();
        assert!(!sit.is_empty());
        let median = hmd2_core::metrics::percentile(&sit, 50.0);
        assert!((0.03..0.20).contains(&median), "pelvis {median} m above the seat");
        // The floor: within a few cm of the capture's z = 0 (SMPL-X foot joints dip below it).
        assert!((-0.05..0.05).contains(&out.floor_clip), "floor {}", out.floor_clip);
        let above = extra["seat_above_floor_m"].as_f64().unwrap() as f32;
        assert!((above - (seat - out.floor_clip)).abs() < 1e-5);
    }

    #[test]
    fn real_samp_files_read() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/samp");
        if !root.is_dir() {
            return;
        }
        let clips = find_samp_clips(&root).unwrap();
        assert_eq!(clips.len(), 75);
        let sofa = clips.iter().find(|c| c.category == "sofa").unwrap();
        let pts = read_prop_points(&sofa.points).unwrap();
        assert!(pts.len() > 1000);
        // Z up, metres: the prop stands on the floor (z ≥ 0) and below 1.5 m.
        let (lo, hi) = pts.iter().fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.z), b.max(p.z)));
        assert!(lo > -0.02 && hi < 1.5, "{lo} {hi}");
        let a = read_actions(sofa.labels.as_ref().unwrap()).unwrap();
        assert!(a.segments().iter().any(|s| s.label == "Sit" || s.label == "Liedown"));
    }
}
