//! The frame at which each CRB divides (`crate::crb_generation`'s question), found on the GPU
//! (`crb_division.wgsl`): for every open CRB at once, the first frame at which a node of a
//! non-leading RB is not surely within ε under the leading RB's transform, then confirmed
//! exactly on the CPU.

use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

use super::device::{GpuError, GpuScene};
use super::error_kernel::NONE;
use crate::backend::DivisionAsk;
use crate::context::Context;
use crate::error_eval::node_fits_frame;
use crate::model::Body;
use crate::rigid_fit::Transforms;

/// Uniforms of one dispatch. Must be kept in sync with `DivisionParams` in crb_division.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct DivisionParams {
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
    /// Padding to 32 bytes.
    pub pad: [u32; 3],
}

/// One node of a CRB. Must be kept in sync with `DivisionQuery` in crb_division.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
pub struct DivisionQuery {
    /// A node of a non-leading RB.
    pub node: u32,
    /// The leading RB (index into the motions of the batch).
    pub motion: u32,
    /// First frame searched.
    pub f0: u32,
    /// The CRB's result slot.
    pub slot: u32,
}

/// Motions uploaded once per CRB generation, in ranges that fit one binding each.
pub struct UploadedMotions {
    per_range: usize,
    buffers: Vec<wgpu::Buffer>,
}

impl UploadedMotions {
    /// Uploads `rows` ([`super::error_kernel::motion_rows`], `frames` per motion).
    pub fn new(scene: &GpuScene, frames: u32, rows: &[[f32; 12]]) -> UploadedMotions {
        let gpu = &scene.gpu;
        let per_range = (gpu.max_binding / (u64::from(frames) * 48)).max(1) as usize;
        let motion_count = rows.len() / frames.max(1) as usize;
        let buffers = (0..motion_count.div_ceil(per_range).max(1))
            .map(|r| {
                let lo = (r * per_range * frames as usize).min(rows.len());
                let hi = ((r + 1) * per_range * frames as usize).min(rows.len());
                gpu.storage("motions", bytemuck::cast_slice(&rows[lo..hi]), wgpu::BufferUsages::empty())
            })
            .collect();
        UploadedMotions { per_range, buffers }
    }
}

/// The compiled kernel.
pub struct CrbDivision {
    pipeline: wgpu::ComputePipeline,
}

impl CrbDivision {
    /// Compiles the kernel for `device`.
    pub fn new(device: &wgpu::Device) -> CrbDivision {
        let module = super::device::shader(device, "crb_division", include_str!("crb_division.wgsl"));
        // Layout derived from the shader: this pipeline shares no bind groups.
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("crb_division"),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        CrbDivision { pipeline }
    }

    /// Per slot, the earliest frame any of its queries is not surely within ε ([`NONE`] if
    /// none), over `motions` of `frames` transforms each.
    pub fn earliest(&self, scene: &GpuScene, frames: u32, motions: &UploadedMotions, queries: &[DivisionQuery], slots: usize, lo2: f32) -> Result<Vec<u32>, GpuError> {
        let gpu = &scene.gpu;
        if queries.is_empty() {
            return Ok(vec![NONE; slots]);
        }
        let (per_range, ranges) = (motions.per_range, motions.buffers.len());
        let mut groups: Vec<Vec<DivisionQuery>> = vec![Vec::new(); scene.chunks.len() * ranges];
        for q in queries {
            let r = q.motion as usize / per_range;
            groups[scene.chunk_of(q.node) * ranges + r].push(DivisionQuery { motion: q.motion - (r * per_range) as u32, ..*q });
        }
        let motion_buffers = &motions.buffers;
        let earliest = gpu.storage("earliest", bytemuck::cast_slice(&vec![NONE; slots]), wgpu::BufferUsages::empty());
        let layout = self.pipeline.get_bind_group_layout(0);
        let max_queries = (gpu.max_binding / 16).max(1) as usize;
        let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("crb_division") });
        for (g, list) in groups.iter().enumerate() {
            let (chunk, range) = (g / ranges, g % ranges);
            for part in list.chunks(max_queries) {
                let (x, y) = gpu.grid(part.len() as u32);
                let params = DivisionParams { frames, count: part.len() as u32, first_node: scene.chunks[chunk].first, x_groups: x, lo2, pad: [0; 3] };
                let uniform = gpu.uniform("division params", bytemuck::bytes_of(&params));
                let qbuf = gpu.storage("division queries", bytemuck::cast_slice(part), wgpu::BufferUsages::empty());
                let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("crb_division"),
                    layout: &layout,
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: scene.chunks[chunk].buffer.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: scene.reference.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 3, resource: motion_buffers[range].as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 4, resource: qbuf.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 5, resource: earliest.as_entire_binding() },
                    ],
                });
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("crb_division"), timestamp_writes: None });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
        gpu.queue.submit([enc.finish()]);
        let bytes = gpu.read_back(&earliest, slots as u64 * 4)?;
        Ok(bytemuck::cast_slice::<u8, u32>(&bytes)[..slots].to_vec())
    }
}

