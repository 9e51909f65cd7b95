//! Rigid transforms. `T_a_b` maps a point expressed in frame `b` to frame `a`:
//! `p_a = T_a_b · p_b = R_a_b · p_b + t_a_b`. Composition reads left to right:
//! `T_world_head = T_world_device · T_device_head`.

use glam::{Mat4, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// A rigid transform (rotation then translation), metres.
///
/// ```
/// # #![allow(non_snake_case)]
/// use hmd2_core::glam::{Quat, Vec3};
/// use hmd2_core::Iso3;
///
/// // A device 1.5 m up, turned 90° left; the head origin 10 cm ahead of it (device frame).
/// let T_world_device = Iso3::new(Quat::from_rotation_z(std::f32::consts::FRAC_PI_2), Vec3::new(1.0, 0.0, 1.5));
/// let T_device_head = Iso3::from_translation(Vec3::new(0.1, 0.0, 0.0));
/// let T_world_head = T_world_device * T_device_head; // composition reads left to right
/// assert!((T_world_head.translation - Vec3::new(1.0, 0.1, 1.5)).length() < 1e-6);
/// // `inverse` gives T_head_world: a world point there and back again.
/// let p_world = Vec3::new(0.3, -0.2, 1.0);
/// let p_head = T_world_head.inverse().transform_point(p_world);
/// assert!((T_world_head.transform_point(p_head) - p_world).length() < 1e-6);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Iso3 {
    /// `R_a_b` (unit quaternion).
    pub rotation: Quat,
    /// `t_a_b`: the origin of `b` in `a` (m).
    pub translation: Vec3,
}

impl Default for Iso3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Iso3 {
    /// The identity transform.
    pub const IDENTITY: Iso3 = Iso3 { rotation: Quat::IDENTITY, translation: Vec3::ZERO };

    /// From `R_a_b` and `t_a_b`.
    pub fn new(rotation: Quat, translation: Vec3) -> Self {
        Self { rotation, translation }
    }

    /// A pure rotation.
    pub fn from_rotation(rotation: Quat) -> Self {
        Self { rotation, translation: Vec3::ZERO }
    }

    /// A pure translation.
    pub fn from_translation(translation: Vec3) -> Self {
        Self { rotation: Quat::IDENTITY, translation }
    }

    /// `T_b_a` from `T_a_b`.
    pub fn inverse(&self) -> Self {
        let r = self.rotation.inverse();
        Self { rotation: r, translation: -(r * self.translation) }
    }

    /// `p_a = R · p_b + t`.
    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }

    /// `v_a = R · v_b` (directions: no translation).
    pub fn transform_vector(&self, v: Vec3) -> Vec3 {
        self.rotation * v
    }

    /// The 4 × 4 homogeneous matrix.
    pub fn to_mat4(&self) -> Mat4 {
        Mat4::from_rotation_translation(self.rotation, self.translation)
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.rotation.is_finite() && self.translation.is_finite()
    }
}

impl std::ops::Mul for Iso3 {
    type Output = Iso3;
    /// `T_a_c = T_a_b · T_b_c`.
    fn mul(self, rhs: Iso3) -> Iso3 {
        Iso3 {
            rotation: (self.rotation * rhs.rotation).normalize(),
            translation: self.rotation * rhs.translation + self.translation,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_and_invert() {
        let a = Iso3::new(Quat::from_rotation_z(0.5), Vec3::new(1.0, 2.0, 3.0));
        let b = Iso3::new(Quat::from_rotation_x(-0.3), Vec3::new(-0.5, 0.1, 0.0));
        let p = Vec3::new(0.3, -0.2, 0.9);
        let ab = a * b;
        assert!((ab.transform_point(p) - a.transform_point(b.transform_point(p))).length() < 1e-6);
        let id = ab * ab.inverse();
        assert!(id.translation.length() < 1e-6);
        assert!(crate::rotation::angle_between_rad(id.rotation, Quat::IDENTITY) < 1e-3);
    }
}
