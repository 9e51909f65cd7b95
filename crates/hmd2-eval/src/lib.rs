//! # hmd2-eval
//!
//! The paper's evaluation (docs/design.md §2.7, supplementary Tab. 1–8, Fig. 2) as a library:
//! [`evaluate`] runs every model package on every sequence of a split (diffusion models K times
//! with seeds 0..K) and the standing-mannequin baseline ([`mannequin`]), compares with the
//! ground-truth body, and aggregates a [`Report`]. Under [`Protocol::Paper`] the models get the
//! ground truth's bone lengths (as the paper); under [`Protocol::WearerUnknown`] only the head
//! trajectory and the points, and the skeleton is the engine's stature estimate
//! ([`hmd2_infer::stature`]; the report's stature error measures it); [`write_report`] writes `report.json`, `report.md`
//! and PNG plots. `hmd2 eval` is this crate behind command-line flags.
//!
//! - [`sequences`]: which sequences (split, style, limit) and loading them;
//! - [`run`]: one model over the sequences, per-sequence statistics;
//! - [`report`]: aggregation, the `report.json` schema and `report.md`; [`plots`]: the PNGs.
//!
//! ## Units, frames and aggregation
//! Positions in metres in the SLAM world (Z up), 60 Hz frames; errors are reported in cm, foot
//! sliding in cm/s. Position errors are frame-weighted means over all frames of all sequences;
//! top-5 % is the mean over sequences of each sequence's 95th-percentile per-frame error; each
//! statistic is computed per sample k, then reported as mean ± std over the K samples (with
//! [`EvalConfig::mean_of_samples`], of the one body that is the samples' mean). The floor is
//! the ground truth's ([`hmd2_data::floor_height`]: 5th percentile of its lowest foot joint, the
//! dataset's own definition); foot sliding uses the ground truth's contacts
//! ([`hmd2_core::metrics::FootContact`] defaults: 5 cm, 0.2 m/s). FID and Diversity are in the
//! feature space of the motion encoder ([`hmd2_infer::MotionEncoder`]); Diversity is the mean
//! distance of 2,000 random pairs of window features.
//!
//! ## Example
//! A one-clip dataset (hmd2-data) evaluated with a tiny untrained package, without the motion
//! encoder (so no FID); needs ONNX Runtime (`ORT_DYLIB_PATH`):
//! ```
//! use hmd2_eval::{evaluate, write_report, EvalConfig, NoProgress};
//!
//! let bvh = std::path::Path::new("../../../shared/data/bandai-namco/dataset-2");
//! # if !bvh.is_dir() { return Ok(()); }
//! let tmp = tempfile::tempdir()?;
//! let mut data = hmd2_data::DatasetOptions::new(bvh, tmp.path());
//! data.limit = Some(1);
//! data.tensors = false;
//! let summary = hmd2_data::build_dataset(&data, &mut NoProgress)?;
//!
//! let mut config = EvalConfig::new(tmp.path(), vec!["tests/data/tiny-bandai".into()]);
//! config.subset = data.split.split_of(&summary.sequences[0].style).into();
//! config.samples = 2;
//! config.latency = 30;
//! config.motion_encoder = "absent".into();
//! let evaluation = evaluate(&config, &mut NoProgress)?;
//! assert_eq!(evaluation.report.models[0].per_sequence.len(), 1);
//! write_report(&tmp.path().join("report"), &evaluation, &mut NoProgress)?;
//! assert!(tmp.path().join("report/report.md").is_file());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod error;
pub mod mannequin;
pub mod plots;
pub mod report;
pub mod run;
pub mod sequences;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hmd2_infer::{EngineOptions, ModelKind, ModelPackage, MotionEncoder, Precision};
use rayon::prelude::*;

pub use error::{EvalError, Result};
pub use hmd2_data::progress::{NoProgress, Progress};
pub use report::Report;
pub use run::{ModelRun, Protocol, SeqStats};
pub use sequences::EvalSequence;

