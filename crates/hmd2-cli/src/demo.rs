//! `hmd2 demo`: the shipped default model on the shipped sample sequence, written as a `.glb`
//! plus a short summary. Without a trained package in models/ it falls back, loudly, to the
//! tiny untrained random package so the pipeline can still be seen end to end.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;

use crate::infer::{check_outputs, resolve_model, run_offline, summary_json, write_motions, InferArgs, UNTRAINED_NOTE};

#[derive(Args, Debug, Clone)]
pub struct DemoArgs {
    /// Output folder (demo.glb, summary.json).
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Model package (default: models/<default>, else the tiny untrained package).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Sequence (default: the shipped sample, ../shared/data/aria-mps-sample).
    #[arg(long)]
    pub sequence: Option<PathBuf>,
    /// Replace demo.glb and summary.json if they exist (`make demo` passes it).
    #[arg(long)]
    pub force: bool,
}

/// The shipped sample sequence: `shared/data/aria-mps-sample` beside or inside a folder above
/// the current directory or the executable.
fn sample_sequence() -> Option<PathBuf> {
    let mut roots = Vec::new();
    if let Ok(c) = std::env::current_dir() {
        roots.extend(c.ancestors().map(|p| p.to_path_buf()));
    }
    if let Some(d) = std::env::current_exe().ok().and_then(|e| e.parent().map(|p| p.to_path_buf())) {
        roots.extend(d.ancestors().map(|p| p.to_path_buf()));
    }
    roots.iter().map(|r| r.join("shared/data/aria-mps-sample")).find(|p| p.is_dir())
}

pub fn run(a: &DemoArgs) -> Result<()> {
    let (model, untrained) = resolve_model(a.model.as_deref(), true)?;
    if untrained {
        eprintln!("\n!!! {UNTRAINED_NOTE}\n");
    }
    let sequence = match &a.sequence {
        Some(s) => s.clone(),
        None => match sample_sequence() {
            Some(s) => s,
            None => bail!("the sample sequence (../shared/data/aria-mps-sample) was not found; pass --sequence"),
        },
    };
    let summary_path = a.out.join("summary.json");
    let outputs = [a.out.join("demo.glb"), summary_path.clone()];
    check_outputs(&outputs, &[&sequence, &model], a.force)?;
    let args = InferArgs {
        sequence: sequence.clone(),
        model: Some(model.clone()),
        latency: hmd2_infer::sampler::DEFAULT_OFFLINE_LATENCY,
        steps: None,
        eta: None,
        guidance: None,
        temperature: None,
        samples: 1,
        mean_of_samples: false,
        seed: 0,
        precision: "auto".into(),
        image_embeddings: None,
        image_fps: None,
        calibration: None,
        height: None,
        no_pc: false,
        floor_contact: false,
        out: outputs[0].clone(),
        force: a.force,
        quiet: false,
    };
    let r = run_offline(&args, &model)?;
    let mut summary = summary_json(&args, &r, &model, untrained);
    let m = &r.output.motions[0];
    let g = m.global_transforms();
    let j = m.joints();
    let feet = &m.skeleton.groups.feet;
    let h = m.skeleton.head();
    let (mut head_z, mut foot_z) = (Vec::new(), Vec::new());
    for f in g.chunks(j) {
        head_z.push(f[h].translation.z);
        foot_z.push(feet.iter().map(|&k| f[k].translation.z).fold(f32::INFINITY, f32::min));
    }
    let range = |v: &[f32]| {
        let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        [lo, hi]
    };
    summary["head_height_m"] = serde_json::json!(range(&head_z));
    summary["lowest_foot_height_m"] = serde_json::json!(range(&foot_z));
    summary["note"] = if untrained { UNTRAINED_NOTE.into() } else { serde_json::Value::Null };
    let files = write_motions(&args.out, &r.output.motions, serde_json::Value::Null)?;
    let text = serde_json::to_string_pretty(&summary)?;
    hmd2_core::io::output::write_atomic(&summary_path, |w| w.write_all(text.as_bytes()))?;
    println!("hmd2 demo");
    println!("  sequence  {}", sequence.display());
    println!(
        "  model     {} ({}){}",
        r.package.manifest.name,
        model.display(),
        if untrained { "  <-- UNTRAINED RANDOM" } else { "" }
    );
    println!(
        "  frames    {} ({:.1} s at 60 Hz), {} scene points, PC condition {}",
        r.frames,
        r.frames as f64 / 60.0,
        r.points,
        if r.output.used_pc { "on" } else { "off" }
    );
    println!(
        "  sampling  T={} h={} S={} {} — {} windows in {:.2} s ({:.0} frames/s)",
        r.package.window(),
        r.output.latency,
        r.steps,
        r.graph,
        r.output.timings.windows,
        r.wall_s,
        r.frames as f64 / r.wall_s.max(1e-9)
    );
    let hz = range(&head_z);
    let fz = range(&foot_z);
    println!("  head z    {:.2}..{:.2} m; lowest foot z {:.2}..{:.2} m", hz[0], hz[1], fz[0], fz[1]);
    for f in files.iter().chain(std::iter::once(&summary_path)) {
        println!("  wrote     {}", f.display());
    }
    if untrained {
        eprintln!("\n!!! {UNTRAINED_NOTE}");
    }
    Ok(())
}
