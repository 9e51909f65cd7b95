//! [`BvhFile`] → hmd2's [`Motion`] and [`Skeleton`]: units, axes, rotation order, and the folding
//! of a moving child of a dummy root (the module docs of [`crate::io::bvh`] give the rules).

use std::path::Path;

use glam::{Quat, Vec3};

use super::parse::read_bvh;
use super::{BvhChannel, BvhFile, BvhOptions, FOLD_TOLERANCE_M};
use crate::error::{Error, Location, Result};
use crate::motion::Motion;
use crate::rotation::{Axis, EulerOrder};
use crate::skeleton::{Joint, Skeleton};

impl BvhFile {
    /// Bone offsets in metres (hmd2 axes) and the joints folded into the root translation (see the
    /// module docs).
    fn plan(&self, opts: &BvhOptions) -> (Vec<Vec3>, Vec<usize>) {
        // Linear in the joints (parents come first): a 100k-joint hierarchy once took > 60 s here.
        let n = self.joints.len();
        let c = self.channel_count();
        let mut child_count = vec![0usize; n];
        for j in &self.joints {
            if let Some(p) = j.parent {
                child_count[p] += 1;
            }
        }
        // on_single_chain[j]: every ancestor of j has exactly one child.
        let mut on_single_chain = vec![true; n];
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent.filter(|&p| p < i) {
                on_single_chain[i] = child_count[p] == 1 && on_single_chain[p];
            }
        }
        let mut offsets = Vec::with_capacity(n);
        let mut folded = Vec::new();
        for (i, j) in self.joints.iter().enumerate() {
            let has_position = j.channels.iter().any(|ch| matches!(ch, BvhChannel::Position(_)));
            let moves = j.parent.is_some()
                && has_position
                && self.frame_count > 0
                && self.deviation_with(i, c) * opts.unit_scale.abs() > FOLD_TOLERANCE_M;
            if moves && on_single_chain[i] {
                folded.push(i);
                offsets.push(to_hmd2(self.translation_with(i, &self.values[..c.min(self.values.len())]), opts));
            } else {
                offsets.push(to_hmd2(j.offset, opts));
            }
        }
        (offsets, folded)
    }

    /// The hmd2 skeleton of this hierarchy: one joint per BVH joint (end sites are not joints),
    /// offsets in metres in hmd2 axes, `head_frame` = identity. Named after the file's stem.
    pub fn to_skeleton(&self, opts: &BvhOptions) -> Result<Skeleton> {
        let (offsets, _) = self.plan(opts);
        self.skeleton_with(&offsets)
    }

    fn skeleton_with(&self, offsets: &[Vec3]) -> Result<Skeleton> {
        let joints = self
            .joints
            .iter()
            .zip(offsets)
            .map(|(j, o)| Joint { name: j.name.clone(), parent: j.parent, offset: *o })
            .collect();
        Skeleton::new(skeleton_name(&self.source), joints, Quat::IDENTITY).map_err(|e| self.data_error(e))
    }

    fn data_error(&self, e: Error) -> Error {
        match e {
            Error::Invalid { kind, detail, what } => {
                Error::data(&self.source, Location::Whole, kind, format!("{what}: {detail}"))
            }
            other => other,
        }
    }

    /// Converts to a [`Motion`] in hmd2 conventions (see the module docs).
    pub fn to_motion(&self, opts: &BvhOptions) -> Result<Motion> {
        self.validate().map_err(|e| self.data_error(e))?;
        let (offsets, folded) = self.plan(opts);
        let skeleton = self.skeleton_with(&offsets)?;
        let n = self.joints.len();
        let c = axis_change(opts.y_up_to_z_up);
        let c_inv = c.conjugate();
        // Per joint: (value index, axis) of each rotation channel, in the order written.
        let rot_channels: Vec<Vec<(usize, Axis)>> = self
            .joints
            .iter()
            .map(|j| {
                j.channels
                    .iter()
                    .enumerate()
                    .filter_map(|(k, ch)| match ch {
                        BvhChannel::Rotation(a) => Some((j.first_channel + k, *a)),
                        BvhChannel::Position(_) => None,
                    })
                    .collect()
            })
            .collect();
        let root_has_position = self.joints[0].channels.iter().any(|c| matches!(c, BvhChannel::Position(_)));
        let mut rotations = Vec::with_capacity(self.frame_count * n);
        let mut translations = Vec::with_capacity(self.frame_count);
        let mut globals = vec![Quat::IDENTITY; n];
        let cc = self.channel_count();
        for f in 0..self.frame_count {
            let vals = &self.values[f * cc..(f + 1) * cc];
            let first = rotations.len();
            for rc in &rot_channels {
                let q = rotation_from_channels(rc, vals);
                rotations.push((c * q * c_inv).normalize());
            }
            let mut t =
                if root_has_position { to_hmd2(self.translation_with(0, vals), opts) - offsets[0] } else { Vec3::ZERO };
            if !folded.is_empty() {
                let local = &rotations[first..];
                for (i, j) in self.joints.iter().enumerate() {
                    globals[i] = match j.parent {
                        None => local[i],
                        Some(p) => globals[p] * local[i],
                    };
                }
                for &k in &folded {
                    // `k`'s ancestors form a chain, so shifting the root by the change of `k`'s
                    // translation (in the world) moves exactly `k`'s subtree and that chain.
                    let parent_rot = self.joints[k].parent.map_or(Quat::IDENTITY, |p| globals[p]);
                    t += parent_rot * (to_hmd2(self.translation_with(k, vals), opts) - offsets[k]);
                }
            }
            translations.push(t);
        }
        Motion::new(skeleton, offsets, self.fps(), rotations, translations).map_err(|e| self.data_error(e))
    }
}

