//! The ONNX sessions of a package: the denoiser (with bound inputs), the PC encoder and the
//! regressor baseline.
//!
//! [`DenoiserSession`] owns its `ort::Session` and an `IoBinding`. Its tensors are allocated once
//! for a batch size B: the step-invariant conditions (`head`, `pc`, `pc_keep`, `image`,
//! `image_keep`) are written and bound once per window ([`DenoiserSession::set_conditions`]); each
//! step ([`DenoiserSession::step`]) writes `x_t` and `t` into the preallocated input tensors,
//! rebinds those two (no copy on the CPU provider: the binding holds the same buffer), runs, and
//! copies `x0` out of the preallocated, bound output tensor. The engine allocates no tensor or
//! buffer per step; ONNX Runtime's own per-run bookkeeping (a few small handles) remains.

// Without the `internals` feature some of these helpers serve only the golden tests and benches.
#![cfg_attr(not(feature = "internals"), allow(dead_code))]

use ort::memory::Allocator;
use ort::session::{IoBinding, Session};
use ort::value::{Tensor, TensorRef};

use crate::error::{InferError, Result};
use crate::package::ModelPackage;
use crate::runtime::{open_session, SessionConfig};

/// The denoiser graph with bound, preallocated tensors for batch size `batch`.
pub struct DenoiserSession {
    session: Session,
    binding: IoBinding,
    graph: &'static str,
    batch: usize,
    window: usize,
    motion_dim: usize,
    pc_dim: usize,
    image_dim: usize,
    x_t: Tensor<f32>,
    t: Tensor<f32>,
    head: Tensor<f32>,
    pc: Option<Tensor<f32>>,
    pc_keep: Option<Tensor<f32>>,
    image: Option<Tensor<f32>>,
    image_keep: Option<Tensor<f32>>,
    calls: u64,
}

impl std::fmt::Debug for DenoiserSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DenoiserSession")
            .field("graph", &self.graph)
            .field("batch", &self.batch)
            .field("window", &self.window)
            .field("calls", &self.calls)
            .finish()
    }
}

fn tensor(alloc: &Allocator, shape: &[usize], what: &str) -> Result<Tensor<f32>> {
    let shape: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
    Tensor::<f32>::new(alloc, shape).map_err(InferError::ort(format!("allocating {what}")))
}

impl DenoiserSession {
    /// Opens `graph` (`denoiser` or `denoiser_int8`) of a diffusion package for batch size `batch`.
    pub fn new(package: &ModelPackage, graph: &'static str, batch: usize, config: &SessionConfig) -> Result<Self> {
        if batch == 0 {
            return Err(InferError::invalid("DenoiserSession::new", "batch size 0"));
        }
        let path = package.graph_path(graph)?;
        let session = open_session(&path, config)?;
        package.check_session(graph, &session)?;
        let (t, f, p, d) = (package.window(), package.motion_dim(), package.pc_dim(), package.image_dim());
        let alloc = Allocator::default();
        let mut me = Self {
            binding: session.create_binding().map_err(InferError::ort("creating the denoiser binding"))?,
            session,
            graph,
            batch,
            window: t,
            motion_dim: f,
            pc_dim: p,
            image_dim: d,
            x_t: tensor(&alloc, &[batch, t, f], "x_t")?,
            t: tensor(&alloc, &[batch], "t")?,
            head: tensor(&alloc, &[batch, t, hmd2_core::features::HEAD_FEATURE_DIM], "head")?,
            pc: if p > 0 { Some(tensor(&alloc, &[batch, t, p], "pc")?) } else { None },
            pc_keep: if p > 0 { Some(tensor(&alloc, &[batch], "pc_keep")?) } else { None },
            image: if d > 0 { Some(tensor(&alloc, &[batch, t, d], "image")?) } else { None },
            image_keep: if d > 0 { Some(tensor(&alloc, &[batch], "image_keep")?) } else { None },
            calls: 0,
        };
        let x0 = tensor(&alloc, &[batch, t, f], "x0")?;
        me.binding.bind_output("x0", x0).map_err(InferError::ort("binding x0"))?;
        Ok(me)
    }

    /// Batch size B.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Window length T.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Motion values per frame F.
    pub fn motion_dim(&self) -> usize {
        self.motion_dim
    }

