//! Autoregressive inpainting with latency h (docs/design.md §2.5), shared by the offline sampler
//! ([`sample_sequence`]) and the streaming tracker ([`crate::tracker`]): both feed 60 Hz frames
//! into the same state machine, so for the same frames, points and seed they produce the same
//! motion.
//!
//! ## Windows
//! Window k covers frames `[k·h, k·h + T)` of a segment (a sequence, or a stretch of tracking
//! between losses). Its head features and canonical frame come from its own frames
//! ([`hmd2_core::features::head_features_into`]).
//!
//! - **First-window rule.** Window 0 has no history: it runs with **all T frames unknown** (no
//!   padding of the past, no inpainting) and emits all its T frames at once. So the first output
//!   appears once T frames have arrived (T/60 s), and then every h frames.
//! - **Window k ≥ 1** runs once frame `k·h + T − 1` has arrived. Its first `T − h` frames were
//!   produced by window k − 1: at every reverse DDIM step their x̂0 is replaced by those values,
//!   re-expressed in window k's canonical frame (only the root's rotation changes:
//!   `R_root_k = Rz(−yaw_k) · Rz(yaw_{k−1}) · R_root_{k−1}`). It emits its last h frames.
//! - **End of a segment** (end of the sequence, a tracking loss, [`crate::tracker::Tracker::flush`]):
//!   the frames not yet emitted get one last window aligned to end at the last frame, `[N − T, N)`,
//!   inpainted from the previous window where they overlap. A segment shorter than T runs one
//!   window with its last pose held still to fill T frames (head velocity 0, PC feature
//!   repeated) and emits only its real frames.
//! - **Latency** h must be in `1..=T`; a larger request (the paper's h = 180 with a T = 120 model)
//!   would leave gaps, so [`effective_latency`] clamps it to `3T/4` (the paper's 180/240).
//! - **Conditions.** `pc_keep` is 1 for a window when every frame of it had scene points when it
//!   was voxelised, else the learned null PC feature is used; likewise the image condition.
//! - **Samples.** K samples run as one batch; sample k draws its noise from ChaCha8 stream k of
//!   the seed, so a run is deterministic for a given seed and sample k does not depend on K.
//!   With [`crate::EngineOptions::mean_of_samples`] each frame is emitted once, decoded from the
//!   mean of the K samples' 6D rows (the K chains themselves are unchanged).
//!
//! ## Output
//! Per frame: local rotations (root in the world: `R_root_world = Rz(yaw_w) · R_root_canon`), FK
//! with a zero root translation, then stitched to the measured head (`T_world_head =
//! T_world_device · T_device_head`, [`hmd2_core::kinematics::stitch_to_head`]): global joint
//! transforms in metres, Z-up world.

use std::time::Instant;

use glam::{Quat, Vec3};
use rand_chacha::ChaCha8Rng;

use hmd2_core::features::{head_features_into, HEAD_FEATURE_DIM};
use hmd2_core::{Iso3, Motion, Skeleton};

use crate::engine::{decode_frame, reexpress_root, sample_rngs, Engine, Timings, WindowConditions};
use crate::error::{InferError, Result};
use crate::stature::StatureEstimate;

/// The paper's default latency for offline sampling.
pub const DEFAULT_OFFLINE_LATENCY: usize = 180;

/// The latency actually used for a requested h and window T (see the module docs).
pub fn effective_latency(requested: usize, window: usize) -> Result<usize> {
    if requested == 0 {
        return Err(InferError::invalid("latency h", "must be at least 1 frame"));
    }
    Ok(if requested > window { (window * 3 / 4).max(1) } else { requested })
}

