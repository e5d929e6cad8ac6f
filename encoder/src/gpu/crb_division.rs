//! CRB generation (paper Section 4.2, Algorithms 4–6) driven by division events found on the
//! GPU (`crb_division.wgsl`).
//!
//! The CPU stage tests every live CRB at every frame. A CRB can only divide at a frame where
//! some node of a non-leading RB leaves ε under the leading RB's transform, so this version
//! asks the GPU for that frame for all live CRBs at once, confirms it exactly on the CPU
//! (Algorithm 5 itself, [`divide`]), and jumps from event to event. Live CRBs are kept in the
//! CPU stage's order and divisions at one frame are applied in that order, so the tree is
//! the CPU stage's tree, CRB for CRB.

use bytemuck::{Pod, Zeroable};
use crb_decoder::transform::Affine;
use rayon::prelude::*;

use super::device::{GpuError, GpuScene};
use super::error_kernel::NONE;
use crate::context::Context;
use crate::crb_generation::{divide, CrbNode, CrbTree};
use crate::srb_construction::Body;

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
        let module = device.create_shader_module(wgpu::include_wgsl!("crb_division.wgsl"));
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

/// Finds, for each CRB of `crbs` (members, first frame searched), the first frame at which
/// it divides, or `None`.
type Earliest<'a> = dyn FnMut(&[DivisionQuery], usize) -> Result<Vec<u32>, GpuError> + 'a;

fn division_frames(ctx: &Context, rbs: &[Body], motions: &[&[Affine]], crbs: &[(&[u32], u32)], earliest: &mut Earliest) -> Result<Vec<Option<u32>>, GpuError> {
    let mut result: Vec<Option<Option<u32>>> = vec![None; crbs.len()];
    let mut from: Vec<u32> = crbs.iter().map(|c| c.1).collect();
    for (k, (members, f0)) in crbs.iter().enumerate() {
        if members.len() < 2 || *f0 as usize >= ctx.frames {
            result[k] = Some(None);
        }
    }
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
        let found = earliest(&queries, open.len())?;
        // Confirm each reported frame with Algorithm 5's own test; a false alarm resumes
        // the search one frame later.
        let checked: Vec<(usize, Option<Option<u32>>)> = open
            .par_iter()
            .zip(found)
            .map(|(&k, f)| {
                if f == NONE {
                    return (k, Some(None));
                }
                let members = crbs[k].0;
                let a = &motions[members[0] as usize][f as usize];
                let splits = members[1..].iter().any(|&rb| !rbs[rb as usize].nodes.iter().all(|&n| crate::error_eval::node_fits_frame(ctx, n, a, f as usize)));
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

/// A CRB before it has an id: its RBs, first frame, division frame and children.
struct Proto {
    members: Vec<u32>,
    ts: u32,
    div: Option<u32>,
    children: Vec<usize>,
}

/// Algorithm 4 over `rbs` (sorted largest first), with division frames from `earliest`.
///
/// The subtrees of different CRBs never interact, so the tree is grown one depth level per
/// round (one batch of division searches per level, not per frame), then numbered by
/// replaying the CPU stage's frame loop: CRBs that divide at the same frame are numbered in
/// the order of the live list, children in group order. The result is the CPU stage's tree.
pub fn generate_with(ctx: &Context, rbs: &[Body], earliest: &mut Earliest) -> Result<CrbTree, GpuError> {
    let mut tree = CrbTree::default();
    if rbs.is_empty() {
        return Ok(tree);
    }
    let motions: Vec<&[Affine]> = rbs.iter().map(|b| &b.motion.affine[..]).collect();
    let mut protos = vec![Proto { members: (0..rbs.len() as u32).collect(), ts: 0, div: None, children: Vec::new() }];
    let mut round = vec![0usize];
    while !round.is_empty() {
        let asks: Vec<(&[u32], u32)> = round.iter().map(|&p| (&protos[p].members[..], protos[p].ts + 1)).collect();
        let found = division_frames(ctx, rbs, &motions, &asks, earliest)?;
        let groups: Vec<Option<Vec<Vec<u32>>>> = round
            .par_iter()
            .zip(&found)
            .map(|(&p, d)| d.map(|f| divide(ctx, rbs, &protos[p].members, f as usize)))
            .collect();
        let mut next = Vec::new();
        for ((&p, d), g) in round.iter().zip(found).zip(groups) {
            protos[p].div = d;
            let (Some(f), Some(g)) = (d, g) else { continue };
            debug_assert!(g.len() > 1, "a confirmed division frame divides");
            for members in g {
                protos.push(Proto { members, ts: f, div: None, children: Vec::new() });
                let id = protos.len() - 1;
                protos[p].children.push(id);
                next.push(id);
            }
        }
        round = next;
    }
    // Number the CRBs as the CPU stage's frame loop creates them.
    let last = ctx.frames as u32 - 1;
    let mut proto_of = vec![0usize];
    tree.crbs.push(CrbNode { parent: None, ts: 0, te: last, rbs: std::mem::take(&mut protos[0].members), seed: 0 });
    tree.children.push(Vec::new());
    let mut live: Vec<u32> = vec![0];
    while let Some(f) = live.iter().filter_map(|&c| protos[proto_of[c as usize]].div).min() {
        let mut next = Vec::with_capacity(live.len());
        for &c in &live {
            let p = proto_of[c as usize];
            if protos[p].div != Some(f) {
                next.push(c);
                continue;
            }
            tree.crbs[c as usize].te = f - 1;
            for k in 0..protos[p].children.len() {
                let child = protos[p].children[k];
                let id = tree.crbs.len() as u32;
                let members = std::mem::take(&mut protos[child].members);
                tree.crbs.push(CrbNode { parent: Some(c), ts: protos[child].ts, te: last, seed: members[0], rbs: members });
                tree.children.push(Vec::new());
                tree.children[c as usize].push(id);
                proto_of.push(child);
                next.push(id);
            }
        }
        live = next;
    }
    Ok(tree)
}

/// [`generate_with`] on the GPU.
pub fn generate(scene: &GpuScene, kernel: &CrbDivision, ctx: &Context, rbs: &[Body]) -> Result<CrbTree, GpuError> {
    let motions: Vec<&[Affine]> = rbs.iter().map(|b| &b.motion.affine[..]).collect();
    let rows = super::error_kernel::motion_rows(&motions);
    let uploaded = UploadedMotions::new(scene, ctx.frames as u32, &rows);
    let lo2 = super::error_kernel::sure_bound2(scene, ctx.eps);
    generate_with(ctx, rbs, &mut |q: &[DivisionQuery], slots: usize| kernel.earliest(scene, ctx.frames as u32, &uploaded, q, slots, lo2))
}
