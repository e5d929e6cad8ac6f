//! Adapter, device and limits, and the one-time upload of the scene.
//!
//! In: a [`Context`] (trajectories node-major, quantised reference positions). Out: a
//! [`GpuScene`] holding the device, its queue, the limits the adapter reported, and the
//! trajectories split into [`TrajectoryChunk`]s of whole nodes, each small enough for one
//! storage binding. Every kernel reads these buffers; nothing is uploaded twice.

use wgpu::util::DeviceExt;

use crate::context::Context;
use crate::error::EncodeError;

/// Workgroup size of every kernel in this module tree. 64 is a multiple of every vendor's
/// SIMD width (32 on NVIDIA, 32/64 on AMD, 8–16 on Intel, 8 for lavapipe's llvmpipe lanes) and
/// well under the WebGPU minimum of 256 invocations per workgroup. [`shader`] gives it to
/// every `.wgsl` file beside this one.
pub const WG_SIZE: u32 = 64;

/// The constants the kernels share with the Rust code, as WGSL.
pub fn shared_constants() -> String {
    format!("const WG_SIZE: u32 = {WG_SIZE}u;\nconst MAX_ITERATIONS: u32 = {}u;\n", crate::rigid_fit::MAX_ITERATIONS)
}

/// Compiles the kernel `source` with [`shared_constants`] prepended, so the two cannot drift.
pub fn shader(device: &wgpu::Device, label: &str, source: &str) -> wgpu::ShaderModule {
    let source = format!("{}{source}", shared_constants());
    device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source: wgpu::ShaderSource::Wgsl(source.into()) })
}

/// Why no GPU is available.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter was found (no driver, or `WGPU_BACKEND` excludes the ones present).
    #[error("no GPU adapter found (install a Vulkan driver, e.g. mesa-vulkan-drivers for lavapipe; WGPU_BACKEND={backend:?})")]
    NoAdapter {
        /// The `WGPU_BACKEND` environment variable, if set.
        backend: Option<String>,
    },
    /// The adapter refused the device request.
    #[error("the GPU adapter refused a device: {0}")]
    Device(String),
    /// The scene does not fit the adapter's limits.
    #[error("the scene does not fit this GPU: {0}")]
    TooLarge(String),
    /// A buffer could not be read back.
    #[error("GPU read-back failed: {0}")]
    ReadBack(String),
}

/// Converted here, where the GPU error is defined, so the encoder's error type does not depend
/// on the GPU module.
impl From<GpuError> for EncodeError {
    fn from(e: GpuError) -> EncodeError {
        match e {
            // Both happen while opening the device: there is no usable adapter.
            GpuError::NoAdapter { .. } | GpuError::Device(_) => EncodeError::NoGpuAdapter(e.to_string()),
            _ => EncodeError::Gpu(e.to_string()),
        }
    }
}

/// Device, queue and what the adapter allows.
pub struct Gpu {
    /// The logical device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// "name (backend, device type)".
    pub adapter_name: String,
    /// Whether the adapter is a CPU emulation (lavapipe, WARP, SwiftShader).
    pub is_software: bool,
    /// Largest storage binding, bytes (as granted, not hard-coded).
    pub max_binding: u64,
    /// Workgroups per dispatch dimension.
    pub max_workgroups: u32,
}

impl Gpu {
    /// Finds an adapter (honouring `WGPU_BACKEND`, `WGPU_ADAPTER_NAME`, `WGPU_POWER_PREF`)
    /// and opens a device with the adapter's own buffer limits.
    pub fn new() -> Result<Gpu, GpuError> {
        pollster::block_on(Self::new_async())
    }

    async fn new_async() -> Result<Gpu, GpuError> {
        // Instance options from the environment, so CI can pin the backend (WGPU_BACKEND=vulkan)
        // without a code change.
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let options = wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance),
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        };
        let adapter = match wgpu::util::initialize_adapter_from_env(&instance, None).await {
            Ok(a) => a,
            Err(_) => instance.request_adapter(&options).await.map_err(|_| GpuError::NoAdapter { backend: std::env::var("WGPU_BACKEND").ok() })?,
        };
        let info = adapter.get_info();
        let is_software = info.device_type == wgpu::DeviceType::Cpu;
        // Ask for the adapter's own limits: the defaults (128 MiB bindings) are below what
        // discrete GPUs offer, and the scene upload is chunked against whatever is granted.
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("crb encoder"),
                required_features: wgpu::Features::empty(),
                required_limits: adapter.limits(),
                memory_hints: wgpu::MemoryHints::Performance,
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::Device(e.to_string()))?;
        let granted = device.limits();
        if granted.max_storage_buffers_per_shader_stage < 9 {
            return Err(GpuError::Device(format!("the SRB kernel binds 9 storage buffers; this adapter allows {}", granted.max_storage_buffers_per_shader_stage)));
        }
        Ok(Gpu {
            adapter_name: format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type),
            is_software,
            max_binding: granted.max_storage_buffer_binding_size.min(granted.max_buffer_size),
            max_workgroups: granted.max_compute_workgroups_per_dimension,
            device,
            queue,
        })
    }

    /// A storage buffer initialised from `data` (at least 4 bytes, as bindings must be).
    pub fn storage(&self, label: &str, data: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        let pad = [0u8; 4];
        let contents = if data.is_empty() { &pad[..] } else { data };
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC | extra,
        })
    }

    /// An uninitialised (zeroed) storage buffer of `bytes`.
    pub fn storage_zeroed(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(4).next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        })
    }

    /// A uniform buffer holding `data`.
    pub fn uniform(&self, label: &str, data: &[u8]) -> wgpu::Buffer {
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents: data, usage: wgpu::BufferUsages::UNIFORM })
    }

    /// Copies `bytes` bytes of `src` back to the host (blocking).
    pub fn read_back(&self, src: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>, GpuError> {
        let bytes = bytes.max(4).next_multiple_of(4);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("read-back") });
        enc.copy_buffer_to_buffer(src, 0, &staging, 0, bytes);
        self.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::ReadBack(e.to_string()))?;
        rx.recv().map_err(|e| GpuError::ReadBack(e.to_string()))?.map_err(|e| GpuError::ReadBack(e.to_string()))?;
        let view = staging.slice(..).get_mapped_range().map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
        let out = view.to_vec();
        drop(view);
        staging.unmap();
        Ok(out)
    }

    /// Splits `count` work items into dispatches of at most `max_workgroups` workgroups in x
    /// and as many rows in y as needed; returns (x, y). Shaders rebuild the item index as
    /// `(wg.y * x + wg.x) * WG_SIZE + local`, and guard it against the item count.
    pub fn grid(&self, count: u32) -> (u32, u32) {
        let groups = count.div_ceil(WG_SIZE).max(1);
        let x = groups.min(self.max_workgroups);
        (x, groups.div_ceil(x))
    }
}

