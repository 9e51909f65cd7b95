//! BVH text → [`BvhFile`]: the tokenizer, the hierarchy and motion parsers, and [`read_bvh`].

use std::io::Read;
use std::path::Path;

use glam::Vec3;

use super::{BvhChannel, BvhFile, BvhJoint};
use crate::error::{Error, ErrorKind, Location, Result};
use crate::io::limits::{self, limits, Limits, LineLimited};
use crate::io::open_maybe_gz;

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
///
/// ```
/// use std::path::Path;
///
/// use hmd2_core::glam::Vec3;
/// use hmd2_core::io::bvh::{parse_bvh, BvhOptions};
///
/// let text = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT Head\n {\n  OFFSET 0 60 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 10 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n0 90 0 0 0 0 0 0 0\n10 90 0 0 0 0 0 0 0\n";
/// let file = parse_bvh(text, Path::new("two_joints.bvh"))?;
/// assert_eq!((file.joints.len(), file.frames(), file.fps()), (2, 2, 30.0));
/// // To hmd2's conventions: centimetres → metres, Y up → Z up.
/// let motion = file.to_motion(&BvhOptions::default())?;
/// let p = motion.global_positions(); // frames × joints
/// assert!((p[1] - Vec3::new(0.0, 0.0, 1.5)).length() < 1e-6); // the head, 60 cm above the hips
/// assert!((p[2] - Vec3::new(0.1, 0.0, 0.9)).length() < 1e-6); // frame 1: 10 cm along X
/// // A bad number is an error naming the file and the line.
/// let err = parse_bvh(&text.replace("OFFSET 0 60 0", "OFFSET 0 sixty 0"), Path::new("bad.bvh")).unwrap_err();
/// assert!(err.to_string().contains("bad.bvh") && err.to_string().contains("line 8"), "{err}");
/// # Ok::<(), hmd2_core::Error>(())
/// ```
pub fn parse_bvh(text: &str, source: &Path) -> Result<BvhFile> {
    parse_bvh_with(text, source, &limits())
}

/// [`parse_bvh`] within the given limits (joints, channels a frame, frames).
pub fn parse_bvh_with(text: &str, source: &Path, lim: &Limits) -> Result<BvhFile> {
    // A UTF-8 byte-order mark (some Windows exporters write one) is not part of the text.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut p = Parser { lx: Lexer::new(text), path: source };
    match p.lx.token() {
        None => return Err(Error::data(source, Location::Whole, ErrorKind::Empty, "the file is empty")),
        Some(t) if t.eq_ignore_ascii_case("HIERARCHY") => {}
        Some(t) => return Err(p.err(ErrorKind::Syntax, format!("expected HIERARCHY, found `{t}`"))),
    }
    let joints = parse_hierarchy(&mut p, lim)?;
    let (frame_count, frame_time) = parse_motion_header(&mut p)?;
    let channels: usize = joints.iter().map(|j| j.channels.len()).sum();
    limits::check(source, Location::Line(p.lx.line), "the frame count", frame_count, "max_frames", lim.max_frames)?;
    let values = parse_frames(&mut p, frame_count, channels, text.len())?;
    Ok(BvhFile { source: source.to_path_buf(), joints, frame_time, frame_count, values })
}

fn parse_hierarchy(p: &mut Parser<'_>, lim: &Limits) -> Result<Vec<BvhJoint>> {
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
    let mut names = std::collections::HashSet::from([name.clone()]);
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
                let at = Location::Line(p.lx.line);
                let total = channel_total.saturating_add(count);
                limits::check(p.path, at, "the channel count of a frame", total, "max_channels", lim.max_channels)?;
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
                // Names identify joints downstream (skeleton mapping, retargeting): two of the
                // same would silently alias.
                if !names.insert(name.clone()) {
                    return Err(p.err(ErrorKind::Syntax, format!("a second joint named `{name}`")));
                }
                let idx = joints.len();
                let at = Location::Line(p.lx.line);
                limits::check(p.path, at, "the number of joints", idx + 1, "max_joints", lim.max_joints)?;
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
    // Motion capture runs at 1–10,000 frames/s; outside that the unit is wrong (e.g. milliseconds:
    // `Frame Time: 33.3333` would make a 4 s clip 71 minutes long).
    if !(MIN_FRAME_TIME_S..=MAX_FRAME_TIME_S).contains(&dt) {
        return Err(p.err(
            ErrorKind::Limit,
            format!(
                "frame time {t} s ({:.3} frames/s) is outside {MIN_FRAME_TIME_S}–{MAX_FRAME_TIME_S} s; BVH frame times are in seconds",
                1.0 / dt
            ),
        ));
    }
    let rest = p.lx.rest_of_line();
    if !rest.is_empty() {
        return Err(p.err(ErrorKind::Syntax, format!("unexpected `{rest}` after the frame time")));
    }
    Ok((frames, dt))
}

