//! Err(i, Q) on the GPU (`error_kernel.wgsl`): batches of (node, motion, frame range) queries
//! in, for each the exact first frame at which the node leaves ε out.
//!
//! The kernel works in binary32 and only filters: it reports the first frame that is not
//! *surely* within ε (distance below ε less [`GpuScene::margin`]). The host then re-tests
//! that frame and the ones after it with [`first_miss`], the decoder's own arithmetic, so every
//! answer is the CPU's answer. Frames before the reported one are surely within ε; a query
//! with nothing reported surely fits everywhere.

use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

use super::device::{GpuError, GpuScene};
use crate::context::Context;
use crate::error_eval::{first_miss, node_fits};
use crate::rigid_fit::Transforms;

/// Uniforms of one dispatch. Must be kept in sync with `ErrorParams` in error_kernel.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ErrorParams {
    /// Frames per trajectory and per motion.
    pub frames: u32,
    /// Queries in this dispatch.
    pub count: u32,
    /// First node of the bound trajectory chunk.
    pub first_node: u32,
    /// Workgroups per row of the dispatch grid.
    pub x_groups: u32,
    /// Squared distance at or below which a frame surely fits.
    pub lo2: f32,
    /// 1: frames in probe order, any unsure frame reported; 0: first unsure frame.
    pub probe: u32,
    /// Padding to 32 bytes (uniform structs are 16-byte aligned).
    pub pad: [u32; 2],
}

/// One error test (`Query` in error_kernel.wgsl; `#[repr(C)]` there and here).
pub use crate::backend::Query;

/// "No frame reported".
pub const NONE: u32 = u32::MAX;

/// The compiled kernel.
pub struct ErrorKernel {
    pipeline: wgpu::ComputePipeline,
}

/// Transforms as the kernel reads them: `frames` × three rows per motion.
pub fn motion_rows(motions: &[Transforms]) -> Vec<[f32; 12]> {
    motions.iter().flat_map(|m| (0..m.frames()).map(|f| m.at(f).to_rows())).collect()
}

/// `(eps - margin)²`, rounded down to binary32: below it a binary32 distance surely fits.
pub fn sure_bound2(scene: &GpuScene, eps: f64) -> f32 {
    let lo = (eps - scene.margin(eps)).max(0.0);
    let lo2 = (lo * lo) as f32;
    if f64::from(lo2) > lo * lo {
        f32::from_bits(lo2.to_bits() - 1)
    } else {
        lo2
    }
}

impl ErrorKernel {
    /// Compiles the kernel for `device`.
    pub fn new(device: &wgpu::Device) -> ErrorKernel {
        let module = super::device::shader(device, "error_kernel", include_str!("error_kernel.wgsl"));
        // The layout is derived from the shader (one group, six bindings): nothing is shared
        // with other pipelines, so an explicit layout would only restate the WGSL.
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("error_kernel"),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        ErrorKernel { pipeline }
    }

    /// For every query, the first suspicious frame of `f0..f1`, or [`NONE`] (the kernel's raw
    /// answer). `rows` is [`motion_rows`] of motions of `frames` transforms each. With
    /// `probe` (frame 0 then the probe order, queries over `0..frames`), some suspicious frame.
    pub fn first_suspicious(&self, scene: &GpuScene, frames: u32, rows: &[[f32; 12]], queries: &[Query], lo2: f32) -> Result<Vec<u32>, GpuError> {
        self.run(scene, frames, rows, queries, lo2, None)
    }

    /// [`Self::first_suspicious`] walking frames in `order` (frame 0, then the probe order):
    /// for yes/no questions, where any unsure frame will do.
    pub fn any_suspicious(&self, scene: &GpuScene, frames: u32, rows: &[[f32; 12]], queries: &[Query], lo2: f32, order: &[u32]) -> Result<Vec<u32>, GpuError> {
        self.run(scene, frames, rows, queries, lo2, Some(order))
    }

