//! Generating bodies for a recording with a model package, on a background thread so the window
//! stays live; progress is shared through atomics and the result comes back over a channel.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Instant;

use glam::Vec3;
use hmd2_core::Iso3;
use hmd2_infer::sampler::{sample_sequence, OfflineInput, OfflineOptions, DEFAULT_OFFLINE_LATENCY};
use hmd2_infer::{Engine, EngineOptions, ModelPackage};

use crate::error::Result;
use crate::recording::{Body, Recording};

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct GenerateRequest {
    /// The model package folder.
    pub model: PathBuf,
    /// Latency h (frames); clamped to 3T/4 when larger than the window, as `hmd2 infer` does.
    pub latency: usize,
    /// DDIM steps (`None`: the package's default).
    pub steps: Option<usize>,
    /// Samples K.
    pub samples: usize,
    /// Seed of the sampler's noise.
    pub seed: u64,
}

impl GenerateRequest {
    /// A request for `model` with the offline defaults: `hmd2 infer`'s latency
    /// (`DEFAULT_OFFLINE_LATENCY`), the package's steps, one sample, seed 0.
    pub fn new(model: PathBuf) -> Self {
        Self { model, latency: DEFAULT_OFFLINE_LATENCY, steps: None, samples: 1, seed: 0 }
    }
}

/// A finished generation.
#[derive(Debug, Clone)]
pub struct Generated {
    /// One body per sample.
    pub bodies: Vec<Body>,
    /// The package's name (its manifest).
    pub model_name: String,
    /// The latency h used (frames), after clamping.
    pub latency: usize,
    /// The DDIM steps used.
    pub steps: usize,
    /// Whether the point-cloud condition was used (the package has it and points were given).
    pub used_pc: bool,
    /// Wall time of the generation (s).
    pub wall_s: f64,
    /// The wearer's stature the skeleton was scaled to (hmd2-infer's `stature`).
    pub stature: hmd2_infer::StatureEstimate,
}

/// Runs the offline sampler (blocking). `progress(done, total)` is called after each window.
#[allow(non_snake_case)]
pub fn generate(
    T_world_head: &[Iso3],
    points: &[Vec3],
    request: &GenerateRequest,
    progress: impl FnMut(usize, usize),
) -> Result<Generated> {
    let t0 = Instant::now();
    let package = ModelPackage::open(&request.model)?;
    let name = package.manifest.name.clone();
    let options =
        EngineOptions { steps: request.steps, samples: request.samples.max(1), use_pc: true, ..Default::default() };
    let mut engine = Engine::new(package, &options)?;
    let input = OfflineInput {
        T_world_head,
        points: (!points.is_empty()).then_some(points),
        image: None,
        offsets: None,
        height_m: None,
    };
    let out = sample_sequence(
        &mut engine,
        &input,
        &OfflineOptions { latency: request.latency, seed: request.seed, ..Default::default() },
        progress,
    )?;
    Ok(Generated {
        bodies: out.motions.into_iter().enumerate().map(|(k, m)| Body::new(format!("sample {k}"), m)).collect(),
        model_name: name,
        latency: out.latency,
        steps: engine.steps(),
        used_pc: out.used_pc,
        wall_s: t0.elapsed().as_secs_f64(),
        stature: out.stature,
    })
}

/// A generation running on its own thread.
pub struct GenerationJob {
    done: Arc<AtomicUsize>,
    total: Arc<AtomicUsize>,
    rx: mpsc::Receiver<Result<Generated>>,
    /// What is being generated.
    pub request: GenerateRequest,
}

impl GenerationJob {
    /// Starts generating for `recording` (its head and default-filtered points are copied).
    pub fn spawn(recording: &Recording, request: GenerateRequest) -> Self {
        let (tx, rx) = mpsc::channel();
        let done = Arc::new(AtomicUsize::new(0));
        let total = Arc::new(AtomicUsize::new(recording.frames()));
        let (d, t) = (done.clone(), total.clone());
        let poses = recording.T_world_head.clone();
        let points = recording.filtered_points.clone();
        let req = request.clone();
        std::thread::spawn(move || {
            let result = generate(&poses, &points, &req, |a, b| {
                d.store(a, Ordering::Relaxed);
                t.store(b, Ordering::Relaxed);
            });
            let _ = tx.send(result);
        });
        Self { done, total, rx, request }
    }

    /// Fraction done, 0–1.
    pub fn progress(&self) -> f32 {
        let total = self.total.load(Ordering::Relaxed).max(1);
        self.done.load(Ordering::Relaxed) as f32 / total as f32
    }

    /// The result once the thread has finished.
    pub fn poll(&self) -> Option<Result<Generated>> {
        match self.rx.try_recv() {
            Ok(r) => Some(r),
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => Some(Err(crate::error::ViewerError::Input {
                path: self.request.model.clone(),
                detail: "the generation thread stopped without a result".into(),
            })),
        }
    }
}
