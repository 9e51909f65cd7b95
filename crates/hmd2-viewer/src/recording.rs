//! The viewer's store: a loaded recording (head trajectory at 60 Hz, scene points, ground truth)
//! and the bodies shown over it (motion files or generated samples), as joint positions per
//! frame. Everything the UI and the renderer read comes from here.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use glam::Vec3;
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{Iso3, Motion, Sequence, ENGINE_FPS};

use crate::error::{Result, ViewerError};
use crate::render::PointVertex;

/// A body over time: the motion and its global joint positions (m, Z-up world).
#[derive(Debug, Clone)]
pub struct Body {
    /// What the UI calls it ("ground truth", "sample 0", a file name).
    pub label: String,
    /// The motion (skeleton, rotations, root path).
    pub motion: Motion,
    /// `frames × joints` global positions.
    pub positions: Vec<Vec3>,
}

impl Body {
    /// A body from a motion (its global positions computed once).
    pub fn new(label: impl Into<String>, motion: Motion) -> Self {
        let positions = motion.global_positions();
        Self { label: label.into(), motion, positions }
    }

    /// Frames of the motion (at its own rate).
    pub fn frames(&self) -> usize {
        self.motion.frames()
    }

    /// Joints of the skeleton.
    pub fn joints(&self) -> usize {
        self.motion.joints()
    }

    /// The body frame shown at `time_s` (nearest, clamped to the motion).
    pub fn frame_at(&self, time_s: f64) -> usize {
        ((time_s * self.motion.fps).round().max(0.0) as usize).min(self.frames().saturating_sub(1))
    }

    /// Joint positions of body frame `f`.
    pub fn pose(&self, f: usize) -> &[Vec3] {
        let j = self.joints();
        &self.positions[f * j..(f + 1) * j]
    }

    /// The floor under this body: 5th percentile of its lowest foot joint (m), as the evaluation
    /// takes it from the ground truth.
    pub fn floor_z(&self) -> Option<f32> {
        let feet = &self.motion.skeleton.groups.feet;
        if feet.is_empty() || self.frames() == 0 {
            return None;
        }
        let lowest: Vec<f32> =
            (0..self.frames()).map(|f| feet.iter().map(|&j| self.pose(f)[j].z).fold(f32::INFINITY, f32::min)).collect();
        Some(hmd2_core::metrics::percentile(&lowest, 5.0))
    }
}

/// A loaded recording.
#[allow(non_snake_case)]
pub struct Recording {
    /// Unique per loaded recording ([`Recording::new_id`]): the renderer uploads the points once per id.
    pub id: u64,
    /// The sequence's name (its folder name).
    pub name: String,
    /// The sequence folder.
    pub root: PathBuf,
    /// 60 Hz frame times (s from the first trajectory sample).
    pub times_s: Vec<f64>,
    /// The measured head at 60 Hz (`T_world_device · T_device_head`).
    pub T_world_head: Vec<Iso3>,
    /// Every raw point with its uncertainties (the filter runs on the GPU); shared with the
    /// window's paint callbacks without copying.
    pub points: Arc<Vec<PointVertex>>,
    /// The floor height (m): from the ground truth when there is one, else from the points.
    pub floor_z: f32,
    /// The ground-truth body, when the sequence has one.
    pub ground_truth: Option<Body>,
    /// The points the model sees (projectaria_tools' default filter), indexed for voxel grids.
    pub scene_index: Option<hmd2_voxel::SceneIndex>,
    /// Points that pass the default filter.
    pub filtered_points: Vec<Vec3>,
}

impl Recording {
    /// Loads a sequence folder (every layout `hmd2 infer` takes: Nymeria, bare Aria MPS, `hmd2
    /// dataset` output).
    #[allow(non_snake_case)]
    pub fn load(root: &Path) -> Result<Self> {
        let seq = Sequence::load(root)?;
        let (times_s, T_world_head) = seq.T_world_head_at(ENGINE_FPS)?;
        if T_world_head.is_empty() {
            return Err(ViewerError::Input { path: root.to_path_buf(), detail: "the trajectory has no frames".into() });
        }
        let (points, filtered_points) = match &seq.points {
            Some(pc) => (
                pc.positions
                    .iter()
                    .zip(pc.inv_dist_std.iter().zip(&pc.dist_std))
                    .map(|(p, (&i, &d))| PointVertex { position: p.to_array(), confidence: [i, d] })
                    .collect(),
                pc.filtered(ConfidenceFilter::default()),
            ),
            None => (Vec::new(), Vec::new()),
        };
        let scene_index =
            if filtered_points.is_empty() { None } else { Some(hmd2_voxel::SceneIndex::new(&filtered_points)?) };
        let ground_truth = seq.body.map(|m| Body::new("ground truth", m));
        let floor_z = ground_truth
            .as_ref()
            .and_then(Body::floor_z)
            .or_else(|| hmd2_core::contact::floor_from_points(&filtered_points, &T_world_head))
            .unwrap_or_else(|| T_world_head[0].translation.z - 1.6);
        Ok(Self {
            id: Self::new_id(),
            name: seq.name,
            root: root.to_path_buf(),
            times_s,
            T_world_head,
            points: Arc::new(points),
            floor_z,
            ground_truth,
            scene_index,
            filtered_points,
        })
    }

