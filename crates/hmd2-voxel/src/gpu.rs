//! The GPU path: `shaders/voxel_distance.wgsl` through wgpu.
//!
//! [`GpuContext`] holds the device, the queue and the two pipelines (compiled once). A
//! [`GpuVoxelizer`] uploads one [`SceneIndex`] (points, hash table) once and keeps its frame,
//! output and read-back buffers between calls, growing them only when a larger batch arrives.
//! One submission handles up to [`MAX_FRAMES_PER_SUBMIT`] frames; longer sequences are split.
//!
//! Per submission: a `fill` pass writes 0.1 m everywhere, then `voxel_distance` runs one
//! invocation per (frame, voxel, chunk) — dispatch z is the chunk: each invocation scans at most
//! `chunk_size` of its voxel's candidate points, so no invocation exceeds lavapipe's loop cap
//! (docs/design.md §5); the number of chunks comes from a bound on the candidates of any voxel,
//! computed when the scene is uploaded. Chunks combine by `atomicMin` on the f32 bits.
//!
//! **No GPU**: [`GpuContext::new`] returns [`VoxelError::GpuUnavailable`]. On Linux without a GPU,
//! lavapipe (`mesa-vulkan-drivers`) provides a software Vulkan device.

use std::collections::HashMap;
use std::sync::mpsc;

use bytemuck::{Pod, Zeroable};
use hmd2_core::Iso3;

use crate::cube::{RelCube, VOXEL_OFFSETS_M};
use crate::error::VoxelError;
use crate::index::SceneIndex;
use crate::{VoxelGrid, VOXELS_PER_FRAME};

/// The WGSL source of the kernel.
pub const SHADER_SOURCE: &str = include_str!("../../../shaders/voxel_distance.wgsl");
/// Frames in one submission at most (16 MB of values per 4096 frames).
pub const MAX_FRAMES_PER_SUBMIT: usize = 16_384;
/// Most points one invocation scans (keeps every invocation far below 65,535 loop iterations).
pub const MAX_CHUNK_SIZE: u32 = 32_768;
const WORKGROUP_SIZE: u32 = 64;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    offsets: [f32; 12],
    n_values: u32,
    table_mask: u32,
    max_probe: u32,
    chunk_size: u32,
    row_pitch: u32,
    _pad: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GpuFrame {
    centre: [f32; 4],
    heading: [f32; 4],
}

impl From<&RelCube> for GpuFrame {
    fn from(c: &RelCube) -> Self {
        Self { centre: [c.centre[0], c.centre[1], c.centre[2], 0.0], heading: [c.cos, c.sin, 0.0, 0.0] }
    }
}

/// A wgpu device with the voxel pipelines. Cheap to clone (shared handles).
#[derive(Clone, Debug)]
pub struct GpuContext {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    layout: wgpu::BindGroupLayout,
    fill: wgpu::ComputePipeline,
    main: wgpu::ComputePipeline,
}

impl GpuContext {
    /// Opens the first adapter wgpu offers (respects `WGPU_BACKEND`, `WGPU_ADAPTER_NAME`, …) and
    /// compiles the pipelines.
    pub fn new() -> Result<Self, VoxelError> {
        pollster::block_on(Self::new_async())
    }

