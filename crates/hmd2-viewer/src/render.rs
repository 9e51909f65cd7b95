//! The wgpu renderer of the 3D view: pipelines built once, buffers reused and grown, the scene
//! drawn into an offscreen colour + depth target. The window blits that target into egui's pass
//! ([`SceneRenderer::paint_blit`]); the headless mode reads it back ([`SceneRenderer::render_to_image`]).
//! The same code draws both, so the screenshot test checks what users see.

use glam::Mat4;
use hmd2_core::io::aria::ConfidenceFilter;
use wgpu::util::DeviceExt;

use crate::error::ViewerError;

/// Offscreen colour format (sRGB-encoded values in a linear format, as egui-wgpu expects).
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The scene pass's WGSL (points, lines, spheres).
pub const SCENE_SHADER: &str = include_str!("../../../shaders/viewer_scene.wgsl");
/// The WGSL that blits the offscreen target into egui's pass.
pub const BLIT_SHADER: &str = include_str!("../../../shaders/viewer_blit.wgsl");

/// One scene point: world position (m) and its SLAM uncertainties (`inv_dist_std` 1/m, `dist_std` m).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PointVertex {
    /// World position (m).
    pub position: [f32; 3],
    /// `[inv_dist_std, dist_std]`.
    pub confidence: [f32; 2],
}

/// A line-list vertex (two per segment), colour sRGB RGBA8.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LineVertex {
    /// World position (m).
    pub position: [f32; 3],
    /// sRGB RGBA8.
    pub color: [u8; 4],
}

/// A sphere drawn as a shaded camera-facing disc: centre (m), radius (m), sRGB RGBA8.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Disc {
    /// Centre (world, m) and radius (m).
    pub center_radius: [f32; 4],
    /// sRGB RGBA8.
    pub color: [u8; 4],
}

/// The lines and spheres of one frame (points live on the GPU, see [`SceneRenderer::set_points`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DrawList {
    /// Line-list vertices, two per segment.
    pub lines: Vec<LineVertex>,
    /// Spheres.
    pub discs: Vec<Disc>,
}

impl DrawList {
    /// Adds the segment `a`–`b`.
    pub fn line(&mut self, a: glam::Vec3, b: glam::Vec3, color: [u8; 4]) {
        self.lines.push(LineVertex { position: a.to_array(), color });
        self.lines.push(LineVertex { position: b.to_array(), color });
    }

    /// Adds a sphere.
    pub fn sphere(&mut self, center: glam::Vec3, radius: f32, color: [u8; 4]) {
        self.discs.push(Disc { center_radius: [center.x, center.y, center.z, radius], color });
    }
}

/// Camera and point settings of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameParams {
    /// World → view (right-handed, camera looks down −Z).
    pub view: Mat4,
    /// View → clip, wgpu depth range [0, 1].
    pub proj: Mat4,
    /// Point size in pixels; 0 hides the points.
    pub point_size_px: f32,
    /// Heights (m) mapped to the ends of the colour map.
    pub height_range: (f32, f32),
    /// Points pass when both uncertainties are below these (applied on the GPU).
    pub filter: ConfidenceFilter,
    /// Background, sRGB 0–1.
    pub background: [f32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CameraUniform {
    view_proj: [[f32; 4]; 4],
    view: [[f32; 4]; 4],
    proj: [[f32; 4]; 4],
    viewport: [f32; 4],
    points: [f32; 4],
    filter: [f32; 4],
}

struct Target {
    size: [u32; 2],
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
}

struct Blit {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    bind_group: Option<wgpu::BindGroup>,
}

/// Growable GPU buffer of `T`s.
struct Stream {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: Option<wgpu::Buffer>,
    capacity: u64,
    count: u32,
}

impl Stream {
    fn new(label: &'static str, usage: wgpu::BufferUsages) -> Self {
        Self { label, usage: usage | wgpu::BufferUsages::COPY_DST, buffer: None, capacity: 0, count: 0 }
    }

    fn upload<T: bytemuck::Pod>(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, items: &[T]) {
        let bytes: &[u8] = bytemuck::cast_slice(items);
        self.count = items.len() as u32;
        if bytes.is_empty() {
            return;
        }
        if bytes.len() as u64 > self.capacity {
            let capacity = (bytes.len() as u64).next_power_of_two().max(4096);
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: capacity,
                usage: self.usage,
                mapped_at_creation: false,
            }));
            self.capacity = capacity;
        }
        if let Some(b) = &self.buffer {
            queue.write_buffer(b, 0, bytes);
        }
    }
}