    /// `denoiser` or `denoiser_int8`.
    pub fn graph(&self) -> &'static str {
        self.graph
    }

    /// Denoiser calls so far.
    pub fn calls(&self) -> u64 {
        self.calls
    }

    /// Writes and binds the step-invariant conditions of one window, the same for every batch row:
    /// `head` `[T, 18]` raw head features, `pc` `[T, P]` raw PC features (when the package has the
    /// PC condition), `pc_keep` (1 = use the PC, 0 = the learned null feature), and likewise the
    /// image condition.
    pub fn set_conditions(
        &mut self,
        head: &[f32],
        pc: Option<&[f32]>,
        pc_keep: bool,
        image: Option<&[f32]>,
        image_keep: bool,
    ) -> Result<()> {
        let t = self.window;
        fill_rows(&mut self.head, head, t * hmd2_core::features::HEAD_FEATURE_DIM, "head")?;
        self.binding.bind_input("head", &self.head).map_err(InferError::ort("binding head"))?;
        if let (Some(pc_t), Some(keep_t)) = (self.pc.as_mut(), self.pc_keep.as_mut()) {
            match pc {
                Some(v) => fill_rows(pc_t, v, t * self.pc_dim, "pc")?,
                None => pc_t.extract_tensor_mut().1.fill(0.0),
            }
            let keep = if pc.is_some() && pc_keep { 1.0 } else { 0.0 };
            keep_t.extract_tensor_mut().1.fill(keep);
            self.binding.bind_input("pc", &*pc_t).map_err(InferError::ort("binding pc"))?;
            self.binding.bind_input("pc_keep", &*keep_t).map_err(InferError::ort("binding pc_keep"))?;
        }
        if let (Some(im_t), Some(keep_t)) = (self.image.as_mut(), self.image_keep.as_mut()) {
            match image {
                Some(v) => fill_rows(im_t, v, t * self.image_dim, "image")?,
                None => im_t.extract_tensor_mut().1.fill(0.0),
            }
            let keep = if image.is_some() && image_keep { 1.0 } else { 0.0 };
            keep_t.extract_tensor_mut().1.fill(keep);
            self.binding.bind_input("image", &*im_t).map_err(InferError::ort("binding image"))?;
            self.binding.bind_input("image_keep", &*keep_t).map_err(InferError::ort("binding image_keep"))?;
        }
        Ok(())
    }

    /// Sets `pc_keep` of every row without touching the other conditions (classifier-free
    /// guidance alternates it between the conditional and the unconditional call). No-op for a
    /// package without the PC condition.
    pub fn set_pc_keep(&mut self, keep: bool) -> Result<()> {
        if let Some(keep_t) = self.pc_keep.as_mut() {
            keep_t.extract_tensor_mut().1.fill(if keep { 1.0 } else { 0.0 });
            self.binding.bind_input("pc_keep", &*keep_t).map_err(InferError::ort("binding pc_keep"))?;
        }
        Ok(())
    }

    /// Like [`Self::set_conditions`] with one row per batch element (`head` `[B, T, 18]`, `pc`
    /// `[B, T, P]`, `pc_keep` `[B]`), for golden tests and batched callers.
    pub fn set_conditions_batched(&mut self, head: &[f32], pc: Option<&[f32]>, pc_keep: &[f32]) -> Result<()> {
        copy_exact(&mut self.head, head, "head")?;
        self.binding.bind_input("head", &self.head).map_err(InferError::ort("binding head"))?;
        if let (Some(pc_t), Some(keep_t)) = (self.pc.as_mut(), self.pc_keep.as_mut()) {
            match pc {
                Some(v) => copy_exact(pc_t, v, "pc")?,
                None => pc_t.extract_tensor_mut().1.fill(0.0),
            }
            copy_exact(keep_t, pc_keep, "pc_keep")?;
            self.binding.bind_input("pc", &*pc_t).map_err(InferError::ort("binding pc"))?;
            self.binding.bind_input("pc_keep", &*keep_t).map_err(InferError::ort("binding pc_keep"))?;
        }
        if let (Some(im_t), Some(keep_t)) = (self.image.as_mut(), self.image_keep.as_mut()) {
            im_t.extract_tensor_mut().1.fill(0.0);
            keep_t.extract_tensor_mut().1.fill(0.0);
            self.binding.bind_input("image", &*im_t).map_err(InferError::ort("binding image"))?;
            self.binding.bind_input("image_keep", &*keep_t).map_err(InferError::ort("binding image_keep"))?;
        }
        Ok(())
    }

    /// One denoiser call: `x_t` `[B, T, F]` at timestep `t` → `x0_out` `[B, T, F]`.
    pub fn step(&mut self, x_t: &[f32], t: f32, x0_out: &mut [f32]) -> Result<()> {
        copy_exact(&mut self.x_t, x_t, "x_t")?;
        self.t.extract_tensor_mut().1.fill(t);
        self.binding.bind_input("x_t", &self.x_t).map_err(InferError::ort("binding x_t"))?;
        self.binding.bind_input("t", &self.t).map_err(InferError::ort("binding t"))?;
        let outputs = self.session.run_binding(&self.binding).map_err(InferError::ort("running the denoiser"))?;
        let (_, x0) = outputs[0].try_extract_tensor::<f32>().map_err(InferError::ort("reading x0"))?;
        if x0.len() != x0_out.len() {
            return Err(InferError::invalid(
                "DenoiserSession::step",
                format!("x0 has {} values, the output buffer {}", x0.len(), x0_out.len()),
            ));
        }
        x0_out.copy_from_slice(x0);
        self.calls += 1;
        Ok(())
    }
}

