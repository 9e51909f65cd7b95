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
//! - Time: trajectories keep their own timestamps (Aria: µs, ~1 kHz); the engine works at
//!   [`ENGINE_FPS`] = 60 Hz after [`resample`].
//!
//! ## Where things are
//! - Conventions and math: [`transform`] ([`Iso3`]), [`rotation`] (quaternions, Euler orders, 6D),
//!   [`skeleton`] ([`Skeleton::xsens23`], joint groups), [`kinematics`] (FK, stitching to the
//!   head), [`retarget`] (any named skeleton onto another), [`features`] (heading, canonical windows, the 18-d head features), [`resample`],
//!   [`contact`] (the floor from the points, feet lifted onto it), [`metrics`] (MPJPE, Top-5 %,
//!   floor penetration, foot sliding, FID's Fréchet distance, diversity).
//! - Data: [`Sequence`] (a recording folder: trajectory, points, optional ground truth),
//!   [`calibration`] (`T_device_head`), [`io`] (Aria MPS, Nymeria, BVH, MVNX, glTF, motion npz),
//!   [`Motion`] (a body animation on a skeleton), [`golden`] (the definitions as JSON).
//! - Errors: one [`Error`] type naming the file, the place ([`Location`]) and the problem class
//!   ([`ErrorKind`]); readers never panic on bad input.
//!
//! ## Example
//! Read an Aria MPS folder, resample its head trajectory to 60 Hz, and run forward kinematics:
//!
//! ```
//! # #![allow(non_snake_case)]
//! use std::path::Path;
//!
//! use hmd2_core::glam::{Quat, Vec3};
//! use hmd2_core::io::aria::ConfidenceFilter;
//! use hmd2_core::kinematics::forward_kinematics;
//! use hmd2_core::{Sequence, Skeleton, ENGINE_FPS};
//!
//! // The Aria sample next to the repository (`../shared/data`); skipped where it is absent.
//! let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/aria-mps-sample");
//! if root.is_dir() {
//!     let seq = Sequence::load(&root)?;
//!     // ~1 kHz T_world_device → 60 Hz T_world_head = T_world_device · T_device_head.
//!     let (times_s, T_world_head) = seq.T_world_head_at(ENGINE_FPS)?;
//!     assert_eq!(times_s.len(), T_world_head.len());
//!     assert!((times_s[1] - 1.0 / 60.0).abs() < 1e-9);
//!     assert!(T_world_head.len() > 600, "the sample is ~11 s long");
//!     let points = seq.points.as_ref().expect("the sample has SLAM points");
//!     let kept = points.filtered(ConfidenceFilter::default());
//!     assert!(!kept.is_empty() && kept.len() < points.len());
//! }
//!
//! // FK of the Xsens skeleton in its rest pose (identity local rotations, root at the origin).
//! let skeleton = Skeleton::xsens23();
//! let rest = vec![Quat::IDENTITY; skeleton.len()];
//! let T_world_joint = forward_kinematics(&skeleton, &skeleton.rest_offsets(), &rest, Vec3::ZERO)?;
//! let head = T_world_joint[skeleton.head()].translation;
//! assert!(head.z > 0.4 && head.x.abs() < 0.2, "the head stands above the pelvis: {head}");
//! # Ok::<(), hmd2_core::Error>(())
//! ```
//!
//! `examples/read_aria.rs` does the same from the command line; `examples/measure_calibration.rs`
//! measures `R_device_head` from a walking trajectory.

#![warn(missing_docs)]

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
pub mod retarget;
pub mod rotation;
pub mod sequence;
pub mod skeleton;
pub mod transform;

pub use error::{Error, ErrorKind, Location, Result};
pub use motion::Motion;
pub use sequence::Sequence;
pub use skeleton::{Joint, JointGroups, Skeleton};
pub use transform::Iso3;

/// The engine's working rate (docs/design.md §2.1).
pub const ENGINE_FPS: f64 = 60.0;

pub use glam;
