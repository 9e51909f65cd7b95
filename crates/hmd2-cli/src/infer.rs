//! `hmd2 infer`: the body of a whole recording with a model package (offline sampler).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use hmd2_core::glam::Vec3;
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{Motion, Sequence};
use hmd2_infer::package::{subject_offsets, ModelPackage, Precision};
use hmd2_infer::sampler::{sample_sequence, OfflineInput, OfflineOptions, OfflineOutput, DEFAULT_OFFLINE_LATENCY};
use hmd2_infer::{Engine, EngineOptions};

#[derive(Args, Debug, Clone)]
pub struct InferArgs {
    /// A Nymeria sequence folder, a bare Aria MPS folder, or a folder written by `hmd2 dataset`.
    #[arg(long)]
    pub sequence: PathBuf,
    /// Model package folder (default: the shipped default in models/, see `hmd2 demo`).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Latency h in frames (the paper's offline default is 180; clamped to 3T/4 when h > T).
    #[arg(long, default_value_t = DEFAULT_OFFLINE_LATENCY)]
    pub latency: usize,
    /// DDIM steps (default: the package's).
    #[arg(long)]
    pub steps: Option<usize>,
    /// DDIM η (default: the package's, usually 0).
    #[arg(long)]
    pub eta: Option<f64>,
    /// Classifier-free guidance weight on the PC condition (default: the package's, usually 1).
    #[arg(long)]
    pub guidance: Option<f32>,
    /// Initial-noise scale of the diffusion sampler (default: the package's, usually 1).
    #[arg(long)]
    pub temperature: Option<f32>,
    /// Number of samples K (diversity); sample k>0 of FILE.glb goes to FILE_sample<k>.glb.
    #[arg(long, default_value_t = 1)]
    pub samples: usize,
    /// Write one body, the mean of the K samples (their 6D rotations averaged per frame), instead
    /// of K. At τ = 0 the K samples are equal; the mean matters only when sampling (τ > 0).
    #[arg(long)]
    pub mean_of_samples: bool,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Denoiser precision: auto (the package's default), fp32 or int8.
    #[arg(long, default_value = "auto")]
    pub precision: String,
    /// Precomputed image embeddings, `.npy` [N, D] at 30 or 60 Hz from the trajectory's start.
    #[arg(long)]
    pub image_embeddings: Option<PathBuf>,
    /// Rate of the image embeddings (default: inferred from their count, 30 or 60).
    #[arg(long)]
    pub image_fps: Option<f64>,
    /// Subject bone offsets (JSON: {"offsets": {"<joint>": [x,y,z]}, "scale": s}); default: the package's.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// The wearer's stature in metres: the skeleton is the package's mean one scaled to it
    /// (overrides the estimate from the points; like OpenXR's XR_META_body_tracking_calibration).
    /// Without it, and without --calibration, the stature is estimated from the head's height
    /// above the floor in the points, else the package's mean stature is used (said on stderr).
    #[arg(long, conflicts_with = "calibration")]
    pub height: Option<f32>,
    /// Do not give the scene points to the model (use the learned null PC feature); they still
    /// tell the stature estimate.
    #[arg(long)]
    pub no_pc: bool,
    /// Lift feet below the floor found in the points onto it (two-bone IK; hmd2-core `contact`).
    /// Off by default: it removes floor penetration but did not lower the validation error
    /// (docs/results/floor-contact/).
    #[arg(long)]
    pub floor_contact: bool,
    /// Output file: .glb, .bvh or .npz (with its `.json` side file). Never an input or a file
    /// inside the input sequence; an existing file is replaced only with `--force`.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace existing output files.
    #[arg(long)]
    pub force: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The output formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Glb,
    Bvh,
    Npz,
}

fn format_of(p: &Path) -> Result<Format> {
    match p.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("glb") => Ok(Format::Glb),
        Some("bvh") => Ok(Format::Bvh),
        Some("npz") => Ok(Format::Npz),
        _ => bail!("--out {}: the extension must be .glb, .bvh or .npz", p.display()),
    }
}

/// The hmd2 checkout (a folder with `crates/hmd2-infer`), if we run inside one.
pub(crate) fn repo_root() -> Option<PathBuf> {
    hmd2_infer::package::repo_root()
}