fn copy_exact(t: &mut Tensor<f32>, src: &[f32], what: &str) -> Result<()> {
    let (_, dst) = t.extract_tensor_mut();
    if dst.len() != src.len() {
        return Err(InferError::invalid(what, format!("{} values, the tensor holds {}", src.len(), dst.len())));
    }
    dst.copy_from_slice(src);
    Ok(())
}

fn fill_rows(t: &mut Tensor<f32>, row: &[f32], row_len: usize, what: &str) -> Result<()> {
    if row.len() != row_len {
        return Err(InferError::invalid(what, format!("{} values, one window needs {row_len}", row.len())));
    }
    let (_, dst) = t.extract_tensor_mut();
    for chunk in dst.chunks_exact_mut(row_len) {
        chunk.copy_from_slice(row);
    }
    Ok(())
}

/// The PC encoder: voxel grids `[N, 10, 10, 10]` (metres, raw) → features `[N, P]`.
pub struct PcEncoderSession {
    session: Session,
    pc_dim: usize,
}

impl std::fmt::Debug for PcEncoderSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PcEncoderSession").field("pc_dim", &self.pc_dim).finish()
    }
}

impl PcEncoderSession {
    /// Opens the package's `pc_encoder` graph.
    pub fn new(package: &ModelPackage, config: &SessionConfig) -> Result<Self> {
        let path = package.graph_path("pc_encoder")?;
        let session = open_session(&path, config)?;
        package.check_session("pc_encoder", &session)?;
        Ok(Self { session, pc_dim: package.pc_dim() })
    }

    /// Feature width P.
    pub fn pc_dim(&self) -> usize {
        self.pc_dim
    }

    /// Encodes `voxels.len() / 1000` grids into `out` (`N × P`, resized).
    pub fn encode_into(&mut self, voxels: &[f32], out: &mut Vec<f32>) -> Result<()> {
        let per = hmd2_voxel::VOXELS_PER_FRAME;
        if !voxels.len().is_multiple_of(per) {
            return Err(InferError::invalid(
                "voxel grids",
                format!("{} values is not a multiple of {per}", voxels.len()),
            ));
        }
        let n = voxels.len() / per;
        out.clear();
        if n == 0 {
            return Ok(());
        }
        let input = TensorRef::from_array_view(([n, 10, 10, 10], voxels)).map_err(InferError::ort("voxel tensor"))?;
        let outputs =
            self.session.run(ort::inputs!["voxels" => input]).map_err(InferError::ort("running the PC encoder"))?;
        let (_, y) = outputs[0].try_extract_tensor::<f32>().map_err(InferError::ort("reading pc_feature"))?;
        if y.len() != n * self.pc_dim {
            // The graph's output shape was checked against the manifest when the session opened.
            return Err(InferError::internal(format!("pc_feature has {} values for {n} grids", y.len())));
        }
        out.extend_from_slice(y);
        Ok(())
    }
}

/// The head-only regressor baseline: head features `[B, T, 18]` → motion `[B, T, F]`.
pub struct RegressorSession {
    session: Session,
}

impl std::fmt::Debug for RegressorSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RegressorSession").finish()
    }
}

impl RegressorSession {
    /// Opens the package's `regressor` graph.
    pub fn new(package: &ModelPackage, config: &SessionConfig) -> Result<Self> {
        let path = package.graph_path("regressor")?;
        let session = open_session(&path, config)?;
        package.check_session("regressor", &session)?;
        Ok(Self { session })
    }

    /// `head` `[B, T, 18]` → `out` `[B, T, F]`.
    pub fn run_into(&mut self, head: &[f32], window: usize, out: &mut Vec<f32>) -> Result<()> {
        let per = window * hmd2_core::features::HEAD_FEATURE_DIM;
        if head.is_empty() || !head.len().is_multiple_of(per) {
            return Err(InferError::invalid(
                "regressor head features",
                format!("{} values is not a multiple of T × 18", head.len()),
            ));
        }
        let b = head.len() / per;
        let input = TensorRef::from_array_view(([b, window, hmd2_core::features::HEAD_FEATURE_DIM], head))
            .map_err(InferError::ort("head tensor"))?;
        let outputs =
            self.session.run(ort::inputs!["head" => input]).map_err(InferError::ort("running the regressor"))?;
        let (_, y) = outputs[0].try_extract_tensor::<f32>().map_err(InferError::ort("reading motion"))?;
        out.clear();
        out.extend_from_slice(y);
        Ok(())
    }
}
