//! Tensor export for training: reads the written sequence folders back with the engine's own
//! readers (so the tensors are what the engine will see) and writes, per split,
//! `<out>/tensors/<split>/`:
//!
//! | file | dtype, shape | what |
//! |---|---|---|
//! | `head_features.npy` | f32 `[W, T, 18]` | hmd2-core head features of each window (canonical frame) |
//! | `motion_6d.npy` | f32 `[W, T, J·6]` | local rotations in 6D; the root's is its orientation in the window's canonical frame |
//! | `frame_index.npy` | i64 `[W, T]` | row of `voxels_u8.npy` for each window frame |
//! | `valid.npy` | u8 `[W, T]` | 0 where the window runs past the clip's end (padded by holding the last frame) |
//! | `window_sequence.npy` | i64 `[W]` | index into `sequences.json` |
//! | `voxels_u8.npy` | u8 `[F, 10, 10, 10]` | hmd2-voxel grids at 60 Hz, quantised: metres = u8 · 0.1 / 255 (≤ 0.2 mm error) |
//! | `bone_offsets.npy` | f32 `[S, J, 3]` | each sequence's bone offsets (m) |
//! | `sequences.json` | | names, labels, first voxel row and frame count per sequence |
//! | `skeleton.json` | | joint names, parents, mean offsets, head_frame, groups |
//!
//! Windows start every `stride` frames; a last window is aligned with the clip's end; clips
//! shorter than a window give one padded window (the last frame held still, `valid = 0`).

use std::path::{Path, PathBuf};

use hmd2_core::features::{head_features_into, HEAD_FEATURE_DIM};
use hmd2_core::glam::Quat;
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::rotation::rot6d_from_quat;
use hmd2_core::{Iso3, Sequence, ENGINE_FPS};
use npyz::WriterBuilder;
use rayon::prelude::*;

use crate::error::{DataError, Result};
use crate::progress::{Progress, Shared};

/// What [`export`] wrote for one split.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorSummary {
    /// `train`, `val` or `test`.
    pub split: String,
    /// The folder written (`<out>/tensors/<split>`).
    pub dir: PathBuf,
    /// Sequences in the split.
    pub sequences: usize,
    /// Training windows (`W`).
    pub windows: usize,
    /// Frames per window (`T`, 60 Hz).
    pub window: usize,
    /// 60 Hz frames over all sequences (`F`, rows of `voxels_u8.npy`).
    pub frames: usize,
    /// Wall-clock time of the split's export (s).
    pub seconds: f64,
}

/// One sequence's tensors before concatenation.
struct SeqTensors {
    name: String,
    frames: usize,
    voxels_u8: Vec<u8>,
    head: Vec<f32>,
    motion: Vec<f32>,
    local_index: Vec<i64>,
    valid: Vec<u8>,
    windows: usize,
    offsets: Vec<f32>,
    skeleton: hmd2_core::Skeleton,
}

/// Window start frames for a clip of `frames` frames: every `stride` frames (at least 1), plus
/// one aligned with the clip's end; a clip no longer than a window gives the single start 0.
///
/// ```
/// assert_eq!(hmd2_data::tensors::window_starts(200, 120, 30), vec![0, 30, 60, 80]);
/// ```
pub fn window_starts(frames: usize, window: usize, stride: usize) -> Vec<usize> {
    if frames <= window {
        return vec![0];
    }
    let mut s: Vec<usize> = (0..=frames - window).step_by(stride.max(1)).collect();
    if s.last().copied() != Some(frames - window) {
        s.push(frames - window);
    }
    s
}

