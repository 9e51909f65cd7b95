//! The body readers and writers on the real files in `../shared/data` (skipped when absent):
//! Bandai-Namco BVH (conversion checked against an independent FK in file conventions, BVH and
//! glTF round trips within 1 mm), MVN's own BVH export against the MVNX of the same take.

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec3};
use hmd2_core::io::bvh::{
    bvh_from_motion_with_layout, read_bvh, read_bvh_motion, write_bvh, write_bvh_file, BvhFile, BvhOptions,
    BvhWriteOptions,
};
use hmd2_core::io::gltf::{motion_to_glb, GltfOptions, Y_UP_NODE};
use hmd2_core::Motion;

fn shared(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

const CLIP: &str = "bandai-namco/dataset-2/data/dataset-2_walk-turn-left_masculine_030.bvh.gz";

/// Reference FK in the file's own conventions (f64, explicit axis matrices, position channels
/// replacing OFFSET), converted to hmd2 (`(x, y, z) cm → (x, −z, y) m`).
fn reference_positions(file: &BvhFile, f: usize) -> Vec<Vec3> {
    // The file's own FK (cm, Y up), then to hmd2's metres and Z up.
    file.file_positions(f).iter().map(|p| Vec3::new(p.x as f32, -p.z as f32, p.y as f32) * 0.01).collect()
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (*x - *y).length()).fold(0.0, f32::max)
}

#[test]
fn bandai_conversion_matches_the_file() {
    let Some(path) = shared(CLIP) else { return };
    let file = read_bvh(&path).unwrap();
    let m = file.to_motion(&BvhOptions::default()).unwrap();
    assert_eq!(m.joints(), 22);
    assert_eq!(m.fps, 30.0);
    assert_eq!(m.skeleton.joints[m.skeleton.groups.head].name, "Head");
    assert_eq!(m.skeleton.joints[m.skeleton.groups.pelvis].name, "Hips");
    // Every joint below Hips repeats its OFFSET in its translation channels.
    let hips = file.joint_index("Hips").unwrap();
    for j in 1..file.joints.len() {
        if j != hips {
            assert!(file.translation_deviation(j) < 1e-4, "{}", file.joints[j].name);
        }
    }
    // Hips is folded into the root translation: it moves metres while joint_Root stays put.
    assert!(file.translation_deviation(hips) > 100.0);
    let g = m.global_positions();
    let n = m.joints();
    let mut worst = 0.0f32;
    for f in 0..m.frames() {
        let r = reference_positions(&file, f);
        // joint_Root (index 0) is the dummy that moves with Hips (see the bvh module docs).
        worst = worst.max(max_distance(&g[f * n + 1..(f + 1) * n], &r[1..]));
    }
    assert!(worst < 1e-4, "hmd2 FK differs from the file's by {worst} m");
    // Standing upright in Z: the head is ~1.5 m above the toes.
    let head = g[m.skeleton.groups.head];
    let toe = g[file.joint_index("Toes_L").unwrap()];
    assert!(head.z - toe.z > 1.3, "{head} {toe}");
}

#[test]
fn bandai_bvh_round_trip_within_1mm() {
    let Some(path) = shared(CLIP) else { return };
    let d = tempfile::tempdir().unwrap();
    let original = read_bvh(&path).unwrap();
    let m = original.to_motion(&BvhOptions::default()).unwrap();
    let expect = m.global_positions();

    // Default layout.
    let out = d.path().join("walk.bvh");
    write_bvh(&out, &m, &BvhWriteOptions::default()).unwrap();
    let back = read_bvh_motion(&out, &BvhOptions::default()).unwrap();
    assert_eq!(back.frames(), m.frames());
    assert_eq!(back.fps, 30.0);
    let worst = max_distance(&back.global_positions(), &expect);
    assert!(worst < 1e-3, "default layout: {worst} m");

    // Bandai's own layout (6 channels everywhere), gzipped.
    let same = bvh_from_motion_with_layout(&m, &original, &BvhWriteOptions::default()).unwrap();
    assert!(same.joints.iter().all(|j| j.channels.len() == 6));
    let out = d.path().join("walk_layout.bvh.gz");
    write_bvh_file(&out, &same).unwrap();
    let back = read_bvh_motion(&out, &BvhOptions::default()).unwrap();
    let worst = max_distance(&back.global_positions(), &expect);
    assert!(worst < 1e-3, "template layout: {worst} m");
}

#[test]
fn bandai_glb_round_trip_within_1mm() {
    let Some(path) = shared(CLIP) else { return };
    let m = read_bvh_motion(&path, &BvhOptions::default()).unwrap();
    let bytes = motion_to_glb(&m, &GltfOptions::default()).unwrap();
    let positions = glb_joint_positions(&bytes, &m);
    let worst = max_distance(&positions, &m.global_positions());
    assert!(worst < 1e-3, "glTF FK differs by {worst} m");
}

