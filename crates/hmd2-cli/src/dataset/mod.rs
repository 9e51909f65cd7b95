//! `hmd2 dataset`: HMD-like training sequences from real mocap (DESIGN.md §4).
//!
//! For every BVH clip (with its label JSON) it writes a sequence folder in the on-disk layout of
//! real data, so the engine reads it with the same code as a Nymeria recording:
//!
//! ```text
//! <out>/sequences/<clip>/recording_head/mps/slam/closed_loop_trajectory.csv   60 Hz, T_world_device
//! <out>/sequences/<clip>/recording_head/mps/slam/semidense_points.csv.gz      synthetic SLAM points
//! <out>/sequences/<clip>/body/body.bvh                                        ground truth, same world
//! <out>/sequences/<clip>/hmd2.json                                            calibration, labels, seed, scene
//! <out>/split.json                                                            train/val/test by style
//! <out>/tensors/{train,val,test}/…                                            see `tensors`
//! ```
//!
//! Per clip: the motion (30 fps, metres, Z up) is put in a world frame with a random yaw and
//! offset (the first head position lands uniformly in [−1, 1]³ m, as an Aria world starts near
//! the first pose, so the floor height is only known from the points); the head pose is the
//! head joint's `G_head · head_frame`; the device pose is `T_world_head · T_device_head⁻¹` with
//! hmd2-core's default calibration (the one the engine assumes on real Aria data); the points
//! come from [`scene`]. With `--trajectory-noise`, SLAM-like errors are added to the device
//! trajectory: a position random walk (drift, 2 mm/√s), 0.5 mm white jitter and 0.05° rotation
//! jitter. Every random draw comes from `ChaCha8(seed ⊕ hash(clip name))`, so a clip's sequence
//! does not depend on which other clips are built.

pub mod scene;
pub mod stoop;
pub mod tensors;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use hmd2_core::glam::{Quat, Vec2, Vec3};
use hmd2_core::io::aria::{self, PointCloud, Trajectory};
use hmd2_core::{Iso3, Motion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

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
    /// [`--stoop-min-deg`, this] (degrees), pelvis and legs untouched ([`stoop`]). The scene,
    /// world frame and noise are drawn as without it, so a stooped build pairs clip by clip with
    /// a plain one of the same seed. 0 = no stoop.
    #[arg(long, default_value_t = 0.0)]
    stoop_max_deg: f32,
    #[arg(long, default_value_t = 0.0)]
    stoop_min_deg: f32,
    /// Which styles are held out (docs/dataset.md): `v1` (the shipped models' split) or `v2`
    /// (validation also holds dataset-2 `exhausted`, a low-posture style; the test is v1's).
    #[arg(long, value_enum, default_value_t = SplitVersion::V1)]
    split: SplitVersion,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SplitVersion {
    V1,
    V2,
}

impl SplitVersion {
    pub fn val_styles(self) -> &'static [&'static str] {
        match self {
            SplitVersion::V1 => &VAL_STYLES,
            SplitVersion::V2 => &VAL_STYLES_V2,
        }
    }

    /// The split of a clip of `style`.
    pub fn split_of(self, style: &str) -> &'static str {
        if TEST_STYLES.contains(&style) {
            "test"
        } else if self.val_styles().contains(&style) {
            "val"
        } else {
            "train"
        }
    }
}

/// A clip found on disk with its labels.
#[derive(Debug, Clone)]
pub struct Clip {
    pub name: String,
    pub path: PathBuf,
    pub content: String,
    pub style: String,
}

/// The per-sequence `hmd2.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct SequenceMeta {
    pub name: String,
    pub source: String,
    pub content: String,
    pub style: String,
    pub seed: u64,
    pub skeleton: String,
    /// `T_device_head` used to place the device on the head (rotation xyzw, translation m).
    pub T_device_head: IsoJson,
    /// `T_world_clip`: the random rigid transform from the mocap frame to this world.
    pub T_world_clip: IsoJson,
    /// The skeleton's `head_frame` (R_joint_head, xyzw).
    pub head_frame_xyzw: [f32; 4],
    /// Floor height in the world frame (m).
    pub floor_z_world: f32,
    pub trajectory_noise: bool,
    /// Trunk flexion applied to the clip (degrees, `--stoop-max-deg`); 0 for a plain clip.
    #[serde(default)]
    pub stoop_deg: f32,
    pub frames_60hz: usize,
    pub scene: serde_json::Value,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct IsoJson {
    pub xyzw: [f32; 4],
    pub translation: [f32; 3],
}

