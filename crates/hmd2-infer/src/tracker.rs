//! The streaming tracker: the XR embedding of the engine.
//!
//! Feed head samples as they come ([`Tracker::push`]: timestamp, `T_world_device`, tracking
//! quality, optional image embedding) and scene points as SLAM finds them
//! ([`Tracker::add_points`]); finalised body frames come out as they become available
//! ([`Tracker::drain`]), and [`Tracker::pose_at`] answers "what is the body at this display
//! time?" for rendering.
//!
//! ## What happens to the input
//! - **Resampling.** Samples may come at any rate, irregularly, with drops. The tracker keeps its
//!   own 60 Hz clock from the first good sample of a segment and interpolates the head between
//!   the two samples around each tick (position linear, rotation slerp). A sample whose time is not
//!   after the previous one is ignored (counted in [`TrackerStats::out_of_order`]).
//! - **Tracking loss.** A sample with `quality < min_quality` or a non-finite pose is not used.
//!   When no good sample has come for more than `max_gap_s` (default 0.25 s), the segment ends:
//!   its pending frames are finalised by the end-of-segment rule of [`crate::sampler`], and the next
//!   good sample starts a new segment (a new window 0, so body output resumes T frames later).
//!   Shorter gaps are interpolated over.
//! - **Reset** ([`Tracker::reset`]) drops the segment and everything queued without finalising
//!   (a new session, a relocalisation into another map); points are kept ([`Tracker::clear_points`]
//!   forgets them).
//! - **Points over time**: see [`crate::scene`]; a window uses the PC condition only when every
//!   one of its frames had points when it was voxelised.
//! - **The wearer's skeleton** ([`crate::stature`]): given offsets ([`TrackerConfig::offsets`])
//!   or a stature ([`TrackerConfig::height_m`]) fix it at the start. Otherwise the tracker starts
//!   with the package's mean skeleton ([`StatureSource::Default`]) and estimates the stature from
//!   the head heights of the upright frames seen so far and the points held, at the first window
//!   after each second of frames; it adopts an estimate (and scales the mean offsets to it) when
//!   the first one can be made (≥ 60 upright frames and a floor in the points) and afterwards
//!   only when it moves by
//!   more than 1 cm or half its uncertainty, whichever is more. Each change increments
//!   [`Tracker::skeleton_version`]; [`Tracker::stature`] and [`PoseReader::stature`] read the
//!   current estimate. Frames finalised after a change use the new offsets.
//! - **Windows** run every h new frames (the latency, default the package's `defaults.latency`)
//!   and emit their last h frames; the first window rule is in [`crate::sampler`]. The result for
//!   a given input and seed is the same as the offline sampler's on the same 60 Hz frames.
//!
//! ## Output and frames
//! [`BodyFrame`]: global joint transforms `T_world_joint` of the package skeleton
//! ([`Tracker::skeleton`]), stitched to the measured head, in metres, in the SLAM world (Z up,
//! gravity-aligned). **OpenXR** uses Y up (right-handed, −Z forward for views): a point or pose
//! goes from hmd2's world to an OpenXR reference space whose Y is hmd2's Z with
//! `T_xr_world = Rx(−90°)`, i.e. `(x, y, z)_xr = (x, z, −y)`; for poses `T_xr_joint = T_xr_world ·
//! T_world_joint` (quaternion: `q_xr = q(Rx(−90°)) · q`). Add the application's own offset between
//! the SLAM world and its reference space.
//!
//! ## Memory
//! Bounded over hours: the window buffers hold at most T + h frames; finalised frames wait in a
//! queue of at most `max_queued_frames` (oldest dropped, counted); the pose history keeps
//! `history_s`; the scene keeps at most `scene.max_points` points; the feeder channel is bounded.
//! A pushed sample that completes no window allocates nothing on the Rust heap: the frame's
//! voxel grid goes into a preallocated buffer, and the PC encoder runs once per window over the
//! grids of the frames the window adds (`tests/alloc.rs` counts it). Windows, scene-index
//! rebuilds and finalised frames do allocate.
//!
//! ## Threads
//! A [`Tracker`] is `Send` but not `Sync`: **one thread owns it** (the inference thread) and calls
//! `push`/`pump`/`drain`. Other threads feed it through a [`TrackerFeeder`] (`Clone + Send + Sync`,
//! a bounded channel; the owner applies what was sent at its next [`Tracker::pump`] or `push`), and
//! read poses through a [`PoseReader`] (`Clone + Send + Sync`; a mutex held only to copy a few
//! frames), e.g. from the render thread at display time.
//!
//! ## Example
//! ```
//! # fn main() -> hmd2_infer::Result<()> {
//! # if std::env::var_os(hmd2_infer::runtime::ORT_DYLIB_ENV).is_none() {
//! #     let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv");
//! #     if let Some(lib) = hmd2_infer::runtime::find_in_venv(&venv) {
//! #         hmd2_infer::runtime::set_library_path(lib)?;
//! #     }
//! # }
//! use hmd2_infer::tracker::{HeadSample, Tracker, TrackerConfig};
//! use hmd2_infer::{Engine, EngineOptions, ModelPackage};
//!
//! let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny-diffusion");
//! let engine = Engine::new(ModelPackage::open(&dir)?, &EngineOptions::default())?;
//! let mut tracker = Tracker::new(engine, TrackerConfig { latency: Some(10), ..Default::default() })?;
//! // Two seconds of standing still at 1.6 m, sampled at 90 Hz (the tracker resamples to 60 Hz).
//! let pose = hmd2_core::Iso3::new(glam::Quat::IDENTITY, glam::Vec3::new(0.0, 0.0, 1.6));
//! let mut bodies = Vec::new();
//! for i in 0..180 {
//!     tracker.push(HeadSample::new(i as f64 / 90.0, pose))?;
//!     tracker.drain_into(&mut bodies);
//! }
//! tracker.flush()?;
//! tracker.drain_into(&mut bodies);
//! assert_eq!(bodies.len(), 120); // one body per 60 Hz frame
//! let head = tracker.skeleton().head();
//! assert!(bodies[0].T_world_joint[head].translation.distance(bodies[0].T_world_head.translation) < 1e-4);
//! // The render thread asks for the body at its display time.
//! let now = tracker.pose_at(1.5)?.expect("frames are finalised");
//! assert_eq!(now.T_world_joint.len(), tracker.skeleton().len());
//! # Ok(())
//! # }
//! ```

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use glam::{Quat, Vec3};

