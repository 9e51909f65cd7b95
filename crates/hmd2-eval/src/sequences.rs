//! The evaluation sequences: which ones (split, style, limit) and loading them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hmd2_core::glam::Vec3;
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{Iso3, Motion, Sequence};

use crate::error::{EvalError, Result};

/// One evaluation sequence, loaded once: the measured head at 60 Hz, the filtered SLAM points
/// and the ground-truth body resampled to 60 Hz over the same frames.
#[allow(non_snake_case)]
#[derive(Debug, Clone)]
pub struct EvalSequence {
    /// The sequence folder's name.
    pub name: String,
    /// Content (activity) label from `hmd2.json`, `unknown` without one.
    pub content: String,
    /// Style label from `hmd2.json`, `unknown` without one.
    pub style: String,
    /// The measured head poses (60 Hz).
    pub T_world_head: Vec<Iso3>,
    /// SLAM points passing the default confidence filter (m, world).
    pub points: Vec<Vec3>,
    /// The ground-truth body at 60 Hz (its own bone lengths).
    pub gt: Motion,
    /// Global joint positions of `gt`, frames × joints (m).
    pub gt_positions: Vec<Vec3>,
    /// The ground truth's floor height ([`hmd2_data::floor_height`], m).
    pub floor_z: f32,
    /// The evaluation category ([`category_of`]): `sit`, `lie`, `step`, `locomotion` or `gestures`.
    pub category: String,
    /// The seat the sequence's `hmd2.json` describes, if any ([`Seat`]).
    pub seat: Option<Seat>,
    /// Per-frame action labels (60 Hz, the frames of `T_world_head`) from `hmd2.json`, if any.
    pub actions: Option<Vec<String>>,
    /// The ground-truth skeleton's stature by the engine's rule ([`hmd2_infer::stature::stature_of`], m).
    pub gt_stature_m: f32,
}

/// A seat described by a sequence's `hmd2.json`'s `scene`: its surface is the floor plus
/// `seat_above_floor_m` when given (what `hmd2 dataset --samp` writes beside `seat_height_m`,
/// which it gives in world z), else the floor plus `seat_height_m`; the floor is the ground
/// truth's ([`hmd2_data::floor_height`], the same definition the dataset uses). Sequences without
/// either have no seat metric.
#[derive(Debug, Clone, PartialEq)]
pub struct Seat {
    /// The prop category (`armchair`, `sofa`, …).
    pub category: String,
    /// The seat surface's height (m, world z).
    pub surface_z: f32,
}

/// Whether a per-frame action label means sitting (`sit`, `Sit`, `sitting`, …).
pub fn is_sitting(label: &str) -> bool {
    label.to_ascii_lowercase().starts_with("sit")
}

/// The per-frame action labels of `hmd2.json`, resampled to `frames` frames by index
/// proportion. Tolerant: `"actions"` (or `"action_labels"`), at the top level or in `"scene"`
/// (where `hmd2 dataset --samp` writes it), may be an array of strings (one per frame at any
/// rate), `{"fps": …, "labels": [...]}`, or an object of per-frame scores by label
/// (`{"Sit": [0, 0.2, …], "Walk": […]}`, the highest score per frame wins); anything else is
/// ignored (`None`).
pub fn actions_of(meta: &serde_json::Value, frames: usize) -> Option<Vec<String>> {
    let scene = meta.get("scene");
    let v = ["actions", "action_labels"]
        .iter()
        .find_map(|k| meta.get(*k).or_else(|| scene.and_then(|s| s.get(*k))).filter(|v| !v.is_null()))?;
    let v = v.get("labels").unwrap_or(v);
    let per_frame: Vec<String> = if let Some(a) = v.as_array() {
        a.iter().map(|x| x.as_str().map(String::from)).collect::<Option<Vec<_>>>()?
    } else if let Some(o) = v.as_object() {
        let cols: Vec<(&String, Vec<f64>)> = o
            .iter()
            .filter_map(|(k, x)| Some((k, x.as_array()?.iter().map(|y| y.as_f64().unwrap_or(0.0)).collect())))
            .collect();
        let n = cols.iter().map(|c| c.1.len()).min()?;
        (0..n)
            .map(|i| cols.iter().max_by(|a, b| a.1[i].total_cmp(&b.1[i])).map(|c| c.0.clone()).unwrap_or_default())
            .collect()
    } else {
        return None;
    };
    if per_frame.is_empty() || frames == 0 {
        return None;
    }
    Some((0..frames).map(|i| per_frame[(i * per_frame.len() / frames).min(per_frame.len() - 1)].clone()).collect())
}

