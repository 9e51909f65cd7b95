//! The viewer's typed errors; the window shows them in its error panel instead of crashing.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error(transparent)]
    Core(#[from] hmd2_core::Error),
    #[error(transparent)]
    Infer(#[from] hmd2_infer::InferError),
    #[error(transparent)]
    Voxel(#[from] hmd2_voxel::VoxelError),
    /// A file the viewer was given does not fit (wrong kind, empty, no frames).
    #[error("{path}: {detail}")]
    Input { path: PathBuf, detail: String },
    #[error("GPU: {0}")]
    Gpu(String),
    #[error("{path}: {source}")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
}

pub type Result<T, E = ViewerError> = std::result::Result<T, E>;
