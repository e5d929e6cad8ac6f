//! SRB construction's heavy parts on the GPU (`srb_kernel.wgsl`): the seed test for node
//! pairs, and the least-squares rigid fit of many bodies at once (centred sums per body and
//! frame, then the rotation per body, frame after frame).
//!
//! In: node pairs, or bodies as node lists. Out: for pairs, the first frame the pair is not
//! surely rigid (the host re-tests those exactly with [`pair_rigid`]); for bodies, a
//! [`Motion`] each, quantised on the CPU with [`push_frame`] exactly as `fit_motion` does,
//! so only the fitted rotation and mean come from binary32 arithmetic. Every decision made
//! with these motions still goes through the exact error test.

use bytemuck::{Pod, Zeroable};
use glam::{DQuat, DVec3};
use rayon::prelude::*;

use super::device::{GpuError, GpuScene};
use crate::context::Context;
use crate::rigid_fit::{push_frame, v64, Motion};

/// Uniforms of one dispatch. Must be kept in sync with `SrbParams` in srb_kernel.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct SrbParams {
    /// Frames per trajectory.
    pub frames: u32,
    /// Invocations that do work.
    pub count: u32,
    /// First node of the chunk bound as `traj_a`.
    pub first_a: u32,
    /// First node of the chunk bound as `traj_b`.
    pub first_b: u32,
    /// Workgroups per row of the dispatch grid.
    pub x_groups: u32,
    /// Pairs: distance change at or below which a frame surely passes.
    pub lo: f32,
    /// Padding to 32 bytes.
    pub pad: [u32; 2],
}

/// A body's nodes inside one trajectory chunk. Must be kept in sync with `FitItem` in
/// srb_kernel.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct FitItem {
    /// Body index.
    pub body: u32,
    /// First entry in the node list.
    pub start: u32,
    /// Entries.
    pub len: u32,
    /// Padding.
    pub pad: u32,
}

/// One fitted frame: rotation (x, y, z, w) and mean position of the body's nodes.
pub type FittedFrame = ([f32; 4], [f32; 3]);

/// The three compiled entry points and their shared layout.
pub struct SrbKernel {
    layout: wgpu::BindGroupLayout,
    pairs: wgpu::ComputePipeline,
    fit_sums: wgpu::ComputePipeline,
    fit_rotation: wgpu::ComputePipeline,
}

fn entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry { binding, visibility: wgpu::ShaderStages::COMPUTE, ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None }, count: None }
}

