//! One clip → one Aria-layout sequence folder (see the crate docs for the world frame, the
//! device pose, the noise and the seeding).

use std::path::{Path, PathBuf};

use hmd2_core::glam::{Quat, Vec2, Vec3};
use hmd2_core::io::aria::{self, PointCloud, Trajectory};
use hmd2_core::{Iso3, Motion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::clips::{load_clip, Clip};
use crate::error::{DataError, Result};
use crate::{scene, stoop};

/// The per-sequence `hmd2.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct SequenceMeta {
    /// The sequence's (and clip's) name.
    pub name: String,
    /// The BVH file it was built from.
    pub source: String,
    /// Content (activity) label.
    pub content: String,
    /// Style label.
    pub style: String,
    /// The clip's seed: the build seed ⊕ FNV-1a(clip name).
    pub seed: u64,
    /// The skeleton's name.
    pub skeleton: String,
    /// `T_device_head` used to place the device on the head (rotation xyzw, translation m).
    pub T_device_head: IsoJson,
    /// `T_world_clip`: the random rigid transform from the mocap frame to this world.
    pub T_world_clip: IsoJson,
    /// The skeleton's `head_frame` (R_joint_head, xyzw).
    pub head_frame_xyzw: [f32; 4],
    /// Floor height in the world frame (m).
    pub floor_z_world: f32,
    /// Whether SLAM-like drift and jitter were added to the device trajectory.
    pub trajectory_noise: bool,
    /// Trunk flexion applied to the clip (degrees, `--stoop-max-deg`); 0 for a plain clip.
    #[serde(default)]
    pub stoop_deg: f32,
    /// The body's stature after `--stature-range` (m, [`hmd2_core::Skeleton::stature_m`]);
    /// absent when the subject's own was kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stature_m: Option<f32>,
    /// Frames of the 60 Hz trajectory.
    pub frames_60hz: usize,
    /// What the scene generator drew ([`scene::SceneDescription`]).
    pub scene: serde_json::Value,
}

/// A rigid transform as written in `hmd2.json`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct IsoJson {
    /// Rotation quaternion (x, y, z, w).
    pub xyzw: [f32; 4],
    /// Translation (m).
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

/// FNV-1a of a clip name: stable across platforms and Rust versions (unlike `DefaultHasher`).
pub(crate) fn hash_name(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// The floor height of a motion (m, its world frame): the 5th percentile over frames of the
/// lowest foot joint. hmd2-eval measures floor penetration against this same definition.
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

/// A clip ready to become a sequence: its motion on the training skeleton, in the clip's own
/// frame, with what the scene needs to know about it.
pub(crate) struct ClipMotion {
    /// The sequence's name.
    pub name: String,
    /// The file it came from.
    pub source: PathBuf,
    /// Content and style labels.
    pub content: String,
    /// See `content`.
    pub style: String,
    /// The motion (training skeleton, clip frame, any rate).
    pub motion: Motion,
    /// The floor height in the clip frame (m).
    pub floor_clip: f32,
    /// Surfaces of real props in the clip frame (m), seen by the synthetic SLAM like the rest.
    pub props: Vec<Vec3>,
    /// What to add to `hmd2.json`'s `scene` (SAMP: category, seat height, action segments).
    pub scene_extra: Option<serde_json::Value>,
}

/// Per-clip variations of the body.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct BodyVariation {
    /// Trunk flexion range (degrees), `None` for none.
    pub stoop_range_deg: Option<(f32, f32)>,
    /// Stature range (m), `None` to keep the subject's.
    pub stature_range_m: Option<(f32, f32)>,
}

/// Builds one Bandai-style clip's sequence folder `seq_dir/<clip name>` and writes its `hmd2.json`.
pub(crate) fn build_sequence(
    clip: &Clip,
    seq_dir: &Path,
    head_frame: Quat,
    seed: u64,
    noise: bool,
    variation: BodyVariation,
) -> Result<SequenceMeta> {
    let mut motion = load_clip(&clip.path)?;
    motion.skeleton.head_frame = head_frame;
    let floor_clip = floor_height(&motion);
    let clip_motion = ClipMotion {
        name: clip.name.clone(),
        source: clip.path.clone(),
        content: clip.content.clone(),
        style: clip.style.clone(),
        motion,
        floor_clip,
        props: Vec::new(),
        scene_extra: None,
    };
    build_from_motion(clip_motion, seq_dir, seed, noise, variation)
}

