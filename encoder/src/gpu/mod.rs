//! The wgpu compute backend (feature `gpu`): the encoder's heavy stages as WGSL kernels, on
//! whatever adapter wgpu finds (Vulkan, Metal, DX12; in CI, Mesa's lavapipe).
//!
//! One file per kernel, each beside the Rust that dispatches it: [`error_kernel`] (Err(i, Q)
//! for batches of node/motion/frame-range queries), [`srb_kernel`] (the seed pair test and
//! the least-squares rigid fit of many bodies), [`crb_division`] (the frame at which each live
//! CRB divides); [`device`] finds the adapter and uploads the scene once.
//!
//! Exactness: kernels compute in binary32 and report only what is *surely* within ε (below ε
//! less a rounding margin); everything else is re-tested on the CPU with the decoder's own
//! arithmetic. So every keep-or-split decision is one the CPU's test accepts, and with
//! [`GpuBackend::fit_on_gpu`] off the GPU backend writes exactly the CPU backend's bytes.
//! With it on (the default) the rigid fits' rotations and means come from binary32 sums, so
//! the transforms, and the file, differ slightly from the CPU's; the same input still gives
//! the same bytes on the same adapter (every reduction has a fixed order).

pub mod crb_division;
pub mod device;
pub mod error_kernel;
pub mod srb_kernel;

use rayon::prelude::*;

use crate::backend::{Backend, DivisionAsk, Query};
use crate::context::Context;
use crate::error::EncodeError;
use crate::error_eval::pair_rigid;
use crate::model::Body;
use crate::rigid_fit::{fit_motion, Motion, Transforms};
use device::{Gpu, GpuError, GpuScene};
use error_kernel::{ErrorKernel, NONE};

/// With `CRB_GPU_TRACE` set, each batch prints its kind, size and time to stderr.
fn trace(what: &str, items: usize, start: std::time::Instant) {
    if std::env::var_os("CRB_GPU_TRACE").is_some() {
        eprintln!("crb gpu: {what}: {items} in {:.3} s", start.elapsed().as_secs_f64());
    }
}

/// The GPU backend: a device, its compiled kernels and, after [`Backend::prepare`], the scene.
pub struct GpuBackend {
    gpu: Option<Gpu>,
    scene: Option<GpuScene>,
    error: ErrorKernel,
    srb: srb_kernel::SrbKernel,
    division: crb_division::CrbDivision,
    name: String,
    software: bool,
    /// Fit rigid transforms on the GPU (default). Off: `fit_motion` on the CPU, and the
    /// output is byte-identical to the CPU backend's (tests use this to check the stage
    /// logic).
    pub fit_on_gpu: bool,
    /// Cap on each trajectory chunk (tests force chunking with a small value).
    pub max_chunk_bytes: Option<u64>,
    /// Ask SRB combination's Algorithm 1 tests ahead in batches. On by default on hardware;
    /// off on a software adapter (lavapipe), where the CPU's one-at-a-time tests with early
    /// exits are cheaper than testing every prefetched pair. Tests turn it on to cover it.
    pub batch_merges: bool,
}

impl GpuBackend {
    /// Opens the default adapter.
    pub fn new() -> Result<GpuBackend, GpuError> {
        Ok(GpuBackend::with_device(Gpu::new()?))
    }

    /// Uses the given device (tests inject one).
    pub fn with_device(gpu: Gpu) -> GpuBackend {
        let gpu_is_software = gpu.is_software;
        GpuBackend {
            error: ErrorKernel::new(&gpu.device),
            srb: srb_kernel::SrbKernel::new(&gpu.device),
            division: crb_division::CrbDivision::new(&gpu.device),
            name: gpu.adapter_name.clone(),
            software: gpu.is_software,
            gpu: Some(gpu),
            scene: None,
            fit_on_gpu: true,
            max_chunk_bytes: None,
            batch_merges: !gpu_is_software,
        }
    }

    /// Whether the adapter is a CPU emulation (lavapipe and the like).
    pub fn is_software(&self) -> bool {
        self.software
    }

    /// The uploaded scene.
    pub fn scene(&self) -> &GpuScene {
        self.scene.as_ref().expect("GpuBackend::prepare runs before any stage")
    }

    /// Exact first misses: the error kernel filters, [`error_kernel::confirm`] decides.
    pub fn exact_first_misses(&self, ctx: &Context, motions: &[Transforms], queries: &[Query]) -> Result<Vec<Option<u32>>, GpuError> {
        let scene = self.scene();
        let rows = error_kernel::motion_rows(motions);
        let lo2 = error_kernel::sure_bound2(scene, ctx.eps);
        let t = std::time::Instant::now();
        let raw = self.error.first_suspicious(scene, ctx.frames as u32, &rows, queries, lo2)?;
        trace("first misses (kernel)", queries.len(), t);
        let t = std::time::Instant::now();
        let out = error_kernel::confirm(ctx, motions, queries, &raw);
        trace("first misses (confirm)", raw.iter().filter(|&&r| r != NONE).count(), t);
        Ok(out)
    }

