//! BVH (Biovision Hierarchy) reading and writing, any hierarchy (DESIGN.md §3.5).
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

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};

use crate::error::{Error, ErrorKind, Location, Result};
use crate::io::open_maybe_gz;
use crate::motion::Motion;
use crate::rotation::{Axis, EulerOrder};
use crate::skeleton::{Joint, Skeleton};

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

/// How a [`Motion`] is written to BVH: the inverse of [`BvhOptions`].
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

    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The joint's translation in frame `f` (file units, parent frame): its `OFFSET` with the axes
    /// that have position channels replaced by the channel values.
    pub fn translation_at(&self, joint: usize, f: usize) -> Vec3 {
        let j = &self.joints[joint];
        let vals = self.frame(f);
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
        let j = &self.joints[joint];
        let c = self.channel_count();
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

    /// Checks the invariants the converters and the writer rely on: one root at index 0, parents
    /// first, consistent channel offsets, `frame_count × channel_count` values, finite numbers.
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
            let t = self.translation_at(i, f).as_dvec3();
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

    /// Bone offsets in metres (hmd2 axes) and the joints folded into the root translation (see the
    /// module docs).
    fn plan(&self, opts: &BvhOptions) -> (Vec<Vec3>, Vec<usize>) {
        let n = self.joints.len();
        let mut child_count = vec![0usize; n];
        for j in &self.joints {
            if let Some(p) = j.parent {
                child_count[p] += 1;
            }
        }
        let on_single_chain = |mut j: usize| {
            while let Some(p) = self.joints[j].parent {
                if child_count[p] != 1 {
                    return false;
                }
                j = p;
            }
            true
        };
        let mut offsets = Vec::with_capacity(n);
        let mut folded = Vec::new();
        for (i, j) in self.joints.iter().enumerate() {
            let moves = j.parent.is_some()
                && self.frame_count > 0
                && self.translation_deviation(i) * opts.unit_scale.abs() > FOLD_TOLERANCE_M;
            if moves && on_single_chain(i) {
                folded.push(i);
                offsets.push(to_hmd2(self.translation_at(i, 0), opts));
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
        for f in 0..self.frame_count {
            let vals = self.frame(f);
            let first = rotations.len();
            for rc in &rot_channels {
                let q = rotation_from_channels(rc, vals);
                rotations.push((c * q * c_inv).normalize());
            }
            let mut t =
                if root_has_position { to_hmd2(self.translation_at(0, f), opts) - offsets[0] } else { Vec3::ZERO };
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
                    t += parent_rot * (to_hmd2(self.translation_at(k, f), opts) - offsets[k]);
                }
            }
            translations.push(t);
        }
        Motion::new(skeleton, offsets, self.fps(), rotations, translations).map_err(|e| self.data_error(e))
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

/// `C`: file axes → hmd2 axes (+90° about X when converting Y up to Z up).
fn axis_change(y_up_to_z_up: bool) -> Quat {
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

fn to_file(v: Vec3, opts: &BvhWriteOptions) -> Vec3 {
    let v = if opts.z_up_to_y_up { Vec3::new(v.x, v.z, -v.y) } else { v };
    v / opts.unit_scale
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

// ---------------------------------------------------------------------------------------------
// Parsing

/// Whitespace tokens with their line numbers.
struct Lexer<'a> {
    lines: std::str::Lines<'a>,
    /// 1-based line of the last token returned (0 before the first).
    line: u64,
    /// The unread part of the current line.
    rest: &'a str,
}

impl<'a> Lexer<'a> {
    fn new(text: &'a str) -> Self {
        Self { lines: text.lines(), line: 0, rest: "" }
    }

    fn token(&mut self) -> Option<&'a str> {
        loop {
            let t = self.rest.trim_start();
            if !t.is_empty() {
                let end = t.find(char::is_whitespace).unwrap_or(t.len());
                let (tok, rest) = t.split_at(end);
                self.rest = rest;
                return Some(tok);
            }
            self.rest = self.lines.next()?;
            self.line += 1;
        }
    }

    /// The rest of the current line, trimmed, consumed.
    fn rest_of_line(&mut self) -> &'a str {
        let r = self.rest.trim();
        self.rest = "";
        r
    }
}

struct Parser<'a> {
    lx: Lexer<'a>,
    path: &'a Path,
}

impl<'a> Parser<'a> {
    fn err(&self, kind: ErrorKind, detail: impl Into<String>) -> Error {
        Error::data(self.path, Location::Line(self.lx.line.max(1)), kind, detail)
    }

    fn need(&mut self, what: &str) -> Result<&'a str> {
        self.lx.token().ok_or_else(|| self.err(ErrorKind::Truncated, format!("the file ends where {what} should be")))
    }

    fn number(&mut self, what: &str) -> Result<f32> {
        let tok = self.need(what)?;
        let v: f32 =
            tok.parse().map_err(|_| self.err(ErrorKind::Syntax, format!("{what}: `{tok}` is not a number")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(ErrorKind::NotFinite, format!("{what} is {tok}")))
        }
    }

    /// A joint name after `ROOT`/`JOINT`: the rest of the line, with a trailing `{` split off.
    fn joint_name(&mut self, keyword: &str) -> Result<(String, bool)> {
        let mut name = self.lx.rest_of_line();
        let brace = name.ends_with('{');
        if brace {
            name = name[..name.len() - 1].trim_end();
        }
        if name.is_empty() || name.contains(['{', '}']) {
            return Err(self.err(ErrorKind::Syntax, format!("{keyword} needs a joint name on its line")));
        }
        Ok((name.to_string(), brace))
    }
}

