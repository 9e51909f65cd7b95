//! Headless rendering: one frame of the 3D view into a PNG without a window (offscreen wgpu;
//! lavapipe in CI), for docs, tests and the frame-time benchmark.

use std::path::Path;

use hmd2_voxel::GpuContext;

use crate::camera::OrbitCamera;
use crate::error::{Result, ViewerError};
use crate::recording::{Body, Recording};
use crate::render::SceneRenderer;
use crate::scene::{build_scene, frame_params, ViewSettings};

/// An offscreen renderer on the first adapter wgpu offers (`WGPU_BACKEND`, `WGPU_ADAPTER_NAME`
/// are respected, as in hmd2-voxel).
pub struct Headless {
    /// The device and queue.
    pub gpu: GpuContext,
    /// The 3D view's renderer (the window's code).
    pub renderer: SceneRenderer,
}

impl Headless {
    /// Opens the adapter and builds the renderer.
    pub fn new() -> Result<Self> {
        let gpu = GpuContext::new()?;
        let renderer = SceneRenderer::new(gpu.device(), None);
        Ok(Self { gpu, renderer })
    }

    /// Renders frame `frame` of `rec` with `bodies` at `size` pixels. `camera`: `None` frames the
    /// body under the head as the window does at start ([`OrbitCamera::framing`]).
    pub fn render(
        &mut self,
        rec: &Recording,
        bodies: &[Body],
        frame: usize,
        size: [u32; 2],
        settings: &ViewSettings,
        camera: Option<&OrbitCamera>,
    ) -> Result<image::RgbaImage> {
        if rec.frames() == 0 {
            return Err(ViewerError::Input { path: rec.root.clone(), detail: "no frames".into() });
        }
        let frame = frame.min(rec.frames() - 1);
        let camera = camera.copied().unwrap_or_else(|| OrbitCamera::framing(&rec.T_world_head[frame]));
        self.renderer.set_points(self.gpu.device(), &rec.points, rec.id);
        let voxel_grid = if settings.layers.voxels { rec.voxel_grid(frame) } else { None };
        let draw = build_scene(rec, bodies, frame, settings, voxel_grid.as_deref());
        let params = frame_params(rec, &camera, size, settings);
        self.renderer.render_to_image(self.gpu.device(), self.gpu.queue(), size, &params, &draw)
    }

    /// The adapter's name and backend, e.g. "llvmpipe (…) (Vulkan)".
    pub fn adapter_name(&self) -> String {
        let info = self.gpu.adapter_info();
        format!("{} ({:?})", info.name, info.backend)
    }
}

/// Sets `XDG_RUNTIME_DIR` to a private directory when it is unset or not an absolute path, and
/// returns that directory (`None`: left as it was).
///
/// Mesa's Vulkan device-select layer opens a Wayland connection while wgpu enumerates adapters;
/// without a valid `XDG_RUNTIME_DIR` libwayland prints "error: XDG_RUNTIME_DIR is invalid or not
/// set in the environment." on every headless or X11 run, which reads like a failure but is not.
/// With a valid (empty) directory the connection just finds no compositor, silently. The
/// directory is `$TMPDIR/hmd2-viewer-runtime-<uid>`, mode 0700, reused across runs; one that
/// exists but is not a directory of this user with mode 0700 is not used.
///
/// Call it first thing in `main`, before any thread starts: it changes the environment.
pub fn ensure_xdg_runtime_dir() -> Option<std::path::PathBuf> {
    let valid = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| Path::new(&d).is_absolute());
    if valid {
        return None;
    }
    let dir = private_runtime_dir()?;
    std::env::set_var("XDG_RUNTIME_DIR", &dir);
    Some(dir)
}

#[cfg(unix)]
fn private_runtime_dir() -> Option<std::path::PathBuf> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    // The owner of /proc/self is this process's user (Linux); elsewhere the home directory's.
    let uid = std::fs::metadata("/proc/self").ok().or_else(|| std::fs::metadata(std::env::var_os("HOME")?).ok())?.uid();
    let dir = std::env::temp_dir().join(format!("hmd2-viewer-runtime-{uid}"));
    match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(_) => return None,
    }
    // Not a symlink, ours, private: anything else could be someone else's socket directory.
    let m = std::fs::symlink_metadata(&dir).ok()?;
    (m.is_dir() && m.uid() == uid && m.mode() & 0o777 == 0o700).then_some(dir)
}

#[cfg(not(unix))]
fn private_runtime_dir() -> Option<std::path::PathBuf> {
    None
}

/// Writes an image as PNG.
pub fn save_png(image: &image::RgbaImage, path: &Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| ViewerError::Input { path: dir.to_path_buf(), detail: e.to_string() })?;
    }
    image.save(path).map_err(|source| ViewerError::Image { path: path.to_path_buf(), source })
}

/// Mean absolute difference of two images over all RGB channels, in 0–255 levels; `None` when
/// the sizes differ. The one comparison the reference-image tests use.
pub fn mean_abs_diff(a: &image::RgbaImage, b: &image::RgbaImage) -> Option<f64> {
    if a.dimensions() != b.dimensions() {
        return None;
    }
    let mut sum = 0u64;
    for (p, q) in a.pixels().zip(b.pixels()) {
        for c in 0..3 {
            sum += (p.0[c] as i32 - q.0[c] as i32).unsigned_abs() as u64;
        }
    }
    Some(sum as f64 / (a.width() as f64 * a.height() as f64 * 3.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_abs_diff_counts_levels() {
        let a = image::RgbaImage::from_pixel(4, 2, image::Rgba([10, 20, 30, 255]));
        let mut b = a.clone();
        b.put_pixel(0, 0, image::Rgba([34, 20, 30, 0]));
        assert_eq!(mean_abs_diff(&a, &a), Some(0.0));
        assert!((mean_abs_diff(&a, &b).unwrap() - 24.0 / 24.0).abs() < 1e-12);
        assert_eq!(mean_abs_diff(&a, &image::RgbaImage::new(2, 2)), None);
    }
}