/// Scales a body to a stature drawn from `range_m` with per-segment jitter, keeping the feet on
/// the floor: every bone of the legs, of the arms and of the trunk is scaled by its group's
/// factor `s · (1 + ε)`, ε ~ N(0, 3 %) clamped to ±6 % per group, then all by the factor that
/// gives the drawn stature exactly ([`hmd2_core::Skeleton::stature_m`]); the root path is scaled
/// by the legs' factor about the first frame's position (horizontally) and the floor
/// (vertically), so strides and the pelvis height follow the legs. Returns the stature.
fn vary_stature(
    rng: &mut ChaCha8Rng,
    motion: &mut Motion,
    floor_z: f32,
    range_m: (f32, f32),
    path: &Path,
) -> Result<f32> {
    let core = DataError::core;
    let skel = motion.skeleton.clone();
    let before = skel.stature_m(&motion.offsets).map_err(core(path))?;
    let target = rng.gen_range(range_m.0..=range_m.1);
    let jitter = Normal::new(0.0f32, 0.03)
        .map_err(|e| DataError::InvalidOption { option: "stature jitter", detail: e.to_string() })?;
    let mut draw = || 1.0 + jitter.sample(rng).clamp(-0.06, 0.06);
    let (legs, arms, trunk) = (draw(), draw(), draw());
    let hands = &skel.groups.hands;
    let in_arm = |j: usize| {
        hands.iter().any(|&h| skel.is_descendant(h, j) || skel.is_descendant(j, h))
            && !skel.is_descendant(skel.head(), j)
    };
    let group = |j: usize| {
        if skel.groups.lower.contains(&j) {
            legs
        } else if in_arm(j) {
            arms
        } else {
            trunk
        }
    };
    let mut offsets: Vec<Vec3> = motion.offsets.iter().enumerate().map(|(j, o)| *o * group(j)).collect();
    let fix = target / skel.stature_m(&offsets).map_err(core(path))?;
    for o in offsets.iter_mut().skip(1) {
        *o *= fix;
    }
    let leg_scale = legs * fix;
    let first = motion.root_translations.first().copied().unwrap_or(Vec3::ZERO);
    let root_offset = motion.offsets[0];
    for t in motion.root_translations.iter_mut() {
        let p = *t + root_offset;
        let xy = (p - first - root_offset).truncate() * leg_scale + (first + root_offset).truncate();
        let z = floor_z + (p.z - floor_z) * leg_scale;
        *t = xy.extend(z) - root_offset;
    }
    motion.offsets = offsets;
    let after = skel.stature_m(&motion.offsets).map_err(core(path))?;
    debug_assert!((after - target).abs() < 1e-3 * target.max(1.0), "{before} → {after} ≠ {target}");
    Ok(after)
}