/// One finalised body frame.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)]
pub struct BodyFrame {
    /// 60 Hz frame index: of the sequence (offline) or since the tracker started (streaming).
    pub frame: u64,
    /// Time of the frame (s): sequence time offline, the input clock when streaming.
    pub time_s: f64,
    /// Which sample (0..K).
    pub sample: usize,
    /// Global joint transforms `T_world_joint` (m, Z-up world), stitched to the head.
    pub T_world_joint: Vec<Iso3>,
    /// Local joint rotations (the root's is its world orientation; the head's is recomputed by
    /// stitching).
    pub local_rotations: Vec<Quat>,
    /// The measured head pose the body was stitched to.
    pub T_world_head: Iso3,
}

/// The windowing state machine of one segment (see the module docs).
pub(crate) struct Autoregressor {
    t: usize,
    h: usize,
    f: usize,
    p: usize,
    d: usize,
    k: usize,
    /// Emit the mean of the K samples (one body) instead of each.
    mean: bool,
    base: usize,
    poses: Vec<Iso3>,
    pc: Vec<f32>,
    pc_known: Vec<bool>,
    image: Vec<f32>,
    image_known: Vec<bool>,
    total: usize,
    started: bool,
    next_start: usize,
    emitted_end: usize,
    prev_start: usize,
    prev_yaw: f32,
    prev_x0: Vec<f32>,
    rngs: Vec<ChaCha8Rng>,
    head: Vec<f32>,
    win_poses: Vec<Iso3>,
    win_pc: Vec<f32>,
    win_image: Vec<f32>,
    known: Vec<f32>,
    out: Vec<f32>,
    mean_row: Vec<f32>,
    locals: Vec<Quat>,
    globals: Vec<Iso3>,
}

/// Sizes of the window buffers of the offline sampler or the tracker (for memory checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BufferSizes {
    /// Head poses buffered.
    pub frames: usize,
    /// PC-feature and image-embedding values buffered.
    pub floats: usize,
}

impl Autoregressor {
    pub(crate) fn new(engine: &Engine, latency: usize, seed: u64) -> Result<Self> {
        let t = engine.window();
        let h = effective_latency(latency, t)?;
        let (f, k) = (engine.motion_dim(), engine.samples());
        Ok(Self {
            t,
            h,
            f,
            p: engine.pc_dim(),
            d: engine.image_dim(),
            k,
            mean: engine.mean_of_samples(),
            base: 0,
            poses: Vec::with_capacity(t + h + 1),
            pc: Vec::new(),
            pc_known: Vec::new(),
            image: Vec::new(),
            image_known: Vec::new(),
            total: 0,
            started: false,
            next_start: 0,
            emitted_end: 0,
            prev_start: 0,
            prev_yaw: 0.0,
            prev_x0: vec![0.0; k * t * f],
            rngs: sample_rngs(seed, k),
            head: Vec::with_capacity(t * HEAD_FEATURE_DIM),
            win_poses: Vec::with_capacity(t),
            win_pc: Vec::new(),
            win_image: Vec::new(),
            known: vec![0.0; k * t * f],
            out: vec![0.0; k * t * f],
            mean_row: vec![0.0; f],
            locals: Vec::new(),
            globals: Vec::new(),
        })
    }

    pub(crate) fn latency(&self) -> usize {
        self.h
    }

    /// Frames pushed in this segment.
    pub(crate) fn total(&self) -> usize {
        self.total
    }

    pub(crate) fn emitted(&self) -> usize {
        self.emitted_end
    }

    /// Starts a new segment; the random generators go on (so a run stays deterministic).
    pub(crate) fn new_segment(&mut self) {
        self.base = 0;
        self.poses.clear();
        self.pc.clear();
        self.pc_known.clear();
        self.image.clear();
        self.image_known.clear();
        self.total = 0;
        self.started = false;
        self.next_start = 0;
        self.emitted_end = 0;
        self.prev_start = 0;
    }

    pub(crate) fn reseed(&mut self, seed: u64) {
        self.rngs = sample_rngs(seed, self.k);
    }

    pub(crate) fn buffer_sizes(&self) -> BufferSizes {
        BufferSizes { frames: self.poses.len(), floats: self.pc.len() + self.image.len() }
    }

