//! hmd2's [`Motion`] → [`BvhFile`] → text: the default layout, the layout-preserving writer, and
//! the raw writer.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};

use super::convert::axis_change;
use super::{AxisIndex, BvhChannel, BvhFile, BvhJoint, BvhWriteOptions};
use crate::error::{Error, ErrorKind, Result};
use crate::motion::Motion;
use crate::rotation::{Axis, EulerOrder};

fn to_file(v: Vec3, opts: &BvhWriteOptions) -> Vec3 {
    let v = if opts.z_up_to_y_up { Vec3::new(v.x, v.z, -v.y) } else { v };
    v / opts.unit_scale
}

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

/// Writes a [`BvhFile`] to `path` (gzipped when it ends in `.gz`), atomically (docs/design.md §8):
/// the text is made in memory, then written to a temporary file beside `path` and renamed, so a
/// failure leaves no partial file and the previous `path` intact.
pub fn write_bvh_file(path: &Path, file: &BvhFile) -> Result<()> {
    let mut text = Vec::new();
    write_bvh_file_to(&mut text, file).map_err(|e| match e {
        Error::Io { source, .. } => Error::io(path, source),
        other => other,
    })?;
    crate::io::output::atomic(path, |w| {
        if path.extension().is_some_and(|e| e == "gz") {
            let mut gz = flate2::write::GzEncoder::new(w, flate2::Compression::default());
            gz.write_all(&text)?;
            gz.finish().map(|_| ())
        } else {
            w.write_all(&text)
        }
    })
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
    use crate::io::bvh::parse::tests::{parse, SMALL};
    use crate::io::bvh::{read_bvh, read_bvh_motion, BvhOptions};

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
