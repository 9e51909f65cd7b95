//! Frame time of the 3D view: one offscreen frame at 1280×720 (scene pass + read-back of the
//! image) with 100k and 1M points, a walking body and the voxel grid, on the adapter wgpu picks
//! (lavapipe on a machine without a GPU). `cargo bench -p hmd2-viewer --bench frame_time`.

use criterion::{criterion_group, criterion_main, Criterion};
use hmd2_core::glam::{Quat, Vec3};
use hmd2_core::Iso3;
use hmd2_viewer::headless::Headless;
use hmd2_viewer::recording::Recording;
use hmd2_viewer::render::PointVertex;
use hmd2_viewer::scene::ViewSettings;
use rand::{Rng, SeedableRng};

/// A 10 m × 10 m × 3 m room: half the points on the floor, the rest on walls and furniture-like
/// boxes, 20 % too uncertain to pass the default filter; a head walking a circle at 1.6 m.
#[allow(non_snake_case)]
fn room(points: usize) -> Recording {
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let pts: Vec<PointVertex> = (0..points)
        .map(|i| {
            let p = match i % 4 {
                0 | 1 => Vec3::new(rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0), 0.0),
                2 => Vec3::new(
                    if rng.gen_bool(0.5) { -5.0 } else { 5.0 },
                    rng.gen_range(-5.0..5.0),
                    rng.gen_range(0.0..3.0),
                ),
                _ => Vec3::new(rng.gen_range(1.0..2.5), rng.gen_range(-2.0..0.0), rng.gen_range(0.0..0.8)),
            };
            let noisy = rng.gen_bool(0.2);
            PointVertex { position: p.to_array(), confidence: if noisy { [0.01, 0.2] } else { [0.0004, 0.01] } }
        })
        .collect();
    let frames = 600;
    let T_world_head: Vec<Iso3> = (0..frames)
        .map(|f| {
            let a = f as f32 / frames as f32 * std::f32::consts::TAU;
            Iso3 {
                rotation: Quat::from_rotation_z(a + std::f32::consts::FRAC_PI_2),
                translation: Vec3::new(2.0 * a.cos(), 2.0 * a.sin(), 1.6),
            }
        })
        .collect();
    let filtered: Vec<Vec3> =
        pts.iter().filter(|p| p.confidence[1] < 0.05).map(|p| Vec3::from_array(p.position)).collect();
    Recording {
        id: Recording::new_id(),
        name: format!("room-{points}"),
        root: std::path::PathBuf::from("synthetic"),
        times_s: (0..frames).map(|f| f as f64 / 60.0).collect(),
        T_world_head,
        points: std::sync::Arc::new(pts),
        floor_z: 0.0,
        ground_truth: None,
        scene_index: hmd2_voxel::SceneIndex::new(&filtered).ok(),
        filtered_points: filtered,
    }
}

fn bench(c: &mut Criterion) {
    let Ok(probe) = Headless::new() else {
        eprintln!("no GPU adapter: nothing to measure");
        return;
    };
    let adapter = probe.adapter_name();
    drop(probe);
    let mut group = c.benchmark_group(format!("frame 1280x720 on {adapter}"));
    group.sample_size(10);
    for points in [100_000usize, 1_000_000] {
        let rec = room(points);
        let mut headless = Headless::new().expect("adapter");
        let mut settings = ViewSettings::default();
        settings.layers.voxels = true;
        group.bench_function(format!("{points} points"), |b| {
            let mut f = 0;
            b.iter(|| {
                f = (f + 7) % rec.frames();
                headless.render(&rec, &[], f, [1280, 720], &settings, None).expect("frame")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
