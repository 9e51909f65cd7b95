//! The eframe app: a side panel (sequence and model, layers, metrics, generation, export), a
//! timeline at the bottom, and the 3D view in the middle, drawn by [`SceneRenderer`] through an
//! egui-wgpu paint callback. Errors land in the side panel, never in a crash.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use egui::{Key, RichText};
use hmd2_voxel::VoxelGrid;

use crate::camera::{CameraPreset, OrbitCamera};
use crate::generate::{GenerateRequest, GenerationJob};
use crate::recording::{foot_contacts, frame_metrics, load_motion_file, Body, Recording};
use crate::render::{DrawList, FrameParams, PointVertex, SceneRenderer};
use crate::scene::{build_scene, frame_params, ViewSettings};

/// What the viewer opens at start.
#[derive(Debug, Clone, Default)]
pub struct ViewerOptions {
    /// A sequence folder to open.
    pub sequence: Option<PathBuf>,
    /// A model package to generate the body with (default: the shipped model, when no motion).
    pub model: Option<PathBuf>,
    /// A motion file (glb/bvh/npz) to show instead of generating.
    pub motion: Option<PathBuf>,
    /// Do not start generating on open (tests; the Generate button still works).
    pub no_autogenerate: bool,
}

/// The keyboard shortcuts, as the help panel lists them.
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("Space", "play / pause"),
    ("Left / Right", "one frame back / forward"),
    ("Shift + Left / Right", "one second back / forward"),
    ("Home / End", "first / last frame"),
    ("F", "follow the head on / off"),
    ("R", "reset the camera to frame the body (the current preset)"),
    ("1 / 2 / 3 / 4", "camera preset: orbit / side (feet on the floor) / front / top"),
    ("H or F1", "this help"),
    ("drag", "orbit"),
    ("right or middle drag", "pan"),
    ("scroll", "zoom"),
];

/// Playback speeds offered in the timeline.
pub const SPEEDS: &[f32] = &[0.25, 0.5, 1.0, 2.0, 4.0];

/// The viewer's state.
pub struct ViewerApp {
    /// The open sequence.
    pub recording: Option<Recording>,
    /// The shown bodies (samples) and where they came from.
    pub bodies: Vec<Body>,
    /// Where [`Self::bodies`] came from (a file, a model), for the side panel.
    pub bodies_source: String,
    /// Layers, point filter, the selected sample.
    pub settings: ViewSettings,
    /// The 3D view's camera.
    pub camera: OrbitCamera,
    /// The preset the camera was last placed by (R re-applies it).
    pub camera_preset: CameraPreset,
    /// Keep the camera's target under the head as the frame changes (F).
    pub follow_head: bool,
    /// Current 60 Hz frame of the recording.
    pub frame: usize,
    /// Whether playback runs.
    pub playing: bool,
    /// Playback speed (one of [`SPEEDS`]).
    pub speed: f32,
    play_clock_s: f64,
    /// Whether the help window is open (H, F1).
    pub show_help: bool,
    /// Errors for the side panel, oldest first.
    pub errors: Vec<String>,
    /// The last status line (what was opened, generated, written).
    pub status: String,
    job: Option<GenerationJob>,
    /// The settings of the next generation (the Generate section).
    pub request: GenerateRequest,
    model_text: String,
    sequence_text: String,
    motion_text: String,
    export_text: String,
    voxel_cache: Option<(usize, Box<VoxelGrid>)>,
    /// One line about the model package in the model field (or why it cannot be used).
    model_info: String,
    /// Whether a wgpu render state was available (false: the 3D view says so instead of drawing).
    has_wgpu: bool,
}

