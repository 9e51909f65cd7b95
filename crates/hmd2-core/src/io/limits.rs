//! The input limits (docs/design.md §8): each count, size or span a reader accepts is bounded by a
//! default that real data never reaches, so that a hostile or corrupt file is a clear
//! [`ErrorKind::Limit`](crate::error::ErrorKind::Limit) error naming the file and the limit
//! instead of a multi-GB allocation, an abort or minutes of silent work. Memory then stays
//! proportional to what an input really holds, never to what a header claims.
//!
//! The limits in force are process-wide ([`limits`], [`set_limits`]): the readers are called from
//! deep inside the dataset builder, the evaluator and the viewer, and one setting per process is
//! what a user raising a limit means. `hmd2 --max-joints 5000 inspect big.bvh` (and the other
//! `--max-*` options of the CLI) raise them; an embedder calls [`set_limits`] once.
//!
//! ```
//! use hmd2_core::io::limits::{limits, set_limits, Limits};
//!
//! assert_eq!(limits(), Limits::default());
//! set_limits(Limits { max_joints: 5_000, ..limits() });
//! assert_eq!(limits().max_joints, 5_000);
//! # set_limits(Limits::default());
//! ```

use std::io::{self, Read};
use std::path::{Path, PathBuf};
use std::sync::RwLock;

use crate::error::{Error, ErrorKind, Location};

/// The limits every reader applies. Each default is far above real data (the numbers in
/// brackets are the largest of the real samples and datasets hmd2 reads).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Frames of a BVH, MVNX, npz or glTF motion (default 10 M: 23 h at 120 Hz; [Nymeria ~1 M]).
    pub max_frames: usize,
    /// Joints of a skeleton read from a file (default 1,000; [BVH with fingers ~70]).
    pub max_joints: usize,
    /// Channels of one BVH frame (default 6,000: six per joint at [`Limits::max_joints`]).
    pub max_channels: usize,
    /// Points of a SLAM point file (default 50 M, ~1 GB in memory; [a long Aria recording ~10 M]).
    pub max_points: usize,
    /// Bytes of one line of a CSV or BVH text, decompressed (default 1 MiB; [a BVH frame line
    /// ~2 KB, a CSV row ~200 B]). Bounds what a line without a newline (e.g. 1 GB of zeros in a
    /// 1 MB gzip) can take.
    pub max_line_bytes: usize,
    /// Samples K one inference may ask for (default 100; [the paper's diversity uses 10]); the
    /// memory of a run is proportional to K × frames.
    pub max_samples: usize,
    /// A point farther than this from the world origin (m, default 100 km) is an outlier: dropped
    /// and counted, like a non-finite one, not an error.
    pub max_point_distance_m: f32,
    /// The trajectory's timing (gap, span, median rate).
    pub trajectory: TrajectoryLimits,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_frames: 10_000_000,
            max_joints: 1_000,
            max_channels: 6_000,
            max_points: 50_000_000,
            max_line_bytes: 1 << 20,
            max_samples: 100,
            max_point_distance_m: 1.0e5,
            trajectory: TrajectoryLimits::default(),
        }
    }
}

static LIMITS: RwLock<Option<Limits>> = RwLock::new(None);

/// The limits in force ([`Limits::default`] unless [`set_limits`] was called).
pub fn limits() -> Limits {
    LIMITS.read().map(|l| l.unwrap_or_default()).unwrap_or_default()
}

/// Sets the limits of this process (all readers, all threads).
pub fn set_limits(limits: Limits) {
    if let Ok(mut l) = LIMITS.write() {
        *l = Some(limits);
    }
}

/// The error of a count beyond a limit: names the file, the limit, its value and how to raise it.
pub fn limit_error(
    path: &Path,
    at: Location,
    what: &str,
    value: impl std::fmt::Display,
    limit: &str,
    max: impl std::fmt::Display,
) -> Error {
    Error::data(
        path,
        at,
        ErrorKind::Limit,
        format!(
            "{what} {value} exceeds the limit of {max} (Limits::{limit}; raise it with --{})",
            limit.replace('_', "-")
        ),
    )
}

