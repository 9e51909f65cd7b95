//! `report.json` (stable schema below) and `report.md`.
//!
//! Schema (`format_version` 1): `{ format_version, command, machine, settings, ground_truth,
//! models: [ModelReport], sweeps: { latency: [SweepPoint], steps: [SweepPoint] } }`; every metric
//! is `{ "mean", "std" }` over the K samples (std 0 for a deterministic model). Metric keys:
//! `mpjpe_cm`, `hand_pe_cm`, `upper_pe_cm`, `lower_pe_cm`, `top5_mpjpe_cm`, `top5_upper_pe_cm`,
//! `top5_lower_pe_cm`, `floor_pen_cm`, `foot_sliding` (cm/s), `foot_floor_median_cm` (median
//! |lowest foot − floor|), `fid`, `diversity`,
//! `ms_per_frame`, `ms_per_denoiser_call`; added with the protocols (docs/design.md §2.8):
//! `stature_error_cm` and `stature_error_median_cm` (mean and median over sequences of
//! |estimated − ground-truth stature|), and, where sequences describe a seat and label sitting
//! frames, `seat_contact_error_cm` (mean over sitting frames of |generated − ground-truth pelvis
//! height above the seat|) and `pelvis_above_seat_cm` (the sequences' median generated pelvis
//! height above the seat, sitting-frame weighted). Top level: `protocol` (`paper` or
//! `wearer-unknown`) and `stature` ([`StatureSummary`]); each model has `per_category`
//! (`sit`, `lie`, `step`, `locomotion`, `gestures`: [`crate::sequences::category_of`]). The
//! standing mannequin ([`crate::mannequin`]) is a model entry of kind `baseline`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::error::{EvalError, Result};
pub use crate::run::RunSettings;
use crate::run::{ModelRun, SeqStats};
use crate::sequences::EvalSequence;
use crate::EvalConfig;

/// A metric over the K samples: mean and (population) standard deviation.
#[derive(Debug, Clone, Copy, Serialize, Default, PartialEq)]
pub struct MeanStd {
    /// Mean over the samples.
    pub mean: f64,
    /// Standard deviation over the samples (0 for a deterministic model).
    pub std: f64,
}

impl MeanStd {
    /// Mean and standard deviation of `v` (zeros for no values).
    ///
    /// ```
    /// let m = hmd2_eval::report::MeanStd::of(&[1.0, 3.0]);
    /// assert_eq!((m.mean, m.std), (2.0, 1.0));
    /// ```
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
        Self { mean: m, std: var.sqrt() }
    }
}

/// Metrics by key (see the module docs for the keys).
pub type Metrics = BTreeMap<&'static str, MeanStd>;

/// One model's entry of `report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ModelReport {
    /// The package's name.
    pub name: String,
    /// How it was run (flattened into the entry).
    #[serde(flatten)]
    pub settings: RunSettings,
    /// Metrics over all sequences.
    pub overall: Metrics,
    /// Metrics per content label.
    pub per_content: BTreeMap<String, Metrics>,
    /// Metrics per style label.
    pub per_style: BTreeMap<String, Metrics>,
    /// Metrics per evaluation category ([`crate::sequences::category_of`]).
    pub per_category: BTreeMap<String, Metrics>,
    /// A few metrics per sequence (means over the samples).
    pub per_sequence: Vec<SequenceRow>,
}

/// One sequence's row of a model's `per_sequence` (means over the samples).
#[derive(Debug, Clone, Serialize)]
pub struct SequenceRow {
    /// The sequence.
    pub name: String,
    /// Its content label.
    pub content: String,
    /// Its style label.
    pub style: String,
    /// Frames (60 Hz).
    pub frames: usize,
    /// MPJPE (cm).
    pub mpjpe_cm: f64,
    /// Hand position error (cm).
    pub hand_pe_cm: f64,
    /// Floor penetration (cm).
    pub floor_pen_cm: f64,
}

/// One point of a sweep (latency or DDIM steps) of the first diffusion model.
#[derive(Debug, Clone, Serialize)]
pub struct SweepPoint {
    /// `latency` or `steps`.
    pub parameter: &'static str,
    /// The value asked for.
    pub value: usize,
    /// The value the engine used (the latency is clamped to the window).
    pub used: usize,
    /// The metrics at this point.
    pub metrics: Metrics,
}

