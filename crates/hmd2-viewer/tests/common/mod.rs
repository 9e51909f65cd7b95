//! The fixture sequence of the viewer tests, written by code (not committed data): one real
//! Bandai-Namco clip from ../shared as the ground-truth body, the head trajectory from its head
//! joint (through the shipped device calibration), and a synthetic room of points (a floor and a
//! wall, every 7th point too uncertain to pass the default filter).

use std::path::{Path, PathBuf};

use hmd2_core::glam::Vec3;
use hmd2_core::io::aria::{write_points, write_trajectory, PointCloud, Trajectory};
use hmd2_core::io::bvh::{read_bvh_motion, write_bvh, BvhOptions, BvhWriteOptions};

pub const CLIP: &str = "dataset-2/data/dataset-2_walk-turn-left_normal_002.bvh.gz";

/// `../shared/data/bandai-namco`, when this checkout sits beside the shared data.
pub fn bandai() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bandai-namco");
    p.is_dir().then_some(p)
}

/// Writes the fixture into `dir` and returns the sequence folder (`None` without the shared data).
#[allow(non_snake_case)]
pub fn fixture_sequence(dir: &Path) -> Option<PathBuf> {
    let clip = bandai()?.join(CLIP);
    let mut motion = read_bvh_motion(&clip, &BvhOptions::default()).expect("fixture clip");
    if let Some(m) = motion.drop_static_root().expect("root") {
        motion = m;
    }
    motion.skeleton.head_frame = motion.estimate_head_frame().expect("head frame");
    let seq = dir.join("fixture-walk");
    std::fs::create_dir_all(seq.join("body")).unwrap();
    write_bvh(&seq.join("body/body.bvh"), &motion, &BvhWriteOptions::default()).unwrap();

    let T_head_device = hmd2_core::calibration::default_T_device_head().inverse();
    let heads = motion.T_world_head();
    let trajectory = Trajectory {
        timestamps_us: (0..heads.len()).map(|f| (f as f64 * 1e6 / motion.fps) as i64).collect(),
        T_world_device: heads.iter().map(|h| *h * T_head_device).collect(),
        quality_score: vec![1.0; heads.len()],
        gravity_world: None,
    };
    write_trajectory(&seq.join("closed_loop_trajectory.csv"), &trajectory).unwrap();

    let positions = motion.global_positions();
    let floor = positions.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
    let centre = positions.iter().fold(Vec3::ZERO, |a, p| a + *p) / positions.len() as f32;
    let mut points = PointCloud::default();
    let mut push = |p: Vec3, i: usize| {
        let noisy = i.is_multiple_of(7);
        points.positions.push(p);
        points.inv_dist_std.push(if noisy { 0.01 } else { 0.0004 });
        points.dist_std.push(if noisy { 0.2 } else { 0.01 });
    };
    let mut i = 0;
    for a in -30..=30 {
        for b in -30..=30 {
            push(Vec3::new(centre.x + a as f32 * 0.1, centre.y + b as f32 * 0.1, floor), i);
            i += 1;
        }
    }
    for a in -30..=30 {
        for h in 0..=25 {
            push(Vec3::new(centre.x + 3.0, centre.y + a as f32 * 0.1, floor + h as f32 * 0.1), i);
            i += 1;
        }
    }
    write_points(&seq.join("semidense_points.csv.gz"), &points).unwrap();
    Some(seq)
}

/// Whether GPU tests must run (CI sets `HMD2_REQUIRE_GPU=1`); otherwise they skip without an adapter.
pub fn require_gpu() -> bool {
    std::env::var_os("HMD2_REQUIRE_GPU").is_some_and(|v| v != "0")
}