    fn run(&self, scene: &GpuScene, frames: u32, rows: &[[f32; 12]], queries: &[Query], lo2: f32, order: Option<&[u32]>) -> Result<Vec<u32>, GpuError> {
        let gpu = &scene.gpu;
        let mut out = vec![NONE; queries.len()];
        if queries.is_empty() {
            return Ok(out);
        }
        // Motions are uploaded in ranges that fit one binding; queries are grouped by
        // (trajectory chunk, motion range) so each dispatch binds one of each.
        let motion_bytes = u64::from(frames) * 48;
        let per_range = (gpu.max_binding / motion_bytes).max(1) as usize;
        let motion_count = rows.len() / frames.max(1) as usize;
        let ranges = motion_count.div_ceil(per_range).max(1);
        let max_queries = (gpu.max_binding / 16).max(1) as usize;
        let mut groups: Vec<Vec<u32>> = vec![Vec::new(); scene.chunks.len() * ranges];
        for (k, q) in queries.iter().enumerate() {
            groups[scene.chunk_of(q.node) * ranges + q.motion as usize / per_range].push(k as u32);
        }
        let motion_buffers: Vec<wgpu::Buffer> = (0..ranges)
            .map(|r| {
                let lo = r * per_range * frames as usize;
                let hi = ((r + 1) * per_range * frames as usize).min(rows.len());
                gpu.storage("motions", bytemuck::cast_slice(&rows[lo..hi]), wgpu::BufferUsages::empty())
            })
            .collect();
        let layout = self.pipeline.get_bind_group_layout(0);
        let order_buf = gpu.storage("probe order", bytemuck::cast_slice(order.unwrap_or(&[0])), wgpu::BufferUsages::empty());
        let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("error_kernel") });
        let mut pending = Vec::new();
        for (g, members) in groups.iter().enumerate() {
            let (chunk, range) = (g / ranges, g % ranges);
            for part in members.chunks(max_queries) {
                let local: Vec<Query> = part
                    .iter()
                    .map(|&k| {
                        let q = queries[k as usize];
                        Query { motion: q.motion - (range * per_range) as u32, ..q }
                    })
                    .collect();
                let (x, y) = gpu.grid(local.len() as u32);
                let params = ErrorParams { frames, count: local.len() as u32, first_node: scene.chunks[chunk].first, x_groups: x, lo2, probe: u32::from(order.is_some()), pad: [0; 2] };
                let uniform = gpu.uniform("error params", bytemuck::bytes_of(&params));
                let qbuf = gpu.storage("queries", bytemuck::cast_slice(&local), wgpu::BufferUsages::empty());
                let result = gpu.storage_zeroed("results", local.len() as u64 * 4);
                let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("error_kernel"),
                    layout: &layout,
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: scene.chunks[chunk].buffer.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: scene.reference.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 3, resource: motion_buffers[range].as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 4, resource: qbuf.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 5, resource: result.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 6, resource: order_buf.as_entire_binding() },
                    ],
                });
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("error_kernel"), timestamp_writes: None });
                    pass.set_pipeline(&self.pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.dispatch_workgroups(x, y, 1);
                }
                pending.push((part, result));
            }
        }
        // One submission for every dispatch, then one read-back of all results.
        super::srb_kernel::scatter(&pending, &super::srb_kernel::gather(scene, enc, &pending)?, &mut out);
        Ok(out)
    }
}

/// The frame order of probe mode: frame 0, then [`Context::probe_order`].
pub fn probe_frames(ctx: &Context) -> Vec<u32> {
    std::iter::once(0).chain(ctx.probe_order.iter().copied()).collect()
}

#[cfg(test)]
/// CPU twin of `error_kernel.wgsl`, operation for operation in binary32 (a GPU may still fuse
/// multiply-adds, so the two agree to a few ulps, not bit for bit). `order`: probe mode.
// `!(d2 <= lo2)` as in the shader: NaN must count as unsure.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn first_suspicious_cpu(ctx: &Context, rows: &[[f32; 12]], queries: &[Query], lo2: f32, order: Option<&[u32]>) -> Vec<u32> {
    let frames = ctx.frames;
    queries
        .par_iter()
        .map(|q| {
            let p = ctx.reference[q.node as usize];
            let traj = ctx.trajectory(q.node);
            for k in q.f0..q.f1 {
                let f = order.map_or(k, |o| o[k as usize]);
                let r = &rows[q.motion as usize * frames + f as usize];
                let y = [0, 1, 2].map(|k| r[4 * k] * p[0] + r[4 * k + 1] * p[1] + r[4 * k + 2] * p[2] + r[4 * k + 3]);
                let x = traj[f as usize];
                let d = [y[0] - x[0], y[1] - x[1], y[2] - x[2]];
                let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if !(d2 <= lo2) {
                    return f;
                }
            }
            NONE
        })
        .collect()
}

/// Turns probe-mode answers into exact yes/no: a reported query is re-tested with
/// [`node_fits`] (which walks the same coarse-to-fine order and stops at the first miss).
pub fn confirm_fits(ctx: &Context, motions: &[Transforms], queries: &[Query], suspicious: &[u32]) -> Vec<bool> {
    queries.par_iter().zip(suspicious).map(|(q, &s)| s == NONE || node_fits(ctx, q.node, motions[q.motion as usize])).collect()
}

/// Turns the kernel's raw answers into exact first misses: a reported frame and everything
/// after it in the query's range are re-tested on the CPU with the decoder's arithmetic.
pub fn confirm(ctx: &Context, motions: &[Transforms], queries: &[Query], suspicious: &[u32]) -> Vec<Option<u32>> {
    queries
        .par_iter()
        .zip(suspicious)
        .map(|(q, &s)| {
            if s == NONE {
                return None;
            }
            first_miss(ctx, q.node, motions[q.motion as usize], s as usize..q.f1 as usize).map(|f| f as u32)
        })
        .collect()
}
