//! The crate's error type and its C status codes.

use crate::Hmd2Status;

/// What went wrong in a call of this crate.
#[derive(Debug, thiserror::Error)]
pub enum FfiError {
    /// A required pointer argument was null.
    #[error("{0} is null")]
    Null(&'static str),
    /// An argument is out of range or malformed.
    #[error("invalid argument {what}: {detail}")]
    InvalidArgument {
        /// Which argument.
        what: &'static str,
        /// Why it is refused.
        detail: String,
    },
    /// An output array is shorter than the joint set.
    #[error("{what}: {needed} entries are needed, the array has {got}")]
    BufferTooSmall {
        /// Which array.
        what: &'static str,
        /// Entries needed.
        needed: usize,
        /// Entries given.
        got: usize,
    },
    /// The engine, the package or ONNX Runtime refused (see the message).
    #[error(transparent)]
    Infer(#[from] hmd2_infer::InferError),
    /// A geometry routine of hmd2-core refused.
    #[error(transparent)]
    Core(#[from] hmd2_core::Error),
    /// The worker thread failed earlier (inference error or panic); the tracker stays failed.
    #[error("the tracker's worker failed: {0}")]
    Worker(String),
    /// The worker's input queue is full (inference is behind); the sample was not taken.
    #[error("the input queue is full: the worker is behind; the sample was not taken")]
    QueueFull,
    /// The pose snapshot was being rewritten during every read attempt; try again.
    #[error("the pose snapshot was rewritten during every read attempt; try again")]
    Busy,
    /// A panic was caught at the C boundary.
    #[error("internal panic caught at the C boundary: {0}")]
    Panic(String),
    /// Something that should not happen.
    #[error("internal error: {0}")]
    Internal(String),
}

impl FfiError {
    pub(crate) fn invalid(what: &'static str, detail: impl Into<String>) -> Self {
        FfiError::InvalidArgument { what, detail: detail.into() }
    }

    /// The C status code of this error.
    pub fn status(&self) -> Hmd2Status {
        use hmd2_infer::InferError as E;
        match self {
            FfiError::Null(_) => Hmd2Status::NullArgument,
            FfiError::InvalidArgument { .. } | FfiError::Core(_) => Hmd2Status::InvalidArgument,
            FfiError::BufferTooSmall { .. } => Hmd2Status::BufferTooSmall,
            FfiError::Infer(e) => match e {
                E::RuntimeNotFound(_) | E::RuntimeLoad { .. } | E::RuntimeAlreadyLoaded { .. } | E::Ort { .. } => {
                    Hmd2Status::Runtime
                }
                E::Package { .. } | E::Io { .. } | E::InvalidFile { .. } => Hmd2Status::Package,
                E::InvalidArgument { .. } => Hmd2Status::InvalidArgument,
                _ => Hmd2Status::Internal,
            },
            FfiError::Worker(_) => Hmd2Status::Worker,
            FfiError::QueueFull => Hmd2Status::QueueFull,
            FfiError::Busy => Hmd2Status::Busy,
            FfiError::Panic(_) => Hmd2Status::Panic,
            FfiError::Internal(_) => Hmd2Status::Internal,
        }
    }
}

/// This crate's result type.
pub type Result<T> = std::result::Result<T, FfiError>;