use hmd2_core::kinematics::{forward_kinematics_into, stitch_to_head};
use hmd2_core::resample::slerp_shortest;
use hmd2_core::{Iso3, Skeleton};

use crate::engine::Engine;
use crate::error::{InferError, Result};
use crate::sampler::{Autoregressor, BodyFrame, BufferSizes};
use crate::scene::{LiveScene, SceneConfig};
use crate::stature::{self, LiveStature, StatureEstimate, StatureSource};

/// One head sample.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)]
pub struct HeadSample {
    /// Seconds on the caller's clock (monotonic; any origin).
    pub time_s: f64,
    /// The device pose in the SLAM world (Aria's `T_world_device`).
    pub T_world_device: Iso3,
    /// Tracking quality in [0, 1] (Aria's `quality_score`; 1.0 when unknown).
    pub quality: f32,
    /// An image embedding for this time (package `image_dim` values), if any.
    pub image_embedding: Option<Vec<f32>>,
}

impl HeadSample {
    /// A sample of full quality without an image embedding.
    #[allow(non_snake_case)]
    pub fn new(time_s: f64, T_world_device: Iso3) -> Self {
        Self { time_s, T_world_device, quality: 1.0, image_embedding: None }
    }
}

/// Settings of a [`Tracker`].
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)]
pub struct TrackerConfig {
    /// Latency h in frames (`None`: the package's `defaults.latency`).
    pub latency: Option<usize>,
    /// Seed of the sample's noise (a run is deterministic for a given seed).
    pub seed: u64,
    /// Device→head calibration (default [`hmd2_core::calibration::default_T_device_head`]).
    pub T_device_head: Iso3,
    /// The subject's bone offsets (default: the package's mean offsets scaled to the wearer's
    /// stature, see the module docs).
    pub offsets: Option<Vec<Vec3>>,
    /// The wearer's stature (m), overriding the estimate; ignored when `offsets` are given.
    pub height_m: Option<f32>,
    /// Samples below this quality count as tracking loss.
    pub min_quality: f32,
    /// Gaps longer than this (s) end a segment.
    pub max_gap_s: f64,
    /// Finalised frames waiting for [`Tracker::drain`] (oldest dropped beyond).
    pub max_queued_frames: usize,
    /// Finalised frames kept for [`Tracker::pose_at`] (s).
    pub history_s: f64,
    /// Capacity of the feeder channel (messages).
    pub channel_capacity: usize,
    /// How scene points are kept and indexed.
    pub scene: SceneConfig,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            latency: None,
            seed: 0,
            T_device_head: hmd2_core::calibration::default_T_device_head(),
            offsets: None,
            height_m: None,
            min_quality: 0.3,
            max_gap_s: 0.25,
            max_queued_frames: 1200,
            history_s: 2.0,
            channel_capacity: 4096,
            scene: SceneConfig::default(),
        }
    }
}

