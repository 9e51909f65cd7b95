//! A body motion: local joint rotations per frame on a skeleton with the subject's bone offsets.
//! Metres, Z up, frame-major storage (`frames × joints`).

use glam::{Quat, Vec3};

use crate::error::{Error, ErrorKind, Result};
use crate::kinematics::forward_kinematics_into;
use crate::skeleton::Skeleton;
use crate::transform::Iso3;

/// A motion on a skeleton.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// The kinematic tree (joint names, parents, rest offsets, head frame).
    pub skeleton: Skeleton,
    /// The subject's bone vectors (m, parent frame); the skeleton's rest offsets by default.
    pub offsets: Vec<Vec3>,
    /// Frames per second.
    pub fps: f64,
    /// `frames × joints` local rotations; the root's is its world orientation.
    pub local_rotations: Vec<Quat>,
    /// World translation of the root per frame (added to the root's offset).
    pub root_translations: Vec<Vec3>,
}

impl Motion {
    /// Checks lengths and finiteness.
    pub fn new(
        skeleton: Skeleton,
        offsets: Vec<Vec3>,
        fps: f64,
        local_rotations: Vec<Quat>,
        root_translations: Vec<Vec3>,
    ) -> Result<Self> {
        let j = skeleton.len();
        if offsets.len() != j || local_rotations.len() != root_translations.len() * j {
            return Err(Error::invalid(
                "motion",
                ErrorKind::Shape,
                format!(
                    "{} joints, {} offsets, {} rotations for {} frames",
                    j,
                    offsets.len(),
                    local_rotations.len(),
                    root_translations.len()
                ),
            ));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(Error::invalid("motion", ErrorKind::NotFinite, format!("frame rate {fps}")));
        }
        if let Some(f) = local_rotations.iter().position(|q| !q.is_finite()) {
            return Err(Error::invalid("motion", ErrorKind::NotFinite, format!("rotation at frame {}", f / j)));
        }
        if let Some(f) = root_translations.iter().position(|t| !t.is_finite()) {
            return Err(Error::invalid("motion", ErrorKind::NotFinite, format!("root translation at frame {f}")));
        }
        Ok(Self { skeleton, offsets, fps, local_rotations, root_translations })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.root_translations.len()
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.skeleton.len()
    }

    /// Seconds from the first frame to the last: `(frames − 1) / fps` (0 for one frame).
    pub fn duration_s(&self) -> f64 {
        self.frames().saturating_sub(1) as f64 / self.fps
    }

    /// The same motion seen from another world frame: `T_new_old · G_j` for every joint.
    #[allow(non_snake_case)]
    pub fn transformed(&self, T_new_old: &Iso3) -> Motion {
        let j = self.joints();
        let root_offset = self.offsets.first().copied().unwrap_or(Vec3::ZERO);
        let mut m = self.clone();
        for f in 0..self.frames() {
            let r = &mut m.local_rotations[f * j];
            *r = (T_new_old.rotation * *r).normalize();
            let p = T_new_old.transform_point(self.root_translations[f] + root_offset);
            m.root_translations[f] = p - root_offset;
        }
        m
    }

    /// Drops a root joint that never rotates — identity rotation in every frame and one child
    /// (Bandai-Namco's `joint_Root`; its translation, if any, moves into the child's) — so the
    /// body's pelvis becomes the root: the model predicts the root's orientation in the window's
    /// canonical frame, which must be the pelvis, not a static placeholder. Returns `None` (and
    /// changes nothing) when the root is not static.
    pub fn drop_static_root(&self) -> Result<Option<Motion>> {
        let j = self.joints();
        let root_static = j > 1
            && self.skeleton.children(0).count() == 1
            && self
                .local_rotations
                .iter()
                .step_by(j)
                .all(|q| crate::rotation::angle_between_rad(*q, Quat::IDENTITY) < 1e-6);
        if !root_static {
            return Ok(None);
        }
        let joints: Vec<crate::skeleton::Joint> = self.skeleton.joints[1..]
            .iter()
            .map(|x| crate::skeleton::Joint {
                name: x.name.clone(),
                parent: x.parent.and_then(|p| p.checked_sub(1)),
                offset: x.offset,
            })
            .collect();
        let skeleton = Skeleton::new(self.skeleton.name.clone(), joints, self.skeleton.head_frame)?;
        // The new root's world position per frame is its old FK position, kept in the translation
        // (so the new root's offset is zero).
        let mut offsets = self.offsets[1..].to_vec();
        offsets[0] = Vec3::ZERO;
        let g = self.global_transforms();
        let roots = (0..self.frames()).map(|f| g[f * j + 1].translation).collect();
        let rots = self.local_rotations.chunks(j).flat_map(|fr| fr[1..].iter().copied()).collect();
        Motion::new(skeleton, offsets, self.fps, rots, roots).map(Some)
    }

