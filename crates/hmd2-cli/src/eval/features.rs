//! The FID / Diversity feature space: the motion encoder package (`models/motion-encoder/`,
//! trained on the training split only by `training/`): a window of T local 6D rotations, the
//! root expressed in the window's canonical frame exactly as the training tensors do
//! (`Rz(−yaw₀) · R_root_world`, yaw₀ the heading of the measured head at the window's first
//! frame), → a 64-d feature. Windows tile a sequence without overlap; a tail shorter than T is
//! dropped.

use std::path::Path;

use anyhow::{bail, Context};
use hmd2_core::features::CanonicalFrame;
use hmd2_core::glam::Quat;
use hmd2_core::rotation::rot6d_from_quat;
use hmd2_core::Iso3;
use ort::value::TensorRef;

pub struct MotionEncoder {
    session: ort::session::Session,
    pub window: usize,
    pub motion_dim: usize,
    pub dim: usize,
}

impl MotionEncoder {
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        let manifest: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("manifest.json"))
                .with_context(|| format!("{}: no manifest.json", dir.display()))?,
        )?;
        if manifest["kind"] != "motion_encoder" {
            bail!("{}: kind is {} — expected a motion_encoder package", dir.display(), manifest["kind"]);
        }
        let g = &manifest["graphs"]["motion_encoder"];
        let file = g["file"].as_str().context("graphs.motion_encoder.file")?;
        let window = manifest["window"].as_u64().context("window")? as usize;
        let motion_dim = manifest["motion_dim"].as_u64().context("motion_dim")? as usize;
        let dim = g["outputs"][0]["shape"][1].as_i64().context("feature width")? as usize;
        let session = hmd2_infer::runtime::open_session(&dir.join(file), &Default::default())?;
        Ok(Self { session, window, motion_dim, dim })
    }

    /// Features of every full window of a motion (`local_rotations`: frames × joints, the root's
    /// in the world) given the measured heads (for the canonical yaw). Returns rows of `dim`.
    #[allow(non_snake_case)]
    pub fn features(
        &mut self,
        local_rotations: &[Quat],
        joints: usize,
        T_world_head: &[Iso3],
    ) -> anyhow::Result<Vec<f32>> {
        if joints * 6 != self.motion_dim {
            bail!("the motion encoder expects {} values per frame, the motion has {joints} joints", self.motion_dim);
        }
        let frames = (local_rotations.len() / joints).min(T_world_head.len());
        let windows = frames / self.window;
        if windows == 0 {
            return Ok(Vec::new());
        }
        let mut input = Vec::with_capacity(windows * self.window * self.motion_dim);
        for w in 0..windows {
            let s = w * self.window;
            let yaw = CanonicalFrame::from_first_head(&T_world_head[s]).yaw;
            let r = Quat::from_rotation_z(-yaw);
            for f in s..s + self.window {
                for j in 0..joints {
                    let q = local_rotations[f * joints + j];
                    input.extend_from_slice(&rot6d_from_quat(if j == 0 { r * q } else { q }));
                }
            }
        }
        let shape = [windows, self.window, self.motion_dim];
        let t = TensorRef::from_array_view((shape, input.as_slice()))?;
        let out = self.session.run(ort::inputs!["motion" => t])?;
        let (_, v) = out["feature"].try_extract_tensor::<f32>()?;
        Ok(v.to_vec())
    }
}
