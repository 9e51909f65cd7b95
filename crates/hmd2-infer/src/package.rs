//! Model packages (docs/design.md §2.6): a folder with `manifest.json`, the ONNX graphs and golden
//! pairs. [`ModelPackage::open`] reads the manifest and checks everything the engine relies on
//! before any session exists; [`ModelPackage::check_session`] then checks each graph's declared
//! inputs and outputs against what ONNX Runtime reports. A package that does not match is refused
//! with a message that says what differs.
//!
//! What is checked: the format name and version; `kind` (`diffusion`, `regressor` or `motion_encoder`); `fps` = 60;
//! `feature_version` = [`hmd2_core::features::HEAD_FEATURES_VERSION`] and `head_dim` = 18; the
//! skeleton (names, parents first, offsets, `head_frame_xyzw`) and `motion_dim` = 6 × joints;
//! every graph file exists; every graph's input/output names and shapes (batch dimension dynamic,
//! `T` = `window`, feature widths from the manifest); the conditions agree with the graphs; the
//! schedule (`alphas_cumprod` has `train_steps` values, strictly decreasing, in (0, 1)); defaults.
//!
//! **Graphs.** Diffusion: `denoiser` (`x_t [B,T,F]`, `t [B]`, `head [B,T,18]`, and with the PC
//! condition `pc [B,T,P]`, `pc_keep [B]`; with an image condition `image [B,T,D]`, `image_keep
//! [B]` → `x0 [B,T,F]`), `pc_encoder` (`voxels [N,10,10,10]` → `pc_feature [N,P]`) and optionally
//! `denoiser_int8` (the same interface, dynamically quantised). Regressor: `regressor` (`head
//! [B,T,18]` → `motion [B,T,F]`). Inputs are **raw** features: the normalisation is inside the
//! graphs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use hmd2_core::features::{HEAD_FEATURES_VERSION, HEAD_FEATURE_DIM};
use hmd2_core::{Joint, Skeleton};

use crate::error::{InferError, Result};

/// The manifest's `format`.
pub const PACKAGE_FORMAT: &str = "hmd2-model-package";
/// The manifest `format_version` this engine reads.
pub const PACKAGE_FORMAT_VERSION: u32 = 1;

/// One input or output of a graph as the manifest declares it (`-1` = dynamic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TensorSpec {
    /// The input's or output's name in the graph.
    pub name: String,
    /// Its shape (`-1` = dynamic).
    pub shape: Vec<i64>,
    /// Its element type (`float32`, the only one the engine feeds).
    #[serde(default = "float32")]
    pub dtype: String,
}

fn float32() -> String {
    "float32".into()
}

/// A graph of the package.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphSpec {
    /// The ONNX file, relative to the package folder.
    pub file: String,
    /// The declared inputs.
    pub inputs: Vec<TensorSpec>,
    /// The declared outputs.
    pub outputs: Vec<TensorSpec>,
}

/// `manifest.skeleton`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkeletonSpec {
    /// The skeleton's name (e.g. `xsens23`).
    pub name: String,
    /// Joint names, parents before children.
    pub names: Vec<String>,
    /// Each joint's parent index (−1 for the root).
    pub parents: Vec<i64>,
    /// Mean bone offsets (m, parent frame) of the training subjects.
    pub mean_offsets: Vec<[f32; 3]>,
    /// The head frame in the head joint's frame (quaternion x, y, z, w).
    pub head_frame_xyzw: [f32; 4],
}

/// `manifest.conditions`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Conditions {
    /// The denoiser takes the PC (scene) condition.
    #[serde(default)]
    pub pc: bool,
    /// The denoiser takes image embeddings.
    #[serde(default)]
    pub image: bool,
}