#[cfg(test)]
/// CPU twin of `crb_division.wgsl` (binary32, no early exit across nodes: same minimum).
pub fn division_frames_cpu(ctx: &Context, rows: &[[f32; 12]], queries: &[DivisionQuery], slots: usize, lo2: f32) -> Vec<u32> {
    let per_query: Vec<(u32, u32)> = queries
        .par_iter()
        .map(|q| {
            let probe = super::error_kernel::Query { node: q.node, motion: q.motion, f0: q.f0, f1: ctx.frames as u32 };
            (q.slot, super::error_kernel::first_suspicious_cpu(ctx, rows, &[probe], lo2, None)[0])
        })
        .collect();
    let mut out = vec![NONE; slots];
    for (slot, f) in per_query {
        out[slot as usize] = out[slot as usize].min(f);
    }
    out
}

/// [`crate::backend::Backend::division_frames`] on the GPU: the kernel finds, for all open
/// CRBs at once, the first frame any of their nodes is not surely within ε; each reported
/// frame is confirmed with Algorithm 5's own test, and a false alarm resumes the search one
/// frame later.
pub fn division_frames(scene: &GpuScene, kernel: &CrbDivision, ctx: &Context, rbs: &[Body], crbs: &[DivisionAsk]) -> Result<Vec<Option<u32>>, GpuError> {
    let mut result: Vec<Option<Option<u32>>> = crbs.iter().map(|&(members, f0)| (members.len() < 2 || f0 as usize >= ctx.frames).then_some(None)).collect();
    if result.iter().all(Option::is_some) {
        return Ok(result.into_iter().map(Option::flatten).collect());
    }
    let motions: Vec<Transforms> = rbs.iter().map(|b| b.motion.transforms(&ctx.transform_grid)).collect();
    let rows = super::error_kernel::motion_rows(&motions);
    let uploaded = UploadedMotions::new(scene, ctx.frames as u32, &rows);
    let lo2 = super::error_kernel::sure_bound2(scene, ctx.eps);
    let mut from: Vec<u32> = crbs.iter().map(|c| c.1).collect();
    loop {
        let open: Vec<usize> = (0..crbs.len()).filter(|&k| result[k].is_none()).collect();
        if open.is_empty() {
            break;
        }
        let mut queries = Vec::new();
        for (slot, &k) in open.iter().enumerate() {
            let members = crbs[k].0;
            for &rb in &members[1..] {
                for &n in &rbs[rb as usize].nodes {
                    queries.push(DivisionQuery { node: n, motion: members[0], f0: from[k], slot: slot as u32 });
                }
            }
        }
        let found = kernel.earliest(scene, ctx.frames as u32, &uploaded, &queries, open.len(), lo2)?;
        let checked: Vec<(usize, Option<Option<u32>>)> = open
            .par_iter()
            .zip(found)
            .map(|(&k, f)| {
                if f == NONE {
                    return (k, Some(None));
                }
                let members = crbs[k].0;
                let a = motions[members[0] as usize].at(f as usize);
                let splits = members[1..].iter().any(|&rb| !rbs[rb as usize].nodes.iter().all(|&n| node_fits_frame(ctx, n, &a, f as usize)));
                (k, if splits { Some(Some(f)) } else { None })
            })
            .collect();
        for (k, r) in checked {
            match r {
                Some(r) => result[k] = Some(r),
                None => from[k] += 1,
            }
        }
        for k in 0..crbs.len() {
            if result[k].is_none() && from[k] as usize >= ctx.frames {
                result[k] = Some(None);
            }
        }
    }
    Ok(result.into_iter().map(|r| r.expect("every CRB resolved")).collect())
}