/// Counters of a [`Tracker`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrackerStats {
    /// Head samples received.
    pub samples: u64,
    /// Samples ignored because their time was not after the previous one (or not finite).
    pub out_of_order: u64,
    /// Samples below `min_quality` or with a non-finite pose.
    pub low_quality: u64,
    /// Tracking segments started.
    pub segments: u64,
    /// 60 Hz frames made from the samples.
    pub ticks: u64,
    /// Body frames finalised.
    pub frames_out: u64,
    /// Finalised frames dropped from a full queue (not drained in time).
    pub dropped_frames: u64,
    /// Calls of [`Tracker::reset`].
    pub resets: u64,
    /// Messages a [`TrackerFeeder`] dropped because the channel was full.
    pub feeder_dropped: u64,
    /// Scene points held.
    pub scene_points: usize,
    /// Rebuilds of the scene's voxel index.
    pub scene_rebuilds: u64,
}

/// Buffer sizes (memory checks of the soak test).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Footprint {
    /// The window buffers.
    pub window: BufferSizes,
    /// Frames waiting for the next window (at most T).
    pub pending: usize,
    /// Finalised frames waiting for [`Tracker::drain`].
    pub queued: usize,
    /// Finalised frames kept for [`Tracker::pose_at`].
    pub history: usize,
    /// Measured heads kept for [`Tracker::pose_at`].
    pub head_history: usize,
    /// Scene points held.
    pub scene_points: usize,
    /// Cells of the scene's dedup set.
    pub scene_cells: usize,
}

/// What the display-time query returns.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)]
pub struct BodyPose {
    /// The time the pose is for (the query's, or the first finalised frame's when earlier).
    pub time_s: f64,
    /// Global joint transforms (m, Z-up world).
    pub T_world_joint: Vec<Iso3>,
    /// 0 when interpolated between finalised frames; otherwise how far (s) `time_s` is past the
    /// newest finalised frame, whose pose was re-stitched to the newest measured head.
    pub extrapolated_s: f64,
}

enum Message {
    Sample(HeadSample),
    Points(Vec<Vec3>),
}

/// Sends samples and points to a [`Tracker`] from any thread.
#[derive(Clone)]
pub struct TrackerFeeder {
    tx: SyncSender<Message>,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for TrackerFeeder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrackerFeeder").finish()
    }
}

impl TrackerFeeder {
    /// Queues a head sample; `false` when the channel is full (the sample is dropped and counted)
    /// or the tracker is gone.
    pub fn push(&self, sample: HeadSample) -> bool {
        self.send(Message::Sample(sample))
    }

    /// Queues scene points.
    pub fn add_points(&self, points: Vec<Vec3>) -> bool {
        self.send(Message::Points(points))
    }

    fn send(&self, m: Message) -> bool {
        match self.tx.try_send(m) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }
}

#[derive(Debug)]
struct History {
    frames: VecDeque<(f64, Vec<Iso3>, Vec<Quat>)>,
    heads: VecDeque<(f64, Iso3)>,
    /// The bone offsets in use and the stature they come from, with the number of changes.
    offsets: Arc<Vec<Vec3>>,
    stature: StatureEstimate,
    skeleton_version: u64,
}

/// Locks the pose history. Every critical section only pushes, pops or clears whole entries (or
/// reads), so a thread that panicked while holding the lock cannot have left the history
/// half-updated: a poisoned lock is taken over with the data as it is.
fn lock(history: &Mutex<History>) -> MutexGuard<'_, History> {
    history.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Reads the latest body from any thread (see [`Tracker::pose_reader`]).
#[derive(Clone)]
pub struct PoseReader {
    history: Arc<Mutex<History>>,
    skeleton: Arc<Skeleton>,
}

impl std::fmt::Debug for PoseReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseReader").finish()
    }
}

/// What [`PoseReader::pose_at`] copies out of the history under the lock.
enum Snapshot {
    Pose(BodyPose),
    /// Past the newest finalised frame (its time and local rotations) at a measured head.
    Restitch {
        t_last: f64,
        locals: Vec<Quat>,
        head: Iso3,
        offsets: Arc<Vec<Vec3>>,
    },
}