    /// Estimates `R_joint_head` (the skeleton's `head_frame`) for skeletons whose head joint frame
    /// is not the head convention (e.g. BVH bones along their local X): per frame, the head frame
    /// is taken as level, facing the body's forward direction `left × up`, where `left` is the
    /// horizontal vector from the right to the left hip (the pelvis children named left/right);
    /// the per-frame `G_headᵀ · R_world_headframe` are averaged (sign-aligned quaternion mean).
    pub fn estimate_head_frame(&self) -> Result<Quat> {
        let skel = &self.skeleton;
        let pelvis = skel.groups.pelvis;
        let side = |want_left: bool| {
            skel.children(pelvis).find(|&c| crate::skeleton::is_left(&skel.joints[c].name) == Some(want_left))
        };
        let (Some(l), Some(r)) = (side(true), side(false)) else {
            return Err(Error::invalid(
                format!("skeleton {}", skel.name),
                ErrorKind::UnknownJoint,
                "no left/right hip joints under the pelvis to estimate the facing direction",
            ));
        };
        let j = self.joints();
        let h = skel.head();
        let g = self.global_transforms();
        let mut sum = glam::Vec4::ZERO;
        let mut first: Option<Quat> = None;
        for f in 0..self.frames() {
            let fr = &g[f * j..(f + 1) * j];
            let left = fr[l].translation - fr[r].translation;
            let Some(left_h) = Vec3::new(left.x, left.y, 0.0).try_normalize() else { continue };
            let forward = left_h.cross(Vec3::Z);
            let r_world_head = Quat::from_mat3(&glam::Mat3::from_cols(forward, left_h, Vec3::Z));
            let mut q = (fr[h].rotation.inverse() * r_world_head).normalize();
            let reference = *first.get_or_insert(q);
            if q.dot(reference) < 0.0 {
                q = -q;
            }
            sum += glam::Vec4::from(q);
        }
        sum.try_normalize()
            .map(Quat::from_vec4)
            .ok_or_else(|| Error::invalid("head frame", ErrorKind::Empty, "no frame with distinct hip positions"))
    }

    /// Local rotations of frame `f`.
    pub fn frame_rotations(&self, f: usize) -> &[Quat] {
        let j = self.joints();
        &self.local_rotations[f * j..(f + 1) * j]
    }

    /// Global transforms (`T_world_joint`) of every frame, frame-major.
    pub fn global_transforms(&self) -> Vec<Iso3> {
        let j = self.joints();
        let mut out = vec![Iso3::IDENTITY; self.frames() * j];
        for f in 0..self.frames() {
            // Lengths are checked in `new`, so FK cannot fail here.
            let _ = forward_kinematics_into(
                &self.skeleton,
                &self.offsets,
                self.frame_rotations(f),
                self.root_translations[f],
                &mut out[f * j..(f + 1) * j],
            );
        }
        out
    }

    /// Global joint positions, frame-major.
    pub fn global_positions(&self) -> Vec<Vec3> {
        self.global_transforms().iter().map(|t| t.translation).collect()
    }

