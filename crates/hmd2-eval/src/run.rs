//! Running one model over the sequences and the per-sequence statistics.

use std::path::Path;
use std::time::Instant;

use hmd2_core::glam::Vec3;
use hmd2_core::metrics;
use hmd2_infer::{
    sample_sequence, Engine, EngineOptions, ModelKind, ModelPackage, MotionEncoder, OfflineInput, OfflineOptions,
    StatureEstimate,
};
use serde::Serialize;

use crate::error::{EvalError, Result};
use crate::sequences::EvalSequence;
use crate::Progress;

/// How a model was run (flattened into each model's entry of report.json).
#[derive(Debug, Clone, Serialize)]
pub struct RunSettings {
    /// `diffusion` or `regressor`.
    pub kind: String,
    /// Samples K (1 for a regressor).
    pub samples: usize,
    /// The K samples were scored as one body, their mean (`--mean-of-samples`).
    pub mean_of_samples: bool,
    /// The latency h used (clamped to the window by the sampler).
    pub latency: usize,
    /// DDIM steps S (1 for a regressor).
    pub steps: usize,
    /// Classifier-free guidance weight on the PC condition (1: none).
    pub guidance: f32,
    /// Initial-noise scale of the sampler (1: the model's distribution).
    pub temperature: f32,
    /// Feet below the floor found in the points were lifted onto it (`--floor-contact`).
    pub floor_contact: bool,
    /// With floor contact: the mean |floor from the points − the ground truth's floor| (cm).
    pub floor_estimate_error_cm: Option<f32>,
}

/// Per-sequence, per-sample statistics (lengths in cm, foot sliding in cm/s).
#[derive(Debug, Clone, Default, Serialize)]
pub struct SeqStats {
    /// Frames scored.
    pub frames: usize,
    /// Mean per-joint position error, all joints.
    pub mpjpe_cm: f32,
    /// Mean position error of the hands.
    pub hand_pe_cm: f32,
    /// Mean position error of the upper body.
    pub upper_pe_cm: f32,
    /// Mean position error of the lower body.
    pub lower_pe_cm: f32,
    /// 95th percentile of the per-frame MPJPE.
    pub top5_mpjpe_cm: f32,
    /// 95th percentile of the per-frame upper-body error.
    pub top5_upper_pe_cm: f32,
    /// 95th percentile of the per-frame lower-body error.
    pub top5_lower_pe_cm: f32,
    /// Floor penetration of the feet ([`metrics::floor_penetration_cm`]).
    pub floor_pen_cm: f32,
    /// Foot sliding during the ground truth's contacts ([`metrics::foot_sliding_cm_s`]).
    pub foot_sliding_cm_s: f32,
    /// Median over frames of |lowest foot joint − floor| (cm): do the feet stay on the floor?
    pub foot_floor_median_cm: f32,
    /// The per-frame MPJPE (for the trace plot).
    #[serde(skip)]
    pub per_frame_mpjpe_cm: Vec<f32>,
    /// Sitting frames scored for seat contact (0: the sequence describes no seat, or no frame
    /// is labelled sitting).
    pub seat_frames: usize,
    /// Seat contact: mean over the sitting frames of |generated − ground-truth pelvis height
    /// above the seat surface| (cm).
    pub seat_contact_error_cm: f32,
    /// Median over the sitting frames of the generated pelvis's height above the seat (cm).
    pub pelvis_above_seat_cm: f32,
    /// |estimated − ground-truth stature| (cm, [`hmd2_infer::stature`]); 0 under the `paper`
    /// protocol, which gives the ground truth's skeleton.
    pub stature_error_cm: f32,
}

/// Which skeleton the models get (`hmd2 eval --protocol`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    /// The paper's: the ground truth's bone offsets.
    #[default]
    Paper,
    /// Only the head trajectory and the points: the skeleton is the engine's stature estimate
    /// ([`hmd2_infer::stature`]).
    WearerUnknown,
}