impl PoseReader {
    /// The body at `display_time_s` (see [`Tracker::pose_at`]).
    pub fn pose_at(&self, display_time_s: f64) -> Result<Option<BodyPose>> {
        let snapshot = {
            let h = lock(&self.history);
            let frames = &h.frames;
            let Some((t_last, _, l_last)) = frames.back() else { return Ok(None) };
            if display_time_s <= *t_last {
                let i = frames.partition_point(|f| f.0 <= display_time_s);
                if i == 0 {
                    let (t, g, _) = &frames[0];
                    Snapshot::Pose(BodyPose { time_s: *t, T_world_joint: g.clone(), extrapolated_s: 0.0 })
                } else {
                    let (ta, ga, _) = &frames[i - 1];
                    let (tb, gb, _) = &frames[i.min(frames.len() - 1)];
                    let a = if tb > ta { ((display_time_s - ta) / (tb - ta)) as f32 } else { 0.0 };
                    let g = ga
                        .iter()
                        .zip(gb)
                        .map(|(x, y)| {
                            Iso3::new(slerp_shortest(x.rotation, y.rotation, a), x.translation.lerp(y.translation, a))
                        })
                        .collect();
                    Snapshot::Pose(BodyPose { time_s: display_time_s, T_world_joint: g, extrapolated_s: 0.0 })
                }
            } else {
                match head_at(&h.heads, display_time_s) {
                    Some(head) => {
                        Snapshot::Restitch { t_last: *t_last, locals: l_last.clone(), head, offsets: h.offsets.clone() }
                    }
                    None => return Ok(None),
                }
            }
        };
        match snapshot {
            Snapshot::Pose(p) => Ok(Some(p)),
            // Past the newest finalised frame: its pose, stitched to the measured head at that time.
            Snapshot::Restitch { t_last, mut locals, head, offsets } => {
                let mut globals = vec![Iso3::IDENTITY; locals.len()];
                forward_kinematics_into(&self.skeleton, &offsets, &locals, Vec3::ZERO, &mut globals)?;
                stitch_to_head(&self.skeleton, &offsets, &mut locals, &mut globals, &head)?;
                Ok(Some(BodyPose {
                    time_s: display_time_s,
                    T_world_joint: globals,
                    extrapolated_s: display_time_s - t_last,
                }))
            }
        }
    }
}

impl PoseReader {
    /// The wearer's stature the current skeleton is made from (see the module docs).
    pub fn stature(&self) -> StatureEstimate {
        lock(&self.history).stature.clone()
    }

    /// How many times the skeleton has changed since the tracker was made (see the module docs).
    pub fn skeleton_version(&self) -> u64 {
        lock(&self.history).skeleton_version
    }

    /// The bone offsets in use (m, parent frames).
    pub fn offsets(&self) -> Vec<Vec3> {
        lock(&self.history).offsets.to_vec()
    }
}

fn head_at(heads: &VecDeque<(f64, Iso3)>, t: f64) -> Option<Iso3> {
    let (tl, hl) = heads.back()?;
    if t >= *tl {
        return Some(*hl);
    }
    let i = heads.partition_point(|h| h.0 <= t);
    if i == 0 {
        return Some(heads[0].1);
    }
    let (ta, a) = heads[i - 1];
    let (tb, b) = heads[i];
    Some(interpolate(&a, &b, ((t - ta) / (tb - ta)) as f32))
}

fn interpolate(a: &Iso3, b: &Iso3, alpha: f32) -> Iso3 {
    if alpha <= 1e-6 {
        *a
    } else if alpha >= 1.0 - 1e-6 {
        *b
    } else {
        Iso3::new(slerp_shortest(a.rotation, b.rotation, alpha), a.translation.lerp(b.translation, alpha))
    }
}

/// The streaming tracker (see the module docs).
pub struct Tracker {
    engine: Engine,
    config: TrackerConfig,
    offsets: Arc<Vec<Vec3>>,
    skeleton: Arc<Skeleton>,
    ar: Autoregressor,
    scene: LiveScene,
    /// Last good sample (time, `T_world_head`).
    last: Option<(f64, Iso3)>,
    /// Time of the next 60 Hz tick of the segment.
    next_tick: f64,
    segment_t0: f64,
    segment_frame0: u64,
    in_segment: bool,
    image_latest: Option<(f64, Vec<f32>)>,
    queue: VecDeque<BodyFrame>,
    history: Arc<Mutex<History>>,
    rx: Receiver<Message>,
    tx: SyncSender<Message>,
    feeder_dropped: Arc<AtomicU64>,
    stats: TrackerStats,
    voxels: Box<hmd2_voxel::VoxelGrid>,
    /// Frames of the segment not yet given to the autoregressor: they wait (at most T of them)
    /// until the next window has its frames, so that the PC encoder runs once per window.
    pending: Vec<PendingFrame>,
    /// Voxel grids of the pending frames that had scene points (1000 values each, in order).
    pending_grids: Vec<f32>,
    /// Image embeddings of the pending frames that had one (D values each, in order).
    pending_images: Vec<f32>,
    pc_buf: Vec<f32>,
    /// The running stature estimate (`None` when offsets or a stature were given).
    live_stature: Option<LiveStature>,
    stature: StatureEstimate,
    skeleton_version: u64,
    emitted: Vec<(usize, Vec<Quat>, Vec<Iso3>, Iso3)>,
}