    async fn new_async() -> Result<Self, VoxelError> {
        // Without `WGPU_BACKEND`, try the primary backends (Vulkan, Metal, DX12) first: the GL
        // backend's EGL probing is slow and noisy on headless machines; fall back to it after.
        let env_backends = std::env::var_os("WGPU_BACKEND").is_some();
        let mut tries = vec![wgpu::InstanceDescriptor::new_without_display_handle_from_env()];
        if !env_backends {
            let mut primary = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
            primary.backends = wgpu::Backends::PRIMARY;
            tries.insert(0, primary);
        }
        let mut last_error = String::from("no backend tried");
        let mut found = None;
        for desc in tries {
            let instance = wgpu::Instance::new(desc);
            match instance
                .request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::HighPerformance,
                    force_fallback_adapter: false,
                    compatible_surface: None,
                    apply_limit_buckets: false,
                })
                .await
            {
                Ok(adapter) => {
                    found = Some(adapter);
                    break;
                }
                Err(e) => last_error = e.to_string(),
            }
        }
        let adapter = found.ok_or(VoxelError::GpuUnavailable(last_error))?;
        let info = adapter.get_info();
        let al = adapter.limits();
        let limits = wgpu::Limits {
            max_storage_buffer_binding_size: al.max_storage_buffer_binding_size,
            max_buffer_size: al.max_buffer_size,
            ..wgpu::Limits::downlevel_defaults()
        };
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("hmd2-voxel"),
                required_features: wgpu::Features::empty(),
                required_limits: limits,
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| VoxelError::GpuUnavailable(format!("{} ({:?}): {e}", info.name, info.backend)))?;

        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("voxel_distance.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER_SOURCE.into()),
        });
        let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("voxel"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage(1, true),
                storage(2, true),
                storage(3, true),
                storage(4, false),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("voxel"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                cache: None,
            })
        };
        let fill = pipeline("fill");
        let main = pipeline("voxel_distance");
        if let Some(e) = scope.pop().await {
            return Err(VoxelError::Gpu(format!("building the voxel pipelines: {e}")));
        }
        Ok(Self { device, queue, info, layout, fill, main })
    }

    /// The device (the viewer renders with the same one).
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The device's queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// The adapter in use (name, backend, device type).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// Uploads a scene; the returned voxelizer reuses its buffers for every call.
    pub fn voxelizer(&self, index: &SceneIndex) -> Result<GpuVoxelizer, VoxelError> {
        GpuVoxelizer::with_context(self.clone(), index)
    }
}

/// Buffers that grow with the batch size.
#[derive(Debug)]
struct BatchBuffers {
    capacity: usize,
    frames: wgpu::Buffer,
    out: wgpu::Buffer,
    staging: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// A scene on the GPU, ready to voxelize frames.
#[derive(Debug)]
pub struct GpuVoxelizer {
    ctx: GpuContext,
    origin: glam::Vec3,
    points: wgpu::Buffer,
    table: wgpu::Buffer,
    params: wgpu::Buffer,
    table_mask: u32,
    max_probe: u32,
    candidate_bound: usize,
    chunk_size: u32,
    batch: Option<BatchBuffers>,
    max_frames_per_submit: usize,
}

impl GpuVoxelizer {
    /// Opens a [`GpuContext`] and uploads the scene.
    pub fn new(index: &SceneIndex) -> Result<Self, VoxelError> {
        Self::with_context(GpuContext::new()?, index)
    }