/// The tiny random package used when no trained model is shipped.
pub(crate) fn tiny_package() -> Option<PathBuf> {
    repo_root().map(|r| r.join("crates/hmd2-infer/tests/data/tiny-diffusion")).filter(|p| p.is_dir())
}

/// The shipped default model (see [`hmd2_infer::package::default_model`]).
pub(crate) fn default_model() -> Result<Option<PathBuf>> {
    Ok(hmd2_infer::package::default_model()?)
}

/// The package to use: `--model`, else the shipped default; `allow_tiny` falls back to the tiny
/// random package (with a loud note) when models/ has none. Returns (path, is_untrained_fallback).
pub(crate) fn resolve_model(model: Option<&Path>, allow_tiny: bool) -> Result<(PathBuf, bool)> {
    if let Some(m) = model {
        return Ok((m.to_path_buf(), false));
    }
    if let Some(m) = default_model()? {
        return Ok((m, false));
    }
    if allow_tiny {
        if let Some(t) = tiny_package() {
            return Ok((t, true));
        }
    }
    bail!(
        "no model package: models/ has none yet; pass --model DIR (for testing the pipeline: \
         --model crates/hmd2-infer/tests/data/tiny-diffusion, an UNTRAINED random package)"
    )
}

pub(crate) const UNTRAINED_NOTE: &str = "NOTE: no trained model in models/ — using crates/hmd2-infer/tests/data/tiny-diffusion, an UNTRAINED RANDOM package. \
The motion it writes is noise-shaped and says nothing about the method; it only exercises the pipeline.";

/// What `run_offline` returns.
pub(crate) struct Inferred {
    pub output: OfflineOutput,
    pub package: ModelPackage,
    pub frames: usize,
    pub wall_s: f64,
    pub points: usize,
    pub steps: usize,
    pub graph: &'static str,
}

/// On stderr: the outliers dropped from the sequence's points, and a run without usable points
/// (no point file, or none passes the filter): it goes on without the scene (docs/design.md §8).
pub(crate) fn warn_points(seq: &Sequence, points: &[Vec3]) {
    if let Some(w) = seq.paths.points.as_deref().and_then(|p| seq.points_dropped.warning(p)) {
        eprintln!("{w}");
    }
    if points.is_empty() {
        match seq.paths.points.as_deref() {
            None => eprintln!(
                "warning: {}: no semidense_points.csv.gz or global_points.csv.gz next to the trajectory; running without the scene",
                seq.paths.root.display()
            ),
            Some(p) => eprintln!(
                "warning: {}: no usable point (none finite, near and confident enough); running without the scene",
                p.display()
            ),
        }
    }
}

/// Loads the sequence and runs the offline sampler.
pub(crate) fn run_offline(a: &InferArgs, model: &Path) -> Result<Inferred> {
    let t_start = Instant::now();
    let package = ModelPackage::open(model)?;
    let seq = Sequence::load(&a.sequence).with_context(|| format!("loading {}", a.sequence.display()))?;
    #[allow(non_snake_case)]
    let (times, T_world_head) = seq.T_world_head_at(hmd2_core::ENGINE_FPS)?;
    let n = T_world_head.len();
    // With --no-pc the engine does not use the points as a condition (use_pc = false), but they
    // still tell the wearer's stature.
    let points: Vec<Vec3> = seq.points.as_ref().map(|p| p.filtered(ConfidenceFilter::default())).unwrap_or_default();
    if !a.no_pc {
        warn_points(&seq, &points);
    }
    // A calibration file gives the offsets; otherwise the engine scales the mean skeleton to the
    // stature (--height, else estimated from the points).
    let offsets = match &a.calibration {
        Some(c) => Some(subject_offsets(&package.skeleton, Some(c))?),
        None => None,
    };

    let image = match &a.image_embeddings {
        Some(p) => Some(load_image_embeddings(p, a.image_fps, &times)?),
        None => None,
    };
    if image.is_some() && package.image_dim() == 0 {
        eprintln!("warning: the package has no image condition; --image-embeddings is ignored");
    }
    let precision: Precision = a.precision.parse()?;
    let options = EngineOptions {
        precision,
        steps: a.steps,
        eta: a.eta,
        samples: a.samples,
        mean_of_samples: a.mean_of_samples,
        use_pc: !a.no_pc,
        guidance: a.guidance,
        temperature: a.temperature,
        ..Default::default()
    };
    let mut engine = Engine::new(package.clone(), &options)?;
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(n as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:40}] {pos}/{len} frames ({per_sec}, eta {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b.set_message("sampling");
        b
    };
    let input = OfflineInput {
        T_world_head: &T_world_head,
        points: (!points.is_empty()).then_some(points.as_slice()),
        image: image.as_ref().map(|(v, d)| (v.as_slice(), *d)),
        offsets: offsets.as_deref(),
        height_m: a.height,
    };

    let output = sample_sequence(
        &mut engine,
        &input,
        &OfflineOptions { latency: a.latency, seed: a.seed, floor_contact: a.floor_contact },
        |done, _| bar.set_position(done as u64),
    )?;
    bar.finish_and_clear();
    Ok(Inferred {
        output,
        frames: n,
        wall_s: t_start.elapsed().as_secs_f64(),
        points: points.len(),
        steps: engine.steps(),
        graph: engine.graph(),
        package,
    })
}

