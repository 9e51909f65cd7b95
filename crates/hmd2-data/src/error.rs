//! Typed errors of hmd2-data. Each names the file or option and what is wrong with it.

use std::path::PathBuf;

/// Errors of the dataset builder and the tensor export.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The mocap folder holds no `*.bvh` / `*.bvh.gz` clip.
    #[error("{}: no *.bvh or *.bvh.gz clips found", root.display())]
    NoClips {
        /// The folder that was searched.
        root: PathBuf,
    },
    /// An option of [`crate::DatasetOptions`] is out of range.
    #[error("{option}: {detail}")]
    InvalidOption {
        /// The option (field name, with the command-line flag).
        option: &'static str,
        /// What is wrong and what is allowed.
        detail: String,
    },
    /// A file or folder could not be read, listed, created or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file (clip labels, `hmd2.json`, `split.json`) does not parse.
    #[error("{}: not valid JSON: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        #[source]
        source: serde_json::Error,
    },
    /// A JSON file parses but lacks a field or holds a wrong value.
    #[error("{}: {detail}", path.display())]
    Field {
        /// The file.
        path: PathBuf,
        /// Which field and what is wrong.
        detail: String,
    },
    /// Reading or processing a clip or sequence failed in hmd2-core (BVH, Aria files, FK,
    /// resampling).
    #[error("{}: {source}", path.display())]
    Core {
        /// The clip or sequence folder being processed.
        path: PathBuf,
        /// hmd2-core's error.
        #[source]
        source: hmd2_core::Error,
    },
    /// The voxel grids of a sequence could not be computed.
    #[error("{}: voxel grids: {source}", path.display())]
    Voxel {
        /// The sequence folder.
        path: PathBuf,
        /// hmd2-voxel's error.
        #[source]
        source: hmd2_voxel::VoxelError,
    },
    /// A clip or sequence has no usable content (no frames, no ground-truth body).
    #[error("{}: {detail}", path.display())]
    Content {
        /// The clip or sequence.
        path: PathBuf,
        /// What is missing.
        detail: String,
    },
    /// A skeleton lacks what an operation needs (e.g. trunk joints for the stoop).
    #[error("skeleton {skeleton}: {detail}")]
    Skeleton {
        /// The skeleton's name.
        skeleton: String,
        /// What is missing.
        detail: String,
    },
    /// The sequences of one split do not share a skeleton.
    #[error("{sequence}: {joints} joints, expected {expected} as the split's first sequence")]
    SkeletonMismatch {
        /// The sequence whose skeleton differs.
        sequence: String,
        /// Its joint count.
        joints: usize,
        /// The first sequence's joint count.
        expected: usize,
    },
}

impl DataError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| DataError::Io { path, source }
    }

    pub(crate) fn json(path: impl Into<PathBuf>) -> impl FnOnce(serde_json::Error) -> Self {
        let path = path.into();
        move |source| DataError::Json { path, source }
    }

    pub(crate) fn core(path: impl Into<PathBuf>) -> impl FnOnce(hmd2_core::Error) -> Self {
        let path = path.into();
        move |source| DataError::Core { path, source }
    }
}

/// Result of hmd2-data.
pub type Result<T, E = DataError> = std::result::Result<T, E>;