/// The shortest frame time accepted (10,000 frames/s).
pub const MIN_FRAME_TIME_S: f64 = 1e-4;
/// The longest frame time accepted (1 frame/s).
pub const MAX_FRAME_TIME_S: f64 = 1.0;

fn parse_frames(p: &mut Parser<'_>, frames: usize, channels: usize, text_len: usize) -> Result<Vec<f32>> {
    // Never trust the header's count for the allocation: a value takes at least 2 bytes of text.
    let expected = frames.saturating_mul(channels);
    let mut values = Vec::with_capacity(expected.min(text_len / 2 + 1));
    if channels == 0 {
        // No channels: the frames hold no values, so the text cannot vouch for their number and
        // `Frames: 10^12` would make every later step (conversion, writing) allocate or loop that
        // many times. Each frame must still have its line.
        let lines = p.lx.lines.by_ref().count();
        if frames > lines {
            return Err(Error::data(
                p.path,
                Location::Line(p.lx.line + 1),
                ErrorKind::Truncated,
                format!("`Frames: {frames}` but the hierarchy has no channels and only {lines} lines follow"),
            ));
        }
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
    let lim = limits();
    let mut bytes = Vec::new();
    LineLimited::new(open_maybe_gz(path)?, lim.max_line_bytes).read_to_end(&mut bytes).map_err(|e| {
        match limits::line_too_long(&e) {
            Some(l) => limits::line_limit_error(path, &l),
            None => Error::io(path, e),
        }
    })?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() as u64 + 1;
        Error::data(path, Location::Line(line), ErrorKind::Syntax, "the file is not UTF-8 text")
    })?;
    parse_bvh_with(text, path, &lim)
}

#[cfg(test)]
pub(super) mod tests {
    //! The parser's tests, and the fixture the sibling files' tests share ([`SMALL`], [`parse`]).
    use super::*;
    use crate::io::bvh::BvhOptions;
    use crate::rotation::Axis;

    /// A small hierarchy (5 joints, 18 channels, 2 frames) with end sites and mixed rotation orders.
    pub(crate) const SMALL: &str = "HIERARCHY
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

    /// Parses `text` as the file `name`.
    pub(crate) fn parse(text: &str, name: &str) -> Result<BvhFile> {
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
        // Bad frame time, and frame times in the wrong unit.
        assert_error(&SMALL.replace("0.0333333", "0"), "zero_dt.bvh", ErrorKind::NotFinite, motion_line as u64 + 2);
        assert_error(&SMALL.replace("0.0333333", "33.3333"), "ms_dt.bvh", ErrorKind::Limit, motion_line as u64 + 2);
        assert_error(&SMALL.replace("0.0333333", "1e300"), "huge_dt.bvh", ErrorKind::Limit, motion_line as u64 + 2);
    }

    #[test]
    fn byte_order_mark_accepted_duplicate_joint_names_refused() {
        let with_bom = format!("\u{feff}{SMALL}");
        assert_eq!(parse(&with_bom, "bom.bvh").unwrap().joints.len(), parse(SMALL, "plain.bvh").unwrap().joints.len());
        let dup = SMALL.replacen("JOINT Head", "JOINT Spine", 1);
        assert_ne!(dup, SMALL, "the fixture changed: no `JOINT Head` to rename");
        let e = parse(&dup, "dup.bvh").unwrap_err();
        assert!(e.to_string().contains("dup.bvh") && e.to_string().contains("a second joint named"), "{e}");
    }

    /// A 200-byte file with no channels claiming 10^12 (or 2^62) frames once aborted the process
    /// (a 32 TB allocation in `to_motion`, a 10^12-step loop in the writer); it is refused while
    /// parsing, and an honest channel-less file still reads.
    #[test]
    fn channel_less_frames_are_bounded_by_the_text() {
        let hierarchy = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 0\n JOINT Head\n {\n  OFFSET 0 60 0\n  CHANNELS 0\n  End Site\n  {\n   OFFSET 0 10 0\n  }\n }\n}\nMOTION\n";
        // Beyond Limits::max_frames: refused by the limit; within it: by the lines that follow.
        for (claimed, kind, says) in [
            ("1000000000000", ErrorKind::Limit, "max_frames"),
            ("4611686018427387904", ErrorKind::Limit, "max_frames"),
            ("5000000", ErrorKind::Truncated, "no channels"),
        ] {
            let text = format!("{hierarchy}Frames: {claimed}\nFrame Time: 0.0333333\n\n");
            let e = parse(&text, "bomb.bvh").unwrap_err();
            assert_eq!(e.kind(), Some(kind), "{e}");
            assert!(e.to_string().contains("bomb.bvh") && e.to_string().contains(says), "{e}");
        }
        let honest = format!("{hierarchy}Frames: 2\nFrame Time: 0.0333333\n\n\n");
        let b = parse(&honest, "rest.bvh").unwrap();
        assert_eq!((b.frames(), b.channel_count()), (2, 0));
        let m = b.to_motion(&crate::io::bvh::BvhOptions::default()).unwrap();
        assert_eq!(m.frames(), 2);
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
}
