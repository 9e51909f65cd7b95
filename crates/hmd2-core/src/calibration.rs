//! The device→head calibration `T_device_head` (DESIGN.md §3.1).
//!
//! Aria's `T_world_device` is the pose of a camera-like device frame, not of the head. The head
//! frame is the Xsens convention (+X forward, +Y left, +Z up) at the head joint (the top of the
//! neck, as in the Xsens and Bandai-Namco skeletons). Measured on the real MPS sample
//! (`aria-mps-sample`, see `default_rotation_is_level_on_the_aria_sample` in the tests):
//! head +X ≈ device +Z, head +Y ≈ device +Y, head +Z ≈ device −X.
//!
//! The translation puts the head joint 0.10 m below and 0.08 m behind the glasses (device
//! origin), expressed in the device frame. It is a nominal adult value: the paper uses the
//! dataset's per-subject calibration; pass your own where you have one. The synthetic
//! dataset generator puts the device on the head with **this same** transform, so models trained
//! here run on real Aria trajectories unchanged.

use glam::{Mat3, Quat, Vec3};

use crate::transform::Iso3;

/// `R_device_head`: columns are the head axes expressed in the device frame.
pub fn default_rotation_device_head() -> Quat {
    let head_x = Vec3::Z;
    let head_y = Vec3::Y;
    let head_z = Vec3::NEG_X;
    Quat::from_mat3(&Mat3::from_cols(head_x, head_y, head_z)).normalize()
}

/// Head joint position in the device frame (m): 0.10 m down (head −Z = device +X) and 0.08 m
/// back (head −X = device −Z).
pub const DEFAULT_HEAD_IN_DEVICE_M: Vec3 = Vec3::new(0.10, 0.0, -0.08);

/// The default `T_device_head`.
#[allow(non_snake_case)]
pub fn default_T_device_head() -> Iso3 {
    Iso3::new(default_rotation_device_head(), DEFAULT_HEAD_IN_DEVICE_M)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_map_as_documented() {
        let r = default_rotation_device_head();
        assert!((r * Vec3::X - Vec3::Z).length() < 1e-6);
        assert!((r * Vec3::Y - Vec3::Y).length() < 1e-6);
        assert!((r * Vec3::Z - Vec3::NEG_X).length() < 1e-6);
    }
}
