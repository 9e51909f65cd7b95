//! `hmd2 eval`: the paper's evaluation ([`hmd2_eval`], docs/design.md §2.7) as one command. This
//! module maps the flags to [`hmd2_eval::EvalConfig`], draws the progress bars and writes the
//! report folder.

use std::path::PathBuf;

use anyhow::Context;
use hmd2_eval::EvalConfig;

use crate::dataset::Bars;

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
    /// Which skeleton the models get: `paper` (the ground truth's bone lengths) or
    /// `wearer-unknown` (only the head and the points; the engine's stature estimate).
    #[arg(long, default_value = "paper")]
    protocol: String,
    /// Training sequences whose upright frames make the standing mannequin's pose (0: no
    /// mannequin row).
    #[arg(long, default_value_t = 40)]
    mannequin_sequences: usize,
    /// Output folder.
    #[arg(long)]
    report: PathBuf,
}

impl EvalArgs {
    fn config(&self) -> anyhow::Result<EvalConfig> {
        Ok(EvalConfig {
            sequences: self.sequences.clone(),
            split: self.split.clone(),
            subset: self.subset.clone(),
            models: self.models.clone(),
            motion_encoder: self.motion_encoder.clone(),
            samples: self.samples,
            mean_of_samples: self.mean_of_samples,
            latency: self.latency,
            steps: self.steps,
            precision: self.precision.parse().context("--precision")?,
            guidance: self.guidance,
            temperature: self.temperature,
            floor_contact: self.floor_contact,
            limit: self.limit,
            style: self.style.clone(),
            sweep_sequences: self.sweep_sequences,
            sweep_samples: self.sweep_samples,
            command: std::env::args().collect::<Vec<_>>().join(" "),
            protocol: self.protocol.parse().context("--protocol")?,
            mannequin_sequences: self.mannequin_sequences,
        })
    }
}

pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let config = args.config()?;
    // Before the (long) runs, so that an unwritable or misplaced report folder fails at once: the
    // report files must not be an input or lie inside one (docs/design.md §8); an earlier report
    // in the folder is replaced, atomically.
    let mut inputs: Vec<&std::path::Path> = vec![&args.sequences, &args.motion_encoder];
    inputs.extend(args.split.as_deref());
    inputs.extend(args.models.iter().map(PathBuf::as_path));
    for name in ["report.json", "report.md"] {
        hmd2_core::io::output::check_output(&args.report.join(name), &inputs, true)?;
    }
    std::fs::create_dir_all(&args.report).with_context(|| format!("creating {}", args.report.display()))?;
    let mut bars = Bars::default();
    let evaluation = hmd2_eval::evaluate(&config, &mut bars).context("evaluating")?;
    hmd2_eval::write_report(&args.report, &evaluation, &mut bars)
        .with_context(|| format!("writing the report into {}", args.report.display()))?;
    println!("wrote {}/report.json, report.md and plots", args.report.display());
    Ok(())
}