impl SrbKernel {
    /// Compiles the kernel for `device`.
    pub fn new(device: &wgpu::Device) -> SrbKernel {
        let module = super::device::shader(device, "srb_kernel", include_str!("srb_kernel.wgsl"));
        // One explicit layout for all three entry points, so one bind-group recipe serves
        // them all (each entry point leaves some bindings unused).
        let ro = wgpu::BufferBindingType::Storage { read_only: true };
        let rw = wgpu::BufferBindingType::Storage { read_only: false };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("srb_kernel"),
            entries: &[entry(0, wgpu::BufferBindingType::Uniform), entry(1, ro), entry(2, ro), entry(3, ro), entry(4, ro), entry(5, ro), entry(6, ro), entry(7, rw), entry(8, rw), entry(9, ro)],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some("srb_kernel"), bind_group_layouts: &[Some(&layout)], immediate_size: 0 });
        let make = |name: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(name),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(name),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        SrbKernel { pairs: make("pairs"), fit_sums: make("fit_sums"), fit_rotation: make("fit_rotation"), layout }
    }

    #[allow(clippy::too_many_arguments)]
    fn bind(&self, scene: &GpuScene, params: &SrbParams, a: usize, b: usize, bufs: [&wgpu::Buffer; 6]) -> wgpu::BindGroup {
        let gpu = &scene.gpu;
        let uniform = gpu.uniform("srb params", bytemuck::bytes_of(params));
        let [nodes, items, centres, sums, out, order] = bufs;
        let bufs = [&uniform, &scene.chunks[a].buffer, &scene.chunks[b].buffer, nodes, items, centres, &scene.reference, sums, out, order];
        let entries: Vec<wgpu::BindGroupEntry> = bufs.iter().enumerate().map(|(k, buf)| wgpu::BindGroupEntry { binding: k as u32, resource: buf.as_entire_binding() }).collect();
        gpu.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("srb_kernel"), layout: &self.layout, entries: &entries })
    }

    /// For each pair, a frame (of `order`: frames 1.. coarse to fine) at which its distance
    /// change is not surely within `lo` ([`super::error_kernel::NONE`] if none).
    pub fn pairs(&self, scene: &GpuScene, frames: u32, pairs: &[[u32; 2]], lo: f32, order: &[u32]) -> Result<Vec<u32>, GpuError> {
        let gpu = &scene.gpu;
        let mut out = vec![super::error_kernel::NONE; pairs.len()];
        if pairs.is_empty() || frames < 2 {
            return Ok(out);
        }
        let chunks = scene.chunks.len();
        let mut groups: Vec<Vec<u32>> = vec![Vec::new(); chunks * chunks];
        for (k, p) in pairs.iter().enumerate() {
            groups[scene.chunk_of(p[0]) * chunks + scene.chunk_of(p[1])].push(k as u32);
        }
        let dummy = gpu.storage_zeroed("unused", 16);
        let dummy_rw = gpu.storage_zeroed("unused", 16);
        let order_buf = gpu.storage("probe order", bytemuck::cast_slice(order), wgpu::BufferUsages::empty());
        let max_pairs = (gpu.max_binding / 8).max(1) as usize;
        let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("pairs") });
        let mut pending = Vec::new();
        for (g, members) in groups.iter().enumerate() {
            let (a, b) = (g / chunks, g % chunks);
            for part in members.chunks(max_pairs) {
                let list: Vec<[u32; 2]> = part.iter().map(|&k| pairs[k as usize]).collect();
                let nodes = gpu.storage("pairs", bytemuck::cast_slice(&list), wgpu::BufferUsages::empty());
                let result = gpu.storage_zeroed("pair results", list.len() as u64 * 4);
                let (x, y) = gpu.grid(list.len() as u32);
                let params = SrbParams { frames, count: list.len() as u32, first_a: scene.chunks[a].first, first_b: scene.chunks[b].first, x_groups: x, lo, pad: [0; 2] };
                let bind = self.bind(scene, &params, a, b, [&nodes, &dummy, &dummy, &dummy_rw, &result, &order_buf]);
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("pairs"), timestamp_writes: None });
                    pass.set_pipeline(&self.pairs);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.dispatch_workgroups(x, y, 1);
                }
                pending.push((part, result));
            }
        }
        scatter(&pending, &gather(scene, enc, &pending)?, &mut out);
        Ok(out)
    }

    /// Fitted rotation and mean of every body at every frame (frame 0: identity, frame-0
    /// mean). Bodies are processed in batches whose sums fit one binding.
    pub fn fit(&self, scene: &GpuScene, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Vec<FittedFrame>>, GpuError> {
        let gpu = &scene.gpu;
        let frames = ctx.frames as u32;
        let per_batch = (gpu.max_binding / (u64::from(frames) * 64)).clamp(1, 1 << 20) as usize;
        let mut all = Vec::with_capacity(bodies.len());
        for batch in bodies.chunks(per_batch) {
            let centres: Vec<[f32; 4]> = batch
                .iter()
                .map(|nodes| {
                    let c = reference_mean(ctx, nodes);
                    [c.x as f32, c.y as f32, c.z as f32, nodes.len() as f32]
                })
                .collect();
            let centre_buf = gpu.storage("centres", bytemuck::cast_slice(&centres), wgpu::BufferUsages::empty());
            let sums = gpu.storage_zeroed("sums", batch.len() as u64 * u64::from(frames) * 64);
            let out = gpu.storage_zeroed("fitted", batch.len() as u64 * u64::from(frames) * 32);
            let dummy = gpu.storage_zeroed("unused", 16);
            let dummy_rw = gpu.storage_zeroed("unused", 16);
            let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("fit") });
            // One pass per trajectory chunk, each adding its nodes' share to the sums.
            let mut keep = Vec::new();
            for (c, chunk) in scene.chunks.iter().enumerate() {
                let mut items = Vec::new();
                let mut list = Vec::new();
                for (b, nodes) in batch.iter().enumerate() {
                    let start = list.len() as u32;
                    list.extend(nodes.iter().copied().filter(|&n| scene.chunk_of(n) == c));
                    let len = list.len() as u32 - start;
                    if len > 0 {
                        items.push(FitItem { body: b as u32, start, len, pad: 0 });
                    }
                }
                if items.is_empty() {
                    continue;
                }
                let count = items.len() as u64 * u64::from(frames);
                if count > u64::from(u32::MAX) {
                    return Err(GpuError::TooLarge(format!("{count} body-frames in one fit dispatch")));
                }
                let nodes = gpu.storage("fit nodes", bytemuck::cast_slice(&list), wgpu::BufferUsages::empty());
                let item_buf = gpu.storage("fit items", bytemuck::cast_slice(&items), wgpu::BufferUsages::empty());
                let (x, y) = gpu.grid(count as u32);
                let params = SrbParams { frames, count: count as u32, first_a: chunk.first, first_b: chunk.first, x_groups: x, lo: 0.0, pad: [0; 2] };
                let bind = self.bind(scene, &params, c, c, [&nodes, &item_buf, &centre_buf, &sums, &dummy_rw, &dummy]);
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("fit_sums"), timestamp_writes: None });
                pass.set_pipeline(&self.fit_sums);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(x, y, 1);
                drop(pass);
                keep.push((nodes, item_buf));
            }
            let (x, y) = gpu.grid(batch.len() as u32);
            let params = SrbParams { frames, count: batch.len() as u32, first_a: 0, first_b: 0, x_groups: x, lo: 0.0, pad: [0; 2] };
            let bind = self.bind(scene, &params, 0, 0, [&dummy, &dummy, &centre_buf, &sums, &out, &dummy]);
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("fit_rotation"), timestamp_writes: None });
                pass.set_pipeline(&self.fit_rotation);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(x, y, 1);
            }
            let values = gather(scene, enc, &[((), out)])?;
            for b in 0..batch.len() {
                let rows = &values[b * frames as usize * 8..(b + 1) * frames as usize * 8];
                all.push(rows.chunks_exact(8).map(|r| ([r[0], r[1], r[2], r[3]].map(f32::from_bits), [r[4], r[5], r[6]].map(f32::from_bits))).collect());
            }
        }
        Ok(all)
    }
}