    /// The head pose per frame in the head-frame convention: `G_head · head_frame`.
    #[allow(non_snake_case)]
    pub fn T_world_head(&self) -> Vec<Iso3> {
        let j = self.joints();
        let h = self.skeleton.head();
        let hf = Iso3::from_rotation(self.skeleton.head_frame);
        self.global_transforms().chunks(j).map(|g| g[h] * hf).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_frame_of_xsens_standing_pose_is_identity() {
        let skel = Skeleton::xsens23();
        let offsets = skel.rest_offsets();
        let rots = vec![Quat::IDENTITY; skel.len()];
        let m = Motion::new(skel.clone(), offsets.clone(), 60.0, rots.clone(), vec![Vec3::ZERO]).unwrap();
        let hf = m.estimate_head_frame().unwrap();
        assert!(crate::rotation::angle_between_rad(hf, Quat::IDENTITY) < 1e-4);
        // A skeleton whose head joint is rotated by −90° about Y (local X along the neck) gets the
        // inverse as its head frame, whatever the body's yaw.
        let mut rots = rots;
        rots[0] = Quat::from_rotation_z(0.8);
        rots[6] = Quat::from_rotation_y(-std::f32::consts::FRAC_PI_2);
        let m = Motion::new(skel, offsets, 60.0, rots, vec![Vec3::ZERO]).unwrap();
        let hf = m.estimate_head_frame().unwrap();
        assert!(crate::rotation::angle_between_rad(hf, Quat::from_rotation_y(std::f32::consts::FRAC_PI_2)) < 1e-4);
    }

    #[test]
    fn static_root_is_dropped_and_positions_kept() {
        let j = |name: &str, parent: Option<usize>, o: [f32; 3]| crate::skeleton::Joint {
            name: name.into(),
            parent,
            offset: Vec3::from_array(o),
        };
        let skel = Skeleton::new(
            "t",
            vec![
                j("joint_Root", None, [0.0; 3]),
                j("Hips", Some(0), [0.1, 0.9, -4.0]),
                j("Head", Some(1), [0.0, 0.0, 0.7]),
            ],
            Quat::IDENTITY,
        )
        .unwrap();
        let rots = vec![Quat::IDENTITY, Quat::from_rotation_z(0.3), Quat::from_rotation_x(0.2)];
        let m = Motion::new(
            skel,
            vec![Vec3::ZERO, Vec3::new(0.1, 0.9, -4.0), Vec3::new(0.0, 0.0, 0.7)],
            30.0,
            rots,
            vec![Vec3::ZERO],
        )
        .unwrap();
        let d = m.drop_static_root().unwrap().unwrap();
        assert_eq!(d.joints(), 2);
        assert_eq!(d.skeleton.joints[0].name, "Hips");
        let (a, b) = (m.global_positions(), d.global_positions());
        assert!((a[1] - b[0]).length() < 1e-6 && (a[2] - b[1]).length() < 1e-6);
        // A rotating root is kept; a translating one is dropped with its translation kept.
        let mut moving = m.clone();
        moving.local_rotations[0] = Quat::from_rotation_z(0.1);
        assert!(moving.drop_static_root().unwrap().is_none());
        let mut shifted = m.clone();
        shifted.root_translations[0] = Vec3::X;
        let d = shifted.drop_static_root().unwrap().unwrap();
        assert!((shifted.global_positions()[2] - d.global_positions()[1]).length() < 1e-6);
    }

    #[test]
    fn transformed_moves_every_joint_rigidly() {
        let skel = Skeleton::xsens23();
        let offsets = skel.rest_offsets();
        let rots: Vec<Quat> = (0..2 * skel.len()).map(|i| Quat::from_rotation_x(0.1 * i as f32)).collect();
        let m =
            Motion::new(skel, offsets, 60.0, rots, vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.1, 0.0, 1.0)]).unwrap();
        #[allow(non_snake_case)]
        let T = Iso3::new(Quat::from_rotation_z(1.0), Vec3::new(3.0, -2.0, 0.5));
        let a = m.global_positions();
        let b = m.transformed(&T).global_positions();
        for (p, q) in a.iter().zip(&b) {
            assert!((T.transform_point(*p) - *q).length() < 1e-5);
        }
    }
}
