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

use std::path::Path;

use anyhow::Context;
use hmd2_core::features::{head_features_into, HEAD_FEATURE_DIM};
use hmd2_core::glam::Quat;
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::rotation::rot6d_from_quat;
use hmd2_core::{Iso3, Sequence, ENGINE_FPS};
use npyz::WriterBuilder;
use rayon::prelude::*;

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

/// Window start frames for a clip of `frames` frames.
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
fn sequence_tensors(dir: &Path, window: usize, stride: usize, head_frame: Quat) -> anyhow::Result<SeqTensors> {
    let seq = Sequence::load(dir)?;
    let (_, T_world_head) = seq.T_world_head_at(ENGINE_FPS)?;
    let body = seq.body.as_ref().with_context(|| format!("{}: no body", dir.display()))?;
    let (rots, _) = hmd2_core::resample::resample_motion(
        &body.local_rotations,
        &body.root_translations,
        body.joints(),
        body.fps,
        ENGINE_FPS,
    )?;
    let j = body.joints();
    let frames = T_world_head.len().min(rots.len() / j);
    let points = seq.points.as_ref().map(|p| p.filtered(ConfidenceFilter::default())).unwrap_or_default();
    let index = hmd2_voxel::SceneIndex::new(&points)?;
    let grids = index.voxelize_batch(&T_world_head[..frames])?;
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
        let canon = head_features_into(&poses, ENGINE_FPS as f32, &mut feats).context("empty window")?;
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

fn write_npy<T: npyz::Serialize + npyz::AutoSerialize + Copy>(
    path: &Path,
    shape: &[u64],
    data: &[T],
) -> anyhow::Result<()> {
    let f =
        std::io::BufWriter::new(std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?);
    let mut w = npyz::WriteOptions::new().default_dtype().shape(shape).writer(f).begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()?;
    Ok(())
}

/// Exports every split listed in `split_path` (see the module docs).
pub fn export(out: &Path, split_path: &Path, window: usize, stride: usize) -> anyhow::Result<()> {
    let split: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(split_path)?)?;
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
        let bar = indicatif::ProgressBar::new(seqs.len() as u64);
        let parts: Vec<anyhow::Result<(SeqTensors, serde_json::Value)>> = seqs
            .par_iter()
            .map(|s| {
                let dir = out.join("sequences").join(s);
                let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("hmd2.json"))?)?;
                let hf = meta["head_frame_xyzw"].as_array().context("head_frame_xyzw")?;
                let hf: Vec<f32> = hf.iter().filter_map(|v| v.as_f64().map(|x| x as f32)).collect();
                let head_frame = Quat::from_xyzw(hf[0], hf[1], hf[2], hf[3]).normalize();
                let r = sequence_tensors(&dir, window, stride, head_frame)
                    .with_context(|| format!("sequence {}", dir.display()));
                bar.inc(1);
                r.map(|t| (t, meta))
            })
            .collect();
        bar.finish_and_clear();
        let parts = parts.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
        let dir = out.join("tensors").join(name);
        std::fs::create_dir_all(&dir)?;
        let j = parts[0].0.skeleton.len();
        let (mut head, mut motion, mut index, mut valid, mut wseq, mut voxels, mut offsets) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut listing = Vec::new();
        let mut first_row = 0i64;
        for (i, (t, meta)) in parts.iter().enumerate() {
            anyhow::ensure!(t.skeleton.len() == j, "{}: {} joints, expected {j}", t.name, t.skeleton.len());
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
        std::fs::write(dir.join("sequences.json"), serde_json::to_string_pretty(&listing)?)?;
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
        std::fs::write(dir.join("skeleton.json"), serde_json::to_string_pretty(&skel_json)?)?;
        println!(
            "tensors/{name}: {} sequences, {w} windows of {window}, {first_row} frames, in {:.1} s",
            parts.len(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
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
