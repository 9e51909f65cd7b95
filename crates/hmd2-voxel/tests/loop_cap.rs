//! lavapipe stops every shader invocation after 65,535 loop iterations in total, silently
//! (docs/design.md §5). This scene gives one voxel 100,001 candidate points in one 0.1 m cell, with the
//! nearest one scanned **last** (highest z in its z-sorted column): a kernel that scanned them all
//! in one invocation would miss it there and report ~0.061 m instead of ~0.022 m.

mod common;

use common::assert_grids_close;
#[cfg(feature = "gpu")]
use common::gpu;
use hmd2_core::Iso3;
use hmd2_voxel::glam::Vec3;
use hmd2_voxel::synthetic::Rng;
use hmd2_voxel::{voxel_index, SceneIndex};

const CROWD: usize = 100_000;

fn scene() -> (Vec<Vec3>, Vec<Iso3>) {
    // Cube centre (0, 0, 0), yaw 0: voxel (5, 5, 5) is centred at (0.1, 0.1, 0.1).
    let mut rng = Rng::new(3);
    let mut points: Vec<Vec3> = (0..CROWD).map(|_| Vec3::new(0.11, 0.1, rng.range(0.0, 0.04))).collect();
    points.push(Vec3::new(0.11, 0.1, 0.12)); // 0.0224 m from the voxel centre, top of the column
    let poses = (0..32).map(|f| Iso3::from_translation(Vec3::new(f as f32 * 1e-4, 0.0, 1.0))).collect();
    (points, poses)
}

#[test]
fn cpu_sees_the_last_point() {
    let (points, poses) = scene();
    let index = SceneIndex::new(&points).unwrap();
    assert!(index.max_column_len() > 65_535);
    let g = index.voxelize_frame(&poses[0]).unwrap();
    let v = g[voxel_index(5, 5, 5)];
    assert!((v - 0.0005f32.sqrt()).abs() < 1e-6, "{v}");
    let brute = index.voxelize_frame_brute(&poses[0]).unwrap();
    assert_grids_close("grid vs brute", &g[..], &brute[..]);
}

#[cfg(feature = "gpu")]
#[test]
fn gpu_chunked_scan_is_not_truncated() {
    let Some(ctx) = gpu() else { return };
    let (points, poses) = scene();
    let index = SceneIndex::new(&points).unwrap();
    let cpu = index.voxelize_batch(&poses).unwrap();
    let mut g = ctx.voxelizer(&index).unwrap();
    assert!(g.candidate_bound() > 65_535, "bound {}", g.candidate_bound());
    assert!(g.chunks() >= 4, "{} chunks", g.chunks());
    let gpu = g.voxelize_batch(&poses).unwrap();
    assert_grids_close("gpu vs cpu with 100k points in one cell", &gpu, &cpu);

    // What the cap does without chunks (informational: a driver without the cap passes too).
    g.set_chunk_size_unchecked(u32::MAX / 2);
    let raw = g.voxelize_frame(&poses[0]).unwrap();
    let (want, got) = (cpu[voxel_index(5, 5, 5)], raw[voxel_index(5, 5, 5)]);
    if (want - got).abs() > 1e-6 {
        eprintln!("unchunked scan on {}: {got} instead of {want} (loop cap truncation)", ctx.adapter_info().name);
    } else {
        eprintln!("unchunked scan on {}: no truncation", ctx.adapter_info().name);
    }
}
