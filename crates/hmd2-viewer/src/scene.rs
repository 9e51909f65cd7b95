//! What the 3D view shows at a frame: layers and settings, turned into the renderer's draw list
//! and frame parameters. The window and the headless mode both call [`build_scene`], so a
//! screenshot is exactly what the window draws.

use glam::Vec3;
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_voxel::{voxel_index, FrameCube, VoxelGrid, CUBE_HALF_EXTENT_M, GRID_DIM, TRUNCATION_M};

use crate::camera::OrbitCamera;
use crate::recording::{Body, Recording};
use crate::render::{DrawList, FrameParams};

/// Layer toggles of the 3D view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layers {
    /// The SLAM points.
    pub points: bool,
    /// The whole head trajectory.
    pub trajectory: bool,
    /// The head, its forward axis and the bright trail behind it.
    pub trail: bool,
    /// The shown (generated or loaded) body.
    pub body: bool,
    /// Every sample at once (the paper's diversity figure), not only the selected one.
    pub all_samples: bool,
    /// The recording's ground-truth body, when it has one.
    pub ground_truth: bool,
    /// The current frame's 10×10×10 voxel grid around the head (the model's environment input).
    pub voxels: bool,
    /// A 1 m grid at the floor height.
    pub floor_grid: bool,
}

impl Default for Layers {
    fn default() -> Self {
        Self {
            points: true,
            trajectory: true,
            trail: true,
            body: true,
            all_samples: false,
            ground_truth: true,
            voxels: false,
            floor_grid: true,
        }
    }
}

/// Everything besides the camera that decides the picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewSettings {
    /// What is drawn.
    pub layers: Layers,
    /// Point size (px).
    pub point_size_px: f32,
    /// Points are drawn when both uncertainties are below these (the confidence-filter slider).
    pub filter: ConfidenceFilter,
    /// Length of the bright trail behind the head (s).
    pub trail_s: f32,
    /// The selected sample.
    pub sample: usize,
    /// Radius of the joint spheres (m).
    pub joint_radius_m: f32,
}

impl Default for ViewSettings {
    fn default() -> Self {
        Self {
            layers: Layers::default(),
            point_size_px: 2.0,
            filter: ConfidenceFilter::default(),
            trail_s: 2.0,
            sample: 0,
            joint_radius_m: 0.03,
        }
    }
}

/// The 3D view's background, sRGB 0–1.
pub const BACKGROUND: [f32; 3] = [0.09, 0.10, 0.12];
const BODY: [u8; 4] = [255, 140, 40, 255];
const GROUND_TRUTH: [u8; 4] = [90, 220, 120, 255];
const TRAJECTORY: [u8; 4] = [120, 160, 255, 110];
const TRAIL: [u8; 4] = [255, 230, 90, 255];
const GRID: [u8; 4] = [120, 120, 130, 90];
const CUBE: [u8; 4] = [200, 200, 255, 160];
/// Colours of the other samples when all are shown.
const SAMPLES: [[u8; 4]; 6] = [
    [230, 90, 200, 200],
    [90, 200, 230, 200],
    [230, 220, 90, 200],
    [160, 120, 255, 200],
    [255, 110, 110, 200],
    [140, 230, 180, 200],
];