/// Submits `enc` after copying every pending result buffer into one, and reads it back.
pub(super) fn gather<T>(scene: &GpuScene, mut enc: wgpu::CommandEncoder, pending: &[(T, wgpu::Buffer)]) -> Result<Vec<u32>, GpuError> {
    let gpu = &scene.gpu;
    let total: u64 = pending.iter().map(|(_, b)| b.size()).sum();
    let all = gpu.storage_zeroed("gathered", total);
    let mut offset = 0;
    for (_, b) in pending {
        enc.copy_buffer_to_buffer(b, 0, &all, offset, b.size());
        offset += b.size();
    }
    gpu.queue.submit([enc.finish()]);
    let bytes = gpu.read_back(&all, total)?;
    Ok(bytemuck::cast_slice(&bytes).to_vec())
}

/// Puts the gathered `values` of the batches in `pending` back at their query indices.
pub(super) fn scatter<P: AsRef<[u32]>, B>(pending: &[(P, B)], values: &[u32], out: &mut [u32]) {
    let indices = pending.iter().flat_map(|(part, _)| part.as_ref().iter());
    for (&k, &v) in indices.zip(values) {
        out[k as usize] = v;
    }
}

/// Mean frame-0 (reference) position of `nodes`, binary64, as `fit_motion` computes it.
pub fn reference_mean(ctx: &Context, nodes: &[u32]) -> DVec3 {
    nodes.iter().map(|&i| v64(ctx.reference[i as usize])).sum::<DVec3>() / nodes.len() as f64
}

