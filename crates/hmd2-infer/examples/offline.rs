//! Offline: the body of a whole recording, one 60 Hz frame at a time.
//!
//! `cargo run --release -p hmd2-infer --example offline -- [SEQUENCE] [PACKAGE] [SECONDS]`
//! (defaults: `../shared/data/aria-mps-sample`, the shipped model under `models/`, 20 s).
//! ONNX Runtime comes from `ORT_DYLIB_PATH`, else the checkout's `.venv` (`make venv`).

use std::path::{Path, PathBuf};

use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::Sequence;
use hmd2_infer::{runtime, sample_sequence, Engine, EngineOptions, ModelPackage, OfflineInput, OfflineOptions};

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

    // The recording: T_world_head at 60 Hz (T_world_device · T_device_head) and its SLAM points.
    let seq = Sequence::load(&sequence)?;
    #[allow(non_snake_case)]
    let (_, mut T_world_head) = seq.T_world_head_at(hmd2_core::ENGINE_FPS)?;
    T_world_head.truncate((seconds * hmd2_core::ENGINE_FPS) as usize);
    let points = seq.points.as_ref().map(|p| p.filtered(ConfidenceFilter::default())).unwrap_or_default();

    let mut engine = Engine::new(ModelPackage::open(&package)?, &EngineOptions::default())?;
    let input = OfflineInput {
        T_world_head: &T_world_head,
        points: (!points.is_empty()).then_some(points.as_slice()),
        image: None,
        offsets: None,
        height_m: None,
    };
    let out = sample_sequence(&mut engine, &input, &OfflineOptions::default(), |done, total| {
        eprint!("\r{done}/{total} frames");
    })?;
    eprintln!();
    eprintln!("stature {}", out.stature.describe());
    let motion = &out.motions[0];
    let heads = motion.T_world_head();
    let worst = heads.iter().zip(&T_world_head).map(|(a, b)| a.translation.distance(b.translation)).fold(0.0, f32::max);
    println!(
        "{}: {} frames ({:.1} s) with {} ({}), latency h = {}, PC condition {}; head joint within {:.1e} m of the \
         measured head; denoiser {:.2} s, PC {:.2} s, FK {:.2} s",
        seq.name,
        motion.frames(),
        motion.duration_s(),
        engine.package().manifest.name,
        engine.graph(),
        out.latency,
        if out.used_pc { "on" } else { "off" },
        worst,
        out.timings.denoiser.as_secs_f64(),
        (out.timings.voxels + out.timings.pc_encoder).as_secs_f64(),
        out.timings.fk.as_secs_f64(),
    );
    Ok(())
}