/// Reads `[N, D]` embeddings at 30 or 60 Hz and resamples them (linearly) to the 60 Hz `times`.
fn load_image_embeddings(path: &Path, fps: Option<f64>, times: &[f64]) -> Result<(Vec<f32>, usize)> {
    let (shape, data) = hmd2_infer::npy::read_npy_f32(path)?;
    let [rows, d] = shape[..] else { bail!("{}: expected a 2-D array [N, D], got shape {shape:?}", path.display()) };
    let (rows, d) = (rows as usize, d as usize);
    if rows == 0 || d == 0 {
        bail!("{}: empty embeddings", path.display());
    }
    let duration = times.last().copied().unwrap_or(0.0);
    let fps = match fps {
        Some(f) if f > 0.0 => f,
        Some(f) => bail!("--image-fps {f} must be positive"),
        None => {
            let expect = |f: f64| (duration * f).round() as i64 + 1;
            if (rows as i64 - expect(60.0)).abs() <= 2 {
                60.0
            } else if (rows as i64 - expect(30.0)).abs() <= 2 {
                30.0
            } else {
                bail!(
                    "{}: {rows} embeddings fit neither 30 nor 60 Hz over {duration:.2} s; pass --image-fps",
                    path.display()
                )
            }
        }
    };
    let mut out = Vec::with_capacity(times.len() * d);
    for &t in times {
        let x = (t * fps).clamp(0.0, (rows - 1) as f64);
        let i = x.floor() as usize;
        let j = (i + 1).min(rows - 1);
        let a = (x - i as f64) as f32;
        for c in 0..d {
            out.push(data[i * d + c] * (1.0 - a) + data[j * d + c] * a);
        }
    }
    Ok((out, d))
}

/// Where sample k is written.
pub(crate) fn sample_path(out: &Path, k: usize) -> PathBuf {
    if k == 0 {
        return out.to_path_buf();
    }
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = out.extension().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    out.with_file_name(format!("{stem}_sample{k}.{ext}"))
}

/// Every file `write_motions` writes for `samples` motions to `out`.
pub(crate) fn output_files(out: &Path, samples: usize) -> Result<Vec<PathBuf>> {
    Ok(match format_of(out)? {
        Format::Glb | Format::Bvh => (0..samples.max(1)).map(|k| sample_path(out, k)).collect(),
        Format::Npz => vec![out.to_path_buf(), out.with_extension("json")],
    })
}

/// Refuses, before any work, outputs that are inputs of the run, lie inside an input folder, are
/// not regular files, or exist (without `force`); docs/design.md §8.
pub(crate) fn check_outputs(outputs: &[PathBuf], inputs: &[&Path], force: bool) -> Result<()> {
    for o in outputs {
        hmd2_core::io::output::check_output(o, inputs, force)?;
    }
    Ok(())
}

/// Writes the motions in the format of `out`'s extension (each file atomically; missing folders
/// are made); returns the files written.
pub(crate) fn write_motions(out: &Path, motions: &[Motion], meta: serde_json::Value) -> Result<Vec<PathBuf>> {
    let format = format_of(out)?;
    let mut written = Vec::new();
    match format {
        Format::Glb | Format::Bvh => {
            for (k, m) in motions.iter().enumerate() {
                let p = sample_path(out, k);
                // hmd2-core's writers are atomic (a temporary file renamed over the target).
                if format == Format::Glb {
                    hmd2_core::io::gltf::write_glb(&p, m, &hmd2_core::io::gltf::GltfOptions::default())?;
                } else {
                    hmd2_core::io::bvh::write_bvh(&p, m, &hmd2_core::io::bvh::BvhWriteOptions::default())?;
                }
                written.push(p);
            }
        }
        Format::Npz => {
            hmd2_core::io::motion_npz::write_motions_npz(out, motions, meta)?;
            written.push(out.to_path_buf());
            written.push(out.with_extension("json"));
        }
    }
    Ok(written)
}

