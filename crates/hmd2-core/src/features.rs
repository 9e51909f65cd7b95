//! Heading, window canonicalisation and head-motion features (docs/design.md §2.2, §2.3, §6.3).
//!
//! All poses here are `T_world_head` in the head convention (+X forward, +Y left, +Z up), world
//! gravity-aligned with +Z up, metres, seconds.
//!
//! **Heading.** The head's forward axis (+X) projected on the ground plane. When that projection
//! is shorter than [`HEADING_MIN_PROJECTION`] (looking almost straight up or down) the head's up
//! axis (+Z) is projected instead, signed so the heading stays continuous: looking down, the top
//! of the head points forward (`+up`); looking up, it points backward (`−up`).
//!
//! **Canonical frame of a window.** Translate so the first frame's head is at the origin (x, y
//! and z) and rotate about Z so its heading is +X: `T_canon_world = Rz(−yaw₀) · T(−p₀)`.
//! Vertical motion inside the window is kept.
//!
//! **Head features** ([`HEAD_FEATURE_DIM`] = 18 per frame, all in the canonical frame):
//! `[0..3]` head position (m), `[3..9]` head rotation in 6D, `[9..12]` linear velocity
//! `(p_t − p_{t−1}) · fps` (m/s), `[12..18]` frame-to-frame rotation `R_{t−1}ᵀ R_t` in 6D.
//! Frame 0 copies frame 1's velocities; a single-frame window has zero velocity and an identity
//! relative rotation. Version [`HEAD_FEATURES_VERSION`]; normalisation lives in model packages.

use glam::{Mat3, Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::rotation::{rot6d_from_mat3, rot6d_from_quat};
use crate::transform::Iso3;

/// Below this length of the projected forward axis the up axis gives the heading.
pub const HEADING_MIN_PROJECTION: f32 = 0.1;
/// Values per frame of [`head_features`].
pub const HEAD_FEATURE_DIM: usize = 18;
/// Bumped whenever the feature definition changes; model packages name the version they expect.
pub const HEAD_FEATURES_VERSION: u32 = 1;

/// The unit heading (on the ground plane) of a head rotation `R_world_head`.
///
/// ```
/// use hmd2_core::features::{heading, yaw};
/// use hmd2_core::glam::Quat;
///
/// // Turned 30° left and looking 20° down: pitch does not change the heading.
/// let turn = Quat::from_rotation_z(30f32.to_radians());
/// let r = turn * Quat::from_rotation_y(20f32.to_radians());
/// assert!((yaw(r) - 30f32.to_radians()).abs() < 1e-6);
/// // Looking straight down the forward axis has no ground projection; the top of the head
/// // points forward instead, so the heading stays the same.
/// let down = turn * Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
/// assert!((heading(down) - heading(r)).length() < 1e-5);
/// ```
pub fn heading(r_world_head: Quat) -> Vec2 {
    let forward = r_world_head * Vec3::X;
    let f = Vec2::new(forward.x, forward.y);
    if f.length() >= HEADING_MIN_PROJECTION {
        return f.normalize();
    }
    let up = r_world_head * Vec3::Z;
    let u = Vec2::new(up.x, up.y);
    let signed = if forward.z <= 0.0 { u } else { -u };
    // For a rotation, |f|² + |u|² ≥ 1 − f_z²… so u is long when f is short; guard anyway.
    signed.try_normalize().unwrap_or(Vec2::X)
}

/// The heading angle (radians, atan2(y, x), counter-clockwise from world +X).
pub fn yaw(r_world_head: Quat) -> f32 {
    let h = heading(r_world_head);
    h.y.atan2(h.x)
}

/// The yaw-only rotation `R_world_yaw` of a head rotation (rotation about Z by its heading).
pub fn yaw_rotation(r_world_head: Quat) -> Quat {
    Quat::from_rotation_z(yaw(r_world_head))
}

/// The canonical frame of a window: `T_canon_world` and its inverse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct CanonicalFrame {
    /// Heading angle of the first frame (radians).
    pub yaw: f32,
    /// Head position of the first frame in the world (m).
    pub origin: Vec3,
}

#[allow(non_snake_case)]
impl CanonicalFrame {
    /// The canonical frame defined by a window's first head pose.
    pub fn from_first_head(T_world_head0: &Iso3) -> Self {
        Self { yaw: yaw(T_world_head0.rotation), origin: T_world_head0.translation }
    }

    /// `T_canon_world = Rz(−yaw) · T(−origin)`.
    pub fn T_canon_world(&self) -> Iso3 {
        let r = Quat::from_rotation_z(-self.yaw);
        Iso3::new(r, -(r * self.origin))
    }

    /// `T_world_canon`, to bring outputs back to the world.
    pub fn T_world_canon(&self) -> Iso3 {
        Iso3::new(Quat::from_rotation_z(self.yaw), self.origin)
    }

    /// A world pose in the canonical frame: `T_canon_x = T_canon_world · T_world_x`.
    pub fn to_canonical(&self, T_world_x: &Iso3) -> Iso3 {
        self.T_canon_world() * *T_world_x
    }

    /// A canonical pose back in the world: `T_world_x = T_world_canon · T_canon_x`.
    pub fn to_world(&self, T_canon_x: &Iso3) -> Iso3 {
        self.T_world_canon() * *T_canon_x
    }
}