/// `report.json` (see the module docs for the schema).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Schema version (1).
    pub format_version: u32,
    /// The command line that produced it.
    pub command: String,
    /// CPU model and core count.
    pub machine: String,
    /// The evaluation's settings.
    pub settings: serde_json::Value,
    /// The ground truth's own floor, foot and Diversity metrics.
    pub ground_truth: Metrics,
    /// One entry per model, in the order given.
    pub models: Vec<ModelReport>,
    /// `latency` and `steps` sweeps (empty without sweeps).
    pub sweeps: BTreeMap<&'static str, Vec<SweepPoint>>,
    /// `paper` or `wearer-unknown`.
    pub protocol: String,
    /// The stature the skeletons were made from, against the ground truth's (from the first
    /// model's run; every model of a run gets the same).
    pub stature: Option<StatureSummary>,
}

/// The stature estimates of an evaluation (report.json's `stature`).
#[derive(Debug, Clone, Serialize)]
pub struct StatureSummary {
    /// Median over sequences of |estimate − ground truth| (cm).
    pub median_abs_error_cm: f64,
    /// Mean over sequences of |estimate − ground truth| (cm).
    pub mean_abs_error_cm: f64,
    /// 90th percentile over sequences of |estimate − ground truth| (cm).
    pub p90_abs_error_cm: f64,
    /// Mean estimate (m).
    pub mean_estimate_m: f64,
    /// Mean ground-truth stature (m).
    pub mean_ground_truth_m: f64,
    /// Mean reported 1σ uncertainty (m).
    pub mean_uncertainty_m: f64,
    /// Sequences per source (`points`, `default`, `override`, `offsets`).
    pub sources: BTreeMap<&'static str, usize>,
    /// Median |error| (cm) over the sequences whose estimate came from the points (`None`
    /// without any): the default is exact where every ground truth has the package's skeleton.
    pub points_median_abs_error_cm: Option<f64>,
    /// One row per sequence.
    pub per_sequence: Vec<StatureRow>,
}

/// One sequence's stature estimate.
#[derive(Debug, Clone, Serialize)]
pub struct StatureRow {
    /// The sequence.
    pub name: String,
    /// The estimate (m).
    pub estimate_m: f32,
    /// Its 1σ uncertainty (m).
    pub uncertainty_m: f32,
    /// Where it came from.
    pub source: &'static str,
    /// The ground truth's stature by the same rule (m).
    pub ground_truth_m: f32,
    /// Why the default was used, when it was.
    pub note: Option<String>,
}

fn stature_summary(seqs: &[EvalSequence], run: &ModelRun) -> Option<StatureSummary> {
    if run.statures.len() != seqs.len() || seqs.is_empty() {
        return None;
    }
    let per_sequence: Vec<StatureRow> = seqs
        .iter()
        .zip(&run.statures)
        .map(|(s, e)| StatureRow {
            name: s.name.clone(),
            estimate_m: e.stature_m,
            uncertainty_m: e.uncertainty_m,
            source: e.source.as_str(),
            ground_truth_m: s.gt_stature_m,
            note: e.note.clone(),
        })
        .collect();
    let err: Vec<f32> = per_sequence.iter().map(|r| 100.0 * (r.estimate_m - r.ground_truth_m).abs()).collect();
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
        s / n.max(1) as f64
    };
    let mut sources = BTreeMap::new();
    for r in &per_sequence {
        *sources.entry(r.source).or_insert(0) += 1;
    }
    let from_points: Vec<f32> =
        per_sequence.iter().zip(&err).filter(|(r, _)| r.source == "points").map(|(_, &e)| e).collect();
    Some(StatureSummary {
        points_median_abs_error_cm: (!from_points.is_empty())
            .then(|| hmd2_core::metrics::percentile(&from_points, 50.0) as f64),
        median_abs_error_cm: hmd2_core::metrics::percentile(&err, 50.0) as f64,
        mean_abs_error_cm: mean(&mut err.iter().map(|&x| x as f64)),
        p90_abs_error_cm: hmd2_core::metrics::percentile(&err, 90.0) as f64,
        mean_estimate_m: mean(&mut per_sequence.iter().map(|r| r.estimate_m as f64)),
        mean_ground_truth_m: mean(&mut per_sequence.iter().map(|r| r.ground_truth_m as f64)),
        mean_uncertainty_m: mean(&mut per_sequence.iter().map(|r| r.uncertainty_m as f64)),
        sources,
        per_sequence,
    })
}