    /// Appends one 60 Hz frame: the measured head, its PC feature (`None`: no scene known yet)
    /// and its image embedding.
    #[allow(non_snake_case)]
    pub(crate) fn push_frame(&mut self, T_world_head: Iso3, pc: Option<&[f32]>, image: Option<&[f32]>) -> Result<()> {
        if self.p > 0 {
            match pc {
                Some(v) if v.len() == self.p => {
                    self.pc.extend_from_slice(v);
                    self.pc_known.push(true);
                }
                Some(v) => {
                    return Err(InferError::invalid(
                        "PC feature",
                        format!("{} values, the package expects {}", v.len(), self.p),
                    ))
                }
                None => {
                    self.pc.resize(self.pc.len() + self.p, 0.0);
                    self.pc_known.push(false);
                }
            }
        }
        if self.d > 0 {
            match image {
                Some(v) if v.len() == self.d => {
                    self.image.extend_from_slice(v);
                    self.image_known.push(true);
                }
                Some(v) => {
                    return Err(InferError::invalid(
                        "image embedding",
                        format!("{} values, the package expects {}", v.len(), self.d),
                    ))
                }
                None => {
                    self.image.resize(self.image.len() + self.d, 0.0);
                    self.image_known.push(false);
                }
            }
        }
        self.poses.push(T_world_head);
        self.total += 1;
        Ok(())
    }

    /// Frames still to push before the next window can run (0: [`Self::ready`]).
    pub(crate) fn frames_until_ready(&self) -> usize {
        let need = if self.started { self.next_start + self.t } else { self.t };
        need.saturating_sub(self.total)
    }

    pub(crate) fn ready(&self) -> bool {
        if self.started {
            self.total >= self.next_start + self.t
        } else {
            self.total >= self.t
        }
    }

    /// Runs every window that has its frames; `emit(frame, sample, locals, globals, head)` gets
    /// each finalised frame (segment index). Returns the number of frames emitted.
    pub(crate) fn run_ready<E>(&mut self, engine: &mut Engine, offsets: &[Vec3], emit: &mut E) -> Result<usize>
    where
        E: FnMut(usize, usize, &[Quat], &[Iso3], &Iso3),
    {
        let mut n = 0;
        while self.ready() {
            if !self.started {
                self.run(engine, offsets, 0, self.t, 0, 0, self.t, emit)?;
                self.started = true;
                self.next_start = self.h;
                self.emitted_end = self.t;
                n += self.t;
            } else {
                let s = self.next_start;
                let from = self.emitted_end;
                self.run(engine, offsets, s, self.t, from - s, from, s + self.t, emit)?;
                n += s + self.t - from;
                self.emitted_end = s + self.t;
                self.next_start += self.h;
            }
        }
        Ok(n)
    }

    /// Emits every frame not yet emitted (end of the segment; see the module docs).
    pub(crate) fn flush<E>(&mut self, engine: &mut Engine, offsets: &[Vec3], emit: &mut E) -> Result<usize>
    where
        E: FnMut(usize, usize, &[Quat], &[Iso3], &Iso3),
    {
        let mut n = self.run_ready(engine, offsets, emit)?;
        if self.total == 0 || self.total == self.emitted_end {
            return Ok(n);
        }
        if !self.started {
            let total = self.total;
            self.run(engine, offsets, 0, total, 0, 0, total, emit)?;
            n += total;
        } else {
            let s = self.total - self.t;
            let from = self.emitted_end;
            self.run(engine, offsets, s, self.t, from - s, from, self.total, emit)?;
            n += self.total - from;
        }
        self.started = true;
        self.emitted_end = self.total;
        self.next_start = usize::MAX / 2;
        Ok(n)
    }

