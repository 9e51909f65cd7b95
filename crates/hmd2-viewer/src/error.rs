//! The viewer's typed errors; the window shows them in its error panel instead of crashing.

use std::path::PathBuf;

/// Everything that can go wrong in the viewer.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// Reading a sequence or motion file (hmd2-core's readers).
    #[error(transparent)]
    Core(#[from] hmd2_core::Error),
    /// Opening a model package or generating with it.
    #[error(transparent)]
    Infer(#[from] hmd2_infer::InferError),
    /// The GPU context or the voxel grid (hmd2-voxel).
    #[error(transparent)]
    Voxel(#[from] hmd2_voxel::VoxelError),
    /// A file the viewer was given does not fit (wrong kind, empty, no frames).
    #[error("{path}: {detail}")]
    Input {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong with it.
        detail: String,
    },
    /// Rendering or reading back a frame failed.
    #[error("GPU: {0}")]
    Gpu(String),
    /// Writing an image (the headless screenshot).
    #[error("{path}: {source}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The encoder's or the file system's error.
        #[source]
        source: image::ImageError,
    },
}

/// The viewer's result type.
pub type Result<T, E = ViewerError> = std::result::Result<T, E>;
