//! [`LiveTracker`]: the streaming [`Tracker`] on its own worker thread, with a lock-free
//! display-time query. The C functions of this crate and the Python module's `Tracker` are thin
//! layers over it.

use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

use glam::{Quat, Vec3};
use hmd2_core::resample::slerp_shortest;
use hmd2_core::{Iso3, Skeleton};
use hmd2_infer::runtime::SessionConfig;
use hmd2_infer::tracker::{HeadSample, Tracker, TrackerConfig};
use hmd2_infer::{Engine, EngineOptions, ModelPackage};

use crate::error::{FfiError, Result};
use crate::joints::{Hmd2JointSet, JointMaps};
use crate::ring::{Ring, RingWriter, View};
use crate::{Hmd2JointLocation, Hmd2LocateInfo, Hmd2Posef, Hmd2Quatf, Hmd2SkeletonJoint, Hmd2Vector3f};

/// The largest package skeleton accepted (the display-time query works in stack buffers).
pub const MAX_JOINTS: usize = 64;
/// Head samples kept for the display-time query (2 s at 1 kHz).
const HEAD_RING: usize = 2048;
/// Finalised frames kept for the display-time query (2 s at 60 Hz).
const FRAME_RING: usize = 120;
/// Finalised frames waiting for [`LiveTracker::next_frame`] (oldest dropped beyond).
const OUT_QUEUE: usize = 1200;
/// How far past the newest head sample the head is extrapolated (s); later times hold it there.
pub const MAX_HEAD_EXTRAPOLATION_S: f64 = 0.1;
/// The head velocity for extrapolation is measured over at least this span (s) of samples.
const VELOCITY_SPAN_S: f64 = 0.01;

/// `XR_SPACE_LOCATION_ORIENTATION_VALID_BIT | XR_SPACE_LOCATION_POSITION_VALID_BIT`.
const VALID: u64 = 0x1 | 0x2;
/// `XR_SPACE_LOCATION_ORIENTATION_TRACKED_BIT | XR_SPACE_LOCATION_POSITION_TRACKED_BIT`.
const TRACKED: u64 = 0x4 | 0x8;

/// Settings of a [`LiveTracker`].
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)]
pub struct LiveConfig {
    /// ONNX Runtime intra-op threads per session (0: 1).
    pub intra_op_threads: usize,
    /// Latency h in frames (`None`: the package's default).
    pub latency: Option<usize>,
    /// The ONNX Runtime library file (`None`: `ORT_DYLIB_PATH`).
    pub ort_library: Option<PathBuf>,
    /// The subject's standing height (m); 0: estimated by the tracker from the head's height
    /// above the floor found in the scene points (the package's mean skeleton until then).
    pub body_height_m: f32,
    /// Seed of the sampler's noise.
    pub seed: u64,
    /// The SLAM world in the application's reference space (`T_stage_world`); default
    /// [`y_up`] (OpenXR's Y up from hmd2's Z up).
    pub T_stage_world: Iso3,
    /// Device → head calibration (default [`hmd2_core::calibration::default_T_device_head`]).
    pub T_device_head: Iso3,
    /// Head samples below this quality count as tracking loss (default 0.3).
    pub min_quality: f32,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            intra_op_threads: 1,
            latency: None,
            ort_library: None,
            body_height_m: 0.0,
            seed: 0,
            T_stage_world: y_up(),
            T_device_head: hmd2_core::calibration::default_T_device_head(),
            min_quality: 0.3,
        }
    }
}

/// hmd2's Z-up SLAM world → an OpenXR Y-up space: `Rx(−90°)`, `(x, y, z) ↦ (x, z, −y)`.
pub fn y_up() -> Iso3 {
    Iso3::from_rotation(Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2))
}

enum Msg {
    Head(HeadSample),
    Points(Vec<Vec3>),
    Offsets(Vec<Vec3>),
    Flush(SyncSender<()>),
    Stop,
}

struct Body {
    offsets: Vec<Vec3>,
    height_m: f32,
}

