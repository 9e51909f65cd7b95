//! Forward kinematics and stitching to the measured head (docs/design.md §2.4).
//!
//! **FK.** `G_root = T(root_translation + offset_root) · R_root`;
//! `G_j = G_parent(j) · (T(offset_j) · R_j)`, offsets in metres in the parent's frame.
//!
//! **Stitching** (after AvatarPoser), applied per frame to FK run with a zero root translation:
//! 1. translate every joint by `Δ = p_head_measured − p_head_FK`, so the FK head lands exactly on
//!    the measured head position (all three axes: height comes from the head too);
//! 2. set the head joint's **global rotation** to the measured one, `R_world_head ·
//!    head_frame⁻¹`, by recomputing its local rotation `R_head = G_parent.rotation⁻¹ · R_measured`,
//!    and rerun FK below the head.
//!
//! Everything else — the root's orientation and every other joint's local rotation — comes from
//! the model. The measured head is `T_world_head = T_world_device · T_device_head`.

use glam::{Quat, Vec3};

use crate::error::{Error, ErrorKind, Result};
use crate::skeleton::Skeleton;
use crate::transform::Iso3;

/// Global joint transforms from local rotations; writes `out[j] = G_j` (`T_world_joint`).
///
/// `offsets` are the subject's bone vectors (use `skeleton.rest_offsets()` for defaults).
pub fn forward_kinematics_into(
    skeleton: &Skeleton,
    offsets: &[Vec3],
    local_rotations: &[Quat],
    root_translation: Vec3,
    out: &mut [Iso3],
) -> Result<()> {
    let n = skeleton.len();
    if offsets.len() != n || local_rotations.len() != n || out.len() != n {
        return Err(Error::invalid(
            "forward kinematics",
            ErrorKind::Shape,
            format!(
                "skeleton `{}` has {n} joints, got {} offsets, {} rotations, {} outputs",
                skeleton.name,
                offsets.len(),
                local_rotations.len(),
                out.len()
            ),
        ));
    }
    for (j, joint) in skeleton.joints.iter().enumerate() {
        let local = Iso3::new(local_rotations[j], offsets[j]);
        out[j] = match joint.parent {
            None => Iso3::new(local_rotations[j], root_translation + offsets[j]),
            Some(p) => out[p] * local,
        };
    }
    Ok(())
}

/// Allocating form of [`forward_kinematics_into`].
pub fn forward_kinematics(
    skeleton: &Skeleton,
    offsets: &[Vec3],
    local_rotations: &[Quat],
    root_translation: Vec3,
) -> Result<Vec<Iso3>> {
    let mut out = vec![Iso3::IDENTITY; skeleton.len()];
    forward_kinematics_into(skeleton, offsets, local_rotations, root_translation, &mut out)?;
    Ok(out)
}

/// Stitches one frame in place: `globals` are FK transforms (any root translation), `local_rotations`
/// the same frame's local rotations (the head's entry is overwritten with the recomputed one),
/// `T_world_head` the measured head pose in the head-frame convention (+X forward, +Z up).
#[allow(non_snake_case)]
pub fn stitch_to_head(
    skeleton: &Skeleton,
    offsets: &[Vec3],
    local_rotations: &mut [Quat],
    globals: &mut [Iso3],
    T_world_head: &Iso3,
) -> Result<()> {
    let n = skeleton.len();
    if local_rotations.len() != n || globals.len() != n || offsets.len() != n {
        return Err(Error::invalid("stitching", ErrorKind::Shape, "lengths differ from the skeleton"));
    }
    let h = skeleton.head();
    let delta = T_world_head.translation - globals[h].translation;
    for g in globals.iter_mut() {
        g.translation += delta;
    }
    let measured_joint_rotation = (T_world_head.rotation * skeleton.head_frame.inverse()).normalize();
    let parent_rotation = skeleton.joints[h].parent.map_or(Quat::IDENTITY, |p| globals[p].rotation);
    local_rotations[h] = (parent_rotation.inverse() * measured_joint_rotation).normalize();
    globals[h].rotation = measured_joint_rotation;
    // Joints below the head (e.g. an end site or a face joint) follow the new head rotation.
    for j in (h + 1)..n {
        if let Some(p) = skeleton.joints[j].parent {
            if skeleton.is_descendant(p, h) {
                globals[j] = globals[p] * Iso3::new(local_rotations[j], offsets[j]);
            }
        }
    }
    Ok(())
}

