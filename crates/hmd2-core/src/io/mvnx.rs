//! Xsens MVNX (MVN's XML export, version 4; docs/design.md §3.4).
//!
//! Read: `<subject frameRate=… segmentCount="23">`, its `<segments>` (labels in
//! [`MVNX_SEGMENT_LABELS`] order — anything else is [`ErrorKind::UnknownJoint`] — and each
//! segment's `<point label=…><pos_b>x y z</pos_b>`), and the `<frames>`: calibration frames
//! (`type="identity"`, `"tpose"`, `"tpose-isb"`, or any other type but `"normal"`) are skipped;
//! each `type="normal"` frame gives `<orientation>` (23 × **w x y z**, `R_world_segment`) and
//! `<position>` (23 × x y z, segment origins, metres, Z up), and its `time` attribute (ms since
//! the start; `ms`, the wall clock in ms, minus the first frame's when `time` is absent). Every
//! other element is ignored. `.mvnx.gz` is read too.
//!
//! [`MvnxRecording::to_motion`] converts to a [`Motion`] on [`Skeleton::xsens23`] as described in
//! [`crate::io::xsens`].

use std::borrow::Cow;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use quick_xml::events::{BytesStart, Event};

use crate::error::{Error, ErrorKind, Location, Result};
use crate::io::open_maybe_gz;
use crate::io::xsens::{segments_to_motion, SEGMENTS};
use crate::motion::Motion;
use crate::rotation::quat_from_wxyz;
use crate::skeleton::{Skeleton, MVNX_SEGMENT_LABELS};

/// The data of an MVNX file that hmd2 uses.
#[derive(Debug, Clone, PartialEq)]
pub struct MvnxRecording {
    /// The file it came from.
    pub source: PathBuf,
    /// `subject frameRate`, Hz.
    pub frame_rate: f64,
    /// Segment labels in file order (= [`MVNX_SEGMENT_LABELS`]).
    pub segment_labels: Vec<String>,
    /// Per segment, its `<point>`s: label and `pos_b` (metres, in the segment's frame).
    pub segment_points: Vec<Vec<(String, Vec3)>>,
    /// `time` of each normal frame, ms since the start of the recording, strictly increasing.
    pub times_ms: Vec<i64>,
    /// `frames × 23` segment orientations `R_world_segment` (normalised; read as wxyz).
    pub orientations: Vec<Quat>,
    /// `frames × 23` segment origins in the world, metres, Z up.
    pub positions: Vec<Vec3>,
}

impl MvnxRecording {
    /// Number of (normal) frames.
    pub fn frames(&self) -> usize {
        self.times_ms.len()
    }

    /// The segment poses as a motion on [`Skeleton::xsens23`] (see [`crate::io::xsens`]).
    pub fn to_motion(&self) -> Result<Motion> {
        segments_to_motion(&self.source, self.frame_rate, &self.orientations, &self.positions)
    }

    /// The bone offsets of the subject's calibration: for each segment, the `pos_b` (in its
    /// parent) of the point where the segment's own origin lies — the joint point that the
    /// segment has at `pos_b = 0` (`jL5S1` for L5, `jRightHip` for RightUpperLeg, …). The root's
    /// is zero. `None` for a segment whose origin point is not found in its parent.
    pub fn bone_offsets_from_points(&self) -> Vec<Option<Vec3>> {
        let skel = Skeleton::xsens23();
        skel.joints
            .iter()
            .enumerate()
            .map(|(j, joint)| {
                let Some(p) = joint.parent else { return Some(Vec3::ZERO) };
                let origin = self.segment_points.get(j)?.iter().find(|(_, v)| v.length() < 1e-9)?;
                let in_parent = self.segment_points.get(p)?.iter().find(|(l, _)| *l == origin.0)?;
                Some(in_parent.1)
            })
            .collect()
    }
}

/// The 1-based line of byte `pos` (re-reads the file: only used for error messages).
fn line_at(path: &Path, pos: u64) -> u64 {
    let Ok(r) = open_maybe_gz(path) else { return 0 };
    let mut lines = 1;
    let mut buf = [0u8; 1 << 16];
    let mut left = pos;
    let mut r = r.take(pos);
    while left > 0 {
        match r.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                lines += buf[..n].iter().filter(|&&b| b == b'\n').count() as u64;
                left -= n as u64;
            }
        }
    }
    lines
}

struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn at(&self, pos: u64, kind: ErrorKind, detail: impl Into<String>) -> Error {
        Error::data(self.path, Location::Line(line_at(self.path, pos)), kind, detail)
    }
}

fn attr<'b>(ctx: &Ctx<'_>, pos: u64, e: &'b BytesStart<'_>, name: &str) -> Result<Option<Cow<'b, str>>> {
    match e.try_get_attribute(name) {
        Ok(Some(a)) => match a.unescape_value() {
            Ok(v) => Ok(Some(Cow::Owned(v.into_owned()))),
            Err(err) => Err(ctx.at(pos, ErrorKind::Syntax, format!("attribute `{name}`: {err}"))),
        },
        Ok(None) => Ok(None),
        Err(err) => Err(ctx.at(pos, ErrorKind::Syntax, format!("attribute `{name}`: {err}"))),
    }
}

fn numbers(ctx: &Ctx<'_>, pos: u64, text: &str, what: &str) -> Result<Vec<f32>> {
    text.split_ascii_whitespace()
        .map(|t| {
            let v: f32 =
                t.parse().map_err(|_| ctx.at(pos, ErrorKind::Syntax, format!("{what}: `{t}` is not a number")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(ctx.at(pos, ErrorKind::NotFinite, format!("{what}: value {t}")))
            }
        })
        .collect()
}

/// What the text being collected belongs to.
#[derive(Clone, Copy, PartialEq)]
enum Capture {
    PosB,
    Orientation,
    Position,
}

/// Reads an `.mvnx` (or `.mvnx.gz`) file.
pub fn read_mvnx(path: &Path) -> Result<MvnxRecording> {
    let ctx = Ctx { path };
    let mut reader = quick_xml::Reader::from_reader(BufReader::with_capacity(1 << 16, open_maybe_gz(path)?));
    let mut buf = Vec::new();
    let mut rec = MvnxRecording {
        source: path.to_path_buf(),
        frame_rate: 0.0,
        segment_labels: Vec::new(),
        segment_points: Vec::new(),
        times_ms: Vec::new(),
        orientations: Vec::new(),
        positions: Vec::new(),
    };
    let mut saw_subject = false;
    let mut segment_count: Option<usize> = None;
    let mut depth = 0usize;
    let mut in_segments = false;
    let mut point_label: Option<String> = None;
    let mut frame: Option<PendingFrame> = None;
    let mut in_frame = false;
    let mut first_wall_ms: Option<i64> = None;
    let mut capture: Option<(Capture, u64, String)> = None;

    loop {
        let pos = reader.buffer_position();
        let event = reader.read_event_into(&mut buf).map_err(|e| {
            let at = reader.error_position();
            match e {
                quick_xml::Error::Io(io) => Error::io(path, std::io::Error::new(io.kind(), io.to_string())),
                quick_xml::Error::Syntax(quick_xml::errors::SyntaxError::InvalidBangMarkup) => {
                    ctx.at(at, ErrorKind::Syntax, format!("XML: {e}"))
                }
                // Every other syntax error is markup left open at the end of the input.
                quick_xml::Error::Syntax(_) => ctx.at(at, ErrorKind::Truncated, format!("XML: {e}")),
                _ => ctx.at(at, ErrorKind::Syntax, format!("XML: {e}")),
            }
        })?;
        match event {
            Event::Start(ref e) | Event::Empty(ref e) => {
                let is_start = matches!(event, Event::Start(_));
                let name = e.local_name();
                match name.as_ref() {
                    b"subject" => {
                        saw_subject = true;
                        let fr = attr(&ctx, pos, e, "frameRate")?
                            .ok_or_else(|| ctx.at(pos, ErrorKind::Missing, "`subject` has no `frameRate` attribute"))?;
                        rec.frame_rate = fr
                            .trim()
                            .parse()
                            .map_err(|_| ctx.at(pos, ErrorKind::Syntax, format!("frameRate `{fr}` is not a number")))?;
                        if !(rec.frame_rate.is_finite() && rec.frame_rate > 0.0) {
                            return Err(ctx.at(pos, ErrorKind::NotFinite, format!("frameRate {fr}")));
                        }
                        if let Some(sc) = attr(&ctx, pos, e, "segmentCount")? {
                            segment_count = Some(sc.trim().parse().map_err(|_| {
                                ctx.at(pos, ErrorKind::Syntax, format!("segmentCount `{sc}` is not a whole number"))
                            })?);
                        }
                    }
                    b"segments" => in_segments = is_start,
                    b"segment" if in_segments => {
                        let label = attr(&ctx, pos, e, "label")?
                            .ok_or_else(|| ctx.at(pos, ErrorKind::Missing, "`segment` has no `label`"))?;
                        rec.segment_labels.push(label.into_owned());
                        rec.segment_points.push(Vec::new());
                    }
                    b"point" if in_segments => {
                        point_label = attr(&ctx, pos, e, "label")?.map(Cow::into_owned);
                    }
                    b"pos_b" if in_segments && is_start => capture = Some((Capture::PosB, pos, String::new())),
                    b"frame" => {
                        let ty = attr(&ctx, pos, e, "type")?.map(Cow::into_owned).unwrap_or_default();
                        in_frame = is_start;
                        if ty == "normal" {
                            let time = match attr(&ctx, pos, e, "time")? {
                                Some(t) => t.trim().parse::<i64>().map_err(|_| {
                                    ctx.at(
                                        pos,
                                        ErrorKind::Syntax,
                                        format!("frame time `{t}` is not whole milliseconds"),
                                    )
                                })?,
                                None => {
                                    let ms = attr(&ctx, pos, e, "ms")?.ok_or_else(|| {
                                        ctx.at(pos, ErrorKind::Missing, "normal frame has neither `time` nor `ms`")
                                    })?;
                                    let ms: i64 = ms.trim().parse().map_err(|_| {
                                        ctx.at(pos, ErrorKind::Syntax, format!("frame ms `{ms}` is not a whole number"))
                                    })?;
                                    ms - *first_wall_ms.get_or_insert(ms)
                                }
                            };
                            if let Some(&prev) = rec.times_ms.last() {
                                if time <= prev {
                                    return Err(ctx.at(
                                        pos,
                                        ErrorKind::NonMonotonic,
                                        format!("frame time {time} ms is not after the previous frame's {prev} ms"),
                                    ));
                                }
                            }
                            frame = Some(PendingFrame { time, pos, orientation: None, position: None });
                            if !is_start {
                                return Err(ctx.at(pos, ErrorKind::Missing, "normal frame without orientation"));
                            }
                        }
                    }
                    b"orientation" if in_frame && frame.is_some() && is_start => {
                        capture = Some((Capture::Orientation, pos, String::new()))
                    }
                    b"position" if in_frame && frame.is_some() && is_start => {
                        capture = Some((Capture::Position, pos, String::new()))
                    }
                    _ => {}
                }
                if is_start {
                    depth += 1;
                }
            }
            Event::Text(t) => {
                if let Some((_, p, s)) = capture.as_mut() {
                    let text =
                        std::str::from_utf8(&t).map_err(|_| ctx.at(*p, ErrorKind::Syntax, "text is not UTF-8"))?;
                    s.push_str(text);
                }
            }
            Event::End(ref e) => {
                depth = depth.saturating_sub(1);
                let name = e.local_name();
                if let Some((what, p, text)) = capture.take() {
                    match what {
                        Capture::PosB => {
                            let v = numbers(&ctx, p, &text, "pos_b")?;
                            if v.len() != 3 {
                                return Err(ctx.at(
                                    p,
                                    ErrorKind::Shape,
                                    format!("pos_b has {} values, not 3", v.len()),
                                ));
                            }
                            if let (Some(points), Some(label)) = (rec.segment_points.last_mut(), point_label.clone()) {
                                points.push((label, Vec3::new(v[0], v[1], v[2])));
                            }
                        }
                        Capture::Orientation => {
                            let v = numbers(&ctx, p, &text, "orientation")?;
                            if let Some(f) = frame.as_mut() {
                                f.orientation = Some(v);
                            }
                        }
                        Capture::Position => {
                            let v = numbers(&ctx, p, &text, "position")?;
                            if let Some(f) = frame.as_mut() {
                                f.position = Some(v);
                            }
                        }
                    }
                }
                match name.as_ref() {
                    b"segments" => {
                        in_segments = false;
                        check_segments(&ctx, pos, &rec.segment_labels, segment_count)?;
                    }
                    b"frame" => {
                        in_frame = false;
                        if let Some(f) = frame.take() {
                            push_frame(&ctx, &mut rec, f)?;
                        }
                    }
                    _ => {}
                }
            }
            Event::Eof => {
                if depth > 0 {
                    return Err(ctx.at(
                        reader.buffer_position(),
                        ErrorKind::Truncated,
                        format!("the file ends with {depth} element(s) still open"),
                    ));
                }
                break;
            }
            _ => {}
        }
        buf.clear();
    }
    if !saw_subject {
        return Err(Error::data(path, Location::Whole, ErrorKind::Missing, "no `subject` element"));
    }
    if rec.segment_labels.is_empty() {
        return Err(Error::data(path, Location::Whole, ErrorKind::Missing, "no `segments`"));
    }
    if rec.times_ms.is_empty() {
        return Err(Error::data(path, Location::Whole, ErrorKind::Empty, "no frames of type \"normal\""));
    }
    Ok(rec)
}

fn check_segments(ctx: &Ctx<'_>, pos: u64, labels: &[String], count: Option<usize>) -> Result<()> {
    if let Some(c) = count {
        if c != labels.len() {
            return Err(ctx.at(
                pos,
                ErrorKind::Shape,
                format!("segmentCount is {c} but {} segments are defined", labels.len()),
            ));
        }
    }
    for (i, expected) in MVNX_SEGMENT_LABELS.iter().enumerate() {
        match labels.get(i) {
            Some(l) if l == expected => {}
            Some(l) => {
                return Err(ctx.at(
                    pos,
                    ErrorKind::UnknownJoint,
                    format!("segment {i} is `{l}`, the Xsens 23-segment skeleton has `{expected}` there"),
                ))
            }
            None => {
                return Err(ctx.at(
                    pos,
                    ErrorKind::UnknownJoint,
                    format!("{} segments, the Xsens skeleton has {SEGMENTS} (`{expected}` is missing)", labels.len()),
                ))
            }
        }
    }
    if labels.len() > SEGMENTS {
        return Err(ctx.at(
            pos,
            ErrorKind::UnknownJoint,
            format!("segment `{}` is not in the Xsens 23-segment skeleton", labels[SEGMENTS]),
        ));
    }
    Ok(())
}

/// The normal frame being read.
struct PendingFrame {
    time: i64,
    /// Byte position of its start tag (for error lines).
    pos: u64,
    orientation: Option<Vec<f32>>,
    position: Option<Vec<f32>>,
}

fn push_frame(ctx: &Ctx<'_>, rec: &mut MvnxRecording, frame: PendingFrame) -> Result<()> {
    let PendingFrame { time: time_ms, pos, orientation, position } = frame;
    let index = rec.times_ms.len();
    let max_frames = crate::io::limits::limits().max_frames;
    if index >= max_frames {
        return Err(ctx.at(
            pos,
            ErrorKind::Limit,
            format!("more than {max_frames} frames (Limits::max_frames; raise it with --max-frames)"),
        ));
    }
    let q = orientation
        .ok_or_else(|| ctx.at(pos, ErrorKind::Missing, format!("normal frame {index} has no <orientation>")))?;
    let p =
        position.ok_or_else(|| ctx.at(pos, ErrorKind::Missing, format!("normal frame {index} has no <position>")))?;
    if q.len() != SEGMENTS * 4 || p.len() != SEGMENTS * 3 {
        return Err(ctx.at(
            pos,
            ErrorKind::Shape,
            format!(
                "normal frame {index}: {} orientation and {} position values, expected {} and {}",
                q.len(),
                p.len(),
                SEGMENTS * 4,
                SEGMENTS * 3
            ),
        ));
    }
    for (s, w) in q.chunks_exact(4).enumerate() {
        let quat = quat_from_wxyz([w[0], w[1], w[2], w[3]]).ok_or_else(|| {
            ctx.at(
                pos,
                ErrorKind::NotFinite,
                format!("normal frame {index}: segment `{}` has a zero orientation {w:?}", MVNX_SEGMENT_LABELS[s]),
            )
        })?;
        rec.orientations.push(quat);
    }
    rec.positions.extend(p.chunks_exact(3).map(|v| Vec3::new(v[0], v[1], v[2])));
    rec.times_ms.push(time_ms);
    Ok(())
}

/// Reads an MVNX file and converts it to a [`Motion`] on [`Skeleton::xsens23`].
pub fn read_mvnx_motion(path: &Path) -> Result<Motion> {
    read_mvnx(path)?.to_motion()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn sample() -> Option<PathBuf> {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/xsens-mvnx-sample/test_mocap.mvnx");
        p.is_file().then_some(p)
    }

    #[test]
    fn reads_the_real_sample() {
        let Some(path) = sample() else {
            eprintln!("skipping: the MVNX sample is absent");
            return;
        };
        let rec = read_mvnx(&path).unwrap();
        assert_eq!(rec.frame_rate, 60.0);
        assert_eq!(rec.frames(), 112);
        assert_eq!(rec.segment_labels, MVNX_SEGMENT_LABELS);
        assert_eq!(rec.orientations.len(), 112 * 23);
        assert_eq!(&rec.times_ms[..3], &[0, 17, 33]);
        // First normal frame, pelvis orientation `0.988107 0.008481 -0.146731 -0.045195` (wxyz).
        let q = rec.orientations[0];
        assert!((q.w - 0.988107).abs() < 1e-5 && (q.x - 0.008481).abs() < 1e-5 && (q.y + 0.146731).abs() < 1e-5);
        // L5's position in the first frame: `-0.033633 -0.000382 0.109272`.
        assert!((rec.positions[1] - Vec3::new(-0.033633, -0.000382, 0.109272)).length() < 1e-6);

        // FK of the converted motion reproduces every segment position within 1 mm.
        let m = rec.to_motion().unwrap();
        assert_eq!(m.fps, 60.0);
        let mut worst = 0.0f32;
        for (a, b) in m.global_positions().iter().zip(&rec.positions) {
            worst = worst.max((*a - *b).length());
        }
        assert!(worst < 1e-3, "FK differs from the file by {worst} m");
        // ... and the global rotations.
        for (g, q) in m.global_transforms().iter().zip(&rec.orientations) {
            assert!(crate::rotation::angle_between_rad(g.rotation, *q) < 1e-4);
        }
    }

    #[test]
    fn xsens23_defaults_come_from_the_sample() {
        let Some(path) = sample() else { return };
        let rec = read_mvnx(&path).unwrap();
        let from_points = rec.bone_offsets_from_points();
        let skel = Skeleton::xsens23();
        for (j, (p, joint)) in from_points.iter().zip(&skel.joints).enumerate() {
            let p = p.unwrap_or_else(|| panic!("no joint point for segment {j}"));
            assert!((p - joint.offset).length() < 1e-6, "{}: sample {p}, table {}", joint.name, joint.offset);
        }
        // The mean per-frame bone vectors agree with the segment definitions to the file's
        // rounding, except at the two T4–shoulder joints, which MVN lets slide by ~1.5 mm (their
        // per-frame spread is 0.1 mm): that is why the motion uses the measured mean.
        let m = rec.to_motion().unwrap();
        for (j, (o, p)) in m.offsets.iter().zip(&from_points).enumerate() {
            let tol = if j == 7 || j == 11 { 2e-3 } else { 2e-5 };
            assert!((*o - p.unwrap()).length() < tol, "{j}: {o} vs {p:?}");
        }
    }

    const SEGMENTS_XML: &str = "<segments>SEGS</segments>";

    fn xml(labels: &[&str], frames: &str) -> String {
        let segs: String = labels
            .iter()
            .enumerate()
            .map(|(i, l)| format!("<segment label=\"{l}\" id=\"{}\"><points><point label=\"p\"><pos_b>0 0 0</pos_b></point></points></segment>\n", i + 1))
            .collect();
        format!(
            "<?xml version=\"1.0\"?>\n<mvnx version=\"4\">\n<subject frameRate=\"60\" segmentCount=\"{}\">\n{}\n<frames>\n{frames}</frames>\n</subject>\n</mvnx>\n",
            labels.len(),
            SEGMENTS_XML.replace("SEGS", &segs)
        )
    }

    fn frame(time: i64, q: &str, p: &str) -> String {
        format!("<frame time=\"{time}\" ms=\"{}\" type=\"normal\">\n<orientation>{q}</orientation>\n<position>{p}</position>\n<velocity>1 2 3</velocity>\n</frame>\n", 1000 + time)
    }

    fn identity_q() -> String {
        vec!["1 0 0 0"; 23].join(" ")
    }

    fn positions() -> String {
        (0..23).map(|i| format!("0 0 {}", i as f32 * 0.1)).collect::<Vec<_>>().join(" ")
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::File::create(&p).unwrap().write_all(text.as_bytes()).unwrap();
        p
    }

    #[test]
    fn small_file_and_calibration_frames() {
        let d = tempfile::tempdir().unwrap();
        let calib = "<frame time=\"0\" ms=\"0\" type=\"identity\"><orientation>9 9</orientation><position>1</position></frame>\n";
        let text = xml(
            &MVNX_SEGMENT_LABELS,
            &format!("{calib}{}{}", frame(0, &identity_q(), &positions()), frame(17, &identity_q(), &positions())),
        );
        let p = write(d.path(), "ok.mvnx", &text);
        let rec = read_mvnx(&p).unwrap();
        assert_eq!(rec.frames(), 2);
        assert_eq!(rec.times_ms, vec![0, 17]);
        assert_eq!(rec.positions[5], Vec3::new(0.0, 0.0, 0.5));
        assert_eq!(crate::io::read_body(&p).unwrap().frames(), 2);
    }

    #[test]
    fn error_classes() {
        let d = tempfile::tempdir().unwrap();
        let good = || format!("{}{}", frame(0, &identity_q(), &positions()), frame(17, &identity_q(), &positions()));
        let mut labels = MVNX_SEGMENT_LABELS.to_vec();
        labels[7] = "RightCollar";
        let nan_q = identity_q().replacen("1 0 0 0", "nan 0 0 0", 1);
        let zero_q = identity_q().replacen("1 0 0 0", "0 0 0 0", 1);
        let short_p = positions().rsplit_once(' ').unwrap().0.to_string();
        let full = xml(&MVNX_SEGMENT_LABELS, &good());
        let cases: Vec<(&str, String, ErrorKind)> = vec![
            ("unknown_segment.mvnx", xml(&labels, &good()), ErrorKind::UnknownJoint),
            ("few_segments.mvnx", xml(&MVNX_SEGMENT_LABELS[..22], &good()), ErrorKind::UnknownJoint),
            ("nan.mvnx", xml(&MVNX_SEGMENT_LABELS, &frame(0, &nan_q, &positions())), ErrorKind::NotFinite),
            ("zero_quat.mvnx", xml(&MVNX_SEGMENT_LABELS, &frame(0, &zero_q, &positions())), ErrorKind::NotFinite),
            ("short_position.mvnx", xml(&MVNX_SEGMENT_LABELS, &frame(0, &identity_q(), &short_p)), ErrorKind::Shape),
            (
                "backwards.mvnx",
                xml(
                    &MVNX_SEGMENT_LABELS,
                    &format!("{}{}", frame(17, &identity_q(), &positions()), frame(0, &identity_q(), &positions())),
                ),
                ErrorKind::NonMonotonic,
            ),
            ("no_frames.mvnx", xml(&MVNX_SEGMENT_LABELS, ""), ErrorKind::Empty),
            ("truncated.mvnx", full[..full.len() * 2 / 3].to_string(), ErrorKind::Truncated),
            (
                "bad_number.mvnx",
                xml(&MVNX_SEGMENT_LABELS, &frame(0, &identity_q().replacen('0', "x", 1), &positions())),
                ErrorKind::Syntax,
            ),
            ("no_rate.mvnx", xml(&MVNX_SEGMENT_LABELS, &good()).replace(" frameRate=\"60\"", ""), ErrorKind::Missing),
            (
                "no_position.mvnx",
                xml(&MVNX_SEGMENT_LABELS, &good()).replacen("<position>", "<positionX>", 1).replacen(
                    "</position>",
                    "</positionX>",
                    1,
                ),
                ErrorKind::Missing,
            ),
        ];
        for (name, text, kind) in cases {
            let p = write(d.path(), name, &text);
            let e = read_mvnx(&p).unwrap_err();
            assert_eq!(e.kind(), Some(kind), "{name}: {e}");
            assert!(e.to_string().contains(name), "{e}");
        }
        // Errors point at the line of the bad frame.
        let text = xml(&MVNX_SEGMENT_LABELS, &format!("{}{}", good(), frame(40, &nan_q, &positions())));
        let line = text.lines().position(|l| l.contains("nan 0 0 0")).unwrap() + 1;
        let e = read_mvnx(&write(d.path(), "line.mvnx", &text)).unwrap_err();
        assert!(e.to_string().contains(&format!("line {line}:")), "{e} (expected line {line})");
    }
}