/// Frame-weighted mean of a per-sequence statistic, or the plain mean over sequences (top-5 %).
fn aggregate(stats: &[SeqStats], idx: &[usize], f: impl Fn(&SeqStats) -> f32, frame_weighted: bool) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for &i in idx {
        let w = if frame_weighted { stats[i].frames as f64 } else { 1.0 };
        num += f(&stats[i]) as f64 * w;
        den += w;
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

fn metrics_of(stats_per_sample: &[Vec<SeqStats>], idx: &[usize]) -> Metrics {
    let mut m = Metrics::new();
    type Getter = fn(&SeqStats) -> f32;
    let table: [(&'static str, Getter, bool); 10] = [
        ("mpjpe_cm", |s| s.mpjpe_cm, true),
        ("hand_pe_cm", |s| s.hand_pe_cm, true),
        ("upper_pe_cm", |s| s.upper_pe_cm, true),
        ("lower_pe_cm", |s| s.lower_pe_cm, true),
        ("top5_mpjpe_cm", |s| s.top5_mpjpe_cm, false),
        ("top5_upper_pe_cm", |s| s.top5_upper_pe_cm, false),
        ("top5_lower_pe_cm", |s| s.top5_lower_pe_cm, false),
        ("floor_pen_cm", |s| s.floor_pen_cm, true),
        ("foot_sliding", |s| s.foot_sliding_cm_s, true),
        ("foot_floor_median_cm", |s| s.foot_floor_median_cm, true),
    ];
    for (key, get, fw) in table {
        let per: Vec<f64> = stats_per_sample.iter().map(|st| aggregate(st, idx, get, fw)).collect();
        m.insert(key, MeanStd::of(&per));
    }
    let stature = |q: Option<f32>| -> Vec<f64> {
        stats_per_sample
            .iter()
            .map(|st| {
                let v: Vec<f32> = idx.iter().map(|&i| st[i].stature_error_cm).collect();
                match q {
                    Some(q) => hmd2_core::metrics::percentile(&v, q) as f64,
                    None => v.iter().map(|&x| x as f64).sum::<f64>() / v.len().max(1) as f64,
                }
            })
            .collect()
    };
    m.insert("stature_error_cm", MeanStd::of(&stature(None)));
    m.insert("stature_error_median_cm", MeanStd::of(&stature(Some(50.0))));
    // Seat contact: weighted by each sequence's sitting frames; only where there are some.
    if idx.iter().any(|&i| stats_per_sample.first().is_some_and(|st| st[i].seat_frames > 0)) {
        for (key, get) in [
            ("seat_contact_error_cm", (|s: &SeqStats| s.seat_contact_error_cm) as fn(&SeqStats) -> f32),
            ("pelvis_above_seat_cm", |s: &SeqStats| s.pelvis_above_seat_cm),
        ] {
            let per: Vec<f64> = stats_per_sample
                .iter()
                .map(|st| {
                    let (mut num, mut den) = (0.0, 0.0);
                    for &i in idx {
                        num += get(&st[i]) as f64 * st[i].seat_frames as f64;
                        den += st[i].seat_frames as f64;
                    }
                    if den > 0.0 {
                        num / den
                    } else {
                        0.0
                    }
                })
                .collect();
            m.insert(key, MeanStd::of(&per));
        }
    }
    m
}

fn feature_metrics(m: &mut Metrics, features: &[Vec<f32>], gt: &[f32], dim: usize) {
    if dim == 0 || gt.len() < 2 * dim {
        return;
    }
    let fid: Vec<f64> = features.iter().filter_map(|f| hmd2_core::metrics::frechet_distance(f, gt, dim).ok()).collect();
    let div: Vec<f64> = features.iter().filter_map(|f| hmd2_core::metrics::diversity(f, dim, 2000, 7).ok()).collect();
    m.insert("fid", MeanStd::of(&fid));
    m.insert("diversity", MeanStd::of(&div));
}

/// A sweep point from a model run at `parameter` = `value` (features scored against the ground
/// truth's `gt`, rows of `dim`).
pub fn sweep_point(parameter: &'static str, value: usize, r: &ModelRun, gt: &[f32], dim: usize) -> SweepPoint {
    let idx: Vec<usize> = (0..r.stats.first().map_or(0, Vec::len)).collect();
    let mut metrics = metrics_of(&r.stats, &idx);
    feature_metrics(&mut metrics, &r.features, gt, dim);
    metrics.insert("ms_per_frame", MeanStd { mean: r.ms_per_frame, std: 0.0 });
    metrics.insert("ms_per_denoiser_call", MeanStd { mean: r.ms_per_denoiser_call, std: 0.0 });
    SweepPoint {
        parameter,
        value,
        used: if parameter == "latency" { r.settings.latency } else { r.settings.steps },
        metrics,
    }
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cpu}, {cores} cores")
}

/// Aggregates the runs into the report (see the crate docs for the aggregation).
pub fn build(
    config: &EvalConfig,
    seqs: &[EvalSequence],
    runs: &[ModelRun],
    gt_stats: &[SeqStats],
    gt_features: &[f32],
    dim: usize,
    sweeps: BTreeMap<&'static str, Vec<SweepPoint>>,
) -> Result<Report> {
    let all: Vec<usize> = (0..seqs.len()).collect();
    let group = |key: fn(&EvalSequence) -> &str| {
        let mut g: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for (i, s) in seqs.iter().enumerate() {
            g.entry(key(s).to_string()).or_default().push(i);
        }
        g
    };
    let by_content = group(|s| &s.content);
    let by_style = group(|s| &s.style);
    let by_category = group(|s| &s.category);
    let models = runs
        .iter()
        .map(|r| {
            let mut overall = metrics_of(&r.stats, &all);
            feature_metrics(&mut overall, &r.features, gt_features, dim);
            overall.insert("ms_per_frame", MeanStd { mean: r.ms_per_frame, std: 0.0 });
            overall.insert("ms_per_denoiser_call", MeanStd { mean: r.ms_per_denoiser_call, std: 0.0 });
            let per = |g: &BTreeMap<String, Vec<usize>>| {
                g.iter().map(|(k, idx)| (k.clone(), metrics_of(&r.stats, idx))).collect()
            };
            let per_sequence = seqs
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let avg = |f: fn(&SeqStats) -> f32| {
                        r.stats.iter().map(|st| f(&st[i]) as f64).sum::<f64>() / r.stats.len() as f64
                    };
                    SequenceRow {
                        name: s.name.clone(),
                        content: s.content.clone(),
                        style: s.style.clone(),
                        frames: s.T_world_head.len(),
                        mpjpe_cm: avg(|x| x.mpjpe_cm),
                        hand_pe_cm: avg(|x| x.hand_pe_cm),
                        floor_pen_cm: avg(|x| x.floor_pen_cm),
                    }
                })
                .collect();
            ModelReport {
                name: r.name.clone(),
                settings: r.settings.clone(),
                overall,
                per_content: per(&by_content),
                per_style: per(&by_style),
                per_category: per(&by_category),
                per_sequence,
            }
        })
        .collect();
    let mut ground_truth = metrics_of(&[gt_stats.to_vec()], &all);
    for k in [
        "mpjpe_cm",
        "hand_pe_cm",
        "upper_pe_cm",
        "lower_pe_cm",
        "top5_mpjpe_cm",
        "top5_upper_pe_cm",
        "top5_lower_pe_cm",
        "stature_error_cm",
        "stature_error_median_cm",
        "seat_contact_error_cm",
    ] {
        ground_truth.remove(k);
    }
    if dim > 0 && gt_features.len() >= 2 * dim {
        let diversity = hmd2_core::metrics::diversity(gt_features, dim, 2000, 7)
            .map_err(|source| EvalError::Metric { what: "Diversity of the ground truth".into(), source })?;
        ground_truth.insert("diversity", MeanStd { mean: diversity, std: 0.0 });
    }
    let frames: usize = seqs.iter().map(|s| s.T_world_head.len()).sum();
    Ok(Report {
        format_version: 1,
        command: config.command.clone(),
        machine: machine(),
        settings: serde_json::json!({
            "subset": config.subset, "style": config.style, "sequences": seqs.len(), "frames": frames,
            "samples": config.samples, "latency_requested": config.latency, "steps": config.steps,
            "motion_encoder": config.motion_encoder, "sweep_sequences": config.sweep_sequences,
            "sweep_samples": config.sweep_samples, "precision": crate::precision_name(config.precision),
            "protocol": config.protocol.as_str(), "mannequin_sequences": config.mannequin_sequences,
        }),
        ground_truth,
        models,
        sweeps,
        protocol: config.protocol.as_str().into(),
        stature: runs.first().and_then(|r| stature_summary(seqs, r)),
    })
}

