//! The engine: a package's sessions plus the per-window computation shared by the offline
//! sampler and the streaming tracker — one window of DDIM with inpainting (or one regressor
//! call), and decoding a window's output to stitched global joint transforms.

use std::time::{Duration, Instant};

use glam::{Quat, Vec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use hmd2_core::kinematics::{forward_kinematics_into, stitch_to_head};
use hmd2_core::rotation::quat_from_rot6d;
use hmd2_core::{Iso3, Skeleton};

use crate::error::{InferError, Result};
use crate::package::{ModelKind, ModelPackage, Precision};
use crate::runtime::SessionConfig;
use crate::schedule::DdimSchedule;
use crate::session::{DenoiserSession, PcEncoderSession, RegressorSession};

/// How an [`Engine`] runs a package.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineOptions {
    /// Which denoiser graph (fp32 / int8 / the manifest's default).
    pub precision: Precision,
    /// DDIM steps S (`None`: the manifest's `defaults.steps`).
    pub steps: Option<usize>,
    /// DDIM η (`None`: the manifest's `defaults.eta`; 0 = deterministic given the initial noise).
    pub eta: Option<f64>,
    /// Samples K drawn together (one batch of K rows per denoiser call).
    pub samples: usize,
    /// Emit one body per frame, the mean of the K samples (their 6D rotations averaged before
    /// decoding: an estimate of the posterior mean), instead of K bodies. Each sample still
    /// inpaints from its own previous window, so the K chains are those of `false`.
    pub mean_of_samples: bool,
    /// Use the PC condition when the package has one (false: always the null feature).
    pub use_pc: bool,
    /// Classifier-free guidance weight w on the PC condition (`None`: the manifest's
    /// `defaults.guidance`, 1 when absent): x̂0 = x̂0(∅) + w·(x̂0(pc) − x̂0(∅)). w = 1 is plain
    /// conditional sampling (one denoiser call per step); w ≠ 1 costs a second call per step.
    pub guidance: Option<f32>,
    /// Scale of the initial noise x_T (`None`: the manifest's `defaults.temperature`, 1 when
    /// absent). Below 1 trades diversity for lower position error; 1 is the model's distribution.
    pub temperature: Option<f32>,
    /// How the ONNX sessions are built (threads, execution provider).
    pub session: SessionConfig,
}

impl Default for EngineOptions {
    fn default() -> Self {
        Self {
            precision: Precision::Auto,
            steps: None,
            eta: None,
            samples: 1,
            mean_of_samples: false,
            use_pc: true,
            guidance: None,
            temperature: None,
            session: SessionConfig::default(),
        }
    }
}

/// Wall time spent per stage (summed since the engine was made or [`Engine::reset_timings`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// Voxel grids (hmd2-voxel).
    pub voxels: Duration,
    /// PC encoder calls.
    pub pc_encoder: Duration,
    /// Denoiser (or regressor) calls.
    pub denoiser: Duration,
    /// DDIM arithmetic, noise and inpainting.
    pub scheduler: Duration,
    /// Decoding, FK and stitching.
    pub fk: Duration,
    /// Windows run.
    pub windows: u64,
    /// Denoiser (or regressor) calls (two per DDIM step with classifier-free guidance).
    pub denoiser_calls: u64,
    /// Body frames decoded (per sample).
    pub frames_out: u64,
}

enum Model {
    Diffusion { denoiser: Box<DenoiserSession>, schedule: DdimSchedule },
    Regressor { session: RegressorSession, out: Vec<f32> },
}

internal! {
/// The conditions of one window (raw features; the graphs normalise).
#[derive(Debug, Clone, Copy)]
struct WindowConditions<'a> {
    /// `[T, 18]` head features in the window's canonical frame.
    pub head: &'a [f32],
    /// `[T, P]` PC features, `None` when unknown (the null feature is used).
    pub pc: Option<&'a [f32]>,
    /// `[T, D]` image embeddings, `None` when absent.
    pub image: Option<&'a [f32]>,
}
}

