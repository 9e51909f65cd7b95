//! hmd2's own motion `.npz` (what `hmd2 infer --out X.npz` writes): K samples of one motion, with
//! global joint positions and rotations for analysis in NumPy, and local rotations, root
//! translation, parents and offsets to rebuild the [`Motion`]s exactly.
//!
//! Arrays (float32 unless said): `global_positions` `[K, N, J, 3]` m, Z-up world;
//! `global_rotations_xyzw` `[K, N, J, 4]`; `local_rotations_xyzw` `[K, N, J, 4]` (the root's is its
//! world orientation); `root_translation` `[K, N, 3]` m (root position minus its offset);
//! `parents` `[J]` int64 (−1 for the root); `offsets` `[J, 3]` m; `times_s` `[N]` float64; `fps`
//! `[1]` float64. Joint names live in the JSON side file `X.json` (`joint_names`, `skeleton`, `arrays`
//! and the caller's run metadata), written by [`write_motions_npz`] and read back by
//! [`read_motions_npz`].

use std::io::{BufReader, Write};
use std::path::Path;

use glam::{Quat, Vec3};
use npyz::npz::{NpzArchive, NpzWriter};
use npyz::WriterBuilder;

use super::nymeria::{field, require, scalar};
use super::output::atomic;
use crate::error::{Error, ErrorKind, Location, Result};
use crate::motion::Motion;
use crate::skeleton::{Joint, Skeleton};
use crate::transform::Iso3;

/// Writes `motions` (K ≥ 1 samples on one skeleton, same length) to `path`, and the side file
/// `path.json`: `meta` (an object, e.g. the run's settings) plus `joint_names`, `skeleton`, `arrays`.
pub fn write_motions_npz(path: &Path, motions: &[Motion], meta: serde_json::Value) -> Result<()> {
    let m0 = motions.first().ok_or_else(|| Error::invalid("motion npz", ErrorKind::Empty, "no motions to write"))?;
    if let Some(k) = motions.iter().position(|m| m.frames() != m0.frames() || m.joints() != m0.joints()) {
        return Err(Error::invalid("motion npz", ErrorKind::Shape, format!("sample {k} differs in frames or joints")));
    }
    let k = motions.len() as u64;
    let (n, j) = (m0.frames() as u64, m0.joints() as u64);
    let mut pos = Vec::with_capacity((k * n * j * 3) as usize);
    let mut grot = Vec::with_capacity((k * n * j * 4) as usize);
    let mut lrot = Vec::with_capacity((k * n * j * 4) as usize);
    let mut root = Vec::with_capacity((k * n * 3) as usize);
    for m in motions {
        let g: Vec<Iso3> = m.global_transforms();
        for x in &g {
            pos.extend_from_slice(&x.translation.to_array());
            grot.extend_from_slice(&x.rotation.to_array());
        }
        for q in &m.local_rotations {
            lrot.extend_from_slice(&q.to_array());
        }
        for t in &m.root_translations {
            root.extend_from_slice(&t.to_array());
        }
    }
    let parents: Vec<i64> = m0.skeleton.joints.iter().map(|x| x.parent.map_or(-1, |p| p as i64)).collect();
    let offsets: Vec<f32> = m0.offsets.iter().flat_map(|o| o.to_array()).collect();
    let times: Vec<f64> = (0..n).map(|i| i as f64 / m0.fps).collect();
    // Written through a temporary file and renamed (docs/design.md §8): a failed write never leaves
    // a partial .npz or destroys the previous one.
    atomic(path, |file| {
        let mut npz = NpzWriter::new(file);
        let mut f32s = |name: &str, shape: &[u64], v: &[f32]| -> std::io::Result<()> {
            let mut w = npz.array(name, Default::default())?.default_dtype().shape(shape).begin_nd()?;
            w.extend(v.iter().copied())?;
            w.finish()
        };
        f32s("global_positions", &[k, n, j, 3], &pos)?;
        f32s("global_rotations_xyzw", &[k, n, j, 4], &grot)?;
        f32s("local_rotations_xyzw", &[k, n, j, 4], &lrot)?;
        f32s("root_translation", &[k, n, 3], &root)?;
        f32s("offsets", &[j, 3], &offsets)?;
        let mut w = npz.array("parents", Default::default())?.default_dtype().shape(&[j]).begin_nd()?;
        w.extend(parents.iter().copied())?;
        w.finish()?;
        let mut w = npz.array("times_s", Default::default())?.default_dtype().shape(&[n]).begin_nd()?;
        w.extend(times.iter().copied())?;
        w.finish()?;
        let mut w = npz.array("fps", Default::default())?.default_dtype().shape(&[1]).begin_nd()?;
        w.extend([m0.fps])?;
        w.finish()?;
        // Finish the archive here, so its errors are reported (a drop would only log them).
        npz.zip_writer().finish().map_err(std::io::Error::other)?;
        Ok(())
    })?;
    let mut meta = if meta.is_object() { meta } else { serde_json::json!({}) };
    meta["joint_names"] = m0.skeleton.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>().into();
    meta["skeleton"] = m0.skeleton.name.clone().into();
    meta["arrays"] = serde_json::json!({
        "global_positions": "[K, N, J, 3] m, Z-up world",
        "global_rotations_xyzw": "[K, N, J, 4] joint orientation in the world, quaternion x,y,z,w",
        "local_rotations_xyzw": "[K, N, J, 4] local rotations (root: world orientation)",
        "root_translation": "[K, N, 3] m (root joint position minus its offset)",
        "parents": "[J] (-1 for the root)", "offsets": "[J, 3] m, bone vectors in the parent frame",
        "times_s": "[N] s from the first trajectory sample", "fps": "[1]"
    });
    let side = path.with_extension("json");
    let text = serde_json::to_string_pretty(&meta)
        .map_err(|e| Error::invalid("motion npz", ErrorKind::Syntax, e.to_string()))?;
    atomic(&side, |w| w.write_all(text.as_bytes()))
}