pub(crate) fn summary_json(a: &InferArgs, r: &Inferred, model: &Path, untrained: bool) -> serde_json::Value {
    let t = &r.output.timings;
    serde_json::json!({
        "sequence": a.sequence.display().to_string(),
        "model": model.display().to_string(),
        "model_name": r.package.manifest.name,
        "untrained_random_package": untrained,
        "frames": r.frames,
        "duration_s": r.frames.saturating_sub(1) as f64 / hmd2_core::ENGINE_FPS,
        "fps": hmd2_core::ENGINE_FPS,
        "samples": a.samples,
        "mean_of_samples": a.mean_of_samples,
        "seed": a.seed,
        "latency_requested": a.latency,
        "latency": r.output.latency,
        "window": r.package.window(),
        "steps": r.steps,
        "denoiser_graph": r.graph,
        "scene_points": r.points,
        "used_pc": r.output.used_pc,
        "stature": r.output.stature,
        "floor_contact": r.output.floor.map(|(z, s)| serde_json::json!({
            "floor_z": z, "lifted_leg_frames": s.lifted, "max_lift_m": s.max_lift_m
        })),
        "windows": t.windows,
        "wall_s": r.wall_s,
        "seconds": {
            "voxels": t.voxels.as_secs_f64(), "pc_encoder": t.pc_encoder.as_secs_f64(),
            "denoiser": t.denoiser.as_secs_f64(), "scheduler": t.scheduler.as_secs_f64(), "fk": t.fk.as_secs_f64()
        },
    })
}

pub fn run(a: &InferArgs) -> Result<()> {
    hmd2_infer::engine::check_samples(a.samples)?;
    let samples = if a.mean_of_samples { 1 } else { a.samples };
    let (model, untrained) = resolve_model(a.model.as_deref(), false)?;
    let mut inputs: Vec<&Path> = vec![&a.sequence, &model];
    inputs.extend(a.calibration.as_deref());
    inputs.extend(a.image_embeddings.as_deref());
    check_outputs(&output_files(&a.out, samples)?, &inputs, a.force)?;
    if untrained {
        eprintln!("{UNTRAINED_NOTE}");
    }
    let r = run_offline(a, &model)?;
    let meta = summary_json(a, &r, &model, untrained);
    let files = write_motions(&a.out, &r.output.motions, meta)?;
    let t = &r.output.timings;
    println!(
        "{}: {} frames ({:.1} s) with {} (T={}, h={}, S={}, {}, K={}, {} points{}) in {:.2} s — {:.0} frames/s",
        a.sequence.display(),
        r.frames,
        r.frames as f64 / 60.0,
        r.package.manifest.name,
        r.package.window(),
        r.output.latency,
        r.steps,
        r.graph,
        a.samples,
        r.points,
        if r.output.used_pc { "" } else { ", no PC condition" },
        r.wall_s,
        r.frames as f64 * a.samples as f64 / r.wall_s.max(1e-9)
    );
    println!(
        "  windows {} | voxels {:.2} s | PC encoder {:.2} s | denoiser {:.2} s | DDIM {:.2} s | FK+stitch {:.2} s",
        t.windows,
        t.voxels.as_secs_f64(),
        t.pc_encoder.as_secs_f64(),
        t.denoiser.as_secs_f64(),
        t.scheduler.as_secs_f64(),
        t.fk.as_secs_f64()
    );
    let st = &r.output.stature;
    println!("  stature {}", st.describe());
    if st.source == hmd2_infer::StatureSource::Default {
        eprintln!(
            "note: stature not estimated ({}); the skeleton is the package's mean ({:.2} m); pass --height M to set it",
            st.note.as_deref().unwrap_or("no estimate"),
            st.stature_m
        );
    }
    for f in files {
        println!("  wrote {}", f.display());
    }
    Ok(())
}