/// `C`: file axes → hmd2 axes (+90° about X when converting Y up to Z up).
pub(super) fn axis_change(y_up_to_z_up: bool) -> Quat {
    if y_up_to_z_up {
        Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)
    } else {
        Quat::IDENTITY
    }
}

fn to_hmd2(v: Vec3, opts: &BvhOptions) -> Vec3 {
    let v = v * opts.unit_scale;
    if opts.y_up_to_z_up {
        // C·v exactly (no trigonometric rounding): (x, y, z) → (x, −z, y).
        Vec3::new(v.x, -v.z, v.y)
    } else {
        v
    }
}

fn rotation_from_channels(channels: &[(usize, Axis)], vals: &[f32]) -> Quat {
    match channels {
        [] => Quat::IDENTITY,
        [(i, a), (j, b), (k, c)] => {
            EulerOrder([*a, *b, *c]).to_quat([vals[*i].to_radians(), vals[*j].to_radians(), vals[*k].to_radians()])
        }
        _ => {
            channels.iter().fold(Quat::IDENTITY, |q, (i, a)| q * Quat::from_axis_angle(a.unit(), vals[*i].to_radians()))
        }
    }
}

fn skeleton_name(source: &Path) -> String {
    let name = source.file_name().map_or_else(|| source.display().to_string(), |n| n.to_string_lossy().into_owned());
    let lower = name.to_ascii_lowercase();
    for ext in [".bvh.gz", ".bvh"] {
        if lower.ends_with(ext) {
            return name[..name.len() - ext.len()].to_string();
        }
    }
    name
}

/// The hmd2 skeleton of a BVH file (see [`BvhFile::to_skeleton`]).
pub fn bvh_skeleton(file: &BvhFile, opts: &BvhOptions) -> Result<Skeleton> {
    file.to_skeleton(opts)
}

