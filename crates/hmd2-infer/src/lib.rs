//! # hmd2-infer
//!
//! The inference engine of hmd2: it turns the head trajectory of AR glasses (and the SLAM points
//! around it) into a full body, with a model package trained by `training/` (docs/design.md §2.5–2.6).
//!
//! - [`package`]: model packages (`manifest.json` + ONNX graphs), validated before use; a
//!   package that does not match the engine is refused with a message saying what differs.
//! - [`runtime`]: loading ONNX Runtime (`ort`, `load-dynamic`) from the file given to
//!   [`runtime::set_library_path`] or named by `ORT_DYLIB_PATH`; sessions with one intra-op
//!   thread.
//! - [`engine`]: the [`Engine`] (a package's sessions: the denoiser with bound, preallocated
//!   tensors, the PC encoder, or the regressor baseline) runs one window of DDIM with inpainting
//!   and decodes it to stitched joints. Its building blocks (sessions, DDIM schedule, one window)
//!   are public only with the `internals` feature, for benches and golden tests.
//! - [`sampler`]: autoregressive inpainting with latency h (the windowing rules, including the
//!   first-window rule) and the offline sampler for whole sequences (K seeded samples).
//! - [`tracker`]: the streaming tracker for an XR runtime; [`scene`]: its growing point cloud.
//! - [`stature`]: the wearer's stature from the head's height above the floor in the points (or
//!   an override), and the skeleton scaled to it: the engine does not need the wearer's bones.
//!
//! ## Units and frames
//! Metres, seconds, radians; 60 Hz frames. The world is the SLAM world, gravity-aligned, **Z up**.
//! Input poses are `T_world_device` (Aria) and become `T_world_head = T_world_device ·
//! T_device_head` ([`hmd2_core::calibration::default_T_device_head`] by default); the head frame
//! is +X forward, +Y left, +Z up. The model works in each window's canonical frame
//! ([`hmd2_core::features::CanonicalFrame`]: first head at the origin, heading along +X) and
//! outputs local joint rotations in 6D (first two matrix columns); the root's goes back to the
//! world by the window's yaw, then FK with the subject's bone offsets (given, or the package's
//! mean offsets scaled to the wearer's stature, [`stature`]) and stitching to the
//! measured head give global joint transforms `T_world_joint`. Conversion to OpenXR's Y-up
//! spaces is described in [`tracker`].
//!
//! ## Threads
//! An [`engine::Engine`] (and so a [`tracker::Tracker`]) owns its ONNX sessions and is `Send`,
//! not `Sync`: one thread owns and drives it. The tracker is fed from other threads through a
//! [`tracker::TrackerFeeder`] (bounded channel) and read through a [`tracker::PoseReader`]; both
//! are `Clone + Send + Sync`. Each session uses one intra-op thread by default
//! ([`runtime::SessionConfig`]); offline voxelisation uses rayon's pool.
//!
//! ## Errors
//! Every fallible call returns [`InferError`], whose variants tell a bad argument from a bad
//! file or package, a runtime problem, a failure of the PC feature thread and an internal bug.
//!
//! ## Example: a recording, offline
//! Tell the engine where ONNX Runtime is (here: `ORT_DYLIB_PATH`, else the checkout's `.venv`),
//! open a package and sample the body of a whole head trajectory with its scene points
//! (`examples/offline.rs` does the same with a recording read from disk, `examples/stream.rs`
//! streams one through the [`Tracker`]).
//! ```
//! # fn main() -> hmd2_infer::Result<()> {
//! use hmd2_infer::{runtime, sample_sequence, Engine, EngineOptions, ModelPackage, OfflineInput, OfflineOptions};
//!
//! if std::env::var_os(runtime::ORT_DYLIB_ENV).is_none() {
//!     let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv");
//!     if let Some(lib) = runtime::find_in_venv(&venv) {
//!         runtime::set_library_path(lib)?;
//!     }
//! }
//! // The tiny test package (random weights, T = 32); a real one is `models/hmd2`.
//! let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny-diffusion");
//! let mut engine = Engine::new(ModelPackage::open(&dir)?, &EngineOptions { samples: 2, ..Default::default() })?;
//! // 100 frames (60 Hz) of T_world_head walking through a synthetic building.
//! let side = hmd2_voxel::synthetic::building_side_m(5_000);
//! let heads = hmd2_voxel::synthetic::walk(side, 100, 1);
//! let points = hmd2_voxel::synthetic::building(5_000, 1);
//! let input = OfflineInput { T_world_head: &heads, points: Some(&points), image: None, offsets: None, height_m: None };
//! let out = sample_sequence(&mut engine, &input, &OfflineOptions { seed: 7, ..Default::default() }, |_, _| {})?;
//! assert_eq!(out.motions.len(), 2); // K = 2 samples
//! assert_eq!(out.motions[0].frames(), 100);
//! assert!(out.used_pc);
//! // The skeleton: the package's mean offsets scaled to the stature estimated from the points.
//! println!("stature {}", out.stature.describe());
//! # Ok(())
//! # }
//! ```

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
pub mod motion_encoder;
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
pub mod stature;
pub mod tracker;

pub use engine::{Engine, EngineOptions, Timings};
pub use error::{InferError, Result};
pub use motion_encoder::MotionEncoder;
pub use package::{ModelKind, ModelPackage, Precision};
pub use sampler::{sample_sequence, BodyFrame, OfflineInput, OfflineOptions, OfflineOutput};
pub use stature::{StatureEstimate, StatureSource};
pub use tracker::{HeadSample, Tracker, TrackerConfig};