impl Protocol {
    /// `paper` or `wearer-unknown`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::WearerUnknown => "wearer-unknown",
        }
    }

    /// The skeleton of a run on `seq`: (offsets to pass to the engine, `None` = the engine's
    /// estimate).
    pub fn offsets(self, seq: &EvalSequence) -> Option<&[Vec3]> {
        match self {
            Self::Paper => Some(&seq.gt.offsets),
            Self::WearerUnknown => None,
        }
    }
}

impl std::str::FromStr for Protocol {
    type Err = EvalError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Self::Paper),
            "wearer-unknown" => Ok(Self::WearerUnknown),
            _ => Err(EvalError::InvalidOption {
                option: "protocol (--protocol)",
                detail: format!("`{s}`: use `paper` or `wearer-unknown`"),
            }),
        }
    }
}

/// Seat contact over the sitting frames of a sequence with a seat: (frames, mean |Δ pelvis
/// height above the seat| cm, median generated pelvis height above the seat cm).
fn seat_stats(seq: &EvalSequence, pred: &[Vec3]) -> (usize, f32, f32) {
    let (Some(seat), Some(actions)) = (&seq.seat, &seq.actions) else { return (0, 0.0, 0.0) };
    let (j, p) = (seq.gt.joints(), seq.gt.skeleton.groups.pelvis);
    let frames = pred.len() / j.max(1);
    let (mut err, mut above) = (Vec::new(), Vec::new());
    for (f, a) in actions.iter().enumerate().take(frames) {
        if crate::sequences::is_sitting(a) {
            let gen = pred[f * j + p].z - seat.surface_z;
            let gt = seq.gt_positions[f * j + p].z - seat.surface_z;
            err.push(100.0 * (gen - gt).abs());
            above.push(100.0 * gen);
        }
    }
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
    (err.len(), mean(&err), metrics::percentile(&above, 50.0))
}

/// The statistics of predicted global joint positions `pred` (frames × joints, m) against a
/// sequence's ground truth.
pub fn sequence_stats(seq: &EvalSequence, pred: &[Vec3]) -> Result<SeqStats> {
    let j = seq.gt.joints();
    let g = &seq.gt.skeleton.groups;
    let gt = &seq.gt_positions;
    let bad = |source| EvalError::Metric { what: format!("metrics of sequence {}", seq.name), source };
    let per = |subset: Option<&[usize]>| metrics::per_frame_error_cm(pred, gt, j, subset).map_err(bad);
    let mp = per(None)?;
    let (seat_frames, seat_contact_error_cm, pelvis_above_seat_cm) = seat_stats(seq, pred);
    let up = per(Some(&g.upper))?;
    let lo = per(Some(&g.lower))?;
    let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() as f32 / v.len().max(1) as f32;
    Ok(SeqStats {
        frames: mp.len(),
        mpjpe_cm: mean(&mp),
        hand_pe_cm: metrics::mpjpe_cm(pred, gt, j, Some(&g.hands)).map_err(bad)?,
        upper_pe_cm: mean(&up),
        lower_pe_cm: mean(&lo),
        top5_mpjpe_cm: metrics::percentile(&mp, 95.0),
        top5_upper_pe_cm: metrics::percentile(&up, 95.0),
        top5_lower_pe_cm: metrics::percentile(&lo, 95.0),
        floor_pen_cm: metrics::floor_penetration_cm(pred, j, &g.feet, seq.floor_z).map_err(bad)?,
        foot_sliding_cm_s: metrics::foot_sliding_cm_s(pred, gt, j, &g.feet, seq.floor_z, 60.0, Default::default())
            .map_err(bad)?,
        foot_floor_median_cm: {
            let d: Vec<f32> = pred
                .chunks(j)
                .map(|f| 100.0 * (g.feet.iter().map(|&k| f[k].z).fold(f32::INFINITY, f32::min) - seq.floor_z).abs())
                .collect();
            metrics::percentile(&d, 50.0)
        },
        per_frame_mpjpe_cm: mp,
        seat_frames,
        seat_contact_error_cm,
        pelvis_above_seat_cm,
        stature_error_cm: 0.0,
    })
}