/// What to evaluate and how (the options of `hmd2 eval`).
#[derive(Debug, Clone, PartialEq)]
pub struct EvalConfig {
    /// A `hmd2 dataset` output folder (with `sequences/` and `split.json`) or a folder of sequences.
    pub sequences: PathBuf,
    /// The split file (default: `split.json` beside or above the sequences).
    pub split: Option<PathBuf>,
    /// Which split to evaluate (`test`, `val`, `train`).
    pub subset: String,
    /// Model packages to compare.
    pub models: Vec<PathBuf>,
    /// The motion-encoder package (FID/Diversity); when it cannot be opened, the report has no
    /// FID/Diversity and a warning says why.
    pub motion_encoder: PathBuf,
    /// Samples per diffusion model (regressors are deterministic: 1).
    pub samples: usize,
    /// Score the mean of the K samples (one body per frame; [`EngineOptions::mean_of_samples`])
    /// instead of each sample.
    pub mean_of_samples: bool,
    /// Latency h (clamped to the window by hmd2-infer); the paper's offline value is 180.
    pub latency: usize,
    /// DDIM steps (`None`: each package's).
    pub steps: Option<usize>,
    /// Denoiser precision.
    pub precision: Precision,
    /// Classifier-free guidance weight on the PC condition (`None`: each package's).
    pub guidance: Option<f32>,
    /// Initial-noise scale of the diffusion sampler (`None`: each package's).
    pub temperature: Option<f32>,
    /// Lift feet below the floor (found in the points) onto it, for models with the PC condition
    /// ([`hmd2_infer::OfflineOptions::floor_contact`]).
    pub floor_contact: bool,
    /// Evaluate only N sequences of the split, spread over contents.
    pub limit: Option<usize>,
    /// Evaluate only the sequences with this style label (`hmd2.json`'s `style`); applied
    /// before `limit`.
    pub style: Option<String>,
    /// Also run the latency and steps sweeps of the first diffusion model on this many sequences.
    pub sweep_sequences: usize,
    /// Samples per sweep point.
    pub sweep_samples: usize,
    /// The command line recorded in the report.
    pub command: String,
    /// Which skeleton the models get: the ground truth's (`paper`) or the engine's stature
    /// estimate from the head and the points (`wearer-unknown`).
    pub protocol: Protocol,
    /// Training sequences (of the split's `train` list, spread over contents) whose upright
    /// frames make the standing mannequin's pose ([`mannequin`]); 0: no mannequin row.
    pub mannequin_sequences: usize,
}

impl EvalConfig {
    /// The defaults of `hmd2 eval`: the `test` subset, `models/motion-encoder`, 8 samples,
    /// latency 180, each package's steps/guidance/temperature, automatic precision, no sweeps.
    pub fn new(sequences: impl Into<PathBuf>, models: Vec<PathBuf>) -> Self {
        Self {
            sequences: sequences.into(),
            split: None,
            subset: "test".into(),
            models,
            motion_encoder: PathBuf::from("models/motion-encoder"),
            samples: 8,
            mean_of_samples: false,
            latency: 180,
            steps: None,
            precision: Precision::Auto,
            guidance: None,
            temperature: None,
            floor_contact: false,
            limit: None,
            style: None,
            sweep_sequences: 0,
            sweep_samples: 2,
            command: String::new(),
            protocol: Protocol::Paper,
            mannequin_sequences: 40,
        }
    }

    /// Checks the option values (not the files).
    pub fn validate(&self) -> Result<()> {
        let bad = |option, detail: &str| Err(EvalError::InvalidOption { option, detail: detail.into() });
        if self.models.is_empty() {
            return bad("models (--model)", "give at least one model package");
        }
        if self.samples == 0 {
            return bad("samples (--samples)", "must be at least 1");
        }
        if self.sweep_sequences > 0 && self.sweep_samples == 0 {
            return bad("sweep_samples (--sweep-samples)", "must be at least 1");
        }
        Ok(())
    }
}