struct Shared {
    skeleton: Skeleton,
    maps: JointMaps,
    head: usize,
    /// Joints below the head (they follow its measured rotation).
    below_head: Vec<usize>,
    /// `T_world_head.rotation · head_frame⁻¹` is the head joint's rotation.
    head_frame_inv: Quat,
    /// The first pushed sample's time (ns); times are seconds after it. `i64::MIN`: none yet.
    epoch_ns: AtomicI64,
    heads: Ring,
    frames: Ring,
    stage: Ring,
    generation: AtomicU32,
    body: Mutex<Body>,
    failed: AtomicBool,
    failure: Mutex<Option<String>>,
    out: Mutex<VecDeque<(f64, Vec<Iso3>)>>,
    frames_out: AtomicU64,
    out_dropped: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Every critical section replaces whole values; a panic inside one leaves nothing half-done.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

struct HeadInput {
    writer: RingWriter,
    last_ns: Option<i64>,
}

/// The streaming tracker on a worker thread (see the crate docs): `push_*` from any thread,
/// [`LiveTracker::locate`] from any thread without blocking or allocating.
#[allow(non_snake_case)]
pub struct LiveTracker {
    shared: Arc<Shared>,
    tx: SyncSender<Msg>,
    worker: Option<JoinHandle<()>>,
    head_input: Mutex<HeadInput>,
    stage_writer: Mutex<RingWriter>,
    T_device_head: Iso3,
    min_quality: f32,
    latency: usize,
    /// The package's mean offsets (height scaling starts from them).
    mean_offsets: Vec<Vec3>,
}

impl std::fmt::Debug for LiveTracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveTracker").field("joints", &self.shared.skeleton.len()).finish()
    }
}

/// The standing height (m) of a skeleton with these offsets ([`hmd2_infer::stature::stature_of`]).
pub fn stature(skeleton: &Skeleton, offsets: &[Vec3]) -> Result<f32> {
    Ok(hmd2_infer::stature::stature_of(skeleton, offsets)?)
}

fn iso_to_f32(p: &Iso3, out: &mut [f32]) {
    let (q, t) = (p.rotation, p.translation);
    out[..7].copy_from_slice(&[q.x, q.y, q.z, q.w, t.x, t.y, t.z]);
}