/// A package's sessions and scratch buffers.
pub struct Engine {
    package: ModelPackage,
    model: Model,
    pc_encoder: Option<PcEncoderSession>,
    samples: usize,
    mean_of_samples: bool,
    steps: usize,
    use_pc: bool,
    guidance: f32,
    temperature: f32,
    session: SessionConfig,
    x: Vec<f32>,
    x0: Vec<f32>,
    /// x̂0 of the unconditional call (classifier-free guidance only; empty otherwise).
    x0_uncond: Vec<f32>,
    noise: Vec<f32>,
    timings: Timings,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("package", &self.package.manifest.name)
            .field("samples", &self.samples)
            .field("steps", &self.steps)
            .finish()
    }
}

/// Checks a number of samples K before any work: at least 1, at most
/// [`Limits::max_samples`](hmd2_core::io::limits::Limits::max_samples) in force (memory grows with
/// K × frames; `--samples 10000` once aborted at 2.65 GB on the 11 s sample).
pub fn check_samples(samples: usize) -> Result<()> {
    if samples == 0 {
        return Err(InferError::invalid("EngineOptions::samples", "must be at least 1"));
    }
    let max = hmd2_core::io::limits::limits().max_samples;
    if samples > max {
        return Err(InferError::Limit {
            what: "samples".into(),
            value: samples,
            max,
            limit: "max_samples",
            option: "max-samples",
        });
    }
    Ok(())
}

impl Engine {
    /// Opens the package's sessions.
    pub fn new(package: ModelPackage, options: &EngineOptions) -> Result<Self> {
        check_samples(options.samples)?;
        let m = &package.manifest;
        let (model, steps) = match package.kind {
            ModelKind::Diffusion => {
                let steps = options.steps.unwrap_or(m.defaults.steps);
                let eta = options.eta.unwrap_or(m.defaults.eta);
                let sched = m.schedule.as_ref().ok_or_else(|| InferError::package(&package.dir, "no schedule"))?;
                let schedule = DdimSchedule::new(&sched.alphas_cumprod, steps, eta)?;
                let graph = package.denoiser_graph(options.precision)?;
                let denoiser = DenoiserSession::new(&package, graph, options.samples, &options.session)?;
                (Model::Diffusion { denoiser: Box::new(denoiser), schedule }, steps)
            }
            ModelKind::Regressor => {
                (Model::Regressor { session: RegressorSession::new(&package, &options.session)?, out: Vec::new() }, 1)
            }
            ModelKind::MotionEncoder => {
                return Err(InferError::package(
                    &package.dir,
                    "a motion encoder is not a body model (open it with MotionEncoder)",
                ))
            }
        };
        let pc_encoder =
            if package.pc_dim() > 0 { Some(PcEncoderSession::new(&package, &options.session)?) } else { None };
        let n = options.samples * package.window() * package.motion_dim();
        let guidance = options.guidance.unwrap_or(m.defaults.guidance);
        let temperature = options.temperature.unwrap_or(m.defaults.temperature);
        if !(guidance.is_finite() && temperature.is_finite() && temperature >= 0.0) {
            return Err(InferError::invalid(
                "EngineOptions::guidance/temperature",
                format!("guidance {guidance} must be finite and temperature {temperature} finite and ≥ 0"),
            ));
        }
        let guided = guidance != 1.0 && package.pc_dim() > 0 && options.use_pc;
        Ok(Self {
            model,
            pc_encoder,
            samples: options.samples,
            mean_of_samples: options.mean_of_samples,
            steps,
            use_pc: options.use_pc,
            guidance,
            temperature,
            session: options.session,
            x: vec![0.0; n],
            x0: vec![0.0; n],
            x0_uncond: if guided { vec![0.0; n] } else { Vec::new() },
            noise: vec![0.0; n],
            timings: Timings::default(),
            package,
        })
    }