impl ViewerApp {
    /// Creates the app; `render_state` is eframe's (or egui_kittest's) wgpu state.
    pub fn new(render_state: Option<&egui_wgpu::RenderState>, options: ViewerOptions) -> Self {
        if let Some(rs) = render_state {
            let renderer = SceneRenderer::new(&rs.device, Some(rs.target_format));
            rs.renderer.write().callback_resources.insert(renderer);
        }
        let model = options.model.clone().or_else(|| hmd2_infer::package::default_model().ok().flatten());
        let mut app = Self {
            recording: None,
            bodies: Vec::new(),
            bodies_source: String::new(),
            settings: ViewSettings::default(),
            camera: OrbitCamera::framing(&hmd2_core::Iso3::IDENTITY),
            camera_preset: CameraPreset::default(),
            follow_head: false,
            frame: 0,
            playing: false,
            speed: 1.0,
            play_clock_s: 0.0,
            show_help: false,
            errors: Vec::new(),
            status: String::new(),
            job: None,
            request: GenerateRequest::new(model.clone().unwrap_or_default()),
            model_text: model.map(|m| m.display().to_string()).unwrap_or_default(),
            sequence_text: String::new(),
            motion_text: String::new(),
            export_text: String::new(),
            voxel_cache: None,
            model_info: String::new(),
            has_wgpu: render_state.is_some(),
        };
        app.check_model();
        if let Some(seq) = &options.sequence {
            app.open_sequence(seq);
        }
        match (&options.motion, app.recording.is_some()) {
            (Some(m), _) => app.open_motion(m),
            (None, true) if !options.no_autogenerate && options.model.is_some() => app.start_generation(),
            _ => {}
        }
        app
    }

    /// Opens a sequence; errors are kept for the side panel.
    pub fn open_sequence(&mut self, path: &Path) {
        self.sequence_text = path.display().to_string();
        match Recording::load(path) {
            Ok(rec) => {
                self.camera = self.camera_preset.camera(&rec.T_world_head[0], rec.floor_z);
                self.frame = 0;
                self.play_clock_s = 0.0;
                self.voxel_cache = None;
                self.bodies.clear();
                self.bodies_source.clear();
                // The working directory, not the sequence folder: recordings are often read-only data.
                self.export_text = format!("{}-body.glb", rec.name);
                self.status = format!("opened {}", rec.name);
                self.recording = Some(rec);
            }
            Err(e) => self.errors.push(format!("cannot open the sequence: {e}")),
        }
    }

    /// Shows the bodies of a motion file.
    pub fn open_motion(&mut self, path: &Path) {
        self.motion_text = path.display().to_string();
        match load_motion_file(path) {
            Ok(bodies) => {
                self.status = format!("{} sample(s) from {}", bodies.len(), path.display());
                self.bodies = bodies;
                self.bodies_source = path.display().to_string();
                self.settings.sample = 0;
            }
            Err(e) => self.errors.push(format!("cannot open the motion: {e}")),
        }
    }

    /// Reads the manifest of the package in the model field into the one-line description shown
    /// under it (or why the package cannot be used).
    pub fn check_model(&mut self) {
        let path = PathBuf::from(self.model_text.trim());
        self.model_info = if self.model_text.trim().is_empty() {
            "no model package (models/ has none): load a motion file instead".into()
        } else {
            match hmd2_infer::ModelPackage::open(&path) {
                Ok(p) => {
                    let m = &p.manifest;
                    format!(
                        "{} ({}): T = {} at {} Hz, {} joints, default h = {}, S = {}, points: {}",
                        m.name,
                        m.kind,
                        m.window,
                        m.fps,
                        m.motion_dim / 6,
                        m.defaults.latency,
                        m.defaults.steps,
                        if m.conditions.pc { "yes" } else { "no" }
                    )
                }
                Err(e) => format!("not usable: {e}"),
            }
        };
    }

    /// Starts generating with [`Self::request`] in the background.
    pub fn start_generation(&mut self) {
        let Some(rec) = &self.recording else {
            self.errors.push("open a sequence before generating".into());
            return;
        };
        if self.job.is_some() {
            return;
        }
        self.request.model = PathBuf::from(self.model_text.trim());
        self.job = Some(GenerationJob::spawn(rec, self.request.clone()));
        self.status = format!("generating with {}", self.request.model.display());
    }

    /// Whether a generation is running.
    pub fn generating(&self) -> bool {
        self.job.is_some()
    }

