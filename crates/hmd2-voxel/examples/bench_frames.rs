//! Times the voxel paths on one scene and, optionally, exports the scene, the frames and our
//! values so `bench/scipy_compare.py` can time SciPy on exactly the same input and check that it
//! computes the same numbers.
//!
//! ```text
//! cargo run --release -p hmd2-voxel --example bench_frames -- --scene aria|building:N
//!     [--frames F] [--reps R] [--gpu] [--export DIR]
//! ```
//! Prints one JSON object: per-frame latency (one thread; median and mean over the frames, best
//! of R passes), CPU batch throughput (rayon, all cores), GPU batch throughput and per-frame
//! latency when `--gpu`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{Iso3, Sequence};
use hmd2_voxel::glam::Vec3;
use hmd2_voxel::{synthetic, FrameCube, SceneIndex, VoxelGrid, VOXELS_PER_FRAME};

struct Args {
    scene: String,
    frames: usize,
    reps: usize,
    gpu: bool,
    export: Option<PathBuf>,
}

fn parse() -> Result<Args, String> {
    let mut a = Args { scene: "aria".into(), frames: 6000, reps: 5, gpu: false, export: None };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut val = || it.next().ok_or(format!("{k} needs a value"));
        match k.as_str() {
            "--scene" => a.scene = val()?,
            "--frames" => a.frames = val()?.parse().map_err(|e| format!("--frames: {e}"))?,
            "--reps" => a.reps = val()?.parse().map_err(|e| format!("--reps: {e}"))?,
            "--export" => a.export = Some(PathBuf::from(val()?)),
            "--gpu" => a.gpu = true,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
}

/// (points, poses) of the scene.
fn scene(a: &Args) -> Result<(Vec<Vec3>, Vec<Iso3>), String> {
    if a.scene == "aria" {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/aria-mps-sample");
        let seq = Sequence::load(&root).map_err(|e| e.to_string())?;
        let pts = seq.points.as_ref().ok_or("no points")?.filtered(ConfidenceFilter::default());
        let (_, poses) = seq.T_world_head_at(60.0).map_err(|e| e.to_string())?;
        return Ok((pts, poses));
    }
    let n: usize = a
        .scene
        .strip_prefix("building:")
        .ok_or(format!("unknown scene {}", a.scene))?
        .parse()
        .map_err(|e| format!("scene size: {e}"))?;
    let side = synthetic::building_side_m(n);
    Ok((synthetic::building(n, 1), synthetic::walk(side, a.frames, 2)))
}

fn write_npy(path: &Path, shape: &[u64], data: &[f32]) -> std::io::Result<()> {
    use npyz::WriterBuilder;
    let f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut w = npyz::WriteOptions::new().default_dtype().shape(shape).writer(f).begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()
}

#[allow(non_snake_case)]
fn main() -> Result<(), String> {
    let a = parse()?;
    let (points, T_world_head) = scene(&a)?;
    let frames = T_world_head.len();
    let t = Instant::now();
    let index = SceneIndex::new(&points).map_err(|e| e.to_string())?;
    let build_ms = t.elapsed().as_secs_f64() * 1e3;

    // Per-frame latency, one thread.
    let mut grid: VoxelGrid = [0.0; VOXELS_PER_FRAME];
    let mut per_frame = vec![0.0f64; frames];
    let mut best_mean = f64::INFINITY;
    let mut best_median = f64::INFINITY;
    for _ in 0..a.reps {
        for (f, p) in T_world_head.iter().enumerate() {
            let t = Instant::now();
            index.voxelize_frame_into(p, &mut grid).map_err(|e| e.to_string())?;
            per_frame[f] = t.elapsed().as_secs_f64() * 1e6;
            std::hint::black_box(&grid);
        }
        let mean = per_frame.iter().sum::<f64>() / frames as f64;
        let mut sorted = per_frame.clone();
        sorted.sort_by(f64::total_cmp);
        best_mean = best_mean.min(mean);
        best_median = best_median.min(sorted[frames / 2]);
    }

    // Batch throughput, all cores.
    let mut values = vec![0.0f32; frames * VOXELS_PER_FRAME];
    let mut batch_fps = 0.0f64;
    for _ in 0..a.reps {
        let t = Instant::now();
        index.voxelize_batch_into(&T_world_head, &mut values, |_| {}).map_err(|e| e.to_string())?;
        batch_fps = batch_fps.max(frames as f64 / t.elapsed().as_secs_f64());
    }

    let gpu_json = if a.gpu { gpu_json(&index, &T_world_head, &values, a.reps)? } else { String::from("null") };

    let occupied = values.iter().filter(|&&v| v < 0.1).count() as f64 / values.len().max(1) as f64;
    println!(
        "{{\"scene\": \"{}\", \"points\": {}, \"frames\": {frames}, \"index_build_ms\": {build_ms:.2}, \"columns\": {}, \
         \"cpu_frame_us_median\": {best_median:.2}, \"cpu_frame_us_mean\": {best_mean:.2}, \"cpu_batch_fps\": {batch_fps:.0}, \
         \"threads\": {}, \"occupied_fraction\": {occupied:.4}, \"gpu\": {gpu_json}}}",
        a.scene,
        points.len(),
        index.column_count(),
        rayon::current_num_threads()
    );

    if let Some(dir) = &a.export {
        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
        let pts: Vec<f32> = points.iter().flat_map(|p| p.to_array()).collect();
        let cubes: Vec<f32> = T_world_head
            .iter()
            .flat_map(|p| {
                let c = FrameCube::from_T_world_head(p);
                [c.centre_world.x, c.centre_world.y, c.centre_world.z, c.heading.x, c.heading.y]
            })
            .collect();
        let e = |r: std::io::Result<()>| r.map_err(|e| e.to_string());
        e(write_npy(&dir.join("points.npy"), &[points.len() as u64, 3], &pts))?;
        e(write_npy(&dir.join("cubes.npy"), &[frames as u64, 5], &cubes))?;
        e(write_npy(&dir.join("values.npy"), &[frames as u64, 10, 10, 10], &values))?;
    }
    Ok(())
}

/// The GPU path's batch throughput, per-frame latency and agreement with the CPU values, as JSON.
#[cfg(feature = "gpu")]
#[allow(non_snake_case)]
fn gpu_json(index: &SceneIndex, T_world_head: &[Iso3], values: &[f32], reps: usize) -> Result<String, String> {
    let frames = T_world_head.len();
    let mut g = hmd2_voxel::GpuVoxelizer::new(index).map_err(|e| e.to_string())?;
    let name = g.context().adapter_info().name.clone();
    let mut gpu_values = Vec::new();
    let mut fps = 0.0f64;
    for _ in 0..reps.min(3) {
        let t = Instant::now();
        gpu_values = g.voxelize_batch(T_world_head).map_err(|e| e.to_string())?;
        fps = fps.max(frames as f64 / t.elapsed().as_secs_f64());
    }
    let n = frames.min(200);
    let t = Instant::now();
    for p in &T_world_head[..n] {
        std::hint::black_box(g.voxelize_frame(p).map_err(|e| e.to_string())?);
    }
    let frame_us = t.elapsed().as_secs_f64() * 1e6 / n as f64;
    let diff = gpu_values.iter().zip(values).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    Ok(format!(
        "{{\"adapter\": \"{name}\", \"batch_fps\": {fps:.1}, \"frame_us\": {frame_us:.1}, \"max_abs_diff_vs_cpu\": {diff:e}}}"
    ))
}

#[cfg(not(feature = "gpu"))]
#[allow(non_snake_case)]
fn gpu_json(_: &SceneIndex, _: &[Iso3], _: &[f32], _: usize) -> Result<String, String> {
    Err("--gpu needs the `gpu` feature (on by default; this build has it off)".into())
}
