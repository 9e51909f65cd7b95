//! Typed errors of hmd2-eval. Each names the file, model or option and what is wrong.

use std::path::PathBuf;

/// Errors of an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// An option of [`crate::EvalConfig`] is out of range.
    #[error("{option}: {detail}")]
    InvalidOption {
        /// The option (field name, with the command-line flag).
        option: &'static str,
        /// What is wrong and what is allowed.
        detail: String,
    },
    /// A file or folder could not be read, listed or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file does not parse, or a report does not serialise.
    #[error("{}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: serde_json::Error,
    },
    /// The split file has no list for the requested subset.
    #[error("{}: no `{subset}` list", path.display())]
    NoSplitList {
        /// The split file.
        path: PathBuf,
        /// The subset asked for (`test`, `val`, …).
        subset: String,
    },
    /// The style filter keeps no sequence.
    #[error("no sequence of the `{subset}` split has the style `{style}`")]
    NoSuchStyle {
        /// The subset.
        subset: String,
        /// The style asked for.
        style: String,
    },
    /// There is nothing to evaluate.
    #[error("no sequences to evaluate in {}", dir.display())]
    NoSequences {
        /// The sequences folder.
        dir: PathBuf,
    },
    /// A sequence could not be read or has no usable ground truth.
    #[error("sequence {}: {source}", path.display())]
    Sequence {
        /// The sequence folder.
        path: PathBuf,
        /// hmd2-core's error.
        #[source]
        source: hmd2_core::Error,
    },
    /// A sequence has no ground-truth body.
    #[error("sequence {}: no ground-truth body", path.display())]
    NoGroundTruth {
        /// The sequence folder.
        path: PathBuf,
    },
    /// A model package could not be opened or run.
    #[error("model {}: {source}", path.display())]
    Model {
        /// The package folder.
        path: PathBuf,
        /// hmd2-infer's error.
        #[source]
        source: hmd2_infer::InferError,
    },
    /// A model's skeleton differs from the ground truth's.
    #[error("{}: the model's skeleton {model_joints:?} differs from the sequence {sequence}'s {sequence_joints:?}", model.display())]
    SkeletonMismatch {
        /// The package folder.
        model: PathBuf,
        /// The model's joint names.
        model_joints: Vec<String>,
        /// The sequence.
        sequence: String,
        /// The sequence's joint names.
        sequence_joints: Vec<String>,
    },
    /// The motion encoder failed on a motion.
    #[error("motion encoder on {what}: {source}")]
    Features {
        /// Which motion (ground truth or a model's, and the sequence).
        what: String,
        /// hmd2-infer's error.
        #[source]
        source: hmd2_infer::InferError,
    },
    /// A metric could not be computed (lengths disagree, too few values).
    #[error("{what}: {source}")]
    Metric {
        /// Which metric on which motion.
        what: String,
        /// hmd2-core's error.
        #[source]
        source: hmd2_core::Error,
    },
    /// A plot could not be drawn or written.
    #[error("plot {plot}: {detail}")]
    Plot {
        /// The plot.
        plot: String,
        /// plotters' error.
        detail: String,
    },
}

impl EvalError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| EvalError::Io { path, source }
    }

    pub(crate) fn json(path: impl Into<PathBuf>) -> impl FnOnce(serde_json::Error) -> Self {
        let path = path.into();
        move |source| EvalError::Json { path, source }
    }

    pub(crate) fn model(path: impl Into<PathBuf>) -> impl FnOnce(hmd2_infer::InferError) -> Self {
        let path = path.into();
        move |source| EvalError::Model { path, source }
    }
}

/// Result of hmd2-eval.
pub type Result<T, E = EvalError> = std::result::Result<T, E>;