fn iso_from_f32(v: &[f32]) -> Iso3 {
    Iso3::new(Quat::from_xyzw(v[0], v[1], v[2], v[3]), Vec3::new(v[4], v[5], v[6]))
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

impl LiveTracker {
    /// Opens the package in `model_dir`, builds the engine (on the calling thread) and starts the
    /// worker thread.
    pub fn new(model_dir: &Path, config: &LiveConfig) -> Result<Self> {
        if let Some(lib) = &config.ort_library {
            hmd2_infer::runtime::set_library_path(lib)?;
        }
        if !(config.T_stage_world.is_finite() && config.T_device_head.is_finite()) {
            return Err(FfiError::invalid("config", "a transform is not finite"));
        }
        if !(config.min_quality.is_finite() && (0.0..=1.0).contains(&config.min_quality)) {
            return Err(FfiError::invalid("min_quality", format!("{} is not in [0, 1]", config.min_quality)));
        }
        let options = EngineOptions {
            session: SessionConfig { intra_threads: config.intra_op_threads.max(1), ..Default::default() },
            ..Default::default()
        };
        let package = ModelPackage::open(model_dir)?;
        let skeleton = package.skeleton.clone();
        if skeleton.len() > MAX_JOINTS {
            return Err(FfiError::invalid(
                "model package",
                format!("{} joints; at most {MAX_JOINTS} are supported", skeleton.len()),
            ));
        }
        let mean_offsets = skeleton.rest_offsets();
        let height = check_height(config.body_height_m)?;
        let offsets = match height {
            Some(h) => hmd2_infer::stature::from_height(&skeleton, h)?.offsets(&skeleton),
            None => mean_offsets.clone(),
        };
        let height_m = stature(&skeleton, &offsets)?;
        let tracker_config = TrackerConfig {
            latency: config.latency,
            seed: config.seed,
            T_device_head: config.T_device_head,
            // No offsets and no height: the tracker estimates the stature from the points.
            height_m: height,
            min_quality: config.min_quality,
            ..Default::default()
        };
        let head = skeleton.head();
        let below_head = (0..skeleton.len()).filter(|&j| j != head && skeleton.is_descendant(j, head)).collect();
        let j = skeleton.len();
        let shared = Arc::new(Shared {
            maps: JointMaps::new(&skeleton),
            head,
            below_head,
            head_frame_inv: skeleton.head_frame.inverse(),
            skeleton,
            epoch_ns: AtomicI64::new(i64::MIN),
            heads: Ring::new(HEAD_RING, 7),
            frames: Ring::new(FRAME_RING, j * 7),
            stage: Ring::new(1, 7),
            generation: AtomicU32::new(0),
            body: Mutex::new(Body { offsets, height_m }),
            failed: AtomicBool::new(false),
            failure: Mutex::new(None),
            out: Mutex::new(VecDeque::new()),
            frames_out: AtomicU64::new(0),
            out_dropped: AtomicU64::new(0),
        });
        let mut stage_writer = RingWriter::new(&shared.stage);
        let mut buf = [0.0f32; 7];
        iso_to_f32(&config.T_stage_world, &mut buf);
        stage_writer.push(&shared.stage, 0.0, &buf);
        let (tx, rx) = sync_channel(8192);
        let worker_shared = shared.clone();
        // The engine is built on the worker thread, which runs every session call and every
        // voxelisation (the same thread layout as a Tracker driven by one thread).
        let (ready_tx, ready_rx) = sync_channel::<Result<usize>>(1);
        let worker = std::thread::Builder::new()
            .name("hmd2-tracker".into())
            .spawn(move || {
                let built = catch_unwind(AssertUnwindSafe(|| -> Result<Tracker> {
                    Ok(Tracker::new(Engine::new(package, &options)?, tracker_config)?)
                }))
                .unwrap_or_else(|p| Err(FfiError::Panic(panic_message(&*p))));
                match built {
                    Ok(tracker) => {
                        let _ = ready_tx.send(Ok(tracker.latency()));
                        worker_loop(tracker, rx, worker_shared)
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                    }
                }
            })
            .map_err(|e| FfiError::Internal(format!("cannot start the worker thread: {e}")))?;
        let latency = match ready_rx.recv() {
            Ok(r) => r,
            Err(_) => Err(FfiError::Internal("the worker thread ended while building the engine".into())),
        };
        let latency = match latency {
            Ok(l) => l,
            Err(e) => {
                let _ = worker.join();
                return Err(e);
            }
        };
        Ok(Self {
            head_input: Mutex::new(HeadInput { writer: RingWriter::new(&shared.heads), last_ns: None }),
            shared,
            tx,
            worker: Some(worker),
            stage_writer: Mutex::new(stage_writer),
            T_device_head: config.T_device_head,
            min_quality: config.min_quality,
            latency,
            mean_offsets,
        })
    }

    /// The package skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.shared.skeleton
    }

    /// The latency h in frames.
    pub fn latency(&self) -> usize {
        self.latency
    }

    /// Joints in a set.
    pub fn joint_count(&self, set: Hmd2JointSet) -> usize {
        self.shared.maps.count(set)
    }

    /// For each joint of `set`, the package joint it is (−1: not produced).
    pub fn joint_sources(&self, set: Hmd2JointSet) -> &[i32] {
        &self.shared.maps.source[set as usize]
    }

    /// Body frames finalised so far, and those dropped from a full [`Self::next_frame`] queue.
    pub fn frames_out(&self) -> (u64, u64) {
        (self.shared.frames_out.load(Ordering::Relaxed), self.shared.out_dropped.load(Ordering::Relaxed))
    }

    /// Incremented each time the skeleton (bone lengths) changes.
    pub fn skeleton_generation(&self) -> u32 {
        self.shared.generation.load(Ordering::Acquire)
    }

    /// The standing height (m) the skeleton in use stands for.
    pub fn body_height(&self) -> f32 {
        lock(&self.shared.body).height_m
    }

    fn check_worker(&self) -> Result<()> {
        if self.shared.failed.load(Ordering::Acquire) {
            let msg = lock(&self.shared.failure).clone().unwrap_or_default();
            return Err(FfiError::Worker(msg));
        }
        Ok(())
    }

    fn send(&self, m: Msg) -> Result<()> {
        match self.tx.try_send(m) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(FfiError::QueueFull),
            Err(TrySendError::Disconnected(_)) => Err(FfiError::Worker("the worker thread has stopped".into())),
        }
    }

    /// Seconds after the epoch (the first pushed sample); `None` before any.
    fn seconds(&self, t_ns: i64) -> Option<f64> {
        let e = self.shared.epoch_ns.load(Ordering::Acquire);
        (e != i64::MIN).then(|| (t_ns as i128 - e as i128) as f64 * 1e-9)
    }

    /// Pushes a head sample: `T_world_device` in the SLAM world (Z up, metres), time in ns on a
    /// monotonic clock (strictly increasing), tracking quality in [0, 1]. Never waits for the
    /// worker: a full input queue is [`FfiError::QueueFull`].
    #[allow(non_snake_case)]
    pub fn push_head_pose(&self, t_ns: i64, T_world_device: Iso3, quality: f32) -> Result<()> {
        self.check_worker()?;
        if !T_world_device.is_finite() || !quality.is_finite() {
            return Err(FfiError::invalid("pose/quality", "not finite"));
        }
        let r = T_world_device.rotation.length();
        if (r - 1.0).abs() > 1e-3 {
            return Err(FfiError::invalid("pose.orientation", format!("not a unit quaternion (norm {r})")));
        }
        let mut input = lock(&self.head_input);
        if let Some(last) = input.last_ns {
            if t_ns <= last {
                return Err(FfiError::invalid("t_ns", format!("{t_ns} is not after the previous sample's {last}")));
            }
        }
        let _ = self.shared.epoch_ns.compare_exchange(i64::MIN, t_ns, Ordering::AcqRel, Ordering::Acquire);
        let time_s = self.seconds(t_ns).unwrap_or(0.0);
        let pose = Iso3::new(unit(T_world_device.rotation), T_world_device.translation);
        self.send(Msg::Head(HeadSample { time_s, T_world_device: pose, quality, image_embedding: None }))?;
        input.last_ns = Some(t_ns);
        if quality >= self.min_quality {
            let mut buf = [0.0f32; 7];
            iso_to_f32(&(pose * self.T_device_head), &mut buf);
            let HeadInput { writer, .. } = &mut *input;
            writer.push(&self.shared.heads, time_s, &buf);
        }
        Ok(())
    }

    /// Pushes scene points (SLAM world, m); non-finite points are refused.
    pub fn push_points(&self, points: Vec<Vec3>) -> Result<()> {
        self.check_worker()?;
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(FfiError::invalid("points", format!("point {i} is not finite")));
        }
        if points.is_empty() {
            return Ok(());
        }
        self.send(Msg::Points(points))
    }

    /// Sets the subject's standing height (m, 0: the package's mean skeleton), overriding the
    /// tracker's estimate from then on: the package's mean bone offsets scaled to it
    /// ([`hmd2_infer::stature::from_height`]). Windows run after the worker applies it use them;
    /// the skeleton generation is incremented.
    pub fn set_body_height(&self, height_m: f32) -> Result<()> {
        self.check_worker()?;
        let offsets = match check_height(height_m)? {
            Some(h) => hmd2_infer::stature::from_height(&self.shared.skeleton, h)?.offsets(&self.shared.skeleton),
            None => self.mean_offsets.clone(),
        };
        self.send(Msg::Offsets(offsets))
    }

    /// Sets `T_stage_world` (the SLAM world in the application's reference space).
    #[allow(non_snake_case)]
    pub fn set_world_in_stage(&self, T_stage_world: Iso3) -> Result<()> {
        if !T_stage_world.is_finite() || (T_stage_world.rotation.length() - 1.0).abs() > 1e-3 {
            return Err(FfiError::invalid("T_stage_world", "not finite or not a unit quaternion"));
        }
        let mut buf = [0.0f32; 7];
        iso_to_f32(&Iso3::new(unit(T_stage_world.rotation), T_stage_world.translation), &mut buf);
        lock(&self.stage_writer).push(&self.shared.stage, 0.0, &buf);
        Ok(())
    }

    /// Waits until the worker has applied everything pushed so far and finalised every pending
    /// frame (end of a session; the next sample starts a new segment). Blocks.
    pub fn flush(&self) -> Result<()> {
        self.check_worker()?;
        let (ack_tx, ack_rx) = sync_channel(1);
        self.tx.send(Msg::Flush(ack_tx)).map_err(|_| FfiError::Worker("the worker thread has stopped".into()))?;
        ack_rx.recv().map_err(|_| FfiError::Worker("the worker thread has stopped".into()))?;
        self.check_worker()
    }

    /// The oldest finalised frame not taken yet, in `set`, in the stage space (flags as in
    /// [`Self::locate`], no joint `TRACKED`): its time (ns, the clock of the pushed samples), or
    /// `None` when there is none. Takes a lock shared with the worker; not for the render thread.
    pub fn next_frame(&self, set: Hmd2JointSet, out: &mut [Hmd2JointLocation]) -> Result<Option<i64>> {
        let n = self.shared.maps.count(set);
        if out.len() < n {
            return Err(FfiError::BufferTooSmall { what: "joint locations", needed: n, got: out.len() });
        }
        let Some((t, globals)) = lock(&self.shared.out).pop_front() else { return Ok(None) };
        let stage = self.stage();
        self.fill(set, &globals, &stage, None, out);
        let e = self.shared.epoch_ns.load(Ordering::Acquire);
        Ok(Some(e.saturating_add((t * 1e9).round() as i64)))
    }

    fn stage(&self) -> Iso3 {
        let mut buf = [0.0f32; 7];
        self.shared.stage.read(|v| v.read(0, &mut buf));
        iso_from_f32(&buf)
    }

    fn fill(
        &self,
        set: Hmd2JointSet,
        globals: &[Iso3],
        stage: &Iso3,
        tracked_head: Option<usize>,
        out: &mut [Hmd2JointLocation],
    ) {
        for (o, &m) in out.iter_mut().zip(&self.shared.maps.source[set as usize]) {
            *o = if m < 0 {
                Hmd2JointLocation { location_flags: 0, pose: Hmd2Posef::IDENTITY }
            } else {
                let p = *stage * globals[m as usize];
                let tracked = if tracked_head == Some(m as usize) { TRACKED } else { 0 };
                Hmd2JointLocation { location_flags: VALID | tracked, pose: Hmd2Posef::from_iso(&p) }
            };
        }
    }

    /// The body at display time `t_ns` (the clock of the pushed samples) in `set`, in the stage
    /// space, into `out` (at least [`Self::joint_count`] entries). Never blocks, never allocates.
    ///
    /// - Within the finalised frames: interpolated between the two around `t`.
    /// - After the newest finalised frame: that frame's body (`info.body_extrapolation_ns` says
    ///   how far ahead).
    /// - Either way, re-anchored to the measured head at `t`: every joint translated so that the
    ///   head joint is at the head (interpolated between the samples around `t`, or extrapolated
    ///   at constant velocity up to [`MAX_HEAD_EXTRAPOLATION_S`] past the newest,
    ///   `info.head_extrapolation_ns`), and the head joint turned to the measured rotation.
    ///
    /// Before the first finalised frame nothing is valid (`info.is_active = 0`, every flag 0).
    pub fn locate(
        &self,
        t_ns: i64,
        set: Hmd2JointSet,
        out: &mut [Hmd2JointLocation],
        info: &mut Hmd2LocateInfo,
    ) -> Result<()> {
        let n = self.shared.maps.count(set);
        if out.len() < n {
            return Err(FfiError::BufferTooSmall { what: "joint locations", needed: n, got: out.len() });
        }
        *info = Hmd2LocateInfo {
            time_ns: t_ns,
            skeleton_generation: self.skeleton_generation(),
            joint_count: n as u32,
            ..Default::default()
        };
        let out = &mut out[..n];
        let inactive = |out: &mut [Hmd2JointLocation]| {
            for o in out.iter_mut() {
                *o = Hmd2JointLocation { location_flags: 0, pose: Hmd2Posef::IDENTITY };
            }
        };
        let Some(t) = self.seconds(t_ns) else {
            inactive(out);
            return Ok(());
        };
        let sh = &*self.shared;
        let j = sh.skeleton.len();
        let mut g = [Iso3::IDENTITY; MAX_JOINTS];
        let mut buf = [0.0f32; MAX_JOINTS * 7];
        let mut buf_b = [0.0f32; MAX_JOINTS * 7];
        let frame = sh
            .frames
            .read(|v: &View<'_>| {
                let len = v.len();
                if len == 0 {
                    return None;
                }
                let t_last = v.time(len - 1);
                let i = v.partition(t);
                if i >= len {
                    v.read(len - 1, &mut buf[..j * 7]);
                    return Some((t_last, v.time(len - 1), v.time(len - 1), 0.0));
                }
                if i == 0 {
                    v.read(0, &mut buf[..j * 7]);
                    return Some((t_last, v.time(0), v.time(0), 0.0));
                }
                let (ta, tb) = (v.time(i - 1), v.time(i));
                v.read(i - 1, &mut buf[..j * 7]);
                v.read(i, &mut buf_b[..j * 7]);
                let a = if tb > ta { ((t - ta) / (tb - ta)) as f32 } else { 0.0 };
                Some((t_last, ta, tb, a))
            })
            .ok_or(FfiError::Busy)?;
        let Some((t_last, ta, tb, a)) = frame else {
            inactive(out);
            return Ok(());
        };
        for (k, gk) in g.iter_mut().enumerate().take(j) {
            let x = iso_from_f32(&buf[k * 7..k * 7 + 7]);
            *gk = if ta != tb { interpolate(&x, &iso_from_f32(&buf_b[k * 7..k * 7 + 7]), a) } else { x };
        }
        let head = self.head_at(t)?;
        if let Some((head_pose, _)) = head {
            let h = sh.head;
            let delta = head_pose.translation - g[h].translation;
            for gk in g.iter_mut().take(j) {
                gk.translation += delta;
            }
            let new_head = Iso3::new((head_pose.rotation * sh.head_frame_inv).normalize(), head_pose.translation);
            let to_new = new_head * g[h].inverse();
            for &d in &sh.below_head {
                g[d] = to_new * g[d];
            }
            g[h] = new_head;
        }
        let stage = self.stage();
        self.fill(set, &g[..j], &stage, head.map(|_| sh.head), out);
        let e = sh.epoch_ns.load(Ordering::Acquire);
        *info = Hmd2LocateInfo {
            time_ns: t_ns,
            newest_frame_ns: e.saturating_add((t_last * 1e9).round() as i64),
            body_extrapolation_ns: ((t - t_last).max(0.0) * 1e9).round() as i64,
            head_extrapolation_ns: head.map_or(0, |(_, x)| (x * 1e9).round() as i64),
            skeleton_generation: self.skeleton_generation(),
            joint_count: n as u32,
            is_active: 1,
            head_measured: u32::from(head.is_some()),
        };
        Ok(())
    }

    /// The measured head at `t` and how far past the newest sample it was extrapolated (s);
    /// `None` when no sample held covers `t` (before the oldest one kept, or none yet).
    fn head_at(&self, t: f64) -> Result<Option<(Iso3, f64)>> {
        let mut a = [0.0f32; 7];
        let mut b = [0.0f32; 7];
        let r = self
            .shared
            .heads
            .read(|v| {
                let len = v.len();
                if len == 0 || t < v.time(0) {
                    return None;
                }
                let i = v.partition(t);
                if i < len {
                    let (ta, tb) = (v.time(i - 1), v.time(i));
                    v.read(i - 1, &mut a);
                    v.read(i, &mut b);
                    return Some((false, ta, tb, t));
                }
                // Past the newest sample: a velocity over at least VELOCITY_SPAN_S.
                let tn = v.time(len - 1);
                let k = v.partition(tn - VELOCITY_SPAN_S).saturating_sub(1);
                v.read(k, &mut a);
                v.read(len - 1, &mut b);
                Some((true, v.time(k), tn, t))
            })
            .ok_or(FfiError::Busy)?;
        let Some((past_newest, ta, tb, t)) = r else { return Ok(None) };
        let (pa, pb) = (iso_from_f32(&a), iso_from_f32(&b));
        if !past_newest {
            let alpha = if tb > ta { ((t - ta) / (tb - ta)) as f32 } else { 1.0 };
            return Ok(Some((interpolate(&pa, &pb, alpha), 0.0)));
        }
        let ahead = (t - tb).min(MAX_HEAD_EXTRAPOLATION_S);
        if ahead <= 0.0 || tb <= ta {
            return Ok(Some((pb, (t - tb).max(0.0))));
        }
        let s = (ahead / (tb - ta)) as f32;
        let velocity = pb.translation - pa.translation;
        let turn = (pb.rotation * pa.rotation.inverse()).normalize();
        let (axis, angle) = turn.to_axis_angle();
        let angle = if angle > std::f32::consts::PI { angle - std::f32::consts::TAU } else { angle };
        let rot = if angle.abs() > 1e-7 && axis.is_finite() {
            (Quat::from_axis_angle(axis, angle * s) * pb.rotation).normalize()
        } else {
            pb.rotation
        };
        Ok(Some((Iso3::new(rot, pb.translation + velocity * s), ahead)))
    }

    /// The skeleton of `set` into `out`: for each joint its index, its parent in the set (−1:
    /// none) and its pose in the package's rest pose (every local rotation identity, root at the
    /// origin, package axes; identity for joints not produced, which also have parent −1), with
    /// the bone lengths in use. Returns the skeleton generation.
    pub fn get_skeleton(&self, set: Hmd2JointSet, out: &mut [Hmd2SkeletonJoint]) -> Result<u32> {
        let n = self.shared.maps.count(set);
        if out.len() < n {
            return Err(FfiError::BufferTooSmall { what: "skeleton joints", needed: n, got: out.len() });
        }
        let sk = &self.shared.skeleton;
        let (offsets, generation) = {
            let b = lock(&self.shared.body);
            (b.offsets.clone(), self.skeleton_generation())
        };
        let rest =
            hmd2_core::kinematics::forward_kinematics(sk, &offsets, &vec![Quat::IDENTITY; sk.len()], Vec3::ZERO)?;
        let maps = &self.shared.maps;
        for (k, o) in out[..n].iter_mut().enumerate() {
            let m = maps.source[set as usize][k];
            *o = Hmd2SkeletonJoint {
                joint: k as i32,
                parent_joint: maps.parent[set as usize][k],
                pose: if m < 0 { Hmd2Posef::IDENTITY } else { Hmd2Posef::from_iso(&rest[m as usize]) },
            };
        }
        Ok(generation)
    }
}