/// Nodes `first..first + count`, their trajectories in one buffer, node-major, three f32 per
/// frame: node `first + i` at frame `f` is at float `(i * frames + f) * 3`.
pub struct TrajectoryChunk {
    /// First node.
    pub first: u32,
    /// Nodes held.
    pub count: u32,
    /// The buffer.
    pub buffer: wgpu::Buffer,
}

/// The scene on the device: trajectories in chunks, reference positions in one buffer.
pub struct GpuScene {
    /// Device and queue.
    pub gpu: Gpu,
    /// Trajectory chunks, in node order.
    pub chunks: Vec<TrajectoryChunk>,
    /// Nodes per chunk (all but the last hold exactly this many).
    pub chunk_nodes: u32,
    /// Reference (frame-0, quantised) positions, three f32 per node.
    pub reference: wgpu::Buffer,
    /// Largest |coordinate| of the scene, for the float-error margin of the kernels.
    pub max_abs: f64,
}

impl GpuScene {
    /// Uploads `ctx`'s trajectories and references once. `max_chunk_bytes` caps each chunk
    /// below the adapter's binding limit (tests pass a small value to exercise chunking).
    pub fn upload(gpu: Gpu, ctx: &Context, max_chunk_bytes: Option<u64>) -> Result<GpuScene, GpuError> {
        let node_bytes = ctx.frames as u64 * 12;
        let cap = max_chunk_bytes.unwrap_or(u64::MAX).min(gpu.max_binding);
        let chunk_nodes = (cap / node_bytes).min(u64::from(u32::MAX)) as u32;
        if chunk_nodes == 0 {
            return Err(GpuError::TooLarge(format!("one node's trajectory ({node_bytes} bytes) exceeds a storage binding ({cap} bytes)")));
        }
        let ref_bytes = ctx.nodes as u64 * 12;
        if ref_bytes > gpu.max_binding {
            return Err(GpuError::TooLarge(format!("reference positions ({ref_bytes} bytes) exceed a storage binding ({} bytes)", gpu.max_binding)));
        }
        let flat: &[f32] = bytemuck::cast_slice(&ctx.trajectories);
        let mut chunks = Vec::new();
        let mut first = 0usize;
        while first < ctx.nodes {
            let count = (chunk_nodes as usize).min(ctx.nodes - first);
            let data = &flat[first * ctx.frames * 3..(first + count) * ctx.frames * 3];
            let buffer = gpu.storage("trajectories", bytemuck::cast_slice(data), wgpu::BufferUsages::empty());
            chunks.push(TrajectoryChunk { first: first as u32, count: count as u32, buffer });
            first += count;
        }
        let reference = gpu.storage("reference", bytemuck::cast_slice(&ctx.reference), wgpu::BufferUsages::empty());
        let max_abs = ctx
            .trajectories
            .iter()
            .chain(&ctx.reference)
            .fold(0f64, |m, p| p.iter().fold(m, |m, &v| m.max(f64::from(v).abs())));
        Ok(GpuScene { gpu, chunks, chunk_nodes, reference, max_abs })
    }

    /// The chunk holding node `n`.
    #[inline]
    pub fn chunk_of(&self, n: u32) -> usize {
        (n / self.chunk_nodes) as usize
    }

    /// Absolute margin (scene units) that covers the difference between a kernel's binary32
    /// distance and the CPU's binary64 distance of the same decoder-order binary32 points.
    /// A transformed coordinate is three products and three sums whose partial results are at
    /// most 3·max_abs when the point is within a few ε of its input; a fused multiply-add, which
    /// WGSL allows, changes each rounding by at most one ulp of that; the subtraction and the
    /// binary32 square and sum add a few more ulps. 2^-19 · 3 · max_abs is 16 such ulps, and
    /// the relative term covers the squared comparison.
    pub fn margin(&self, eps: f64) -> f64 {
        2f64.powi(-19) * 3.0 * (self.max_abs + eps) + 1e-5 * eps
    }
}