/// One 60 Hz frame waiting for its window (see [`Tracker::pending`]).
#[derive(Debug, Clone, Copy)]
#[allow(non_snake_case)]
struct PendingFrame {
    T_world_head: Iso3,
    /// Its grid is in `pending_grids` (the scene had points when it was voxelised).
    pc_known: bool,
    /// Its image embedding is in `pending_images`.
    image_known: bool,
}

impl std::fmt::Debug for Tracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker").field("engine", &self.engine).field("stats", &self.stats).finish()
    }
}

const TICK_S: f64 = 1.0 / hmd2_core::ENGINE_FPS;

impl Tracker {
    /// A tracker over an engine made with `samples = 1`.
    pub fn new(engine: Engine, config: TrackerConfig) -> Result<Self> {
        if engine.samples() != 1 {
            return Err(InferError::invalid(
                "Tracker::new engine",
                format!("the tracker draws one sample; the engine was made with samples = {}", engine.samples()),
            ));
        }
        let skeleton = Arc::new(engine.skeleton().clone());
        let (offsets, stature) = match (&config.offsets, config.height_m) {
            (Some(o), _) if o.len() == skeleton.len() => (o.clone(), stature::from_offsets(&skeleton, o)?),
            (Some(o), _) => {
                return Err(InferError::invalid(
                    "TrackerConfig::offsets",
                    format!("{} offsets for {} joints", o.len(), skeleton.len()),
                ))
            }
            (None, Some(h)) => {
                let e = stature::from_height(&skeleton, h)?;
                (e.offsets(&skeleton), e)
            }
            (None, None) => (skeleton.rest_offsets(), stature::default_for(&skeleton)?),
        };
        let live_stature = (config.offsets.is_none() && config.height_m.is_none()).then(LiveStature::new);
        if !(config.max_gap_s > 0.0 && config.history_s >= 0.0) {
            return Err(InferError::invalid(
                "TrackerConfig::max_gap_s/history_s",
                format!("max_gap_s ({}) must be > 0 and history_s ({}) ≥ 0", config.max_gap_s, config.history_s),
            ));
        }
        let latency = config.latency.unwrap_or(engine.package().manifest.defaults.latency);
        let ar = Autoregressor::new(&engine, latency, config.seed)?;
        let (tx, rx) = sync_channel(config.channel_capacity.max(1));
        let (t, p, d) = (engine.window(), engine.pc_dim(), engine.image_dim());
        let offsets = Arc::new(offsets);
        let history = History {
            frames: VecDeque::new(),
            heads: VecDeque::new(),
            offsets: offsets.clone(),
            stature: stature.clone(),
            skeleton_version: 0,
        };
        Ok(Self {
            scene: LiveScene::new(config.scene),
            ar,
            offsets,
            skeleton,
            config,
            engine,
            last: None,
            next_tick: 0.0,
            segment_t0: 0.0,
            segment_frame0: 0,
            in_segment: false,
            image_latest: None,
            queue: VecDeque::new(),
            history: Arc::new(Mutex::new(history)),
            rx,
            tx,
            feeder_dropped: Arc::new(AtomicU64::new(0)),
            stats: TrackerStats::default(),
            voxels: Box::new([0.0; hmd2_voxel::VOXELS_PER_FRAME]),
            pending: Vec::with_capacity(t),
            pending_grids: Vec::with_capacity(if p > 0 { t * hmd2_voxel::VOXELS_PER_FRAME } else { 0 }),
            pending_images: Vec::with_capacity(t * d),
            pc_buf: Vec::with_capacity(t * p),
            live_stature,
            stature,
            skeleton_version: 0,
            emitted: Vec::new(),
        })
    }

    /// The package skeleton the bodies are made of.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The subject's bone offsets in use.
    pub fn offsets(&self) -> &[Vec3] {
        &self.offsets
    }

