//! # hmd2-voxel
//!
//! The environment feature of hmd2 (docs/design.md §6): per frame, the SLAM points inside a 2 m cube
//! centred 1 m below the head, turned with the head's **yaw only**, summarised as a 10 × 10 × 10
//! grid of truncated distances. The streaming tracker calls it once per frame
//! ([`SceneIndex::voxelize_frame`], [`GpuVoxelizer::voxelize_frame`]); dataset building calls it
//! for whole sequences ([`SceneIndex::voxelize_batch`], [`GpuVoxelizer::voxelize_batch`]).
//!
//! ## Units and frames
//! - Metres. The world frame is gravity-aligned with **+Z up** (hmd2-core's convention); input
//!   poses are `T_world_head` ([`hmd2_core::Iso3`], head +X forward, +Y left, +Z up).
//! - **Cube**: centre `c = p_head − (0, 0, 1 m)`; axes `x̂ = heading`, `ŷ = ẑ × x̂`, `ẑ = up`, where
//!   the heading is [`hmd2_core::features::heading`] (the head's forward axis projected on the
//!   ground plane; when that projection is shorter than 0.1 — looking almost straight down or up —
//!   the head's up axis projected instead, signed so the heading stays continuous). Pitch and roll
//!   never change the grid. The cube's own frame is called the **yaw frame** below.
//! - **Voxels**: 0.2 m; voxel `(i, j, k)` has its centre at `c + R_yaw · (o_i, o_j, o_k)` with
//!   `o_n = (n + ½) · 0.2 − 1` ([`VOXEL_OFFSETS_M`]). Arrays are `[i][j][k]` = `[x][y][z]` in the yaw
//!   frame, C order, k fastest: a frame is `[f32; 1000]` at index `i·100 + j·10 + k`; a batch is
//!   `[frames, 10, 10, 10]` flattened the same way.
//! - **Value**: distance (m) from the voxel centre to the closest point **inside** the cube (yaw-frame
//!   coordinates each in [−1, 1], borders included), truncated at [`TRUNCATION_M`] = 0.1 m: every
//!   value is in [0, 0.1], and 0.1 means "no point within 0.1 m".
//!
//! ## Arithmetic (why CPU and GPU agree to 1e-6 m)
//! All paths evaluate one f32 recipe (see [`cube`]): points are stored relative to a scene origin
//! (an integer-metre point near the centre of the scene's bounding box), the cube centre is
//! `(p_head − (0,0,1)) − origin`, each point's yaw-frame coordinates are
//! `u = fma(cos, dx, sin·dy)`, `w = fma(cos, dy, −(sin·dx))`, `z = dz`, and the squared distance to
//! a voxel centre is `fma(ex, ex, fma(ey, ey, ez·ez))`. Explicit fused multiply-adds leave a GPU
//! compiler nothing to contract, so the inclusion test and the distances are the same operations
//! on both sides; the remaining difference is the GPU's `sqrt` (a few ulp, ≤ 1e-8 m here).
//!
//! ## Paths
//! - [`SceneIndex`]: built once per scene; a uniform hash grid of 0.1 m columns (cells in x, y),
//!   each column's points sorted by z, so a frame touches only the cells its cube reaches.
//! - CPU grid path ([`SceneIndex::voxelize_frame`], parallel over frames in
//!   [`SceneIndex::voxelize_batch`]): each point in the cube updates the one voxel it can be within
//!   0.1 m of (voxel centres are 0.2 m apart, so that is the voxel whose cell holds it).
//! - Brute force ([`SceneIndex::voxelize_frame_brute`], [`SceneIndex::voxelize_batch_brute`]): the definition, literally; the oracle of the tests.
//! - GPU path ([`GpuVoxelizer`], WGSL in `shaders/voxel_distance.wgsl`): one invocation per
//!   (frame, voxel) scanning the ≤ 4 × 4 columns its 0.1 m ball reaches, with per-invocation scans
//!   capped so no invocation loops more than lavapipe's 65,535 iterations (docs/design.md §5).
//!
//! ## Features
//! - `gpu` (default): the wgpu path ([`gpu`], `GpuContext`, `GpuVoxelizer`) and the `wgpu`
//!   re-export. Without it the crate compiles no wgpu, pollster or bytemuck; the CPU paths, the
//!   cube geometry and [`synthetic`] are unchanged. hmd2-infer depends on this crate with
//!   `default-features = false`, so embedding the engine pulls in no GPU stack.
//!
//! ## Example
//! A floor of points every 5 cm and a head 1.7 m above it, looking along +X: the cube spans
//! z ∈ [−0.3, 1.7] m, so the floor passes through the centres of the voxels with k = 1.
//!
//! ```
//! use hmd2_core::Iso3;
//! use hmd2_voxel::glam::{Quat, Vec3};
//! use hmd2_voxel::{voxel_index, SceneIndex, TRUNCATION_M, VOXELS_PER_FRAME};
//!
//! let floor: Vec<Vec3> = (-20..=20)
//!     .flat_map(|x| (-20..=20).map(move |y| Vec3::new(x as f32 * 0.05, y as f32 * 0.05, 0.0)))
//!     .collect();
//! let index = SceneIndex::new(&floor)?; // once per scene
//! let head = Iso3::new(Quat::IDENTITY, Vec3::new(0.0, 0.0, 1.7));
//! let grid = index.voxelize_frame(&head)?; // [f32; 1000], k fastest
//!
//! // Voxel (5, 5, 1) is centred at (0.1, 0.1, 0.0): on a floor point.
//! assert!(grid[voxel_index(5, 5, 1)] < 1e-6);
//! // One layer up (z = 0.2 m) nothing is within 0.1 m: the truncation value.
//! assert_eq!(grid[voxel_index(5, 5, 2)], TRUNCATION_M);
//! // Turning the head up or down (pitch) does not move the cube; only yaw does.
//! let nodding = Iso3::new(Quat::from_rotation_y(0.4), head.translation);
//! let nodded = index.voxelize_frame(&nodding)?;
//! assert!(grid.iter().zip(nodded.iter()).all(|(a, b)| (a - b).abs() <= 1e-6));
//!
//! // Many frames at once, in parallel: `[frames, 10, 10, 10]` flattened.
//! let batch = index.voxelize_batch(&[head, nodding])?;
//! assert_eq!(batch.len(), 2 * VOXELS_PER_FRAME);
//! assert_eq!(batch[..VOXELS_PER_FRAME], grid[..]);
//! # Ok::<(), hmd2_voxel::VoxelError>(())
//! ```
//!
//! `examples/voxelize_points.rs` prints the grid of a real sequence's frame as text slices.

