//! Streaming: a recording replayed through the [`Tracker`] as an XR runtime would feed it —
//! every raw trajectory sample (~1 kHz) with its quality, SLAM points arriving over time, body
//! frames drained as they are finalised, and the body queried at display times.
//!
//! `cargo run --release -p hmd2-infer --example stream -- [SEQUENCE] [PACKAGE] [SECONDS]`
//! (defaults: `../shared/data/aria-mps-sample`, the shipped model under `models/`, 20 s).
//! ONNX Runtime comes from `ORT_DYLIB_PATH`, else the checkout's `.venv` (`make venv`).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::Sequence;
use hmd2_infer::tracker::{HeadSample, Tracker, TrackerConfig};
use hmd2_infer::{runtime, Engine, EngineOptions, ModelPackage};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let checkout = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    if std::env::var_os(runtime::ORT_DYLIB_ENV).is_none() {
        if let Some(lib) = runtime::find_in_venv(&checkout.join(".venv")) {
            runtime::set_library_path(lib)?;
        }
    }
    let mut args = std::env::args().skip(1);
    let sequence = args.next().map(PathBuf::from).unwrap_or_else(|| checkout.join("../shared/data/aria-mps-sample"));
    let package = match args.next() {
        Some(p) => PathBuf::from(p),
        None => hmd2_infer::package::default_model()?.ok_or("no model package under models/; pass one")?,
    };
    let seconds: f64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(20.0);

    let seq = Sequence::load(&sequence)?;
    let points = seq.points.as_ref().map(|p| p.filtered(ConfidenceFilter::default())).unwrap_or_default();
    let engine = Engine::new(ModelPackage::open(&package)?, &EngineOptions::default())?;
    let config = TrackerConfig { T_device_head: seq.T_device_head, ..Default::default() };
    let mut tracker = Tracker::new(engine, config)?;

    let tr = &seq.trajectory;
    let t0_us = tr.timestamps_us[0];
    // SLAM finds the scene bit by bit: a tenth of the points each second.
    let chunk = points.len().div_ceil(10).max(1);
    let mut chunks = points.chunks(chunk);
    let (mut bodies, mut slowest, mut total) = (Vec::new(), Duration::ZERO, Duration::ZERO);
    let mut pushed = 0usize;
    let mut next_points_s = 0.0;
    for ((&ts, pose), &quality) in tr.timestamps_us.iter().zip(&tr.T_world_device).zip(&tr.quality_score) {
        let time_s = (ts - t0_us) as f64 * 1e-6;
        if time_s > seconds {
            break;
        }
        if time_s >= next_points_s {
            if let Some(c) = chunks.next() {
                tracker.add_points(c);
            }
            next_points_s += 1.0;
        }
        let t = Instant::now();
        tracker.push(HeadSample { time_s, T_world_device: *pose, quality, image_embedding: None })?;
        let dt = t.elapsed();
        (slowest, total, pushed) = (slowest.max(dt), total + dt, pushed + 1);
        tracker.drain_into(&mut bodies);
    }
    // What a renderer would ask for at its display time: the newest body, re-stitched to the head.
    let now = bodies.last().map(|b| b.time_s + 0.05).unwrap_or(0.0);
    let at_display = tracker.pose_at(now)?;
    tracker.flush()?;
    tracker.drain_into(&mut bodies);
    let stats = tracker.stats();
    println!(
        "{}: {pushed} samples pushed (mean {:.3} ms, slowest {:.1} ms, the window pushes), {} body frames at 60 Hz, \
         {} segment(s), {} scene points; pose_at({now:.2} s) {}",
        seq.name,
        total.as_secs_f64() * 1e3 / pushed.max(1) as f64,
        slowest.as_secs_f64() * 1e3,
        bodies.len(),
        stats.segments,
        stats.scene_points,
        match at_display {
            Some(p) => format!("extrapolated {:.0} ms past the newest frame", p.extrapolated_s * 1e3),
            None => "had no frame yet".into(),
        },
    );
    Ok(())
}