/// `manifest.defaults`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Defaults {
    /// DDIM steps S.
    pub steps: usize,
    /// DDIM η.
    #[serde(default)]
    pub eta: f64,
    /// Streaming latency h (frames).
    pub latency: usize,
    /// `"fp32"` (default when absent) or `"int8"` (needs the `denoiser_int8` graph).
    #[serde(default)]
    pub precision: Option<String>,
    /// Classifier-free guidance weight on the PC condition (1 = none; see `EngineOptions`).
    #[serde(default = "one")]
    pub guidance: f32,
    /// Scale of the initial noise (1 = the model's distribution; see `EngineOptions`).
    #[serde(default = "one")]
    pub temperature: f32,
}

fn one() -> f32 {
    1.0
}

/// `manifest.schedule`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScheduleSpec {
    /// The noise schedule's type (`cosine`).
    #[serde(rename = "type")]
    pub kind: String,
    /// Training timesteps N.
    pub train_steps: usize,
    /// The cosine schedule's offset s.
    #[serde(default)]
    pub s: f64,
    /// How the DDIM timesteps are chosen (informative).
    #[serde(default)]
    pub timesteps: String,
    /// ᾱ_t for t = 0..N−1.
    pub alphas_cumprod: Vec<f64>,
}

/// `manifest.golden.ddim`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenDdim {
    /// DDIM steps of the golden run.
    pub steps: usize,
    /// η of the golden run.
    pub eta: f64,
}

/// `manifest.golden`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenSpec {
    /// Golden array name → `.npy` file (relative to the package).
    pub files: BTreeMap<String, String>,
    /// Largest absolute difference accepted against PyTorch.
    pub tolerance: f64,
    /// The settings of the golden whole-DDIM run, when there is one.
    #[serde(default)]
    pub ddim: Option<GoldenDdim>,
}

/// `manifest.json` (fields the engine reads; others are kept in [`Manifest::extra`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`PACKAGE_FORMAT`].
    pub format: String,
    /// [`PACKAGE_FORMAT_VERSION`].
    pub format_version: u32,
    /// The package's name.
    pub name: String,
    /// The model kind (see [`ModelKind`]).
    pub kind: String,
    /// Frame rate of the model (60).
    pub fps: f64,
    /// Window length T (frames).
    pub window: usize,
    /// Version of the head-feature definition the model was trained with.
    pub feature_version: u32,
    /// Head-feature width (18).
    pub head_dim: usize,
    /// PC-feature width P.
    #[serde(default)]
    pub pc_dim: usize,
    /// Image-embedding width D.
    #[serde(default)]
    pub image_dim: usize,
    /// Motion values per frame F (6 × joints).
    pub motion_dim: usize,
    /// The skeleton the model outputs.
    pub skeleton: Option<SkeletonSpec>,
    /// The ONNX graphs by role (`denoiser`, `denoiser_int8`, `pc_encoder`, `regressor`, …).
    pub graphs: BTreeMap<String, GraphSpec>,
    /// Which conditions the denoiser takes.
    #[serde(default)]
    pub conditions: Conditions,
    /// Default sampling settings.
    pub defaults: Defaults,
    /// The diffusion noise schedule.
    #[serde(default)]
    pub schedule: Option<ScheduleSpec>,
    /// Golden input/output pairs from PyTorch.
    #[serde(default)]
    pub golden: Option<GoldenSpec>,
    /// Every other field, kept as it is.
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// What kind of model a package holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// The HMD² denoiser (+ PC encoder), sampled with DDIM.
    Diffusion,
    /// A deterministic head-only baseline (one graph).
    Regressor,
    /// The FID/Diversity feature space, not a body model ([`crate::MotionEncoder`]).
    MotionEncoder,
}

/// Which denoiser graph runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// The manifest's `defaults.precision` (fp32 when absent).
    #[default]
    Auto,
    /// `denoiser.onnx` (32-bit floats).
    Fp32,
    /// `denoiser_int8.onnx` (ONNX Runtime dynamic quantisation).
    Int8,
}

impl std::str::FromStr for Precision {
    type Err = InferError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Precision::Auto),
            "fp32" => Ok(Precision::Fp32),
            "int8" => Ok(Precision::Int8),
            _ => Err(InferError::invalid("precision", format!("`{s}`: expected auto, fp32 or int8"))),
        }
    }
}

