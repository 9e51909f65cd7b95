//! Nymeria `body/xdata.npz` (docs/design.md §3.2), read as the Nymeria tools read it.
//!
//! Keys used: `segment_tXYZ` `[N, 69]` (or `[N, 23, 3]`; segment origins, metres, Xsens world, Z
//! up), `segment_qWXYZ` `[N, 92]` (or `[N, 23, 4]`; `R_world_segment` as **w x y z**),
//! `timestamps_us` `[N]`; optional `frameRate` (default 240 Hz), `frameCount` (must be N),
//! `segmentCount` (must be 23) and `foot_contacts` `[N, k]` (kept as stored). Other keys
//! (`sensor_*`, `identity_segment_*`, `tpose_segment_*`, …) are ignored. Any float or integer
//! dtype is accepted; C or Fortran order.
//!
//! Quirks repaired (as `nymeria/body_motion_provider.py` does), and what is refused:
//! - **Timestamp gaps.** With `dt₀ = 10⁶ / frameRate` µs (4166.67 at 240 Hz), every interval that
//!   differs from `dt₀` by more than 1 ms is replaced by `⌊dt₀⌋` (4166 µs, the tools' `int()`),
//!   and the timestamps are rebuilt from the first one by summing the intervals. If the rebuilt
//!   last timestamp then differs from the stored one by more than 10 ms, the gaps were real
//!   (dropped frames, not clock glitches) and reading fails ([`ErrorKind::NonMonotonic`]), as in
//!   the tools. Before that, timestamps that do not strictly increase are refused
//!   ([`ErrorKind::NonMonotonic`]; the tools would silently rewrite them).
//! - **Zero quaternions.** A segment quaternion with norm < 0.1 is replaced by the same
//!   segment's orientation in the previous frame; in the first frame that is an error
//!   ([`ErrorKind::NotFinite`]; the tools substitute the identity, which would be a wrong pose).
//!   NaN or infinite values anywhere are errors.
//!
//! [`NymeriaBody::to_motion`] converts to a [`Motion`] on [`crate::Skeleton::xsens23`] (see
//! [`crate::io::xsens`]); the motion's frame rate is `frameRate`, and the corrected timestamps
//! stay in [`NymeriaBody::timestamps_us`].

use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use npyz::npz::NpzArchive;
use npyz::{NpyFile, Order};

use crate::error::{Error, ErrorKind, Location, Result};
use crate::io::xsens::{segments_to_motion, SEGMENTS};
use crate::motion::Motion;
use crate::rotation::quat_from_wxyz;
use crate::skeleton::MVNX_SEGMENT_LABELS;

/// Nominal Xsens rate of Nymeria (used when `frameRate` is absent).
pub const NYMERIA_FPS: f64 = 240.0;
/// An interval further than this from the nominal one is snapped (µs).
pub const SNAP_TOLERANCE_US: f64 = 1000.0;
/// The most the snapped timestamps may drift from the stored last one (µs).
pub const MAX_SNAP_DRIFT_US: i64 = 10_000;

/// Foot contacts as stored: `frames × per_frame` values.
#[derive(Debug, Clone, PartialEq)]
pub struct FootContacts {
    /// Values per frame (`k` of the stored `[N, k]` array).
    pub per_frame: usize,
    /// `frames × per_frame` values, frame-major, as stored.
    pub values: Vec<f32>,
}

/// The body data of an `xdata.npz`, repaired (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct NymeriaBody {
    /// The `xdata.npz` it was read from.
    pub source: PathBuf,
    /// `frameRate`, Hz.
    pub frame_rate: f64,
    /// Timestamps after snapping, µs, strictly increasing.
    pub timestamps_us: Vec<i64>,
    /// `frames × 23` segment orientations `R_world_segment` (normalised; zeros repaired).
    pub orientations: Vec<Quat>,
    /// `frames × 23` segment origins, metres, Xsens world (Z up).
    pub positions: Vec<Vec3>,
    /// `foot_contacts`, when the archive has it.
    pub foot_contacts: Option<FootContacts>,
    /// How many intervals were snapped to the nominal one.
    pub snapped_intervals: usize,
    /// How many zero quaternions were replaced by the previous frame's.
    pub repaired_quaternions: usize,
}