/// An open `{ … }` block of the hierarchy.
struct Block {
    /// The joint, or `None` for an `End Site` (whose parent joint is `end_site_of`).
    joint: Option<usize>,
    end_site_of: usize,
    opened_at: u64,
    offset: Option<Vec3>,
}

/// Parses BVH text. `source` names the file in error messages and becomes [`BvhFile::source`].
pub fn parse_bvh(text: &str, source: &Path) -> Result<BvhFile> {
    let mut p = Parser { lx: Lexer::new(text), path: source };
    match p.lx.token() {
        None => return Err(Error::data(source, Location::Whole, ErrorKind::Empty, "the file is empty")),
        Some(t) if t.eq_ignore_ascii_case("HIERARCHY") => {}
        Some(t) => return Err(p.err(ErrorKind::Syntax, format!("expected HIERARCHY, found `{t}`"))),
    }
    let joints = parse_hierarchy(&mut p)?;
    let (frame_count, frame_time) = parse_motion_header(&mut p)?;
    let channels: usize = joints.iter().map(|j| j.channels.len()).sum();
    let values = parse_frames(&mut p, frame_count, channels, text.len())?;
    Ok(BvhFile { source: source.to_path_buf(), joints, frame_time, frame_count, values })
}

fn parse_hierarchy(p: &mut Parser<'_>) -> Result<Vec<BvhJoint>> {
    let mut joints: Vec<BvhJoint> = Vec::new();
    // A header (ROOT, JOINT, End Site) read and waiting for its `{`: (joint or None, parent).
    let mut pending: Option<(Option<usize>, usize)>;
    let mut stack: Vec<Block> = Vec::new();
    let mut channel_total = 0usize;

    match p.lx.token() {
        Some(t) if t.eq_ignore_ascii_case("ROOT") => {}
        Some(t) => return Err(p.err(ErrorKind::Syntax, format!("expected ROOT, found `{t}`"))),
        None => return Err(p.err(ErrorKind::Truncated, "the file ends after HIERARCHY")),
    }
    let (name, brace) = p.joint_name("ROOT")?;
    joints.push(BvhJoint {
        name,
        parent: None,
        offset: Vec3::ZERO,
        channels: Vec::new(),
        end_sites: Vec::new(),
        first_channel: 0,
    });
    pending = Some((Some(0), 0));
    if brace {
        stack.push(Block { joint: Some(0), end_site_of: 0, opened_at: p.lx.line, offset: None });
        pending = None;
    }

    loop {
        let Some(tok) = p.lx.token() else {
            let detail = match stack.last() {
                Some(b) => format!(
                    "the file ends inside the block of `{}` opened at line {}: missing `}}`",
                    block_name(&joints, b),
                    b.opened_at
                ),
                None => "the file ends before the `{` of the root".to_string(),
            };
            return Err(p.err(ErrorKind::Truncated, detail));
        };
        if let Some((joint, parent)) = pending.take() {
            if tok != "{" {
                return Err(p.err(ErrorKind::Syntax, format!("expected `{{`, found `{tok}`")));
            }
            stack.push(Block { joint, end_site_of: parent, opened_at: p.lx.line, offset: None });
            continue;
        }
        let Some(top) = stack.last_mut() else {
            return Err(p.err(ErrorKind::Syntax, format!("unexpected `{tok}` outside the hierarchy")));
        };
        let upper = tok.to_ascii_uppercase();
        match upper.as_str() {
            "}" => {
                let b = stack.pop().ok_or_else(|| p.err(ErrorKind::Syntax, "unbalanced `}`"))?;
                let Some(offset) = b.offset else {
                    return Err(p.err(ErrorKind::Missing, format!("`{}` has no OFFSET", block_name(&joints, &b))));
                };
                match b.joint {
                    Some(j) => joints[j].offset = offset,
                    None => joints[b.end_site_of].end_sites.push(offset),
                }
                if stack.is_empty() {
                    break;
                }
            }
            "OFFSET" => {
                if top.offset.is_some() {
                    return Err(p.err(ErrorKind::Syntax, "a second OFFSET in one block"));
                }
                let owner = block_name(&joints, top);
                let what = format!("OFFSET of `{owner}`");
                top.offset = Some(Vec3::new(p.number(&what)?, p.number(&what)?, p.number(&what)?));
            }
            "CHANNELS" => {
                let Some(j) = top.joint else {
                    return Err(p.err(ErrorKind::Syntax, "CHANNELS inside an End Site"));
                };
                if !joints[j].channels.is_empty() {
                    return Err(p.err(ErrorKind::Syntax, format!("a second CHANNELS for `{}`", joints[j].name)));
                }
                let tok = p.need("the channel count")?;
                let count: usize = tok
                    .parse()
                    .map_err(|_| p.err(ErrorKind::Syntax, format!("channel count `{tok}` is not a whole number")))?;
                for _ in 0..count {
                    let name = p.need("a channel name")?;
                    let ch = BvhChannel::parse(name)
                        .ok_or_else(|| p.err(ErrorKind::Syntax, format!("unknown channel `{name}`")))?;
                    joints[j].channels.push(ch);
                }
                joints[j].first_channel = channel_total;
                channel_total += count;
            }
            "JOINT" => {
                let Some(parent) = top.joint else {
                    return Err(p.err(ErrorKind::Syntax, "JOINT inside an End Site"));
                };
                let (name, brace) = p.joint_name("JOINT")?;
                let idx = joints.len();
                joints.push(BvhJoint {
                    name,
                    parent: Some(parent),
                    offset: Vec3::ZERO,
                    channels: Vec::new(),
                    end_sites: Vec::new(),
                    first_channel: channel_total,
                });
                if brace {
                    stack.push(Block { joint: Some(idx), end_site_of: parent, opened_at: p.lx.line, offset: None });
                } else {
                    pending = Some((Some(idx), parent));
                }
            }
            "END" => {
                let Some(owner) = top.joint else {
                    return Err(p.err(ErrorKind::Syntax, "End Site inside an End Site"));
                };
                let rest = p.lx.rest_of_line();
                let (site, brace) = match rest.strip_suffix('{') {
                    Some(s) => (s.trim(), true),
                    None => (rest, false),
                };
                if !site.eq_ignore_ascii_case("Site") {
                    return Err(p.err(ErrorKind::Syntax, format!("expected `End Site`, found `End {rest}`")));
                }
                if brace {
                    stack.push(Block { joint: None, end_site_of: owner, opened_at: p.lx.line, offset: None });
                } else {
                    pending = Some((None, owner));
                }
            }
            "MOTION" => {
                let b = stack.last().map(|b| (block_name(&joints, b), b.opened_at)).unwrap_or_default();
                return Err(p.err(
                    ErrorKind::Truncated,
                    format!(
                        "MOTION begins with {} block(s) still open (`{}` opened at line {}): missing `}}`",
                        stack.len(),
                        b.0,
                        b.1
                    ),
                ));
            }
            "{" => return Err(p.err(ErrorKind::Syntax, "unexpected `{`")),
            "ROOT" => return Err(p.err(ErrorKind::Syntax, "ROOT inside the hierarchy")),
            _ => return Err(p.err(ErrorKind::Syntax, format!("unknown keyword `{tok}`"))),
        }
    }
    Ok(joints)
}