    /// One window starting at segment frame `start` with `n_real` real frames (padded to T by
    /// holding the last), the first `n_known` inpainted from the previous window; emits frames
    /// `[emit_from, emit_to)`.
    #[allow(clippy::too_many_arguments)]
    fn run<E>(
        &mut self,
        engine: &mut Engine,
        offsets: &[Vec3],
        start: usize,
        n_real: usize,
        n_known: usize,
        emit_from: usize,
        emit_to: usize,
        emit: &mut E,
    ) -> Result<()>
    where
        E: FnMut(usize, usize, &[Quat], &[Iso3], &Iso3),
    {
        let (t, f, p, d) = (self.t, self.f, self.p, self.d);
        if start < self.base || start + n_real > self.base + self.poses.len() || n_real == 0 {
            return Err(InferError::internal(format!(
                "window [{start}, {}) outside the buffered frames [{}, {})",
                start + n_real,
                self.base,
                self.base + self.poses.len()
            )));
        }
        let off = start - self.base;
        self.win_poses.clear();
        self.win_poses.extend_from_slice(&self.poses[off..off + n_real]);
        let last = self.win_poses[n_real - 1];
        self.win_poses.resize(t, last);
        let frame = head_features_into(&self.win_poses, hmd2_core::ENGINE_FPS as f32, &mut self.head)
            .ok_or_else(|| InferError::internal("head features of an empty window"))?;
        let pc_ok = p > 0 && self.pc_known[off..off + n_real].iter().all(|&k| k);
        if pc_ok {
            self.win_pc.clear();
            self.win_pc.extend_from_slice(&self.pc[off * p..(off + n_real) * p]);
            for _ in n_real..t {
                self.win_pc.extend_from_within((n_real - 1) * p..n_real * p);
            }
        }
        let image_ok = d > 0 && self.image_known[off..off + n_real].iter().all(|&k| k);
        if image_ok {
            self.win_image.clear();
            self.win_image.extend_from_slice(&self.image[off * d..(off + n_real) * d]);
            for _ in n_real..t {
                self.win_image.extend_from_within((n_real - 1) * d..n_real * d);
            }
        }
        let known = if n_known > 0 {
            let from = (start - self.prev_start) * f;
            for s in 0..self.k {
                let src = &self.prev_x0[s * t * f + from..s * t * f + from + n_known * f];
                let dst = &mut self.known[s * t * f..s * t * f + n_known * f];
                dst.copy_from_slice(src);
                reexpress_root(dst, f, self.prev_yaw, frame.yaw);
            }
            Some((self.known.as_slice(), n_known))
        } else {
            None
        };
        let cond = WindowConditions {
            head: &self.head,
            pc: pc_ok.then_some(self.win_pc.as_slice()),
            image: image_ok.then_some(self.win_image.as_slice()),
        };
        engine.run_window(&cond, known, &mut self.rngs, &mut self.out)?;
        let t_fk = Instant::now();
        let skeleton: &Skeleton = &engine.package().skeleton;
        for idx in emit_from..emit_to {
            let rel = idx - start;
            let head_pose = self.win_poses[rel.min(n_real - 1)];
            if self.mean {
                self.mean_row.fill(0.0);
                for s in 0..self.k {
                    let row = &self.out[s * t * f + rel * f..s * t * f + (rel + 1) * f];
                    self.mean_row.iter_mut().zip(row).for_each(|(m, &v)| *m += v);
                }
                let scale = 1.0 / self.k as f32;
                self.mean_row.iter_mut().for_each(|m| *m *= scale);
                decode_frame(
                    skeleton,
                    offsets,
                    &self.mean_row,
                    frame.yaw,
                    &head_pose,
                    &mut self.locals,
                    &mut self.globals,
                )?;
                emit(idx, 0, &self.locals, &self.globals, &head_pose);
                continue;
            }
            for s in 0..self.k {
                let row = &self.out[s * t * f + rel * f..s * t * f + (rel + 1) * f];
                decode_frame(skeleton, offsets, row, frame.yaw, &head_pose, &mut self.locals, &mut self.globals)?;
                emit(idx, s, &self.locals, &self.globals, &head_pose);
            }
        }
        let timings: &mut Timings = engine.timings_mut();
        timings.fk += t_fk.elapsed();
        timings.frames_out += (emit_to - emit_from) as u64;
        self.prev_x0.copy_from_slice(&self.out);
        self.prev_start = start;
        self.prev_yaw = frame.yaw;
        // Frames before this window's start are never needed again.
        let drop = start - self.base;
        if drop > 0 {
            self.poses.drain(..drop);
            if p > 0 {
                self.pc.drain(..drop * p);
                self.pc_known.drain(..drop);
            }
            if d > 0 {
                self.image.drain(..drop * d);
                self.image_known.drain(..drop);
            }
            self.base = start;
        }
        Ok(())
    }
}