/// Builds one sequence folder from a clip's motion (see the crate docs for the world frame, the
/// device pose, the noise and the seeding).
#[allow(non_snake_case)]
pub(crate) fn build_from_motion(
    clip: ClipMotion,
    seq_dir: &Path,
    seed: u64,
    noise: bool,
    variation: BodyVariation,
) -> Result<SequenceMeta> {
    let clip_seed = seed ^ hash_name(&clip.name);
    let mut rng = ChaCha8Rng::seed_from_u64(clip_seed);
    let mut motion = clip.motion;
    let head_frame = motion.skeleton.head_frame;
    let floor_clip = clip.floor_clip;
    // Their own streams, so that every other draw matches the plain build of the same seed.
    let stoop_deg = match variation.stoop_range_deg {
        Some((lo, hi)) => {
            let deg = ChaCha8Rng::seed_from_u64(clip_seed ^ 0x5700_9000).gen_range(lo..=hi);
            stoop::stoop(&mut motion, deg.to_radians(), stoop::NECK_RETURN)?;
            deg
        }
        None => 0.0,
    };
    let stature_m = match variation.stature_range_m {
        Some(range) => {
            let mut r = ChaCha8Rng::seed_from_u64(clip_seed ^ 0x57A7_0000);
            Some(vary_stature(&mut r, &mut motion, floor_clip, range, &clip.source)?)
        }
        None => None,
    };

    // World frame: random yaw; the first head position lands in [−1, 1]³.
    let T_clip_head0 = motion
        .T_world_head()
        .first()
        .copied()
        .ok_or_else(|| DataError::Content { path: clip.source.clone(), detail: "clip has no frames".into() })?;
    let yaw = rng.gen_range(-std::f32::consts::PI..std::f32::consts::PI);
    let r = Quat::from_rotation_z(yaw);
    let target = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
    let T_world_clip = Iso3::new(r, target - r * T_clip_head0.translation);
    let world_motion = motion.transformed(&T_world_clip);
    let floor_world = floor_clip + T_world_clip.translation.z;

    // The 60 Hz head and device trajectories.
    let core = DataError::core;
    let (rots, roots) = hmd2_core::resample::resample_motion(
        &world_motion.local_rotations,
        &world_motion.root_translations,
        world_motion.joints(),
        world_motion.fps,
        hmd2_core::ENGINE_FPS,
    )
    .map_err(core(&clip.source))?;
    let m60 =
        Motion::new(world_motion.skeleton.clone(), world_motion.offsets.clone(), hmd2_core::ENGINE_FPS, rots, roots)
            .map_err(core(&clip.source))?;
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
    let mut path_xy: Vec<Vec2> = pos_clip.chunks(j).map(|f| f[pelvis].truncate()).collect();
    // A prop is part of the room: the room grows around it and no furniture box lands on it.
    path_xy.extend(clip.props.iter().step_by(16).map(|p| p.truncate()));
    let heads_clip: Vec<Vec3> = motion.T_world_head().iter().map(|t| t.translation).collect();
    let (pts, desc) = scene::synthesize(&mut rng, &path_xy, &heads_clip, floor_clip, &clip.props);
    let cloud = PointCloud {
        positions: pts.positions.iter().map(|p| T_world_clip.transform_point(*p)).collect(),
        inv_dist_std: pts.inv_dist_std,
        dist_std: pts.dist_std,
    };

    let dir = seq_dir.join(&clip.name);
    let slam = dir.join("recording_head").join("mps").join("slam");
    let body_dir = dir.join("body");
    std::fs::create_dir_all(&slam).map_err(DataError::io(&slam))?;
    std::fs::create_dir_all(&body_dir).map_err(DataError::io(&body_dir))?;
    let file = slam.join("closed_loop_trajectory.csv");
    aria::write_trajectory(&file, &trajectory).map_err(core(&file))?;
    let file = slam.join("semidense_points.csv.gz");
    aria::write_points(&file, &cloud).map_err(core(&file))?;
    let file = body_dir.join("body.bvh");
    hmd2_core::io::bvh::write_bvh(&file, &world_motion, &hmd2_core::io::bvh::BvhWriteOptions::default())
        .map_err(core(&file))?;
    let meta_path = dir.join("hmd2.json");
    let mut scene_json = serde_json::to_value(&desc).map_err(DataError::json(&meta_path))?;
    if let (Some(extra), Some(obj)) = (clip.scene_extra, scene_json.as_object_mut()) {
        if let Some(extra) = extra.as_object() {
            for (k, v) in extra {
                // Heights in the clip frame become world heights.
                let v = match (k.as_str(), v.as_f64()) {
                    ("seat_height_m", Some(h)) => serde_json::json!(h as f32 + T_world_clip.translation.z),
                    _ => v.clone(),
                };
                obj.insert(k.clone(), v);
            }
        }
    }
    let meta = SequenceMeta {
        name: clip.name.clone(),
        source: clip.source.display().to_string(),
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
        stature_m,
        frames_60hz: n,
        scene: scene_json,
    };
    let text = serde_json::to_string_pretty(&meta).map_err(DataError::json(&meta_path))?;
    std::fs::write(&meta_path, text).map_err(DataError::io(&meta_path))?;
    Ok(meta)
}

/// SLAM-like errors on a device trajectory: a position random walk (2 mm/√s), 0.5 mm white
/// jitter and 0.05° rotation jitter.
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
mod tests {
    use super::*;

    #[test]
    fn clip_hash_is_fnv1a() {
        // FNV-1a 64 of "" and "a" (reference values of the algorithm).
        assert_eq!(hash_name(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(hash_name("a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn a_varied_stature_is_the_drawn_one_and_the_feet_stay_on_the_floor() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bandai-namco/dataset-2");
        if !root.is_dir() {
            return;
        }
        let clips = crate::clips::find_clips(&root).unwrap();
        let clip = crate::clips::reference_clip(&clips).unwrap();
        let motion = load_clip(&clip.path).unwrap();
        let floor = floor_height(&motion);
        let before = motion.skeleton.stature_m(&motion.offsets).unwrap();
        for (seed, range) in [(1u64, (1.45f32, 1.50f32)), (2, (1.95, 2.0))] {
            let mut m = motion.clone();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let s = vary_stature(&mut rng, &mut m, floor, range, &clip.path).unwrap();
            assert!((range.0 - 1e-3..=range.1 + 1e-3).contains(&s), "{s} for {range:?} (was {before})");
            assert!((m.skeleton.stature_m(&m.offsets).unwrap() - s).abs() < 1e-4);
            // The feet keep their floor: the lowest foot joint's 5th percentile moves < 1 cm.
            assert!((floor_height(&m) - floor).abs() < 0.01, "{} vs {floor}", floor_height(&m));
        }
    }

    #[test]
    fn iso_json_round_trips() {
        let t = Iso3::new(Quat::from_rotation_z(0.3), Vec3::new(1.0, -2.0, 0.5));
        let back: Iso3 = IsoJson::from(t).into();
        assert!(back.rotation.angle_between(t.rotation) < 1e-6);
        assert_eq!(back.translation, t.translation);
    }
}