impl NymeriaBody {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.timestamps_us.len()
    }

    /// The segment poses as a motion on [`crate::Skeleton::xsens23`].
    pub fn to_motion(&self) -> Result<Motion> {
        segments_to_motion(&self.source, self.frame_rate, &self.orientations, &self.positions)
    }
}

/// An array read from the archive: its shape and values in C order.
pub(crate) struct Array<T> {
    pub(crate) shape: Vec<u64>,
    pub(crate) data: Vec<T>,
}

pub(crate) fn field(key: &str) -> Location {
    Location::Field(format!("key `{key}`"))
}

/// Collects without trusting the iterator's size hint: npyz's reader reports the count the
/// array's header claims, and `collect` would reserve that much (a 100-byte npy saying
/// `shape: (10**12,)` would abort on an 8 TB allocation). Memory grows with the values that are
/// really there.
fn collect_unhinted(values: impl Iterator<Item = std::io::Result<f64>>) -> std::io::Result<Vec<f64>> {
    let mut v = Vec::new();
    for x in values {
        v.push(x?);
    }
    Ok(v)
}

/// Numbers of any plain dtype, converted to `f64`.
fn read_values<R: Read>(path: &Path, key: &str, npy: NpyFile<R>) -> Result<Vec<f64>> {
    let trunc = |e: std::io::Error| Error::data(path, field(key), ErrorKind::Truncated, format!("cannot read: {e}"));
    macro_rules! try_as {
        ($npy:expr, $($t:ty),*) => {{
            let npy = $npy;
            $(
                let npy = match npy.try_data::<$t>() {
                    Ok(r) => return collect_unhinted(r.map(|v| v.map(|x| x as f64))).map_err(trunc),
                    Err(npy) => npy,
                };
            )*
            npy
        }};
    }
    let npy = try_as!(npy, f32, f64, i64, i32, i16, i8, u64, u32, u16, u8);
    let npy = match npy.try_data::<bool>() {
        Ok(r) => return collect_unhinted(r.map(|v| v.map(|b| if b { 1.0 } else { 0.0 }))).map_err(trunc),
        Err(npy) => npy,
    };
    Err(Error::data(path, field(key), ErrorKind::Syntax, format!("unsupported dtype {}", npy.dtype().descr())))
}

/// The deepest bracket nesting an npy header of a plain array needs (`{'shape': (3, 4)}`: 2).
const MAX_NPY_HEADER_DEPTH: usize = 4;