/// Checks `value <= max` ([`limit_error`] otherwise).
pub fn check(path: &Path, at: Location, what: &str, value: usize, limit: &str, max: usize) -> crate::Result<()> {
    if value > max {
        Err(limit_error(path, at, what, value, limit, max))
    } else {
        Ok(())
    }
}

/// The I/O error a [`LineLimited`] reader returns for a line over the limit; the readers turn it
/// into an [`ErrorKind::Limit`] error naming the file and the line ([`line_limit_error`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LineTooLong {
    /// 1-based line that is too long.
    pub line: u64,
    /// The limit, bytes.
    pub max: usize,
}

impl std::fmt::Display for LineTooLong {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {} is longer than {} bytes", self.line, self.max)
    }
}

impl std::error::Error for LineTooLong {}

/// A reader that fails (with [`LineTooLong`]) once a line grows past `max` bytes, so no parser
/// behind it buffers more than that for one line or record.
pub struct LineLimited<R> {
    inner: R,
    max: usize,
    /// Bytes since the last newline.
    run: usize,
    /// 1-based line being read.
    line: u64,
}

impl<R: Read> LineLimited<R> {
    /// Wraps `inner` with a limit of `max` bytes a line.
    pub fn new(inner: R, max: usize) -> Self {
        Self { inner, max, run: 0, line: 1 }
    }
}

impl<R: Read> Read for LineLimited<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            if b == b'\n' {
                self.run = 0;
                self.line += 1;
            } else {
                self.run += 1;
                if self.run > self.max {
                    return Err(io::Error::new(
                        io::ErrorKind::InvalidData,
                        LineTooLong { line: self.line, max: self.max },
                    ));
                }
            }
        }
        Ok(n)
    }
}

/// The [`LineTooLong`] inside an I/O error, if that is what it is.
pub fn line_too_long(e: &io::Error) -> Option<LineTooLong> {
    e.get_ref().and_then(|inner| inner.downcast_ref::<LineTooLong>()).cloned()
}

/// The hmd2 error of a [`LineTooLong`] in `path`.
pub fn line_limit_error(path: impl Into<PathBuf>, l: &LineTooLong) -> Error {
    Error::data(
        path,
        Location::Line(l.line),
        ErrorKind::Limit,
        format!(
            "the line is longer than the limit of {} bytes (Limits::max_line_bytes; raise it with --max-line-bytes)",
            l.max
        ),
    )
}

/// Limits on a trajectory's timing (docs/design.md §8): values real recordings never reach, so
/// that a corrupt timestamp is an error naming the file and the row instead of a multi-GB
/// resampling buffer (a 30-day jump inside an 11 s recording once made the 60 Hz resampler
/// allocate ~5 GB) or minutes of silent work. Each can be raised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryLimits {
    /// The longest gap between two consecutive rows, seconds (default 60: MPS writes ~1 kHz).
    pub max_gap_s: f64,
    /// The longest span from the first row to the last, seconds (default 24 h).
    pub max_span_s: f64,
    /// The lowest median rate, Hz (default 5): timestamps in nanoseconds read as microseconds
    /// give a 1 kHz recording a median rate of 1 Hz.
    pub min_median_rate_hz: f64,
}

impl Default for TrajectoryLimits {
    fn default() -> Self {
        Self { max_gap_s: 60.0, max_span_s: 24.0 * 3600.0, min_median_rate_hz: 5.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_line_stops_the_reader_at_the_limit() {
        let text = format!("ab\n{}\n", "x".repeat(100));
        let mut r = LineLimited::new(text.as_bytes(), 10);
        let mut out = Vec::new();
        let e = r.read_to_end(&mut out).unwrap_err();
        assert_eq!(line_too_long(&e), Some(LineTooLong { line: 2, max: 10 }));
        let e = line_limit_error("big.csv", &line_too_long(&e).unwrap());
        assert_eq!(e.kind(), Some(ErrorKind::Limit));
        let s = e.to_string();
        assert!(s.contains("big.csv") && s.contains("line 2") && s.contains("max_line_bytes"), "{s}");
        let mut ok = Vec::new();
        LineLimited::new("ab\ncd\n".as_bytes(), 2).read_to_end(&mut ok).unwrap();
        assert_eq!(ok, b"ab\ncd\n");
    }
}