    fn poll_generation(&mut self, ctx: &egui::Context) {
        let Some(job) = &self.job else { return };
        match job.poll() {
            None => ctx.request_repaint(),
            Some(Ok(g)) => {
                self.status = format!(
                    "{}: {} sample(s), h={}, S={}{} in {:.1} s; stature {}",
                    g.model_name,
                    g.bodies.len(),
                    g.latency,
                    g.steps,
                    if g.used_pc { "" } else { ", no PC" },
                    g.wall_s,
                    g.stature.describe()
                );
                self.bodies_source = format!("generated by {}", g.model_name);
                self.bodies = g.bodies;
                self.settings.sample = 0;
                self.job = None;
            }
            Some(Err(e)) => {
                self.errors.push(format!("generation failed: {e}"));
                self.job = None;
            }
        }
    }

    /// Number of 60 Hz frames of the open recording (0 without one).
    pub fn frames(&self) -> usize {
        self.recording.as_ref().map_or(0, Recording::frames)
    }

    fn set_frame(&mut self, f: isize) {
        let last = self.frames().saturating_sub(1) as isize;
        self.frame = f.clamp(0, last.max(0)) as usize;
        self.play_clock_s = self.frame as f64 / hmd2_core::ENGINE_FPS;
    }

    /// Advances playback by `dt` seconds of wall time.
    pub fn advance(&mut self, dt: f64) {
        if !self.playing || self.frames() == 0 {
            return;
        }
        self.play_clock_s += dt * self.speed as f64;
        let f = (self.play_clock_s * hmd2_core::ENGINE_FPS) as usize;
        if f >= self.frames() {
            self.frame = self.frames() - 1;
            self.playing = false;
        } else {
            self.frame = f;
        }
    }

    fn keyboard(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let preset_keys = [Key::Num1, Key::Num2, Key::Num3, Key::Num4];
        let preset = ctx.input(|i| preset_keys.iter().position(|k| i.key_pressed(*k)));
        if let Some(p) = preset {
            self.set_camera_preset(CameraPreset::ALL[p]);
        }
        let (space, left, right, home, end, shift, f, r, help) = ctx.input(|i| {
            (
                i.key_pressed(Key::Space),
                i.key_pressed(Key::ArrowLeft),
                i.key_pressed(Key::ArrowRight),
                i.key_pressed(Key::Home),
                i.key_pressed(Key::End),
                i.modifiers.shift,
                i.key_pressed(Key::F),
                i.key_pressed(Key::R),
                i.key_pressed(Key::H) || i.key_pressed(Key::F1),
            )
        });
        let step = if shift { hmd2_core::ENGINE_FPS as isize } else { 1 };
        if space {
            self.toggle_play();
        }
        if left {
            self.set_frame(self.frame as isize - step);
        }
        if right {
            self.set_frame(self.frame as isize + step);
        }
        if home {
            self.set_frame(0);
        }
        if end {
            self.set_frame(self.frames() as isize);
        }
        if f {
            self.follow_head = !self.follow_head;
        }
        if r {
            self.reset_camera();
        }
        if help {
            self.show_help = !self.show_help;
        }
    }

    fn toggle_play(&mut self) {
        if !self.playing && self.frame + 1 >= self.frames() {
            self.set_frame(0);
        }
        self.playing = !self.playing;
        self.play_clock_s = self.frame as f64 / hmd2_core::ENGINE_FPS;
    }

    fn reset_camera(&mut self) {
        if let Some(rec) = &self.recording {
            self.camera = self.camera_preset.camera(&rec.T_world_head[self.frame], rec.floor_z);
        }
    }

    /// Places the camera by `preset` around the body at the current frame (keys 1–4, the
    /// Camera buttons).
    pub fn set_camera_preset(&mut self, preset: CameraPreset) {
        self.camera_preset = preset;
        self.reset_camera();
    }