#![allow(non_snake_case)]
#![warn(missing_docs)]

mod cpu;
pub mod cube;
mod error;
#[cfg(feature = "gpu")]
pub mod gpu;
mod index;
pub mod synthetic;

pub use cube::{FrameCube, VOXEL_OFFSETS_M};
pub use error::VoxelError;
#[cfg(feature = "gpu")]
pub use gpu::{GpuContext, GpuVoxelizer};
pub use index::SceneIndex;

pub use glam;
#[cfg(feature = "gpu")]
pub use wgpu;

/// Voxels along each axis of the cube.
pub const GRID_DIM: usize = 10;
/// Voxels per frame (10³).
pub const VOXELS_PER_FRAME: usize = GRID_DIM * GRID_DIM * GRID_DIM;
/// Edge of a voxel (m).
pub const VOXEL_SIZE_M: f32 = 0.2;
/// Half the cube's edge (m): yaw-frame coordinates of included points are in `[−1, 1]`.
pub const CUBE_HALF_EXTENT_M: f32 = 1.0;
/// How far below the head the cube's centre is (m).
pub const CUBE_DROP_M: f32 = 1.0;
/// Distances are truncated here (m); also the value of a voxel with no point within it.
pub const TRUNCATION_M: f32 = 0.1;
/// Edge of a [`SceneIndex`] cell (m).
pub const CELL_SIZE_M: f32 = 0.1;

/// One frame's grid, `[i][j][k]` flattened with k fastest (index `i·100 + j·10 + k`).
pub type VoxelGrid = [f32; VOXELS_PER_FRAME];

/// Checks that a batch output buffer holds `frames × 1000` values (shared by every batch path).
pub(crate) fn check_batch_output(frames: usize, len: usize) -> Result<(), VoxelError> {
    if len == frames * VOXELS_PER_FRAME {
        Ok(())
    } else {
        Err(VoxelError::Shape(format!("output holds {len} values, {frames} frames need {}", frames * VOXELS_PER_FRAME)))
    }
}

/// Flat index of voxel `(i, j, k)` in a [`VoxelGrid`].
#[inline]
pub const fn voxel_index(i: usize, j: usize, k: usize) -> usize {
    (i * GRID_DIM + j) * GRID_DIM + k
}

/// Which implementation computes the grids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Backend {
    /// The definition, literally (all points × all voxels); slow, for checks.
    Brute,
    /// The hash-grid CPU path (parallel over frames in batches).
    CpuGrid,
    /// The wgpu compute path (needs the `gpu` feature).
    Gpu,
}

impl std::str::FromStr for Backend {
    type Err = VoxelError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "brute" => Ok(Backend::Brute),
            "cpu" => Ok(Backend::CpuGrid),
            "gpu" => Ok(Backend::Gpu),
            _ => Err(VoxelError::InvalidInput(format!("unknown backend `{s}` (expected cpu, gpu or brute)"))),
        }
    }
}