/// Head features of a window of head poses (`T_world_head`, one per frame at `fps`), written to
/// `out` (`poses.len() × 18`, row-major). Returns the window's canonical frame.
///
/// # Panics
/// Never on data; `out` is resized.
#[allow(non_snake_case)]
pub fn head_features_into(T_world_head: &[Iso3], fps: f32, out: &mut Vec<f32>) -> Option<CanonicalFrame> {
    out.clear();
    let first = T_world_head.first()?;
    let frame = CanonicalFrame::from_first_head(first);
    let T_cw = frame.T_canon_world();
    let canon: Vec<Iso3> = T_world_head.iter().map(|t| T_cw * *t).collect();
    let n = canon.len();
    out.resize(n * HEAD_FEATURE_DIM, 0.0);
    let identity6 = rot6d_from_mat3(Mat3::IDENTITY);
    for t in 0..n {
        let row = &mut out[t * HEAD_FEATURE_DIM..(t + 1) * HEAD_FEATURE_DIM];
        let c = &canon[t];
        row[0..3].copy_from_slice(&c.translation.to_array());
        row[3..9].copy_from_slice(&rot6d_from_quat(c.rotation));
        // Velocities of frame t from (t−1, t); frame 0 uses frame 1's.
        let (a, b) = match (t, n) {
            (_, 1) => (0, 0),
            (0, _) => (0, 1),
            _ => (t - 1, t),
        };
        if a == b {
            row[12..18].copy_from_slice(&identity6);
        } else {
            let v = (canon[b].translation - canon[a].translation) * fps;
            row[9..12].copy_from_slice(&v.to_array());
            let rel = Mat3::from_quat(canon[a].rotation).transpose() * Mat3::from_quat(canon[b].rotation);
            row[12..18].copy_from_slice(&rot6d_from_mat3(rel));
        }
    }
    Some(frame)
}

/// Allocating form of [`head_features_into`]; empty input gives an empty vector and `None`.
#[allow(non_snake_case)]
pub fn head_features(T_world_head: &[Iso3], fps: f32) -> (Vec<f32>, Option<CanonicalFrame>) {
    let mut out = Vec::new();
    let f = head_features_into(T_world_head, fps, &mut out);
    (out, f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    #[test]
    fn heading_of_level_head_is_forward() {
        let q = Quat::from_rotation_z(0.7);
        assert!((yaw(q) - 0.7).abs() < 1e-6);
    }

    #[test]
    fn pitch_and_roll_do_not_change_heading() {
        for pitch in [-1.2f32, -0.5, 0.0, 0.4, 1.3] {
            for roll in [-0.6f32, 0.0, 0.9] {
                let q = Quat::from_rotation_z(1.0) * Quat::from_rotation_y(pitch) * Quat::from_rotation_x(roll);
                assert!((yaw(q) - 1.0).abs() < 1e-4, "pitch {pitch} roll {roll}: {}", yaw(q));
            }
        }
    }

    #[test]
    fn looking_straight_down_or_up_keeps_heading() {
        // Pitch +90° about Y turns +X to −Z: looking down. The top of the head (+Z) → +X.
        let down = Quat::from_rotation_z(0.5) * Quat::from_rotation_y(FRAC_PI_2);
        assert!((yaw(down) - 0.5).abs() < 1e-5, "{}", yaw(down));
        let up = Quat::from_rotation_z(0.5) * Quat::from_rotation_y(-FRAC_PI_2);
        assert!((yaw(up) - 0.5).abs() < 1e-5, "{}", yaw(up));
        // Continuity across the switch-over at |f_xy| = 0.1.
        let a = (0.1f32).acos();
        for d in [-1e-3f32, 1e-3] {
            let q = Quat::from_rotation_z(0.5) * Quat::from_rotation_y(a + d);
            assert!((yaw(q) - 0.5).abs() < 1e-4);
        }
    }

    #[test]
    fn features_worked_example() {
        // Head at (5, 1, 1.7) facing +Y (yaw 90°), moving 1 cm/frame along its heading and up 0.5 cm.
        let fps = 60.0;
        let poses: Vec<Iso3> = (0..3)
            .map(|t| {
                let t = t as f32;
                Iso3::new(Quat::from_rotation_z(FRAC_PI_2), Vec3::new(5.0, 1.0 + 0.01 * t, 1.7 + 0.005 * t))
            })
            .collect();
        let (f, frame) = head_features(&poses, fps);
        let frame = frame.unwrap();
        assert!((frame.yaw - FRAC_PI_2).abs() < 1e-6);
        assert_eq!(f.len(), 3 * HEAD_FEATURE_DIM);
        let row = |t: usize| &f[t * 18..(t + 1) * 18];
        // Canonical: forward is +X, so frame 2 is at (0.02, 0, 0.01).
        assert!((row(2)[0] - 0.02).abs() < 1e-5 && row(2)[1].abs() < 1e-5 && (row(2)[2] - 0.01).abs() < 1e-5);
        // Rotation is identity in the canonical frame.
        for (a, b) in row(1)[3..9].iter().zip([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]) {
            assert!((a - b).abs() < 1e-5);
        }
        // Velocity 0.6 m/s forward, 0.3 m/s up; frame 0 copies frame 1.
        for t in 0..3 {
            assert!((row(t)[9] - 0.6).abs() < 1e-3 && (row(t)[11] - 0.3).abs() < 1e-3, "{:?}", row(t));
        }
        // No rotation between frames.
        for (a, b) in row(2)[12..18].iter().zip([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]) {
            assert!((a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn canonical_frame_round_trip() {
        let h0 = Iso3::new(Quat::from_rotation_z(-2.0) * Quat::from_rotation_x(0.3), Vec3::new(1.0, -4.0, 1.6));
        let cf = CanonicalFrame::from_first_head(&h0);
        let c = cf.to_canonical(&h0);
        assert!(c.translation.length() < 1e-5);
        assert!(yaw(c.rotation).abs() < 1e-5);
        let back = cf.to_world(&c);
        assert!((back.translation - h0.translation).length() < 1e-5);
        assert!(crate::rotation::angle_between_rad(back.rotation, h0.rotation) < 1e-3);
    }
}