    /// A fresh [`Recording::id`] (for recordings built in code, e.g. benchmarks).
    pub fn new_id() -> u64 {
        static NEXT: AtomicU64 = AtomicU64::new(1);
        NEXT.fetch_add(1, Ordering::Relaxed)
    }

    /// 60 Hz frames.
    pub fn frames(&self) -> usize {
        self.T_world_head.len()
    }

    /// Time of the last frame (s from the first).
    pub fn duration_s(&self) -> f64 {
        self.times_s.last().copied().unwrap_or(0.0)
    }

    /// The environment feature the model sees at frame `f`: the 10³ voxel grid around the head
    /// (hmd2-voxel, the engine's own code), `None` without points.
    pub fn voxel_grid(&self, f: usize) -> Option<Box<hmd2_voxel::VoxelGrid>> {
        let index = self.scene_index.as_ref()?;
        index.voxelize_frame(self.T_world_head.get(f)?).ok()
    }
}

/// Loads the bodies of a motion file: `.glb`/`.gltf` (any glTF animation), `.bvh`/`.bvh.gz`
/// (cm, Y up, as `hmd2 infer` writes), or hmd2's `.npz` (all K samples). For a `.glb`/`.bvh` named
/// `X`, the siblings `X_sample1`, `X_sample2`, … that `hmd2 infer --samples K` writes come too.
pub fn load_motion_file(path: &Path) -> Result<Vec<Body>> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let read_one = |p: &Path| -> Result<Motion> {
        if name.ends_with(".glb") || name.ends_with(".gltf") {
            Ok(hmd2_core::io::gltf::read_glb(p)?)
        } else {
            Ok(hmd2_core::io::bvh::read_bvh_motion(p, &hmd2_core::io::bvh::BvhOptions::default())?)
        }
    };
    if name.ends_with(".npz") {
        let motions = hmd2_core::io::motion_npz::read_motions_npz(path)?;
        return Ok(motions.into_iter().enumerate().map(|(k, m)| Body::new(format!("sample {k}"), m)).collect());
    }
    if !(name.ends_with(".glb") || name.ends_with(".gltf") || name.ends_with(".bvh") || name.ends_with(".bvh.gz")) {
        return Err(ViewerError::Input {
            path: path.to_path_buf(),
            detail: "unknown motion format: expected .glb, .gltf, .bvh, .bvh.gz or .npz".into(),
        });
    }
    let mut bodies = vec![Body::new("sample 0", read_one(path)?)];
    let (stem, ext) = match name.strip_suffix(".gz") {
        Some(s) => (Path::new(s).file_stem(), "bvh.gz".to_string()),
        None => (path.file_stem(), path.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default()),
    };
    let stem = stem.map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    for k in 1.. {
        let sibling = path.with_file_name(format!("{stem}_sample{k}.{ext}"));
        if !sibling.is_file() {
            break;
        }
        bodies.push(Body::new(format!("sample {k}"), read_one(&sibling)?));
    }
    Ok(bodies)
}

/// Per-frame comparison of a shown body with the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameMetrics {
    /// Mean joint position error (cm) over the joints both skeletons name.
    pub mpjpe_cm: f32,
    /// Mean error of the hand joints (cm).
    pub hand_pe_cm: f32,
    /// Joints compared.
    pub joints: usize,
}

/// Compares `body`'s pose at `time_s` with the ground truth's, joint by joint name.
pub fn frame_metrics(body: &Body, gt: &Body, time_s: f64) -> Option<FrameMetrics> {
    let (p, g) = (body.pose(body.frame_at(time_s)), gt.pose(gt.frame_at(time_s)));
    let gt_skel = &gt.motion.skeleton;
    let mut errors = Vec::new();
    let mut hand = Vec::new();
    for (j, joint) in body.motion.skeleton.joints.iter().enumerate() {
        if let Some(k) = gt_skel.index_of(&joint.name) {
            let e = 100.0 * p[j].distance(g[k]);
            errors.push(e);
            if gt_skel.groups.hands.contains(&k) {
                hand.push(e);
            }
        }
    }
    if errors.is_empty() {
        return None;
    }
    let mean = |v: &[f32]| if v.is_empty() { f32::NAN } else { v.iter().sum::<f32>() / v.len() as f32 };
    Some(FrameMetrics { mpjpe_cm: mean(&errors), hand_pe_cm: mean(&hand), joints: errors.len() })
}

/// Which feet of `body` touch the floor at body frame `f`: within the evaluation's contact
/// thresholds ([`hmd2_core::metrics::FootContact`]: 5 cm above `floor_z`, slower than 0.2 m/s).
pub fn foot_contacts(body: &Body, f: usize, floor_z: f32) -> Vec<(String, bool)> {
    let contact = hmd2_core::metrics::FootContact::default();
    let fps = body.motion.fps as f32;
    let prev = f.saturating_sub(1);
    body.motion
        .skeleton
        .groups
        .feet
        .iter()
        .map(|&j| {
            let (p0, p1) = (body.pose(prev)[j], body.pose(f)[j]);
            let touching = p1.z - floor_z < contact.height_m && (p1 - p0).length() * fps < contact.speed_m_s;
            (body.motion.skeleton.joints[j].name.clone(), touching)
        })
        .collect()
}
