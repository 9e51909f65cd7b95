//! # hmd2-data
//!
//! The training-data builder of hmd2 (docs/design.md §4): from BVH mocap clips it writes
//! HMD-like sequences in the on-disk layout of real Aria data, so the engine reads them with the
//! same code as a Nymeria recording, plus a style hold-out split and the training tensors.
//!
//! ```text
//! <out>/sequences/<clip>/recording_head/mps/slam/closed_loop_trajectory.csv   60 Hz, T_world_device
//! <out>/sequences/<clip>/recording_head/mps/slam/semidense_points.csv.gz      synthetic SLAM points
//! <out>/sequences/<clip>/body/body.bvh                                        ground truth, same world
//! <out>/sequences/<clip>/hmd2.json                                            calibration, labels, seed, scene
//! <out>/split.json                                                            train/val/test by style
//! <out>/tensors/{train,val,test}/…                                            see [`tensors`]
//! ```
//!
//! - [`build_dataset`] with [`DatasetOptions`]: the whole build; progress goes to a [`Progress`].
//! - [`clips`]: finding clips and their labels; [`sequence`]: one clip → one sequence folder;
//!   [`scene`]: the synthetic SLAM points; [`stoop`]: trunk flexion; [`split`]: the style
//!   hold-out; [`tensors`]: the export for training.
//!
//! ## Units and frames
//! Metres, seconds, radians, **Z up**; transforms are named `T_a_b` (maps b-coordinates to a).
//! Per clip, the motion (30 fps, metres) is put in a world frame with a random yaw and offset
//! (the first head position lands uniformly in [−1, 1]³ m, as an Aria world starts near the
//! first pose, so the floor height is only known from the points); the head pose is the head
//! joint's `G_head · head_frame`; the device pose is `T_world_head · T_device_head⁻¹` with
//! hmd2-core's default calibration (the one the engine assumes on real Aria data), written at
//! 60 Hz; the points come from [`scene`]. With [`DatasetOptions::trajectory_noise`], SLAM-like
//! errors are added to the device trajectory: a position random walk (drift, 2 mm/√s), 0.5 mm
//! white jitter and 0.05° rotation jitter. Every random draw comes from
//! `ChaCha8(seed ⊕ FNV-1a(clip name))`, so a clip's sequence does not depend on which other
//! clips are built.
//!
//! ## Example
//! Two Bandai-Namco clips into a temporary folder, without the tensors:
//! ```
//! use hmd2_data::{build_dataset, DatasetOptions, NoProgress};
//!
//! let bvh = std::path::Path::new("../../../shared/data/bandai-namco/dataset-2");
//! # if !bvh.is_dir() { return Ok(()); }
//! let out = tempfile::tempdir()?;
//! let mut options = DatasetOptions::new(bvh, out.path());
//! options.limit = Some(2);
//! options.tensors = false;
//! let summary = build_dataset(&options, &mut NoProgress)?;
//! assert_eq!(summary.sequences.len(), 2);
//! assert!(out.path().join("split.json").is_file());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod clips;
pub mod error;
pub mod progress;
pub mod samp;
pub mod scene;
pub mod sequence;
pub mod split;
pub mod stoop;
pub mod tensors;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

pub use clips::{find_clips, Clip};
pub use error::{DataError, Result};
pub use progress::{NoProgress, Progress};
pub use sequence::{floor_height, IsoJson, SequenceMeta};
pub use split::{SplitVersion, TEST_STYLES, VAL_STYLES, VAL_STYLES_V2};
pub use tensors::TensorSummary;

use progress::Shared;

