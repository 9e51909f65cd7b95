//! The 3D view's camera: an orbit camera around a target (Z up, metres, radians) that can follow
//! the head, and the presets that place it ([`CameraPreset`]: orbit, side, front, top).

use glam::{Mat4, Vec3};
use hmd2_core::Iso3;

/// Orbit camera: the eye sits `distance` from `target` in the direction (`yaw` about +Z from +X,
/// `pitch` up from the ground plane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    /// The point looked at (world, m).
    pub target: Vec3,
    /// Direction from the target to the eye, about +Z from +X (rad).
    pub yaw: f32,
    /// Elevation of the eye above the target's horizontal plane (rad).
    pub pitch: f32,
    /// Eye–target distance (m).
    pub distance: f32,
    /// Vertical field of view (rad).
    pub fov_y: f32,
    /// The target's height that follow-head mode keeps: `None` follows the body centre
    /// ([`BODY_CENTRE_BELOW_HEAD_M`] under the head), `Some(z)` keeps the target at world height
    /// `z` (the side view's eye height above the floor) and follows the head horizontally.
    pub follow_height: Option<f32>,
}

/// How far below the head the camera looks when it frames or follows a body (about the pelvis).
pub const BODY_CENTRE_BELOW_HEAD_M: f32 = 0.7;

/// The side view's eye height above the floor (m): low, so that the feet stand out against the
/// floor line and foot–floor contact (or floating, or sinking) can be seen.
pub const SIDE_EYE_ABOVE_FLOOR_M: f32 = 0.4;

/// Where a preset puts the camera; each frames the body under the head at the current frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum CameraPreset {
    /// From the front-left of where the head faces, 15° from above, 3.6 m ([`OrbitCamera::framing`]).
    #[default]
    Orbit,
    /// From the body's right, horizontal (perpendicular to the head's heading), the eye
    /// [`SIDE_EYE_ABOVE_FLOOR_M`] above the floor, 3.5 m away: the body walks to the right.
    Side,
    /// From in front of the body (where the head faces), looking back at it, nearly level.
    Front,
    /// From above, the head's forward pointing up on screen.
    Top,
}

impl CameraPreset {
    /// Every preset, in the order of the keys 1–4.
    pub const ALL: [CameraPreset; 4] = [Self::Orbit, Self::Side, Self::Front, Self::Top];

    /// The name shown on its button and taken by `--camera`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Orbit => "orbit",
            Self::Side => "side",
            Self::Front => "front",
            Self::Top => "top",
        }
    }

    /// The camera of this preset for the head pose `T_world_head` over a floor at height
    /// `floor_z` (m).
    #[allow(non_snake_case)]
    pub fn camera(self, T_world_head: &Iso3, floor_z: f32) -> OrbitCamera {
        let heading = hmd2_core::features::yaw(T_world_head.rotation);
        let framing = OrbitCamera::framing(T_world_head);
        match self {
            Self::Orbit => framing,
            Self::Side => {
                let z = floor_z + SIDE_EYE_ABOVE_FLOOR_M;
                OrbitCamera {
                    target: T_world_head.translation.truncate().extend(z),
                    yaw: heading - std::f32::consts::FRAC_PI_2,
                    pitch: 0.0,
                    distance: 3.5,
                    follow_height: Some(z),
                    ..framing
                }
            }
            Self::Front => OrbitCamera { yaw: heading, pitch: 0.1, distance: 3.6, ..framing },
            Self::Top => {
                OrbitCamera { yaw: heading + std::f32::consts::PI, pitch: TOP_PITCH, distance: 4.5, ..framing }
            }
        }
    }
}

/// The top view's pitch: as steep as orbiting allows (straight down would leave "up on screen"
/// undefined for a Z-up look-at).
const TOP_PITCH: f32 = 1.5;