/// The name of a precision as `report.json` writes it.
pub(crate) fn precision_name(p: Precision) -> &'static str {
    match p {
        Precision::Auto => "auto",
        Precision::Fp32 => "fp32",
        Precision::Int8 => "int8",
    }
}

/// An evaluation's results: the report and what the plots need.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The aggregated report (`report.json`).
    pub report: Report,
    /// The evaluated sequences, in name order.
    pub sequences: Vec<EvalSequence>,
    /// One run per model, in the order given.
    pub runs: Vec<ModelRun>,
}

/// Runs the evaluation described by `config` (see the crate docs).
///
/// `progress` gets one stage per model run (one step per sequence; the label is the package
/// path, or `h = …` / `S = …` for sweep points), the lines `hmd2 eval` prints, and a warning
/// when the motion encoder cannot be opened.
pub fn evaluate(config: &EvalConfig, progress: &mut dyn Progress) -> Result<Evaluation> {
    config.validate()?;
    let base = EngineOptions {
        precision: config.precision,
        steps: config.steps,
        guidance: config.guidance,
        temperature: config.temperature,
        mean_of_samples: config.mean_of_samples,
        ..Default::default()
    };
    let (seq_dir, names) = sequences::select(
        &config.sequences,
        config.split.as_deref(),
        &config.subset,
        config.style.as_deref(),
        config.limit,
    )?;
    progress.info(&format!("loading {} sequences from {}", names.len(), seq_dir.display()));
    let seqs: Vec<EvalSequence> =
        names.par_iter().map(|n| sequences::load_sequence(&seq_dir.join(n))).collect::<Result<_>>()?;
    let mut encoder = match MotionEncoder::open(&config.motion_encoder) {
        Ok(e) => Some(e),
        Err(e) => {
            progress.warn(&format!("no FID/Diversity ({e})"));
            None
        }
    };
    let mut gt_features = Vec::new();
    if let Some(e) = encoder.as_mut() {
        for s in &seqs {
            let f = e
                .features(&s.gt.local_rotations, s.gt.joints(), &s.T_world_head)
                .map_err(|source| EvalError::Features { what: format!("the ground truth of {}", s.name), source })?;
            gt_features.extend(f);
        }
    }
    let options = run::RunOptions {
        engine: &base,
        samples: config.samples,
        latency: config.latency,
        floor_contact: config.floor_contact,
        protocol: config.protocol,
    };
    let mut runs = Vec::new();
    for m in &config.models {
        let r = staged(progress, &m.display().to_string(), seqs.len(), |p| {
            run::run_model(m, &options, &seqs, &mut encoder, p)
        })?;
        progress.info(&format!(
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
        ));
        runs.push(r);
    }
    if config.mannequin_sequences > 0 {
        if let Some(r) = run_mannequin(config, &seqs, &mut encoder, progress)? {
            progress.info(&format!("{}: {:.1} s", r.name, r.seconds));
            runs.push(r);
        }
    }
    let dim = encoder.as_ref().map_or(0, MotionEncoder::dim);
    let gt_stats: Vec<SeqStats> =
        seqs.iter().map(|s| run::sequence_stats(s, &s.gt_positions)).collect::<Result<_>>()?;
    let sweeps = sweeps(config, &base, &seqs, &mut encoder, &gt_features, dim, progress)?;
    let report = report::build(config, &seqs, &runs, &gt_stats, &gt_features, dim, sweeps)?;
    Ok(Evaluation { report, sequences: seqs, runs })
}

