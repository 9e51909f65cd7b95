//! Every Bandai-Namco clip (docs/design.md §4: 3,076 of them) must parse and convert.
//!
//! Also checks the dataset's documented layout on every clip: 22 joints, 6 channels each, 30 fps,
//! and that the translation channels of every joint below `Hips` repeat its `OFFSET` (so reading
//! bone offsets from `OFFSET` loses nothing), while `Hips` itself carries the body's translation
//! under the static dummy `joint_Root` and is folded into the root translation.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hmd2_core::io::bvh::{read_bvh, BvhOptions};

const EXPECTED_CLIPS: usize = 3076;

fn clips(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for set in ["dataset-1", "dataset-2"] {
        let dir = root.join(set).join("data");
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if p.to_string_lossy().ends_with(".bvh.gz") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[derive(Default)]
struct Tally {
    clips: usize,
    frames: usize,
    failures: Vec<String>,
    /// Largest |translation channel − OFFSET| of any joint below Hips, cm.
    child_translation_deviation: f32,
}

fn check(path: &Path, t: &mut Tally) -> Result<(), String> {
    let file = read_bvh(path).map_err(|e| e.to_string())?;
    if file.joints.len() != 22 {
        return Err(format!("{} joints", file.joints.len()));
    }
    if file.joints.iter().any(|j| j.channels.len() != 6) {
        return Err("a joint without 6 channels".into());
    }
    if file.fps() != 30.0 {
        return Err(format!("fps {}", file.fps()));
    }
    let hips = file.joint_index("Hips").ok_or("no Hips")?;
    for j in 0..file.joints.len() {
        if j != hips && j != 0 {
            t.child_translation_deviation = t.child_translation_deviation.max(file.translation_deviation(j));
        }
    }
    let motion = file.to_motion(&BvhOptions::default()).map_err(|e| e.to_string())?;
    if motion.frames() != file.frames() || motion.frames() == 0 {
        return Err(format!("{} motion frames for {} file frames", motion.frames(), file.frames()));
    }
    if motion.skeleton.groups.pelvis != hips {
        return Err(format!("pelvis is joint {}", motion.skeleton.groups.pelvis));
    }
    t.frames += motion.frames();
    Ok(())
}

#[test]
fn every_bandai_namco_clip_parses() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bandai-namco");
    if !root.is_dir() {
        eprintln!("skipping: {} is absent", root.display());
        return;
    }
    let all = clips(&root);
    let start = Instant::now();
    let halves: Vec<&[PathBuf]> = all.chunks(all.len().div_ceil(2).max(1)).collect();
    let tallies: Vec<Tally> = std::thread::scope(|s| {
        let handles: Vec<_> = halves
            .iter()
            .map(|part| {
                s.spawn(move || {
                    let mut t = Tally::default();
                    for p in part.iter() {
                        t.clips += 1;
                        if let Err(e) = check(p, &mut t) {
                            t.failures.push(format!("{}: {e}", p.display()));
                        }
                    }
                    t
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("worker thread")).collect()
    });
    let clips: usize = tallies.iter().map(|t| t.clips).sum();
    let frames: usize = tallies.iter().map(|t| t.frames).sum();
    let failures: Vec<&String> = tallies.iter().flat_map(|t| &t.failures).collect();
    let deviation = tallies.iter().map(|t| t.child_translation_deviation).fold(0.0, f32::max);
    eprintln!(
        "{clips} clips, {frames} frames, {} failures, max child translation − OFFSET {deviation:.2e} cm, {:.1} s",
        failures.len(),
        start.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{} clips failed, first: {:?}", failures.len(), &failures[..failures.len().min(5)]);
    assert_eq!(clips, EXPECTED_CLIPS);
    // docs/design.md §4: 416,845 frames at 30 fps.
    assert_eq!(frames, 416_845);
    assert!(deviation < 1e-4, "child translation channels differ from OFFSET by {deviation} cm");
}