impl From<Iso3> for IsoJson {
    fn from(t: Iso3) -> Self {
        Self { xyzw: hmd2_core::rotation::quat_to_xyzw(t.rotation), translation: t.translation.to_array() }
    }
}

impl From<IsoJson> for Iso3 {
    fn from(t: IsoJson) -> Self {
        let [x, y, z, w] = t.xyzw;
        Iso3::new(Quat::from_xyzw(x, y, z, w).normalize(), Vec3::from_array(t.translation))
    }
}

/// The style hold-out (DESIGN.md §4: the test split measures generalisation to unseen styles).
pub const VAL_STYLES: [&str; 3] = ["dataset-2_youthful", "dataset-1_childish", "dataset-1_happy"];
/// Split v2's validation styles: v1's plus dataset-2 `exhausted`, so that validation holds a
/// low-posture style as the test does (docs/results/README.md, "What would unblock it").
pub const VAL_STYLES_V2: [&str; 4] =
    ["dataset-2_youthful", "dataset-2_exhausted", "dataset-1_childish", "dataset-1_happy"];
pub const TEST_STYLES: [&str; 3] = ["dataset-2_elderly", "dataset-1_old", "dataset-1_tired"];

pub fn run(args: &DatasetArgs) -> anyhow::Result<()> {
    let mut clips = find_clips(&args.bvh)?;
    if clips.is_empty() {
        bail!("{}: no *.bvh or *.bvh.gz clips found", args.bvh.display());
    }
    if !(0.0..=90.0).contains(&args.stoop_max_deg) || !(0.0..=args.stoop_max_deg).contains(&args.stoop_min_deg) {
        bail!(
            "--stoop-min-deg/--stoop-max-deg: need 0 ≤ min ≤ max ≤ 90, got {} and {}",
            args.stoop_min_deg,
            args.stoop_max_deg
        );
    }
    let stoop_deg = (args.stoop_max_deg > 0.0).then_some((args.stoop_min_deg, args.stoop_max_deg));
    if let Some(n) = args.limit {
        // Spread a limited build over the styles instead of taking one content's clips.
        clips = spread(clips, n);
    }
    let seq_dir = args.out.join("sequences");
    std::fs::create_dir_all(&seq_dir).with_context(|| format!("creating {}", seq_dir.display()))?;

    let head_frame = reference_head_frame(&clips)?;
    println!(
        "head frame (R_joint_head, xyzw) from the reference walks: {:?}",
        hmd2_core::rotation::quat_to_xyzw(head_frame)
    );

    let bar = indicatif::ProgressBar::new(clips.len() as u64);
    let results: Vec<anyhow::Result<SequenceMeta>> = {
        use rayon::prelude::*;
        clips
            .par_iter()
            .map(|c| {
                let r = build_sequence(c, &seq_dir, head_frame, args.seed, args.trajectory_noise, stoop_deg)
                    .with_context(|| format!("clip {}", c.path.display()));
                bar.inc(1);
                r
            })
            .collect()
    };
    bar.finish_and_clear();
    let mut split: BTreeMap<&str, Vec<String>> = BTreeMap::new();
    for r in results {
        let meta = r?;
        split.entry(args.split.split_of(&meta.style)).or_default().push(meta.name);
    }
    let split_json = serde_json::json!({
        "rule": "hold out whole styles: val and test styles never appear in train",
        "version": format!("{:?}", args.split).to_lowercase(),
        "val_styles": args.split.val_styles(),
        "test_styles": TEST_STYLES,
        "train": split.get("train").cloned().unwrap_or_default(),
        "val": split.get("val").cloned().unwrap_or_default(),
        "test": split.get("test").cloned().unwrap_or_default(),
    });
    let split_path = args.out.join("split.json");
    std::fs::write(&split_path, serde_json::to_string_pretty(&split_json)?)?;
    println!(
        "wrote {} sequences ({} train, {} val, {} test) and {}",
        clips.len(),
        split.get("train").map_or(0, Vec::len),
        split.get("val").map_or(0, Vec::len),
        split.get("test").map_or(0, Vec::len),
        split_path.display()
    );
    if !args.no_tensors {
        tensors::export(&args.out, &split_path, args.window, args.stride)?;
    }
    Ok(())
}