    /// The package the engine runs.
    pub fn package(&self) -> &ModelPackage {
        &self.package
    }

    /// The package's skeleton (joints, parents, mean bone offsets).
    pub fn skeleton(&self) -> &Skeleton {
        &self.package.skeleton
    }

    /// Samples K per window.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Whether the K samples are emitted as their mean (one body per frame).
    pub fn mean_of_samples(&self) -> bool {
        self.mean_of_samples
    }

    /// Bodies emitted per frame: 1 with [`EngineOptions::mean_of_samples`], else K.
    pub fn outputs(&self) -> usize {
        if self.mean_of_samples {
            1
        } else {
            self.samples
        }
    }

    /// DDIM steps S (1 for a regressor).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The classifier-free guidance weight in use (1: none).
    pub fn guidance(&self) -> f32 {
        self.guidance
    }

    /// The initial-noise scale in use (1: the model's distribution).
    pub fn temperature(&self) -> f32 {
        self.temperature
    }

    /// Window length T (frames).
    pub fn window(&self) -> usize {
        self.package.window()
    }

    /// Motion values per frame F (6 × joints).
    pub fn motion_dim(&self) -> usize {
        self.package.motion_dim()
    }

    /// PC feature width used (0 when the package has no PC condition or it is switched off).
    pub fn pc_dim(&self) -> usize {
        if self.use_pc {
            self.package.pc_dim()
        } else {
            0
        }
    }

    /// Image-embedding width D (0 when the package has no image condition).
    pub fn image_dim(&self) -> usize {
        self.package.image_dim()
    }