fn cell(m: &Metrics, k: &str) -> String {
    // Small quantities (FID, Diversity of a compact feature space) keep three significant digits.
    let fmt = |x: f64| if x != 0.0 && x.abs() < 1.0 { format!("{x:.3}") } else { format!("{x:.2}") };
    match m.get(k) {
        // Identical samples (τ = 0, or a deterministic model) differ only by f32 round-off.
        Some(v) if v.std > 1e-5 * v.mean.abs() => format!("{} ± {}", fmt(v.mean), fmt(v.std)),
        Some(v) => fmt(v.mean),
        None => "–".into(),
    }
}

/// Writes `dir/report.json` and `dir/report.md`.
pub fn write(dir: &Path, r: &Report) -> Result<()> {
    let json_path = dir.join("report.json");
    let json = serde_json::to_string_pretty(r).map_err(EvalError::json(&json_path))?;
    // Atomically (docs/design.md §8): a failed write leaves the previous report, never half a file.
    let atomic = |path: &Path, text: String| {
        hmd2_core::io::output::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes()))
            .map_err(|e| EvalError::io(path)(std::io::Error::other(e)))
    };
    atomic(&json_path, json + "\n")?;
    let md_path = dir.join("report.md");
    atomic(&md_path, markdown(r))
}

/// `report.md`: the models table, top 5 %, sweeps, per style and per content.
pub fn markdown(r: &Report) -> String {
    let mut md = String::new();
    // fmt::Write into a String cannot fail.
    let _ = write_markdown(&mut md, r);
    md
}