/// Takes `n` clips round-robin over styles (sorted), so a small build still has every split.
fn spread(clips: Vec<Clip>, n: usize) -> Vec<Clip> {
    let mut by_style: BTreeMap<String, Vec<Clip>> = BTreeMap::new();
    for c in clips {
        by_style.entry(c.style.clone()).or_default().push(c);
    }
    let mut out = Vec::new();
    let mut round = 0;
    while out.len() < n {
        let before = out.len();
        for v in by_style.values() {
            if out.len() < n {
                if let Some(c) = v.get(round) {
                    out.push(c.clone());
                }
            }
        }
        if out.len() == before {
            break;
        }
        round += 1;
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

fn read_labels(path: &Path) -> anyhow::Result<Vec<String>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(text.lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect())
}

/// Finds `*.bvh[.gz]` clips under `root` with their labels (`<clip>.json` + `../cfg/*_label.txt`).
pub fn find_clips(root: &Path) -> anyhow::Result<Vec<Clip>> {
    let mut stack = vec![root.to_path_buf()];
    let mut clips = Vec::new();
    let mut label_cache: BTreeMap<PathBuf, (Vec<String>, Vec<String>)> = BTreeMap::new();
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).with_context(|| format!("listing {}", dir.display()))?;
        for e in entries {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let file = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let Some(name) = file.strip_suffix(".bvh.gz").or_else(|| file.strip_suffix(".bvh")) else { continue };
            let label_path = dir.join(format!("{name}.json"));
            let (content, style) = if label_path.is_file() {
                let cfg = dir.parent().map(|d| d.join("cfg")).unwrap_or_default();
                if !label_cache.contains_key(&cfg) {
                    let c = read_labels(&cfg.join("content_label.txt")).unwrap_or_default();
                    let s = read_labels(&cfg.join("style_label.txt")).unwrap_or_default();
                    label_cache.insert(cfg.clone(), (c, s));
                }
                let (cl, sl) = &label_cache[&cfg];
                let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&label_path)?)
                    .with_context(|| format!("parsing {}", label_path.display()))?;
                let idx = |k: &str, list: &[String]| -> anyhow::Result<String> {
                    let i = v
                        .get(k)
                        .and_then(|x| x.as_u64())
                        .with_context(|| format!("{}: no `{k}`", label_path.display()))?;
                    list.get(i as usize)
                        .cloned()
                        .with_context(|| format!("{}: `{k}` {i} is not in the cfg label list", label_path.display()))
                };
                (idx("content", cl)?, idx("style", sl)?)
            } else {
                ("unknown".into(), "unknown".into())
            };
            clips.push(Clip { name: name.to_string(), path: p, content, style });
        }
    }
    clips.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(clips)
}

/// Reads a clip as a motion whose root is the body's pelvis (a never-rotating placeholder root
/// such as Bandai-Namco's `joint_Root` is dropped: [`Motion::drop_static_root`]).
fn load_clip(path: &Path) -> anyhow::Result<Motion> {
    let m = hmd2_core::io::bvh::read_bvh_motion(path, &hmd2_core::io::bvh::BvhOptions::default())?;
    Ok(m.drop_static_root()?.unwrap_or(m))
}