    fn side_panel(&mut self, ui: &mut egui::Ui) {
        egui::ScrollArea::vertical().show(ui, |ui| {
            ui.heading("hmd2 viewer");
            if !self.errors.is_empty() {
                ui.separator();
                ui.label(RichText::new("Errors").strong().color(egui::Color32::LIGHT_RED));
                for e in &self.errors {
                    ui.label(RichText::new(e).color(egui::Color32::LIGHT_RED));
                }
                if ui.button("Clear errors").clicked() {
                    self.errors.clear();
                }
            }
            ui.separator();
            let label = ui.label(RichText::new("Sequence").strong());
            ui.horizontal(|ui| {
                ui.text_edit_singleline(&mut self.sequence_text).labelled_by(label.id);
                if ui.button("Open").clicked() {
                    let p = PathBuf::from(self.sequence_text.trim());
                    self.open_sequence(&p);
                }
            });
            if let Some(rec) = &self.recording {
                ui.label(format!("{}: {:.1} s, {} frames at 60 Hz", rec.name, rec.duration_s(), rec.frames()));
                ui.label(format!(
                    "{} points ({} pass the default filter); floor at z = {:.2} m",
                    rec.points.len(),
                    rec.filtered_points.len(),
                    rec.floor_z
                ));
                ui.label(if rec.ground_truth.is_some() { "ground truth: yes" } else { "ground truth: none" });
            }
            ui.horizontal(|ui| {
                let label = ui.label("Motion file");
                ui.text_edit_singleline(&mut self.motion_text).labelled_by(label.id);
                if ui.button("Load").clicked() {
                    let p = PathBuf::from(self.motion_text.trim());
                    self.open_motion(&p);
                }
            });
            if !self.bodies_source.is_empty() {
                ui.label(format!("shown: {} ({} sample(s))", self.bodies_source, self.bodies.len()));
            }

            ui.separator();
            ui.label(RichText::new("Layers").strong());
            let l = &mut self.settings.layers;
            ui.checkbox(&mut l.points, "Points");
            ui.checkbox(&mut l.trajectory, "Trajectory");
            ui.checkbox(&mut l.trail, "Head and trail");
            ui.checkbox(&mut l.body, "Body");
            ui.checkbox(&mut l.all_samples, "All samples");
            ui.checkbox(&mut l.ground_truth, "Ground truth");
            ui.checkbox(&mut l.voxels, "Voxel grid (model input)");
            ui.checkbox(&mut l.floor_grid, "Floor grid");
            ui.add(egui::Slider::new(&mut self.settings.point_size_px, 1.0..=8.0).text("point size (px)"));
            ui.add(
                egui::Slider::new(&mut self.settings.filter.max_dist_std, 0.005..=0.5)
                    .logarithmic(true)
                    .text("max dist_std (m)"),
            );
            ui.add(
                egui::Slider::new(&mut self.settings.filter.max_inv_dist_std, 0.0001..=0.05)
                    .logarithmic(true)
                    .text("max inv_dist_std"),
            );
            if self.bodies.len() > 1 {
                let n = self.bodies.len() - 1;
                ui.add(egui::Slider::new(&mut self.settings.sample, 0..=n).text("sample"));
            }
            ui.checkbox(&mut self.follow_head, "Follow the head (F)");
            ui.horizontal(|ui| {
                ui.label("Camera");
                for (k, p) in CameraPreset::ALL.into_iter().enumerate() {
                    let button = ui.selectable_label(self.camera_preset == p, p.name());
                    if button.on_hover_text(format!("key {}", k + 1)).clicked() {
                        self.set_camera_preset(p);
                    }
                }
            });

            self.metrics_ui(ui);
            self.generate_ui(ui);
            self.export_ui(ui);
            ui.separator();
            if ui.button("Help (H)").clicked() {
                self.show_help = !self.show_help;
            }
            if !self.status.is_empty() {
                ui.label(RichText::new(&self.status).weak());
            }
        });
    }

