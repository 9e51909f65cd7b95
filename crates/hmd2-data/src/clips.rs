//! Finding the mocap clips and their labels, and reading them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hmd2_core::glam::{Quat, Vec4};
use hmd2_core::Motion;

use crate::error::{DataError, Result};

/// A clip found on disk with its labels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Clip {
    /// The file name without `.bvh` / `.bvh.gz` (the sequence's name).
    pub name: String,
    /// The BVH file.
    pub path: PathBuf,
    /// Content (activity) label, e.g. `dataset-2_walk`; `unknown` without a label file.
    pub content: String,
    /// Style label, e.g. `dataset-2_normal`; `unknown` without a label file.
    pub style: String,
}

fn read_labels(path: &Path) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
    Ok(text.lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect())
}

/// Finds `*.bvh[.gz]` clips under `root` (recursively) with their labels, sorted by name.
///
/// A clip's labels come from a sibling `<clip>.json` holding `{"content": i, "style": j}`,
/// indices into the label lists `../cfg/content_label.txt` and `../cfg/style_label.txt` (the
/// Bandai-Namco layout); a clip without a label file is labelled `unknown`.
pub fn find_clips(root: &Path) -> Result<Vec<Clip>> {
    let mut stack = vec![root.to_path_buf()];
    let mut clips = Vec::new();
    let mut label_cache: BTreeMap<PathBuf, (Vec<String>, Vec<String>)> = BTreeMap::new();
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(DataError::io(&dir))?;
        for e in entries {
            let p = e.map_err(DataError::io(&dir))?.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let file = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let Some(name) = file.strip_suffix(".bvh.gz").or_else(|| file.strip_suffix(".bvh")) else { continue };
            let label_path = dir.join(format!("{name}.json"));
            let (content, style) = if label_path.is_file() {
                let cfg = dir.parent().map(|d| d.join("cfg")).unwrap_or_default();
                if !label_cache.contains_key(&cfg) {
                    // Missing label lists make every index below out of range, which is reported there.
                    let c = read_labels(&cfg.join("content_label.txt")).unwrap_or_default();
                    let s = read_labels(&cfg.join("style_label.txt")).unwrap_or_default();
                    label_cache.insert(cfg.clone(), (c, s));
                }
                let (cl, sl) = &label_cache[&cfg];
                let text = std::fs::read_to_string(&label_path).map_err(DataError::io(&label_path))?;
                let v: serde_json::Value = serde_json::from_str(&text).map_err(DataError::json(&label_path))?;
                let idx = |k: &str, list: &[String]| -> Result<String> {
                    let field = |detail: String| DataError::Field { path: label_path.clone(), detail };
                    let i = v.get(k).and_then(|x| x.as_u64()).ok_or_else(|| field(format!("no `{k}`")))?;
                    list.get(i as usize)
                        .cloned()
                        .ok_or_else(|| field(format!("`{k}` {i} is not in the cfg label list")))
                };
                (idx("content", cl)?, idx("style", sl)?)
            } else {
                ("unknown".into(), "unknown".into())
            };
            clips.push(Clip { name: name.to_string(), path: p, content, style });
        }
    }
    clips.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(clips)
}

