//! `hmd2 bench`: latency and throughput of the engine on this machine, and the same model in
//! PyTorch eager side by side.
//!
//! Inputs are synthetic (hmd2-voxel's building scene and walk) so the bench needs no data. All
//! sessions run with one intra-op thread (docs/design.md §7). Measured: one denoiser call (fp32 and,
//! when the package has it, int8), one window of S steps, the PC feature of one frame (voxels +
//! encoder), decoding + FK + stitching of one frame, the streaming tracker at latency h (default
//! 10) fed at full speed (per-push latency and frames/s end to end), and the offline sampler at
//! h = 180. PyTorch: `training/hmd2_training/bench_torch.py` run by the project's `.venv` python
//! on the package's `torch_*.pt` weights, one thread.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use hmd2_core::glam::Vec3;
use hmd2_core::Iso3;
use hmd2_infer::engine::{decode_frame, sample_rngs, WindowConditions};
use hmd2_infer::package::{ModelPackage, Precision};
use hmd2_infer::runtime::SessionConfig;
use hmd2_infer::sampler::{sample_sequence, OfflineInput, OfflineOptions};
use hmd2_infer::session::DenoiserSession;
use hmd2_infer::tracker::{HeadSample, Tracker, TrackerConfig};
use hmd2_infer::{Engine, EngineOptions};

use crate::infer::{repo_root, resolve_model, UNTRAINED_NOTE};

#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    /// Model package (default: models/<default>, else the tiny untrained package).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Streaming latency h (frames).
    #[arg(long, default_value_t = 10)]
    pub latency: usize,
    /// Offline latency h (frames).
    #[arg(long, default_value_t = 180)]
    pub offline_latency: usize,
    /// DDIM steps (default: the package's).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Denoiser precision for the tracker and offline runs: auto, fp32 or int8.
    #[arg(long, default_value = "auto")]
    pub precision: String,
    /// Seconds of simulated 60 Hz input for the streaming run.
    #[arg(long, default_value_t = 30.0)]
    pub stream_seconds: f64,
    /// Seconds of simulated sequence for the offline run.
    #[arg(long, default_value_t = 120.0)]
    pub offline_seconds: f64,
    /// Calls per latency measurement.
    #[arg(long, default_value_t = 100)]
    pub repeats: usize,
    /// Skip the PyTorch comparison.
    #[arg(long)]
    pub no_torch: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, serde::Serialize)]
struct Stat {
    median_ms: f64,
    p99_ms: f64,
    n: usize,
}

fn stat(mut ms: Vec<f64>) -> Stat {
    ms.sort_by(f64::total_cmp);
    let n = ms.len();
    if n == 0 {
        return Stat { median_ms: f64::NAN, p99_ms: f64::NAN, n };
    }
    let q = |p: f64| ms[((p * (n - 1) as f64).round() as usize).min(n - 1)];
    Stat { median_ms: q(0.5), p99_ms: q(0.99), n }
}

fn time_ms(repeats: usize, mut f: impl FnMut() -> Result<()>) -> Result<Stat> {
    for _ in 0..3.min(repeats) {
        f()?;
    }
    let mut v = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let t0 = Instant::now();
        f()?;
        v.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    Ok(stat(v))
}

/// A deterministic pseudo-random fill (the values do not matter for timing).
fn fill(v: &mut [f32], seed: u32) {
    let mut s = seed.wrapping_mul(747_796_405).wrapping_add(1);
    for x in v {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        *x = (s as f32 / u32::MAX as f32) * 2.0 - 1.0;
    }
}

fn denoiser_stat(package: &ModelPackage, graph: &'static str, repeats: usize) -> Result<Stat> {
    let mut d = DenoiserSession::new(package, graph, 1, &SessionConfig::default())?;
    let (t, f, p) = (package.window(), package.motion_dim(), package.pc_dim());
    let mut head = vec![0.0; t * 18];
    fill(&mut head, 1);
    let mut pc = vec![0.0; t * p];
    fill(&mut pc, 2);
    d.set_conditions(&head, (p > 0).then_some(pc.as_slice()), true, None, false)?;
    let mut x = vec![0.0; t * f];
    fill(&mut x, 3);
    let mut y = vec![0.0; t * f];
    time_ms(repeats, || Ok(d.step(&x, 500.0, &mut y)?))
}