fn block_name(joints: &[BvhJoint], b: &Block) -> String {
    match b.joint {
        Some(j) => joints[j].name.clone(),
        None => format!("End Site of {}", joints[b.end_site_of].name),
    }
}

fn parse_motion_header(p: &mut Parser<'_>) -> Result<(usize, f64)> {
    match p.lx.token() {
        Some(t) if t.eq_ignore_ascii_case("MOTION") => {}
        Some(t) if t.eq_ignore_ascii_case("ROOT") => {
            return Err(p.err(ErrorKind::Syntax, "more than one ROOT is not supported"))
        }
        Some(t) => return Err(p.err(ErrorKind::Syntax, format!("expected MOTION after the hierarchy, found `{t}`"))),
        None => return Err(p.err(ErrorKind::Truncated, "the file ends before MOTION")),
    }
    // `Frames: N` (or `Frames : N`).
    let t = p.need("`Frames:`")?;
    if t.eq_ignore_ascii_case("Frames") {
        if p.need("`:`")? != ":" {
            return Err(p.err(ErrorKind::Syntax, "expected `Frames:`"));
        }
    } else if !t.eq_ignore_ascii_case("Frames:") {
        return Err(p.err(ErrorKind::Syntax, format!("expected `Frames:`, found `{t}`")));
    }
    let t = p.need("the frame count")?;
    let frames: usize =
        t.parse().map_err(|_| p.err(ErrorKind::Syntax, format!("frame count `{t}` is not a whole number")))?;
    // `Frame Time: dt`.
    let t = p.need("`Frame Time:`")?;
    if !t.eq_ignore_ascii_case("Frame") {
        return Err(p.err(ErrorKind::Syntax, format!("expected `Frame Time:`, found `{t}`")));
    }
    let t = p.need("`Time:`")?;
    if t.eq_ignore_ascii_case("Time") {
        if p.need("`:`")? != ":" {
            return Err(p.err(ErrorKind::Syntax, "expected `Frame Time:`"));
        }
    } else if !t.eq_ignore_ascii_case("Time:") {
        return Err(p.err(ErrorKind::Syntax, format!("expected `Frame Time:`, found `Frame {t}`")));
    }
    let t = p.need("the frame time")?;
    let dt: f64 = t.parse().map_err(|_| p.err(ErrorKind::Syntax, format!("frame time `{t}` is not a number")))?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(p.err(ErrorKind::NotFinite, format!("frame time {t} gives no frame rate")));
    }
    let rest = p.lx.rest_of_line();
    if !rest.is_empty() {
        return Err(p.err(ErrorKind::Syntax, format!("unexpected `{rest}` after the frame time")));
    }
    Ok((frames, dt))
}