/// The seat of `hmd2.json`'s `scene` (see [`Seat`]), with `floor_z` the floor it stands on.
pub fn seat_of(meta: &serde_json::Value, floor_z: f32) -> Option<Seat> {
    let scene = meta.get("scene")?;
    let h = scene
        .get("seat_above_floor_m")
        .and_then(|v| v.as_f64())
        .or_else(|| scene.get("seat_height_m").and_then(|v| v.as_f64()))? as f32;
    h.is_finite().then(|| Seat {
        category: scene.get("category").and_then(|c| c.as_str()).unwrap_or("seat").to_string(),
        surface_z: floor_z + h,
    })
}

/// The evaluation category of a sequence, from its `hmd2.json`:
/// - a `scene` of kind `samp`: `step` for a `platform` (or `step`) prop; `lie` when an action
///   label says lying (`lie…`, `liedown`) or the name does; otherwise `sit` (armchair, chair,
///   stool, sofa, table);
/// - otherwise by the `content` label (its part after the last `_`: Bandai-Namco's are
///   `dataset-N_<motion>`): `locomotion` for walk…, run, dash, jog; `sit`/`lie` for
///   contents saying so; everything else (waves, raised hands, bows, punches, kicks, dance) is
///   `gestures`.
pub fn category_of(name: &str, content: &str, meta: &serde_json::Value, actions: Option<&[String]>) -> String {
    let lower = |s: &str| s.to_ascii_lowercase();
    let lies = |s: &str| lower(s).starts_with("lie") || lower(s).contains("liedown") || lower(s).contains("lying");
    if let Some(scene) = meta.get("scene").filter(|s| s.get("kind").and_then(|k| k.as_str()) == Some("samp")) {
        let cat = lower(scene.get("category").and_then(|c| c.as_str()).unwrap_or(""));
        if cat.contains("platform") || cat.contains("step") {
            return "step".into();
        }
        if lies(name) || actions.is_some_and(|a| a.iter().any(|l| lies(l.as_str()))) {
            return "lie".into();
        }
        return "sit".into();
    }
    // Bandai-Namco contents are `dataset-N_<motion>`: the motion after the last `_`.
    let c = lower(content.rsplit('_').next().unwrap_or(content));
    if c.starts_with("sit") {
        "sit".into()
    } else if lies(&c) {
        "lie".into()
    } else if ["walk", "run", "dash", "jog"].iter().any(|k| c.starts_with(k)) {
        "locomotion".into()
    } else {
        "gestures".into()
    }
}