    /// Uploads the scene to an existing context.
    pub fn with_context(ctx: GpuContext, index: &SceneIndex) -> Result<Self, VoxelError> {
        let limits = ctx.device.limits();
        let max_binding = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        let points_bytes = (index.points.len().max(1) * 16) as u64;
        let table_bytes = (index.table.len() * 16) as u64;
        for (what, bytes) in [("scene points", points_bytes), ("hash table", table_bytes)] {
            if bytes > max_binding {
                return Err(VoxelError::GpuLimits(format!(
                    "the {what} need {bytes} bytes; this device binds at most {max_binding}"
                )));
            }
        }
        let max_frames_per_submit = ((max_binding / (VOXELS_PER_FRAME as u64 * 4)) as usize).min(MAX_FRAMES_PER_SUBMIT);
        if max_frames_per_submit == 0 {
            return Err(VoxelError::GpuLimits(format!("storage bindings of {max_binding} bytes hold no frame")));
        }
        let device = &ctx.device;
        let init = |label, contents: &[u8], usage| {
            wgpu::util::DeviceExt::create_buffer_init(
                device,
                &wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage },
            )
        };
        let dummy = [[0f32; 4]];
        let pts: &[[f32; 4]] = if index.points.is_empty() { &dummy } else { &index.points };
        let points = init("voxel points", bytemuck::cast_slice(pts), wgpu::BufferUsages::STORAGE);
        let table = init("voxel table", bytemuck::cast_slice(&index.table), wgpu::BufferUsages::STORAGE);
        let params = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("voxel params"),
            size: std::mem::size_of::<Params>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self {
            origin: index.origin(),
            points,
            table,
            params,
            table_mask: index.mask,
            max_probe: index.max_probe,
            candidate_bound: candidate_bound(index),
            chunk_size: MAX_CHUNK_SIZE,
            batch: None,
            max_frames_per_submit,
            ctx,
        })
    }

    /// The context (device) in use.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// An upper bound on the candidate points of any voxel (decides the number of chunks).
    pub fn candidate_bound(&self) -> usize {
        self.candidate_bound
    }

    /// Chunks per dispatch: `⌈candidate bound / chunk size⌉` (at least 1).
    pub fn chunks(&self) -> u32 {
        (self.candidate_bound.div_ceil(self.chunk_size as usize)).max(1) as u32
    }

    /// Sets how many points one invocation may scan (1 ..= [`MAX_CHUNK_SIZE`]); smaller values
    /// only add chunks. For tests of the chunked path.
    pub fn set_chunk_size(&mut self, chunk_size: u32) -> Result<(), VoxelError> {
        if chunk_size == 0 || chunk_size > MAX_CHUNK_SIZE {
            return Err(VoxelError::InvalidInput(format!("chunk size {chunk_size} not in 1..={MAX_CHUNK_SIZE}")));
        }
        self.chunk_size = chunk_size;
        Ok(())
    }

    /// Sets the chunk size without the loop-cap check: only to show, on lavapipe, what the cap
    /// does to an unchunked scan (see the loop-cap test). Never use it for results.
    #[doc(hidden)]
    pub fn set_chunk_size_unchecked(&mut self, chunk_size: u32) {
        self.chunk_size = chunk_size.max(1);
    }

    /// One frame's grid.
    pub fn voxelize_frame(&mut self, T_world_head: &Iso3) -> Result<Box<VoxelGrid>, VoxelError> {
        let mut out = Box::new([0.0; VOXELS_PER_FRAME]);
        self.voxelize_batch_into(std::slice::from_ref(T_world_head), &mut out[..], |_| {})?;
        Ok(out)
    }

    /// Grids of many frames (`[frames, 10, 10, 10]` flattened, k fastest).
    pub fn voxelize_batch(&mut self, T_world_head: &[Iso3]) -> Result<Vec<f32>, VoxelError> {
        let mut out = vec![0.0; T_world_head.len() * VOXELS_PER_FRAME];
        self.voxelize_batch_into(T_world_head, &mut out, |_| {})?;
        Ok(out)
    }

    /// [`Self::voxelize_batch`] into a caller's buffer, calling `progress(frames done)` after
    /// every submission.
    pub fn voxelize_batch_into(
        &mut self,
        T_world_head: &[Iso3],
        out: &mut [f32],
        mut progress: impl FnMut(usize),
    ) -> Result<(), VoxelError> {
        crate::check_batch_output(T_world_head.len(), out.len())?;
        let mut frames = Vec::with_capacity(T_world_head.len());
        for (f, t) in T_world_head.iter().enumerate() {
            if !t.is_finite() {
                return Err(VoxelError::NonFinitePose { frame: f });
            }
            frames.push(GpuFrame::from(&crate::cube::FrameCube::from_T_world_head(t).relative_to(self.origin)));
        }
        let mut done = 0;
        for (frames, out) in
            frames.chunks(self.max_frames_per_submit).zip(out.chunks_mut(self.max_frames_per_submit * VOXELS_PER_FRAME))
        {
            self.run_submission(frames, out)?;
            done += frames.len();
            progress(done);
        }
        Ok(())
    }

    fn ensure_capacity(&mut self, frames: usize) {
        if self.batch.as_ref().is_some_and(|b| b.capacity >= frames) {
            return;
        }
        // Grow geometrically (bounded by one submission) so a few sizes cover all calls.
        let old = self.batch.as_ref().map_or(0, |b| b.capacity);
        let capacity = frames.max(old * 2).min(self.max_frames_per_submit).max(frames);
        let device = &self.ctx.device;
        let values = (capacity * VOXELS_PER_FRAME * 4) as u64;
        let buffer = |label, size, usage| {
            device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        let frames_buf = buffer(
            "voxel frames",
            (capacity * std::mem::size_of::<GpuFrame>()) as u64,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        );
        let out = buffer("voxel values", values, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
        let staging = buffer("voxel read-back", values, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("voxel"),
            layout: &self.ctx.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: self.points.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: self.table.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: frames_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: out.as_entire_binding() },
            ],
        });
        self.batch = Some(BatchBuffers { capacity, frames: frames_buf, out, staging, bind_group });
    }

    fn run_submission(&mut self, frames: &[GpuFrame], out: &mut [f32]) -> Result<(), VoxelError> {
        if frames.is_empty() {
            return Ok(());
        }
        self.ensure_capacity(frames.len());
        let ctx = &self.ctx;
        let Some(batch) = self.batch.as_ref() else {
            return Err(VoxelError::Gpu("batch buffers missing".into()));
        };
        let n_values = (frames.len() * VOXELS_PER_FRAME) as u32;
        let groups = n_values.div_ceil(WORKGROUP_SIZE);
        let max_dim = ctx.device.limits().max_compute_workgroups_per_dimension;
        let gx = groups.min(max_dim);
        let gy = groups.div_ceil(gx);
        let chunks = self.chunks();
        if chunks > max_dim {
            return Err(VoxelError::GpuLimits(format!("{chunks} chunks exceed {max_dim} workgroups per dimension")));
        }
        let mut offsets = [0.0f32; 12];
        offsets[..10].copy_from_slice(&VOXEL_OFFSETS_M);
        let params = Params {
            offsets,
            n_values,
            table_mask: self.table_mask,
            max_probe: self.max_probe,
            chunk_size: self.chunk_size,
            row_pitch: gx * WORKGROUP_SIZE,
            _pad: [0; 3],
        };
        ctx.queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        ctx.queue.write_buffer(&batch.frames, 0, bytemuck::cast_slice(frames));

        let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("voxel") });
        {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("fill"), timestamp_writes: None });
            pass.set_pipeline(&ctx.fill);
            pass.set_bind_group(0, &batch.bind_group, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
        }
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("voxel_distance"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&ctx.main);
            pass.set_bind_group(0, &batch.bind_group, &[]);
            pass.dispatch_workgroups(gx, gy, chunks);
        }
        let bytes = n_values as u64 * 4;
        enc.copy_buffer_to_buffer(&batch.out, 0, &batch.staging, 0, bytes);
        ctx.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(VoxelError::Gpu(format!("voxel dispatch: {e}")));
        }

        let slice = batch.staging.slice(..bytes);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| VoxelError::Gpu(format!("poll: {e}")))?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(VoxelError::Gpu(format!("mapping the results: {e}"))),
            Err(_) => return Err(VoxelError::Gpu("the map callback never ran".into())),
        }
        {
            let view = slice.get_mapped_range().map_err(|e| VoxelError::Gpu(format!("mapped range: {e}")))?;
            out.copy_from_slice(bytemuck::cast_slice(&view));
        }
        batch.staging.unmap();
        Ok(())
    }
}