fn parse_frames(p: &mut Parser<'_>, frames: usize, channels: usize, text_len: usize) -> Result<Vec<f32>> {
    // Never trust the header's count for the allocation: a value takes at least 2 bytes of text.
    let expected = frames.saturating_mul(channels);
    let mut values = Vec::with_capacity(expected.min(text_len / 2 + 1));
    if channels == 0 {
        return Ok(values);
    }
    let mut read = 0usize;
    for line in p.lx.lines.by_ref() {
        p.lx.line += 1;
        let line_no = p.lx.line;
        let err = |kind, detail: String| Error::data(p.path, Location::Line(line_no), kind, detail);
        if line.trim().is_empty() {
            continue;
        }
        if read == frames {
            return Err(err(ErrorKind::Shape, format!("more frame lines than `Frames: {frames}`")));
        }
        let start = values.len();
        for tok in line.split_ascii_whitespace() {
            if values.len() - start == channels {
                return Err(err(ErrorKind::Shape, format!("frame {read} has more than {channels} values")));
            }
            let v: f32 =
                tok.parse().map_err(|_| err(ErrorKind::Syntax, format!("frame {read}: `{tok}` is not a number")))?;
            if !v.is_finite() {
                return Err(err(
                    ErrorKind::NotFinite,
                    format!("frame {read}: value {} is {tok}", values.len() - start),
                ));
            }
            values.push(v);
        }
        let got = values.len() - start;
        if got < channels {
            return Err(err(
                ErrorKind::Truncated,
                format!("frame {read} has {got} values, the hierarchy has {channels} channels"),
            ));
        }
        read += 1;
    }
    if read < frames {
        return Err(Error::data(
            p.path,
            Location::Line(p.lx.line + 1),
            ErrorKind::Truncated,
            format!("`Frames: {frames}` but the file ends after {read} frames"),
        ));
    }
    Ok(values)
}

/// Reads a `.bvh` or `.bvh.gz` file as written.
pub fn read_bvh(path: &Path) -> Result<BvhFile> {
    let mut bytes = Vec::new();
    open_maybe_gz(path)?.read_to_end(&mut bytes).map_err(|e| Error::io(path, e))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() as u64 + 1;
        Error::data(path, Location::Line(line), ErrorKind::Syntax, "the file is not UTF-8 text")
    })?;
    parse_bvh(text, path)
}

/// The hmd2 skeleton of a BVH file (see [`BvhFile::to_skeleton`]).
pub fn bvh_skeleton(file: &BvhFile, opts: &BvhOptions) -> Result<Skeleton> {
    file.to_skeleton(opts)
}

/// Reads a `.bvh`/`.bvh.gz` file and converts it to a [`Motion`] (see the module docs).
pub fn read_bvh_motion(path: &Path, opts: &BvhOptions) -> Result<Motion> {
    read_bvh(path)?.to_motion(opts)
}

// ---------------------------------------------------------------------------------------------
// Writing

/// Depth-first pre-order of a parents-first tree, children in index order.
fn depth_first(parents: &[Option<usize>]) -> Vec<usize> {
    let n = parents.len();
    let mut children = vec![Vec::new(); n];
    for (i, p) in parents.iter().enumerate() {
        if let Some(p) = p {
            children[*p].push(i);
        }
    }
    let mut order = Vec::with_capacity(n);
    let mut stack: Vec<usize> = (0..n).filter(|&i| parents[i].is_none()).rev().collect();
    while let Some(j) = stack.pop() {
        order.push(j);
        stack.extend(children[j].iter().rev());
    }
    order
}

fn check_name(what: &str, name: &str) -> Result<()> {
    if name.trim().is_empty() || name.trim() != name || name.chars().any(|c| c.is_control() || c == '{' || c == '}') {
        return Err(Error::invalid(
            what,
            ErrorKind::Syntax,
            format!("joint name {name:?} cannot be written to BVH (empty, padded, braces or control characters)"),
        ));
    }
    Ok(())
}