    /// The denoiser graph in use (`denoiser`, `denoiser_int8`, or `regressor`).
    pub fn graph(&self) -> &'static str {
        match &self.model {
            Model::Diffusion { denoiser, .. } => denoiser.graph(),
            Model::Regressor { .. } => "regressor",
        }
    }

    /// The session settings the engine was made with.
    pub fn session_config(&self) -> SessionConfig {
        self.session
    }

    /// Time spent per stage since the engine was made or [`Self::reset_timings`].
    pub fn timings(&self) -> Timings {
        self.timings
    }

    /// Sets every timing and counter back to zero.
    pub fn reset_timings(&mut self) {
        self.timings = Timings::default();
    }

    pub(crate) fn timings_mut(&mut self) -> &mut Timings {
        &mut self.timings
    }

    internal! {
    /// PC features of voxel grids (`N × 1000` → `out`, `N × P`).
    fn encode_pc(&mut self, voxels: &[f32], out: &mut Vec<f32>) -> Result<()> {
        let enc = self
            .pc_encoder
            .as_mut()
            .ok_or_else(|| InferError::invalid("encode_pc", "the package has no PC encoder"))?;
        let t0 = Instant::now();
        let r = enc.encode_into(voxels, out);
        self.timings.pc_encoder += t0.elapsed();
        r
    }
    }

    internal! {
    /// Runs one window for all K samples into `out` (`K × T × F`, the window's canonical frame).
    ///
    /// `known` = (`K × T × F` values, n): the first n frames of every sample are known and their
    /// x̂0 is replaced by the known values at every reverse step (inpainting). `rngs` (one per
    /// sample) draw the initial noise and, with η > 0, the per-step noise.
    fn run_window(
        &mut self,
        cond: &WindowConditions<'_>,
        known: Option<(&[f32], usize)>,
        rngs: &mut [ChaCha8Rng],
        out: &mut [f32],
    ) -> Result<()> {
        let (t, f, k) = (self.window(), self.motion_dim(), self.samples);
        let row = t * f;
        if out.len() != k * row || rngs.len() != k {
            return Err(InferError::invalid(
                "run_window",
                format!(
                    "output holds {} values and {} generators for K={k}, T={t}, F={f}",
                    out.len(),
                    rngs.len()
                ),
            ));
        }
        if let Some((kv, n)) = known {
            if kv.len() != k * row || n > t {
                return Err(InferError::invalid(
                    "run_window",
                    format!("{} known values, {n} known frames for K={k}, T={t}, F={f}", kv.len()),
                ));
            }
        }
        let pc = if self.use_pc { cond.pc } else { None };
        self.timings.windows += 1;
        match &mut self.model {
            Model::Regressor { session, out: buf } => {
                let t0 = Instant::now();
                session.run_into(cond.head, t, buf)?;
                self.timings.denoiser += t0.elapsed();
                self.timings.denoiser_calls += 1;
                for o in out.chunks_exact_mut(row) {
                    o.copy_from_slice(&buf[..row]);
                }
                Ok(())
            }
            Model::Diffusion { denoiser, schedule } => {
                denoiser.set_conditions(cond.head, pc, pc.is_some(), cond.image, cond.image.is_some())?;
                let ts = Instant::now();
                for (r, x) in rngs.iter_mut().zip(self.x.chunks_exact_mut(row)) {
                    fill_normal(r, x);
                    if self.temperature != 1.0 {
                        x.iter_mut().for_each(|v| *v *= self.temperature);
                    }
                }
                let guided = pc.is_some() && !self.x0_uncond.is_empty();
                let mut sched_time = ts.elapsed();
                for i in 0..schedule.len() {
                    let c = *schedule.step_coefficients(i);
                    let t0 = Instant::now();
                    denoiser.step(&self.x, c.t as f32, &mut self.x0)?;
                    self.timings.denoiser_calls += 1;
                    if guided {
                        denoiser.set_pc_keep(false)?;
                        denoiser.step(&self.x, c.t as f32, &mut self.x0_uncond)?;
                        denoiser.set_pc_keep(true)?;
                        self.timings.denoiser_calls += 1;
                        let w = self.guidance;
                        for (x0, u) in self.x0.iter_mut().zip(&self.x0_uncond) {
                            *x0 = u + w * (*x0 - u);
                        }
                    }
                    self.timings.denoiser += t0.elapsed();
                    let ts = Instant::now();
                    if let Some((kv, n)) = known {
                        for (x0, kn) in self.x0.chunks_exact_mut(row).zip(kv.chunks_exact(row)) {
                            x0[..n * f].copy_from_slice(&kn[..n * f]);
                        }
                    }
                    let noise = if schedule.needs_noise(i) {
                        for (r, z) in rngs.iter_mut().zip(self.noise.chunks_exact_mut(row)) {
                            fill_normal(r, z);
                        }
                        Some(self.noise.as_slice())
                    } else {
                        None
                    };
                    schedule.step(i, &mut self.x, &self.x0, noise);
                    sched_time += ts.elapsed();
                }
                self.timings.scheduler += sched_time;
                out.copy_from_slice(&self.x);
                Ok(())
            }
        }
    }
    }
}

internal! {
/// The per-sample random generators of a seed: sample k uses ChaCha8 stream k of `seed`, so a
/// sample's draws do not depend on K.
fn sample_rngs(seed: u64, samples: usize) -> Vec<ChaCha8Rng> {
    (0..samples)
        .map(|k| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(k as u64);
            r
        })
        .collect()
}
}

fn fill_normal(r: &mut ChaCha8Rng, out: &mut [f32]) {
    for v in out {
        *v = StandardNormal.sample(r);
    }
}

/// Rewrites the root's 6D of `frames` rows (`F` values each) from a window whose canonical yaw is
/// `yaw_from` to one whose yaw is `yaw_to`: `R_root_to = Rz(−yaw_to) · Rz(yaw_from) · R_root_from`
/// (both 6D columns rotate about Z; the other joints' local rotations do not change).
pub(crate) fn reexpress_root(rows: &mut [f32], motion_dim: usize, yaw_from: f32, yaw_to: f32) {
    let (s, c) = (yaw_from - yaw_to).sin_cos();
    for r in rows.chunks_exact_mut(motion_dim) {
        for col in [0, 3] {
            let (x, y) = (r[col], r[col + 1]);
            r[col] = c * x - s * y;
            r[col + 1] = s * x + c * y;
        }
    }
}

