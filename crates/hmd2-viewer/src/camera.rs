//! The 3D view's camera: an orbit camera around a target (Z up, metres, radians) that can follow
//! the head.

use glam::{Mat4, Vec3};
use hmd2_core::Iso3;

/// Orbit camera: the eye sits `distance` from `target` in the direction (`yaw` about +Z from +X,
/// `pitch` up from the ground plane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    pub target: Vec3,
    pub yaw: f32,
    pub pitch: f32,
    pub distance: f32,
    /// Vertical field of view (rad).
    pub fov_y: f32,
}

/// How far below the head the camera looks when it frames or follows a body (about the pelvis).
pub const BODY_CENTRE_BELOW_HEAD_M: f32 = 0.7;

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
        }
    }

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
        self.pitch = (self.pitch + dy_px * 0.008).clamp(-1.5, 1.5);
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

    /// Follow-head mode: keeps the body centre under the head as the target.
    #[allow(non_snake_case)]
    pub fn follow(&mut self, T_world_head: &Iso3) {
        self.target = T_world_head.translation - Vec3::Z * BODY_CENTRE_BELOW_HEAD_M;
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
