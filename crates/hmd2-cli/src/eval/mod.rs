//! `hmd2 eval`: the paper's evaluation (DESIGN.md §2.7, supplementary Tab. 1–8, Fig. 2) as one
//! command. Runs every model on every sequence of a split (diffusion models K times with seeds
//! 0..K), compares with the ground-truth body at the ground truth's bone lengths (as the paper),
//! and writes `report.json`, `report.md` and PNG plots.
//!
//! Aggregation: position errors are frame-weighted means over all frames of all sequences
//! (cm); top-5 % is the mean over sequences of each sequence's 95th-percentile per-frame error;
//! each statistic is computed per sample k, then reported as mean ± std over the K samples
//! (with `--mean-of-samples`, of the one body that is the samples' mean).
//! The floor is the ground truth's (5th percentile of its lowest foot joint, the dataset's own
//! definition); foot sliding uses the ground truth's contacts ([`hmd2_core::metrics::FootContact`]
//! defaults: 5 cm, 0.2 m/s). FID and Diversity are in the feature space of
//! [`features::MotionEncoder`]; Diversity is the mean distance of 2,000 random pairs of window
//! features.

mod features;
mod plots;
mod report;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::metrics;
use hmd2_core::{Iso3, Motion, Sequence};
use hmd2_infer::{sample_sequence, Engine, EngineOptions, ModelKind, ModelPackage, OfflineInput, OfflineOptions};
use serde::Serialize;

#[derive(clap::Args)]
pub struct EvalArgs {
    /// A `hmd2 dataset` output folder (with `sequences/` and `split.json`) or a folder of sequences.
    #[arg(long)]
    sequences: PathBuf,
    /// The split file (default: `split.json` beside or above the sequences).
    #[arg(long)]
    split: Option<PathBuf>,
    /// Which split to evaluate.
    #[arg(long, default_value = "test")]
    subset: String,
    /// Model packages to compare (repeat the flag).
    #[arg(long = "model", required = true)]
    models: Vec<PathBuf>,
    /// The FID/Diversity feature space.
    #[arg(long, default_value = "models/motion-encoder")]
    motion_encoder: PathBuf,
    /// Samples per diffusion model (regressors are deterministic: 1).
    #[arg(long, default_value_t = 8)]
    samples: usize,
    /// Score the mean of the K samples (one body per frame; hmd2-infer's
    /// `EngineOptions::mean_of_samples`) instead of each sample.
    #[arg(long)]
    mean_of_samples: bool,
    /// Latency h (clamped to the window, see hmd2-infer); default: the paper's offline 180.
    #[arg(long, default_value_t = 180)]
    latency: usize,
    /// DDIM steps (default: each package's).
    #[arg(long)]
    steps: Option<usize>,
    /// Denoiser precision: auto (each package's default), fp32 or int8.
    #[arg(long, default_value = "auto")]
    precision: String,
    /// Classifier-free guidance weight on the PC condition (default: each package's).
    #[arg(long)]
    guidance: Option<f32>,
    /// Initial-noise scale of the diffusion sampler (default: each package's).
    #[arg(long)]
    temperature: Option<f32>,
    /// Lift feet below the floor (found in the points) onto it, for models with the PC condition
    /// (hmd2-infer's `OfflineOptions::floor_contact`).
    #[arg(long)]
    floor_contact: bool,
    /// Evaluate only the first N sequences of the split (sorted by name).
    #[arg(long)]
    limit: Option<usize>,
    /// Evaluate only the sequences with this style label (`hmd2.json`'s `style`, e.g.
    /// `dataset-2_exhausted`); applied before `--limit`.
    #[arg(long)]
    style: Option<String>,
    /// Also run the latency and steps sweeps of the first diffusion model on this many sequences.
    #[arg(long, default_value_t = 0)]
    sweep_sequences: usize,
    /// Samples per sweep point.
    #[arg(long, default_value_t = 2)]
    sweep_samples: usize,
    /// Output folder.
    #[arg(long)]
    report: PathBuf,
}

/// One evaluation sequence, loaded once.
#[allow(non_snake_case)]
pub struct EvalSequence {
    pub name: String,
    pub content: String,
    pub style: String,
    pub T_world_head: Vec<Iso3>,
    pub points: Vec<hmd2_core::glam::Vec3>,
    pub gt: Motion,
    pub gt_positions: Vec<hmd2_core::glam::Vec3>,
    pub floor_z: f32,
}