    /// The wearer's stature the current skeleton is made from (see the module docs).
    pub fn stature(&self) -> &StatureEstimate {
        &self.stature
    }

    /// How many times the skeleton has changed since the tracker was made: 0 until a first
    /// estimate is adopted, then +1 per adopted change (see the module docs).
    pub fn skeleton_version(&self) -> u64 {
        self.skeleton_version
    }

    /// Replaces the subject's bone offsets (e.g. a new body-height estimate): windows run from
    /// now on use them. [`PoseReader`]s made earlier keep the old ones for their re-stitching.
    pub fn set_offsets(&mut self, offsets: Vec<Vec3>) -> Result<()> {
        if offsets.len() != self.skeleton.len() || !offsets.iter().all(|o| o.is_finite()) {
            return Err(InferError::invalid(
                "Tracker::set_offsets",
                format!("{} offsets (all finite) for {} joints", offsets.len(), self.skeleton.len()),
            ));
        }
        self.offsets = Arc::new(offsets);
        Ok(())
    }

    /// The engine (package, timings).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The engine, mutably (e.g. to reset its timings).
    pub fn engine_mut(&mut self) -> &mut Engine {
        &mut self.engine
    }

    /// The latency h in use (frames).
    pub fn latency(&self) -> usize {
        self.ar.latency()
    }

    /// The counters so far.
    pub fn stats(&self) -> TrackerStats {
        TrackerStats {
            feeder_dropped: self.feeder_dropped.load(Ordering::Relaxed),
            scene_points: self.scene.len(),
            scene_rebuilds: self.scene.rebuilds(),
            ..self.stats
        }
    }

    /// The sizes of the tracker's buffers (to check that memory stays bounded).
    pub fn footprint(&self) -> Footprint {
        let (frames, heads) = {
            let h = lock(&self.history);
            (h.frames.len(), h.heads.len())
        };
        let (pts, cells) = self.scene.footprint();
        Footprint {
            window: self.ar.buffer_sizes(),
            pending: self.pending.len(),
            queued: self.queue.len(),
            history: frames,
            head_history: heads,
            scene_points: pts,
            scene_cells: cells,
        }
    }

    /// A handle to feed this tracker from other threads.
    pub fn feeder(&self) -> TrackerFeeder {
        TrackerFeeder { tx: self.tx.clone(), dropped: self.feeder_dropped.clone() }
    }

    /// A handle to query poses from other threads.
    pub fn pose_reader(&self) -> PoseReader {
        PoseReader { history: self.history.clone(), skeleton: self.skeleton.clone() }
    }

    /// Applies everything the feeders sent; returns the number of frames finalised.
    pub fn pump(&mut self) -> Result<usize> {
        let mut n = 0;
        while let Ok(m) = self.rx.try_recv() {
            match m {
                Message::Sample(s) => n += self.push_sample(s)?,
                Message::Points(p) => self.add_points(&p),
            }
        }
        Ok(n)
    }

    /// Adds scene points (world, m).
    pub fn add_points(&mut self, points: &[Vec3]) {
        let head = self.last.map(|l| l.1.translation);
        self.scene.add_points(points, head);
    }

    /// Forgets every scene point.
    pub fn clear_points(&mut self) {
        self.scene.clear();
    }

    /// Pushes one head sample (after applying what the feeders sent); returns how many body
    /// frames were finalised by it (see [`Self::drain`]).
    pub fn push(&mut self, sample: HeadSample) -> Result<usize> {
        let n = self.pump()?;
        Ok(n + self.push_sample(sample)?)
    }

