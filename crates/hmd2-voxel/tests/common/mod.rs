//! Helpers shared by the integration tests.
#![allow(dead_code)]

#[cfg(feature = "gpu")]
use std::sync::OnceLock;

#[cfg(feature = "gpu")]
use hmd2_voxel::{GpuContext, VoxelError};
use hmd2_voxel::{GRID_DIM, VOXELS_PER_FRAME};

/// Parity tolerance (m).
pub const TOL: f32 = 1e-6;

/// The shared GPU context, or `None` (with a printed message) when no adapter exists.
///
/// Policy: GPU tests **fail** when `HMD2_REQUIRE_GPU=1` or `CI` is set (CI installs lavapipe, so
/// a missing adapter there is a broken runner), and skip with a message otherwise.
#[cfg(feature = "gpu")]
pub fn gpu() -> Option<&'static GpuContext> {
    static CTX: OnceLock<Option<GpuContext>> = OnceLock::new();
    CTX.get_or_init(|| match GpuContext::new() {
        Ok(ctx) => {
            let info = ctx.adapter_info();
            eprintln!("GPU: {} ({:?}, {:?})", info.name, info.backend, info.device_type);
            Some(ctx)
        }
        Err(e @ VoxelError::GpuUnavailable(_)) => {
            let required = std::env::var_os("HMD2_REQUIRE_GPU").is_some_and(|v| v != "0")
                || std::env::var_os("CI").is_some_and(|v| !v.is_empty() && v != "false");
            if required {
                panic!("a GPU is required here (CI or HMD2_REQUIRE_GPU): {e}");
            }
            eprintln!("SKIPPING GPU checks: {e}");
            None
        }
        Err(e) => panic!("GPU context: {e}"),
    })
    .as_ref()
}

/// Asserts `|a − b| ≤ TOL` on every voxel, naming the first frame/voxel that differs.
pub fn assert_grids_close(what: &str, a: &[f32], b: &[f32]) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let mut worst = (0.0f32, 0usize);
    for (n, (x, y)) in a.iter().zip(b).enumerate() {
        let d = (x - y).abs();
        if d > worst.0 || d.is_nan() {
            worst = (d, n);
        }
    }
    let (d, n) = worst;
    let (f, v) = (n / VOXELS_PER_FRAME, n % VOXELS_PER_FRAME);
    assert!(
        d <= TOL,
        "{what}: frame {f} voxel ({}, {}, {}): {} vs {} (|diff| {d:e})",
        v / 100,
        (v / GRID_DIM) % GRID_DIM,
        v % GRID_DIM,
        a[n],
        b[n]
    );
}

pub fn assert_in_range(what: &str, a: &[f32]) {
    for (n, x) in a.iter().enumerate() {
        assert!((0.0..=0.1).contains(x), "{what}: value {n} = {x} outside [0, 0.1]");
    }
}

/// Number of voxels that saw a point (value < 0.1).
pub fn occupied(a: &[f32]) -> usize {
    a.iter().filter(|&&x| x < 0.1).count()
}