/// Input of [`sample_sequence`].
#[derive(Debug, Clone, Copy)]
#[allow(non_snake_case)]
pub struct OfflineInput<'a> {
    /// The measured head at 60 Hz (`T_world_head = T_world_device · T_device_head`).
    pub T_world_head: &'a [Iso3],
    /// Scene points (world, m), already confidence-filtered; `None`/empty: no PC condition.
    pub points: Option<&'a [Vec3]>,
    /// Image embeddings at 60 Hz, `[N, D]` row-major, with D.
    pub image: Option<(&'a [f32], usize)>,
    /// The subject's bone offsets, used as they are. `None`: the package's mean offsets scaled to
    /// the wearer's stature — `height_m` when given, else estimated from the head and `points`,
    /// else the package's own ([`crate::stature`]).
    pub offsets: Option<&'a [Vec3]>,
    /// The wearer's stature (m), overriding the estimate (like OpenXR's
    /// `XR_META_body_tracking_calibration`); ignored when `offsets` are given.
    pub height_m: Option<f32>,
}

/// Settings of [`sample_sequence`] (steps, η, K and precision are the [`Engine`]'s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OfflineOptions {
    /// Requested latency h (clamped by [`effective_latency`]).
    pub latency: usize,
    /// Seed of the samples' noise (sample k uses ChaCha8 stream k of it).
    pub seed: u64,
    /// Lift feet below the floor onto it ([`hmd2_core::contact`]), the floor found in the points
    /// ([`hmd2_core::contact::floor_from_points`]). Only where the PC condition is used: a model
    /// without it does not see the scene.
    pub floor_contact: bool,
}

impl Default for OfflineOptions {
    fn default() -> Self {
        Self { latency: DEFAULT_OFFLINE_LATENCY, seed: 0, floor_contact: false }
    }
}

/// Result of [`sample_sequence`].
#[derive(Debug, Clone)]
pub struct OfflineOutput {
    /// One motion per sample (one in all with `mean_of_samples`): the package skeleton with the subject's offsets, 60 Hz, root
    /// translation and rotations from the stitched body.
    pub motions: Vec<Motion>,
    /// The latency used.
    pub latency: usize,
    /// Whether the PC condition was used (points given and the package has one).
    pub used_pc: bool,
    /// The floor found in the points and the feet lifted onto it, with
    /// [`OfflineOptions::floor_contact`].
    pub floor: Option<(f32, hmd2_core::contact::ContactStats)>,
    /// Time spent per stage in this call (the PC feature thread's included).
    pub timings: Timings,
    /// The stature the skeleton was made from, and where it came from ([`crate::stature`]).
    pub stature: StatureEstimate,
}

/// Frames voxelised and encoded per batch offline.
const PC_CHUNK: usize = 512;

/// Samples the body for a whole sequence (see the module docs for the windowing).
/// `progress(frames_done, frames_total)` is called after each window.
///
/// The PC features (voxel grids + encoder) are computed on a second thread with its own
/// PC-encoder session, overlapping the denoiser (docs/design.md §7: the second core runs the
/// pipeline); [`sample_sequence_single_thread`] does the same work inline, with identical results.
pub fn sample_sequence(
    engine: &mut Engine,
    input: &OfflineInput<'_>,
    options: &OfflineOptions,
    progress: impl FnMut(usize, usize),
) -> Result<OfflineOutput> {
    sample_sequence_impl(engine, input, options, true, progress)
}