/// One model run over the sequences: per-sample, per-sequence statistics, per-sample
/// features, and timing.
#[derive(Debug, Clone)]
pub struct ModelRun {
    /// The package's name.
    pub name: String,
    /// How it was run.
    pub settings: RunSettings,
    /// `[sample][sequence]` statistics.
    pub stats: Vec<Vec<SeqStats>>,
    /// `[sample]` motion-encoder features (rows of the encoder's width); empty without encoder.
    pub features: Vec<Vec<f32>>,
    /// Wall-clock time per frame (ms), everything included.
    pub ms_per_frame: f64,
    /// Time per denoiser (or regressor) call (ms).
    pub ms_per_denoiser_call: f64,
    /// Wall-clock time of the run (s).
    pub seconds: f64,
    /// The stature each sequence's skeleton was made from (per sequence, in order).
    pub statures: Vec<StatureEstimate>,
}

/// How to run a model (the options shared by every model of an evaluation).
#[derive(Debug, Clone)]
pub struct RunOptions<'a> {
    /// Engine options (precision, steps, guidance, temperature, mean of samples).
    pub engine: &'a EngineOptions,
    /// Samples per diffusion model (regressors: 1).
    pub samples: usize,
    /// Latency h.
    pub latency: usize,
    /// Lift feet onto the floor found in the points.
    pub floor_contact: bool,
    /// Which skeleton the models get.
    pub protocol: Protocol,
}

/// Runs the model package `dir` over `seqs`: one `progress` step per sequence, features
/// through `encoder` when there is one.
pub fn run_model(
    dir: &Path,
    options: &RunOptions<'_>,
    seqs: &[EvalSequence],
    encoder: &mut Option<MotionEncoder>,
    progress: &mut dyn Progress,
) -> Result<ModelRun> {
    let package = ModelPackage::open(dir).map_err(EvalError::model(dir))?;
    let kind = package.kind;
    let name = package.manifest.name.clone();
    let k = if kind == ModelKind::Regressor { 1 } else { options.samples };
    let mut engine =
        Engine::new(package, &EngineOptions { samples: k, ..options.engine.clone() }).map_err(EvalError::model(dir))?;
    let names: Vec<String> = engine.skeleton().joints.iter().map(|j| j.name.clone()).collect();
    let t0 = Instant::now();
    let outputs = engine.outputs();
    let mut stats = vec![Vec::new(); outputs];
    let mut feats = vec![Vec::new(); outputs];
    let mut used_latency = options.latency;
    let mut frames = 0usize;
    let mut floor_errors = Vec::new();
    let mut statures = Vec::new();
    for seq in seqs {
        let gt_names: Vec<String> = seq.gt.skeleton.joints.iter().map(|j| j.name.clone()).collect();
        if gt_names != names {
            return Err(EvalError::SkeletonMismatch {
                model: dir.to_path_buf(),
                model_joints: names,
                sequence: seq.name.clone(),
                sequence_joints: gt_names,
            });
        }
        let input = OfflineInput {
            T_world_head: &seq.T_world_head,
            points: Some(&seq.points),
            image: None,
            offsets: options.protocol.offsets(seq),
            height_m: None,
        };
        let offline = OfflineOptions { latency: options.latency, seed: 0, floor_contact: options.floor_contact };
        let out = sample_sequence(&mut engine, &input, &offline, |_, _| {}).map_err(EvalError::model(dir))?;
        used_latency = out.latency;
        if let Some((z, _)) = out.floor {
            floor_errors.push(100.0 * (z - seq.floor_z).abs());
        }
        frames += seq.T_world_head.len();
        let stature_error_cm = 100.0 * (out.stature.stature_m - seq.gt_stature_m).abs();
        statures.push(out.stature.clone());
        for (s, m) in out.motions.iter().enumerate() {
            stats[s].push(SeqStats { stature_error_cm, ..sequence_stats(seq, &m.global_positions())? });
            if let Some(e) = encoder.as_mut() {
                let f = e.features(&m.local_rotations, m.joints(), &seq.T_world_head).map_err(|source| {
                    EvalError::Features { what: format!("{name}'s sample {s} of {}", seq.name), source }
                })?;
                feats[s].extend(f);
            }
        }
        progress.advance();
    }
    let t = engine.timings();
    Ok(ModelRun {
        name,
        settings: RunSettings {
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
        statures,
    })
}
