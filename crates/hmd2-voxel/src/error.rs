//! Typed errors of hmd2-voxel.

/// Errors of hmd2-voxel.
#[derive(Debug, thiserror::Error)]
pub enum VoxelError {
    /// A scene point is NaN/infinite or too far from the scene origin for f32 cell indices.
    #[error("scene point {index} is {value:?}: {detail}")]
    BadPoint {
        /// The point's index in the input slice.
        index: usize,
        /// The point as given (world, m).
        value: [f32; 3],
        /// What is wrong with it.
        detail: &'static str,
    },
    /// A head pose is not finite.
    #[error("head pose of frame {frame} is not finite")]
    NonFinitePose {
        /// The pose's index in the input slice (0 for a single frame).
        frame: usize,
    },
    /// An output buffer or input array has the wrong length.
    #[error("shape: {0}")]
    Shape(String),
    /// Any other bad argument.
    #[error("{0}")]
    InvalidInput(String),
    /// No GPU adapter (or device) could be obtained. On Linux without a GPU, lavapipe provides one:
    /// `apt-get install mesa-vulkan-drivers libvulkan1`.
    #[error("no GPU available: {0} (on Linux without a GPU install lavapipe: apt-get install mesa-vulkan-drivers libvulkan1)")]
    GpuUnavailable(String),
    /// The GPU could not hold the scene or a batch (buffer limits).
    #[error("GPU limits: {0}")]
    GpuLimits(String),
    /// A GPU operation failed (validation, mapping, device lost).
    #[error("GPU error: {0}")]
    Gpu(String),
}
