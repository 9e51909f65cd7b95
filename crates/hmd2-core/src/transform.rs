//! Rigid transforms. `T_a_b` maps a point expressed in frame `b` to frame `a`:
//! `p_a = T_a_b · p_b = R_a_b · p_b + t_a_b`. Composition reads left to right:
//! `T_world_head = T_world_device · T_device_head`.

use glam::{Mat4, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// A rigid transform (rotation then translation), metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Iso3 {
    pub rotation: Quat,
    pub translation: Vec3,
}

impl Default for Iso3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Iso3 {
    pub const IDENTITY: Iso3 = Iso3 { rotation: Quat::IDENTITY, translation: Vec3::ZERO };

    pub fn new(rotation: Quat, translation: Vec3) -> Self {
        Self { rotation, translation }
    }

    pub fn from_rotation(rotation: Quat) -> Self {
        Self { rotation, translation: Vec3::ZERO }
    }

    pub fn from_translation(translation: Vec3) -> Self {
        Self { rotation: Quat::IDENTITY, translation }
    }

    /// `T_b_a` from `T_a_b`.
    pub fn inverse(&self) -> Self {
        let r = self.rotation.inverse();
        Self { rotation: r, translation: -(r * self.translation) }
    }

    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }

    pub fn transform_vector(&self, v: Vec3) -> Vec3 {
        self.rotation * v
    }

    pub fn to_mat4(&self) -> Mat4 {
        Mat4::from_rotation_translation(self.rotation, self.translation)
    }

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
