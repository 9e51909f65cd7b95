//! Golden cases of hmd2-core's definitions: rotations (6D, quaternion orders, Euler), forward
//! kinematics, stitching and head features. `hmd2 golden` writes them to `tests/golden/*.json`;
//! a Rust test checks the committed files against this code and the Python training package
//! checks that it computes the same numbers. Inputs are deterministic formulas (no RNG), so the
//! files change only when a definition changes.

use glam::{Mat3, Quat, Vec3};
use serde_json::{json, Value};

use crate::error::Result;
use crate::features::{head_features, yaw, HEAD_FEATURES_VERSION, HEAD_FEATURE_DIM};
use crate::kinematics::{forward_kinematics, stitch_to_head};
use crate::rotation::{mat3_from_rot6d, quat_to_wxyz, quat_to_xyzw, rot6d_from_quat, Axis, EulerOrder};
use crate::skeleton::Skeleton;
use crate::transform::Iso3;

/// A deterministic, well-spread unit quaternion for case `i`.
fn quat_case(i: usize) -> Quat {
    let f = i as f32;
    let axis = Vec3::new((1.3 * f + 0.2).sin(), (0.7 * f + 1.1).cos(), (2.1 * f + 0.5).sin()).normalize();
    Quat::from_axis_angle(axis, 0.37 + 0.91 * f)
}

fn mat_rows(m: Mat3) -> Value {
    // Row-major nested lists, as numpy prints a matrix.
    let r = m.transpose().to_cols_array_2d();
    json!(r)
}

fn rotations() -> Value {
    let quats: Vec<Value> = (0..12)
        .map(|i| {
            let q = quat_case(i);
            json!({"xyzw": quat_to_xyzw(q), "wxyz": quat_to_wxyz(q), "matrix_rows": mat_rows(Mat3::from_quat(q)), "rot6d": rot6d_from_quat(q)})
        })
        .collect();
    // Non-orthonormal 6D input and its Gram–Schmidt decoding.
    let decode: Vec<Value> = (0..8)
        .map(|i| {
            let f = i as f32;
            let r = [
                1.0 + 0.3 * f.sin(),
                0.2 * f.cos(),
                -0.5 + 0.1 * f,
                0.4 * f.sin(),
                1.2 - 0.05 * f,
                0.3 * (2.0 * f).cos(),
            ];
            json!({"rot6d": r, "matrix_rows": mat_rows(mat3_from_rot6d(&r))})
        })
        .collect();
    use Axis::*;
    let euler: Vec<Value> = [[Z, X, Y], [X, Y, Z], [Z, Y, X]]
        .iter()
        .enumerate()
        .map(|(i, axes)| {
            let angles = [0.3 + 0.2 * i as f32, -0.7, 1.1 - 0.4 * i as f32];
            let order: String = axes.iter().map(|a| format!("{a:?}")).collect();
            json!({"order": order, "angles_rad": angles, "xyzw": quat_to_xyzw(EulerOrder(*axes).to_quat(angles))})
        })
        .collect();
    json!({
        "doc": "6D = first two columns of R, [r00, r10, r20, r01, r11, r21]; Gram-Schmidt decoding; Euler order `ZXY` means R = Rz(a) Rx(b) Ry(c)",
        "quaternions": quats,
        "decode_6d": decode,
        "euler": euler,
    })
}

fn pose_case(skel: &Skeleton, f: usize) -> Vec<Quat> {
    (0..skel.len())
        .map(|j| Quat::from_axis_angle(quat_case(j + 3 * f) * Vec3::X, 0.25 * ((j + f) as f32).sin()))
        .collect()
}