/// `q` as given when its norm is within 1e-6 of 1 (so that the same input gives the same body
/// through this crate as through [`Tracker`]), else normalised.
pub fn unit(q: Quat) -> Quat {
    if (q.length() - 1.0).abs() <= 1e-6 {
        q
    } else {
        q.normalize()
    }
}

/// `None` for 0 (estimate / mean skeleton), the height for a plausible one, else an error.
fn check_height(height_m: f32) -> Result<Option<f32>> {
    if height_m == 0.0 {
        return Ok(None);
    }
    if !(height_m.is_finite() && (0.5..=2.6).contains(&height_m)) {
        return Err(FfiError::invalid("body height", format!("{height_m} m is not in [0.5, 2.6] (or 0)")));
    }
    Ok(Some(height_m))
}

impl Drop for LiveTracker {
    fn drop(&mut self) {
        // A blocking send: the worker drains the queue, so this returns.
        let _ = self.tx.send(Msg::Stop);
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// Makes `offsets` the skeleton that `get_skeleton` reports and increments the generation.
fn publish_body(shared: &Shared, offsets: &[Vec3]) -> hmd2_infer::Result<()> {
    let height_m = hmd2_infer::stature::stature_of(&shared.skeleton, offsets)?;
    *lock(&shared.body) = Body { offsets: offsets.to_vec(), height_m };
    shared.generation.fetch_add(1, Ordering::AcqRel);
    Ok(())
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

fn worker_loop(mut tracker: Tracker, rx: Receiver<Msg>, shared: Arc<Shared>) {
    let mut frames = Vec::new();
    let mut writer = RingWriter::new(&shared.frames);
    let mut buf = vec![0.0f32; shared.skeleton.len() * 7];
    // Offsets set by set_body_height, re-applied whenever the tracker adopts an estimate of its
    // own afterwards; the tracker's skeleton version when the body was last published.
    let mut fixed: Option<Vec<Vec3>> = None;
    let mut version = tracker.skeleton_version();
    while let Ok(msg) = rx.recv() {
        let ack = match &msg {
            Msg::Stop => return,
            Msg::Flush(ack) => Some(ack.clone()),
            _ => None,
        };
        if !shared.failed.load(Ordering::Acquire) {
            let r = catch_unwind(AssertUnwindSafe(|| -> hmd2_infer::Result<()> {
                match msg {
                    Msg::Head(s) => {
                        tracker.push(s)?;
                    }
                    Msg::Points(p) => tracker.add_points(&p),
                    Msg::Offsets(o) => {
                        tracker.set_offsets(o.clone())?;
                        fixed = Some(o);
                        publish_body(&shared, tracker.offsets())?;
                    }
                    Msg::Flush(_) => {
                        tracker.flush()?;
                    }
                    Msg::Stop => {}
                }
                if tracker.skeleton_version() != version {
                    version = tracker.skeleton_version();
                    if let Some(o) = &fixed {
                        tracker.set_offsets(o.clone())?;
                    } else {
                        publish_body(&shared, tracker.offsets())?;
                    }
                }
                tracker.drain_into(&mut frames);
                for f in frames.drain(..) {
                    for (k, p) in f.T_world_joint.iter().enumerate() {
                        iso_to_f32(p, &mut buf[k * 7..k * 7 + 7]);
                    }
                    writer.push(&shared.frames, f.time_s, &buf);
                    shared.frames_out.fetch_add(1, Ordering::Relaxed);
                    let mut out = lock(&shared.out);
                    out.push_back((f.time_s, f.T_world_joint));
                    while out.len() > OUT_QUEUE {
                        out.pop_front();
                        shared.out_dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Ok(())
            }));
            let failure = match r {
                Ok(Ok(())) => None,
                Ok(Err(e)) => Some(e.to_string()),
                Err(p) => Some(format!("the worker panicked: {}", panic_message(&*p))),
            };
            if let Some(f) = failure {
                *lock(&shared.failure) = Some(f);
                shared.failed.store(true, Ordering::Release);
            }
        }
        if let Some(a) = ack {
            let _ = a.send(());
        }
    }
}

impl Hmd2Posef {
    /// The identity pose.
    pub const IDENTITY: Hmd2Posef = Hmd2Posef {
        orientation: Hmd2Quatf { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
        position: Hmd2Vector3f { x: 0.0, y: 0.0, z: 0.0 },
    };

    /// From an [`Iso3`].
    pub fn from_iso(p: &Iso3) -> Self {
        let (q, t) = (p.rotation, p.translation);
        Hmd2Posef {
            orientation: Hmd2Quatf { x: q.x, y: q.y, z: q.z, w: q.w },
            position: Hmd2Vector3f { x: t.x, y: t.y, z: t.z },
        }
    }

    /// To an [`Iso3`].
    pub fn to_iso(&self) -> Iso3 {
        let (q, t) = (self.orientation, self.position);
        Iso3::new(Quat::from_xyzw(q.x, q.y, q.z, q.w), Vec3::new(t.x, t.y, t.z))
    }
}
