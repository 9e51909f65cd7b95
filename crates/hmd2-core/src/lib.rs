//! # hmd2-core
//!
//! The heart of hmd2: skeletons, rotations, forward kinematics, stitching the body to the
//! measured head, head-motion features and window canonicalisation, resampling, the paper's
//! metrics, and exact readers/writers for the real data formats (Aria MPS, Nymeria, BVH, MVNX,
//! glTF). No GPU, no ONNX.
//!
//! ## Units and frames
//! - Metres, seconds, radians. World frames are gravity-aligned with **+Z up**. BVH files (cm,
//!   Y up) are converted once, at the reader boundary.
//! - `T_a_b` ([`Iso3`]) maps points in frame `b` to frame `a`; `T_world_head = T_world_device ·
//!   T_device_head`.
//! - Head convention (Xsens): +X forward, +Y left, +Z up.
//! - Quaternions: glam's [`glam::Quat`] is xyzw; files name their order (see [`rotation`]).
//! - 6D rotations are the first two **columns** of the matrix (see [`rotation`]).

pub mod calibration;
pub mod contact;
pub mod error;
pub mod features;
pub mod golden;
pub mod io;
pub mod kinematics;
pub mod metrics;
pub mod motion;
pub mod resample;
pub mod rotation;
pub mod sequence;
pub mod skeleton;
pub mod transform;

pub use error::{Error, ErrorKind, Location, Result};
pub use motion::Motion;
pub use sequence::Sequence;
pub use skeleton::{Joint, JointGroups, Skeleton};
pub use transform::Iso3;

/// The engine's working rate (DESIGN.md §2.1).
pub const ENGINE_FPS: f64 = 60.0;

pub use glam;