/// Checks an array's npy header before npyz parses it: npyz's parser backtracks, and its time grows
/// ~2.2× per level of nested parentheses (a 100-byte header `'shape': (1, (1, (1, …` took 55 s at
/// depth 20; fuzzing found it). Headers over 64 KiB or nested deeper than a plain array's are
/// refused. Anything else odd is left for npyz to report.
fn check_npy_header<R: Read + Seek>(archive: &mut NpzArchive<R>, path: &Path, key: &str) -> Result<()> {
    let name = npyz::npz::file_name_from_array_name(key);
    let Ok(entry) = archive.zip_archive().by_name(&name) else { return Ok(()) };
    let mut head = Vec::with_capacity(12);
    if entry.take(12).read_to_end(&mut head).is_err() || head.len() < 12 || !head.starts_with(b"\x93NUMPY") {
        return Ok(());
    }
    let (len, start) = if head[6] == 1 {
        (u16::from_le_bytes([head[8], head[9]]) as usize, 10)
    } else {
        (u32::from_le_bytes([head[8], head[9], head[10], head[11]]) as usize, 12)
    };
    if len > 1 << 16 {
        return Err(Error::data(
            path,
            field(key),
            ErrorKind::Limit,
            format!("npy header of {len} bytes (at most 65536)"),
        ));
    }
    let Ok(entry) = archive.zip_archive().by_name(&name) else { return Ok(()) };
    let mut header = Vec::with_capacity(start + len);
    let _ = entry.take((start + len) as u64).read_to_end(&mut header);
    let mut depth = 0usize;
    for &b in header.get(start..).unwrap_or(&[]) {
        match b {
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > MAX_NPY_HEADER_DEPTH {
                    return Err(Error::data(
                        path,
                        field(key),
                        ErrorKind::Syntax,
                        format!("npy header nests brackets deeper than {MAX_NPY_HEADER_DEPTH} levels"),
                    ));
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(())
}

pub(crate) fn read_array<R: Read + Seek>(
    archive: &mut NpzArchive<R>,
    path: &Path,
    key: &str,
) -> Result<Option<Array<f64>>> {
    check_npy_header(archive, path, key)?;
    let npy = archive
        .by_name(key)
        .map_err(|e| Error::data(path, field(key), ErrorKind::Syntax, format!("cannot open the array: {e}")))?;
    let Some(npy) = npy else { return Ok(None) };
    let shape = npy.shape().to_vec();
    let fortran = npy.order() == Order::Fortran;
    let mut data = read_values(path, key, npy)?;
    let total = shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d));
    if total != Some(data.len() as u64) {
        return Err(Error::data(
            path,
            field(key),
            ErrorKind::Truncated,
            format!("shape {shape:?} but {} values", data.len()),
        ));
    }
    if fortran && shape.len() >= 2 {
        // Column-major: reorder to C order (last index fastest).
        let dims: Vec<usize> = shape.iter().map(|&d| d as usize).collect();
        let mut c = vec![0.0; data.len()];
        let mut idx = vec![0usize; dims.len()];
        for (f_idx, v) in data.iter().enumerate() {
            // Decompose the Fortran index (first index fastest) and recompose in C order.
            let mut rem = f_idx;
            for (i, &d) in idx.iter_mut().zip(&dims) {
                *i = rem % d;
                rem /= d;
            }
            let c_idx = idx.iter().zip(&dims).fold(0, |acc, (&i, &d)| acc * d + i);
            c[c_idx] = *v;
        }
        data = c;
    }
    Ok(Some(Array { shape, data }))
}

pub(crate) fn require<R: Read + Seek>(archive: &mut NpzArchive<R>, path: &Path, key: &str) -> Result<Array<f64>> {
    read_array(archive, path, key)?
        .ok_or_else(|| Error::data(path, field(key), ErrorKind::Missing, "required array is absent from the npz"))
}

/// A one-element array (shape `[]` or `[1]`) as a number.
pub(crate) fn scalar(path: &Path, key: &str, a: &Array<f64>) -> Result<f64> {
    match a.data.as_slice() {
        [v] if v.is_finite() => Ok(*v),
        [v] => Err(Error::data(path, field(key), ErrorKind::NotFinite, format!("value {v}"))),
        _ => Err(Error::data(path, field(key), ErrorKind::Shape, format!("shape {:?}, expected one value", a.shape))),
    }
}

/// Checks `[N, 23·k]` or `[N, 23, k]`; returns N.
fn per_segment_frames(path: &Path, key: &str, a: &Array<f64>, k: u64) -> Result<usize> {
    let s = SEGMENTS as u64;
    match a.shape.as_slice() {
        [n, w] if *w == s * k => Ok(*n as usize),
        [n, seg, w] if *seg == s && *w == k => Ok(*n as usize),
        other => Err(Error::data(
            path,
            field(key),
            ErrorKind::Shape,
            format!("shape {other:?}, expected [frames, {}] or [frames, {s}, {k}]", s * k),
        )),
    }
}

/// Reads and repairs an `xdata.npz` (see the module docs).
pub fn read_nymeria_xdata(path: &Path) -> Result<NymeriaBody> {
    let file = crate::io::open_regular_file(path)?;
    let mut archive = NpzArchive::new(BufReader::with_capacity(1 << 16, file))
        .map_err(|e| Error::data(path, Location::Whole, ErrorKind::Syntax, format!("not an npz (zip) archive: {e}")))?;

    let t_xyz = require(&mut archive, path, "segment_tXYZ")?;
    let q_wxyz = require(&mut archive, path, "segment_qWXYZ")?;
    let ts = require(&mut archive, path, "timestamps_us")?;
    let n = per_segment_frames(path, "segment_tXYZ", &t_xyz, 3)?;
    let nq = per_segment_frames(path, "segment_qWXYZ", &q_wxyz, 4)?;
    let max_frames = crate::io::limits::limits().max_frames;
    crate::io::limits::check(path, field("segment_tXYZ"), "the number of frames", n, "max_frames", max_frames)?;
    if nq != n {
        return Err(Error::data(
            path,
            field("segment_qWXYZ"),
            ErrorKind::Shape,
            format!("{nq} frames, segment_tXYZ has {n}"),
        ));
    }
    let ts_ok = matches!(ts.shape.as_slice(), [m] | [m, 1] if *m as usize == n);
    if !ts_ok {
        return Err(Error::data(
            path,
            field("timestamps_us"),
            ErrorKind::Shape,
            format!("shape {:?}, expected [{n}] (one per frame)", ts.shape),
        ));
    }
    if n == 0 {
        return Err(Error::data(path, Location::Whole, ErrorKind::Empty, "the body has no frames"));
    }
    let frame_rate = match read_array(&mut archive, path, "frameRate")? {
        Some(a) => scalar(path, "frameRate", &a)?,
        None => NYMERIA_FPS,
    };
    if frame_rate <= 0.0 {
        return Err(Error::data(path, field("frameRate"), ErrorKind::NotFinite, format!("frame rate {frame_rate}")));
    }
    if let Some(a) = read_array(&mut archive, path, "frameCount")? {
        let c = scalar(path, "frameCount", &a)?;
        if c != n as f64 {
            return Err(Error::data(
                path,
                field("frameCount"),
                ErrorKind::Shape,
                format!("frameCount is {c} but the arrays hold {n} frames"),
            ));
        }
    }
    if let Some(a) = read_array(&mut archive, path, "segmentCount")? {
        let c = scalar(path, "segmentCount", &a)?;
        if c != SEGMENTS as f64 {
            return Err(Error::data(
                path,
                field("segmentCount"),
                ErrorKind::Shape,
                format!("segmentCount is {c}, the Xsens skeleton has {SEGMENTS}"),
            ));
        }
    }
    let foot_contacts = match read_array(&mut archive, path, "foot_contacts")? {
        None => None,
        Some(a) => {
            let per_frame = match a.shape.as_slice() {
                [m] if *m as usize == n => 1,
                [m, k] if *m as usize == n => *k as usize,
                other => {
                    return Err(Error::data(
                        path,
                        field("foot_contacts"),
                        ErrorKind::Shape,
                        format!("shape {other:?}, expected [{n}, k]"),
                    ))
                }
            };
            Some(FootContacts { per_frame, values: a.data.iter().map(|&v| v as f32).collect() })
        }
    };

    // Timestamps: strictly increasing, then snapped.
    let mut raw = Vec::with_capacity(n);
    for (f, &t) in ts.data.iter().enumerate() {
        if !t.is_finite() {
            return Err(Error::data(path, Location::Frame(f), ErrorKind::NotFinite, format!("timestamps_us is {t}")));
        }
        let t = t.round() as i64;
        if let Some(&prev) = raw.last() {
            if t <= prev {
                return Err(Error::data(
                    path,
                    Location::Frame(f),
                    ErrorKind::NonMonotonic,
                    format!("timestamps_us {t} is not after the previous frame's {prev}"),
                ));
            }
        }
        raw.push(t);
    }
    let (timestamps_us, snapped_intervals) = snap_timestamps(path, &raw, frame_rate)?;

    // Positions and orientations.
    let mut positions = Vec::with_capacity(n * SEGMENTS);
    for (i, v) in t_xyz.data.chunks_exact(3).enumerate() {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::data(
                path,
                Location::Frame(i / SEGMENTS),
                ErrorKind::NotFinite,
                format!("segment_tXYZ of `{}` is {v:?}", MVNX_SEGMENT_LABELS[i % SEGMENTS]),
            ));
        }
        positions.push(Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32));
    }
    let mut orientations: Vec<Quat> = Vec::with_capacity(n * SEGMENTS);
    let mut repaired_quaternions = 0;
    for (i, w) in q_wxyz.data.chunks_exact(4).enumerate() {
        let (f, s) = (i / SEGMENTS, i % SEGMENTS);
        if w.iter().any(|x| !x.is_finite()) {
            return Err(Error::data(
                path,
                Location::Frame(f),
                ErrorKind::NotFinite,
                format!("segment_qWXYZ of `{}` is {w:?}", MVNX_SEGMENT_LABELS[s]),
            ));
        }
        let q = match quat_from_wxyz([w[0] as f32, w[1] as f32, w[2] as f32, w[3] as f32]) {
            Some(q) => q,
            None if f > 0 => {
                repaired_quaternions += 1;
                orientations[i - SEGMENTS]
            }
            None => {
                return Err(Error::data(
                    path,
                    Location::Frame(0),
                    ErrorKind::NotFinite,
                    format!(
                        "segment_qWXYZ of `{}` has (near) zero norm in the first frame, so there is no previous frame to copy",
                        MVNX_SEGMENT_LABELS[s]
                    ),
                ))
            }
        };
        orientations.push(q);
    }
    Ok(NymeriaBody {
        source: path.to_path_buf(),
        frame_rate,
        timestamps_us,
        orientations,
        positions,
        foot_contacts,
        snapped_intervals,
        repaired_quaternions,
    })
}