    fn push_sample(&mut self, sample: HeadSample) -> Result<usize> {
        self.stats.samples += 1;
        if !sample.time_s.is_finite() || self.last.is_some_and(|(t, _)| sample.time_s <= t) {
            self.stats.out_of_order += 1;
            return Ok(0);
        }
        let good = sample.T_world_device.is_finite() && sample.quality >= self.config.min_quality;
        if !good {
            self.stats.low_quality += 1;
            // A loss longer than max_gap_s ends the segment right away.
            if let Some((t, _)) = self.last {
                if sample.time_s - t > self.config.max_gap_s && self.in_segment {
                    return self.end_segment();
                }
            }
            return Ok(0);
        }
        if let Some(e) = sample.image_embedding {
            self.image_latest = Some((sample.time_s, e));
        }
        #[allow(non_snake_case)]
        let T_world_head = sample.T_world_device * self.config.T_device_head;
        let mut n = 0;
        if let Some((t, _)) = self.last {
            if sample.time_s - t > self.config.max_gap_s && self.in_segment {
                n += self.end_segment()?;
            }
        }
        {
            let mut h = lock(&self.history);
            h.heads.push_back((sample.time_s, T_world_head));
            while h.heads.len() > 2 && h.heads.front().is_some_and(|f| sample.time_s - f.0 > 0.5) {
                h.heads.pop_front();
            }
        }
        if !self.in_segment {
            self.in_segment = true;
            self.stats.segments += 1;
            self.segment_t0 = sample.time_s;
            self.segment_frame0 = self.stats.ticks;
            self.next_tick = sample.time_s;
            self.ar.new_segment();
            if let Some(l) = self.live_stature.as_mut() {
                l.new_segment();
            }
            self.last = Some((sample.time_s, T_world_head));
            n += self.tick(T_world_head)?;
            return Ok(n);
        }
        let (t_prev, h_prev) = self.last.unwrap_or((sample.time_s, T_world_head));
        self.last = Some((sample.time_s, T_world_head));
        while self.next_tick <= sample.time_s + 1e-9 {
            let a = ((self.next_tick - t_prev) / (sample.time_s - t_prev)).clamp(0.0, 1.0) as f32;
            let pose = interpolate(&h_prev, &T_world_head, a);
            n += self.tick(pose)?;
        }
        Ok(n)
    }

    /// One 60 Hz frame of the current segment: voxelised now (with the scene as it is now), given
    /// to the autoregressor with the other pending frames once the next window has its frames.
    #[allow(non_snake_case)]
    fn tick(&mut self, T_world_head: Iso3) -> Result<usize> {
        let tick_time = self.next_tick;
        self.stats.ticks += 1;
        self.update_stature(&T_world_head)?;
        self.next_tick = self.segment_t0 + (self.ar.total() + self.pending.len() + 1) as f64 * TICK_S;
        let mut pc_known = false;
        if self.engine.pc_dim() > 0 {
            let t0 = std::time::Instant::now();
            self.scene.update(T_world_head.translation)?;
            pc_known = self.scene.voxelize(&T_world_head, &mut self.voxels)?;
            self.engine.timings_mut().voxels += t0.elapsed();
            if pc_known {
                self.pending_grids.extend_from_slice(&self.voxels[..]);
            }
        }
        let d = self.engine.image_dim();
        let image_known = match &self.image_latest {
            Some((t, e)) if d > 0 && (tick_time - t).abs() <= 2.0 / 30.0 => {
                if e.len() != d {
                    return Err(InferError::invalid(
                        "HeadSample::image_embedding",
                        format!("{} values, the package expects {d}", e.len()),
                    ));
                }
                self.pending_images.extend_from_slice(e);
                true
            }
            _ => false,
        };
        self.pending.push(PendingFrame { T_world_head, pc_known, image_known });
        if self.pending.len() < self.ar.frames_until_ready() {
            return Ok(0);
        }
        self.commit_pending()?;
        self.adopt_stature()?;
        self.run_windows(false)
    }

    /// Feeds the running stature estimate.
    #[allow(non_snake_case)]
    fn update_stature(&mut self, T_world_head: &Iso3) -> Result<()> {
        let Some(live) = self.live_stature.as_mut() else { return Ok(()) };
        live.push(T_world_head);
        Ok(())
    }

    /// Re-estimates the stature when due, at a window (which allocates anyway, unlike the pushes
    /// between windows), and adopts it when it moved enough (see the module docs).
    fn adopt_stature(&mut self) -> Result<()> {
        let Some(live) = self.live_stature.as_mut() else { return Ok(()) };
        if !live.take_due() {
            return Ok(());
        }
        let e = live.estimate(&self.skeleton, self.scene.points())?;
        if e.source != StatureSource::Points {
            return Ok(());
        }
        let first = self.stature.source != StatureSource::Points;
        let moved = (e.stature_m - self.stature.stature_m).abs();
        if first || moved > 0.01f32.max(0.5 * e.uncertainty_m) {
            self.offsets = Arc::new(e.offsets(&self.skeleton));
            self.stature = e;
            self.skeleton_version += 1;
            let mut h = lock(&self.history);
            h.offsets = self.offsets.clone();
            h.stature = self.stature.clone();
            h.skeleton_version = self.skeleton_version;
        }
        Ok(())
    }

    /// Encodes the pending frames' grids in one PC-encoder call and pushes the frames into the
    /// autoregressor.
    fn commit_pending(&mut self) -> Result<()> {
        let r = self.push_pending();
        self.clear_pending();
        r
    }