#[allow(non_snake_case)]
fn sequence_tensors(dir: &Path, window: usize, stride: usize, head_frame: Quat) -> Result<SeqTensors> {
    let core = DataError::core;
    let seq = Sequence::load(dir).map_err(core(dir))?;
    let (_, T_world_head) = seq.T_world_head_at(ENGINE_FPS).map_err(core(dir))?;
    let body = seq.body.as_ref().ok_or_else(|| DataError::Content { path: dir.into(), detail: "no body".into() })?;
    let (rots, _) = hmd2_core::resample::resample_motion(
        &body.local_rotations,
        &body.root_translations,
        body.joints(),
        body.fps,
        ENGINE_FPS,
    )
    .map_err(core(dir))?;
    let j = body.joints();
    let frames = T_world_head.len().min(rots.len() / j);
    if frames == 0 {
        return Err(DataError::Content { path: dir.into(), detail: "no frames".into() });
    }
    let points = seq.points.as_ref().map(|p| p.filtered(ConfidenceFilter::default())).unwrap_or_default();
    let voxel = |source| DataError::Voxel { path: dir.into(), source };
    let index = hmd2_voxel::SceneIndex::new(&points).map_err(voxel)?;
    let grids = index.voxelize_batch(&T_world_head[..frames]).map_err(voxel)?;
    let voxels_u8: Vec<u8> =
        grids.iter().map(|&v| (v / hmd2_voxel::TRUNCATION_M * 255.0).round().clamp(0.0, 255.0) as u8).collect();

    let starts = window_starts(frames, window, stride);
    let mut head = Vec::with_capacity(starts.len() * window * HEAD_FEATURE_DIM);
    let mut motion = Vec::with_capacity(starts.len() * window * j * 6);
    let mut local_index = Vec::with_capacity(starts.len() * window);
    let mut valid = Vec::with_capacity(starts.len() * window);
    let mut poses: Vec<Iso3> = Vec::with_capacity(window);
    let mut feats = Vec::new();
    for &s in &starts {
        poses.clear();
        for t in 0..window {
            let src = (s + t).min(frames - 1);
            poses.push(T_world_head[src]);
            local_index.push(src as i64);
            valid.push(u8::from(s + t < frames));
        }
        let canon = head_features_into(&poses, ENGINE_FPS as f32, &mut feats)
            .ok_or_else(|| DataError::Content { path: dir.into(), detail: "empty window".into() })?;
        head.extend_from_slice(&feats);
        let r_canon_world = Quat::from_rotation_z(-canon.yaw);
        for t in 0..window {
            let src = (s + t).min(frames - 1);
            for k in 0..j {
                let mut q = rots[src * j + k];
                if k == 0 {
                    q = r_canon_world * q;
                }
                motion.extend_from_slice(&rot6d_from_quat(q));
            }
        }
    }
    let mut skeleton = body.skeleton.clone();
    skeleton.head_frame = head_frame;
    Ok(SeqTensors {
        name: seq.name.clone(),
        frames,
        voxels_u8,
        head,
        motion,
        local_index,
        valid,
        windows: starts.len(),
        offsets: body.offsets.iter().flat_map(|o| o.to_array()).collect(),
        skeleton,
    })
}

fn write_npy<T: npyz::Serialize + npyz::AutoSerialize + Copy>(path: &Path, shape: &[u64], data: &[T]) -> Result<()> {
    let io = DataError::io;
    let f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io(path))?);
    let mut w = npyz::WriteOptions::new().default_dtype().shape(shape).writer(f).begin_nd().map_err(io(path))?;
    w.extend(data.iter().copied()).map_err(io(path))?;
    w.finish().map_err(io(path))?;
    Ok(())
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(DataError::json(path))?;
    std::fs::write(path, text).map_err(DataError::io(path))
}

/// Reads and parses a JSON file.
pub(crate) fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
    serde_json::from_str(&text).map_err(DataError::json(path))
}

/// `head_frame_xyzw` of a sequence's `hmd2.json`.
fn head_frame_of(meta: &serde_json::Value, path: &Path) -> Result<Quat> {
    let hf: Vec<f32> = meta["head_frame_xyzw"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_f64().map(|x| x as f32)).collect())
        .unwrap_or_default();
    let [x, y, z, w] = hf[..] else {
        return Err(DataError::Field { path: path.into(), detail: "`head_frame_xyzw` is not 4 numbers".into() });
    };
    Ok(Quat::from_xyzw(x, y, z, w).normalize())
}

