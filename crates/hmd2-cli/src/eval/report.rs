//! `report.json` (stable schema below) and `report.md`.
//!
//! Schema (`format_version` 1): `{ format_version, command, machine, settings, ground_truth,
//! models: [ModelReport], sweeps: { latency: [SweepPoint], steps: [SweepPoint] } }`; every metric
//! is `{ "mean", "std" }` over the K samples (std 0 for a deterministic model). Metric keys:
//! `mpjpe_cm`, `hand_pe_cm`, `upper_pe_cm`, `lower_pe_cm`, `top5_mpjpe_cm`, `top5_upper_pe_cm`,
//! `top5_lower_pe_cm`, `floor_pen_cm`, `foot_sliding` (cm/s), `foot_floor_median_cm` (median
//! |lowest foot − floor|), `fid`, `diversity`,
//! `ms_per_frame`, `ms_per_denoiser_call`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::{EvalArgs, EvalSequence, ModelRun, SeqStats};

#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

impl MeanStd {
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
        Self { mean: m, std: var.sqrt() }
    }
}

pub type Metrics = BTreeMap<&'static str, MeanStd>;

/// How a model was run (flattened into each model's entry of report.json).
#[derive(Debug, Clone, Serialize)]
pub struct RunSettings {
    pub kind: String,
    pub samples: usize,
    /// The K samples were scored as one body, their mean (`--mean-of-samples`).
    pub mean_of_samples: bool,
    pub latency: usize,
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

#[derive(Debug, Clone, Serialize)]
pub struct ModelReport {
    pub name: String,
    #[serde(flatten)]
    pub settings: RunSettings,
    pub overall: Metrics,
    pub per_content: BTreeMap<String, Metrics>,
    pub per_style: BTreeMap<String, Metrics>,
    pub per_sequence: Vec<SequenceRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SequenceRow {
    pub name: String,
    pub content: String,
    pub style: String,
    pub frames: usize,
    pub mpjpe_cm: f64,
    pub hand_pe_cm: f64,
    pub floor_pen_cm: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct SweepPoint {
    pub parameter: &'static str,
    pub value: usize,
    pub used: usize,
    pub metrics: Metrics,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub format_version: u32,
    pub command: String,
    pub machine: String,
    pub settings: serde_json::Value,
    pub ground_truth: Metrics,
    pub models: Vec<ModelReport>,
    pub sweeps: BTreeMap<&'static str, Vec<SweepPoint>>,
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

pub fn build(
    args: &EvalArgs,
    seqs: &[EvalSequence],
    runs: &[ModelRun],
    gt_stats: &[SeqStats],
    gt_features: &[f32],
    dim: usize,
    sweeps: BTreeMap<&'static str, Vec<SweepPoint>>,
) -> anyhow::Result<Report> {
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
    ] {
        ground_truth.remove(k);
    }
    if dim > 0 && gt_features.len() >= 2 * dim {
        ground_truth
            .insert("diversity", MeanStd { mean: hmd2_core::metrics::diversity(gt_features, dim, 2000, 7)?, std: 0.0 });
    }
    let frames: usize = seqs.iter().map(|s| s.T_world_head.len()).sum();
    Ok(Report {
        format_version: 1,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        machine: machine(),
        settings: serde_json::json!({
            "subset": args.subset, "style": args.style, "sequences": seqs.len(), "frames": frames, "samples": args.samples,
            "latency_requested": args.latency, "steps": args.steps, "motion_encoder": args.motion_encoder,
            "sweep_sequences": args.sweep_sequences, "sweep_samples": args.sweep_samples, "precision": args.precision,
        }),
        ground_truth,
        models,
        sweeps,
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

pub fn write(dir: &Path, r: &Report) -> anyhow::Result<()> {
    std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(r)? + "\n")?;
    let mut md = String::new();
    writeln!(md, "# hmd2 evaluation\n")?;
    writeln!(md, "Command: `{}`  \nMachine: {}  \nSettings: {}\n", r.command, r.machine, r.settings)?;
    writeln!(md, "Lengths in cm, foot sliding in cm/s, ± = std over samples; FID/Diversity in the motion-encoder feature space.\n")?;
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
    std::fs::write(dir.join("report.md"), md)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