/// A validated model package.
#[derive(Debug, Clone)]
pub struct ModelPackage {
    /// The package folder.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
    /// The model kind.
    pub kind: ModelKind,
    /// The package's skeleton with its mean offsets and head frame.
    pub skeleton: Skeleton,
}

impl ModelPackage {
    /// Reads and validates `dir/manifest.json` (see the module docs).
    pub fn open(dir: &Path) -> Result<Self> {
        let mpath = dir.join("manifest.json");
        let text = std::fs::read_to_string(&mpath).map_err(|e| {
            InferError::package(
                dir,
                format!(
                    "cannot read manifest.json ({e}); a model package is a folder with manifest.json and ONNX graphs"
                ),
            )
        })?;
        let manifest: Manifest = serde_json::from_str(&text)
            .map_err(|e| InferError::package(&mpath, format!("not a valid manifest: {e}")))?;
        Self::from_manifest(dir, manifest)
    }

    /// Validates an already parsed manifest whose graph files live in `dir`.
    pub fn from_manifest(dir: &Path, manifest: Manifest) -> Result<Self> {
        let bad = |detail: String| InferError::package(dir, detail);
        let m = &manifest;
        if m.format != PACKAGE_FORMAT {
            return Err(bad(format!("format is `{}`, expected `{PACKAGE_FORMAT}`", m.format)));
        }
        if m.format_version != PACKAGE_FORMAT_VERSION {
            return Err(bad(format!(
                "format_version {} is not supported by this engine (it reads version {PACKAGE_FORMAT_VERSION})",
                m.format_version
            )));
        }
        // Graph files live in the package: a path that leaves it (`../x.onnx`, `/abs/x.onnx`)
        // would make opening a package run a graph from elsewhere.
        for (role, g) in &m.graphs {
            let inside = !g.file.is_empty()
                && Path::new(&g.file).components().all(|c| matches!(c, std::path::Component::Normal(_)));
            if !inside {
                return Err(bad(format!("graph `{role}`: file `{}` is not a path inside the package folder", g.file)));
            }
        }
        let kind = match m.kind.as_str() {
            "diffusion" => ModelKind::Diffusion,
            "regressor" => ModelKind::Regressor,
            "motion_encoder" => ModelKind::MotionEncoder,
            k => return Err(bad(format!("kind `{k}`: expected `diffusion`, `regressor` or `motion_encoder`"))),
        };
        if (m.fps - hmd2_core::ENGINE_FPS).abs() > 1e-9 {
            return Err(bad(format!("fps {} differs from the engine's {} Hz", m.fps, hmd2_core::ENGINE_FPS)));
        }
        if m.feature_version != HEAD_FEATURES_VERSION {
            return Err(bad(format!(
                "feature_version {} differs from this engine's head features (version {HEAD_FEATURES_VERSION}); \
                 re-export the package with a matching hmd2, or use an hmd2 that matches the package",
                m.feature_version
            )));
        }
        if m.head_dim != HEAD_FEATURE_DIM {
            return Err(bad(format!("head_dim {} differs from the engine's {HEAD_FEATURE_DIM}", m.head_dim)));
        }
        if m.window < 2 {
            return Err(bad(format!("window {} is too short (at least 2 frames)", m.window)));
        }
        let spec = m.skeleton.as_ref().ok_or_else(|| bad("the manifest has no skeleton".into()))?;
        let skeleton = skeleton_from_spec(spec).map_err(|e| bad(format!("skeleton: {e}")))?;
        if m.motion_dim != 6 * skeleton.len() {
            return Err(bad(format!(
                "motion_dim {} is not 6 × {} joints of skeleton `{}`",
                m.motion_dim,
                skeleton.len(),
                skeleton.name
            )));
        }
        if m.defaults.steps == 0 {
            return Err(bad("defaults.steps is 0".into()));
        }
        if m.defaults.latency == 0 {
            return Err(bad("defaults.latency is 0".into()));
        }
        if !(m.defaults.eta.is_finite() && m.defaults.eta >= 0.0) {
            return Err(bad(format!("defaults.eta {} is not a non-negative number", m.defaults.eta)));
        }
        let (t, f, h) = (m.window as i64, m.motion_dim as i64, m.head_dim as i64);
        match kind {
            ModelKind::Regressor => {
                expect_graph(dir, m, "regressor", &[("head", &[-1, t, h])], &[("motion", &[-1, t, f])])?;
            }
            ModelKind::MotionEncoder => {
                let d = crate::motion_encoder::declared_feature_dim(m)
                    .ok_or_else(|| bad("graph `motion_encoder` declares no `feature` output [-1, D]".into()))?;
                expect_graph(dir, m, "motion_encoder", &[("motion", &[-1, t, f])], &[("feature", &[-1, d as i64])])?;
            }
            ModelKind::Diffusion => {
                if m.conditions.pc != (m.pc_dim > 0) {
                    return Err(bad(format!("conditions.pc is {} but pc_dim is {}", m.conditions.pc, m.pc_dim)));
                }
                if m.conditions.image != (m.image_dim > 0) {
                    return Err(bad(format!(
                        "conditions.image is {} but image_dim is {}",
                        m.conditions.image, m.image_dim
                    )));
                }
                let (p, d) = (m.pc_dim as i64, m.image_dim as i64);
                let mut inputs: Vec<(&str, Vec<i64>)> =
                    vec![("x_t", vec![-1, t, f]), ("t", vec![-1]), ("head", vec![-1, t, h])];
                if m.conditions.pc {
                    inputs.push(("pc", vec![-1, t, p]));
                    inputs.push(("pc_keep", vec![-1]));
                    expect_graph(dir, m, "pc_encoder", &[("voxels", &[-1, 10, 10, 10])], &[("pc_feature", &[-1, p])])?;
                }
                if m.conditions.image {
                    inputs.push(("image", vec![-1, t, d]));
                    inputs.push(("image_keep", vec![-1]));
                }
                let ins: Vec<(&str, &[i64])> = inputs.iter().map(|(n, s)| (*n, s.as_slice())).collect();
                expect_graph(dir, m, "denoiser", &ins, &[("x0", &[-1, t, f])])?;
                if m.graphs.contains_key("denoiser_int8") {
                    expect_graph(dir, m, "denoiser_int8", &ins, &[("x0", &[-1, t, f])])?;
                }
                match m.defaults.precision.as_deref() {
                    None | Some("fp32") => {}
                    Some("int8") if m.graphs.contains_key("denoiser_int8") => {}
                    Some(p) => {
                        return Err(bad(format!(
                            "defaults.precision `{p}` needs a matching graph (fp32, or int8 with denoiser_int8)"
                        )))
                    }
                }
                let s = m.schedule.as_ref().ok_or_else(|| bad("a diffusion package needs a schedule".into()))?;
                if s.alphas_cumprod.len() != s.train_steps || s.train_steps == 0 {
                    return Err(bad(format!(
                        "schedule has {} alphas_cumprod for {} train_steps",
                        s.alphas_cumprod.len(),
                        s.train_steps
                    )));
                }
                if s.alphas_cumprod.iter().any(|a| !(a.is_finite() && *a > 0.0 && *a < 1.0))
                    || s.alphas_cumprod.windows(2).any(|w| w[1] >= w[0])
                {
                    return Err(bad("schedule.alphas_cumprod must be strictly decreasing values in (0, 1)".into()));
                }
                if !s.timesteps.is_empty() && s.timesteps != "round(linspace(N-1, 0, S))" {
                    return Err(bad(format!(
                        "schedule.timesteps `{}`: this engine implements `round(linspace(N-1, 0, S))`",
                        s.timesteps
                    )));
                }
                if m.defaults.steps > s.train_steps {
                    return Err(bad(format!("defaults.steps {} > train_steps {}", m.defaults.steps, s.train_steps)));
                }
            }
        }
        Ok(Self { dir: dir.to_path_buf(), kind, skeleton, manifest })
    }