/// The head frame of the training skeleton, estimated on the reference clips (content `walk`,
/// style `normal`; any clips if none): the sign-aligned mean of the per-clip estimates.
fn reference_head_frame(clips: &[Clip]) -> anyhow::Result<Quat> {
    let mut refs: Vec<&Clip> =
        clips.iter().filter(|c| c.content.ends_with("_walk") && c.style.ends_with("_normal")).collect();
    if refs.is_empty() {
        refs = clips.iter().take(8).collect();
    }
    let mut sum = hmd2_core::glam::Vec4::ZERO;
    let mut first: Option<Quat> = None;
    for c in refs {
        let m = load_clip(&c.path)?;
        let mut q = m.estimate_head_frame()?;
        if q.dot(*first.get_or_insert(q)) < 0.0 {
            q = -q;
        }
        sum += hmd2_core::glam::Vec4::from(q);
    }
    Ok(Quat::from_vec4(sum.normalize()))
}

fn hash_name(name: &str) -> u64 {
    // FNV-1a: stable across platforms and Rust versions (unlike DefaultHasher).
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// The floor height of a motion (m): the 5th percentile over frames of the lowest foot joint.
pub fn floor_height(m: &Motion) -> f32 {
    let j = m.joints();
    let feet = &m.skeleton.groups.feet;
    let pos = m.global_positions();
    let lows: Vec<f32> = pos
        .chunks(j)
        .map(|f| feet.iter().map(|&k| f[k].z).fold(f32::INFINITY, f32::min))
        .filter(|z| z.is_finite())
        .collect();
    hmd2_core::metrics::percentile(&lows, 5.0)
}

#[allow(non_snake_case)]
fn build_sequence(
    clip: &Clip,
    seq_dir: &Path,
    head_frame: Quat,
    seed: u64,
    noise: bool,
    stoop_range_deg: Option<(f32, f32)>,
) -> anyhow::Result<SequenceMeta> {
    let clip_seed = seed ^ hash_name(&clip.name);
    let mut rng = ChaCha8Rng::seed_from_u64(clip_seed);
    let mut motion = load_clip(&clip.path)?;
    motion.skeleton.head_frame = head_frame;
    let floor_clip = floor_height(&motion);
    // Its own stream, so that every other draw matches the plain build of the same seed.
    let stoop_deg = match stoop_range_deg {
        Some((lo, hi)) => {
            let deg = ChaCha8Rng::seed_from_u64(clip_seed ^ 0x5700_9000).gen_range(lo..=hi);
            stoop::stoop(&mut motion, deg.to_radians(), stoop::NECK_RETURN)?;
            deg
        }
        None => 0.0,
    };

    // World frame: random yaw; the first head position lands in [−1, 1]³.
    let T_clip_head0 = motion.T_world_head().first().copied().context("clip has no frames")?;
    let yaw = rng.gen_range(-std::f32::consts::PI..std::f32::consts::PI);
    let r = Quat::from_rotation_z(yaw);
    let target = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
    let T_world_clip = Iso3::new(r, target - r * T_clip_head0.translation);
    let world_motion = motion.transformed(&T_world_clip);
    let floor_world = floor_clip + T_world_clip.translation.z;

    // The 60 Hz head and device trajectories.
    let (rots, roots) = hmd2_core::resample::resample_motion(
        &world_motion.local_rotations,
        &world_motion.root_translations,
        world_motion.joints(),
        world_motion.fps,
        hmd2_core::ENGINE_FPS,
    )?;
    let m60 =
        Motion::new(world_motion.skeleton.clone(), world_motion.offsets.clone(), hmd2_core::ENGINE_FPS, rots, roots)?;
    let T_world_head = m60.T_world_head();
    let T_device_head = hmd2_core::calibration::default_T_device_head();
    let T_head_device = T_device_head.inverse();
    let mut T_world_device: Vec<Iso3> = T_world_head.iter().map(|t| *t * T_head_device).collect();
    if noise {
        add_slam_noise(&mut rng, &mut T_world_device);
    }
    let n = T_world_device.len();
    let trajectory = Trajectory {
        timestamps_us: (0..n).map(|i| (i as f64 * 1e6 / hmd2_core::ENGINE_FPS).round() as i64).collect(),
        T_world_device,
        quality_score: vec![1.0; n],
        gravity_world: None,
    };

    // Points around the path, in the clip frame (floor at the true foot level), then to the world.
    let j = motion.joints();
    let pelvis = motion.skeleton.groups.pelvis;
    let pos_clip = motion.global_positions();
    let path_xy: Vec<Vec2> = pos_clip.chunks(j).map(|f| f[pelvis].truncate()).collect();
    let heads_clip: Vec<Vec3> = motion.T_world_head().iter().map(|t| t.translation).collect();
    let (pts, desc) = scene::synthesize(&mut rng, &path_xy, &heads_clip, floor_clip);
    let cloud = PointCloud {
        positions: pts.positions.iter().map(|p| T_world_clip.transform_point(*p)).collect(),
        inv_dist_std: pts.inv_dist_std,
        dist_std: pts.dist_std,
    };

    let dir = seq_dir.join(&clip.name);
    let slam = dir.join("recording_head").join("mps").join("slam");
    std::fs::create_dir_all(&slam)?;
    std::fs::create_dir_all(dir.join("body"))?;
    aria::write_trajectory(&slam.join("closed_loop_trajectory.csv"), &trajectory)?;
    aria::write_points(&slam.join("semidense_points.csv.gz"), &cloud)?;
    hmd2_core::io::bvh::write_bvh(
        &dir.join("body").join("body.bvh"),
        &world_motion,
        &hmd2_core::io::bvh::BvhWriteOptions::default(),
    )?;
    let meta = SequenceMeta {
        name: clip.name.clone(),
        source: clip.path.display().to_string(),
        content: clip.content.clone(),
        style: clip.style.clone(),
        seed: clip_seed,
        skeleton: motion.skeleton.name.clone(),
        T_device_head: T_device_head.into(),
        T_world_clip: T_world_clip.into(),
        head_frame_xyzw: hmd2_core::rotation::quat_to_xyzw(head_frame),
        floor_z_world: floor_world,
        trajectory_noise: noise,
        stoop_deg,
        frames_60hz: n,
        scene: serde_json::to_value(&desc)?,
    };
    std::fs::write(dir.join("hmd2.json"), serde_json::to_string_pretty(&meta)?)?;
    Ok(meta)
}

#[allow(non_snake_case)]
fn add_slam_noise(rng: &mut ChaCha8Rng, T_world_device: &mut [Iso3]) {
    let dt = 1.0 / hmd2_core::ENGINE_FPS as f32;
    let drift = Normal::new(0.0f32, 0.002 * dt.sqrt()).ok();
    let jitter = Normal::new(0.0f32, 0.0005).ok();
    let rot = Normal::new(0.0f32, 0.05f32.to_radians()).ok();
    let (Some(drift), Some(jitter), Some(rot)) = (drift, jitter, rot) else { return };
    let mut walk = Vec3::ZERO;
    for t in T_world_device.iter_mut() {
        walk += Vec3::new(drift.sample(rng), drift.sample(rng), drift.sample(rng));
        let j = Vec3::new(jitter.sample(rng), jitter.sample(rng), jitter.sample(rng));
        t.translation += walk + j;
        let axis_angle = Vec3::new(rot.sample(rng), rot.sample(rng), rot.sample(rng));
        t.rotation = (Quat::from_scaled_axis(axis_angle) * t.rotation).normalize();
    }
}

#[cfg(test)]
mod split_tests {
    use super::*;

    #[test]
    fn v2_moves_exhausted_to_validation_and_keeps_the_test() {
        assert_eq!(SplitVersion::V1.split_of("dataset-2_exhausted"), "train");
        assert_eq!(SplitVersion::V2.split_of("dataset-2_exhausted"), "val");
        for v in [SplitVersion::V1, SplitVersion::V2] {
            assert_eq!(v.split_of("dataset-2_youthful"), "val");
            assert_eq!(v.split_of("dataset-2_normal"), "train");
            for t in TEST_STYLES {
                assert_eq!(v.split_of(t), "test");
            }
        }
    }
}