/// Snaps intervals that differ from `10⁶ / fps` µs by more than [`SNAP_TOLERANCE_US`] to its floor
/// and rebuilds the timestamps (module docs). Returns the timestamps and how many were snapped.
pub fn snap_timestamps(path: &Path, raw: &[i64], fps: f64) -> Result<(Vec<i64>, usize)> {
    let nominal = 1e6 / fps;
    let fixed = nominal.floor() as i64;
    let mut out = Vec::with_capacity(raw.len());
    let mut snapped = 0;
    for (f, &t) in raw.iter().enumerate() {
        match out.last() {
            None => out.push(t),
            Some(&prev) => {
                let dt = t - raw[f - 1];
                let dt = if (dt as f64 - nominal).abs() > SNAP_TOLERANCE_US {
                    snapped += 1;
                    fixed
                } else {
                    dt
                };
                out.push(prev + dt);
            }
        }
    }
    if let (Some(&a), Some(&b)) = (out.last(), raw.last()) {
        if (a - b).abs() > MAX_SNAP_DRIFT_US {
            return Err(Error::data(
                path,
                field("timestamps_us"),
                ErrorKind::NonMonotonic,
                format!(
                    "{snapped} intervals differ from {nominal:.1} µs by more than 1 ms; snapping them moves the last \
                     timestamp by {} µs (> {MAX_SNAP_DRIFT_US} µs): frames are missing, not mistimed",
                    a - b
                ),
            ));
        }
    }
    Ok((out, snapped))
}

