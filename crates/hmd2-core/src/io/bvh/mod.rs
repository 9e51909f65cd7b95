//! BVH (Biovision Hierarchy) reading and writing, any hierarchy (docs/design.md §3.5).
//!
//! ## What is read
//! `HIERARCHY`, one `ROOT`, nested `JOINT`s and `End Site`s in braces, each with an `OFFSET` and
//! (joints) a `CHANNELS n …` list of any of `Xposition Yposition Zposition Xrotation Yrotation
//! Zrotation` in any order (Bandai-Namco: 6 on every joint; MVN: 6 on the root, 3 elsewhere); then
//! `MOTION`, `Frames: N`, `Frame Time: dt` and N lines of one frame each, the values in hierarchy
//! order, angles in degrees. Keywords are matched case-insensitively; a joint name is the rest of
//! its line (so names may hold spaces). [`BvhFile`] keeps all of it raw: file units, file axes,
//! degrees, channel lists as written.
//!
//! ## Conversion to hmd2, at the boundary ([`BvhOptions`])
//! - **Units**: metres = file value × `unit_scale` (default 0.01: centimetres).
//! - **Axes**: with `y_up_to_z_up` (default) every vector goes through `C`, the rotation of +90°
//!   about X: `(x, y, z) → (x, −z, y)`; offsets become `C·o`, rotations `C·R·Cᵀ`. The whole body
//!   is thus turned as a rigid object, so global positions are `C·p` and the file's up (+Y) is +Z.
//! - **Rotations**: a joint's rotation channels apply in the order written, `Zrotation Xrotation
//!   Yrotation` meaning `R = Rz·Rx·Ry` ([`EulerOrder`]); a joint without rotation channels has the
//!   identity.
//! - **Position channels** replace the joint's `OFFSET` as its translation (the usual reading, and
//!   what Bandai-Namco's files mean: their translation channels repeat the offsets). The root's
//!   become the motion's root translation, `root_translation = C·p·scale − offset_root`, so forward
//!   kinematics puts the root where the file does.
//! - **Non-root position channels.** [`Motion`] has fixed bone offsets and one translation per
//!   frame, so **bone offsets come from `OFFSET`** and a non-root joint's position channels are
//!   ignored. That is exact when they equal the `OFFSET`: in Bandai-Namco every joint below `Hips`
//!   repeats its offset to within 1e-4 cm (a test checks every clip). The one case that is not
//!   ignored is a joint whose translation really moves (by more than [`FOLD_TOLERANCE_M`]) and whose
//!   every ancestor has a single child — Bandai-Namco's `Hips` under the dummy `joint_Root`, which
//!   stays at the origin while `Hips` carries the body's translation (its `OFFSET` is a
//!   capture-session position, −4.5 m to +4.5 m away and different per clip). Such a joint is
//!   **folded into the root translation**: its bone offset is its translation in the first frame,
//!   and each frame the root moves by the change, rotated into the world by the joint's parent.
//!   Everything from that joint down is then exact; its ancestors (the dummy root) move rigidly
//!   with it instead of standing still, which is the only difference from the file.
//! - **Frame rate**: `1 / Frame Time`, snapped to the nearest integer when within 0.01 % of it
//!   (`0.0333333` → 30, `0.016667` → 60), because files round the frame time.
//! - The skeleton's `head_frame` is the identity; `End Site`s are not joints (they are kept in
//!   [`BvhFile`] and written back by [`write_bvh_file`]).
//!
//! ## Writing
//! [`write_bvh`] writes any [`Motion`] back to file conventions (`C⁻¹`, `1/unit_scale`), with the
//! root's channels `Xposition Yposition Zposition Zrotation Xrotation Yrotation` and every other
//! joint's `Zrotation Xrotation Yrotation` (Bandai-Namco's rotation order), a zero-length `End Site`
//! on each leaf, and joints in depth-first order (children in index order, which keeps the order of
//! every BVH-read skeleton and of xsens23). [`bvh_from_motion_with_layout`] instead keeps a template
//! file's channel lists and end sites; [`write_bvh_file`] writes a [`BvhFile`] as it is (numbers in
//! their shortest exact form, so a read → write → read of a [`BvhFile`] is lossless).
//!
//! ## Files
//! This file holds the data types ([`BvhFile`], [`BvhJoint`], [`BvhChannel`], the options);
//! `parse.rs` turns text into a [`BvhFile`] ([`parse_bvh`], [`read_bvh`]), `convert.rs` turns a
//! [`BvhFile`] into hmd2's [`Motion`] and [`Skeleton`] ([`BvhFile::to_motion`], [`read_bvh_motion`]),
//! and `write.rs` goes back ([`bvh_from_motion`], [`write_bvh`], [`write_bvh_file`]). Imports point
//! one way: the three import this file (which only re-exports them), convert imports parse (to
//! read files) and write imports convert (the axis change); nothing imports back.
//!
//! [`Motion`]: crate::motion::Motion
//! [`Skeleton`]: crate::skeleton::Skeleton
//! [`EulerOrder`]: crate::rotation::EulerOrder