#[allow(non_snake_case)]
fn synthetic(frames: usize, seed: u64) -> (Vec<Iso3>, Vec<Vec3>) {
    let n = 40_000;
    let side = hmd2_voxel::synthetic::building_side_m(n);
    (hmd2_voxel::synthetic::walk(side, frames, seed), hmd2_voxel::synthetic::building(n, seed))
}

fn torch_side(model: &Path, steps: usize) -> Result<serde_json::Value> {
    let root = repo_root().context("not inside an hmd2 checkout")?;
    let py = root.join(".venv/bin/python");
    if !py.is_file() {
        anyhow::bail!("{} not found (run `make venv`)", py.display());
    }
    let out = std::process::Command::new(&py)
        .args(["-m", "hmd2_training.bench_torch", "--package"])
        .arg(model.canonicalize().unwrap_or_else(|_| model.to_path_buf()))
        .args(["--steps", &steps.to_string(), "--batch", "1", "--threads", "1"])
        .current_dir(root.join("training"))
        .env("OMP_NUM_THREADS", "1")
        .env("OMP_PROC_BIND", "true")
        .env("OMP_PLACES", "cores")
        .output()
        .with_context(|| format!("running {}", py.display()))?;
    if !out.status.success() {
        anyhow::bail!("bench_torch failed: {}", String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or(""));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or("");
    serde_json::from_str(line).with_context(|| format!("parsing bench_torch output `{line}`"))
}

pub fn run(a: &BenchArgs) -> Result<()> {
    let (model, untrained) = resolve_model(a.model.as_deref(), true)?;
    if untrained {
        eprintln!("{UNTRAINED_NOTE}\n(bench numbers of the tiny package are NOT those of a shipped model)");
    }
    let package = ModelPackage::open(&model)?;
    let precision: Precision = a.precision.parse()?;
    let steps = a.steps.unwrap_or(package.manifest.defaults.steps);
    let graph = package.denoiser_graph(precision)?;
    let (t, f) = (package.window(), package.motion_dim());
    let mut res = serde_json::Map::new();
    let mut put = |k: &str, v: serde_json::Value| {
        res.insert(k.to_string(), v);
    };
    put("model", package.manifest.name.clone().into());
    put("untrained_random_package", untrained.into());
    put("window", t.into());
    put("steps", steps.into());
    put("graph", graph.into());
    put("threads_per_session", 1.into());

    // One denoiser call.
    let fp32 = denoiser_stat(&package, "denoiser", a.repeats)?;
    let int8 = if package.has_int8() { Some(denoiser_stat(&package, "denoiser_int8", a.repeats)?) } else { None };
    let chosen = if graph == "denoiser_int8" { int8.unwrap_or(fp32) } else { fp32 };
    put("denoiser_ms", chosen.median_ms.into());
    put("denoiser_p99_ms", chosen.p99_ms.into());
    put("denoiser_fp32_ms", fp32.median_ms.into());
    put("denoiser_int8_ms", int8.map(|s| s.median_ms).into());

    // One window (S steps, T − h frames inpainted), PC feature of a frame, FK of a frame.
    let opts = EngineOptions { precision, steps: Some(steps), ..Default::default() };
    let mut engine = Engine::new(package.clone(), &opts)?;
    let p = engine.pc_dim();
    let mut head = vec![0.0; t * 18];
    fill(&mut head, 4);
    let mut pc = vec![0.0; t * p];
    fill(&mut pc, 5);
    let mut known = vec![0.0; t * f];
    fill(&mut known, 6);
    let mut out = vec![0.0; t * f];
    let mut rngs = sample_rngs(0, 1);
    let n_known = t - a.latency.min(t);
    let window = time_ms(a.repeats.div_ceil(3).max(10), || {
        let cond = WindowConditions { head: &head, pc: (p > 0).then_some(pc.as_slice()), image: None };
        Ok(engine.run_window(&cond, Some((&known, n_known)), &mut rngs, &mut out)?)
    })?;
    put("window_ms", window.median_ms.into());
    put("window_p99_ms", window.p99_ms.into());
    let wt = engine.timings();
    put(
        "window_split_ms",
        serde_json::json!({
            "denoiser_per_call": wt.denoiser.as_secs_f64() * 1e3 / wt.denoiser_calls.max(1) as f64,
            "ddim_per_window": wt.scheduler.as_secs_f64() * 1e3 / wt.windows.max(1) as f64,
        }),
    );

    let (poses, points) = synthetic((a.offline_seconds.max(a.stream_seconds) * 60.0) as usize + 1, 3);
    let index = hmd2_voxel::SceneIndex::new(&points)?;
    let mut grid = Box::new([0.0f32; hmd2_voxel::VOXELS_PER_FRAME]);
    let mut feat = Vec::new();
    let mut i = 0;
    let pc_frame = if p > 0 {
        Some(time_ms(a.repeats, || {
            i = (i + 1) % poses.len();
            index.voxelize_frame_into(&poses[i], &mut grid)?;
            Ok(engine.encode_pc(&grid[..], &mut feat)?)
        })?)
    } else {
        None
    };
    put("pc_frame_ms", pc_frame.map(|s| s.median_ms).into());
    let skeleton = package.skeleton.clone();
    let offsets = skeleton.rest_offsets();
    let (mut l, mut g) = (Vec::new(), Vec::new());
    let fk = time_ms(a.repeats * 10, || {
        i = (i + 1) % poses.len();
        Ok(decode_frame(&skeleton, &offsets, &known[..f], 0.3, &poses[i], &mut l, &mut g)?)
    })?;
    put("fk_frame_ms", fk.median_ms.into());

    // Streaming tracker at latency h, fed at full speed.
    let stream_frames = (a.stream_seconds * 60.0) as usize;
    let mut tracker = Tracker::new(
        Engine::new(package.clone(), &opts)?,
        TrackerConfig { latency: Some(a.latency), ..Default::default() },
    )?;
    tracker.add_points(&points);
    #[allow(non_snake_case)]
    let T_head_device = tracker_calibration_inverse();
    let mut push_ms = Vec::with_capacity(stream_frames);
    let mut drained = Vec::new();
    let t0 = Instant::now();
    for (k, pose) in poses.iter().take(stream_frames).enumerate() {
        let s = HeadSample::new(k as f64 / 60.0, *pose * T_head_device);
        let c0 = Instant::now();
        tracker.push(s)?;
        tracker.drain_into(&mut drained);
        push_ms.push(c0.elapsed().as_secs_f64() * 1e3);
    }
    let stream_wall = t0.elapsed().as_secs_f64();
    let st = tracker.stats();
    let tt = tracker.engine().timings();
    let push = stat(push_ms);
    let frames_out = st.frames_out.max(1) as f64;
    put("stream_latency", tracker.latency().into());
    put("stream_h10_fps", (st.frames_out as f64 / stream_wall).into());
    put("stream_h10_p99_ms", push.p99_ms.into());
    put("stream_h10_median_ms", push.median_ms.into());
    put(
        "stream_split_ms_per_frame",
        serde_json::json!({
            "pc_features": (tt.voxels + tt.pc_encoder).as_secs_f64() * 1e3 / frames_out,
            "denoiser": tt.denoiser.as_secs_f64() * 1e3 / frames_out,
            "ddim": tt.scheduler.as_secs_f64() * 1e3 / frames_out,
            "fk": tt.fk.as_secs_f64() * 1e3 / frames_out,
        }),
    );

    // Offline at h = 180.
    let off_frames = (a.offline_seconds * 60.0) as usize;
    let mut engine = Engine::new(package.clone(), &opts)?;
    let input = OfflineInput {
        T_world_head: &poses[..off_frames],
        points: Some(&points),
        image: None,
        offsets: None,
        height_m: None,
    };
    let t0 = Instant::now();
    let r = sample_sequence(
        &mut engine,
        &input,
        &OfflineOptions { latency: a.offline_latency, seed: 0, ..Default::default() },
        |_, _| {},
    )?;
    let off_wall = t0.elapsed().as_secs_f64();
    let off_fps = off_frames as f64 / off_wall;
    let ot = r.timings;
    put("offline_latency", r.latency.into());
    put("offline_h180_fps", off_fps.into());
    put("offline_15min_s", (54_000.0 / off_fps).into());
    put(
        "offline_split_s",
        serde_json::json!({
            "pc_features": (ot.voxels + ot.pc_encoder).as_secs_f64(), "denoiser": ot.denoiser.as_secs_f64(),
            "ddim": ot.scheduler.as_secs_f64(), "fk": ot.fk.as_secs_f64(), "windows": ot.windows, "wall": off_wall
        }),
    );

    // PyTorch eager.
    let torch = if a.no_torch {
        None
    } else {
        torch_side(&model, steps).map_err(|e| eprintln!("PyTorch side skipped: {e:#}")).ok()
    };
    if let Some(tj) = &torch {
        let tw = tj["window_ms"]["median_ms"].as_f64().unwrap_or(f64::NAN);
        let td = tj["denoiser"]["median_ms"].as_f64().unwrap_or(f64::NAN);
        put("torch_denoiser_ms", td.into());
        put("torch_window_ms", tw.into());
        put("torch_ratio", (tw / window.median_ms).into());
        put("torch_denoiser_ratio_fp32", (td / fp32.median_ms).into());
        put("torch_version", tj["torch_version"].clone());
    }

    if a.json {
        println!("{}", serde_json::Value::Object(res));
        return Ok(());
    }
    let v = serde_json::Value::Object(res);
    let num = |k: &str| v[k].as_f64().map_or("—".to_string(), |x| format!("{x:.3}"));
    println!(
        "hmd2 bench — {} (T={t}, S={steps}, {graph}, 1 thread per session){}",
        package.manifest.name,
        if untrained { "  [UNTRAINED tiny package]" } else { "" }
    );
    println!("{:<44} {:>12} {:>12}", "", "median ms", "p99 ms");
    println!("{:<44} {:>12.3} {:>12.3}", "denoiser call, fp32", fp32.median_ms, fp32.p99_ms);
    if let Some(s) = int8 {
        println!("{:<44} {:>12.3} {:>12.3}", "denoiser call, int8", s.median_ms, s.p99_ms);
    }
    println!("{:<44} {:>12.3} {:>12.3}", format!("window ({steps} steps, {graph})"), window.median_ms, window.p99_ms);
    println!("  window split: {}", v["window_split_ms"]);
    if let Some(s) = pc_frame {
        println!("{:<44} {:>12.3} {:>12.3}", "PC feature of a frame (voxels + encoder)", s.median_ms, s.p99_ms);
    }
    println!("{:<44} {:>12.4} {:>12.4}", "decode + FK + stitch of a frame", fk.median_ms, fk.p99_ms);
    println!(
        "{:<44} {:>12.3} {:>12.3}",
        format!("tracker push, h={}", tracker_latency(&v)),
        push.median_ms,
        push.p99_ms
    );
    println!();
    println!(
        "streaming h={}: {} frames/s end to end (target ≥ 120; p99 push {:.1} ms, target < 167)",
        tracker_latency(&v),
        num("stream_h10_fps"),
        push.p99_ms
    );
    println!("  per frame ms: {}", v["stream_split_ms_per_frame"]);
    println!(
        "offline h={}: {} frames/s → 15 min in {} s (target ≤ 60)",
        r.latency,
        num("offline_h180_fps"),
        num("offline_15min_s")
    );
    println!("  seconds: {}", v["offline_split_s"]);
    match &torch {
        Some(_) => println!(
            "PyTorch eager (1 thread): denoiser {} ms, window {} ms → engine {}× faster per window ({}× per fp32 call)",
            num("torch_denoiser_ms"),
            num("torch_window_ms"),
            num("torch_ratio"),
            num("torch_denoiser_ratio_fp32")
        ),
        None => println!("PyTorch side: not run"),
    }
    Ok(())
}

fn tracker_latency(v: &serde_json::Value) -> u64 {
    v["stream_latency"].as_u64().unwrap_or(0)
}

#[allow(non_snake_case)]
fn tracker_calibration_inverse() -> Iso3 {
    TrackerConfig::default().T_device_head.inverse()
}