/// Reads an `xdata.npz` and converts it to a [`Motion`] on [`crate::Skeleton::xsens23`].
pub fn read_nymeria_motion(path: &Path) -> Result<Motion> {
    read_nymeria_xdata(path)?.to_motion()
}

#[cfg(test)]
mod tests {
    use super::*;
    use npyz::npz::NpzWriter;
    use npyz::WriterBuilder;

    type Arrays = Vec<(&'static str, Vec<u64>, Data)>;

    /// One array of a test npz.
    enum Data {
        F32(Vec<f32>),
        F64(Vec<f64>),
        I64(Vec<i64>),
    }

    fn write_npz(path: &Path, arrays: &[(&str, &[u64], Data)]) {
        let mut npz = NpzWriter::create(path).unwrap();
        for (name, shape, data) in arrays {
            match data {
                Data::F32(v) => {
                    let mut w =
                        npz.array(name, Default::default()).unwrap().default_dtype().shape(shape).begin_nd().unwrap();
                    w.extend(v.iter().copied()).unwrap();
                    w.finish().unwrap();
                }
                Data::F64(v) => {
                    let mut w =
                        npz.array(name, Default::default()).unwrap().default_dtype().shape(shape).begin_nd().unwrap();
                    w.extend(v.iter().copied()).unwrap();
                    w.finish().unwrap();
                }
                Data::I64(v) => {
                    let mut w =
                        npz.array(name, Default::default()).unwrap().default_dtype().shape(shape).begin_nd().unwrap();
                    w.extend(v.iter().copied()).unwrap();
                    w.finish().unwrap();
                }
            }
        }
    }

    /// Segment poses of a known motion on xsens23: (qWXYZ flat, tXYZ flat, motion).
    fn poses(frames: usize) -> (Vec<f64>, Vec<f32>, Motion) {
        let s = crate::Skeleton::xsens23();
        let mut rots = Vec::new();
        let mut roots = Vec::new();
        for f in 0..frames {
            let t = f as f32 / 240.0;
            for j in 0..s.len() {
                rots.push(Quat::from_euler(glam::EulerRot::ZXY, 0.4 * (t * 3.0 + j as f32).sin(), 0.1 * j as f32, t));
            }
            roots.push(Vec3::new(t, -t, 0.95));
        }
        let m = Motion::new(s.clone(), s.rest_offsets(), 240.0, rots, roots).unwrap();
        let g = m.global_transforms();
        let q = g.iter().flat_map(|t| crate::rotation::quat_to_wxyz(t.rotation).map(f64::from)).collect();
        let p = g.iter().flat_map(|t| t.translation.to_array()).collect();
        (q, p, m)
    }

    fn standard(n: usize, ts: Vec<i64>, q: Vec<f64>, p: Vec<f32>) -> Arrays {
        let n = n as u64;
        vec![
            ("segment_tXYZ", vec![n, 69], Data::F32(p)),
            ("segment_qWXYZ", vec![n, 92], Data::F64(q)),
            ("timestamps_us", vec![n], Data::I64(ts)),
            ("frameRate", vec![1], Data::F64(vec![240.0])),
            ("frameCount", vec![], Data::I64(vec![n as i64])),
            ("foot_contacts", vec![n, 4], Data::F32(vec![1.0; 4 * n as usize])),
            ("sensor_tXYZ", vec![n, 51], Data::F32(vec![0.0; 51 * n as usize])),
        ]
    }

    fn write(path: &Path, arrays: &Arrays) {
        let refs: Vec<(&str, &[u64], Data)> = arrays
            .iter()
            .map(|(k, s, d)| {
                let d = match d {
                    Data::F32(v) => Data::F32(v.clone()),
                    Data::F64(v) => Data::F64(v.clone()),
                    Data::I64(v) => Data::I64(v.clone()),
                };
                (*k, s.as_slice(), d)
            })
            .collect();
        write_npz(path, &refs);
    }

    fn nominal_ts(n: usize) -> Vec<i64> {
        (0..n).map(|f| 1_700_000_000_000_000 + (f as f64 * 1e6 / 240.0).round() as i64).collect()
    }

    #[test]
    fn reads_repairs_and_converts() {
        let d = tempfile::tempdir().unwrap();
        let n = 48;
        let (mut q, p, m) = poses(n);
        // A clock glitch: one interval 3 ms short, the next 3 ms long (the tools snap both).
        let mut ts = nominal_ts(n);
        ts[10] -= 3000;
        // A zero quaternion (segment 6, frame 5): copied from frame 4.
        for k in 0..4 {
            q[(5 * 23 + 6) * 4 + k] = 0.0;
        }
        let path = d.path().join("xdata.npz");
        write(&path, &standard(n, ts.clone(), q, p.clone()));
        let body = read_nymeria_xdata(&path).unwrap();
        assert_eq!(body.frames(), n);
        assert_eq!(body.frame_rate, 240.0);
        assert_eq!(body.snapped_intervals, 2);
        assert_eq!(body.repaired_quaternions, 1);
        assert_eq!(body.timestamps_us[10] - body.timestamps_us[9], 4166);
        assert_eq!(body.timestamps_us[11] - body.timestamps_us[10], 4166);
        assert_eq!(body.timestamps_us[12] - body.timestamps_us[11], ts[12] - ts[11]);
        assert_eq!(body.orientations[5 * 23 + 6], body.orientations[4 * 23 + 6]);
        assert_eq!(body.foot_contacts.as_ref().unwrap().per_frame, 4);
        // FK of the converted motion reproduces the stored positions (1 mm).
        let motion = body.to_motion().unwrap();
        let g = motion.global_positions();
        for (a, b) in g.iter().zip(p.chunks_exact(3)) {
            assert!((*a - Vec3::from_slice(b)).length() < 1e-3);
        }
        assert!((motion.offsets[16] - m.offsets[16]).length() < 1e-5);
        // read_body dispatches .npz here.
        assert_eq!(crate::io::read_body(&path).unwrap().frames(), n);
    }

    #[test]
    fn accepts_three_d_shapes_and_fortran_order() {
        let d = tempfile::tempdir().unwrap();
        let n = 6;
        let (q, p, _) = poses(n);
        let path = d.path().join("xdata.npz");
        // [N, 23, 3] positions, and quaternions written as a Fortran-ordered [N, 92] array.
        let mut fortran = vec![0.0f64; q.len()];
        for f in 0..n {
            for c in 0..92 {
                fortran[c * n + f] = q[f * 92 + c];
            }
        }
        {
            let mut npz = NpzWriter::create(&path).unwrap();
            let mut w = npz
                .array("segment_tXYZ", Default::default())
                .unwrap()
                .default_dtype()
                .shape(&[n as u64, 23, 3])
                .begin_nd()
                .unwrap();
            w.extend(p.iter().copied()).unwrap();
            w.finish().unwrap();
            let mut w = npz
                .array("segment_qWXYZ", Default::default())
                .unwrap()
                .default_dtype()
                .order(Order::Fortran)
                .shape(&[n as u64, 92])
                .begin_nd()
                .unwrap();
            w.extend(fortran.iter().copied()).unwrap();
            w.finish().unwrap();
            let mut w = npz
                .array("timestamps_us", Default::default())
                .unwrap()
                .default_dtype()
                .shape(&[n as u64])
                .begin_nd()
                .unwrap();
            w.extend(nominal_ts(n).iter().map(|&t| t as f64)).unwrap();
            w.finish().unwrap();
        }
        let body = read_nymeria_xdata(&path).unwrap();
        assert_eq!(body.frame_rate, NYMERIA_FPS);
        let expect: Vec<Quat> = q
            .chunks_exact(4)
            .map(|w| quat_from_wxyz([w[0] as f32, w[1] as f32, w[2] as f32, w[3] as f32]).unwrap())
            .collect();
        for (a, b) in body.orientations.iter().zip(&expect) {
            assert!(crate::rotation::angle_between_rad(*a, *b) < 1e-5);
        }
        assert_eq!(body.positions[7], Vec3::from_slice(&p[21..24]));
    }

    #[test]
    fn error_classes() {
        let d = tempfile::tempdir().unwrap();
        let n = 8;
        let (q, p, _) = poses(n);
        let ts = nominal_ts(n);
        let mut cases: Vec<(&str, Arrays, ErrorKind)> = Vec::new();

        let mut missing = standard(n, ts.clone(), q.clone(), p.clone());
        missing.retain(|(k, ..)| *k != "segment_qWXYZ");
        cases.push(("missing.npz", missing, ErrorKind::Missing));

        let mut shape = standard(n, ts.clone(), q.clone(), p.clone());
        shape[0] = ("segment_tXYZ", vec![n as u64 * 3, 23], Data::F32(p.clone()));
        cases.push(("shape.npz", shape, ErrorKind::Shape));

        let mut ts_len = standard(n, ts.clone(), q.clone(), p.clone());
        ts_len[2] = ("timestamps_us", vec![n as u64 - 1], Data::I64(ts[1..].to_vec()));
        cases.push(("ts_len.npz", ts_len, ErrorKind::Shape));

        let mut count = standard(n, ts.clone(), q.clone(), p.clone());
        count[4] = ("frameCount", vec![1], Data::I64(vec![n as i64 + 1]));
        cases.push(("count.npz", count, ErrorKind::Shape));

        let mut nan_p = p.clone();
        nan_p[3 * 23 * 3 + 1] = f32::NAN;
        cases.push(("nan.npz", standard(n, ts.clone(), q.clone(), nan_p), ErrorKind::NotFinite));

        let mut nan_q = q.clone();
        nan_q[2 * 92] = f64::NAN;
        cases.push(("nan_q.npz", standard(n, ts.clone(), nan_q, p.clone()), ErrorKind::NotFinite));

        let mut zero_first = q.clone();
        zero_first[8..12].fill(0.0);
        cases.push(("zero_first.npz", standard(n, ts.clone(), zero_first, p.clone()), ErrorKind::NotFinite));

        let mut back = ts.clone();
        back[4] = back[3];
        cases.push(("repeat.npz", standard(n, back, q.clone(), p.clone()), ErrorKind::NonMonotonic));

        let mut gap = ts.clone();
        for t in gap.iter_mut().skip(4) {
            *t += 3 * 4167; // three dropped frames: snapping would shift the end by 12.5 ms
        }
        cases.push(("gap.npz", standard(n, gap, q.clone(), p.clone()), ErrorKind::NonMonotonic));

        for (name, arrays, kind) in cases {
            let path = d.path().join(name);
            write(&path, &arrays);
            let e = read_nymeria_xdata(&path).unwrap_err();
            assert_eq!(e.kind(), Some(kind), "{name}: {e}");
            assert!(e.to_string().contains(name), "{e}");
        }
        // Locations: a key, or a frame.
        let mut nan_p = p.clone();
        nan_p[3 * 23 * 3 + 1] = f32::NAN;
        let path = d.path().join("where.npz");
        write(&path, &standard(n, ts.clone(), q.clone(), nan_p));
        assert!(read_nymeria_xdata(&path).unwrap_err().to_string().contains("frame 3"));
        let path = d.path().join("not_a_zip.npz");
        std::fs::write(&path, b"hello").unwrap();
        assert_eq!(read_nymeria_xdata(&path).unwrap_err().kind(), Some(ErrorKind::Syntax));
        assert!(matches!(read_nymeria_xdata(&d.path().join("absent.npz")), Err(Error::Io { .. })));
    }
}
