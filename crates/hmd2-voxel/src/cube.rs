//! The per-frame cube and the f32 recipe every path evaluates.
//!
//! **Yaw extraction.** The cube's x̂ is [`hmd2_core::features::heading`] of the head rotation: the
//! head's forward axis (+X) projected on the ground plane and normalised. When that projection is
//! shorter than 0.1 (looking almost straight down or up) the head's up axis (+Z) is projected
//! instead — looking down, the top of the head points forward; looking up, backward — so the
//! heading is continuous and deterministic for every rotation (see hmd2-core's tests). Only that
//! unit vector `(cos yaw, sin yaw)` enters the computation: pitch and roll cannot change the grid.
//!
//! **The recipe** (f32, in the scene frame: world minus [`crate::SceneIndex::origin`]):
//! ```text
//! c        = (p_head − (0, 0, 1)) − origin                 (two f32 subtractions, on the CPU)
//! d        = p − c                                         (per point)
//! u        = fma(cos, d.x, sin·d.y)                        (yaw-frame x)
//! w        = fma(cos, d.y, −(sin·d.x))                     (yaw-frame y)
//! inside   = |u| ≤ 1 ∧ |w| ≤ 1 ∧ |d.z| ≤ 1
//! d²(i,j,k) = fma(ex, ex, fma(ey, ey, ez·ez)),  e = (u − o_i, w − o_j, d.z − o_k)
//! value    = min(√(min over inside points of d²), 0.1)
//! ```

use glam::{Vec2, Vec3};
use hmd2_core::Iso3;

use crate::{CUBE_DROP_M, CUBE_HALF_EXTENT_M, TRUNCATION_M};

/// Yaw-frame offsets of the voxel centres along each axis: `(n + ½)·0.2 − 1` (m), as the nearest
/// f32 to each decimal. The GPU receives this exact table.
pub const VOXEL_OFFSETS_M: [f32; 10] = [-0.9, -0.7, -0.5, -0.3, -0.1, 0.1, 0.3, 0.5, 0.7, 0.9];

/// One frame's cube in the world: where it is and which way it faces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameCube {
    /// Cube centre in the world, `p_head − (0, 0, 1 m)`.
    pub centre_world: Vec3,
    /// Unit heading on the ground plane, `(cos yaw, sin yaw)`: the cube's x̂ in the world.
    pub heading: Vec2,
}

impl FrameCube {
    /// The cube of a head pose (docs/design.md §6), using hmd2-core's heading definition.
    ///
    /// ```
    /// use hmd2_core::Iso3;
    /// use hmd2_voxel::glam::{Quat, Vec3};
    /// use hmd2_voxel::FrameCube;
    ///
    /// // A head at 1.6 m turned 90° left (yaw) and looking 0.5 rad down (pitch).
    /// let r = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2) * Quat::from_rotation_y(0.5);
    /// let cube = FrameCube::from_T_world_head(&Iso3::new(r, Vec3::new(2.0, 3.0, 1.6)));
    /// assert!((cube.centre_world - Vec3::new(2.0, 3.0, 0.6)).length() < 1e-6); // 1 m below
    /// assert!((cube.yaw() - std::f32::consts::FRAC_PI_2).abs() < 1e-6); // pitch ignored
    /// // The voxel in front of the head (i = 9) lies along world +Y.
    /// let front = cube.voxel_centre_world(9, 5, 5);
    /// assert!((front - Vec3::new(1.9, 3.9, 0.7)).length() < 1e-5, "{front}");
    /// ```
    pub fn from_T_world_head(T_world_head: &Iso3) -> Self {
        Self {
            centre_world: T_world_head.translation - Vec3::new(0.0, 0.0, CUBE_DROP_M),
            heading: hmd2_core::features::heading(T_world_head.rotation),
        }
    }

    /// The yaw angle (radians, counter-clockwise from world +X).
    pub fn yaw(&self) -> f32 {
        self.heading.y.atan2(self.heading.x)
    }

    /// World position of voxel `(i, j, k)`'s centre: `c + R_yaw · (o_i, o_j, o_k)`.
    pub fn voxel_centre_world(&self, i: usize, j: usize, k: usize) -> Vec3 {
        let (c, s) = (self.heading.x, self.heading.y);
        let (ox, oy, oz) = (VOXEL_OFFSETS_M[i], VOXEL_OFFSETS_M[j], VOXEL_OFFSETS_M[k]);
        self.centre_world + Vec3::new(c * ox - s * oy, s * ox + c * oy, oz)
    }

