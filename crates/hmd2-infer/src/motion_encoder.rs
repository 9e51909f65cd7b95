//! The motion encoder: the feature space of FID and Diversity (docs/design.md §2.7).
//!
//! A package of kind `motion_encoder` (`models/motion-encoder/`, trained on the training split
//! only by `training/`), opened and validated by [`ModelPackage::open`] like every package,
//! holds one graph `motion_encoder`: `motion [B, T, F]` → `feature [B, D]` (`T` = `window`,
//! `F` = `motion_dim` = 6 × joints, `D` the feature width declared by the manifest). A motion
//! window is T frames of local 6D rotations (first two matrix columns per joint), the root
//! expressed in the window's canonical frame exactly as the training tensors do
//! (`Rz(−yaw₀) · R_root_world`, yaw₀ the heading of the measured head at the window's first
//! frame). [`MotionEncoder::features`] tiles a motion with windows without overlap; a tail
//! shorter than T is dropped.

use std::path::Path;

use hmd2_core::features::CanonicalFrame;
use hmd2_core::glam::Quat;
use hmd2_core::rotation::rot6d_from_quat;
use hmd2_core::Iso3;
use ort::session::Session;
use ort::value::TensorRef;

use crate::error::{InferError, Result};
use crate::package::{Manifest, ModelKind, ModelPackage};
use crate::runtime::{open_session, SessionConfig};

/// The graph of a motion-encoder package.
pub const MOTION_ENCODER_GRAPH: &str = "motion_encoder";

/// The feature width `D` a motion-encoder manifest declares (`graphs.motion_encoder.outputs`,
/// `feature` of shape `[-1, D]`, D > 0).
pub(crate) fn declared_feature_dim(m: &Manifest) -> Option<usize> {
    let out = m.graphs.get(MOTION_ENCODER_GRAPH)?.outputs.iter().find(|o| o.name == "feature")?;
    match out.shape[..] {
        [_, d] if d > 0 => usize::try_from(d).ok(),
        _ => None,
    }
}

/// A motion-encoder package with its ONNX session.
pub struct MotionEncoder {
    package: ModelPackage,
    session: Session,
    dim: usize,
}

impl std::fmt::Debug for MotionEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MotionEncoder")
            .field("package", &self.package.manifest.name)
            .field("window", &self.window())
            .field("dim", &self.dim)
            .finish()
    }
}

impl MotionEncoder {
    /// Opens the motion-encoder package in `dir` with the default session settings.
    pub fn open(dir: &Path) -> Result<Self> {
        Self::open_with(dir, &SessionConfig::default())
    }

    /// Opens the motion-encoder package in `dir`; a package of another kind is refused.
    pub fn open_with(dir: &Path, config: &SessionConfig) -> Result<Self> {
        Self::new(ModelPackage::open(dir)?, config)
    }

    /// The encoder of an already opened package (its kind must be [`ModelKind::MotionEncoder`]).
    pub fn new(package: ModelPackage, config: &SessionConfig) -> Result<Self> {
        if package.kind != ModelKind::MotionEncoder {
            return Err(InferError::package(
                &package.dir,
                format!("kind is `{}`, expected a `motion_encoder` package", package.manifest.kind),
            ));
        }
        let dim = declared_feature_dim(&package.manifest).ok_or_else(|| {
            InferError::package(&package.dir, "graph `motion_encoder` declares no `feature` output [-1, D]")
        })?;
        let session = open_session(&package.graph_path(MOTION_ENCODER_GRAPH)?, config)?;
        package.check_session(MOTION_ENCODER_GRAPH, &session)?;
        Ok(Self { package, session, dim })
    }

    /// The validated package.
    pub fn package(&self) -> &ModelPackage {
        &self.package
    }

    /// Frames per window (`T`, 60 Hz).
    pub fn window(&self) -> usize {
        self.package.manifest.window
    }

    /// Values per frame (`F` = 6 × joints).
    pub fn motion_dim(&self) -> usize {
        self.package.manifest.motion_dim
    }