/// [`sample_sequence`] with the PC features computed inline (one thread besides rayon's
/// voxelisation); for comparisons and constrained embedders.
pub fn sample_sequence_single_thread(
    engine: &mut Engine,
    input: &OfflineInput<'_>,
    options: &OfflineOptions,
    progress: impl FnMut(usize, usize),
) -> Result<OfflineOutput> {
    sample_sequence_impl(engine, input, options, false, progress)
}

fn sample_sequence_impl(
    engine: &mut Engine,
    input: &OfflineInput<'_>,
    options: &OfflineOptions,
    pipeline_pc: bool,
    mut progress: impl FnMut(usize, usize),
) -> Result<OfflineOutput> {
    let n = input.T_world_head.len();
    if n == 0 {
        return Err(InferError::invalid("OfflineInput::T_world_head", "the sequence has no frames"));
    }
    if let Some(i) = input.T_world_head.iter().position(|p| !p.is_finite()) {
        return Err(InferError::invalid("OfflineInput::T_world_head", format!("head pose of frame {i} is not finite")));
    }
    let skeleton = engine.skeleton().clone();
    let j = skeleton.len();
    // The wearer's skeleton: given offsets, else the stature override, else the estimate from the
    // head and all the points given (also for a model that does not use them as a condition).
    let (offsets, stature) =
        crate::stature::resolve(&skeleton, input.offsets, input.height_m, input.T_world_head, input.points)?;
    let d = engine.image_dim();
    let image = match input.image {
        Some((v, dim)) if d > 0 => {
            if dim != d || v.len() != n * d {
                return Err(InferError::invalid(
                    "OfflineInput::image",
                    format!("{} values of width {dim} for {n} frames; the package expects width {d}", v.len()),
                ));
            }
            Some(v)
        }
        _ => None,
    };
    let before = engine.timings();
    let points = input.points.filter(|p| !p.is_empty() && engine.pc_dim() > 0);
    let mut ar = Autoregressor::new(engine, options.latency, options.seed)?;
    let k = engine.outputs();
    let mut rots = vec![vec![Quat::IDENTITY; n * j]; k];
    let mut roots = vec![vec![Vec3::ZERO; n]; k];
    let root_offset = offsets[0];
    let mut emit = |idx: usize, s: usize, locals: &[Quat], globals: &[Iso3], _: &Iso3| {
        rots[s][idx * j..(idx + 1) * j].copy_from_slice(locals);
        roots[s][idx] = globals[0].translation - root_offset;
    };
    let p = engine.pc_dim();
    let poses = input.T_world_head;
    let package = engine.package().clone();
    let config = engine.session_config();
    let mut pc_times = (std::time::Duration::ZERO, std::time::Duration::ZERO);
    std::thread::scope(|scope| -> Result<()> {
        // PC features chunk by chunk, on a worker thread or inline. The worker stops at its
        // first error and drops its sender; the error itself comes back through `join`.
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<f32>>(2);
        let mut worker = match points {
            Some(pts) if pipeline_pc && n > PC_CHUNK => Some(scope.spawn(move || {
                let mut enc = crate::session::PcEncoderSession::new(&package, &config)?;
                let index = hmd2_voxel::SceneIndex::new(pts)?;
                let (mut tv, mut te) = (std::time::Duration::ZERO, std::time::Duration::ZERO);
                for chunk in poses.chunks(PC_CHUNK) {
                    let t0 = Instant::now();
                    let vox = index.voxelize_batch(chunk)?;
                    tv += t0.elapsed();
                    let t0 = Instant::now();
                    let mut feat = Vec::new();
                    enc.encode_into(&vox, &mut feat)?;
                    te += t0.elapsed();
                    if tx.send(feat).is_err() {
                        // The sampler stopped (its own error); nothing more to compute.
                        break;
                    }
                }
                Ok((tv, te))
            })),
            _ => {
                drop(tx);
                None
            }
        };
        let inline_index = match (points, &worker) {
            (Some(pts), None) => Some(hmd2_voxel::SceneIndex::new(pts)?),
            _ => None,
        };
        let mut feat: Vec<f32> = Vec::new();
        for i in 0..n {
            if points.is_some() && i % PC_CHUNK == 0 {
                let chunk = &poses[i..(i + PC_CHUNK).min(n)];
                feat = match &inline_index {
                    Some(index) => {
                        let t0 = Instant::now();
                        let vox = index.voxelize_batch(chunk)?;
                        engine.timings_mut().voxels += t0.elapsed();
                        let mut f = Vec::new();
                        engine.encode_pc(&vox, &mut f)?;
                        f
                    }
                    None => match rx.recv() {
                        Ok(f) => f,
                        Err(_) => return Err(worker_failure(worker.take())),
                    },
                };
            }
            let r = i % PC_CHUNK;
            let pcf = points.is_some().then(|| &feat[r * p..(r + 1) * p]);
            let im = image.map(|v| &v[i * d..(i + 1) * d]);
            ar.push_frame(poses[i], pcf, im)?;
            if ar.ready() {
                ar.run_ready(engine, &offsets, &mut emit)?;
                progress(ar.emitted(), n);
            }
        }
        ar.flush(engine, &offsets, &mut emit)?;
        drop(rx);
        if let Some(w) = worker {
            pc_times = join_worker(w)?;
        }
        Ok(())
    })?;
    progress(n, n);
    let mut motions = rots
        .into_iter()
        .zip(roots)
        .map(|(r, t)| Motion::new(skeleton.clone(), offsets.clone(), hmd2_core::ENGINE_FPS, r, t))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let floor_z =
        points.filter(|_| options.floor_contact).and_then(|p| hmd2_core::contact::floor_from_points(p, poses));
    let floor = match floor_z {
        Some(z) => {
            let mut total = hmd2_core::contact::ContactStats::default();
            for m in &mut motions {
                let s = hmd2_core::contact::lift_feet_to_floor(m, z)?;
                total.lifted += s.lifted;
                total.max_lift_m = total.max_lift_m.max(s.max_lift_m);
            }
            Some((z, total))
        }
        None => None,
    };
    let after = engine.timings();
    Ok(OfflineOutput {
        motions,
        latency: ar.latency(),
        used_pc: points.is_some(),
        floor,
        timings: Timings {
            voxels: after.voxels - before.voxels + pc_times.0,
            pc_encoder: after.pc_encoder - before.pc_encoder + pc_times.1,
            denoiser: after.denoiser - before.denoiser,
            scheduler: after.scheduler - before.scheduler,
            fk: after.fk - before.fk,
            windows: after.windows - before.windows,
            denoiser_calls: after.denoiser_calls - before.denoiser_calls,
            frames_out: after.frames_out - before.frames_out,
        },
        stature,
    })
}

type PcTimes = (std::time::Duration, std::time::Duration);

/// The result of the PC feature thread: its own error as [`InferError::Worker`], a panic as
/// [`InferError::WorkerPanicked`].
fn join_worker(w: std::thread::ScopedJoinHandle<'_, Result<PcTimes>>) -> Result<PcTimes> {
    match w.join() {
        Ok(Ok(times)) => Ok(times),
        Ok(Err(e)) => Err(InferError::Worker { source: Box::new(e) }),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".into());
            Err(InferError::WorkerPanicked(msg))
        }
    }
}

/// Why the PC feature thread stopped sending before the last chunk.
fn worker_failure(w: Option<std::thread::ScopedJoinHandle<'_, Result<PcTimes>>>) -> InferError {
    match w.map(join_worker) {
        Some(Err(e)) => e,
        Some(Ok(_)) => InferError::internal("the PC feature thread finished before sending every chunk"),
        None => InferError::internal("PC features expected from a worker thread that was not started"),
    }
}
