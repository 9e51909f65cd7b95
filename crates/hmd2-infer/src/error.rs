//! Typed errors of hmd2-infer. Each names what was wrong and, where the user can fix it, how.

use std::path::PathBuf;

/// Errors of hmd2-infer.
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// The ONNX Runtime shared library was not found (see [`crate::runtime::find_onnxruntime`]).
    #[error("ONNX Runtime not found: {0}")]
    RuntimeNotFound(String),
    /// The library was found but could not be loaded (wrong file, too old a version, …).
    #[error("cannot load ONNX Runtime from {}: {detail} (ONNX Runtime 1.{min_minor} or newer is needed: run `make venv`, which installs the onnxruntime wheel, or set ORT_DYLIB_PATH to such a library)", path.display())]
    RuntimeLoad { path: PathBuf, detail: String, min_minor: u32 },
    /// A model package is missing a file, is inconsistent, or does not match what the engine expects.
    #[error("model package {}: {detail}", path.display())]
    Package { path: PathBuf, detail: String },
    /// An ONNX Runtime call failed.
    #[error("ONNX Runtime: {context}: {source}")]
    Ort {
        context: String,
        #[source]
        source: ort::Error,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An error from hmd2-core (readers, FK, features).
    #[error(transparent)]
    Core(#[from] hmd2_core::Error),
    /// An error from hmd2-voxel (scene points, poses).
    #[error(transparent)]
    Voxel(#[from] hmd2_voxel::VoxelError),
    /// An argument or input array is wrong (lengths, ranges, non-finite values).
    #[error("{0}")]
    InvalidInput(String),
}

impl InferError {
    pub(crate) fn package(path: impl Into<PathBuf>, detail: impl Into<String>) -> Self {
        InferError::Package { path: path.into(), detail: detail.into() }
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