/// An upper bound on the candidates of any voxel: the points in the ≤ 4 × 4 columns its ball
/// reaches, between its centre's height ± 0.102 m.
///
/// Cheap first: `min(points, 16 · longest column)`. When that exceeds a chunk, a tighter one: any
/// voxel's candidates lie in ≤ 3 × 3 × 3 consecutive blocks of 2 × 2 cells × 0.2 m (its ≤ 4 columns
/// per axis span ≤ 3 blocks of 2 columns; its 0.204 m of height, ≤ 3 blocks of 0.2 m), so the
/// largest count in any 3 × 3 × 3 window of blocks bounds it. Computed by three separable sums.
fn candidate_bound(index: &SceneIndex) -> usize {
    let cheap = index.len().min(16 * index.max_column_len());
    if cheap <= MAX_CHUNK_SIZE as usize {
        return cheap;
    }
    let mut blocks: HashMap<(i32, i32, i32), usize> = HashMap::new();
    for p in &index.points {
        let b = (
            crate::index::cell_of(p[0]).div_euclid(2),
            crate::index::cell_of(p[1]).div_euclid(2),
            (p[2] * 5.0).floor() as i32,
        );
        *blocks.entry(b).or_default() += 1;
    }
    for axis in 0..3 {
        let mut next: HashMap<(i32, i32, i32), usize> = HashMap::with_capacity(blocks.len() * 2);
        for (&(x, y, z), &n) in &blocks {
            for d in -1..=1 {
                let key = match axis {
                    0 => (x.saturating_add(d), y, z),
                    1 => (x, y.saturating_add(d), z),
                    _ => (x, y, z.saturating_add(d)),
                };
                *next.entry(key).or_default() += n;
            }
        }
        blocks = next;
    }
    blocks.values().copied().max().unwrap_or(0).min(cheap)
}