/// Reads a `.bvh`/`.bvh.gz` file and converts it to a [`Motion`] (see the module docs).
pub fn read_bvh_motion(path: &Path, opts: &BvhOptions) -> Result<Motion> {
    read_bvh(path)?.to_motion(opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::bvh::parse::tests::{parse, SMALL};
    use glam::Mat3;

    #[test]
    fn conversion_to_z_up_metres() {
        let b = parse(SMALL, "small.bvh").unwrap();
        let m = b.to_motion(&BvhOptions::default()).unwrap();
        assert_eq!(m.skeleton.name, "small");
        // Spine offset (0, 10, 0) cm, Y up → (0, 0, 0.1) m, Z up.
        assert!((m.offsets[1] - Vec3::new(0.0, 0.0, 0.1)).length() < 1e-7);
        // LeftLeg (10, -5, 0) → (0.1, 0, -0.05).
        assert!((m.offsets[3] - Vec3::new(0.1, 0.0, -0.05)).length() < 1e-7);
        // Frame 0: root at (1, 90, 2) cm → (0.01, -0.02, 0.9) m.
        let g = m.global_positions();
        assert!((g[0] - Vec3::new(0.01, -0.02, 0.9)).length() < 1e-6);
        assert!((g[2] - Vec3::new(0.01, -0.02, 1.2)).length() < 1e-6);
        // Every frame, every joint: hmd2 FK = C · (file FK) · scale.
        for f in 0..b.frames() {
            let reference = b.file_positions(f);
            for (j, r) in reference.iter().enumerate() {
                let expect = Vec3::new(r.x as f32, -r.z as f32, r.y as f32) * 0.01;
                assert!((g[f * 5 + j] - expect).length() < 1e-6, "frame {f} joint {j}");
            }
        }
        // Frame 1: root Zrotation 90° in the Y-up file is a rotation about hmd2's −Y.
        let r = m.frame_rotations(1)[0];
        let expect = Quat::from_rotation_y(-std::f32::consts::FRAC_PI_2);
        assert!(crate::rotation::angle_between_rad(r, expect) < 1e-5);
        // Without the axis change, the rotation stays about Z.
        let raw = b.to_motion(&BvhOptions { unit_scale: 1.0, y_up_to_z_up: false }).unwrap();
        let r = raw.frame_rotations(1)[0];
        assert!(crate::rotation::angle_between_rad(r, Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)) < 1e-5);
        assert_eq!(raw.offsets[1], Vec3::new(0.0, 10.0, 0.0));
    }

    #[test]
    fn conjugation_matches_matrix_form() {
        // R' = C R Cᵀ with C = Rx(90°).
        let c = Mat3::from_rotation_x(std::f32::consts::FRAC_PI_2);
        let r = Mat3::from_euler(glam::EulerRot::ZXY, 0.3, -0.4, 1.2);
        let q = axis_change(true) * Quat::from_mat3(&r) * axis_change(true).conjugate();
        let m = c * r * c.transpose();
        assert!((Mat3::from_quat(q) - m).to_cols_array().iter().all(|v| v.abs() < 1e-5));
        assert!(
            (c * Vec3::new(1.0, 2.0, 3.0) - to_hmd2(Vec3::new(100.0, 200.0, 300.0), &BvhOptions::default())).length()
                < 1e-5
        );
    }

    #[test]
    fn folds_a_moving_child_of_a_dummy_root() {
        // A Bandai-Namco-like file: a static dummy root whose only child carries the translation.
        let text = "HIERARCHY
ROOT joint_Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Hips
  {
    OFFSET 3 93 -450
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0 50 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 0 0
      }
    }
    JOINT Leg
    {
      OFFSET 0 -50 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 0 0 0 0 0 1 90 -2 0 0 0 0 50 0 0 0 0 0 -50 0 0 0 0
0 0 0 0 0 0 5 92 -4 90 0 0 0 50 0 0 30 0 0 -50 0 0 0 0
0 0 0 10 0 0 9 80 40 20 30 40 0 50 0 10 0 0 0 -50 0 0 0 0
";
        let b = parse(text, "dummy.bvh").unwrap();
        assert!(b.translation_deviation(1) > 400.0);
        assert!(b.translation_deviation(2) < 1e-6);
        let m = b.to_motion(&BvhOptions::default()).unwrap();
        // The folded joint's bone is its first-frame translation (1, 90, -2) cm, not its OFFSET.
        assert!((m.offsets[1] - Vec3::new(0.01, 0.02, 0.9)).length() < 1e-6);
        let g = m.global_positions();
        for f in 0..3 {
            let reference = b.file_positions(f);
            for j in 1..4 {
                let r = reference[j];
                let expect = Vec3::new(r.x as f32, -r.z as f32, r.y as f32) * 0.01;
                assert!((g[f * 4 + j] - expect).length() < 1e-5, "frame {f} joint {j}: {} vs {expect}", g[f * 4 + j]);
            }
        }
        // Frame 0: the dummy root is where the file has it.
        assert!(g[0].length() < 1e-6);
    }
}