/// The standing mannequin (pose from `config.mannequin_sequences` training sequences, the first
/// model's skeleton) over the evaluated sequences; `None` (with a warning) without a training list.
fn run_mannequin(
    config: &EvalConfig,
    seqs: &[EvalSequence],
    encoder: &mut Option<MotionEncoder>,
    progress: &mut dyn Progress,
) -> Result<Option<ModelRun>> {
    let selected =
        sequences::select(&config.sequences, config.split.as_deref(), "train", None, Some(config.mannequin_sequences));
    let (dir, names) = match selected {
        Ok(x) => x,
        Err(e @ (EvalError::NoSequences { .. } | EvalError::NoSplitList { .. })) => {
            progress.warn(&format!("no standing-mannequin row: no training sequences ({e})"));
            return Ok(None);
        }
        Err(e) => return Err(e),
    };
    progress.info(&format!("standing mannequin: the mean upright pose of {} training sequences", names.len()));
    let train: Vec<EvalSequence> =
        names.par_iter().map(|n| sequences::load_sequence(&dir.join(n))).collect::<Result<_>>()?;
    let pose = mannequin::StandingPose::from_sequences(&train)?;
    drop(train);
    let m = &config.models[0];
    let skeleton = ModelPackage::open(m).map_err(EvalError::model(m))?.skeleton;
    staged(progress, mannequin::NAME, seqs.len(), |p| {
        mannequin::run(&pose, &skeleton, config.protocol, seqs, encoder, p)
    })
    .map(Some)
}

/// Runs `f` as one progress stage.
fn staged<T>(
    progress: &mut dyn Progress,
    label: &str,
    total: usize,
    f: impl FnOnce(&mut dyn Progress) -> Result<T>,
) -> Result<T> {
    progress.begin(label, total);
    let r = f(progress);
    progress.finish();
    r
}

/// The latency and steps sweeps of the first diffusion model on the first
/// `config.sweep_sequences` sequences (none when 0 or without a diffusion model).
fn sweeps(
    config: &EvalConfig,
    base: &EngineOptions,
    seqs: &[EvalSequence],
    encoder: &mut Option<MotionEncoder>,
    gt_features: &[f32],
    dim: usize,
    progress: &mut dyn Progress,
) -> Result<BTreeMap<&'static str, Vec<report::SweepPoint>>> {
    let mut sweeps = BTreeMap::new();
    if config.sweep_sequences == 0 {
        return Ok(sweeps);
    }
    let Some(m) = config.models.iter().find(|m| ModelPackage::open(m).is_ok_and(|p| p.kind == ModelKind::Diffusion))
    else {
        return Ok(sweeps);
    };
    let sub = &seqs[..config.sweep_sequences.min(seqs.len())];
    let mut lat = Vec::new();
    for h in [5usize, 10, 30, 60, 120, 180] {
        let options = run::RunOptions {
            engine: base,
            samples: config.sweep_samples,
            latency: h,
            floor_contact: config.floor_contact,
            protocol: config.protocol,
        };
        let r = staged(progress, &format!("h = {h}"), sub.len(), |p| run::run_model(m, &options, sub, encoder, p))?;
        lat.push(report::sweep_point("latency", h, &r, gt_features, dim));
    }
    let mut st = Vec::new();
    for s in [2usize, 3, 5, 10, 20, 40] {
        let engine = EngineOptions { steps: Some(s), ..base.clone() };
        let options = run::RunOptions {
            engine: &engine,
            samples: config.sweep_samples,
            latency: config.latency,
            floor_contact: config.floor_contact,
            protocol: config.protocol,
        };
        let r = staged(progress, &format!("S = {s}"), sub.len(), |p| run::run_model(m, &options, sub, encoder, p))?;
        st.push(report::sweep_point("steps", s, &r, gt_features, dim));
    }
    sweeps.insert("latency", lat);
    sweeps.insert("steps", st);
    Ok(sweeps)
}

/// Writes `report.json`, `report.md` and the plots of an evaluation into `dir` (created if
/// needed). Without a TTF font the plots are skipped with a warning to `progress`.
pub fn write_report(dir: &Path, evaluation: &Evaluation, progress: &mut dyn Progress) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(EvalError::io(dir))?;
    report::write(dir, &evaluation.report)?;
    if !plots::write_all(dir, &evaluation.report, &evaluation.sequences, &evaluation.runs)? {
        progress.warn("no TTF font found (install fonts-dejavu-core or set HMD2_PLOT_FONT); plots skipped");
    }
    Ok(())
}