/// A [`BvhFile`] of a motion in the default layout (module docs): root `Xposition Yposition
/// Zposition Zrotation Xrotation Yrotation`, other joints `Zrotation Xrotation Yrotation`, a zero
/// `End Site` on each leaf, joints depth-first.
pub fn bvh_from_motion(motion: &Motion, opts: &BvhWriteOptions) -> Result<BvhFile> {
    use Axis::*;
    let skel = &motion.skeleton;
    let order = depth_first(&skel.parents());
    let mut new_index = vec![0usize; skel.len()];
    for (k, &j) in order.iter().enumerate() {
        new_index[j] = k;
    }
    let mut joints = Vec::with_capacity(order.len());
    let mut first = 0;
    for &j in &order {
        let joint = &skel.joints[j];
        check_name("BVH export", &joint.name)?;
        let channels = if joint.parent.is_none() {
            vec![
                BvhChannel::Position(X),
                BvhChannel::Position(Y),
                BvhChannel::Position(Z),
                BvhChannel::Rotation(Z),
                BvhChannel::Rotation(X),
                BvhChannel::Rotation(Y),
            ]
        } else {
            vec![BvhChannel::Rotation(Z), BvhChannel::Rotation(X), BvhChannel::Rotation(Y)]
        };
        let is_leaf = skel.children(j).next().is_none();
        let count = channels.len();
        joints.push(BvhJoint {
            name: joint.name.clone(),
            parent: joint.parent.map(|p| new_index[p]),
            offset: to_file(motion.offsets[j], opts),
            first_channel: first,
            end_sites: if is_leaf { vec![Vec3::ZERO] } else { Vec::new() },
            channels,
        });
        first += count;
    }
    let mut file = BvhFile {
        source: PathBuf::from(format!("{}.bvh", skel.name)),
        joints,
        frame_time: 1.0 / motion.fps,
        frame_count: motion.frames(),
        values: Vec::new(),
    };
    file.values = frame_values(motion, &file, &order, opts)?;
    Ok(file)
}

/// A [`BvhFile`] of a motion that keeps `template`'s channel lists, joint order and end sites
/// (e.g. to write a Bandai-Namco motion back with 6 channels on every joint). The motion's
/// skeleton must have the template's joints (same names and parents, in the same order).
/// Offsets are the motion's; position channels of non-root joints repeat them; a joint
/// without rotation channels must not rotate (else an error).
pub fn bvh_from_motion_with_layout(motion: &Motion, template: &BvhFile, opts: &BvhWriteOptions) -> Result<BvhFile> {
    let skel = &motion.skeleton;
    let what = format!("BVH export with the layout of {}", template.source.display());
    if skel.len() != template.joints.len() {
        return Err(Error::invalid(
            what,
            ErrorKind::Shape,
            format!("the motion has {} joints, the template {}", skel.len(), template.joints.len()),
        ));
    }
    for (a, b) in skel.joints.iter().zip(&template.joints) {
        if a.name != b.name || a.parent != b.parent {
            return Err(Error::invalid(
                what,
                ErrorKind::UnknownJoint,
                format!("motion joint `{}` does not match template joint `{}`", a.name, b.name),
            ));
        }
    }
    let mut joints = template.joints.clone();
    let mut first = 0;
    for (j, joint) in joints.iter_mut().enumerate() {
        joint.offset = to_file(motion.offsets[j], opts);
        joint.first_channel = first;
        first += joint.channels.len();
    }
    let mut file = BvhFile {
        source: template.source.clone(),
        joints,
        frame_time: 1.0 / motion.fps,
        frame_count: motion.frames(),
        values: Vec::new(),
    };
    let order: Vec<usize> = (0..skel.len()).collect();
    file.values = frame_values(motion, &file, &order, opts)?;
    Ok(file)
}

/// Channel values of every frame; `order[k]` is the motion joint of file joint `k`.
fn frame_values(motion: &Motion, file: &BvhFile, order: &[usize], opts: &BvhWriteOptions) -> Result<Vec<f32>> {
    let c = axis_change(opts.z_up_to_y_up);
    let c_inv = c.conjugate();
    let channels = file.channel_count();
    let mut values = Vec::with_capacity(motion.frames() * channels);
    // Per file joint: the Euler order of its rotation channels, if it has three distinct axes.
    let mut eulers = Vec::with_capacity(file.joints.len());
    for j in &file.joints {
        let axes: Vec<Axis> = j
            .channels
            .iter()
            .filter_map(|c| match c {
                BvhChannel::Rotation(a) => Some(*a),
                BvhChannel::Position(_) => None,
            })
            .collect();
        let euler = match axes.as_slice() {
            [] => None,
            [a, b, c] if a != b && b != c && a != c => Some(EulerOrder([*a, *b, *c])),
            _ => {
                return Err(Error::invalid(
                    "BVH export",
                    ErrorKind::Shape,
                    format!("joint `{}`: rotation channels {axes:?} cannot express every rotation", j.name),
                ))
            }
        };
        eulers.push(euler);
    }
    for f in 0..motion.frames() {
        let rots = motion.frame_rotations(f);
        for (k, (j, euler)) in file.joints.iter().zip(&eulers).enumerate() {
            let m = order[k];
            let q = (c_inv * rots[m] * c).normalize();
            let angles = match euler {
                Some(e) => e.from_quat(q).unwrap_or([0.0; 3]).map(f32::to_degrees),
                None => {
                    if crate::rotation::angle_between_rad(q, Quat::IDENTITY) > 1e-3 {
                        return Err(Error::invalid(
                            "BVH export",
                            ErrorKind::Shape,
                            format!("joint `{}` rotates in frame {f} but has no rotation channels", j.name),
                        ));
                    }
                    [0.0; 3]
                }
            };
            let translation = if j.parent.is_none() {
                to_file(motion.root_translations[f] + motion.offsets[m], opts)
            } else {
                to_file(motion.offsets[m], opts)
            };
            let mut r = 0;
            for ch in &j.channels {
                values.push(match ch {
                    BvhChannel::Position(a) => translation[a.index()],
                    BvhChannel::Rotation(_) => {
                        r += 1;
                        angles[r - 1]
                    }
                });
            }
        }
    }
    Ok(values)
}