/// Reads the K motions of a file written by [`write_motions_npz`]. Joint names come from the side
/// file `<path>.json` when present (`joint_names`, `skeleton`), else `joint0`, `joint1`, ….
pub fn read_motions_npz(path: &Path) -> Result<Vec<Motion>> {
    let file = crate::io::open_regular_file(path)?;
    let mut archive = NpzArchive::new(BufReader::with_capacity(1 << 16, file))
        .map_err(|e| Error::data(path, Location::Whole, ErrorKind::Syntax, format!("not an npz (zip) archive: {e}")))?;
    let parents = require(&mut archive, path, "parents")?;
    let offsets = require(&mut archive, path, "offsets")?;
    let lrot = require(&mut archive, path, "local_rotations_xyzw")?;
    let root = require(&mut archive, path, "root_translation")?;
    let fps = scalar(path, "fps", &require(&mut archive, path, "fps")?)?;
    let j = parents.data.len();
    let [k, n, jj, 4] = lrot.shape[..] else {
        return Err(Error::data(
            path,
            field("local_rotations_xyzw"),
            ErrorKind::Shape,
            format!("shape {:?}, expected [K, N, J, 4]", lrot.shape),
        ));
    };
    let (k, n) = (k as usize, n as usize);
    let lim = crate::io::limits::limits();
    let at = || field("local_rotations_xyzw");
    crate::io::limits::check(path, at(), "the number of joints", j, "max_joints", lim.max_joints)?;
    crate::io::limits::check(path, at(), "the number of frames", n, "max_frames", lim.max_frames)?;
    crate::io::limits::check(path, at(), "the number of motions", k, "max_samples", lim.max_samples)?;
    if jj as usize != j || offsets.shape != [j as u64, 3] || root.shape != [k as u64, n as u64, 3] {
        return Err(Error::data(
            path,
            field("root_translation"),
            ErrorKind::Shape,
            format!(
                "parents [{j}], offsets {:?}, local rotations {:?} and root translation {:?} disagree",
                offsets.shape, lrot.shape, root.shape
            ),
        ));
    }
    let meta: Option<serde_json::Value> =
        std::fs::read_to_string(path.with_extension("json")).ok().and_then(|s| serde_json::from_str(&s).ok());
    let names: Vec<String> = match meta.as_ref().and_then(|m| m["joint_names"].as_array()) {
        Some(a) if a.len() == j => a.iter().map(|v| v.as_str().unwrap_or("joint").to_string()).collect(),
        _ => (0..j).map(|i| format!("joint{i}")).collect(),
    };
    let skeleton_name = meta.as_ref().and_then(|m| m["skeleton"].as_str()).unwrap_or("motion").to_string();
    let mut joints = Vec::with_capacity(j);
    for (i, (&p, name)) in parents.data.iter().zip(names).enumerate() {
        let parent = if p < 0.0 {
            None
        } else if (p as usize) < i {
            Some(p as usize)
        } else {
            return Err(Error::data(path, field("parents"), ErrorKind::Shape, format!("joint {i} has parent {p}")));
        };
        let o = &offsets.data[i * 3..i * 3 + 3];
        joints.push(Joint { name, parent, offset: Vec3::new(o[0] as f32, o[1] as f32, o[2] as f32) });
    }
    let skeleton = Skeleton::new(skeleton_name, joints, Quat::IDENTITY).map_err(|e| rebase(path, e))?;
    let offsets = skeleton.rest_offsets();
    (0..k)
        .map(|s| {
            let q = &lrot.data[s * n * j * 4..(s + 1) * n * j * 4];
            let t = &root.data[s * n * 3..(s + 1) * n * 3];
            let rotations =
                q.chunks_exact(4).map(|c| Quat::from_xyzw(c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32));
            let translations = t.chunks_exact(3).map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
            Motion::new(skeleton.clone(), offsets.clone(), fps, rotations.collect(), translations.collect())
                .map_err(|e| rebase(path, e))
        })
        .collect()
}