/// What to build (the options of `hmd2 dataset`).
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetOptions {
    /// Folder searched recursively for `*.bvh` / `*.bvh.gz` clips with a sibling `<clip>.json`
    /// holding `{"content": i, "style": j}` and label lists in `../cfg/{content,style}_label.txt`.
    pub bvh: PathBuf,
    /// Output folder.
    pub out: PathBuf,
    /// Build seed (each clip's seed is this ⊕ the hash of its name).
    pub seed: u64,
    /// Build only N clips, taken round-robin over the styles (then sorted by name); with
    /// [`DatasetOptions::samp`], also only N SAMP clips, round-robin over the prop categories.
    pub limit: Option<usize>,
    /// Add SLAM-like drift and jitter to the device trajectory.
    pub trajectory_noise: bool,
    /// Export the training tensors after the sequences.
    pub tensors: bool,
    /// Frames per training window (60 Hz).
    pub window: usize,
    /// Frames between window starts.
    pub stride: usize,
    /// Stoop every clip: bend its trunk forward by an angle drawn uniformly from
    /// [`stoop_min_deg`, this] (degrees), pelvis and legs untouched ([`stoop`]). The scene,
    /// world frame and noise are drawn as without it, so a stooped build pairs clip by clip with
    /// a plain one of the same seed. 0 = no stoop.
    ///
    /// [`stoop_min_deg`]: DatasetOptions::stoop_min_deg
    pub stoop_max_deg: f32,
    /// The lower end of the stoop range (degrees).
    pub stoop_min_deg: f32,
    /// Which styles are held out for validation.
    pub split: SplitVersion,
    /// A SAMP folder ([`samp`]) whose clips are added, retargeted onto the training skeleton,
    /// with their props in the points; whole clips held out by [`samp::split_of`].
    pub samp: Option<PathBuf>,
    /// Give every mocap clip (not SAMP's, whose bodies must stay on their props) a stature drawn
    /// uniformly from this range (m), with per-segment jitter (`sequence.rs`, docs/dataset.md).
    pub stature_range_m: Option<(f32, f32)>,
}

impl DatasetOptions {
    /// The defaults of `hmd2 dataset`: seed 0, all clips, no noise, tensors with windows of 120
    /// frames every 30, no stoop, split v1.
    pub fn new(bvh: impl Into<PathBuf>, out: impl Into<PathBuf>) -> Self {
        Self {
            bvh: bvh.into(),
            out: out.into(),
            seed: 0,
            limit: None,
            trajectory_noise: false,
            tensors: true,
            window: 120,
            stride: 30,
            stoop_max_deg: 0.0,
            stoop_min_deg: 0.0,
            split: SplitVersion::V1,
            samp: None,
            stature_range_m: None,
        }
    }

    /// Checks the option values (not the files).
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=90.0).contains(&self.stoop_max_deg) || !(0.0..=self.stoop_max_deg).contains(&self.stoop_min_deg) {
            return Err(DataError::InvalidOption {
                option: "stoop_min_deg/stoop_max_deg (--stoop-min-deg/--stoop-max-deg)",
                detail: format!("need 0 ≤ min ≤ max ≤ 90, got {} and {}", self.stoop_min_deg, self.stoop_max_deg),
            });
        }
        if let Some((lo, hi)) = self.stature_range_m {
            if !(lo.is_finite() && hi.is_finite() && 1.0 <= lo && lo <= hi && hi <= 2.5) {
                return Err(DataError::InvalidOption {
                    option: "stature_range_m (--stature-range)",
                    detail: format!("need 1.0 ≤ min ≤ max ≤ 2.5 m, got {lo} and {hi}"),
                });
            }
        }
        if self.tensors && self.window == 0 {
            return Err(DataError::InvalidOption {
                option: "window (--window)",
                detail: "must be at least 1 frame".into(),
            });
        }
        if self.tensors && self.stride == 0 {
            return Err(DataError::InvalidOption {
                option: "stride (--stride)",
                detail: "must be at least 1 frame".into(),
            });
        }
        Ok(())
    }
}

/// What [`build_dataset`] wrote.
#[derive(Debug, Clone)]
pub struct Summary {
    /// The head frame of the training skeleton (R_joint_head, xyzw), estimated on the
    /// reference walks ([`clips::reference_head_frame`]).
    pub head_frame_xyzw: [f32; 4],
    /// Every sequence's `hmd2.json`, in clip-name order.
    pub sequences: Vec<SequenceMeta>,
    /// Names of the training sequences.
    pub train: Vec<String>,
    /// Names of the validation sequences.
    pub val: Vec<String>,
    /// Names of the test sequences.
    pub test: Vec<String>,
    /// The split file written (`<out>/split.json`).
    pub split_path: PathBuf,
    /// One entry per split whose tensors were written (empty without tensors).
    pub tensors: Vec<TensorSummary>,
}