    fn metrics_ui(&self, ui: &mut egui::Ui) {
        let (Some(rec), Some(body)) = (&self.recording, self.bodies.get(self.settings.sample)) else { return };
        ui.separator();
        ui.label(RichText::new("This frame").strong());
        let t = rec.times_s[self.frame];
        if let Some(gt) = &rec.ground_truth {
            match frame_metrics(body, gt, t) {
                Some(m) => {
                    ui.label(format!(
                        "MPJPE {:.1} cm, hand PE {:.1} cm ({} joints)",
                        m.mpjpe_cm, m.hand_pe_cm, m.joints
                    ));
                }
                None => {
                    ui.label("no joints in common with the ground truth");
                }
            }
        }
        let contacts = foot_contacts(body, body.frame_at(t), rec.floor_z);
        let touching: Vec<&str> = contacts.iter().filter(|(_, c)| *c).map(|(n, _)| n.as_str()).collect();
        ui.label(format!(
            "foot contact: {}",
            if touching.is_empty() { "none".to_string() } else { touching.join(", ") }
        ));
    }

    fn generate_ui(&mut self, ui: &mut egui::Ui) {
        ui.separator();
        ui.label(RichText::new("Generate").strong());
        ui.horizontal(|ui| {
            let label = ui.label("Model");
            if ui.text_edit_singleline(&mut self.model_text).labelled_by(label.id).lost_focus() {
                self.check_model();
            }
        });
        ui.label(RichText::new(&self.model_info).small());
        ui.add(egui::Slider::new(&mut self.request.latency, 1..=240).text("latency h (frames)"));
        let mut steps = self.request.steps.unwrap_or(0);
        ui.add(egui::Slider::new(&mut steps, 0..=50).text("DDIM steps (0: package default)"));
        self.request.steps = (steps > 0).then_some(steps);
        ui.add(egui::Slider::new(&mut self.request.samples, 1..=8).text("samples K"));
        match &self.job {
            Some(job) => {
                ui.add(egui::ProgressBar::new(job.progress()).show_percentage().text("generating"));
            }
            None => {
                if ui.add_enabled(self.recording.is_some(), egui::Button::new("Generate")).clicked() {
                    self.start_generation();
                }
            }
        }
    }

    fn export_ui(&mut self, ui: &mut egui::Ui) {
        if self.bodies.is_empty() {
            return;
        }
        ui.separator();
        let label = ui.label(RichText::new("Export the shown sample").strong());
        ui.text_edit_singleline(&mut self.export_text).labelled_by(label.id);
        ui.horizontal(|ui| {
            if ui.button("Export .glb").clicked() {
                self.export(true);
            }
            if ui.button("Export .bvh").clicked() {
                self.export(false);
            }
        });
    }

    fn export(&mut self, glb: bool) {
        let Some(body) = self.bodies.get(self.settings.sample) else { return };
        let path = PathBuf::from(self.export_text.trim()).with_extension(if glb { "glb" } else { "bvh" });
        let result = if glb {
            hmd2_core::io::gltf::write_glb(&path, &body.motion, &Default::default())
        } else {
            hmd2_core::io::bvh::write_bvh(&path, &body.motion, &Default::default())
        };
        match result {
            Ok(()) => self.status = format!("wrote {}", path.display()),
            Err(e) => self.errors.push(format!("export failed: {e}")),
        }
    }

    fn timeline(&mut self, ui: &mut egui::Ui) {
        let frames = self.frames();
        ui.horizontal(|ui| {
            let label = if self.playing { "Pause" } else { "Play" };
            if ui.add_enabled(frames > 0, egui::Button::new(label)).clicked() {
                self.toggle_play();
            }
            if ui.button("|<").on_hover_text("first frame (Home)").clicked() {
                self.set_frame(0);
            }
            if ui.button("<").on_hover_text("previous frame (Left)").clicked() {
                self.set_frame(self.frame as isize - 1);
            }
            if ui.button(">").on_hover_text("next frame (Right)").clicked() {
                self.set_frame(self.frame as isize + 1);
            }
            egui::ComboBox::from_label("speed").selected_text(format!("{}x", self.speed)).show_ui(ui, |ui| {
                for &s in SPEEDS {
                    ui.selectable_value(&mut self.speed, s, format!("{s}x"));
                }
            });
            let t = self.recording.as_ref().map_or(0.0, |r| r.times_s[self.frame]);
            let total = self.recording.as_ref().map_or(0.0, Recording::duration_s);
            ui.label(format!("{t:7.2} s / {total:.2} s  frame {}", self.frame));
        });
        let mut f = self.frame;
        let width = ui.available_width();
        ui.spacing_mut().slider_width = (width - 60.0).max(100.0);
        if ui
            .add_enabled(
                frames > 0,
                egui::Slider::new(&mut f, 0..=frames.saturating_sub(1)).show_value(false).text("frame"),
            )
            .changed()
        {
            self.set_frame(f as isize);
        }
    }