fn load_sequence(dir: &Path) -> anyhow::Result<EvalSequence> {
    let seq = Sequence::load(dir)?;
    let (_, heads) = seq.T_world_head_at(hmd2_core::ENGINE_FPS)?;
    let body = seq.body.clone().with_context(|| format!("{}: no ground-truth body", dir.display()))?;
    let body = body.drop_static_root()?.unwrap_or(body);
    let (rots, roots) = hmd2_core::resample::resample_motion(
        &body.local_rotations,
        &body.root_translations,
        body.joints(),
        body.fps,
        hmd2_core::ENGINE_FPS,
    )?;
    let n = heads.len().min(roots.len());
    let j = body.joints();
    let gt = Motion::new(
        body.skeleton.clone(),
        body.offsets.clone(),
        hmd2_core::ENGINE_FPS,
        rots[..n * j].to_vec(),
        roots[..n].to_vec(),
    )?;
    let meta: serde_json::Value = std::fs::read_to_string(dir.join("hmd2.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let label = |k: &str| meta[k].as_str().unwrap_or("unknown").to_string();
    let gt_positions = gt.global_positions();
    Ok(EvalSequence {
        name: seq.name.clone(),
        content: label("content"),
        style: label("style"),
        T_world_head: heads[..n].to_vec(),
        points: seq.points.as_ref().map(|p| p.filtered(ConfidenceFilter::default())).unwrap_or_default(),
        floor_z: crate::dataset::floor_height(&gt),
        gt,
        gt_positions,
    })
}

/// Per-sequence, per-sample statistics.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SeqStats {
    pub frames: usize,
    pub mpjpe_cm: f32,
    pub hand_pe_cm: f32,
    pub upper_pe_cm: f32,
    pub lower_pe_cm: f32,
    pub top5_mpjpe_cm: f32,
    pub top5_upper_pe_cm: f32,
    pub top5_lower_pe_cm: f32,
    pub floor_pen_cm: f32,
    pub foot_sliding_cm_s: f32,
    /// Median over frames of |lowest foot joint − floor| (cm): do the feet stay on the floor?
    pub foot_floor_median_cm: f32,
    #[serde(skip)]
    pub per_frame_mpjpe_cm: Vec<f32>,
}

fn sequence_stats(seq: &EvalSequence, pred: &[hmd2_core::glam::Vec3]) -> anyhow::Result<SeqStats> {
    let j = seq.gt.joints();
    let g = &seq.gt.skeleton.groups;
    let gt = &seq.gt_positions;
    let per = |subset: Option<&[usize]>| metrics::per_frame_error_cm(pred, gt, j, subset);
    let mp = per(None)?;
    let up = per(Some(&g.upper))?;
    let lo = per(Some(&g.lower))?;
    let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() as f32 / v.len().max(1) as f32;
    Ok(SeqStats {
        frames: mp.len(),
        mpjpe_cm: mean(&mp),
        hand_pe_cm: metrics::mpjpe_cm(pred, gt, j, Some(&g.hands))?,
        upper_pe_cm: mean(&up),
        lower_pe_cm: mean(&lo),
        top5_mpjpe_cm: metrics::percentile(&mp, 95.0),
        top5_upper_pe_cm: metrics::percentile(&up, 95.0),
        top5_lower_pe_cm: metrics::percentile(&lo, 95.0),
        floor_pen_cm: metrics::floor_penetration_cm(pred, j, &g.feet, seq.floor_z)?,
        foot_sliding_cm_s: metrics::foot_sliding_cm_s(pred, gt, j, &g.feet, seq.floor_z, 60.0, Default::default())?,
        foot_floor_median_cm: {
            let d: Vec<f32> = pred
                .chunks(j)
                .map(|f| 100.0 * (g.feet.iter().map(|&k| f[k].z).fold(f32::INFINITY, f32::min) - seq.floor_z).abs())
                .collect();
            metrics::percentile(&d, 50.0)
        },
        per_frame_mpjpe_cm: mp,
    })
}

/// Runs one model over the sequences; returns per-sample, per-sequence stats, per-sample
/// features, and timing.
pub struct ModelRun {
    pub name: String,
    pub settings: report::RunSettings,
    pub stats: Vec<Vec<SeqStats>>, // [sample][sequence]
    pub features: Vec<Vec<f32>>,   // [sample] rows of dim
    pub ms_per_frame: f64,
    pub ms_per_denoiser_call: f64,
    pub seconds: f64,
}

#[allow(clippy::too_many_arguments)]
fn run_model(
    dir: &Path,
    options: &EngineOptions,
    seqs: &[EvalSequence],
    samples: usize,
    latency: usize,
    floor_contact: bool,
    encoder: &mut Option<features::MotionEncoder>,
    progress: &indicatif::ProgressBar,
) -> anyhow::Result<ModelRun> {
    let package = ModelPackage::open(dir)?;
    let kind = package.kind;
    let name = package.manifest.name.clone();
    let k = if kind == ModelKind::Regressor { 1 } else { samples };
    let mut engine = Engine::new(package, &EngineOptions { samples: k, ..options.clone() })?;
    let names: Vec<String> = engine.skeleton().joints.iter().map(|j| j.name.clone()).collect();
    let t0 = Instant::now();
    let outputs = engine.outputs();
    let mut stats = vec![Vec::new(); outputs];
    let mut feats = vec![Vec::new(); outputs];
    let mut used_latency = latency;
    let mut frames = 0usize;
    let mut floor_errors = Vec::new();
    for seq in seqs {
        let gt_names: Vec<String> = seq.gt.skeleton.joints.iter().map(|j| j.name.clone()).collect();
        if gt_names != names {
            bail!("{}: the model's skeleton {:?} differs from the sequence's {:?}", dir.display(), names, gt_names);
        }
        let input = OfflineInput {
            T_world_head: &seq.T_world_head,
            points: Some(&seq.points),
            image: None,
            offsets: Some(&seq.gt.offsets),
        };
        let out = sample_sequence(&mut engine, &input, &OfflineOptions { latency, seed: 0, floor_contact }, |_, _| {})?;
        used_latency = out.latency;
        if let Some((z, _)) = out.floor {
            floor_errors.push(100.0 * (z - seq.floor_z).abs());
        }
        frames += seq.T_world_head.len();
        for (s, m) in out.motions.iter().enumerate() {
            stats[s].push(sequence_stats(seq, &m.global_positions())?);
            if let Some(e) = encoder.as_mut() {
                feats[s].extend(e.features(&m.local_rotations, m.joints(), &seq.T_world_head)?);
            }
        }
        progress.inc(1);
    }
    let t = engine.timings();
    Ok(ModelRun {
        name,
        settings: report::RunSettings {
            kind: format!("{kind:?}").to_lowercase(),
            samples: k,
            mean_of_samples: engine.mean_of_samples() && k > 1,
            latency: used_latency,
            steps: engine.steps(),
            guidance: engine.guidance(),
            temperature: engine.temperature(),
            // Applied where the sampler applied it (models with the PC condition, a floor found).
            floor_contact: !floor_errors.is_empty(),
            floor_estimate_error_cm: (!floor_errors.is_empty())
                .then(|| floor_errors.iter().sum::<f32>() / floor_errors.len() as f32),
        },
        stats,
        features: feats,
        ms_per_frame: t0.elapsed().as_secs_f64() * 1e3 / frames.max(1) as f64,
        ms_per_denoiser_call: t.denoiser.as_secs_f64() * 1e3 / t.denoiser_calls.max(1) as f64,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn split_names(args: &EvalArgs) -> anyhow::Result<(PathBuf, Vec<String>)> {
    let seq_dir = if args.sequences.join("sequences").is_dir() {
        args.sequences.join("sequences")
    } else {
        args.sequences.clone()
    };
    let split_path = args.split.clone().unwrap_or_else(|| {
        let a = args.sequences.join("split.json");
        if a.is_file() {
            a
        } else {
            seq_dir.join("../split.json")
        }
    });
    let names: Vec<String> = if split_path.is_file() {
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&split_path)?)?;
        v[&args.subset]
            .as_array()
            .with_context(|| format!("{}: no `{}` list", split_path.display(), args.subset))?
            .iter()
            .filter_map(|s| s.as_str().map(String::from))
            .collect()
    } else {
        let mut v: Vec<String> = std::fs::read_dir(&seq_dir)?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_dir())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    Ok((seq_dir, names))
}

pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let precision: hmd2_infer::Precision = args.precision.parse()?;
    let base = EngineOptions {
        precision,
        steps: args.steps,
        guidance: args.guidance,
        temperature: args.temperature,
        mean_of_samples: args.mean_of_samples,
        ..Default::default()
    };
    let (seq_dir, mut names) = split_names(args)?;
    names.sort();
    if let Some(style) = &args.style {
        names.retain(|n| label_of(&seq_dir.join(n), "style").as_deref() == Some(style.as_str()));
        if names.is_empty() {
            bail!("no sequence of the `{}` split has the style `{style}`", args.subset);
        }
    }
    if let Some(n) = args.limit {
        names = spread_by_content(&seq_dir, names, n);
    }
    if names.is_empty() {
        bail!("no sequences to evaluate in {}", seq_dir.display());
    }
    std::fs::create_dir_all(&args.report)?;
    println!("loading {} sequences from {}", names.len(), seq_dir.display());
    let seqs: Vec<EvalSequence> = {
        use rayon::prelude::*;
        names
            .par_iter()
            .map(|n| load_sequence(&seq_dir.join(n)).with_context(|| format!("sequence {n}")))
            .collect::<anyhow::Result<_>>()?
    };
    let mut encoder = match features::MotionEncoder::open(&args.motion_encoder) {
        Ok(e) => Some(e),
        Err(e) => {
            eprintln!("warning: no FID/Diversity ({e:#})");
            None
        }
    };
    let gt_features: Vec<f32> = match encoder.as_mut() {
        Some(e) => {
            let mut v = Vec::new();
            for s in &seqs {
                v.extend(e.features(&s.gt.local_rotations, s.gt.joints(), &s.T_world_head)?);
            }
            v
        }
        None => Vec::new(),
    };
    let mut runs = Vec::new();
    for m in &args.models {
        let bar = indicatif::ProgressBar::new(seqs.len() as u64).with_message(m.display().to_string());
        let r = run_model(m, &base, &seqs, args.samples, args.latency, args.floor_contact, &mut encoder, &bar)?;
        bar.finish_and_clear();
        println!(
            "{}: {} samples{}, h = {}, S = {}, w = {}, τ = {}{}, {:.1} s",
            r.name,
            r.settings.samples,
            if r.settings.mean_of_samples { " (their mean scored)" } else { "" },
            r.settings.latency,
            r.settings.steps,
            r.settings.guidance,
            r.settings.temperature,
            r.settings
                .floor_estimate_error_cm
                .map_or(String::new(), |e| format!(", floor contact (floor {e:.2} cm off)")),
            r.seconds
        );
        runs.push(r);
    }
    let dim = encoder.as_ref().map_or(0, |e| e.dim);
    let gt_stats: Vec<SeqStats> =
        seqs.iter().map(|s| sequence_stats(s, &s.gt_positions)).collect::<anyhow::Result<_>>()?;

    // Sweeps on the first diffusion model.
    let mut sweeps = BTreeMap::new();
    if args.sweep_sequences > 0 {
        if let Some(m) =
            args.models.iter().find(|m| ModelPackage::open(m).is_ok_and(|p| p.kind == ModelKind::Diffusion))
        {
            let sub = &seqs[..args.sweep_sequences.min(seqs.len())];
            let mut lat = Vec::new();
            for h in [5usize, 10, 30, 60, 120, 180] {
                let bar = indicatif::ProgressBar::new(sub.len() as u64).with_message(format!("h = {h}"));
                let r = run_model(m, &base, sub, args.sweep_samples, h, args.floor_contact, &mut encoder, &bar)?;
                bar.finish_and_clear();
                lat.push(report::sweep_point("latency", h, &r, &gt_features, dim));
            }
            let mut st = Vec::new();
            for s in [2usize, 3, 5, 10, 20, 40] {
                let bar = indicatif::ProgressBar::new(sub.len() as u64).with_message(format!("S = {s}"));
                let r = run_model(
                    m,
                    &EngineOptions { steps: Some(s), ..base.clone() },
                    sub,
                    args.sweep_samples,
                    args.latency,
                    args.floor_contact,
                    &mut encoder,
                    &bar,
                )?;
                bar.finish_and_clear();
                st.push(report::sweep_point("steps", s, &r, &gt_features, dim));
            }
            sweeps.insert("latency", lat);
            sweeps.insert("steps", st);
        }
    }
    let rep = report::build(args, &seqs, &runs, &gt_stats, &gt_features, dim, sweeps)?;
    report::write(&args.report, &rep)?;
    plots::write_all(&args.report, &rep, &seqs, &runs)?;
    println!("wrote {}/report.json, report.md and plots", args.report.display());
    Ok(())
}

/// A label (`content`, `style`) from a sequence's `hmd2.json`; `None` when absent or unreadable.
fn label_of(dir: &Path, key: &str) -> Option<String> {
    std::fs::read_to_string(dir.join("hmd2.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v[key].as_str().map(String::from))
}

/// `n` sequences taken round-robin over contents (labels from each `hmd2.json`), so a limited
/// run still covers every activity.
fn spread_by_content(seq_dir: &Path, names: Vec<String>, n: usize) -> Vec<String> {
    let mut by: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for name in names {
        let content = label_of(&seq_dir.join(&name), "content").unwrap_or_default();
        by.entry(content).or_default().push(name);
    }
    let mut out = Vec::new();
    let mut i = 0;
    while out.len() < n && by.values().any(|v| v.len() > i) {
        for v in by.values() {
            if out.len() < n {
                if let Some(x) = v.get(i) {
                    out.push(x.clone());
                }
            }
        }
        i += 1;
    }
    out.sort();
    out
}
