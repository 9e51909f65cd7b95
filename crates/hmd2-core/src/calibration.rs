//! The device→head calibration `T_device_head` (docs/design.md §3.1).
//!
//! Aria's `T_world_device` is the pose of a camera-like device frame (Aria's left SLAM camera),
//! not of the head. The head frame is the Xsens convention (+X forward, +Y left, +Z up) at the
//! head joint (the top of the neck, as in the Xsens and Bandai-Namco skeletons).
//!
//! **Rotation, measured** ([`measure_rotation_device_head`], on the real MPS sample
//! `aria-mps-sample`): head +Z = world up and head +X = the horizontal walking direction, both
//! expressed in the device frame and averaged over the frames where the wearer walks faster
//! than 0.5 m/s. Over 463 walking frames the sample gives head +X (forward) = device
//! (−0.024, −0.999, −0.038), head +Y (left) = device (−0.141, −0.034, 0.990), head +Z (up) = device
//! (−0.990, 0.029, −0.140): up ≈ device −X (as docs/design.md says, tilted 8°), but forward ≈ device
//! **−Y** and device +Z points to the wearer's **left** — the device frame is Aria's left SLAM
//! camera, which looks out sideways. docs/design.md §3.1's "head +X ≈ device +Z" is contradicted by
//! the measurement; we follow the measurement. The shipped default is the
//! measured rotation, rounded; a test re-measures it from the sample.
//!
//! **Translation**: the head joint 0.10 m below and 0.08 m behind the device origin (nominal adult
//! value). The paper uses the dataset's per-subject calibration; pass your own where you have
//! one. The synthetic dataset generator puts the device on the head with **this same** transform,
//! so models trained here run on real Aria trajectories unchanged.

use glam::{Mat3, Quat, Vec3};

use crate::error::{Error, ErrorKind, Result};
use crate::io::aria::Trajectory;
use crate::resample::resample_poses;
use crate::transform::Iso3;

/// The measured `R_device_head` of the Aria sample, xyzw (see the module docs).
const DEFAULT_R_DEVICE_HEAD_XYZW: [f32; 4] = [0.5362, -0.5314, -0.4789, 0.4480];

/// `R_device_head`: maps head-frame vectors to the device frame.
pub fn default_rotation_device_head() -> Quat {
    let [x, y, z, w] = DEFAULT_R_DEVICE_HEAD_XYZW;
    Quat::from_xyzw(x, y, z, w).normalize()
}

/// Head joint position in the device frame (m): 0.10 m along head −Z and 0.08 m along head −X.
pub fn default_head_in_device_m() -> Vec3 {
    default_rotation_device_head() * Vec3::new(-0.08, 0.0, -0.10)
}

/// The default `T_device_head`.
#[allow(non_snake_case)]
pub fn default_T_device_head() -> Iso3 {
    Iso3::new(default_rotation_device_head(), default_head_in_device_m())
}

/// The result of [`measure_rotation_device_head`].
#[derive(Debug, Clone, Copy)]
pub struct MeasuredRotation {
    /// The measured `R_device_head` (head axes expressed in the device frame).
    pub rotation: Quat,
    /// Trajectory samples at the rate used for the measurement.
    pub frames: usize,
    /// Of those, the frames that counted as walking (the ones averaged).
    pub walking_frames: usize,
}

/// Measures `R_device_head` from a walking trajectory (see the module docs): at 60 Hz, with the
/// walking direction from positions ±0.25 s apart.
pub fn measure_rotation_device_head(trajectory: &Trajectory) -> Result<MeasuredRotation> {
    let (_, poses) = resample_poses(&trajectory.times_s(), &trajectory.T_world_device, 60.0)?;
    let half = 15;
    let mut up_device = Vec3::ZERO;
    let mut forward_device = Vec3::ZERO;
    let mut walking = 0;
    for i in half..poses.len().saturating_sub(half) {
        let r_device_world = poses[i].rotation.inverse();
        up_device += r_device_world * Vec3::Z;
        let v = (poses[i + half].translation - poses[i - half].translation) / (2.0 * half as f32 / 60.0);
        let v = Vec3::new(v.x, v.y, 0.0);
        if v.length() > 0.5 {
            forward_device += r_device_world * v.normalize();
            walking += 1;
        }
    }
    if walking < 30 {
        return Err(Error::invalid(
            "calibration",
            ErrorKind::Empty,
            format!("only {walking} walking frames (> 0.5 m/s); need a trajectory that walks for at least 0.5 s"),
        ));
    }
    let z = up_device.normalize();
    let x = (forward_device - forward_device.dot(z) * z).normalize();
    let y = z.cross(x);
    let rotation = Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize();
    Ok(MeasuredRotation { rotation, frames: poses.len(), walking_frames: walking })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::angle_between_rad;

    #[test]
    fn default_matches_the_measurement_on_the_aria_sample() {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/data/aria-mps-sample/trajectory/closed_loop_trajectory.csv");
        if !p.is_file() {
            eprintln!("skipped: {} not found", p.display());
            return;
        }
        let t = crate::io::aria::read_trajectory(&p).unwrap();
        let m = measure_rotation_device_head(&t).unwrap();
        assert!(m.walking_frames > 400, "{m:?}");
        let d = angle_between_rad(m.rotation, default_rotation_device_head());
        assert!(d.to_degrees() < 0.5, "default differs from the measurement by {} deg", d.to_degrees());
        // Forward is (almost) device −Y; up is (almost) device −X.
        assert!((default_rotation_device_head() * Vec3::X).dot(Vec3::NEG_Y) > 0.99);
        assert!((default_rotation_device_head() * Vec3::Z).dot(Vec3::NEG_X) > 0.98);
    }

    #[test]
    fn head_sits_below_and_behind_the_device() {
        #[allow(non_snake_case)]
        let T = default_T_device_head();
        // The head joint expressed in the head frame of the device origin: 8 cm back, 10 cm down.
        let head_from_device = T.rotation.inverse() * T.translation;
        assert!((head_from_device - Vec3::new(-0.08, 0.0, -0.10)).length() < 1e-6);
    }
}