/// Writes a [`BvhFile`] as it is (tabs, numbers in their shortest exact form). Joints are written
/// depth-first, their values in that order, so any parents-first joint order is written correctly.
pub fn write_bvh_file_to<W: Write>(mut w: W, file: &BvhFile) -> Result<()> {
    file.validate()?;
    let io = |e: std::io::Error| Error::io(&file.source, e);
    for j in &file.joints {
        check_name("BVH export", &j.name)?;
    }
    let parents: Vec<Option<usize>> = file.joints.iter().map(|j| j.parent).collect();
    let order = depth_first(&parents);
    let mut out = String::with_capacity(4096);
    out.push_str("HIERARCHY\n");
    // Walk depth-first, closing blocks as the depth falls.
    let depth_of = |mut j: usize| {
        let mut d = 0;
        while let Some(p) = parents[j] {
            d += 1;
            j = p;
        }
        d
    };
    let mut open: Vec<usize> = Vec::new();
    let tabs = |n: usize| "\t".repeat(n);
    let close_to = |out: &mut String, open: &mut Vec<usize>, depth: usize| {
        while open.len() > depth {
            let j = open.pop().unwrap_or_default();
            for e in &file.joints[j].end_sites {
                let d = open.len() + 1;
                out.push_str(&format!("{}End Site\n{}{{\n", tabs(d), tabs(d)));
                out.push_str(&format!("{}OFFSET {} {} {}\n", tabs(d + 1), e.x, e.y, e.z));
                out.push_str(&format!("{}}}\n", tabs(d)));
            }
            out.push_str(&format!("{}}}\n", tabs(open.len())));
        }
    };
    for &j in &order {
        let joint = &file.joints[j];
        let d = depth_of(j);
        close_to(&mut out, &mut open, d);
        let kw = if joint.parent.is_none() { "ROOT" } else { "JOINT" };
        out.push_str(&format!("{}{kw} {}\n{}{{\n", tabs(d), joint.name, tabs(d)));
        let o = joint.offset;
        out.push_str(&format!("{}OFFSET {} {} {}\n", tabs(d + 1), o.x, o.y, o.z));
        if !joint.channels.is_empty() {
            out.push_str(&format!("{}CHANNELS {}", tabs(d + 1), joint.channels.len()));
            for c in &joint.channels {
                out.push(' ');
                out.push_str(c.name());
            }
            out.push('\n');
        }
        open.push(j);
    }
    close_to(&mut out, &mut open, 0);
    out.push_str(&format!("MOTION\nFrames: {}\nFrame Time: {}\n", file.frame_count, file.frame_time));
    w.write_all(out.as_bytes()).map_err(io)?;
    let channels = file.channel_count();
    let mut line = String::with_capacity(channels * 12);
    for f in 0..file.frame_count {
        line.clear();
        let vals = &file.values[f * channels..(f + 1) * channels];
        for &j in &order {
            let joint = &file.joints[j];
            for v in &vals[joint.first_channel..joint.first_channel + joint.channels.len()] {
                if !line.is_empty() {
                    line.push(' ');
                }
                // `-0` reads back fine but looks odd; write it as 0.
                let v = if *v == 0.0 { 0.0 } else { *v };
                line.push_str(&v.to_string());
            }
        }
        line.push('\n');
        w.write_all(line.as_bytes()).map_err(io)?;
    }
    w.flush().map_err(io)
}

fn create(path: &Path) -> Result<Box<dyn Write>> {
    let f = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let w = std::io::BufWriter::with_capacity(1 << 16, f);
    if path.extension().is_some_and(|e| e == "gz") {
        Ok(Box::new(flate2::write::GzEncoder::new(w, flate2::Compression::default())))
    } else {
        Ok(Box::new(w))
    }
}

/// Writes a [`BvhFile`] to `path` (gzipped when it ends in `.gz`).
pub fn write_bvh_file(path: &Path, file: &BvhFile) -> Result<()> {
    let mut w = create(path)?;
    write_bvh_file_to(&mut w, file).map_err(|e| match e {
        Error::Io { source, .. } => Error::io(path, source),
        other => other,
    })?;
    drop(w);
    Ok(())
}

/// Writes a motion as BVH in the default layout (see [`bvh_from_motion`]).
pub fn write_bvh_to<W: Write>(w: W, motion: &Motion, opts: &BvhWriteOptions) -> Result<()> {
    write_bvh_file_to(w, &bvh_from_motion(motion, opts)?)
}

/// Writes a motion to a `.bvh` (or `.bvh.gz`) file in the default layout (see [`bvh_from_motion`]).
pub fn write_bvh(path: &Path, motion: &Motion, opts: &BvhWriteOptions) -> Result<()> {
    let mut file = bvh_from_motion(motion, opts)?;
    file.source = path.to_path_buf();
    write_bvh_file(path, &file)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Mat3, Vec3};

    const SMALL: &str = "HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0 20 0
