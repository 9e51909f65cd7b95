//! Typed errors. Every error on user data names the file (or the input), the place in it
//! (line, frame, key, joint) and the problem, so a user can fix the file without a debugger.

use std::fmt;
use std::path::PathBuf;

/// Where in an input a problem was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// 1-based line of a text file.
    Line(u64),
    /// 0-based frame of a motion or trajectory.
    Frame(usize),
    /// A named field, key, column or element.
    Field(String),
    /// The input as a whole (e.g. it is empty).
    Whole,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(l) => write!(f, "line {l}"),
            Location::Frame(i) => write!(f, "frame {i}"),
            Location::Field(s) => write!(f, "{s}"),
            Location::Whole => write!(f, "whole file"),
        }
    }
}

/// The class of a data problem; tests and callers match on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The file ends before the format says it should (missing values, frames, closing braces).
    Truncated,
    /// A required CSV column, npz key or XML element is absent.
    Missing,
    /// A number is NaN or infinite, or a quaternion has (near) zero norm where that cannot be repaired.
    NotFinite,
    /// Timestamps go backwards or repeat.
    NonMonotonic,
    /// A joint or segment name is not known to the skeleton in use.
    UnknownJoint,
    /// The input holds no usable records.
    Empty,
    /// Text that does not follow the format's grammar, or a number that does not parse.
    Syntax,
    /// An array has the wrong shape or lengths disagree.
    Shape,
    /// A count, size, rate or span beyond a documented limit (docs/design.md §8): real data never
    /// reaches it, and memory must stay bounded by what the input really holds.
    Limit,
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            ErrorKind::Truncated => "truncated",
            ErrorKind::Missing => "missing",
            ErrorKind::NotFinite => "not finite",
            ErrorKind::NonMonotonic => "non-monotonic",
            ErrorKind::UnknownJoint => "unknown joint",
            ErrorKind::Empty => "empty",
            ErrorKind::Syntax => "syntax",
            ErrorKind::Shape => "shape",
            ErrorKind::Limit => "beyond a limit",
        };
        f.write_str(s)
    }
}

/// Errors of hmd2-core.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system reported.
        #[source]
        source: std::io::Error,
    },
    /// The file was read but its content is wrong.
    #[error("{path}: {at}: {kind}: {detail}")]
    Data {
        /// The file.
        path: PathBuf,
        /// Where in it (line, row, field, or the whole file).
        at: Location,
        /// The problem class.
        kind: ErrorKind,
        /// What exactly is wrong, for a person.
        detail: String,
    },
    /// In-memory input handed to a function is inconsistent (wrong lengths, bad skeleton).
    #[error("{what}: {kind}: {detail}")]
    Invalid {
        /// The input (e.g. `skeleton xsens23`, `motion`).
        what: String,
        /// The problem class.
        kind: ErrorKind,
        /// What exactly is wrong, for a person.
        detail: String,
    },
}

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }

    /// An [`Error::Data`]: `path` was read, and at `at` its content has problem `kind`.
    pub fn data(path: impl Into<PathBuf>, at: Location, kind: ErrorKind, detail: impl Into<String>) -> Self {
        Error::Data { path: path.into(), at, kind, detail: detail.into() }
    }

    /// An [`Error::Invalid`]: the in-memory input `what` has problem `kind`.
    pub fn invalid(what: impl Into<String>, kind: ErrorKind, detail: impl Into<String>) -> Self {
        Error::Invalid { what: what.into(), kind, detail: detail.into() }
    }

    /// The problem class, `None` for I/O errors.
    pub fn kind(&self) -> Option<ErrorKind> {
        match self {
            Error::Io { .. } => None,
            Error::Data { kind, .. } | Error::Invalid { kind, .. } => Some(*kind),
        }
    }
}

/// `Result` with hmd2-core's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