impl std::fmt::Display for CameraPreset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl OrbitCamera {
    /// Frames the body under a head pose: looks at its centre from 3.6 m, from the front-left of
    /// where the head faces, 15° from above.
    #[allow(non_snake_case)]
    pub fn framing(T_world_head: &Iso3) -> Self {
        let heading = hmd2_core::features::yaw(T_world_head.rotation);
        Self {
            target: T_world_head.translation - Vec3::Z * BODY_CENTRE_BELOW_HEAD_M,
            yaw: heading + 0.6,
            pitch: 0.26,
            distance: 3.6,
            fov_y: 50f32.to_radians(),
            follow_height: None,
        }
    }

    /// The eye's position (world, m).
    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + self.distance * Vec3::new(cp * cy, cp * sy, sp)
    }

    /// World → view, right-handed (the camera looks down its −Z).
    pub fn view(&self) -> Mat4 {
        Mat4::look_at_rh(self.eye(), self.target, Vec3::Z)
    }

    /// View → clip with wgpu's [0, 1] depth.
    pub fn proj(&self, aspect: f32) -> Mat4 {
        Mat4::perspective_rh(self.fov_y, aspect.max(1e-3), 0.05, 1000.0)
    }

    /// Turns the camera by a mouse drag (pixels).
    pub fn orbit(&mut self, dx_px: f32, dy_px: f32) {
        self.yaw -= dx_px * 0.008;
        self.pitch = (self.pitch + dy_px * 0.008).clamp(-TOP_PITCH, TOP_PITCH);
    }

    /// Moves the target in the view plane by a drag (pixels) in a view `height_px` tall.
    pub fn pan(&mut self, dx_px: f32, dy_px: f32, height_px: f32) {
        let metres_per_px = 2.0 * self.distance * (self.fov_y * 0.5).tan() / height_px.max(1.0);
        let forward = (self.target - self.eye()).normalize_or_zero();
        let right = forward.cross(Vec3::Z).normalize_or_zero();
        let up = right.cross(forward);
        self.target += (-dx_px * right + dy_px * up) * metres_per_px;
    }

    /// Zooms by a scroll amount (positive: closer).
    pub fn zoom(&mut self, scroll: f32) {
        self.distance = (self.distance * (-scroll * 0.002).exp()).clamp(0.2, 500.0);
    }

    /// Follow-head mode: keeps the target under the head, at the body centre or at
    /// [`Self::follow_height`].
    #[allow(non_snake_case)]
    pub fn follow(&mut self, T_world_head: &Iso3) {
        self.target = match self.follow_height {
            None => T_world_head.translation - Vec3::Z * BODY_CENTRE_BELOW_HEAD_M,
            Some(z) => T_world_head.translation.truncate().extend(z),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_centre_and_the_eye_is_at_distance() {
        let mut cam = OrbitCamera::framing(&Iso3::from_translation(Vec3::new(1.0, 2.0, 1.7)));
        cam.orbit(37.0, -12.0);
        let clip = cam.proj(1.5) * cam.view() * cam.target.extend(1.0);
        assert!(clip.x.abs() / clip.w < 1e-5 && clip.y.abs() / clip.w < 1e-5, "{clip}");
        assert!((cam.eye().distance(cam.target) - cam.distance).abs() < 1e-4);
        // World up stays up on screen: a point above the target projects above the centre.
        let above = cam.proj(1.5) * cam.view() * (cam.target + Vec3::Z * 0.5).extend(1.0);
        assert!(above.y / above.w > 0.0);
    }

    /// A head 1.6 m above a floor at z = 0.1, facing 30° left of +X, slightly pitched down.
    fn head() -> Iso3 {
        let rotation = glam::Quat::from_rotation_z(30f32.to_radians()) * glam::Quat::from_rotation_y(0.2);
        // The head's forward in hmd2's head frame is what features::heading reads; rotate its
        // axes so that this pose's heading is exactly 30°.
        let heading = hmd2_core::features::yaw(rotation);
        let fix = glam::Quat::from_rotation_z(30f32.to_radians() - heading);
        Iso3 { rotation: fix * rotation, translation: Vec3::new(2.0, -1.0, 1.7) }
    }

    /// Normalised device coordinates of a world point.
    fn ndc(cam: &OrbitCamera, p: Vec3) -> Vec3 {
        let c = cam.proj(16.0 / 9.0) * cam.view() * p.extend(1.0);
        c.truncate() / c.w
    }

    #[test]
    fn the_side_view_is_level_low_and_perpendicular_to_the_heading() {
        let (pose, floor) = (head(), 0.1);
        let heading = hmd2_core::features::yaw(pose.rotation);
        assert!((heading - 30f32.to_radians()).abs() < 1e-5, "{heading}");
        let forward = Vec3::new(heading.cos(), heading.sin(), 0.0);
        let cam = CameraPreset::Side.camera(&pose, floor);
        let dir = (cam.target - cam.eye()).normalize();
        assert!(dir.z.abs() < 1e-6, "not horizontal: {dir}");
        assert!(dir.dot(forward).abs() < 1e-6, "not perpendicular to the heading: {dir}");
        assert!((cam.eye().z - (floor + SIDE_EYE_ABOVE_FLOOR_M)).abs() < 1e-6, "eye at {}", cam.eye());
        // The body walks to the right on screen, and both the head and the floor under it are
        // in view, the floor below the image centre.
        let under_head = pose.translation.truncate().extend(floor);
        assert!(ndc(&cam, under_head + forward).x > ndc(&cam, under_head).x);
        for p in [pose.translation, under_head] {
            let q = ndc(&cam, p);
            assert!(q.x.abs() < 1.0 && q.y.abs() < 1.0 && (0.0..1.0).contains(&q.z), "{p} → {q}");
        }
        assert!(ndc(&cam, under_head).y < 0.0);
        // Follow-head keeps the eye height and follows the head horizontally.
        let mut moved = cam;
        moved.follow(&Iso3 { translation: pose.translation + Vec3::new(1.0, 2.0, -0.3), ..pose });
        assert!((moved.eye().z - cam.eye().z).abs() < 1e-6);
        assert!((moved.target - cam.target - Vec3::new(1.0, 2.0, 0.0)).length() < 1e-5);
    }

    #[test]
    fn front_and_top_look_at_the_body_from_the_front_and_from_above() {
        let pose = head();
        let heading = hmd2_core::features::yaw(pose.rotation);
        let forward = Vec3::new(heading.cos(), heading.sin(), 0.0);
        let front = CameraPreset::Front.camera(&pose, 0.0);
        assert!((front.eye() - front.target).normalize().dot(forward) > 0.99);
        let top = CameraPreset::Top.camera(&pose, 0.0);
        let down = (top.target - top.eye()).normalize();
        assert!(down.z < -0.99, "{down}");
        // The head's forward points up on the screen.
        let centre = ndc(&top, top.target);
        let ahead = ndc(&top, top.target + 0.5 * forward);
        assert!(ahead.y - centre.y > 0.0 && (ahead.x - centre.x).abs() < 1e-3, "{centre} → {ahead}");
        // Orbit is the framing the window starts with; all presets look at the body under the head.
        assert_eq!(CameraPreset::Orbit.camera(&pose, 0.0), OrbitCamera::framing(&pose));
        for p in CameraPreset::ALL {
            let cam = p.camera(&pose, 0.0);
            let q = ndc(&cam, pose.translation - Vec3::Z * 0.8);
            assert!(q.x.abs() < 0.5 && q.y.abs() < 0.9, "{p}: {q}");
        }
    }

    #[test]
    fn pan_moves_the_target_in_the_view_plane_and_zoom_keeps_it() {
        let mut cam = OrbitCamera::framing(&Iso3::IDENTITY);
        let (t0, fwd) = (cam.target, (cam.target - cam.eye()).normalize());
        cam.pan(100.0, 0.0, 500.0);
        assert!((cam.target - t0).dot(fwd).abs() < 1e-5);
        assert!(cam.target.distance(t0) > 0.1);
        let t1 = cam.target;
        cam.zoom(120.0);
        assert_eq!(cam.target, t1);
        assert!(cam.distance < 3.6);
    }
}
