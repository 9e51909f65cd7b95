//! Typed errors of hmd2-infer. Each names what was wrong and, where the user can fix it, how.
//!
//! The variants separate who is at fault: the caller ([`InferError::InvalidArgument`]), a file
//! or package on disk ([`InferError::InvalidFile`], [`InferError::Package`], [`InferError::Io`]),
//! the runtime library ([`InferError::RuntimeNotFound`], [`InferError::RuntimeLoad`],
//! [`InferError::Ort`]), the PC feature thread of the offline sampler ([`InferError::Worker`],
//! [`InferError::WorkerPanicked`]), and hmd2-infer itself ([`InferError::Internal`]: a broken
//! invariant, a bug to report).

use std::path::PathBuf;

/// Errors of hmd2-infer.
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// No ONNX Runtime library was configured, or the configured path names no file (see
    /// [`crate::runtime`]).
    #[error("ONNX Runtime not found: {0}")]
    RuntimeNotFound(String),
    /// The library was found but could not be loaded (wrong file, too old a version, …).
    #[error("cannot load ONNX Runtime from {}: {detail} (ONNX Runtime 1.{min_minor} or newer is needed: run `make venv`, which installs the onnxruntime wheel, or set ORT_DYLIB_PATH to such a library)", path.display())]
    RuntimeLoad {
        /// The library file.
        path: PathBuf,
        /// What ONNX Runtime or the loader reported.
        detail: String,
        /// The oldest supported minor version of ONNX Runtime 1.x.
        min_minor: u32,
    },
    /// [`crate::runtime::set_library_path`] was called after the runtime was loaded from another
    /// file (a process loads ONNX Runtime once).
    #[error("ONNX Runtime is already loaded from {}; cannot switch to {}: set the library path before the first session", loaded.display(), requested.display())]
    RuntimeAlreadyLoaded {
        /// The library in use.
        loaded: PathBuf,
        /// The library asked for.
        requested: PathBuf,
    },
    /// A model package is missing a file, is inconsistent, or does not match what the engine expects.
    #[error("model package {}: {detail}", path.display())]
    Package {
        /// The package folder (or the file in it).
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// An ONNX Runtime call failed.
    #[error("ONNX Runtime: {context}: {source}")]
    Ort {
        /// What hmd2-infer was doing.
        context: String,
        /// The runtime's error.
        #[source]
        source: ort::Error,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is not what it should be (an `.npy` of the wrong type, a
    /// calibration file with a missing joint, …).
    #[error("{}: {detail}", path.display())]
    InvalidFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        detail: String,
    },
    /// An error from hmd2-core (readers, FK, features).
    #[error(transparent)]
    Core(#[from] hmd2_core::Error),
    /// An error from hmd2-voxel (scene points, poses).
    #[error(transparent)]
    Voxel(#[from] hmd2_voxel::VoxelError),
    /// An argument or input array given by the caller is wrong (lengths, ranges, non-finite values).
    #[error("{what}: {why}")]
    InvalidArgument {
        /// Which argument or input.
        what: String,
        /// What is wrong with it.
        why: String,
    },
    /// A request beyond a documented limit (docs/design.md §8), e.g. more samples than
    /// `hmd2_core::io::limits::Limits::max_samples`: memory grows with it.
    #[error("{what} {value} exceeds the limit of {max} (Limits::{limit}; raise it with --{option})")]
    Limit {
        /// What was asked (e.g. `samples`).
        what: String,
        /// How much.
        value: usize,
        /// The limit in force.
        max: usize,
        /// The field of `Limits`.
        limit: &'static str,
        /// The CLI option that raises it.
        option: &'static str,
    },
    /// The PC feature thread of the offline sampler failed; `source` is its error.
    #[error("PC feature thread: {source}")]
    Worker {
        /// The thread's error.
        #[source]
        source: Box<InferError>,
    },
    /// The PC feature thread of the offline sampler panicked (a bug: please report it).
    #[error("the PC feature thread panicked: {0}")]
    WorkerPanicked(String),
    /// An internal invariant of hmd2-infer does not hold (a bug: please report it).
    #[error("internal error in hmd2-infer (please report): {0}")]
    Internal(String),
}

impl InferError {
    pub(crate) fn package(path: impl Into<PathBuf>, detail: impl Into<String>) -> Self {
        InferError::Package { path: path.into(), detail: detail.into() }
    }

    pub(crate) fn invalid(what: impl Into<String>, why: impl Into<String>) -> Self {
        InferError::InvalidArgument { what: what.into(), why: why.into() }
    }

    pub(crate) fn invalid_file(path: impl Into<PathBuf>, detail: impl Into<String>) -> Self {
        InferError::InvalidFile { path: path.into(), detail: detail.into() }
    }

    pub(crate) fn internal(detail: impl Into<String>) -> Self {
        InferError::Internal(detail.into())
    }

    pub(crate) fn ort(context: impl Into<String>) -> impl FnOnce(ort::Error) -> Self {
        let context = context.into();
        move |source| InferError::Ort { context, source }
    }

    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| InferError::Io { path, source }
    }
}

/// Result of hmd2-infer.
pub type Result<T, E = InferError> = std::result::Result<T, E>;
