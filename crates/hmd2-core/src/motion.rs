//! A body motion: local joint rotations per frame on a skeleton with the subject's bone offsets.
//! Metres, Z up, frame-major storage (`frames × joints`).

use glam::{Quat, Vec3};

use crate::error::{Error, ErrorKind, Result};
use crate::kinematics::forward_kinematics_into;
use crate::skeleton::Skeleton;
use crate::transform::Iso3;

/// A motion on a skeleton.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    pub skeleton: Skeleton,
    /// The subject's bone vectors (m, parent frame); the skeleton's rest offsets by default.
    pub offsets: Vec<Vec3>,
    /// Frames per second.
    pub fps: f64,
    /// `frames × joints` local rotations; the root's is its world orientation.
    pub local_rotations: Vec<Quat>,
    /// World translation of the root per frame (added to the root's offset).
    pub root_translations: Vec<Vec3>,
}

impl Motion {
    /// Checks lengths and finiteness.
    pub fn new(
        skeleton: Skeleton,
        offsets: Vec<Vec3>,
        fps: f64,
        local_rotations: Vec<Quat>,
        root_translations: Vec<Vec3>,
    ) -> Result<Self> {
        let j = skeleton.len();
        if offsets.len() != j || local_rotations.len() != root_translations.len() * j {
            return Err(Error::invalid(
                "motion",
                ErrorKind::Shape,
                format!(
                    "{} joints, {} offsets, {} rotations for {} frames",
                    j,
                    offsets.len(),
                    local_rotations.len(),
                    root_translations.len()
                ),
            ));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(Error::invalid("motion", ErrorKind::NotFinite, format!("frame rate {fps}")));
        }
        if let Some(f) = local_rotations.iter().position(|q| !q.is_finite()) {
            return Err(Error::invalid("motion", ErrorKind::NotFinite, format!("rotation at frame {}", f / j)));
        }
        if let Some(f) = root_translations.iter().position(|t| !t.is_finite()) {
            return Err(Error::invalid("motion", ErrorKind::NotFinite, format!("root translation at frame {f}")));
        }
        Ok(Self { skeleton, offsets, fps, local_rotations, root_translations })
    }

    pub fn frames(&self) -> usize {
        self.root_translations.len()
    }

    pub fn joints(&self) -> usize {
        self.skeleton.len()
    }

    pub fn duration_s(&self) -> f64 {
        self.frames().saturating_sub(1) as f64 / self.fps
    }

    /// Local rotations of frame `f`.
    pub fn frame_rotations(&self, f: usize) -> &[Quat] {
        let j = self.joints();
        &self.local_rotations[f * j..(f + 1) * j]
    }

    /// Global transforms (`T_world_joint`) of every frame, frame-major.
    pub fn global_transforms(&self) -> Vec<Iso3> {
        let j = self.joints();
        let mut out = vec![Iso3::IDENTITY; self.frames() * j];
        for f in 0..self.frames() {
            // Lengths are checked in `new`, so FK cannot fail here.
            let _ = forward_kinematics_into(
                &self.skeleton,
                &self.offsets,
                self.frame_rotations(f),
                self.root_translations[f],
                &mut out[f * j..(f + 1) * j],
            );
        }
        out
    }

    /// Global joint positions, frame-major.
    pub fn global_positions(&self) -> Vec<Vec3> {
        self.global_transforms().iter().map(|t| t.translation).collect()
    }

    /// The head pose per frame in the head-frame convention: `G_head · head_frame`.
    #[allow(non_snake_case)]
    pub fn T_world_head(&self) -> Vec<Iso3> {
        let j = self.joints();
        let h = self.skeleton.head();
        let hf = Iso3::from_rotation(self.skeleton.head_frame);
        self.global_transforms().chunks(j).map(|g| g[h] * hf).collect()
    }
}