/// The measured head pose in the world: `T_world_head = T_world_device · T_device_head`.
#[allow(non_snake_case)]
pub fn head_from_device(T_world_device: &Iso3, T_device_head: &Iso3) -> Iso3 {
    *T_world_device * *T_device_head
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Joint;

    fn chain() -> Skeleton {
        // root → spine (0,0,1) → head (0,0,0.5) → nose (0.1,0,0), plus a leg and a hand.
        let j = |name: &str, parent: Option<usize>, o: [f32; 3]| Joint {
            name: name.into(),
            parent,
            offset: Vec3::from_array(o),
        };
        Skeleton::new(
            "chain",
            vec![
                j("pelvis", None, [0.0, 0.0, 0.0]),
                j("spine", Some(0), [0.0, 0.0, 1.0]),
                j("head", Some(1), [0.0, 0.0, 0.5]),
                j("nose", Some(2), [0.1, 0.0, 0.0]),
                j("leg", Some(0), [0.0, 0.0, -1.0]),
                j("hand", Some(1), [0.0, 0.5, 0.0]),
            ],
            Quat::IDENTITY,
        )
        .unwrap()
    }

    #[test]
    fn fk_worked_example() {
        let s = chain();
        let mut r = vec![Quat::IDENTITY; 6];
        // Spine bends 90° about +Y: its children along +Z in its frame point to world +X.
        r[1] = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
        let g = forward_kinematics(&s, &s.rest_offsets(), &r, Vec3::new(1.0, 0.0, 0.0)).unwrap();
        assert!((g[1].translation - Vec3::new(1.0, 0.0, 1.0)).length() < 1e-6);
        assert!((g[2].translation - Vec3::new(1.5, 0.0, 1.0)).length() < 1e-6);
        // The nose offset (0.1, 0, 0) rotated by Ry(90°) is (0, 0, -0.1).
        assert!((g[3].translation - Vec3::new(1.5, 0.0, 0.9)).length() < 1e-6);
        assert!((g[4].translation - Vec3::new(1.0, 0.0, -1.0)).length() < 1e-6);
    }

    #[test]
    fn stitch_worked_example() {
        let s = chain();
        let offsets = s.rest_offsets();
        let mut r = vec![Quat::IDENTITY; 6];
        let mut g = forward_kinematics(&s, &offsets, &r, Vec3::ZERO).unwrap();
        // FK head at (0,0,1.5). Measured: at (2,3,1.4), turned 90° left (yaw).
        let measured = Iso3::new(Quat::from_rotation_z(std::f32::consts::FRAC_PI_2), Vec3::new(2.0, 3.0, 1.4));
        stitch_to_head(&s, &offsets, &mut r, &mut g, &measured).unwrap();
        // Whole body shifted by (2, 3, -0.1).
        assert!((g[0].translation - Vec3::new(2.0, 3.0, -0.1)).length() < 1e-6);
        assert!((g[4].translation - Vec3::new(2.0, 3.0, -1.1)).length() < 1e-6);
        assert!((g[2].translation - measured.translation).length() < 1e-6);
        assert!(crate::rotation::angle_between_rad(g[2].rotation, measured.rotation) < 1e-4);
        // The nose follows the head: (0.1,0,0) yawed 90° → (0,0.1,0).
        assert!((g[3].translation - Vec3::new(2.0, 3.1, 1.4)).length() < 1e-5);
        // The recomputed local head rotation reproduces the same globals through FK.
        let g2 = forward_kinematics(&s, &offsets, &r, g[0].translation).unwrap();
        for (a, b) in g.iter().zip(&g2) {
            assert!((a.translation - b.translation).length() < 1e-5);
        }
    }

    #[test]
    fn shape_errors() {
        let s = chain();
        let e = forward_kinematics(&s, &s.rest_offsets(), &[Quat::IDENTITY; 3], Vec3::ZERO).unwrap_err();
        assert_eq!(e.kind(), Some(ErrorKind::Shape));
    }
}