mod convert;
mod parse;
mod write;

use std::path::PathBuf;

use glam::Vec3;

use crate::error::{Error, ErrorKind, Result};
use crate::rotation::Axis;

pub use convert::{bvh_skeleton, read_bvh_motion};
pub use parse::{parse_bvh, parse_bvh_with, read_bvh};
pub use write::{
    bvh_from_motion, bvh_from_motion_with_layout, write_bvh, write_bvh_file, write_bvh_file_to, write_bvh_to,
};

/// A non-root joint's translation channels must move by more than this (metres, after
/// `unit_scale`) before they count as motion rather than rounding noise (see the module docs).
pub const FOLD_TOLERANCE_M: f32 = 1e-5;

/// How a BVH file maps to hmd2's conventions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhOptions {
    /// Metres per file unit (0.01 for centimetres, 1.0 for metres).
    pub unit_scale: f32,
    /// Turn a Y-up file into hmd2's Z-up world (`C` = +90° about X, `(x, y, z) → (x, −z, y)`).
    pub y_up_to_z_up: bool,
}

impl Default for BvhOptions {
    /// Centimetres, Y up (Bandai-Namco, MVN and most BVH exporters).
    fn default() -> Self {
        Self { unit_scale: 0.01, y_up_to_z_up: true }
    }
}

/// How a [`Motion`](crate::motion::Motion) is written to BVH: the inverse of [`BvhOptions`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhWriteOptions {
    /// Metres per file unit: file value = metres / `unit_scale` (0.01 writes centimetres).
    pub unit_scale: f32,
    /// Turn hmd2's Z-up world back into a Y-up file (`C⁻¹`: `(x, y, z) → (x, z, −y)`).
    pub z_up_to_y_up: bool,
}

impl Default for BvhWriteOptions {
    /// Centimetres, Y up: what [`BvhOptions::default`] reads back.
    fn default() -> Self {
        Self { unit_scale: 0.01, z_up_to_y_up: true }
    }
}

impl BvhWriteOptions {
    /// The read options that undo these write options.
    pub fn read_options(&self) -> BvhOptions {
        BvhOptions { unit_scale: self.unit_scale, y_up_to_z_up: self.z_up_to_y_up }
    }
}

/// One BVH channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BvhChannel {
    /// `Xposition`, `Yposition`, `Zposition`: translation along a file axis, file units.
    Position(Axis),
    /// `Xrotation`, `Yrotation`, `Zrotation`: rotation about a file axis, degrees.
    Rotation(Axis),
}

impl BvhChannel {
    /// Parses a channel name, case-insensitively.
    pub fn parse(s: &str) -> Option<Self> {
        let axis = match s.as_bytes().first()?.to_ascii_lowercase() {
            b'x' => Axis::X,
            b'y' => Axis::Y,
            b'z' => Axis::Z,
            _ => return None,
        };
        let rest = &s[1..];
        if rest.eq_ignore_ascii_case("position") {
            Some(BvhChannel::Position(axis))
        } else if rest.eq_ignore_ascii_case("rotation") {
            Some(BvhChannel::Rotation(axis))
        } else {
            None
        }
    }