fn kinematics() -> Result<Value> {
    let skel = Skeleton::xsens23();
    let offsets = skel.rest_offsets();
    let mut frames = Vec::new();
    for f in 0..3 {
        let mut local = pose_case(&skel, f);
        let root_t = Vec3::new(0.1 * f as f32, -0.2, 0.9);
        let mut g = forward_kinematics(&skel, &offsets, &local, root_t)?;
        let fk_pos: Vec<[f32; 3]> = g.iter().map(|t| t.translation.to_array()).collect();
        #[allow(non_snake_case)]
        let T_world_head = Iso3::new(quat_case(40 + f), Vec3::new(2.0, 1.0 + 0.1 * f as f32, 1.65));
        stitch_to_head(&skel, &offsets, &mut local, &mut g, &T_world_head)?;
        frames.push(json!({
            "local_xyzw": local.iter().map(|q| quat_to_xyzw(*q)).collect::<Vec<_>>(),
            "root_translation": root_t.to_array(),
            "fk_positions": fk_pos,
            "T_world_head": {"xyzw": quat_to_xyzw(T_world_head.rotation), "translation": T_world_head.translation.to_array()},
            "stitched_positions": g.iter().map(|t| t.translation.to_array()).collect::<Vec<_>>(),
            "stitched_xyzw": g.iter().map(|t| quat_to_xyzw(t.rotation)).collect::<Vec<_>>(),
        }));
    }
    // `local_xyzw` after stitching holds the recomputed head rotation.
    Ok(json!({
        "doc": "G_root = T(root_translation + offset_root) R_root; G_j = G_parent (T(offset_j) R_j). Stitching: translate all joints so the head joint is at T_world_head, then set the head's global rotation to T_world_head's (head_frame = identity for xsens23). local_xyzw is after stitching (the head's entry recomputed).",
        "skeleton": {"name": skel.name, "names": skel.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>(),
                      "parents": skel.joints.iter().map(|j| j.parent.map_or(-1, |p| p as i64)).collect::<Vec<_>>(),
                      "offsets": offsets.iter().map(|o| o.to_array()).collect::<Vec<_>>()},
        "frames": frames,
    }))
}

/// A head walking a curve at 60 Hz with bobbing, pitch and roll, starting at an arbitrary world
/// pose (so canonicalisation is exercised).
#[allow(non_snake_case)]
pub fn golden_head_trajectory(frames: usize) -> Vec<Iso3> {
    (0..frames)
        .map(|t| {
            let s = t as f32 / 60.0;
            let yaw = 2.3 + 0.4 * s;
            let pos =
                Vec3::new(3.0 + 1.1 * s.cos() * s, -2.0 + 1.1 * s.sin() * s, 1.62 + 0.02 * (9.0 * s).sin() - 0.1 * s);
            let r = Quat::from_rotation_z(yaw)
                * Quat::from_rotation_y(0.2 + 0.15 * (2.0 * s).sin())
                * Quat::from_rotation_x(0.05 * (3.0 * s).cos());
            Iso3::new(r, pos)
        })
        .collect()
}

fn features() -> Value {
    let traj = golden_head_trajectory(48);
    let (f, frame) = head_features(&traj, 60.0);
    let rows: Vec<&[f32]> = f.chunks(HEAD_FEATURE_DIM).collect();
    let headings: Vec<Value> = [
        Quat::from_rotation_z(0.7),
        Quat::from_rotation_z(-1.0) * Quat::from_rotation_y(std::f32::consts::FRAC_PI_2),
        Quat::from_rotation_z(2.0) * Quat::from_rotation_y(-std::f32::consts::FRAC_PI_2),
        Quat::from_rotation_z(0.3) * Quat::from_rotation_y(1.2) * Quat::from_rotation_x(0.8),
    ]
    .iter()
    .map(|q| json!({"xyzw": quat_to_xyzw(*q), "yaw_rad": yaw(*q)}))
    .collect();
    json!({
        "doc": "head features, 18 per frame in the window's canonical frame: position(3, m), rotation 6D(6), linear velocity(3, m/s, (p_t - p_{t-1}) * fps), relative rotation R_{t-1}^T R_t 6D(6); frame 0 copies frame 1's velocities. Canonical frame: translate the first head to the origin, rotate about Z by -yaw0.",
        "version": HEAD_FEATURES_VERSION,
        "fps": 60.0,
        "T_world_head": traj.iter().map(|t| json!({"xyzw": quat_to_xyzw(t.rotation), "translation": t.translation.to_array()})).collect::<Vec<_>>(),
        "canonical_frame": frame.map(|c| json!({"yaw_rad": c.yaw, "origin": c.origin.to_array()})),
        "features": rows,
        "headings": headings,
    })
}

/// Every golden case, named by its file stem.
pub fn all_cases() -> Result<Vec<(&'static str, Value)>> {
    Ok(vec![("rotations", rotations()), ("kinematics", kinematics()?), ("features", features())])
}