    /// Exact yes/no "does node stay within ε at every frame" for queries over all frames:
    /// the kernel probes coarse to fine, [`error_kernel::confirm_fits`] decides.
    pub fn all_frames_fit(&self, ctx: &Context, motions: &[Transforms], queries: &[Query]) -> Result<Vec<bool>, GpuError> {
        let scene = self.scene();
        let rows = error_kernel::motion_rows(motions);
        let lo2 = error_kernel::sure_bound2(scene, ctx.eps);
        let t = std::time::Instant::now();
        let raw = self.error.any_suspicious(scene, ctx.frames as u32, &rows, queries, lo2, &error_kernel::probe_frames(ctx))?;
        trace("fits (kernel)", queries.len(), t);
        let t = std::time::Instant::now();
        let out = error_kernel::confirm_fits(ctx, motions, queries, &raw);
        trace("fits (confirm)", raw.iter().filter(|&&r| r != NONE).count(), t);
        Ok(out)
    }

    /// Motions of `bodies`, fitted on the GPU or (with `fit_on_gpu` off) by `fit_motion`.
    fn fit_bodies(&self, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Motion>, GpuError> {
        if !self.fit_on_gpu {
            return Ok(bodies.par_iter().map(|b| fit_motion(ctx, b)).collect());
        }
        let t = std::time::Instant::now();
        let fitted = self.srb.fit(self.scene(), ctx, bodies)?;
        trace("fit (kernel)", bodies.len(), t);
        let t = std::time::Instant::now();
        let out = srb_kernel::motions_from_fit(ctx, bodies, &fitted);
        trace("fit (quantise)", bodies.len(), t);
        Ok(out)
    }
}

impl GpuBackend {
    /// `ε` less the kernel's rounding margin, rounded down to binary32: a pair whose distance
    /// changes by less is surely rigid.
    fn pair_bound(&self, ctx: &Context) -> f32 {
        let lo = (ctx.eps - self.scene().margin(ctx.eps)).max(0.0);
        let lo32 = lo as f32;
        if f64::from(lo32) > lo {
            f32::from_bits(lo32.to_bits().saturating_sub(1))
        } else {
            lo32
        }
    }

    /// The pair kernel's raw answers: [`NONE`] where a pair is surely rigid.
    fn pairs_raw(&self, ctx: &Context, pairs: &[[u32; 2]]) -> Result<Vec<u32>, GpuError> {
        let t = std::time::Instant::now();
        let raw = self.srb.pairs(self.scene(), ctx.frames as u32, pairs, self.pair_bound(ctx), &ctx.probe_order)?;
        trace("pairs (kernel)", pairs.len(), t);
        Ok(raw)
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu: {}", self.name)
    }

    fn prepare(&mut self, ctx: &Context) -> Result<(), EncodeError> {
        let gpu = match (self.scene.take(), self.gpu.take()) {
            (Some(scene), _) => scene.gpu,
            (None, Some(gpu)) => gpu,
            (None, None) => unreachable!("the backend holds its device"),
        };
        self.scene = Some(GpuScene::upload(gpu, ctx, self.max_chunk_bytes)?);
        Ok(())
    }