    /// The channel's name as BVH writes it.
    pub fn name(self) -> &'static str {
        match self {
            BvhChannel::Position(Axis::X) => "Xposition",
            BvhChannel::Position(Axis::Y) => "Yposition",
            BvhChannel::Position(Axis::Z) => "Zposition",
            BvhChannel::Rotation(Axis::X) => "Xrotation",
            BvhChannel::Rotation(Axis::Y) => "Yrotation",
            BvhChannel::Rotation(Axis::Z) => "Zrotation",
        }
    }
}

/// One joint of a BVH hierarchy, raw (file units, file axes).
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// The joint's name (the rest of its `ROOT`/`JOINT` line).
    pub name: String,
    /// Index of the parent joint, `None` for the root. Parents come before their children.
    pub parent: Option<usize>,
    /// `OFFSET` as written: file units, in the parent's frame.
    pub offset: Vec3,
    /// `CHANNELS` as written, in order.
    pub channels: Vec<BvhChannel>,
    /// `OFFSET`s of the `End Site`s directly below this joint.
    pub end_sites: Vec<Vec3>,
    /// Index of this joint's first channel within a frame's values.
    pub first_channel: usize,
}

/// A BVH file as written: the hierarchy and every frame's channel values (degrees, file units).
#[derive(Debug, Clone, PartialEq)]
pub struct BvhFile {
    /// The file it came from (used in error messages).
    pub source: PathBuf,
    /// Joints in file order (depth-first), parents first.
    pub joints: Vec<BvhJoint>,
    /// `Frame Time`, seconds.
    pub frame_time: f64,
    /// Number of frames.
    pub frame_count: usize,
    /// `frame_count × channel_count()` values, frame-major, in hierarchy order.
    pub values: Vec<f32>,
}

impl BvhFile {
    /// Total number of channels of one frame.
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Number of frames (`Frames:`).
    pub fn frames(&self) -> usize {
        self.frame_count
    }

    /// The channel values of frame `f`.
    pub fn frame(&self, f: usize) -> &[f32] {
        let c = self.channel_count();
        &self.values[f * c..(f + 1) * c]
    }

    /// Frames per second: `1 / frame_time`, snapped to the nearest integer when within 0.01 %.
    pub fn fps(&self) -> f64 {
        let fps = 1.0 / self.frame_time;
        let r = fps.round();
        if r > 0.0 && (fps - r).abs() <= 1e-4 * fps {
            r
        } else {
            fps
        }
    }

    /// Index of the joint called `name`, if any.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The joint's translation in frame `f` (file units, parent frame): its `OFFSET` with the axes
    /// that have position channels replaced by the channel values.
    pub fn translation_at(&self, joint: usize, f: usize) -> Vec3 {
        self.translation_with(joint, self.frame(f))
    }

    /// [`BvhFile::translation_at`] with the frame's values given (no O(joints) channel count).
    pub(crate) fn translation_with(&self, joint: usize, vals: &[f32]) -> Vec3 {
        let j = &self.joints[joint];
        let mut t = j.offset;
        for (k, ch) in j.channels.iter().enumerate() {
            if let BvhChannel::Position(a) = ch {
                t[a.index()] = vals[j.first_channel + k];
            }
        }
        t
    }

    /// Largest difference, over frames and axes, between a joint's position channels and its
    /// `OFFSET` (file units); 0 for a joint without position channels.
    pub fn translation_deviation(&self, joint: usize) -> f32 {
        self.deviation_with(joint, self.channel_count())
    }

