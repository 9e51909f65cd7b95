//! # hmd2-infer
//!
//! The inference engine of hmd2: it turns the head trajectory of AR glasses (and the SLAM points
//! around it) into a full body, with a model package trained by `training/` (docs/design.md §2.5–2.6).
//!
//! - [`package`]: model packages (`manifest.json` + ONNX graphs), validated before use; a
//!   package that does not match the engine is refused with a message saying what differs.
//! - [`runtime`]: finding and loading ONNX Runtime (`ort`, `load-dynamic`; the library of the
//!   PyPI `onnxruntime` wheel, `ORT_DYLIB_PATH` to override), sessions with one intra-op thread.
//! - [`schedule`]: the DDIM scheduler (any step count, η), apart from the sessions.
//! - [`session`]: the denoiser session (bound, preallocated tensors), the PC encoder and the
//!   regressor baseline.
//! - [`engine`]: one window of sampling with inpainting; decoding to stitched joints.
//! - [`sampler`]: autoregressive inpainting with latency h (the windowing rules, including the
//!   first-window rule) and the offline sampler for whole sequences (K seeded samples).
//! - [`tracker`]: the streaming tracker for an XR runtime; [`scene`]: its growing point cloud.
//!
//! ## Units and frames
//! Metres, seconds, radians; 60 Hz frames. The world is the SLAM world, gravity-aligned, **Z up**.
//! Input poses are `T_world_device` (Aria) and become `T_world_head = T_world_device ·
//! T_device_head` ([`hmd2_core::calibration::default_T_device_head`] by default); the head frame
//! is +X forward, +Y left, +Z up. The model works in each window's canonical frame
//! ([`hmd2_core::features::CanonicalFrame`]: first head at the origin, heading along +X) and
//! outputs local joint rotations in 6D (first two matrix columns); the root's goes back to the
//! world by the window's yaw, then FK with the subject's bone offsets and stitching to the
//! measured head give global joint transforms `T_world_joint`. Conversion to OpenXR's Y-up
//! spaces is described in [`tracker`].
//!
//! ## Threads
//! An [`engine::Engine`] (and so a [`tracker::Tracker`]) owns its ONNX sessions and is `Send`,
//! not `Sync`: one thread owns and drives it. The tracker is fed from other threads through a
//! [`tracker::TrackerFeeder`] (bounded channel) and read through a [`tracker::PoseReader`]; both
//! are `Clone + Send + Sync`. Each session uses one intra-op thread by default
//! ([`runtime::SessionConfig`]); offline voxelisation uses rayon's pool.

#![warn(missing_docs)]

/// Declares a function or struct `pub` with the `internals` feature (benches, golden tests and
/// `hmd2 bench` time the engine's stages one by one) and `pub(crate)` without it, so that the
/// engine's building blocks are not part of the embedder's API.
macro_rules! internal {
    ($(#[$attr:meta])* fn $($rest:tt)*) => {
        #[cfg(feature = "internals")]
        $(#[$attr])* pub fn $($rest)*
        #[cfg(not(feature = "internals"))]
        $(#[$attr])* pub(crate) fn $($rest)*
    };
    ($(#[$attr:meta])* struct $($rest:tt)*) => {
        #[cfg(feature = "internals")]
        $(#[$attr])* pub struct $($rest)*
        #[cfg(not(feature = "internals"))]
        $(#[$attr])* pub(crate) struct $($rest)*
    };
}

pub mod engine;
pub mod error;
pub mod npy;
pub mod package;
pub mod runtime;
pub mod sampler;
pub mod scene;
#[cfg(feature = "internals")]
pub mod schedule;
#[cfg(not(feature = "internals"))]
pub(crate) mod schedule;
#[cfg(feature = "internals")]
pub mod session;
#[cfg(not(feature = "internals"))]
pub(crate) mod session;
pub mod tracker;

pub use engine::{Engine, EngineOptions, Timings};
pub use error::{InferError, Result};
pub use package::{ModelKind, ModelPackage, Precision};
pub use sampler::{sample_sequence, BodyFrame, OfflineInput, OfflineOptions, OfflineOutput};
pub use tracker::{HeadSample, Tracker, TrackerConfig};
