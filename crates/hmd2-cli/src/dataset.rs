//! `hmd2 dataset`: HMD-like training sequences and tensors from real mocap ([`hmd2_data`],
//! docs/design.md §4). This module maps the flags to [`hmd2_data::DatasetOptions`] and draws the
//! progress bars.

use std::path::PathBuf;

use anyhow::Context;
use hmd2_data::{DatasetOptions, Progress, SplitVersion};

#[derive(clap::Args)]
pub struct DatasetArgs {
    /// Folder searched recursively for `*.bvh` / `*.bvh.gz` clips with a sibling `<clip>.json`
    /// holding `{"content": i, "style": j}` and label lists in `../cfg/{content,style}_label.txt`.
    #[arg(long)]
    bvh: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Build only the first N clips (sorted by name) — for quick tries.
    #[arg(long)]
    limit: Option<usize>,
    /// Add SLAM-like drift and jitter to the device trajectory.
    #[arg(long)]
    trajectory_noise: bool,
    /// Skip the tensor export.
    #[arg(long)]
    no_tensors: bool,
    /// Frames per training window (60 Hz).
    #[arg(long, default_value_t = 120)]
    window: usize,
    /// Frames between window starts.
    #[arg(long, default_value_t = 30)]
    stride: usize,
    /// Stoop every clip: bend its trunk forward by an angle drawn uniformly from
    /// [`--stoop-min-deg`, this] (degrees), pelvis and legs untouched (hmd2_data::stoop). The
    /// scene, world frame and noise are drawn as without it, so a stooped build pairs clip by
    /// clip with a plain one of the same seed. 0 = no stoop.
    #[arg(long, default_value_t = 0.0)]
    stoop_max_deg: f32,
    #[arg(long, default_value_t = 0.0)]
    stoop_min_deg: f32,
    /// Which styles are held out (docs/dataset.md): `v1` (the shipped models' split) or `v2`
    /// (validation also holds dataset-2 `exhausted`, a low-posture style; the test is v1's).
    #[arg(long, value_enum, default_value_t = SplitArg::V1)]
    split: SplitArg,
    /// Add the clips of a SAMP folder (motion/, scene/, labels/; e.g. ../shared/data/samp):
    /// sitting, lying and stepping, retargeted onto the training skeleton, with each clip's prop
    /// in the SLAM points. Whole clips are held out per prop category (docs/dataset.md).
    /// SAMP is for non-commercial research only and must not be redistributed.
    #[arg(long)]
    samp: Option<PathBuf>,
    /// Give each mocap clip a stature drawn uniformly from MIN..MAX metres, with per-segment
    /// jitter (docs/dataset.md); SAMP clips keep their subject's, which sits on the props.
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"])]
    stature_range: Option<Vec<f32>>,
}

/// `--split`: [`SplitVersion`] as a command-line value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SplitArg {
    V1,
    V2,
}

impl From<SplitArg> for SplitVersion {
    fn from(s: SplitArg) -> Self {
        match s {
            SplitArg::V1 => SplitVersion::V1,
            SplitArg::V2 => SplitVersion::V2,
        }
    }
}

impl DatasetArgs {
    fn options(&self) -> DatasetOptions {
        DatasetOptions {
            bvh: self.bvh.clone(),
            out: self.out.clone(),
            seed: self.seed,
            limit: self.limit,
            trajectory_noise: self.trajectory_noise,
            tensors: !self.no_tensors,
            window: self.window,
            stride: self.stride,
            stoop_max_deg: self.stoop_max_deg,
            stoop_min_deg: self.stoop_min_deg,
            split: self.split.into(),
            samp: self.samp.clone(),
            stature_range_m: self.stature_range.as_deref().map(|r| (r[0], r[1])),
        }
    }
}

/// Progress bars on stderr (hidden when it is not a terminal) and lines on stdout / stderr.
#[derive(Default)]
pub struct Bars {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress for Bars {
    fn begin(&mut self, label: &str, total: usize) {
        self.bar = Some(indicatif::ProgressBar::new(total as u64).with_message(label.to_string()));
    }

    fn advance(&mut self) {
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }

    fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }

    fn info(&mut self, line: &str) {
        println!("{line}");
    }

    fn warn(&mut self, line: &str) {
        eprintln!("warning: {line}");
    }
}

pub fn run(args: &DatasetArgs) -> anyhow::Result<()> {
    // Before any clip is built: the output folder must not be an input or lie inside one (a
    // dataset written into the mocap folder would be read back as clips; docs/design.md §8). A
    // rebuild into the same folder replaces its files, as before.
    let mut inputs: Vec<&std::path::Path> = vec![&args.bvh];
    inputs.extend(args.samp.as_deref());
    hmd2_core::io::output::check_output(&args.out.join("split.json"), &inputs, true)?;
    hmd2_data::build_dataset(&args.options(), &mut Bars::default())
        .with_context(|| format!("building the dataset from {} into {}", args.bvh.display(), args.out.display()))?;
    Ok(())
}