    /// World position of a point given in the cube's yaw frame (m): the inverse of
    /// [`FrameCube::to_yaw_frame`] (the viewer draws the cube's edges with it).
    pub fn yaw_frame_to_world(&self, p_yaw: Vec3) -> Vec3 {
        let (c, s) = (self.heading.x, self.heading.y);
        self.centre_world + Vec3::new(c * p_yaw.x - s * p_yaw.y, s * p_yaw.x + c * p_yaw.y, p_yaw.z)
    }

    /// Yaw-frame coordinates of a world point (m); inside the cube when each is in [−1, 1].
    pub fn to_yaw_frame(&self, p_world: Vec3) -> Vec3 {
        let d = p_world - self.centre_world;
        let (c, s) = (self.heading.x, self.heading.y);
        Vec3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z)
    }

    /// The cube relative to a scene origin, as every path consumes it.
    pub(crate) fn relative_to(&self, origin: Vec3) -> RelCube {
        let c = self.centre_world - origin;
        RelCube { centre: [c.x, c.y, c.z], cos: self.heading.x, sin: self.heading.y }
    }
}

/// A cube in the scene frame (centre relative to the scene origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RelCube {
    pub centre: [f32; 3],
    pub cos: f32,
    pub sin: f32,
}

/// Yaw-frame coordinates `(u, w, z)` of a scene-frame point, and whether it is inside the cube.
#[inline(always)]
pub(crate) fn yaw_coords(cube: &RelCube, p: &[f32; 4]) -> ([f32; 3], bool) {
    let dx = p[0] - cube.centre[0];
    let dy = p[1] - cube.centre[1];
    let dz = p[2] - cube.centre[2];
    let u = cube.cos.mul_add(dx, cube.sin * dy);
    let w = cube.cos.mul_add(dy, -(cube.sin * dx));
    let inside = u.abs() <= CUBE_HALF_EXTENT_M && w.abs() <= CUBE_HALF_EXTENT_M && dz.abs() <= CUBE_HALF_EXTENT_M;
    ([u, w, dz], inside)
}

/// Squared distance from yaw-frame coordinates to the centre of voxel `(i, j, k)`.
#[inline(always)]
pub(crate) fn dist2_to_voxel(q: &[f32; 3], i: usize, j: usize, k: usize) -> f32 {
    let ex = q[0] - VOXEL_OFFSETS_M[i];
    let ey = q[1] - VOXEL_OFFSETS_M[j];
    let ez = q[2] - VOXEL_OFFSETS_M[k];
    ex.mul_add(ex, ey.mul_add(ey, ez * ez))
}

/// The final value of a voxel from its smallest squared distance (∞ when none).
#[inline(always)]
pub(crate) fn finish(best_d2: f32) -> f32 {
    best_d2.sqrt().min(TRUNCATION_M)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    #[test]
    fn offsets_are_the_voxel_centres() {
        for (n, o) in VOXEL_OFFSETS_M.iter().enumerate() {
            let exact = (n as f64 + 0.5) * 0.2 - 1.0;
            assert!((*o as f64 - exact).abs() < 1e-7, "{n}: {o}");
        }
    }

    #[test]
    fn cube_is_one_metre_below_the_head_and_follows_yaw_only() {
        let base = Quat::from_rotation_z(0.8);
        let a = FrameCube::from_T_world_head(&Iso3::new(base, Vec3::new(1.0, 2.0, 1.7)));
        assert!((a.centre_world - Vec3::new(1.0, 2.0, 0.7)).length() < 1e-6);
        assert!((a.yaw() - 0.8).abs() < 1e-6);
        for (pitch, roll) in [(0.6f32, 0.0f32), (-0.9, 0.4), (0.0, -1.2), (1.4, 0.7)] {
            let q = base * Quat::from_rotation_y(pitch) * Quat::from_rotation_x(roll);
            let b = FrameCube::from_T_world_head(&Iso3::new(q, Vec3::new(1.0, 2.0, 1.7)));
            assert!((b.heading - a.heading).length() < 1e-5, "pitch {pitch} roll {roll}");
        }
    }

    #[test]
    fn voxel_centres_span_the_cube() {
        let cube = FrameCube { centre_world: Vec3::new(0.5, -1.0, 0.2), heading: Vec2::new(0.0, 1.0) };
        // Yaw 90°: yaw-frame x is world +Y, yaw-frame y is world −X.
        let v = cube.voxel_centre_world(9, 0, 4);
        assert!((v - Vec3::new(0.5 + 0.9, -1.0 + 0.9, 0.1)).length() < 1e-6, "{v}");
        let q = cube.to_yaw_frame(v);
        assert!((q - Vec3::new(0.9, -0.9, -0.1)).length() < 1e-6, "{q}");
    }
}
