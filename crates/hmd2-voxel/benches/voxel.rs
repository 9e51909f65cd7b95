//! `cargo bench -p hmd2-voxel`: per-frame latency (CPU grid, one thread) and batch throughput
//! (CPU grid on all cores; GPU when an adapter exists) on synthetic buildings of 10k, 100k and 1M
//! points (fixed point density, so bigger scenes are bigger, not denser; see
//! `hmd2_voxel::synthetic`), head walking through them at 60 Hz.
//!
//! Throughput is reported by criterion as elements/s = frames/s.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use hmd2_voxel::{synthetic, SceneIndex, VoxelGrid, VOXELS_PER_FRAME};

const SIZES: [usize; 3] = [10_000, 100_000, 1_000_000];

fn label(n: usize) -> String {
    match n {
        1_000_000 => "1M".into(),
        n => format!("{}k", n / 1000),
    }
}

fn scene(n: usize, frames: usize) -> (SceneIndex, Vec<hmd2_core::Iso3>) {
    let points = synthetic::building(n, 1);
    let poses = synthetic::walk(synthetic::building_side_m(n), frames, 2);
    (SceneIndex::new(&points).expect("synthetic scene"), poses)
}

fn frame_latency(c: &mut Criterion) {
    let mut g = c.benchmark_group("cpu_frame");
    g.measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    for n in SIZES {
        let (index, poses) = scene(n, 3000);
        let mut grid: VoxelGrid = [0.0; VOXELS_PER_FRAME];
        let mut k = 0usize;
        g.bench_function(BenchmarkId::from_parameter(label(n)), |b| {
            b.iter(|| {
                index.voxelize_frame_into(&poses[k % poses.len()], &mut grid).expect("frame");
                k += 1;
                std::hint::black_box(&grid);
            })
        });
    }
    g.finish();
}

fn batch_cpu(c: &mut Criterion) {
    let frames = 6000;
    let mut g = c.benchmark_group("cpu_batch");
    g.sample_size(10).measurement_time(Duration::from_secs(5)).warm_up_time(Duration::from_secs(1));
    g.throughput(Throughput::Elements(frames as u64));
    for n in SIZES {
        let (index, poses) = scene(n, frames);
        let mut out = vec![0.0f32; frames * VOXELS_PER_FRAME];
        g.bench_function(BenchmarkId::from_parameter(label(n)), |b| {
            b.iter(|| index.voxelize_batch_into(&poses, &mut out, |_| {}).expect("batch"))
        });
    }
    g.finish();
}

#[cfg(feature = "gpu")]
fn batch_gpu(c: &mut Criterion) {
    use hmd2_voxel::{wgpu, GpuContext};
    let ctx = match GpuContext::new() {
        Ok(ctx) => ctx,
        Err(e) => {
            eprintln!("gpu_batch skipped: {e}");
            return;
        }
    };
    eprintln!("gpu_batch on {} ({:?})", ctx.adapter_info().name, ctx.adapter_info().device_type);
    // lavapipe runs a few thousand frames/s: keep the batch small there.
    let frames = if ctx.adapter_info().device_type == wgpu::DeviceType::Cpu { 2000 } else { 16_384 };
    let mut g = c.benchmark_group("gpu_batch");
    g.sample_size(10).measurement_time(Duration::from_secs(8)).warm_up_time(Duration::from_secs(1));
    g.throughput(Throughput::Elements(frames as u64));
    for n in SIZES {
        let (index, poses) = scene(n, frames);
        let mut gpu = ctx.voxelizer(&index).expect("upload");
        let mut out = vec![0.0f32; frames * VOXELS_PER_FRAME];
        g.bench_function(BenchmarkId::from_parameter(label(n)), |b| {
            b.iter(|| gpu.voxelize_batch_into(&poses, &mut out, |_| {}).expect("gpu batch"))
        });
    }
    g.finish();
}

#[cfg(feature = "gpu")]
criterion_group!(benches, frame_latency, batch_cpu, batch_gpu);
#[cfg(not(feature = "gpu"))]
criterion_group!(benches, frame_latency, batch_cpu);
criterion_main!(benches);