    /// Feature width (`D`).
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Runs the graph on `windows` already encoded windows (`motion`: `[windows, T, F]` values,
    /// row-major) and returns `[windows, D]` features.
    pub fn encode(&mut self, motion: &[f32], windows: usize) -> Result<Vec<f32>> {
        let (t, f) = (self.window(), self.motion_dim());
        if windows == 0 || motion.len() != windows * t * f {
            return Err(InferError::invalid(
                "motion-encoder input",
                format!("{} values for {windows} windows of {t} × {f}", motion.len()),
            ));
        }
        let input = TensorRef::from_array_view(([windows, t, f], motion)).map_err(InferError::ort("motion tensor"))?;
        let outputs =
            self.session.run(ort::inputs!["motion" => input]).map_err(InferError::ort("running the motion encoder"))?;
        let (_, v) = outputs["feature"].try_extract_tensor::<f32>().map_err(InferError::ort("reading feature"))?;
        Ok(v.to_vec())
    }

    /// Features of every full window of a motion (`local_rotations`: frames × `joints`, the
    /// root's in the world) given the measured heads `T_world_head` (for each window's canonical
    /// yaw). Returns rows of [`Self::dim`] values, one per window; none when the motion is
    /// shorter than a window.
    #[allow(non_snake_case)]
    pub fn features(&mut self, local_rotations: &[Quat], joints: usize, T_world_head: &[Iso3]) -> Result<Vec<f32>> {
        let (t, f) = (self.window(), self.motion_dim());
        if joints * 6 != f {
            return Err(InferError::invalid(
                "motion-encoder joints",
                format!("the encoder expects {f} values per frame, the motion has {joints} joints"),
            ));
        }
        let frames = (local_rotations.len() / joints).min(T_world_head.len());
        let windows = frames / t;
        if windows == 0 {
            return Ok(Vec::new());
        }
        let mut input = Vec::with_capacity(windows * t * f);
        for w in 0..windows {
            let s = w * t;
            let yaw = CanonicalFrame::from_first_head(&T_world_head[s]).yaw;
            let r = Quat::from_rotation_z(-yaw);
            for frame in s..s + t {
                for j in 0..joints {
                    let q = local_rotations[frame * joints + j];
                    input.extend_from_slice(&rot6d_from_quat(if j == 0 { r * q } else { q }));
                }
            }
        }
        self.encode(&input, windows)
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::npy::read_npy_f32;

    fn shipped() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/motion-encoder")
    }

    #[test]
    fn the_shipped_package_opens_as_a_motion_encoder() {
        let p = ModelPackage::open(&shipped()).unwrap();
        assert_eq!(p.kind, ModelKind::MotionEncoder);
        assert_eq!(declared_feature_dim(&p.manifest), Some(64));
        assert_eq!((p.window(), p.motion_dim()), (120, 126));
    }

    #[test]
    fn golden_features_match_pytorch() {
        let p = ModelPackage::open(&shipped()).unwrap();
        let golden = |name: &str| read_npy_f32(&p.golden_path(name).unwrap()).unwrap();
        let tol = p.manifest.golden.as_ref().unwrap().tolerance as f32;
        let (shape, motion) = golden("motion");
        let (fshape, expected) = golden("motion_feature");
        let mut enc = MotionEncoder::new(p, &SessionConfig::default()).unwrap();
        assert_eq!(shape, [2, 120, 126]);
        assert_eq!(fshape, [2, enc.dim() as u64]);
        let got = enc.encode(&motion, shape[0] as usize).unwrap();
        assert_eq!(got.len(), expected.len());
        let err = got.iter().zip(&expected).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(err < tol, "max |Δ| = {err}");
        // A wrong input length is refused before the session runs.
        assert!(matches!(enc.encode(&motion[1..], 2), Err(InferError::InvalidArgument { .. })));
    }

    #[test]
    fn features_tile_the_motion_and_refuse_other_skeletons() {
        let mut enc = MotionEncoder::open(&shipped()).unwrap();
        let heads = vec![Iso3::IDENTITY; 250];
        let rots = vec![Quat::IDENTITY; 250 * 21];
        // 250 frames: two windows of 120, the 10-frame tail dropped.
        assert_eq!(enc.features(&rots, 21, &heads).unwrap().len(), 2 * enc.dim());
        assert!(enc.features(&rots[..100 * 21], 21, &heads).unwrap().is_empty());
        assert!(matches!(enc.features(&rots, 20, &heads), Err(InferError::InvalidArgument { .. })));
    }

    #[test]
    fn a_body_model_is_not_a_motion_encoder() {
        let tiny = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny-diffusion");
        let err = MotionEncoder::open(&tiny).unwrap_err();
        assert!(err.to_string().contains("expected a `motion_encoder` package"), "{err}");
    }
}