    fn push_pending(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        if !self.pending_grids.is_empty() {
            self.engine.encode_pc(&self.pending_grids, &mut self.pc_buf)?;
        }
        let (p, d) = (self.engine.pc_dim(), self.engine.image_dim());
        let (mut gi, mut ii) = (0, 0);
        for f in &self.pending {
            let pc = f.pc_known.then(|| {
                gi += 1;
                &self.pc_buf[(gi - 1) * p..gi * p]
            });
            let image = f.image_known.then(|| {
                ii += 1;
                &self.pending_images[(ii - 1) * d..ii * d]
            });
            self.ar.push_frame(f.T_world_head, pc, image)?;
        }
        Ok(())
    }

    fn clear_pending(&mut self) {
        self.pending.clear();
        self.pending_grids.clear();
        self.pending_images.clear();
    }

    fn run_windows(&mut self, flush: bool) -> Result<usize> {
        let mut emitted = std::mem::take(&mut self.emitted);
        emitted.clear();
        let mut emit = |idx: usize, _s: usize, l: &[Quat], g: &[Iso3], h: &Iso3| {
            emitted.push((idx, l.to_vec(), g.to_vec(), *h));
        };
        let offsets = self.offsets.clone();
        let r = if flush {
            self.ar.flush(&mut self.engine, &offsets, &mut emit)
        } else {
            self.ar.run_ready(&mut self.engine, &offsets, &mut emit)
        };
        let n = emitted.len();
        let result = r.map(|_| {
            for (idx, l, g, h) in emitted.drain(..) {
                self.finalise(idx, l, g, h);
            }
            n
        });
        self.emitted = emitted;
        result
    }

    #[allow(non_snake_case)]
    fn finalise(&mut self, idx: usize, locals: Vec<Quat>, globals: Vec<Iso3>, T_world_head: Iso3) {
        let time_s = self.segment_t0 + idx as f64 * TICK_S;
        self.stats.frames_out += 1;
        {
            let mut h = lock(&self.history);
            h.frames.push_back((time_s, globals.clone(), locals.clone()));
            while h.frames.len() > 2 && h.frames.front().is_some_and(|f| time_s - f.0 > self.config.history_s) {
                h.frames.pop_front();
            }
        }
        self.queue.push_back(BodyFrame {
            frame: self.segment_frame0 + idx as u64,
            time_s,
            sample: 0,
            T_world_joint: globals,
            local_rotations: locals,
            T_world_head,
        });
        while self.queue.len() > self.config.max_queued_frames.max(1) {
            self.queue.pop_front();
            self.stats.dropped_frames += 1;
        }
    }

    fn end_segment(&mut self) -> Result<usize> {
        self.in_segment = false;
        self.commit_pending()?;
        let n = self.run_windows(true)?;
        self.ar.new_segment();
        Ok(n)
    }

    /// Finalises every pending frame now (end of a session), by the end-of-segment rule; the next
    /// sample starts a new segment.
    pub fn flush(&mut self) -> Result<usize> {
        let n = self.pump()?;
        if !self.in_segment {
            return Ok(n);
        }
        Ok(n + self.end_segment()?)
    }

    /// Drops the current segment, queued frames and pose history (points are kept).
    pub fn reset(&mut self) {
        while self.rx.try_recv().is_ok() {}
        self.ar.new_segment();
        self.ar.reseed(self.config.seed);
        self.in_segment = false;
        self.last = None;
        self.image_latest = None;
        self.queue.clear();
        self.clear_pending();
        {
            let mut h = lock(&self.history);
            h.frames.clear();
            h.heads.clear();
        }
        self.stats.resets += 1;
    }

    /// Takes the finalised frames, oldest first.
    pub fn drain(&mut self) -> Vec<BodyFrame> {
        self.queue.drain(..).collect()
    }

    /// Takes the finalised frames into `out` (appending).
    pub fn drain_into(&mut self, out: &mut Vec<BodyFrame>) {
        out.extend(self.queue.drain(..));
    }

    /// The body at a display time (same clock as the samples): interpolated between finalised
    /// frames when the time is within them; later than the newest finalised frame, that frame's
    /// pose re-stitched to the measured head at `display_time_s` (interpolated between the last
    /// samples, or the newest one held), with [`BodyPose::extrapolated_s`] saying how far ahead.
    /// `None` before the first frame is finalised.
    pub fn pose_at(&self, display_time_s: f64) -> Result<Option<BodyPose>> {
        self.pose_reader().pose_at(display_time_s)
    }
}
