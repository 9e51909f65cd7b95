//! Xsens segment poses (MVNX, Nymeria `xdata.npz`) → a [`Motion`] on [`Skeleton::xsens23`].
//!
//! Both formats store, per frame and segment, the **global** pose of the segment in the Xsens
//! world (metres, Z up): `R_world_segment` and the segment origin `p`. hmd2 wants local rotations
//! and fixed bone offsets, so:
//! - local rotation `R_j = G_parent(j)ᵀ · G_j` (the root's is its global orientation);
//! - the subject's bone offsets are the **mean over frames** of `R_parentᵀ (p_j − p_parent)` (the
//!   segment origin seen from its parent; Xsens segments are rigid, so every frame gives the same
//!   vector up to the file's rounding);
//! - root translation = pelvis position − pelvis offset (which is zero for xsens23).
//!
//! Forward kinematics of the result reproduces the file's segment positions to the rounding of
//! the file plus the spread of the bone vectors (sub-millimetre on the MVNX sample; a test checks).

use std::path::Path;

use glam::{DVec3, Quat, Vec3};

use crate::error::{Error, ErrorKind, Location, Result};
use crate::motion::Motion;
use crate::skeleton::Skeleton;

/// Segments of the Xsens skeleton.
pub const SEGMENTS: usize = 23;

/// The subject's bone offsets: per segment, the mean over frames of `R_parentᵀ (p_j − p_parent)`;
/// the root's is the skeleton's (zero). `orientations`/`positions` are `frames × 23`.
pub fn mean_bone_offsets(skeleton: &Skeleton, orientations: &[Quat], positions: &[Vec3]) -> Vec<Vec3> {
    let n = skeleton.len();
    let frames = positions.len() / n.max(1);
    let mut sum = vec![DVec3::ZERO; n];
    for f in 0..frames {
        let q = &orientations[f * n..(f + 1) * n];
        let p = &positions[f * n..(f + 1) * n];
        for (j, joint) in skeleton.joints.iter().enumerate() {
            if let Some(par) = joint.parent {
                sum[j] += (q[par].inverse() * (p[j] - p[par])).as_dvec3();
            }
        }
    }
    skeleton
        .joints
        .iter()
        .zip(sum)
        .map(|(joint, s)| match joint.parent {
            Some(_) if frames > 0 => (s / frames as f64).as_vec3(),
            _ => joint.offset,
        })
        .collect()
}

/// Converts global segment poses (`frames × 23`, Nymeria/MVNX segment order, `R_world_segment`
/// and origins in metres) to a motion on [`Skeleton::xsens23`] (see the module docs). `source`
/// names the input in errors.
pub fn segments_to_motion(source: &Path, fps: f64, orientations: &[Quat], positions: &[Vec3]) -> Result<Motion> {
    let skeleton = Skeleton::xsens23();
    let n = skeleton.len();
    if orientations.len() != positions.len() || !positions.len().is_multiple_of(n) {
        return Err(Error::data(
            source,
            Location::Whole,
            ErrorKind::Shape,
            format!(
                "{} orientations and {} positions are not frames × {n} segments",
                orientations.len(),
                positions.len()
            ),
        ));
    }
    let frames = positions.len() / n;
    let offsets = mean_bone_offsets(&skeleton, orientations, positions);
    let mut local = Vec::with_capacity(orientations.len());
    let mut root = Vec::with_capacity(frames);
    for f in 0..frames {
        let q = &orientations[f * n..(f + 1) * n];
        for (j, joint) in skeleton.joints.iter().enumerate() {
            local.push(match joint.parent {
                None => q[j],
                Some(p) => (q[p].inverse() * q[j]).normalize(),
            });
        }
        root.push(positions[f * n] - offsets[0]);
    }
    Motion::new(skeleton, offsets, fps, local, root).map_err(|e| match e {
        Error::Invalid { kind, detail, .. } => Error::data(source, Location::Whole, kind, detail),
        other => other,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globals_to_locals_and_back() {
        // Build globals from a known motion, convert, and compare FK.
        let s = Skeleton::xsens23();
        let frames = 4;
        let mut rots = Vec::new();
        let mut roots = Vec::new();
        for f in 0..frames {
            for j in 0..s.len() {
                rots.push(Quat::from_euler(
                    glam::EulerRot::ZXY,
                    0.1 * j as f32,
                    0.05 * f as f32,
                    -0.02 * (j + f) as f32,
                ));
            }
            roots.push(Vec3::new(0.1 * f as f32, 0.0, 0.9));
        }
        let m = Motion::new(s.clone(), s.rest_offsets(), 60.0, rots, roots).unwrap();
        let g = m.global_transforms();
        let q: Vec<Quat> = g.iter().map(|t| t.rotation).collect();
        let p: Vec<Vec3> = g.iter().map(|t| t.translation).collect();
        let back = segments_to_motion(Path::new("test"), 60.0, &q, &p).unwrap();
        for (a, b) in back.offsets.iter().zip(s.rest_offsets()) {
            assert!((*a - b).length() < 1e-5);
        }
        for (a, b) in back.global_positions().iter().zip(&p) {
            assert!((*a - *b).length() < 1e-5);
        }
        let e = segments_to_motion(Path::new("x.npz"), 60.0, &q[..5], &p[..5]).unwrap_err();
        assert_eq!(e.kind(), Some(ErrorKind::Shape));
        assert!(e.to_string().contains("x.npz"));
    }
}