    /// Path of a graph's file.
    pub fn graph_path(&self, graph: &str) -> Result<PathBuf> {
        self.manifest
            .graphs
            .get(graph)
            .map(|g| self.dir.join(&g.file))
            .ok_or_else(|| InferError::package(&self.dir, format!("no `{graph}` graph in the manifest")))
    }

    /// Window length T (frames).
    pub fn window(&self) -> usize {
        self.manifest.window
    }

    /// Motion values per frame F.
    pub fn motion_dim(&self) -> usize {
        self.manifest.motion_dim
    }

    /// PC-feature width P the denoiser takes (0 without the PC condition).
    pub fn pc_dim(&self) -> usize {
        if self.kind == ModelKind::Diffusion && self.manifest.conditions.pc {
            self.manifest.pc_dim
        } else {
            0
        }
    }

    /// Image-embedding width D the denoiser takes (0 without the image condition).
    pub fn image_dim(&self) -> usize {
        if self.kind == ModelKind::Diffusion && self.manifest.conditions.image {
            self.manifest.image_dim
        } else {
            0
        }
    }

    /// Whether the package ships the int8 denoiser.
    pub fn has_int8(&self) -> bool {
        self.manifest.graphs.contains_key("denoiser_int8")
    }

    /// The denoiser graph name for a precision choice.
    pub fn denoiser_graph(&self, precision: Precision) -> Result<&'static str> {
        let want_int8 = match precision {
            Precision::Auto => self.manifest.defaults.precision.as_deref() == Some("int8"),
            Precision::Fp32 => false,
            Precision::Int8 => true,
        };
        if want_int8 && !self.has_int8() {
            return Err(InferError::package(
                &self.dir,
                "int8 was requested but the package has no denoiser_int8 graph (re-export it with hmd2_training.export)",
            ));
        }
        Ok(if want_int8 { "denoiser_int8" } else { "denoiser" })
    }

    /// Path of a golden file named in `manifest.golden.files`.
    pub fn golden_path(&self, name: &str) -> Option<PathBuf> {
        self.manifest.golden.as_ref()?.files.get(name).map(|f| self.dir.join(f))
    }

    /// Checks a session's inputs and outputs against the manifest's spec of `graph`: every declared
    /// name exists with the declared rank, and every fixed dimension agrees.
    pub fn check_session(&self, graph: &str, session: &ort::session::Session) -> Result<()> {
        let spec = self
            .manifest
            .graphs
            .get(graph)
            .ok_or_else(|| InferError::package(&self.dir, format!("no `{graph}` graph in the manifest")))?;
        let file = self.dir.join(&spec.file);
        let side = |what: &str, specs: &[TensorSpec], outlets: &[ort::value::Outlet]| -> Result<()> {
            for s in specs {
                let o = outlets.iter().find(|o| o.name() == s.name).ok_or_else(|| {
                    InferError::package(
                        &file,
                        format!(
                            "the graph has no {what} `{}` (it has {})",
                            s.name,
                            outlets.iter().map(|o| format!("`{}`", o.name())).collect::<Vec<_>>().join(", ")
                        ),
                    )
                })?;
                let shape = o.dtype().tensor_shape().map(|sh| sh.to_vec()).unwrap_or_default();
                let dtype_ok = o.dtype().tensor_type() == Some(ort::value::TensorElementType::Float32);
                let dims_ok =
                    shape.len() == s.shape.len() && shape.iter().zip(&s.shape).all(|(a, b)| *a < 0 || *b < 0 || a == b);
                if !dtype_ok || !dims_ok {
                    return Err(InferError::package(
                        &file,
                        format!(
                            "{what} `{}` is {:?} of shape {shape:?} in the graph, the manifest says float32 {:?}",
                            s.name,
                            o.dtype().tensor_type(),
                            s.shape
                        ),
                    ));
                }
            }
            if outlets.len() != specs.len() && what == "input" {
                let extra: Vec<&str> =
                    outlets.iter().map(|o| o.name()).filter(|n| !specs.iter().any(|s| s.name == *n)).collect();
                return Err(InferError::package(&file, format!("the graph has undeclared inputs {extra:?}")));
            }
            Ok(())
        };
        side("input", &spec.inputs, session.inputs())?;
        side("output", &spec.outputs, session.outputs())
    }
}