/// The motions of `bodies` from their fitted frames: the CPU's quantisation of the GPU's
/// rotations and means.
pub fn motions_from_fit(ctx: &Context, bodies: &[&[u32]], fitted: &[Vec<FittedFrame>]) -> Vec<Motion> {
    bodies
        .par_iter()
        .zip(fitted)
        .map(|(nodes, frames)| {
            let p_mean = reference_mean(ctx, nodes);
            let mut motion = Motion::start(ctx);
            for (q, m) in &frames[1..] {
                let q = DQuat::from_xyzw(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]), f64::from(q[3]));
                // A degenerate fit (NaN) falls back to the identity: a wrong motion only makes
                // the exact error tests fail, never pass.
                let q = if q.is_finite() && q.length() > 0.5 { q.normalize() } else { DQuat::IDENTITY };
                let x_mean = DVec3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
                let x_mean = if x_mean.is_finite() { x_mean } else { p_mean };
                push_frame(ctx, &mut motion, q, x_mean, p_mean);
            }
            motion
        })
        .collect()
}

#[cfg(test)]
/// CPU twin of the `pairs` entry point, in binary32, frames in `ctx.probe_order`.
// Negated comparisons as in the shader: NaN must count as unsure.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn pairs_cpu(ctx: &Context, pairs: &[[u32; 2]], lo: f32) -> Vec<u32> {
    let len = |a: [f32; 3], b: [f32; 3]| {
        let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    };
    pairs
        .par_iter()
        .map(|&[a, b]| {
            let (ta, tb) = (ctx.trajectory(a), ctx.trajectory(b));
            let d0 = len(ta[0], tb[0]);
            ctx.probe_order.iter().copied().find(|&f| !((len(ta[f as usize], tb[f as usize]) - d0).abs() <= lo)).unwrap_or(super::error_kernel::NONE)
        })
        .collect()
}

#[cfg(test)]
/// CPU twin of `fit_sums` + `fit_rotation`, in binary32 (glam's f32 types).
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn fit_cpu(ctx: &Context, nodes: &[u32]) -> Vec<FittedFrame> {
    use glam::{Mat3, Quat, Vec3};
    let c64 = reference_mean(ctx, nodes);
    let c = Vec3::new(c64.x as f32, c64.y as f32, c64.z as f32);
    let n = nodes.len() as f32;
    let mut out = vec![([0.0, 0.0, 0.0, 1.0], c.to_array())];
    let mut q = Quat::IDENTITY;
    for f in 1..ctx.frames {
        let (mut sx, mut sp, mut sxp) = (Vec3::ZERO, Vec3::ZERO, Mat3::ZERO);
        for &i in nodes {
            let x = Vec3::from_array(ctx.trajectory(i)[f]) - c;
            let p = Vec3::from_array(ctx.reference[i as usize]) - c;
            sx += x;
            sp += p;
            sxp += Mat3::from_cols(x * p.x, x * p.y, x * p.z);
        }
        let (xm, pm) = (sx / n, sp / n);
        let a = sxp - Mat3::from_cols(xm * (n * pm.x), xm * (n * pm.y), xm * (n * pm.z));
        for _ in 0..16 {
            let r = Mat3::from_quat(q);
            let num = r.x_axis.cross(a.x_axis) + r.y_axis.cross(a.y_axis) + r.z_axis.cross(a.z_axis);
            let den = (r.x_axis.dot(a.x_axis) + r.y_axis.dot(a.y_axis) + r.z_axis.dot(a.z_axis)).abs() + 1e-12;
            let omega = num / den;
            let w = omega.length();
            if !(w > 1e-6) {
                break;
            }
            let step = if w < 1e-2 { Quat::from_xyzw(omega.x * 0.5, omega.y * 0.5, omega.z * 0.5, 1.0).normalize() } else { Quat::from_axis_angle(omega / w, w) };
            q = (step * q).normalize();
        }
        out.push((q.to_array(), (c + xm).to_array()));
    }
    out
}
