//! `hmd2 voxelize --sequence SEQ [--backend cpu|gpu|brute] --out voxels.npy`: the environment
//! feature (docs/design.md §6) of every 60 Hz frame of a sequence, as a float32 `.npy` of shape
//! `[frames, 10, 10, 10]` (C order, `[frame][i][j][k]` = yaw-frame x, y, z, k fastest; metres,
//! truncated at 0.1).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{Sequence, ENGINE_FPS};
use hmd2_voxel::{GpuVoxelizer, SceneIndex, VOXELS_PER_FRAME};
use npyz::WriterBuilder;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// Hash-grid CPU path, parallel over frames.
    Cpu,
    /// wgpu compute shader (any Vulkan/Metal/DX12 device; lavapipe without a GPU).
    Gpu,
    /// The definition, literally (slow; for checks).
    Brute,
}

#[derive(clap::Args)]
pub struct VoxelizeArgs {
    /// Sequence folder (Aria MPS output, Nymeria sequence, `hmd2 dataset` output).
    #[arg(long)]
    sequence: PathBuf,
    /// Which implementation computes the grids.
    #[arg(long, value_enum, default_value_t = BackendArg::Cpu)]
    backend: BackendArg,
    /// Output `.npy` (float32 `[frames, 10, 10, 10]`). Never an input or inside the sequence
    /// folder; an existing file is replaced only with `--force`.
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    force: bool,
    /// Confidence filter: keep points with inv_dist_std below this (1/m).
    #[arg(long, default_value_t = ConfidenceFilter::default().max_inv_dist_std)]
    max_inv_dist_std: f32,
    /// Confidence filter: keep points with dist_std below this (m).
    #[arg(long, default_value_t = ConfidenceFilter::default().max_dist_std)]
    max_dist_std: f32,
    /// Worker threads of the CPU paths (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
}

#[allow(non_snake_case)]
pub fn run(args: &VoxelizeArgs) -> anyhow::Result<()> {
    hmd2_core::io::output::check_output(&args.out, &[&args.sequence], args.force)?;
    let t_load = Instant::now();
    let seq = Sequence::load(&args.sequence).with_context(|| format!("loading {}", args.sequence.display()))?;
    let cloud = seq.points.as_ref().with_context(|| {
        format!("{}: no semidense_points.csv.gz / global_points.csv.gz next to the trajectory", args.sequence.display())
    })?;
    let filter = ConfidenceFilter { max_inv_dist_std: args.max_inv_dist_std, max_dist_std: args.max_dist_std };
    if let Some(w) = seq.paths.points.as_deref().and_then(|p| seq.points_dropped.warning(p)) {
        eprintln!("{w}");
    }
    let points = cloud.filtered(filter);
    let (_, T_world_head) = seq.T_world_head_at(ENGINE_FPS)?;
    let frames = T_world_head.len();
    let load_s = t_load.elapsed().as_secs_f64();

    let t_index = Instant::now();
    let index = SceneIndex::new(&points)?;
    let index_ms = t_index.elapsed().as_secs_f64() * 1e3;
    eprintln!(
        "{}: {frames} frames ({:.1} s at {ENGINE_FPS} Hz), {} of {} points pass the filter; loaded in {load_s:.2} s, indexed in {index_ms:.1} ms",
        seq.name,
        frames as f64 / ENGINE_FPS,
        points.len(),
        cloud.len()
    );

    let bar = indicatif::ProgressBar::new(frames as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut values = vec![0.0f32; frames * VOXELS_PER_FRAME];
    let (label, seconds) = match args.backend {
        BackendArg::Cpu | BackendArg::Brute => {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads.unwrap_or(0)).build()?;
            let threads = pool.current_num_threads();
            let t = Instant::now();
            pool.install(|| -> anyhow::Result<()> {
                if args.backend == BackendArg::Cpu {
                    index.voxelize_batch_into(&T_world_head, &mut values, |done| bar.set_position(done as u64))?;
                } else {
                    const BLOCK: usize = 64;
                    for (n, (poses, out)) in
                        T_world_head.chunks(BLOCK).zip(values.chunks_mut(BLOCK * VOXELS_PER_FRAME)).enumerate()
                    {
                        out.copy_from_slice(&index.voxelize_batch_brute(poses)?);
                        bar.set_position((n * BLOCK + poses.len()) as u64);
                    }
                }
                Ok(())
            })?;
            let name = if args.backend == BackendArg::Cpu { "cpu (hash grid)" } else { "brute force" };
            (format!("{name}, {threads} threads"), t.elapsed().as_secs_f64())
        }
        BackendArg::Gpu => {
            let t_setup = Instant::now();
            let mut gpu = GpuVoxelizer::new(&index)?;
            let info = gpu.context().adapter_info().clone();
            let setup_ms = t_setup.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            gpu.voxelize_batch_into(&T_world_head, &mut values, |done| bar.set_position(done as u64))?;
            (
                format!("gpu on {} ({:?}; device + pipelines + upload {setup_ms:.0} ms)", info.name, info.backend),
                t.elapsed().as_secs_f64(),
            )
        }
    };
    bar.finish_and_clear();

    hmd2_core::io::output::write_atomic(&args.out, |w| {
        let mut writer =
            npyz::WriteOptions::new().default_dtype().shape(&[frames as u64, 10, 10, 10]).writer(w).begin_nd()?;
        writer.extend(values.iter().copied())?;
        writer.finish()
    })?;

    let occupied = values.iter().filter(|&&v| v < hmd2_voxel::TRUNCATION_M).count();
    println!("wrote {} [{frames}, 10, 10, 10] float32", args.out.display());
    println!(
        "{frames} frames in {seconds:.3} s: {:.0} frames/s ({label}); {:.1} % of voxels within 0.1 m of a point",
        frames as f64 / seconds.max(1e-9),
        100.0 * occupied as f64 / values.len().max(1) as f64
    );
    Ok(())
}