    fn help_window(&mut self, ctx: &egui::Context) {
        let mut open = self.show_help;
        egui::Window::new("Help").open(&mut open).resizable(false).show(ctx, |ui| {
            egui::Grid::new("shortcuts").striped(true).show(ui, |ui| {
                for (k, what) in SHORTCUTS {
                    ui.label(RichText::new(*k).monospace());
                    ui.label(*what);
                    ui.end_row();
                }
            });
        });
        self.show_help = open;
    }

    fn viewport(&mut self, ui: &mut egui::Ui) {
        let rect = ui.available_rect_before_wrap();
        let response = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        let delta = response.drag_delta();
        if response.dragged_by(egui::PointerButton::Primary) {
            self.camera.orbit(delta.x, delta.y);
        } else if response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
        {
            self.camera.pan(delta.x, delta.y, rect.height());
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta().y);
            if scroll != 0.0 {
                self.camera.zoom(scroll);
            }
        }
        let Some(rec) = &self.recording else {
            ui.put(rect, egui::Label::new("Open a sequence (side panel) or pass one on the command line."));
            return;
        };
        if self.follow_head {
            self.camera.follow(&rec.T_world_head[self.frame]);
        }
        if !self.has_wgpu {
            ui.put(rect, egui::Label::new("No wgpu device: the 3D view needs the wgpu renderer."));
            return;
        }
        let voxel_grid = if self.settings.layers.voxels {
            if self.voxel_cache.as_ref().is_none_or(|(f, _)| *f != self.frame) {
                self.voxel_cache = rec.voxel_grid(self.frame).map(|g| (self.frame, g));
            }
            self.voxel_cache.as_ref().map(|(_, g)| &**g)
        } else {
            None
        };
        let ppp = ui.ctx().pixels_per_point();
        let size = [(rect.width() * ppp).round().max(1.0) as u32, (rect.height() * ppp).round().max(1.0) as u32];
        let draw = build_scene(rec, &self.bodies, self.frame, &self.settings, voxel_grid);
        let params = frame_params(rec, &self.camera, size, &self.settings);
        let callback = ViewportCallback { size, params, draw, points: rec.points.clone(), recording_id: rec.id };
        ui.painter().add(egui_wgpu::Callback::new_paint_callback(rect, callback));
    }
}

/// One frame of the 3D view, handed to egui-wgpu.
struct ViewportCallback {
    size: [u32; 2],
    params: FrameParams,
    draw: DrawList,
    points: Arc<Vec<PointVertex>>,
    recording_id: u64,
}

impl egui_wgpu::CallbackTrait for ViewportCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(r) = resources.get_mut::<SceneRenderer>() {
            r.set_points(device, &self.points, self.recording_id);
            r.render(device, queue, encoder, self.size, &self.params, &self.draw);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(r) = resources.get::<SceneRenderer>() {
            r.paint_blit(pass);
        }
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.poll_generation(&ctx);
        self.keyboard(&ctx);
        let dt = ctx.input(|i| i.stable_dt) as f64;
        self.advance(dt.min(0.1));
        if self.playing {
            ctx.request_repaint();
        }
        egui::Panel::left("side").resizable(true).default_size(300.0).show(ui, |ui| self.side_panel(ui));
        egui::Panel::bottom("timeline").show(ui, |ui| self.timeline(ui));
        egui::CentralPanel::no_frame().show(ui, |ui| self.viewport(ui));
        self.help_window(&ctx);
    }
}