\t\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 5 0
\t\t\t}
\t\t}
\t}
\tJOINT LeftLeg
\t{
\t\tOFFSET 10 -5 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -40 0
\t\t}
\t}
\tJOINT RightLeg
\t{
\t\tOFFSET -10 -5 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t}
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 90 2 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
1 90 2 90 0 0 30 0 0 0 45 0 10 20 30 0 0 0
";

    fn parse(text: &str, name: &str) -> Result<BvhFile> {
        parse_bvh(text, Path::new(name))
    }

    #[test]
    fn parses_hierarchy_and_frames() {
        let b = parse(SMALL, "small.bvh").unwrap();
        assert_eq!(b.joints.len(), 5);
        assert_eq!(b.joints[2].name, "Head");
        assert_eq!(b.joints[2].parent, Some(1));
        assert_eq!(b.joints[3].parent, Some(0));
        assert_eq!(b.joints[2].end_sites, vec![Vec3::new(0.0, 5.0, 0.0)]);
        assert_eq!(b.joints[3].end_sites, vec![Vec3::new(0.0, -40.0, 0.0)]);
        assert!(b.joints[4 - 1].channels.len() == 3);
        assert_eq!(b.channel_count(), 18);
        assert_eq!(b.joints[2].first_channel, 9);
        assert_eq!(b.frames(), 2);
        assert_eq!(b.fps(), 30.0);
        assert_eq!(b.frame(1)[3], 90.0);
        assert_eq!(b.joints[1].channels[0], BvhChannel::Rotation(Axis::Y));
    }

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
    fn write_read_round_trip_default_layout() {
        let b = parse(SMALL, "small.bvh").unwrap();
        let m = b.to_motion(&BvhOptions::default()).unwrap();
        let mut buf = Vec::new();
        write_bvh_to(&mut buf, &m, &BvhWriteOptions::default()).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert!(text.contains("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"), "{text}");
        let back = parse(&text, "back.bvh").unwrap();
        // Leaves get a zero end site; Head's own was not part of the motion.
        assert_eq!(back.joints[3].end_sites, vec![Vec3::ZERO]);
        let m2 = back.to_motion(&BvhOptions::default()).unwrap();
        assert_eq!(m2.frames(), 2);
        assert_eq!(m2.fps, 30.0);
        for (a, b) in m.global_positions().iter().zip(m2.global_positions()) {
            assert!((*a - b).length() < 1e-5);
        }
    }

    #[test]
    fn raw_file_round_trip_is_exact() {
        let b = parse(SMALL, "small.bvh").unwrap();
        let mut buf = Vec::new();
        write_bvh_file_to(&mut buf, &b).unwrap();
        let back = parse(std::str::from_utf8(&buf).unwrap(), "small.bvh").unwrap();
        assert_eq!(back, b);
    }

    #[test]
    fn layout_preserving_writer() {
        let b = parse(SMALL, "small.bvh").unwrap();
        let m = b.to_motion(&BvhOptions::default()).unwrap();
        let again = bvh_from_motion_with_layout(&m, &b, &BvhWriteOptions::default()).unwrap();
        assert_eq!(
            again.joints.iter().map(|j| &j.channels).collect::<Vec<_>>(),
            b.joints.iter().map(|j| &j.channels).collect::<Vec<_>>()
        );
        assert_eq!(again.joints[2].end_sites, b.joints[2].end_sites);
        let m2 = again.to_motion(&BvhOptions::default()).unwrap();
        for (a, b) in m.global_positions().iter().zip(m2.global_positions()) {
            assert!((*a - b).length() < 1e-5);
        }
        // Values come back within float noise of the original channels.
        for (x, y) in again.values.iter().zip(&b.values) {
            assert!((x - y).abs() < 1e-3, "{x} vs {y}");
        }
        // A skeleton that does not match the template is refused.
        let mut other = m.clone();
        other.skeleton.joints[1].name = "Chest".into();
        let e = bvh_from_motion_with_layout(&other, &b, &BvhWriteOptions::default()).unwrap_err();
        assert_eq!(e.kind(), Some(ErrorKind::UnknownJoint));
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

    fn assert_error(text: &str, name: &str, kind: ErrorKind, line: u64) {
        let e = parse(text, name).unwrap_err();
        assert_eq!(e.kind(), Some(kind), "{name}: {e}");
        let msg = e.to_string();
        assert!(msg.contains(name), "{msg}");
        assert!(msg.contains(&format!("line {line}:")), "{name}: expected line {line} in `{msg}`");
    }

    #[test]
    fn error_classes_name_file_and_line() {
        let lines: Vec<&str> = SMALL.lines().collect();
        let motion_line = lines.iter().position(|l| *l == "MOTION").unwrap() + 1;
        let last = lines.len() as u64;

        // Truncated: the last frame line loses values.
        let cut = SMALL.trim_end().rsplit_once(' ').unwrap().0.rsplit_once(' ').unwrap().0.to_string() + "\n";
        assert_error(&cut, "short_frame.bvh", ErrorKind::Truncated, last);
        // Truncated: fewer frames than `Frames:`.
        let fewer = SMALL.replace("Frames: 2", "Frames: 3");
        assert_error(&fewer, "fewer_frames.bvh", ErrorKind::Truncated, last + 1);
        // Truncated: the file stops inside the hierarchy.
        let inside: String = lines[..10].join("\n");
        assert_error(&inside, "cut_hierarchy.bvh", ErrorKind::Truncated, 10);
        // Truncated: a missing closing brace, found at MOTION.
        let mut no_brace = lines.clone();
        no_brace.remove(motion_line - 2);
        assert_error(&no_brace.join("\n"), "no_brace.bvh", ErrorKind::Truncated, motion_line as u64 - 1);
        // NaN value.
        let nan = SMALL.replace("1 90 2 90 0 0 30", "1 90 2 nan 0 0 30");
        assert_error(&nan, "nan.bvh", ErrorKind::NotFinite, last);
        let inf = SMALL.replace("OFFSET 0 20 0", "OFFSET 0 inf 0");
        assert_error(&inf, "inf_offset.bvh", ErrorKind::NotFinite, 12);
        // Unknown keyword.
        let unknown = SMALL.replace("\t\tOFFSET 0 10 0", "\t\tOFFSET 0 10 0\n\t\tSCALE 1 1 1");
        assert_error(&unknown, "unknown.bvh", ErrorKind::Syntax, 9);
        // Bad numbers.
        let bad = SMALL.replace("1 90 2 0 0 0", "1 9o 2 0 0 0");
        assert_error(&bad, "bad_number.bvh", ErrorKind::Syntax, last - 1);
        let bad_offset = SMALL.replace("OFFSET 10 -5 0", "OFFSET 10 -5");
        assert_error(&bad_offset, "bad_offset.bvh", ErrorKind::Syntax, 23);
        let bad_count = SMALL.replace("Frames: 2", "Frames: two");
        assert_error(&bad_count, "bad_count.bvh", ErrorKind::Syntax, motion_line as u64 + 1);
        let bad_channel = SMALL.replace("Yrotation Xrotation Zrotation", "Yrotation Xrotatio Zrotation");
        assert_error(&bad_channel, "bad_channel.bvh", ErrorKind::Syntax, 9);
        // Too many values or frames.
        let long = SMALL.trim_end().to_string() + " 7\n";
        assert_error(&long, "long_frame.bvh", ErrorKind::Shape, last);
        let extra = SMALL.to_string() + "1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18\n";
        assert_error(&extra, "extra_frame.bvh", ErrorKind::Shape, last + 1);
        // A missing OFFSET.
        let no_offset = SMALL.replace("\t\tOFFSET -10 -5 0\n", "");
        assert_error(&no_offset, "no_offset.bvh", ErrorKind::Missing, 32);
        // Empty file.
        let e = parse("  \n\n", "empty.bvh").unwrap_err();
        assert_eq!(e.kind(), Some(ErrorKind::Empty));
        // Bad frame time.
        assert_error(&SMALL.replace("0.0333333", "0"), "zero_dt.bvh", ErrorKind::NotFinite, motion_line as u64 + 2);
    }

    #[test]
    fn lenient_layouts() {
        // Braces on the header line, CRLF line ends, lowercase keywords, names with spaces.
        let text = "HIERARCHY\r\nROOT my root {\r\n OFFSET 0 0 0\r\n CHANNELS 3 xposition yposition zposition\r\n joint head {\r\n  OFFSET 0 1 0\r\n  End Site {\r\n   OFFSET 0 1 0\r\n  }\r\n }\r\n}\r\nMOTION\r\nFrames:\t1\r\nFrame Time:\t0.5\r\n\r\n1 2 3\r\n\r\n";
        let b = parse(text, "lenient.bvh").unwrap();
        assert_eq!(b.joints[0].name, "my root");
        assert_eq!(b.joints[1].name, "head");
        assert_eq!(b.fps(), 2.0);
        let m = b.to_motion(&BvhOptions { unit_scale: 1.0, y_up_to_z_up: false }).unwrap();
        assert_eq!(m.global_positions()[1], Vec3::new(1.0, 3.0, 3.0));
    }

    #[test]
    fn gz_write_and_read() {
        let d = tempfile::tempdir().unwrap();
        let b = parse(SMALL, "small.bvh").unwrap();
        let m = b.to_motion(&BvhOptions::default()).unwrap();
        let p = d.path().join("out.bvh.gz");
        write_bvh(&p, &m, &BvhWriteOptions::default()).unwrap();
        let m2 = read_bvh_motion(&p, &BvhOptions::default()).unwrap();
        assert_eq!(m2.skeleton.name, "out");
        for (a, b) in m.global_positions().iter().zip(m2.global_positions()) {
            assert!((*a - b).length() < 1e-5);
        }
        let e = read_bvh(&d.path().join("absent.bvh")).unwrap_err();
        assert!(matches!(e, Error::Io { .. }));
    }
}