internal! {
/// Decodes one frame of model output (`F` = 6 × J values, root in the canonical frame of a window
/// with heading `yaw`) into local rotations (root in the world), runs FK with a zero root
/// translation and stitches the body to the measured head `T_world_head`. `locals` and `globals`
/// are resized to J.
#[allow(non_snake_case)]
fn decode_frame(
    skeleton: &Skeleton,
    offsets: &[Vec3],
    row: &[f32],
    yaw: f32,
    T_world_head: &Iso3,
    locals: &mut Vec<Quat>,
    globals: &mut Vec<Iso3>,
) -> Result<()> {
    let j = skeleton.len();
    if row.len() != 6 * j {
        return Err(InferError::invalid("decode_frame", format!("{} motion values for {j} joints", row.len())));
    }
    locals.clear();
    for c in row.chunks_exact(6) {
        let r6: [f32; 6] = [c[0], c[1], c[2], c[3], c[4], c[5]];
        locals.push(quat_from_rot6d(&r6));
    }
    locals[0] = (Quat::from_rotation_z(yaw) * locals[0]).normalize();
    globals.clear();
    globals.resize(j, Iso3::IDENTITY);
    forward_kinematics_into(skeleton, offsets, locals, Vec3::ZERO, globals)?;
    stitch_to_head(skeleton, offsets, locals, globals, T_world_head)?;
    Ok(())
}
}

#[cfg(test)]
mod tests {
    use super::*;
    use hmd2_core::rotation::{mat3_from_rot6d, rot6d_from_quat};

    #[test]
    fn reexpressed_root_is_the_same_world_rotation() {
        let r_world = Quat::from_rotation_z(0.4) * Quat::from_rotation_x(0.3);
        let (ya, yb) = (1.1f32, -0.7f32);
        let mut row = vec![0.0; 12];
        row[..6].copy_from_slice(&rot6d_from_quat(Quat::from_rotation_z(-ya) * r_world));
        row[6..].copy_from_slice(&rot6d_from_quat(Quat::from_rotation_y(0.2)));
        let other = row[6..].to_vec();
        reexpress_root(&mut row, 12, ya, yb);
        let r6: [f32; 6] = row[..6].try_into().unwrap();
        let back = Quat::from_rotation_z(yb) * Quat::from_mat3(&mat3_from_rot6d(&r6));
        assert!(hmd2_core::rotation::angle_between_rad(back, r_world) < 1e-5);
        assert_eq!(&row[6..], &other[..]);
    }

    #[test]
    fn decoded_frame_is_stitched_to_the_head() {
        let skel = Skeleton::xsens23();
        let offsets = skel.rest_offsets();
        let mut row = Vec::new();
        for j in 0..skel.len() {
            let q = if j == 0 { Quat::from_rotation_z(0.2) } else { Quat::from_rotation_x(0.05 * j as f32) };
            row.extend_from_slice(&rot6d_from_quat(q));
        }
        #[allow(non_snake_case)]
        let T_world_head = Iso3::new(Quat::from_rotation_z(1.0), Vec3::new(3.0, -1.0, 1.6));
        let (mut l, mut g) = (Vec::new(), Vec::new());
        decode_frame(&skel, &offsets, &row, 0.5, &T_world_head, &mut l, &mut g).unwrap();
        let h = skel.head();
        assert!((g[h].translation - T_world_head.translation).length() < 1e-5);
        assert!(hmd2_core::rotation::angle_between_rad(g[h].rotation, T_world_head.rotation) < 1e-4);
        // Root world rotation = Rz(yaw) · canonical root rotation.
        assert!(hmd2_core::rotation::angle_between_rad(g[0].rotation, Quat::from_rotation_z(0.7)) < 1e-4);
    }
}