fn expect_graph(
    dir: &Path,
    m: &Manifest,
    graph: &str,
    inputs: &[(&str, &[i64])],
    outputs: &[(&str, &[i64])],
) -> Result<()> {
    let g = m
        .graphs
        .get(graph)
        .ok_or_else(|| InferError::package(dir, format!("a {} package needs a `{graph}` graph", m.kind)))?;
    let path = dir.join(&g.file);
    if !path.is_file() {
        return Err(InferError::package(dir, format!("graph `{graph}`: file {} is missing", path.display())));
    }
    let check = |what: &str, declared: &[TensorSpec], expected: &[(&str, &[i64])]| -> Result<()> {
        for (name, shape) in expected {
            let d = declared.iter().find(|s| s.name == *name).ok_or_else(|| {
                InferError::package(
                    dir,
                    format!("graph `{graph}` declares no {what} `{name}` (expected shape {shape:?})"),
                )
            })?;
            if d.shape.as_slice() != *shape || d.dtype != "float32" {
                return Err(InferError::package(
                    dir,
                    format!(
                        "graph `{graph}` {what} `{name}`: declared {} {:?}, the engine expects float32 {shape:?} \
                         (from window, head_dim, pc_dim, motion_dim)",
                        d.dtype, d.shape
                    ),
                ));
            }
        }
        if declared.len() != expected.len() {
            let extra: Vec<&str> =
                declared.iter().map(|s| s.name.as_str()).filter(|n| !expected.iter().any(|(e, _)| e == n)).collect();
            return Err(InferError::package(dir, format!("graph `{graph}` declares unexpected {what}s {extra:?}")));
        }
        Ok(())
    };
    check("input", &g.inputs, inputs)?;
    check("output", &g.outputs, outputs)
}

