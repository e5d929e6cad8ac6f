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

use crb_decoder::transform::Affine;
use rayon::prelude::*;

use crate::backend::Backend;
use crate::context::Context;
use crate::crb_generation::CrbTree;
use crate::error_eval::pair_rigid;
use crate::rigid_fit::{fit_motion, Motion};
use crate::srb_construction::{seed_triple_with, Body, SrbOutput, SEED_ATTEMPTS};
use crate::un_compression2::UnPlan;
use device::{Gpu, GpuError, GpuScene};
use error_kernel::{ErrorKernel, Query, NONE};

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
    pub fn first_misses(&self, ctx: &Context, motions: &[&[Affine]], queries: &[Query]) -> Result<Vec<Option<u32>>, GpuError> {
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
    pub fn fits(&self, ctx: &Context, motions: &[&[Affine]], queries: &[Query]) -> Result<Vec<bool>, GpuError> {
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
    fn fit(&self, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Motion>, GpuError> {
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

/// Where one leaf is in `build_leaf`'s loop (srb_construction.rs), which this replays with
/// every error test of a round batched for all leaves.
enum Step {
    /// The whole leaf as one body (`build_leaf`'s first try).
    WholeLeaf,
    /// Look for a seed from attempt `a` on.
    Seed(usize),
    /// Attempt `a` found `seed`; its fit and tests are due.
    FitSeed(usize, [u32; 3]),
    /// A grown body to refit over all its nodes.
    Refit(Body),
    /// No further body.
    Done,
}

struct Leaf {
    remaining: Vec<u32>,
    bodies: Vec<Body>,
    step: Step,
    /// Leaf-local pair answers: `rigid[i * len + j]` for leaf indices, from the pair kernel
    /// (confirmed on the CPU when reported).
    nodes: Vec<u32>,
    pair: Vec<u32>,
}

impl Leaf {
    fn rigid(&self, ctx: &Context, i: u32, j: u32) -> bool {
        let (a, b) = (self.nodes.binary_search(&i).expect("leaf node"), self.nodes.binary_search(&j).expect("leaf node"));
        let (a, b) = (a.min(b), a.max(b));
        let len = self.nodes.len();
        let raw = self.pair[a * len + b];
        raw == NONE || pair_rigid(ctx, i, j)
    }

    /// Advances a `Seed` step to `FitSeed` or `Done`.
    fn find_seed(&mut self, ctx: &Context) {
        let Step::Seed(from) = self.step else { return };
        self.step = Step::Done;
        if self.remaining.len() < 3 {
            return;
        }
        for a in from..self.remaining.len().min(SEED_ATTEMPTS) {
            if let Some(seed) = seed_triple_with(ctx, &self.remaining, a, |i, j| self.rigid(ctx, i, j)) {
                self.step = Step::FitSeed(a, seed);
                return;
            }
        }
    }

    fn finish_body(&mut self, body: Body) {
        self.remaining.retain(|n| !body.nodes.contains(n));
        self.bodies.push(body);
        self.step = Step::Seed(0);
    }
}

impl GpuBackend {
    /// SRB construction in rounds: every round fits the pending body of every leaf at once
    /// and tests all of the leaf's remaining nodes against it in one error-kernel batch,
    /// then each leaf takes the step `build_leaf` would take on those answers.
    fn build_srbs_gpu(&self, ctx: &Context, leaves: &[Vec<u32>]) -> Result<SrbOutput, GpuError> {
        let scene = self.scene();
        let lo = (ctx.eps - scene.margin(ctx.eps)).max(0.0) as f32;
        let lo = if f64::from(lo) > ctx.eps - scene.margin(ctx.eps) { f32::from_bits(lo.to_bits().saturating_sub(1)) } else { lo };
        let mut state: Vec<Leaf> = leaves
            .iter()
            .map(|leaf| {
                debug_assert!(leaf.windows(2).all(|w| w[0] < w[1]), "leaves are sorted");
                let step = if leaf.len() >= 3 { Step::WholeLeaf } else { Step::Seed(0) };
                Leaf { remaining: leaf.clone(), bodies: Vec::new(), step, nodes: leaf.clone(), pair: Vec::new() }
            })
            .collect();
        // The seed test for every pair of a leaf, once, for the leaves that need seeds (those
        // the whole-leaf fit did not settle).
        let ensure_pairs = |state: &mut [Leaf]| -> Result<(), GpuError> {
            let need: Vec<usize> = (0..state.len()).filter(|&k| matches!(state[k].step, Step::Seed(_)) && state[k].pair.is_empty() && state[k].nodes.len() >= 3).collect();
            if need.is_empty() {
                return Ok(());
            }
            let mut pairs = Vec::new();
            for &k in &need {
                let leaf = &state[k].nodes;
                for (x, &i) in leaf.iter().enumerate() {
                    for &j in &leaf[x + 1..] {
                        pairs.push([i, j]);
                    }
                }
            }
            let t = std::time::Instant::now();
            let raw = self.srb.pairs(scene, ctx.frames as u32, &pairs, lo, &ctx.probe_order)?;
            trace("pairs (kernel)", pairs.len(), t);
            let mut at = 0;
            for &k in &need {
                let len = state[k].nodes.len();
                let mut pair = vec![0u32; len * len];
                for a in 0..len {
                    for b in a + 1..len {
                        pair[a * len + b] = raw[at];
                        at += 1;
                    }
                }
                state[k].pair = pair;
            }
            Ok(())
        };
        loop {
            ensure_pairs(&mut state)?;
            state.par_iter_mut().for_each(|l| l.find_seed(ctx));
            let active: Vec<usize> = (0..state.len()).filter(|&k| !matches!(state[k].step, Step::Done)).collect();
            if active.is_empty() {
                break;
            }
            let bodies: Vec<&[u32]> = active
                .iter()
                .map(|&k| match &state[k].step {
                    Step::WholeLeaf => &state[k].remaining[..],
                    Step::FitSeed(_, seed) => &seed[..],
                    Step::Refit(body) => &body.nodes[..],
                    _ => unreachable!("active leaves fit a body"),
                })
                .collect();
            let motions = self.fit(ctx, &bodies)?;
            let mut queries = Vec::new();
            for (m, &k) in active.iter().enumerate() {
                for &n in &state[k].remaining {
                    queries.push(Query { node: n, motion: m as u32, f0: 0, f1: ctx.frames as u32 });
                }
            }
            let affines: Vec<&[Affine]> = motions.iter().map(|m| &m.affine[..]).collect();
            let fits_all = self.fits(ctx, &affines, &queries)?;
            let mut offsets = Vec::with_capacity(active.len());
            let mut o = 0;
            for &k in &active {
                offsets.push(o);
                o += state[k].remaining.len();
            }
            let mut motions = motions.into_iter();
            for (m, &k) in active.iter().enumerate() {
                let motion = motions.next().expect("one motion per active leaf");
                let leaf = &mut state[k];
                let fits = &fits_all[offsets[m]..offsets[m] + leaf.remaining.len()];
                let fit = |n: u32| fits[leaf.remaining.iter().position(|&r| r == n).expect("pool node")];
                match std::mem::replace(&mut leaf.step, Step::Done) {
                    Step::WholeLeaf => {
                        if fits.iter().all(|&ok| ok) {
                            leaf.bodies.push(Body { nodes: std::mem::take(&mut leaf.remaining), motion });
                            leaf.step = Step::Done;
                        } else {
                            leaf.step = Step::Seed(0);
                        }
                    }
                    Step::FitSeed(a, seed) => {
                        if !seed.iter().all(|&n| fit(n)) {
                            leaf.step = Step::Seed(a + 1);
                            continue;
                        }
                        let members: Vec<u32> = std::iter::once(seed[0])
                            .chain(leaf.remaining.iter().copied().zip(fits).filter(|&(n, &ok)| n == seed[1] || n == seed[2] || (!seed.contains(&n) && ok)).map(|(n, _)| n))
                            .collect();
                        let body = Body { nodes: members, motion };
                        if body.nodes.len() <= 3 {
                            leaf.finish_body(body);
                        } else {
                            leaf.step = Step::Refit(body);
                        }
                    }
                    Step::Refit(body) => {
                        // `refit`: the members are the first node and the pool, all tested.
                        let first = body.nodes[0];
                        let members: Vec<u32> = std::iter::once(first)
                            .filter(|&n| fit(n))
                            .chain(leaf.remaining.iter().copied().zip(fits).filter(|&(n, &ok)| n != first && ok).map(|(n, _)| n))
                            .collect();
                        let keep = members.len() >= body.nodes.len() && members.first() == body.nodes.first();
                        leaf.finish_body(if keep { Body { nodes: members, motion } } else { body });
                    }
                    _ => unreachable!("active leaves fit a body"),
                }
            }
        }
        let mut out = SrbOutput { srbs: Vec::new(), unassigned: Vec::new() };
        for leaf in state {
            out.srbs.extend(leaf.bodies);
            out.unassigned.extend(leaf.remaining);
        }
        Ok(out)
    }

    /// UN compression 2 in rounds of the tree's depth: `descend` for every node at once.
    fn plan_uns_gpu(&self, ctx: &Context, rbs: &[Body], tree: &CrbTree, unassigned: &[u32]) -> Result<Vec<UnPlan>, GpuError> {
        let mut plans: Vec<UnPlan> = unassigned.iter().map(|&n| UnPlan { node: n, path: Vec::new(), rigid_end: 0 }).collect();
        if tree.crbs.is_empty() {
            return Ok(plans);
        }
        let motions: Vec<&[Affine]> = rbs.iter().map(|b| &b.motion.affine[..]).collect();
        let query = |c: u32, n: u32| {
            let crb = &tree.crbs[c as usize];
            Query { node: n, motion: crb.seed, f0: crb.ts, f1: crb.te + 1 }
        };
        let reach = |c: u32, miss: Option<u32>| miss.unwrap_or(tree.crbs[c as usize].te + 1);
        // (plan index, current CRB, its reach)
        let first = self.first_misses(ctx, &motions, &unassigned.iter().map(|&n| query(0, n)).collect::<Vec<_>>())?;
        let mut active: Vec<(usize, u32, u32)> = first.into_iter().enumerate().map(|(k, m)| (k, 0, reach(0, m))).collect();
        while !active.is_empty() {
            let mut next_round = Vec::new();
            for &(k, c, end) in &active {
                let crb = &tree.crbs[c as usize];
                if end == crb.ts {
                    continue;
                }
                plans[k].path.push(c);
                plans[k].rigid_end = end;
                if end <= crb.te || tree.children[c as usize].is_empty() {
                    continue;
                }
                next_round.push((k, c));
            }
            let queries: Vec<Query> = next_round.iter().flat_map(|&(k, c)| tree.children[c as usize].iter().map(move |&ch| (ch, k))).map(|(ch, k)| query(ch, plans[k].node)).collect();
            let misses = self.first_misses(ctx, &motions, &queries)?;
            let mut at = 0;
            active.clear();
            for &(k, c) in &next_round {
                let kids = &tree.children[c as usize];
                let best = kids.iter().zip(&misses[at..at + kids.len()]).map(|(&ch, &m)| (reach(ch, m), ch)).max_by_key(|&(r, ch)| (r, std::cmp::Reverse(ch)));
                at += kids.len();
                if let Some((r, ch)) = best {
                    if r > tree.crbs[ch as usize].ts {
                        active.push((k, ch, r));
                    }
                }
            }
        }
        Ok(plans)
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu: {}", self.name)
    }

    fn prepare(&mut self, ctx: &Context) -> crate::error::Result<()> {
        let gpu = match (self.scene.take(), self.gpu.take()) {
            (Some(scene), _) => scene.gpu,
            (None, Some(gpu)) => gpu,
            (None, None) => unreachable!("the backend holds its device"),
        };
        self.scene = Some(GpuScene::upload(gpu, ctx, self.max_chunk_bytes)?);
        Ok(())
    }

    fn build_srbs(&self, ctx: &Context, leaves: &[Vec<u32>]) -> crate::error::Result<SrbOutput> {
        Ok(self.build_srbs_gpu(ctx, leaves)?)
    }

    fn first_fitting(&self, ctx: &Context, bodies: &[Body], candidates: &[(u32, Vec<u32>)]) -> crate::error::Result<Vec<Option<u32>>> {
        let motions: Vec<&[Affine]> = bodies.iter().map(|b| &b.motion.affine[..]).collect();
        let queries: Vec<Query> = candidates.iter().flat_map(|(n, list)| list.iter().map(|&b| Query { node: *n, motion: b, f0: 0, f1: ctx.frames as u32 })).collect();
        let fits = self.fits(ctx, &motions, &queries)?;
        let mut at = 0;
        Ok(candidates
            .iter()
            .map(|(_, list)| {
                let pick = list.iter().zip(&fits[at..at + list.len()]).find(|(_, &ok)| ok).map(|(&b, _)| b);
                at += list.len();
                pick
            })
            .collect())
    }

    fn prefers_batches(&self) -> bool {
        self.batch_merges
    }

    fn bodies_hold(&self, ctx: &Context, bodies: &[&Body], tests: &[(u32, u32)]) -> crate::error::Result<Vec<bool>> {
        let motions: Vec<&[Affine]> = bodies.iter().map(|b| &b.motion.affine[..]).collect();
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

    fn generate_crbs(&self, ctx: &Context, rbs: &[Body]) -> crate::error::Result<CrbTree> {
        Ok(crb_division::generate(self.scene(), &self.division, ctx, rbs)?)
    }

    fn plan_uns(&self, ctx: &Context, rbs: &[Body], tree: &CrbTree, unassigned: &[u32]) -> crate::error::Result<Vec<UnPlan>> {
        Ok(self.plan_uns_gpu(ctx, rbs, tree, unassigned)?)
    }
}

#[cfg(test)]
mod tests;