/// Takes `n` clips round-robin over styles (sorted), so a small build still has every split.
pub fn spread(clips: Vec<Clip>, n: usize) -> Vec<Clip> {
    let mut by_style: BTreeMap<String, Vec<Clip>> = BTreeMap::new();
    for c in clips {
        by_style.entry(c.style.clone()).or_default().push(c);
    }
    let mut out = Vec::new();
    let mut round = 0;
    while out.len() < n {
        let before = out.len();
        for v in by_style.values() {
            if out.len() < n {
                if let Some(c) = v.get(round) {
                    out.push(c.clone());
                }
            }
        }
        if out.len() == before {
            break;
        }
        round += 1;
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// Reads a clip as a motion whose root is the body's pelvis (a never-rotating placeholder root
/// such as Bandai-Namco's `joint_Root` is dropped: [`Motion::drop_static_root`]).
pub fn load_clip(path: &Path) -> Result<Motion> {
    let core = DataError::core;
    let m =
        hmd2_core::io::bvh::read_bvh_motion(path, &hmd2_core::io::bvh::BvhOptions::default()).map_err(core(path))?;
    Ok(m.drop_static_root().map_err(core(path))?.unwrap_or(m))
}

/// The first reference clip (content `walk`, style `normal`; else the first clip): the
/// training skeleton that other sources are retargeted onto is its skeleton.
pub fn reference_clip(clips: &[Clip]) -> Result<&Clip> {
    clips
        .iter()
        .find(|c| c.content.ends_with("_walk") && c.style.ends_with("_normal"))
        .or_else(|| clips.first())
        .ok_or_else(|| DataError::NoClips { root: PathBuf::from("(no clips)") })
}

/// The head frame of the training skeleton, estimated on the reference clips (content `walk`,
/// style `normal`; the first 8 clips if none): the sign-aligned mean of the per-clip estimates.
pub fn reference_head_frame(clips: &[Clip]) -> Result<Quat> {
    let mut refs: Vec<&Clip> =
        clips.iter().filter(|c| c.content.ends_with("_walk") && c.style.ends_with("_normal")).collect();
    if refs.is_empty() {
        refs = clips.iter().take(8).collect();
    }
    let mut sum = Vec4::ZERO;
    let mut first: Option<Quat> = None;
    for c in refs {
        let m = load_clip(&c.path)?;
        let mut q = m.estimate_head_frame().map_err(DataError::core(&c.path))?;
        if q.dot(*first.get_or_insert(q)) < 0.0 {
            q = -q;
        }
        sum += Vec4::from(q);
    }
    Ok(Quat::from_vec4(sum.normalize()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(name: &str, style: &str) -> Clip {
        Clip { name: name.into(), path: PathBuf::from(name), content: "c".into(), style: style.into() }
    }

    #[test]
    fn spread_takes_clips_round_robin_over_styles() {
        let clips = vec![clip("a1", "a"), clip("a2", "a"), clip("a3", "a"), clip("b1", "b"), clip("c1", "c")];
        let names = |v: Vec<Clip>| v.into_iter().map(|c| c.name).collect::<Vec<_>>();
        assert_eq!(names(spread(clips.clone(), 3)), ["a1", "b1", "c1"]);
        assert_eq!(names(spread(clips.clone(), 4)), ["a1", "a2", "b1", "c1"]);
        assert_eq!(names(spread(clips, 99)).len(), 5);
    }

    #[test]
    fn a_label_index_outside_the_list_names_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("set/data");
        std::fs::create_dir_all(&data).unwrap();
        std::fs::create_dir_all(tmp.path().join("set/cfg")).unwrap();
        std::fs::write(tmp.path().join("set/cfg/content_label.txt"), "walk\n").unwrap();
        std::fs::write(tmp.path().join("set/cfg/style_label.txt"), "normal\n").unwrap();
        std::fs::write(data.join("x.bvh"), "").unwrap();
        std::fs::write(data.join("x.json"), r#"{"content": 0, "style": 3}"#).unwrap();
        match find_clips(tmp.path()) {
            Err(DataError::Field { path, detail }) => {
                assert_eq!(path, data.join("x.json"));
                assert!(detail.contains("`style` 3"), "{detail}");
            }
            other => panic!("expected a Field error, got {other:?}"),
        }
        std::fs::write(data.join("x.json"), r#"{"content": 0, "style": 0}"#).unwrap();
        let clips = find_clips(tmp.path()).unwrap();
        assert_eq!((clips[0].content.as_str(), clips[0].style.as_str()), ("walk", "normal"));
        std::fs::write(data.join("x.json"), "{").unwrap();
        assert!(matches!(find_clips(tmp.path()), Err(DataError::Json { .. })));
    }
}