/// Builds the package's skeleton (mean offsets, head frame).
pub fn skeleton_from_spec(spec: &SkeletonSpec) -> Result<Skeleton> {
    let n = spec.names.len();
    if spec.parents.len() != n || spec.mean_offsets.len() != n {
        return Err(InferError::invalid(
            "manifest skeleton",
            format!("{} names, {} parents, {} mean_offsets", n, spec.parents.len(), spec.mean_offsets.len()),
        ));
    }
    let joints = (0..n)
        .map(|i| Joint {
            name: spec.names[i].clone(),
            parent: usize::try_from(spec.parents[i]).ok(),
            offset: Vec3::from_array(spec.mean_offsets[i]),
        })
        .collect();
    let [x, y, z, w] = spec.head_frame_xyzw;
    let q = Quat::from_xyzw(x, y, z, w);
    if !q.is_finite() || (q.length() - 1.0).abs() > 1e-3 {
        return Err(InferError::invalid(
            "manifest skeleton",
            format!("head_frame_xyzw {:?} is not a unit quaternion", spec.head_frame_xyzw),
        ));
    }
    Ok(Skeleton::new(spec.name.clone(), joints, q.normalize())?)
}

/// The subject's bone offsets (metres, parent frame) from a calibration file, or the package's
/// mean offsets.
///
/// The file is JSON: `{"offsets": {"<joint name>": [x, y, z], …}}` replaces the named joints'
/// offsets, and/or `{"scale": s}` scales every offset (applied after `offsets`). Joint names must be
/// the package skeleton's; an unknown name is an error.
pub fn subject_offsets(skeleton: &Skeleton, calibration: Option<&Path>) -> Result<Vec<Vec3>> {
    let mut offsets = skeleton.rest_offsets();
    let Some(path) = calibration else { return Ok(offsets) };
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Calib {
        #[serde(default)]
        offsets: BTreeMap<String, [f32; 3]>,
        #[serde(default)]
        scale: Option<f32>,
    }
    let text = std::fs::read_to_string(path).map_err(InferError::io(path))?;
    let c: Calib = serde_json::from_str(&text)
        .map_err(|e| InferError::invalid_file(path, format!("not a calibration file: {e}")))?;
    for (name, o) in &c.offsets {
        let j = skeleton.index_of(name).ok_or_else(|| {
            InferError::invalid_file(
                path,
                format!(
                    "joint `{name}` is not in skeleton `{}` (joints: {})",
                    skeleton.name,
                    skeleton.joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        let v = Vec3::from_array(*o);
        if !v.is_finite() {
            return Err(InferError::invalid_file(path, format!("offset of `{name}` is not finite")));
        }
        offsets[j] = v;
    }
    if let Some(s) = c.scale {
        if !(s.is_finite() && s > 0.0) {
            return Err(InferError::invalid_file(path, format!("scale {s} is not positive")));
        }
        offsets.iter_mut().for_each(|o| *o *= s);
    }
    Ok(offsets)
}

/// Folders above the current directory and the executable, nearest first.
fn search_roots() -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Ok(c) = std::env::current_dir() {
        v.extend(c.ancestors().map(Path::to_path_buf));
    }
    if let Some(d) = std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_path_buf)) {
        v.extend(d.ancestors().map(Path::to_path_buf));
    }
    v
}

/// The hmd2 checkout (a folder with `crates/hmd2-infer` and a `Cargo.toml`), if the current
/// directory or the executable is inside one.
pub fn repo_root() -> Option<PathBuf> {
    search_roots().into_iter().find(|d| d.join("crates/hmd2-infer").is_dir() && d.join("Cargo.toml").is_file())
}

/// The environment variable naming the folder of model packages [`default_model`] uses instead
/// of the checkout's `models/`.
pub const MODELS_DIR_ENV: &str = "HMD2_MODELS";

/// The folder [`default_model`] looks in: `$HMD2_MODELS` when set and non-empty, else `models/`
/// of the hmd2 checkout ([`repo_root`]) the current directory or the executable is in, else
/// none. Never any other `models/` folder found by walking up (a `~/models` of something else
/// would be taken for hmd2's).
pub fn models_dir() -> Option<PathBuf> {
    match std::env::var_os(MODELS_DIR_ENV) {
        Some(v) if !v.is_empty() => Some(PathBuf::from(v)),
        _ => repo_root().map(|r| r.join("models")),
    }
}

/// The shipped default model, from [`models_dir`] (`$HMD2_MODELS`, else the checkout's
/// `models/`): `DEFAULT` there names the default package (a folder name in it), else the only
/// package in it. `Ok(None)` when there is no such folder or it holds no package.
pub fn default_model() -> Result<Option<PathBuf>> {
    let Some(models) = models_dir().filter(|d| d.is_dir()) else {
        return Ok(None);
    };
    if let Ok(name) = std::fs::read_to_string(models.join("DEFAULT")) {
        let plain = Path::new(name.trim()).components().count() == 1
            && matches!(Path::new(name.trim()).components().next(), Some(std::path::Component::Normal(_)));
        if !plain {
            return Err(InferError::package(
                &models,
                format!("DEFAULT names `{}`, which is not a folder name inside {}", name.trim(), models.display()),
            ));
        }
        let p = models.join(name.trim());
        if !p.join("manifest.json").is_file() {
            return Err(InferError::package(
                &p,
                format!("{} names `{}`, which is not a model package", models.join("DEFAULT").display(), name.trim()),
            ));
        }
        return Ok(Some(p));
    }
    let mut pkgs: Vec<PathBuf> = std::fs::read_dir(&models)
        .map_err(InferError::io(&models))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("manifest.json").is_file())
        .collect();
    pkgs.sort();
    match pkgs.len() {
        0 => Ok(None),
        1 => Ok(pkgs.pop()),
        _ => Err(InferError::package(
            &models,
            format!(
                "holds several packages ({}); write the default's folder name into models/DEFAULT or pass a model",
                pkgs.iter()
                    .filter_map(|p| p.file_name())
                    .map(|n| n.to_string_lossy().into_owned())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}
