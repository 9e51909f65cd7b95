//! The real Aria sample with its real trajectory at 60 Hz: GPU == CPU grid on every frame and
//! voxel, brute force on every 4th frame.

mod common;

use std::path::Path;

#[cfg(feature = "gpu")]
use common::gpu;
use common::{assert_grids_close, assert_in_range, occupied};
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::Sequence;
use hmd2_voxel::SceneIndex;

#[test]
fn aria_sample_all_paths_agree() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/aria-mps-sample");
    if !root.is_dir() {
        eprintln!("skipped: {} not found", root.display());
        return;
    }
    let seq = Sequence::load(&root).unwrap();
    let (_, poses) = seq.T_world_head_at(60.0).unwrap();
    let points = seq.points.as_ref().expect("the sample has points").filtered(ConfidenceFilter::default());
    assert_eq!(points.len(), 22_061);
    assert!(poses.len() > 600, "{} frames", poses.len());
    let index = SceneIndex::new(&points).unwrap();
    let cpu = index.voxelize_batch(&poses).unwrap();
    assert_in_range("aria cpu", &cpu);
    let frames_with_points = cpu.chunks(1000).filter(|g| occupied(g) > 0).count();
    assert!(frames_with_points * 10 > poses.len() * 9, "{frames_with_points} of {} frames see points", poses.len());

    let every4: Vec<_> = poses.iter().step_by(4).copied().collect();
    let brute = index.voxelize_batch_brute(&every4).unwrap();
    let cpu4: Vec<f32> = cpu.chunks(1000).step_by(4).flatten().copied().collect();
    assert_grids_close("aria: grid vs brute", &cpu4, &brute);

    #[cfg(feature = "gpu")]
    {
        let Some(ctx) = gpu() else { return };
        let gpu = ctx.voxelizer(&index).unwrap().voxelize_batch(&poses).unwrap();
        assert_grids_close("aria: gpu vs cpu grid", &gpu, &cpu);
    }
}