/// Pipelines and buffers of the 3D view.
pub struct SceneRenderer {
    uniform: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    points_pipeline: wgpu::RenderPipeline,
    lines_pipeline: wgpu::RenderPipeline,
    discs_pipeline: wgpu::RenderPipeline,
    points: Option<wgpu::Buffer>,
    point_count: u32,
    points_generation: u64,
    lines: Stream,
    discs: Stream,
    target: Option<Target>,
    blit: Option<Blit>,
}

impl SceneRenderer {
    /// Builds the pipelines. `blit_format`: the format of the pass the window blits into (egui's
    /// target format); `None` for headless use.
    pub fn new(device: &wgpu::Device, blit_format: Option<wgpu::TextureFormat>) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("viewer_scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SCENE_SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewer camera"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("viewer camera"),
            contents: bytemuck::bytes_of(&CameraUniform::zeroed_identity()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewer camera"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("viewer scene"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |label: &str,
                        vs: &str,
                        fs: &str,
                        buffer: wgpu::VertexBufferLayout<'_>,
                        topology: wgpu::PrimitiveTopology,
                        blend: Option<wgpu::BlendState>| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &[Some(buffer)],
                },
                primitive: wgpu::PrimitiveState { topology, ..Default::default() },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let points_pipeline = pipeline(
            "viewer points",
            "vs_points",
            "fs_points",
            wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<PointVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x2],
            },
            wgpu::PrimitiveTopology::TriangleStrip,
            None,
        );
        let lines_pipeline = pipeline(
            "viewer lines",
            "vs_lines",
            "fs_lines",
            wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<LineVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4],
            },
            wgpu::PrimitiveTopology::LineList,
            Some(wgpu::BlendState::ALPHA_BLENDING),
        );
        let discs_pipeline = pipeline(
            "viewer discs",
            "vs_discs",
            "fs_discs",
            wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Disc>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &wgpu::vertex_attr_array![0 => Float32x4, 1 => Unorm8x4],
            },
            wgpu::PrimitiveTopology::TriangleStrip,
            None,
        );
        let blit = blit_format.map(|format| Blit::new(device, format));
        Self {
            uniform,
            bind_group,
            points_pipeline,
            lines_pipeline,
            discs_pipeline,
            points: None,
            point_count: 0,
            points_generation: u64::MAX,
            lines: Stream::new("viewer lines", wgpu::BufferUsages::VERTEX),
            discs: Stream::new("viewer discs", wgpu::BufferUsages::VERTEX),
            target: None,
            blit,
        }
    }

    /// Uploads the scene points once per `generation` (the recording's id); a no-op otherwise.
    pub fn set_points(&mut self, device: &wgpu::Device, points: &[PointVertex], generation: u64) {
        if generation == self.points_generation {
            return;
        }
        self.points_generation = generation;
        self.point_count = points.len() as u32;
        self.points = (!points.is_empty()).then(|| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("viewer points"),
                contents: bytemuck::cast_slice(points),
                usage: wgpu::BufferUsages::VERTEX,
            })
        });
    }

    fn ensure_target(&mut self, device: &wgpu::Device, size: [u32; 2]) {
        let size = [size[0].max(1), size[1].max(1)];
        if self.target.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        let extent = wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: 1 };
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let color = texture(
            "viewer colour",
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = texture("viewer depth", DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let color_view = color.create_view(&Default::default());
        if let Some(b) = &mut self.blit {
            b.bind(device, &color_view);
        }
        self.target = Some(Target { size, color, color_view, depth_view: depth.create_view(&Default::default()) });
    }

    /// Encodes one frame of size `size` (pixels) into the offscreen target.
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        size: [u32; 2],
        params: &FrameParams,
        draw: &DrawList,
    ) {
        self.ensure_target(device, size);
        let Some(target) = &self.target else { return };
        let [w, h] = target.size;
        let uniform = CameraUniform {
            view_proj: (params.proj * params.view).to_cols_array_2d(),
            view: params.view.to_cols_array_2d(),
            proj: params.proj.to_cols_array_2d(),
            viewport: [w as f32, h as f32, 1.0 / w as f32, 1.0 / h as f32],
            points: [params.point_size_px, params.height_range.0, params.height_range.1, 0.0],
            filter: [params.filter.max_inv_dist_std, params.filter.max_dist_std, 0.0, 0.0],
        };
        queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&uniform));
        self.lines.upload(device, queue, &draw.lines);
        self.discs.upload(device, queue, &draw.discs);
        let [r, g, b] = params.background;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("viewer scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target.color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r: r as f64, g: g as f64, b: b as f64, a: 1.0 }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target.depth_view,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &self.bind_group, &[]);
        if let (Some(points), true) = (&self.points, params.point_size_px > 0.0) {
            pass.set_pipeline(&self.points_pipeline);
            pass.set_vertex_buffer(0, points.slice(..));
            pass.draw(0..4, 0..self.point_count);
        }
        if let (Some(lines), n @ 1..) = (&self.lines.buffer, self.lines.count) {
            pass.set_pipeline(&self.lines_pipeline);
            pass.set_vertex_buffer(0, lines.slice(..));
            pass.draw(0..n, 0..1);
        }
        if let (Some(discs), n @ 1..) = (&self.discs.buffer, self.discs.count) {
            pass.set_pipeline(&self.discs_pipeline);
            pass.set_vertex_buffer(0, discs.slice(..));
            pass.draw(0..4, 0..n);
        }
    }

    /// Draws the offscreen image into egui's pass (its viewport is the 3D view's rectangle).
    pub fn paint_blit(&self, pass: &mut wgpu::RenderPass<'static>) {
        if let Some(Blit { pipeline, bind_group: Some(bg), .. }) = &self.blit {
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, bg, &[]);
            pass.draw(0..3, 0..1);
        }
    }

    /// Renders one frame and reads it back as an RGBA image (headless mode, tests, benchmarks).
    pub fn render_to_image(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        size: [u32; 2],
        params: &FrameParams,
        draw: &DrawList,
    ) -> Result<image::RgbaImage, ViewerError> {
        let mut encoder = device.create_command_encoder(&Default::default());
        self.render(device, queue, &mut encoder, size, params, draw);
        self.read_back(device, queue, encoder)
    }

    /// Copies the target to a buffer after `encoder`'s commands and waits for it.
    fn read_back(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        mut encoder: wgpu::CommandEncoder,
    ) -> Result<image::RgbaImage, ViewerError> {
        let target = self.target.as_ref().ok_or_else(|| ViewerError::Gpu("nothing rendered yet".into()))?;
        let [w, h] = target.size;
        let row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("viewer read-back"),
            size: row as u64 * h as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &target.color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &staging,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: Some(h) },
            },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
        queue.submit([encoder.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| ViewerError::Gpu(format!("poll: {e}")))?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(ViewerError::Gpu(format!("map: {e}"))),
            Err(e) => return Err(ViewerError::Gpu(format!("map: {e}"))),
        }
        let mut pixels = Vec::with_capacity((w * h * 4) as usize);
        {
            let view = slice.get_mapped_range().map_err(|e| ViewerError::Gpu(format!("mapped range: {e}")))?;
            for y in 0..h as usize {
                let start = y * row as usize;
                pixels.extend_from_slice(&view[start..start + w as usize * 4]);
            }
        }
        staging.unmap();
        image::RgbaImage::from_raw(w, h, pixels).ok_or_else(|| ViewerError::Gpu("read-back size".into()))
    }
}

impl CameraUniform {
    fn zeroed_identity() -> Self {
        Self {
            view_proj: Mat4::IDENTITY.to_cols_array_2d(),
            view: Mat4::IDENTITY.to_cols_array_2d(),
            proj: Mat4::IDENTITY.to_cols_array_2d(),
            viewport: [1.0; 4],
            points: [0.0; 4],
            filter: [0.0; 4],
        }
    }
}

impl Blit {
    fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("viewer_blit.wgsl"),
            source: wgpu::ShaderSource::Wgsl(BLIT_SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("viewer blit"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("viewer blit"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("viewer blit"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_blit"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_blit"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("viewer blit"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        Self { pipeline, layout, sampler, bind_group: None }
    }

    fn bind(&mut self, device: &wgpu::Device, view: &wgpu::TextureView) {
        self.bind_group = Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("viewer blit"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(view) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&self.sampler) },
            ],
        }));
    }
}
