//! `hmd2-viewer [SEQ] [--model DIR] [--motion FILE]`: the desktop replay window, or with
//! `--screenshot OUT.png --frame N [--size WxH] [--camera PRESET]` one frame rendered headless to
//! a PNG.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Parser;
use hmd2_viewer::camera::CameraPreset;
use hmd2_viewer::headless::{ensure_xdg_runtime_dir, save_png, Headless};
use hmd2_viewer::recording::{load_motion_file, Recording};
use hmd2_viewer::scene::ViewSettings;
use hmd2_viewer::{ViewerApp, ViewerOptions};

#[derive(Parser, Debug)]
#[command(version, about = "Replay a recording with the generated body over the SLAM points")]
struct Args {
    /// A sequence folder (Nymeria, bare Aria MPS, or `hmd2 dataset` output), as `hmd2 infer` takes.
    sequence: Option<PathBuf>,
    /// Model package to generate the body with (default: the shipped model in models/).
    #[arg(long)]
    model: Option<PathBuf>,
    /// A motion file to show (.glb, .bvh, .npz from `hmd2 infer`) instead of generating.
    #[arg(long)]
    motion: Option<PathBuf>,
    /// Render one frame to this PNG without a window and exit.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// The frame (60 Hz index) of the screenshot.
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// Screenshot size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720")]
    size: String,
    /// Samples K to generate (the diversity view shows them all in the screenshot).
    #[arg(long, default_value_t = 1)]
    samples: usize,
    /// Screenshot: show the voxel grid around the head.
    #[arg(long)]
    voxels: bool,
    /// Screenshot: where the camera looks from (the window's keys 1–4).
    #[arg(long, value_enum, default_value_t = CameraPreset::Orbit)]
    camera: CameraPreset,
}

fn parse_size(s: &str) -> Result<[u32; 2]> {
    let (w, h) = s.split_once(['x', 'X']).with_context(|| format!("--size {s}: expected WIDTHxHEIGHT"))?;
    let (w, h): (u32, u32) = (w.trim().parse()?, h.trim().parse()?);
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        bail!("--size {s}: each side must be 1–8192 pixels");
    }
    Ok([w, h])
}

fn screenshot(a: &Args, out: &Path) -> Result<()> {
    let seq = a.sequence.as_ref().context("--screenshot needs a sequence")?;
    let size = parse_size(&a.size)?;
    let rec = Recording::load(seq).with_context(|| format!("opening {}", seq.display()))?;
    let bodies = match (&a.motion, &a.model) {
        (Some(m), _) => load_motion_file(m)?,
        (None, model) => {
            let model = match model {
                Some(m) => Some(m.clone()),
                None => hmd2_infer::package::default_model()?,
            };
            match model {
                Some(m) => {
                    let mut req = hmd2_viewer::generate::GenerateRequest::new(m);
                    req.samples = a.samples;
                    let g = hmd2_viewer::generate::generate(&rec.T_world_head, &rec.filtered_points, &req, |_, _| {})?;
                    eprintln!("generated {} sample(s) with {} in {:.1} s", g.bodies.len(), g.model_name, g.wall_s);
                    g.bodies
                }
                None => Vec::new(),
            }
        }
    };
    let mut settings = ViewSettings::default();
    settings.layers.all_samples = bodies.len() > 1;
    settings.layers.voxels = a.voxels;
    let camera =
        rec.T_world_head.get(a.frame.min(rec.frames().saturating_sub(1))).map(|t| a.camera.camera(t, rec.floor_z));
    let mut headless = Headless::new()?;
    let t0 = std::time::Instant::now();
    let image = headless.render(&rec, &bodies, a.frame, size, &settings, camera.as_ref())?;
    save_png(&image, out)?;
    println!(
        "{}: frame {} of {} ({} points, {} bodies) at {}x{}, {} camera, on {} in {:.0} ms",
        out.display(),
        a.frame.min(rec.frames() - 1),
        rec.name,
        rec.points.len(),
        bodies.len() + rec.ground_truth.is_some() as usize,
        size[0],
        size[1],
        a.camera,
        headless.adapter_name(),
        t0.elapsed().as_secs_f64() * 1e3
    );
    Ok(())
}

fn main() -> Result<()> {
    // Before wgpu (or any thread) starts: Mesa's Vulkan loader layer connects to Wayland and
    // libwayland prints an alarming "error: XDG_RUNTIME_DIR is invalid or not set" without it.
    ensure_xdg_runtime_dir();
    use_venv_onnxruntime()?;
    let a = Args::parse();
    if let Some(out) = &a.screenshot {
        return screenshot(&a, out);
    }
    let options = ViewerOptions {
        sequence: a.sequence.clone(),
        model: a.model.clone().or_else(|| hmd2_infer::package::default_model().ok().flatten()),
        motion: a.motion.clone(),
        no_autogenerate: false,
    };
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1400.0, 850.0]).with_title("hmd2 viewer"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "hmd2-viewer",
        native,
        Box::new(move |cc| Ok(Box::new(ViewerApp::new(cc.wgpu_render_state.as_ref(), options)))),
    )
    .map_err(|e| anyhow::anyhow!("the window failed: {e}"))
}

/// Points the engine at ONNX Runtime when `ORT_DYLIB_PATH` is not set: the `.venv` that
/// `make venv` makes in the checkout, found upward from the current directory or the executable.
/// (The library never searches; without either it reports how to configure the runtime.)
fn use_venv_onnxruntime() -> Result<()> {
    if std::env::var_os(hmd2_infer::runtime::ORT_DYLIB_ENV).is_some_and(|v| !v.is_empty()) {
        return Ok(());
    }
    let exe_dir = std::env::current_exe().ok().and_then(|e| e.parent().map(std::path::Path::to_path_buf));
    let starts = [std::env::current_dir().ok(), exe_dir];
    let found = starts
        .iter()
        .flatten()
        .flat_map(|d| d.ancestors())
        .find_map(|d| hmd2_infer::runtime::find_in_venv(&d.join(".venv")));
    if let Some(lib) = found {
        hmd2_infer::runtime::set_library_path(lib)?;
    }
    Ok(())
}