    /// [`BvhFile::translation_deviation`] with the channel count given.
    pub(crate) fn deviation_with(&self, joint: usize, c: usize) -> f32 {
        let j = &self.joints[joint];
        let mut worst = 0.0f32;
        for (k, ch) in j.channels.iter().enumerate() {
            if let BvhChannel::Position(a) = ch {
                let o = j.offset[a.index()];
                for f in 0..self.frame_count {
                    worst = worst.max((self.values[f * c + j.first_channel + k] - o).abs());
                }
            }
        }
        worst
    }

    /// Joint positions of frame `f` by FK in the **file's own conventions** (file units and axes,
    /// f64): `G_j = G_p · T(translation) · R(channels)`. Independent of the conversion to hmd2
    /// (it is what the tests check that conversion against), and handy to compare with other
    /// BVH tools.
    pub fn file_positions(&self, f: usize) -> Vec<glam::DVec3> {
        use glam::{DMat3, DVec3};
        let mut rot: Vec<DMat3> = Vec::with_capacity(self.joints.len());
        let mut pos: Vec<DVec3> = Vec::with_capacity(self.joints.len());
        let vals = self.frame(f);
        for (i, j) in self.joints.iter().enumerate() {
            let mut r = DMat3::IDENTITY;
            for (k, ch) in j.channels.iter().enumerate() {
                if let BvhChannel::Rotation(a) = ch {
                    let ang = (vals[j.first_channel + k] as f64).to_radians();
                    r *= match a {
                        Axis::X => DMat3::from_rotation_x(ang),
                        Axis::Y => DMat3::from_rotation_y(ang),
                        Axis::Z => DMat3::from_rotation_z(ang),
                    };
                }
            }
            let t = self.translation_with(i, vals).as_dvec3();
            match j.parent {
                None => {
                    rot.push(r);
                    pos.push(t);
                }
                Some(p) => {
                    pos.push(pos[p] + rot[p] * t);
                    rot.push(rot[p] * r);
                }
            }
        }
        pos
    }

    /// Checks the invariants the converters and the writer rely on: one root at index 0, parents
    /// first, consistent channel offsets, `frame_count × channel_count` values, finite numbers.
    pub fn validate(&self) -> Result<()> {
        let what = || format!("BVH {}", self.source.display());
        if self.joints.is_empty() {
            return Err(Error::invalid(what(), ErrorKind::Empty, "no joints"));
        }
        let mut first = 0;
        for (i, j) in self.joints.iter().enumerate() {
            match j.parent {
                None if i != 0 => {
                    return Err(Error::invalid(
                        what(),
                        ErrorKind::Shape,
                        format!("joint `{}` is a second root", j.name),
                    ))
                }
                Some(p) if p >= i => {
                    return Err(Error::invalid(
                        what(),
                        ErrorKind::Shape,
                        format!("joint `{}` has parent {p}, which does not come before it", j.name),
                    ))
                }
                _ => {}
            }
            if j.first_channel != first {
                return Err(Error::invalid(
                    what(),
                    ErrorKind::Shape,
                    format!("joint `{}` starts at channel {}, expected {first}", j.name, j.first_channel),
                ));
            }
            first += j.channels.len();
            if !j.offset.is_finite() || j.end_sites.iter().any(|e| !e.is_finite()) {
                return Err(Error::invalid(what(), ErrorKind::NotFinite, format!("offset of joint `{}`", j.name)));
            }
        }
        if self.frame_count.checked_mul(first) != Some(self.values.len()) {
            return Err(Error::invalid(
                what(),
                ErrorKind::Shape,
                format!("{} values for {} frames of {first} channels", self.values.len(), self.frame_count),
            ));
        }
        if let Some(i) = self.values.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(what(), ErrorKind::NotFinite, format!("value {i} is {}", self.values[i])));
        }
        if !(self.frame_time.is_finite() && self.frame_time > 0.0) {
            return Err(Error::invalid(what(), ErrorKind::NotFinite, format!("frame time {}", self.frame_time)));
        }
        Ok(())
    }
}

/// `Axis` as a vector index.
trait AxisIndex {
    fn index(self) -> usize;
}

impl AxisIndex for Axis {
    fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}