/// Exports every split listed in `split_path` from the sequence folders under `out/sequences`
/// into `out/tensors/<split>/` (see the module docs); splits without sequences are skipped.
/// Reports one `tensors/<split>` stage per split to `progress` and one line per split written.
pub fn export(
    out: &Path,
    split_path: &Path,
    window: usize,
    stride: usize,
    progress: &mut dyn Progress,
) -> Result<Vec<TensorSummary>> {
    if window == 0 {
        return Err(DataError::InvalidOption {
            option: "window (--window)",
            detail: "must be at least 1 frame".into(),
        });
    }
    let split = read_json(split_path)?;
    let mut summaries = Vec::new();
    for name in ["train", "val", "test"] {
        let seqs: Vec<String> = split
            .get(name)
            .and_then(|v| v.as_array())
            .map(|a| a.iter().filter_map(|s| s.as_str().map(String::from)).collect())
            .unwrap_or_default();
        if seqs.is_empty() {
            continue;
        }
        let t0 = std::time::Instant::now();
        progress.begin(&format!("tensors/{name}"), seqs.len());
        let shared = Shared::new(progress);
        let parts: Vec<Result<(SeqTensors, serde_json::Value)>> = seqs
            .par_iter()
            .map(|s| {
                let dir = out.join("sequences").join(s);
                let meta_path = dir.join("hmd2.json");
                let r = read_json(&meta_path).and_then(|meta| {
                    let head_frame = head_frame_of(&meta, &meta_path)?;
                    sequence_tensors(&dir, window, stride, head_frame).map(|t| (t, meta))
                });
                shared.advance();
                r
            })
            .collect();
        progress.finish();
        let parts = parts.into_iter().collect::<Result<Vec<_>>>()?;
        let dir = out.join("tensors").join(name);
        std::fs::create_dir_all(&dir).map_err(DataError::io(&dir))?;
        let j = parts[0].0.skeleton.len();
        let (mut head, mut motion, mut index, mut valid, mut wseq, mut voxels, mut offsets) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut listing = Vec::new();
        let mut first_row = 0i64;
        for (i, (t, meta)) in parts.iter().enumerate() {
            if t.skeleton.len() != j {
                return Err(DataError::SkeletonMismatch {
                    sequence: t.name.clone(),
                    joints: t.skeleton.len(),
                    expected: j,
                });
            }
            head.extend_from_slice(&t.head);
            motion.extend_from_slice(&t.motion);
            index.extend(t.local_index.iter().map(|&k| k + first_row));
            valid.extend_from_slice(&t.valid);
            wseq.extend(std::iter::repeat_n(i as i64, t.windows));
            voxels.extend_from_slice(&t.voxels_u8);
            offsets.extend_from_slice(&t.offsets);
            listing.push(serde_json::json!({
                "name": t.name, "content": meta["content"], "style": meta["style"],
                "first_voxel_row": first_row, "frames": t.frames, "windows": t.windows,
            }));
            first_row += t.frames as i64;
        }
        let w = wseq.len() as u64;
        let (t, f) = (window as u64, first_row as u64);
        write_npy(&dir.join("head_features.npy"), &[w, t, HEAD_FEATURE_DIM as u64], &head)?;
        write_npy(&dir.join("motion_6d.npy"), &[w, t, j as u64 * 6], &motion)?;
        write_npy(&dir.join("frame_index.npy"), &[w, t], &index)?;
        write_npy(&dir.join("valid.npy"), &[w, t], &valid)?;
        write_npy(&dir.join("window_sequence.npy"), &[w], &wseq)?;
        write_npy(&dir.join("voxels_u8.npy"), &[f, 10, 10, 10], &voxels)?;
        write_npy(&dir.join("bone_offsets.npy"), &[parts.len() as u64, j as u64, 3], &offsets)?;
        write_json(&dir.join("sequences.json"), &listing)?;
        let skel = &parts[0].0.skeleton;
        let mean_offsets: Vec<[f32; 3]> = (0..j)
            .map(|k| {
                let s: hmd2_core::glam::Vec3 =
                    parts.iter().map(|(p, _)| hmd2_core::glam::Vec3::from_slice(&p.offsets[k * 3..k * 3 + 3])).sum();
                (s / parts.len() as f32).to_array()
            })
            .collect();
        let skel_json = serde_json::json!({
            "name": skel.name,
            "names": skel.joints.iter().map(|x| x.name.clone()).collect::<Vec<_>>(),
            "parents": skel.joints.iter().map(|x| x.parent.map_or(-1, |p| p as i64)).collect::<Vec<_>>(),
            "mean_offsets": mean_offsets,
            "head_frame_xyzw": hmd2_core::rotation::quat_to_xyzw(skel.head_frame),
            "groups": skel.groups,
        });
        write_json(&dir.join("skeleton.json"), &skel_json)?;
        let seconds = t0.elapsed().as_secs_f64();
        progress.info(&format!(
            "tensors/{name}: {} sequences, {w} windows of {window}, {first_row} frames, in {seconds:.1} s",
            parts.len(),
        ));
        summaries.push(TensorSummary {
            split: name.to_string(),
            dir,
            sequences: parts.len(),
            windows: w as usize,
            window,
            frames: first_row as usize,
            seconds,
        });
    }
    Ok(summaries)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_starts_cover_the_clip() {
        assert_eq!(window_starts(50, 120, 30), vec![0]);
        assert_eq!(window_starts(120, 120, 30), vec![0]);
        assert_eq!(window_starts(200, 120, 30), vec![0, 30, 60, 80]);
        assert_eq!(window_starts(180, 120, 30), vec![0, 30, 60]);
    }
}