/// Imports a .glb with the `gltf` crate and runs FK over the joint nodes from the sampled keys.
fn glb_joint_positions(bytes: &[u8], m: &Motion) -> Vec<Vec3> {
    let (doc, buffers, _) = gltf::import_slice(bytes).unwrap();
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut parent = vec![None; nodes.len()];
    for n in &nodes {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    let anim = doc.animations().next().unwrap();
    let mut rot: Vec<Option<Vec<Quat>>> = vec![None; nodes.len()];
    let mut trans: Vec<Option<Vec<Vec3>>> = vec![None; nodes.len()];
    let mut times = Vec::new();
    for ch in anim.channels() {
        let r = ch.reader(|b| Some(&buffers[b.index()]));
        times = r.read_inputs().unwrap().collect::<Vec<f32>>();
        let i = ch.target().node().index();
        match r.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Translations(t) => trans[i] = Some(t.map(Vec3::from_array).collect()),
            gltf::animation::util::ReadOutputs::Rotations(q) => {
                rot[i] = Some(q.into_f32().map(Quat::from_array).collect())
            }
            _ => panic!("unexpected channel"),
        }
    }
    assert_eq!(times.len(), m.frames());
    assert!((times[m.frames() - 1] as f64 - m.duration_s()).abs() < 1e-4);
    let by_name = |name: &str| nodes.iter().position(|n| n.name() == Some(name)).unwrap();
    let joint_nodes: Vec<usize> = m.skeleton.joints.iter().map(|j| by_name(&j.name)).collect();
    let mut out = Vec::with_capacity(m.frames() * m.joints());
    for f in 0..m.frames() {
        let mut g = vec![Mat4::IDENTITY; nodes.len()];
        // Nodes are parents-first in the file (joint j = node j), so one pass suffices.
        for &i in &joint_nodes {
            let (t0, r0, _) = nodes[i].transform().decomposed();
            let t = trans[i].as_ref().map_or(Vec3::from_array(t0), |v| v[f]);
            let r = rot[i].as_ref().map_or(Quat::from_array(r0), |v| v[f]);
            let local = Mat4::from_rotation_translation(r, t);
            g[i] = match parent[i] {
                Some(p) if nodes[p].name() != Some(Y_UP_NODE) => g[p] * local,
                _ => local,
            };
        }
        out.extend(joint_nodes.iter().map(|&i| g[i].w_axis.truncate()));
    }
    out
}

#[test]
fn mvn_bvh_export_matches_its_mvnx() {
    // MVN exported the same take as BVH and MVNX: both readers must give the same body shape.
    let (Some(bvh), Some(mvnx)) =
        (shared("xsens-mvnx-sample/test_mocap.bvh"), shared("xsens-mvnx-sample/test_mocap.mvnx"))
    else {
        return;
    };
    let file = read_bvh(&bvh).unwrap();
    assert_eq!(file.joints.len(), 23);
    assert_eq!(file.frames(), 112);
    assert_eq!(file.fps(), 60.0);
    let b = file.to_motion(&BvhOptions::default()).unwrap();
    let x = hmd2_core::io::mvnx::read_mvnx_motion(&mvnx).unwrap();
    // Same bone lengths (BVH offsets in cm = MVNX segment vectors in m), to the shoulder's slide.
    let mut lengths_b: Vec<f32> = b.offsets.iter().map(|o| o.length()).collect();
    let mut lengths_x: Vec<f32> = x.offsets.iter().map(|o| o.length()).collect();
    lengths_b.sort_by(f32::total_cmp);
    lengths_x.sort_by(f32::total_cmp);
    assert!(
        max_distance(
            &lengths_b.iter().map(|&l| Vec3::splat(l)).collect::<Vec<_>>(),
            &lengths_x.iter().map(|&l| Vec3::splat(l)).collect::<Vec<_>>()
        ) < 3e-3
    );
    // Same pose: joint positions relative to the pelvis agree in every frame (2 mm: the BVH has
    // MVN's rigid segment definitions, the MVNX the ~1.5 mm slide of the shoulders) once the
    // BVH's heading is turned back — MVN's BVH faces +Z (Y up), which our Y-up → Z-up conversion
    // turns into −Y, so BVH = Rz(−90°) · MVNX. MVN writes a T-pose as the BVH's first frame, so
    // frame 0 is left out.
    let (gb, gx) = (b.global_positions(), x.global_positions());
    let turn = Quat::from_rotation_z(-std::f32::consts::FRAC_PI_2);
    let mut worst = 0.0f32;
    for f in 1..112 {
        for j in 0..23 {
            let rb = gb[f * 23 + j] - gb[f * 23];
            let rx = turn * (gx[f * 23 + j] - gx[f * 23]);
            worst = worst.max((rb - rx).length());
        }
    }
    assert!(worst < 2e-3, "BVH and MVNX poses differ by {worst} m");
    // Frame 0 of the BVH is MVN's T-pose: arms straight out at shoulder height.
    let hands = (gb[10] - gb[0], gb[14] - gb[0]);
    assert!((hands.0.z - hands.1.z).abs() < 1e-3 && (hands.0 - hands.1).length() > 1.2, "{hands:?}");
}