/// The draw list of frame `frame` (a 60 Hz index of the recording).
pub fn build_scene(
    rec: &Recording,
    bodies: &[Body],
    frame: usize,
    settings: &ViewSettings,
    voxel_grid: Option<&VoxelGrid>,
) -> DrawList {
    let mut draw = DrawList::default();
    let frame = frame.min(rec.frames().saturating_sub(1));
    let head = rec.T_world_head[frame];
    let time_s = rec.times_s[frame];
    let layers = &settings.layers;

    if layers.floor_grid {
        let (cx, cy) = (head.translation.x.round(), head.translation.y.round());
        let z = rec.floor_z;
        for i in -10..=10 {
            let o = i as f32;
            draw.line(Vec3::new(cx + o, cy - 10.0, z), Vec3::new(cx + o, cy + 10.0, z), GRID);
            draw.line(Vec3::new(cx - 10.0, cy + o, z), Vec3::new(cx + 10.0, cy + o, z), GRID);
        }
    }
    if layers.trajectory {
        let step = (rec.frames() / 20_000).max(1);
        let idx: Vec<usize> = (0..rec.frames()).step_by(step).collect();
        for w in idx.windows(2) {
            draw.line(rec.T_world_head[w[0]].translation, rec.T_world_head[w[1]].translation, TRAJECTORY);
        }
    }
    if layers.trail {
        let start = frame.saturating_sub((settings.trail_s as f64 * hmd2_core::ENGINE_FPS) as usize);
        for f in start..frame {
            draw.line(rec.T_world_head[f].translation, rec.T_world_head[f + 1].translation, TRAIL);
        }
        // The head and where it looks (+X of the head frame is forward).
        draw.sphere(head.translation, 0.05, TRAIL);
        draw.line(head.translation, head.translation + head.rotation * Vec3::X * 0.3, TRAIL);
    }
    if layers.ground_truth {
        if let Some(gt) = &rec.ground_truth {
            skeleton(&mut draw, gt, time_s, GROUND_TRUTH, settings.joint_radius_m);
        }
    }
    if layers.body && !bodies.is_empty() {
        let selected = settings.sample.min(bodies.len() - 1);
        if layers.all_samples {
            for (k, b) in bodies.iter().enumerate().filter(|(k, _)| *k != selected) {
                skeleton(&mut draw, b, time_s, SAMPLES[k % SAMPLES.len()], settings.joint_radius_m * 0.7);
            }
        }
        skeleton(&mut draw, &bodies[selected], time_s, BODY, settings.joint_radius_m);
    }
    if let (true, Some(grid)) = (layers.voxels, voxel_grid) {
        voxels(&mut draw, &FrameCube::from_T_world_head(&head), grid);
    }
    draw
}

/// Bones as lines and joints as spheres.
fn skeleton(draw: &mut DrawList, body: &Body, time_s: f64, color: [u8; 4], radius: f32) {
    let pose = body.pose(body.frame_at(time_s));
    for (j, joint) in body.motion.skeleton.joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            draw.line(pose[p], pose[j], color);
        }
        draw.sphere(pose[j], radius, color);
    }
}

/// The cube's edges and one sphere per voxel that has a point within the truncation distance,
/// larger and redder the closer the point.
fn voxels(draw: &mut DrawList, cube: &FrameCube, grid: &VoxelGrid) {
    let e = CUBE_HALF_EXTENT_M;
    let corner = |x: f32, y: f32, z: f32| cube.yaw_frame_to_world(Vec3::new(x * e, y * e, z * e));
    for a in [-1.0, 1.0] {
        for b in [-1.0, 1.0] {
            draw.line(corner(-1.0, a, b), corner(1.0, a, b), CUBE);
            draw.line(corner(a, -1.0, b), corner(a, 1.0, b), CUBE);
            draw.line(corner(a, b, -1.0), corner(a, b, 1.0), CUBE);
        }
    }
    for i in 0..GRID_DIM {
        for j in 0..GRID_DIM {
            for k in 0..GRID_DIM {
                let d = grid[voxel_index(i, j, k)];
                if d < TRUNCATION_M {
                    let closeness = 1.0 - d / TRUNCATION_M;
                    let color = [(80.0 + 175.0 * closeness) as u8, 120, (255.0 * (1.0 - closeness)) as u8, 255];
                    draw.sphere(cube.voxel_centre_world(i, j, k), 0.02 + 0.04 * closeness, color);
                }
            }
        }
    }
}

/// Camera and point settings for a view of `size` pixels.
pub fn frame_params(rec: &Recording, camera: &OrbitCamera, size: [u32; 2], settings: &ViewSettings) -> FrameParams {
    FrameParams {
        view: camera.view(),
        proj: camera.proj(size[0] as f32 / size[1].max(1) as f32),
        point_size_px: if settings.layers.points { settings.point_size_px } else { 0.0 },
        height_range: (rec.floor_z, rec.floor_z + 2.5),
        filter: settings.filter,
        background: BACKGROUND,
    }
}