/// Builds the dataset described by `options` (see the crate docs): one sequence folder per
/// clip (built in parallel), `split.json`, and the tensors unless `options.tensors` is false.
///
/// `progress` gets a `sequences` stage (one step per clip), one `tensors/<split>` stage per
/// split, and the lines `hmd2 dataset` prints. Fails on the first clip (in name order) that
/// cannot be built, naming its file.
pub fn build_dataset(options: &DatasetOptions, progress: &mut dyn Progress) -> Result<Summary> {
    options.validate()?;
    let mut clips = find_clips(&options.bvh)?;
    if clips.is_empty() {
        return Err(DataError::NoClips { root: options.bvh.clone() });
    }
    let stoop_deg = (options.stoop_max_deg > 0.0).then_some((options.stoop_min_deg, options.stoop_max_deg));
    if let Some(n) = options.limit {
        // Spread a limited build over the styles instead of taking one content's clips.
        clips = clips::spread(clips, n);
    }
    let seq_dir = options.out.join("sequences");
    std::fs::create_dir_all(&seq_dir).map_err(DataError::io(&seq_dir))?;

    let head_frame = clips::reference_head_frame(&clips)?;
    let head_frame_xyzw = hmd2_core::rotation::quat_to_xyzw(head_frame);
    progress.info(&format!("head frame (R_joint_head, xyzw) from the reference walks: {head_frame_xyzw:?}"));

    let variation = sequence::BodyVariation { stoop_range_deg: stoop_deg, stature_range_m: options.stature_range_m };
    progress.begin("sequences", clips.len());
    let shared = Shared::new(progress);
    let results: Vec<Result<SequenceMeta>> = clips
        .par_iter()
        .map(|c| {
            let r =
                sequence::build_sequence(c, &seq_dir, head_frame, options.seed, options.trajectory_noise, variation);
            shared.advance();
            r
        })
        .collect();
    progress.finish();
    let mut sequences = results.into_iter().collect::<Result<Vec<_>>>()?;
    let mut split_of: BTreeMap<String, &'static str> =
        sequences.iter().map(|m| (m.name.clone(), options.split.split_of(&m.style))).collect();

    if let Some(root) = &options.samp {
        let mut samp_clips = samp::find_samp_clips(root)?;
        if let Some(n) = options.limit {
            samp_clips = samp::spread(samp_clips, n);
        }
        if samp_clips.is_empty() {
            return Err(DataError::NoClips { root: root.join("motion") });
        }
        let reference = clips::reference_clip(&clips)?;
        let mut target = clips::load_clip(&reference.path)?;
        target.skeleton.head_frame = head_frame;
        let ctx = samp::context(&samp_clips, &target)?;
        progress.begin("samp", samp_clips.len());
        let shared = Shared::new(progress);
        // SAMP bodies keep their own stature: scaling them would lift them off their props.
        let plain = sequence::BodyVariation { stoop_range_deg: None, stature_range_m: None };
        let results: Vec<Result<SequenceMeta>> = samp_clips
            .par_iter()
            .map(|c| {
                let r = samp::clip_motion(c, &ctx).and_then(|m| {
                    sequence::build_from_motion(m, &seq_dir, options.seed, options.trajectory_noise, plain)
                });
                shared.advance();
                r
            })
            .collect();
        progress.finish();
        for (c, r) in samp_clips.iter().zip(results) {
            let meta = r?;
            split_of.insert(meta.name.clone(), samp::split_of(&samp_clips, &c.name));
            sequences.push(meta);
        }
        sequences.sort_by(|a, b| a.name.cmp(&b.name));
    }
    let mut split: BTreeMap<&str, Vec<String>> = BTreeMap::new();
    for meta in &sequences {
        split.entry(split_of[&meta.name]).or_default().push(meta.name.clone());
    }
    let mut take = |name: &str| split.remove(name).unwrap_or_default();
    let (train, val, test) = (take("train"), take("val"), take("test"));
    let split_json = serde_json::json!({
        "rule": "hold out whole styles: val and test styles never appear in train; SAMP: whole clips, the 3rd (test) and 5th (val) of every 5 per prop category by name",
        "version": options.split.name(),
        "val_styles": options.split.val_styles(),
        "test_styles": TEST_STYLES,
        "train": train,
        "val": val,
        "test": test,
    });
    let split_path = options.out.join("split.json");
    write_split(&split_path, &split_json)?;
    progress.info(&format!(
        "wrote {} sequences ({} train, {} val, {} test) and {}",
        sequences.len(),
        train.len(),
        val.len(),
        test.len(),
        split_path.display()
    ));
    let tensors = if options.tensors {
        tensors::export(&options.out, &split_path, options.window, options.stride, progress)?
    } else {
        Vec::new()
    };
    Ok(Summary { head_frame_xyzw, sequences, train, val, test, split_path, tensors })
}

fn write_split(path: &Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(DataError::json(path))?;
    std::fs::write(path, text).map_err(DataError::io(path))
}