fn write_markdown(md: &mut String, r: &Report) -> std::fmt::Result {
    writeln!(md, "# hmd2 evaluation\n")?;
    writeln!(md, "Command: `{}`  \nMachine: {}  \nSettings: {}\n", r.command, r.machine, r.settings)?;
    writeln!(md, "Lengths in cm, foot sliding in cm/s, ± = std over samples; FID/Diversity in the motion-encoder feature space.\n")?;
    writeln!(
        md,
        "Protocol: **{}** ({}).\n",
        r.protocol,
        if r.protocol == "paper" {
            "the models get the ground truth's bone lengths"
        } else {
            "the models get only the head trajectory and the points; the skeleton is the engine's stature estimate"
        }
    )?;
    if let Some(st) = &r.stature {
        let sources: Vec<String> = st.sources.iter().map(|(k, n)| format!("{k}: {n}")).collect();
        writeln!(
            md,
            "Stature: estimate {:.3} m (mean 1σ {:.3} m) vs ground truth {:.3} m; |error| median {:.2} cm, mean {:.2} cm, 90th percentile {:.2} cm, median over the estimates from the points {}; sources {}.\n",
            st.mean_estimate_m,
            st.mean_uncertainty_m,
            st.mean_ground_truth_m,
            st.median_abs_error_cm,
            st.mean_abs_error_cm,
            st.p90_abs_error_cm,
            st.points_median_abs_error_cm.map_or("–".into(), |e| format!("{e:.2} cm")),
            sources.join(", ")
        )?;
    }
    writeln!(md, "## Models\n")?;
    let cols = [
        "mpjpe_cm",
        "hand_pe_cm",
        "upper_pe_cm",
        "lower_pe_cm",
        "fid",
        "diversity",
        "foot_sliding",
        "floor_pen_cm",
        "foot_floor_median_cm",
        "ms_per_frame",
    ];
    writeln!(md, "| model | K | h | S | w | τ | MPJPE ↓ | Hand PE ↓ | Upper PE ↓ | Lower PE ↓ | FID ↓ | Diversity → | Foot sliding → | Floor pen. ↓ | Foot–floor median ↓ | ms/frame |")?;
    writeln!(md, "|---|---|---|---|---|---|{}", "---|".repeat(cols.len()))?;
    for m in &r.models {
        let cells: Vec<String> = cols.iter().map(|k| cell(&m.overall, k)).collect();
        writeln!(
            md,
            "| {} ({}{}) | {}{} | {} | {} | {} | {} | {} |",
            m.name,
            m.settings.kind,
            if m.settings.floor_contact { ", floor contact" } else { "" },
            m.settings.samples,
            if m.settings.mean_of_samples { " (mean)" } else { "" },
            m.settings.latency,
            m.settings.steps,
            m.settings.guidance,
            m.settings.temperature,
            cells.join(" | ")
        )?;
    }
    let gt: Vec<String> = cols.iter().map(|k| cell(&r.ground_truth, k)).collect();
    writeln!(md, "| ground truth | | | | | | {} |", gt.join(" | "))?;
    writeln!(md, "\n## Top 5 % (mean over sequences of the 95th percentile)\n")?;
    writeln!(md, "| model | MPJPE | Upper PE | Lower PE |\n|---|---|---|---|")?;
    for m in &r.models {
        writeln!(
            md,
            "| {} | {} | {} | {} |",
            m.name,
            cell(&m.overall, "top5_mpjpe_cm"),
            cell(&m.overall, "top5_upper_pe_cm"),
            cell(&m.overall, "top5_lower_pe_cm")
        )?;
    }
    if r.models.iter().any(|m| m.overall.contains_key("seat_contact_error_cm")) {
        writeln!(md, "\n## Seat contact (sitting frames of sequences with a seat)\n")?;
        writeln!(md, "| model | Seat-contact error ↓ | Pelvis above seat (median) |\n|---|---|---|")?;
        for m in &r.models {
            writeln!(
                md,
                "| {} | {} | {} |",
                m.name,
                cell(&m.overall, "seat_contact_error_cm"),
                cell(&m.overall, "pelvis_above_seat_cm")
            )?;
        }
        writeln!(md, "| ground truth | | {} |", cell(&r.ground_truth, "pelvis_above_seat_cm"))?;
    }
    if let Some(first) = r.models.first() {
        let header: Vec<&str> = r.models.iter().map(|m| m.name.as_str()).collect();
        writeln!(md, "\n## Per category, MPJPE / Lower PE\n")?;
        writeln!(md, "| category | {} |\n|---|{}", header.join(" | "), "---|".repeat(header.len()))?;
        for c in first.per_category.keys() {
            let cells: Vec<String> = r
                .models
                .iter()
                .map(|m| {
                    m.per_category
                        .get(c)
                        .map_or("–".into(), |v| format!("{} / {}", cell(v, "mpjpe_cm"), cell(v, "lower_pe_cm")))
                })
                .collect();
            writeln!(md, "| {c} | {} |", cells.join(" | "))?;
        }
    }
    for (name, points) in &r.sweeps {
        writeln!(md, "\n## Sweep: {name}\n")?;
        writeln!(md, "| {name} (used) | MPJPE | Hand PE | FID | Diversity | Floor pen. | ms/frame |\n|---|---|---|---|---|---|---|")?;
        for p in points {
            let c: Vec<String> = ["mpjpe_cm", "hand_pe_cm", "fid", "diversity", "floor_pen_cm", "ms_per_frame"]
                .iter()
                .map(|k| cell(&p.metrics, k))
                .collect();
            writeln!(md, "| {} ({}) | {} |", p.value, p.used, c.join(" | "))?;
        }
    }
    if let Some(first) = r.models.first() {
        let header: Vec<&str> = r.models.iter().map(|m| m.name.as_str()).collect();
        let columns = format!("{} |\n|---|{}", header.join(" | "), "---|".repeat(header.len()));
        // The split holds out whole styles, so the overall numbers are a mix of a few styles.
        writeln!(md, "\n## Per style (held-out), MPJPE / Lower PE\n")?;
        writeln!(md, "| style | {columns}")?;
        for style in first.per_style.keys() {
            let cells: Vec<String> = r
                .models
                .iter()
                .map(|m| {
                    m.per_style
                        .get(style)
                        .map_or("–".into(), |v| format!("{} / {}", cell(v, "mpjpe_cm"), cell(v, "lower_pe_cm")))
                })
                .collect();
            writeln!(md, "| {style} | {} |", cells.join(" | "))?;
        }
        writeln!(md, "\n## Per content (activity), sorted by {}'s MPJPE\n", first.name)?;
        let mut contents: Vec<(&String, f64)> =
            first.per_content.iter().map(|(k, v)| (k, v["mpjpe_cm"].mean)).collect();
        contents.sort_by(|a, b| a.1.total_cmp(&b.1));
        writeln!(md, "| content | {columns}")?;
        for (c, _) in contents {
            let cells: Vec<String> =
                r.models.iter().map(|m| m.per_content.get(c).map_or("–".into(), |v| cell(v, "mpjpe_cm"))).collect();
            writeln!(md, "| {c} | {} |", cells.join(" | "))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{sequence_stats, ModelRun};
    use hmd2_core::glam::{Quat, Vec3};
    use hmd2_core::{Iso3, Motion, Skeleton};

    /// A standing Xsens body, `frames` frames at 60 Hz, feet on z = 0.
    fn sequence(name: &str, content: &str, style: &str, frames: usize) -> EvalSequence {
        let sk = Skeleton::xsens23();
        let j = sk.len();
        let offsets = sk.rest_offsets();
        let gt =
            Motion::new(sk, offsets, 60.0, vec![Quat::IDENTITY; frames * j], vec![Vec3::new(0.0, 0.0, 1.0); frames])
                .unwrap();
        let gt_positions = gt.global_positions();
        EvalSequence {
            name: name.into(),
            content: content.into(),
            style: style.into(),
            T_world_head: vec![Iso3::IDENTITY; frames],
            points: Vec::new(),
            floor_z: hmd2_data::floor_height(&gt),
            category: crate::sequences::category_of(name, content, &serde_json::Value::Null, None),
            seat: None,
            actions: None,
            gt_stature_m: hmd2_infer::stature::stature_of(&gt.skeleton, &gt.offsets).unwrap(),
            gt,
            gt_positions,
        }
    }

    /// A "model" whose sample k is the ground truth shifted by (k + 1) cm along x.
    fn run(seqs: &[EvalSequence], samples: usize) -> ModelRun {
        let stats = (0..samples)
            .map(|k| {
                let d = Vec3::X * 0.01 * (k + 1) as f32;
                seqs.iter()
                    .map(|s| sequence_stats(s, &s.gt_positions.iter().map(|p| *p + d).collect::<Vec<_>>()).unwrap())
                    .collect()
            })
            .collect();
        ModelRun {
            name: "shifted".into(),
            settings: RunSettings {
                kind: "diffusion".into(),
                samples,
                mean_of_samples: false,
                latency: 30,
                steps: 5,
                guidance: 1.0,
                temperature: 1.0,
                floor_contact: false,
                floor_estimate_error_cm: None,
            },
            stats,
            features: vec![Vec::new(); samples],
            ms_per_frame: 1.5,
            ms_per_denoiser_call: 0.5,
            seconds: 2.0,
            statures: Vec::new(),
        }
    }

    #[test]
    fn report_has_the_documented_schema() {
        let seqs = vec![sequence("a", "walk", "old", 90), sequence("b", "run", "tired", 30)];
        let runs = vec![run(&seqs, 2)];
        let gt_stats: Vec<SeqStats> = seqs.iter().map(|s| sequence_stats(s, &s.gt_positions).unwrap()).collect();
        let mut config = EvalConfig::new("seqs", vec!["model".into()]);
        config.command = "hmd2 eval --model model".into();
        let r = build(&config, &seqs, &runs, &gt_stats, &[], 0, BTreeMap::new()).unwrap();
        let v = serde_json::to_value(&r).unwrap();
        let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
        assert_eq!(
            keys,
            [
                "command",
                "format_version",
                "ground_truth",
                "machine",
                "models",
                "protocol",
                "settings",
                "stature",
                "sweeps"
            ]
        );
        assert_eq!(v["protocol"], "paper");
        assert_eq!(v["format_version"], 1);
        assert_eq!(v["command"], "hmd2 eval --model model");
        assert_eq!(v["settings"]["frames"], 120);
        assert_eq!(v["settings"]["precision"], "auto");
        let m = &v["models"][0];
        for k in [
            "name",
            "kind",
            "samples",
            "mean_of_samples",
            "latency",
            "steps",
            "guidance",
            "temperature",
            "floor_contact",
            "floor_estimate_error_cm",
            "overall",
            "per_content",
            "per_style",
            "per_category",
            "per_sequence",
        ] {
            assert!(m.get(k).is_some(), "model entry has no `{k}`");
        }
        // Every sample is shifted by 1 or 2 cm: MPJPE 1.5 ± 0.5 cm on every joint subset.
        for k in ["mpjpe_cm", "hand_pe_cm", "upper_pe_cm", "lower_pe_cm", "top5_mpjpe_cm"] {
            let x = &m["overall"][k];
            assert!(
                (x["mean"].as_f64().unwrap() - 1.5).abs() < 1e-4 && (x["std"].as_f64().unwrap() - 0.5).abs() < 1e-4,
                "{k}: {x}"
            );
        }
        for k in ["floor_pen_cm", "foot_sliding", "foot_floor_median_cm", "ms_per_frame", "ms_per_denoiser_call"] {
            assert!(m["overall"][k]["mean"].as_f64().unwrap().is_finite(), "{k}");
        }
        assert!(m["overall"].get("fid").is_none(), "no FID without features");
        assert_eq!(m["per_sequence"].as_array().unwrap().len(), 2);
        assert_eq!(m["per_sequence"][0]["frames"], 90);
        assert_eq!(m["per_style"].as_object().unwrap().keys().collect::<Vec<_>>(), ["old", "tired"]);
        // The ground truth keeps only its own floor and foot metrics.
        assert!(v["ground_truth"].get("mpjpe_cm").is_none() && v["ground_truth"].get("floor_pen_cm").is_some());

        let md = markdown(&r);
        assert!(md.starts_with("# hmd2 evaluation\n"));
        assert!(md.contains("| shifted (diffusion) | 2 | 30 | 5 | 1 | 1 | 1.50 ± 0.500 |"), "{md}");
        for row in ["| old | 1.50 ± 0.500 / 1.50 ± 0.500 |", "| walk | 1.50 ± 0.500 |", "| ground truth | | | | | | "]
        {
            assert!(md.contains(row), "no `{row}` in\n{md}");
        }
        let tmp = tempfile::tempdir().unwrap();
        write(tmp.path(), &r).unwrap();
        let json = std::fs::read_to_string(tmp.path().join("report.json")).unwrap();
        assert_eq!(json, serde_json::to_string_pretty(&r).unwrap() + "\n");
        assert_eq!(std::fs::read_to_string(tmp.path().join("report.md")).unwrap(), md);
    }

    #[test]
    fn seat_contact_is_scored_on_the_sitting_frames_only() {
        let mut s = sequence("samp_chair", "samp_chair", "samp", 4);
        s.seat = Some(crate::sequences::Seat { category: "chair".into(), surface_z: 0.5 });
        s.actions = Some(vec!["Walk".into(), "Sit".into(), "Sit".into(), "Walk".into()]);
        // Every joint 3 cm higher than the ground truth (whose pelvis is at 1.0 m).
        let lifted: Vec<Vec3> = s.gt_positions.iter().map(|p| *p + Vec3::Z * 0.03).collect();
        let st = sequence_stats(&s, &lifted).unwrap();
        assert_eq!(st.seat_frames, 2);
        assert!((st.seat_contact_error_cm - 3.0).abs() < 1e-3, "{st:?}");
        assert!((st.pelvis_above_seat_cm - 53.0).abs() < 1e-2, "{st:?}");
        let m = metrics_of(&[vec![st]], &[0]);
        assert!((m["seat_contact_error_cm"].mean - 3.0).abs() < 1e-3);
        // Without a seat the metric is absent.
        let plain = sequence("a", "walk", "old", 4);
        let m = metrics_of(&[vec![sequence_stats(&plain, &plain.gt_positions).unwrap()]], &[0]);
        assert!(!m.contains_key("seat_contact_error_cm"));
    }

    #[test]
    fn cell_drops_the_spread_of_identical_samples_only() {
        let mut m = Metrics::new();
        m.insert("same", MeanStd::of(&[7.53, 7.53 + 1e-7, 7.53]));
        m.insert("spread", MeanStd::of(&[7.6, 7.7]));
        assert_eq!(cell(&m, "same"), "7.53");
        assert_eq!(cell(&m, "spread"), "7.65 ± 0.050");
        assert_eq!(cell(&m, "missing"), "–");
    }
}
