//! Trunk flexion ("stoop", [`crate::DatasetOptions::stoop_max_deg`]): bends a clip's spine forward by
//! a constant angle and leaves the pelvis and legs untouched, so the head ends up lower and
//! further forward while the feet stay where they were.
//!
//! Why: on flat floors the points tell the model the head's height above the floor, and in the
//! training styles a low head mostly comes with bent knees. A stooped walker lowers the head
//! with the spine instead. Stooped copies of clips teach (and, built from validation clips,
//! measure) that a low head does not imply bent knees.
//!
//! The rule, per frame: the flexion axis is the body's left direction, the horizontal part of
//! `p(left hip) − p(right hip)` (Z up). Each trunk joint (the joints strictly between the pelvis
//! and the head's parent) turns by `θ / n` about that axis in the world frame, so the turns
//! add up to θ; the head's parent (the neck) turns back by `neck_return · θ`, as a stooped
//! walker lifts the gaze. A positive θ about the left axis moves the head forward (right-hand
//! rule: +Z turns towards `left × Z`, the facing direction).

use hmd2_core::glam::{Quat, Vec3};
use hmd2_core::skeleton::is_left;
use hmd2_core::Motion;

use crate::error::{DataError, Result};

/// Fraction of the trunk flexion that the neck gives back (the gaze is lifted by half).
pub const NECK_RETURN: f32 = 0.5;

/// Bends the trunk of `motion` forward by `theta` radians, the neck giving back
/// `neck_return · theta` (see the module docs). Fails with [`DataError::Skeleton`] when the
/// skeleton has no trunk joint between the pelvis and the neck, or no left/right hips.
pub fn stoop(motion: &mut Motion, theta: f32, neck_return: f32) -> Result<()> {
    let sk = &motion.skeleton;
    let parents = sk.parents();
    let (head, pelvis) = (sk.groups.head, sk.groups.pelvis);
    let bad = |detail: &str| DataError::Skeleton { skeleton: sk.name.clone(), detail: detail.into() };
    let neck = parents[head].ok_or_else(|| bad("the head joint has no parent"))?;
    // The chain pelvis → … → neck, parents first, without the pelvis.
    let mut chain = vec![neck];
    while let Some(p) = parents[*chain.last().unwrap_or(&pelvis)] {
        if p == pelvis {
            break;
        }
        chain.push(p);
    }
    chain.reverse();
    if chain.last() != Some(&neck) || parents[chain[0]] != Some(pelvis) {
        return Err(bad("the head is not above the pelvis"));
    }
    let trunk = &chain[..chain.len() - 1];
    if trunk.is_empty() {
        return Err(bad("no trunk joint between the pelvis and the neck"));
    }
    let hip = |left: bool| {
        sk.joints.iter().enumerate().position(|(i, j)| parents[i] == Some(pelvis) && is_left(&j.name) == Some(left))
    };
    let (Some(hip_l), Some(hip_r)) = (hip(true), hip(false)) else {
        return Err(bad("no left/right hip joints under the pelvis"));
    };

    let j = motion.joints();
    let globals = motion.global_transforms();
    for (f, g) in globals.chunks(j).enumerate() {
        let d = g[hip_l].translation - g[hip_r].translation;
        let left = Vec3::new(d.x, d.y, 0.0).normalize_or_zero();
        if left == Vec3::ZERO {
            continue;
        }
        let rots = &mut motion.local_rotations[f * j..(f + 1) * j];
        // Global rotation of the joint before the chain; updated as the chain is bent.
        let mut g_parent: Quat = g[pelvis].rotation;
        for &k in &chain {
            let angle = if k == neck { -neck_return * theta } else { theta / trunk.len() as f32 };
            let turn_world = Quat::from_axis_angle(left, angle);
            // G_k' = turn_world · G_k  ⇔  R_k' = (G_parent⁻¹ · turn_world · G_parent) · R_k.
            rots[k] = (g_parent.inverse() * turn_world * g_parent * rots[k]).normalize();
            g_parent *= rots[k];
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use hmd2_core::Skeleton;

    fn npose(frames: usize) -> Motion {
        let sk = Skeleton::xsens23();
        let offsets = sk.rest_offsets();
        let j = sk.len();
        Motion::new(sk, offsets, 30.0, vec![Quat::IDENTITY; frames * j], vec![Vec3::new(0.0, 0.0, 1.0); frames])
            .expect("valid motion")
    }

    #[test]
    fn head_moves_forward_and_down_legs_stay() {
        // Xsens N-pose: +X forward, +Y left, Z up.
        let before = npose(2);
        let mut after = before.clone();
        stoop(&mut after, 30f32.to_radians(), NECK_RETURN).expect("stoop");
        let (p0, p1) = (before.global_positions(), after.global_positions());
        let g = &before.skeleton.groups;
        let (h0, h1) = (p0[g.head], p1[g.head]);
        assert!(h1.x > h0.x + 0.1, "head forward: {h0} → {h1}");
        assert!(h1.z < h0.z - 0.02, "head lower: {h0} → {h1}");
        assert!((h1.y - h0.y).abs() < 1e-5, "no sideways motion");
        for &k in g.lower.iter().chain(std::iter::once(&g.pelvis)) {
            assert!((p0[k] - p1[k]).length() < 1e-6, "joint {k} moved");
        }
        // The head pitches down by θ − neck_return·θ = 15°.
        let t = after.global_transforms();
        let fwd = t[g.head].rotation * Vec3::X;
        assert!((fwd.z.asin().to_degrees() + 15.0).abs() < 0.01, "head pitch {fwd}");
    }

    #[test]
    fn zero_angle_is_identity() {
        let before = npose(1);
        let mut after = before.clone();
        stoop(&mut after, 0.0, NECK_RETURN).expect("stoop");
        for (a, b) in before.local_rotations.iter().zip(&after.local_rotations) {
            assert!(a.angle_between(*b) < 1e-6);
        }
    }
}