/// Loads one sequence folder (Aria layout with `body/`, as `hmd2 dataset` writes it).
pub fn load_sequence(dir: &Path) -> Result<EvalSequence> {
    let bad = |source| EvalError::Sequence { path: dir.to_path_buf(), source };
    let seq = Sequence::load(dir).map_err(bad)?;
    let (_, heads) = seq.T_world_head_at(hmd2_core::ENGINE_FPS).map_err(bad)?;
    let body = seq.body.clone().ok_or_else(|| EvalError::NoGroundTruth { path: dir.to_path_buf() })?;
    let body = body.drop_static_root().map_err(bad)?.unwrap_or(body);
    let (rots, roots) = hmd2_core::resample::resample_motion(
        &body.local_rotations,
        &body.root_translations,
        body.joints(),
        body.fps,
        hmd2_core::ENGINE_FPS,
    )
    .map_err(bad)?;
    let n = heads.len().min(roots.len());
    let j = body.joints();
    let gt = Motion::new(
        body.skeleton.clone(),
        body.offsets.clone(),
        hmd2_core::ENGINE_FPS,
        rots[..n * j].to_vec(),
        roots[..n].to_vec(),
    )
    .map_err(bad)?;
    // Labels are optional: a folder of recordings without hmd2.json is evaluated as `unknown`.
    let meta: serde_json::Value = std::fs::read_to_string(dir.join("hmd2.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let label = |k: &str| meta[k].as_str().unwrap_or("unknown").to_string();
    let gt_positions = gt.global_positions();
    let floor_z = hmd2_data::floor_height(&gt);
    let actions = actions_of(&meta, n);
    let gt_stature_m = hmd2_infer::stature::stature_of(&gt.skeleton, &gt.offsets)
        .map_err(|source| EvalError::Model { path: dir.to_path_buf(), source })?;
    Ok(EvalSequence {
        category: category_of(&seq.name, &label("content"), &meta, actions.as_deref()),
        seat: seat_of(&meta, floor_z),
        actions,
        gt_stature_m,
        name: seq.name.clone(),
        content: label("content"),
        style: label("style"),
        T_world_head: heads[..n].to_vec(),
        points: seq.points.as_ref().map(|p| p.filtered(ConfidenceFilter::default())).unwrap_or_default(),
        floor_z,
        gt,
        gt_positions,
    })
}

/// The sequences folder and the names of `subset`: `sequences` is a `hmd2 dataset` output
/// (with `sequences/`) or a folder of sequences; the split file is `split` or `split.json`
/// beside or above the sequences; without a split file, every sub-folder (sorted).
pub fn split_names(sequences: &Path, split: Option<&Path>, subset: &str) -> Result<(PathBuf, Vec<String>)> {
    let seq_dir =
        if sequences.join("sequences").is_dir() { sequences.join("sequences") } else { sequences.to_path_buf() };
    let split_path = split.map(Path::to_path_buf).unwrap_or_else(|| {
        let a = sequences.join("split.json");
        if a.is_file() {
            a
        } else {
            seq_dir.join("../split.json")
        }
    });
    let names: Vec<String> = if split_path.is_file() {
        let text = std::fs::read_to_string(&split_path).map_err(EvalError::io(&split_path))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(EvalError::json(&split_path))?;
        v[subset]
            .as_array()
            .ok_or_else(|| EvalError::NoSplitList { path: split_path.clone(), subset: subset.to_string() })?
            .iter()
            .filter_map(|s| s.as_str().map(String::from))
            .collect()
    } else {
        let mut v: Vec<String> = std::fs::read_dir(&seq_dir)
            .map_err(EvalError::io(&seq_dir))?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_dir())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    Ok((seq_dir, names))
}

/// A label (`content`, `style`) from a sequence's `hmd2.json`; `None` when absent or unreadable.
pub fn label_of(dir: &Path, key: &str) -> Option<String> {
    std::fs::read_to_string(dir.join("hmd2.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v[key].as_str().map(String::from))
}

/// `n` sequences taken round-robin over contents (labels from each `hmd2.json`), so a limited
/// run still covers every activity; sorted by name.
pub fn spread_by_content(seq_dir: &Path, names: Vec<String>, n: usize) -> Vec<String> {
    let mut by: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for name in names {
        let content = label_of(&seq_dir.join(&name), "content").unwrap_or_default();
        by.entry(content).or_default().push(name);
    }
    let mut out = Vec::new();
    let mut i = 0;
    while out.len() < n && by.values().any(|v| v.len() > i) {
        for v in by.values() {
            if out.len() < n {
                if let Some(x) = v.get(i) {
                    out.push(x.clone());
                }
            }
        }
        i += 1;
    }
    out.sort();
    out
}

/// The sequences an evaluation runs on: `subset` of the split, sorted, filtered by `style`
/// (before the limit), then `limit` of them spread over contents.
pub fn select(
    sequences: &Path,
    split: Option<&Path>,
    subset: &str,
    style: Option<&str>,
    limit: Option<usize>,
) -> Result<(PathBuf, Vec<String>)> {
    let (seq_dir, mut names) = split_names(sequences, split, subset)?;
    names.sort();
    if let Some(style) = style {
        names.retain(|n| label_of(&seq_dir.join(n), "style").as_deref() == Some(style));
        if names.is_empty() {
            return Err(EvalError::NoSuchStyle { subset: subset.to_string(), style: style.to_string() });
        }
    }
    if let Some(n) = limit {
        names = spread_by_content(&seq_dir, names, n);
    }
    if names.is_empty() {
        return Err(EvalError::NoSequences { dir: seq_dir });
    }
    Ok((seq_dir, names))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture() -> tempfile::TempDir {
        let tmp = tempfile::tempdir().unwrap();
        let seqs = tmp.path().join("sequences");
        for (name, content, style) in [
            ("a", "walk", "old"),
            ("b", "walk", "tired"),
            ("c", "run", "old"),
            ("d", "dance", "old"),
            ("e", "walk", "old"),
        ] {
            std::fs::create_dir_all(seqs.join(name)).unwrap();
            let meta = serde_json::json!({"content": content, "style": style});
            std::fs::write(seqs.join(name).join("hmd2.json"), meta.to_string()).unwrap();
        }
        let split = serde_json::json!({"test": ["e", "d", "c", "b", "a"], "val": []});
        std::fs::write(tmp.path().join("split.json"), split.to_string()).unwrap();
        tmp
    }

    #[test]
    fn style_filter_then_limit_spread_over_contents() {
        let tmp = fixture();
        let (dir, all) = select(tmp.path(), None, "test", None, None).unwrap();
        assert_eq!(dir, tmp.path().join("sequences"));
        assert_eq!(all, ["a", "b", "c", "d", "e"]);
        let (_, old) = select(tmp.path(), None, "test", Some("old"), None).unwrap();
        assert_eq!(old, ["a", "c", "d", "e"]);
        // One per content first (dance, run, walk), sorted by name.
        let (_, three) = select(tmp.path(), None, "test", Some("old"), Some(3)).unwrap();
        assert_eq!(three, ["a", "c", "d"]);
    }

    #[test]
    fn labels_categories_and_seats_are_read_tolerantly() {
        let samp = serde_json::json!({"scene": {"kind": "samp", "category": "sofa", "seat_height_m": 0.45},
            "actions": {"Walk": [1.0, 0.6, 0.0, 0.0], "Sit": [0.0, 0.4, 1.0, 1.0]}});
        let a = actions_of(&samp, 8).unwrap();
        assert_eq!(a, ["Walk", "Walk", "Walk", "Walk", "Sit", "Sit", "Sit", "Sit"]);
        assert!(is_sitting(&a[5]) && !is_sitting(&a[0]));
        assert_eq!(category_of("CapSession_1_sofa", "sofa", &samp, Some(&a)), "sit");
        assert_eq!(seat_of(&samp, 0.1).unwrap(), Seat { category: "sofa".into(), surface_z: 0.55 });
        let lie = serde_json::json!({"scene": {"kind": "samp", "category": "sofa"}, "actions": ["Idle", "Liedown"]});
        assert_eq!(category_of("x", "sofa", &lie, actions_of(&lie, 4).as_deref()), "lie");
        // What `hmd2 dataset --samp` writes: the labels inside `scene`, the seat in world z and
        // above the floor.
        let written = serde_json::json!({"scene": {"kind": "samp", "category": "chair", "seat_height_m": 1.3,
            "seat_above_floor_m": 0.46, "actions": {"fps": 30.0, "labels": ["Walk", "Sit", "Sit"]}}});
        assert_eq!(actions_of(&written, 3).unwrap(), ["Walk", "Sit", "Sit"]);
        assert!((seat_of(&written, 0.84).unwrap().surface_z - 1.30).abs() < 1e-6);
        let step = serde_json::json!({"scene": {"kind": "samp", "category": "platform", "actions": null}});
        assert_eq!(category_of("x", "platform", &step, None), "step");
        assert!(seat_of(&step, 0.0).is_none() && actions_of(&step, 10).is_none());
        let bandai = serde_json::json!({"content": "walk-turn-left", "actions": 7});
        assert_eq!(category_of("x", "walk-turn-left", &bandai, None), "locomotion");
        assert_eq!(category_of("x", "dataset-1_dash", &bandai, None), "locomotion");
        assert_eq!(category_of("x", "raise-up-both-hands", &bandai, None), "gestures");
        assert!(actions_of(&bandai, 10).is_none());
    }

    #[test]
    fn bad_selections_are_typed_errors() {
        let tmp = fixture();
        match select(tmp.path(), None, "test", Some("no-such-style"), None) {
            Err(e @ EvalError::NoSuchStyle { .. }) => assert!(e.to_string().contains("no-such-style")),
            other => panic!("{other:?}"),
        }
        assert!(matches!(select(tmp.path(), None, "val", None, None), Err(EvalError::NoSequences { .. })));
        match select(tmp.path(), None, "train", None, None) {
            Err(EvalError::NoSplitList { path, subset }) => {
                assert_eq!((path, subset.as_str()), (tmp.path().join("split.json"), "train"))
            }
            other => panic!("{other:?}"),
        }
        let missing = tmp.path().join("sequences/a");
        assert!(matches!(load_sequence(&missing), Err(EvalError::Sequence { .. })));
    }
}