    fn fit(&self, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Motion>, EncodeError> {
        Ok(self.fit_bodies(ctx, bodies)?)
    }

    fn fit_holding(&self, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Option<Motion>>, EncodeError> {
        let motions = self.fit_bodies(ctx, bodies)?;
        let transforms: Vec<Transforms> = motions.iter().map(|m| m.transforms(&ctx.transform_grid)).collect();
        let tests: Vec<(u32, u32)> = bodies.iter().enumerate().flat_map(|(m, nodes)| nodes.iter().map(move |&n| (n, m as u32))).collect();
        let mut holds = self.fits(ctx, &transforms, &tests)?.into_iter();
        Ok(bodies.iter().zip(motions).map(|(nodes, motion)| holds.by_ref().take(nodes.len()).fold(true, |all, ok| all & ok).then_some(motion)).collect())
    }

    fn fits(&self, ctx: &Context, motions: &[Transforms], tests: &[(u32, u32)]) -> Result<Vec<bool>, EncodeError> {
        let queries: Vec<Query> = tests.iter().map(|&(node, motion)| Query { node, motion, f0: 0, f1: ctx.frames as u32 }).collect();
        Ok(self.all_frames_fit(ctx, motions, &queries)?)
    }

    fn first_fitting(&self, ctx: &Context, motions: &[Transforms], candidates: &[(u32, Vec<u32>)]) -> Result<Vec<Option<u32>>, EncodeError> {
        let queries: Vec<Query> = candidates.iter().flat_map(|(n, list)| list.iter().map(|&b| Query { node: *n, motion: b, f0: 0, f1: ctx.frames as u32 })).collect();
        let mut fits = self.all_frames_fit(ctx, motions, &queries)?.into_iter();
        Ok(candidates.iter().map(|(_, list)| list.iter().zip(fits.by_ref().take(list.len())).fold(None, |pick, (&b, ok)| pick.or(ok.then_some(b)))).collect())
    }

    fn pairs_rigid(&self, ctx: &Context, pairs: &[[u32; 2]]) -> Result<Vec<bool>, EncodeError> {
        let raw = self.pairs_raw(ctx, pairs)?;
        Ok(pairs.par_iter().zip(raw).map(|(&[i, j], r)| r == NONE || pair_rigid(ctx, i, j)).collect())
    }

    fn first_rigid_pair(&self, ctx: &Context, lists: &[&[[u32; 2]]]) -> Result<Vec<Option<usize>>, EncodeError> {
        let pairs: Vec<[u32; 2]> = lists.iter().flat_map(|l| l.iter().copied()).collect();
        let raw = self.pairs_raw(ctx, &pairs)?;
        let mut at = 0;
        let spans: Vec<(&[[u32; 2]], &[u32])> = lists
            .iter()
            .map(|&list| {
                at += list.len();
                (list, &raw[at - list.len()..at])
            })
            .collect();
        // In list order, a reported pair is confirmed before a later one is looked at.
        Ok(spans.par_iter().map(|(list, raw)| list.iter().zip(raw.iter()).position(|(&[i, j], &r)| r == NONE || pair_rigid(ctx, i, j))).collect())
    }

    fn first_misses(&self, ctx: &Context, motions: &[Transforms], queries: &[Query]) -> Result<Vec<Option<u32>>, EncodeError> {
        Ok(self.exact_first_misses(ctx, motions, queries)?)
    }

    fn division_frames(&self, ctx: &Context, rbs: &[Body], crbs: &[DivisionAsk]) -> Result<Vec<Option<u32>>, EncodeError> {
        Ok(crb_division::division_frames(self.scene(), &self.division, ctx, rbs, crbs)?)
    }

    fn prefers_batches(&self) -> bool {
        self.batch_merges
    }

    fn bodies_hold(&self, ctx: &Context, bodies: &[&Body], tests: &[(u32, u32)]) -> Result<Vec<bool>, EncodeError> {
        // Held for the batch: every motion is read at every frame, by the upload and by the
        // confirmations.
        let held: Vec<_> = bodies.iter().map(|b| b.motion.transforms(&ctx.transform_grid).all()).collect();
        let motions: Vec<Transforms> = held.iter().map(|a| Transforms::Held(a)).collect();
        // Most tests fail, and fail on their first nodes (the CPU stops there). So the first
        // PREFIX nodes of every test go first; only tests that pass them send the rest.
        const PREFIX: usize = 4;
        let scene = self.scene();
        let rows = error_kernel::motion_rows(&motions);
        let lo2 = error_kernel::sure_bound2(scene, ctx.eps);
        let order = error_kernel::probe_frames(ctx);
        let mut verdict: Vec<Option<bool>> = vec![None; tests.len()];
        for phase in 0..2 {
            let mut queries = Vec::new();
            let mut owner = Vec::new();
            for (k, &(m, n)) in tests.iter().enumerate() {
                let nodes = &bodies[n as usize].nodes;
                let part = if phase == 0 { &nodes[..nodes.len().min(PREFIX)] } else if verdict[k].is_none() { &nodes[PREFIX.min(nodes.len())..] } else { &[][..] };
                for &i in part {
                    queries.push(Query { node: i, motion: m, f0: 0, f1: ctx.frames as u32 });
                    owner.push(k as u32);
                }
            }
            let t = std::time::Instant::now();
            let raw = self.error.any_suspicious(scene, ctx.frames as u32, &rows, &queries, lo2, &order)?;
            trace("bodies hold (kernel)", queries.len(), t);
            // A test fails if a reported node is confirmed outside ε; reported nodes are
            // confirmed in node order, so the first confirmed miss ends that test.
            let mut failed = vec![false; tests.len()];
            let reported: Vec<usize> = (0..queries.len()).filter(|&q| raw[q] != NONE).collect();
            let misses: Vec<bool> = reported.par_iter().map(|&q| !crate::error_eval::node_fits(ctx, queries[q].node, motions[queries[q].motion as usize])).collect();
            for (&q, miss) in reported.iter().zip(misses) {
                if miss {
                    failed[owner[q] as usize] = true;
                }
            }
            for (k, &(_, n)) in tests.iter().enumerate() {
                if verdict[k].is_none() && (failed[k] || phase == 1 || bodies[n as usize].nodes.len() <= PREFIX) {
                    verdict[k] = Some(!failed[k]);
                }
            }
        }
        Ok(verdict.into_iter().map(|v| v.expect("every test decided")).collect())
    }
}

#[cfg(test)]
mod tests;