/// An in-memory validation error as a data error of `path`.
fn rebase(path: &Path, e: Error) -> Error {
    match e {
        Error::Invalid { kind, detail, what } => Error::data(path, Location::Whole, kind, format!("{what}: {detail}")),
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::bvh::{read_bvh_motion, BvhOptions};

    fn clip() -> Option<Motion> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bandai-namco/dataset-2/data");
        let p = dir.join("dataset-2_walk_normal_001.bvh.gz");
        p.is_file().then(|| read_bvh_motion(&p, &BvhOptions::default()).expect("clip"))
    }

    #[test]
    fn round_trip_keeps_positions() {
        let Some(m) = clip() else { return eprintln!("no shared data: skipped") };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.npz");
        let mut m2 = m.clone();
        m2.root_translations.iter_mut().for_each(|t| t.x += 1.0);
        write_motions_npz(&p, &[m.clone(), m2], serde_json::json!({"model": "test"})).unwrap();
        let back = read_motions_npz(&p).unwrap();
        assert_eq!(back.len(), 2);
        let (a, b) = (m.global_positions(), back[0].global_positions());
        assert_eq!(a.len(), b.len());
        assert!(a.iter().zip(&b).all(|(x, y)| x.distance(*y) < 1e-5));
        let c = back[1].global_positions();
        assert!((c[0].x - a[0].x - 1.0).abs() < 1e-5);
    }

    #[test]
    fn truncated_and_inconsistent_files_are_typed_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.npz");
        std::fs::write(&p, b"PK\x03\x04 not really").unwrap();
        assert!(matches!(read_motions_npz(&p), Err(Error::Data { kind: ErrorKind::Syntax, .. })));
        // A valid archive that lacks the motion arrays.
        let mut w = NpzWriter::create(&p).unwrap();
        let mut a = w.array("parents", Default::default()).unwrap().default_dtype().shape(&[1]).begin_nd().unwrap();
        a.extend([-1i64]).unwrap();
        a.finish().unwrap();
        drop(w);
        let e = read_motions_npz(&p).unwrap_err();
        assert!(matches!(e, Error::Data { kind: ErrorKind::Missing, .. }), "{e}");
        assert!(e.to_string().contains("offsets"), "{e}");
    }
}
