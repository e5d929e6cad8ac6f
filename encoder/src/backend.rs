//! The boundary between the pipeline and the hardware that answers its error tests.
//!
//! Every stage is written once, in `srb_construction`, `srb_combination`, `un_compression1`,
//! `crb_generation` and `un_compression2`, as rounds of batched questions: rigid fits, "does
//! this motion keep these nodes within ε", the first frame each candidate misses, pair tests,
//! the frame each CRB divides at. A [`Backend`] answers only those questions. The
//! [`CpuBackend`] answers them on rayon with early exits (a failing test stops at its first
//! miss); [`crate::gpu::GpuBackend`] (feature `gpu`) answers them with wgpu compute kernels
//! that filter in binary32 and confirm on the CPU with the decoder's arithmetic. The answers
//! are exact either way, so both backends take the same decisions from the same fits, and the
//! stages keep the bound whatever answers them.

use crb_decoder::transform::Affine;
use rayon::prelude::*;

use crate::context::Context;
use crate::error::EncodeError;
use crate::error_eval::{first_miss, motion_keeps, node_fits, node_fits_frame, pair_rigid};
use crate::model::Body;
use crate::rigid_fit::{fit_motion, fit_motion_while, Motion, Transforms};

/// Which backend `encode` should use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// The CPU (rayon).
    Cpu,
    /// The GPU; an error if none is found.
    Gpu,
    /// The GPU when an adapter is found and the scene is large enough to pay for the
    /// transfers ([`AUTO_MIN_NODE_FRAMES`]); otherwise the CPU.
    #[default]
    Auto,
}

/// Smallest scene (nodes × frames) for which `auto` picks a hardware GPU. Below it, adapter
/// start-up (tens to hundreds of milliseconds) and the per-round transfers outweigh the work.
/// `auto` never picks a software adapter (lavapipe): on the same cores it is slower than the
/// CPU path.
pub const AUTO_MIN_NODE_FRAMES: usize = 1 << 20;

/// One "first miss" question: the first frame of `f0..f1` at which `node` leaves ε under
/// motion `motion` (an index into the motions of the batch, each indexed by absolute frame).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "gpu", derive(bytemuck::Pod, bytemuck::Zeroable))]
pub struct Query {
    /// Node index.
    pub node: u32,
    /// Index into the motions passed with the batch.
    pub motion: u32,
    /// First frame tested.
    pub f0: u32,
    /// One past the last frame tested.
    pub f1: u32,
}

/// A CRB whose division frame is asked: its RBs (the first leads) and the first frame searched.
pub type DivisionAsk<'a> = (&'a [u32], u32);

/// The batched questions of the stages. Every answer is exact (the decoder's arithmetic on
/// the quantised values), so which backend answers changes no decision.
pub trait Backend: Sync {
    /// "cpu" or "gpu: adapter name".
    fn name(&self) -> String;

    /// Called once per encode, before any stage: the GPU uploads the scene here.
    fn prepare(&mut self, _ctx: &Context) -> Result<(), EncodeError> {
        Ok(())
    }

    /// Whether stages should ask questions ahead in large batches, answering some that the
    /// early-exit order would never ask (a GPU: one round trip per batch), rather than one
    /// at a time (the CPU).
    fn prefers_batches(&self) -> bool {
        false
    }

    /// The least-squares motion of each body (`rigid_fit::fit_motion`).
    fn fit(&self, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Motion>, EncodeError>;

    /// The motion of each body if it keeps every one of the body's nodes within ε at every
    /// frame, else `None` ("fit while the nodes keep fitting": the CPU stops at the first
    /// frame a node misses).
    fn fit_holding(&self, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Option<Motion>>, EncodeError>;

    /// For each `(node, motion)`: whether the node stays within ε at every frame under
    /// `motions[motion]`.
    fn fits(&self, ctx: &Context, motions: &[Transforms], tests: &[(u32, u32)]) -> Result<Vec<bool>, EncodeError>;

    /// For each `(node, candidate motions)`: the first candidate that keeps the node within ε
    /// at every frame.
    fn first_fitting(&self, ctx: &Context, motions: &[Transforms], candidates: &[(u32, Vec<u32>)]) -> Result<Vec<Option<u32>>, EncodeError>;

    /// For each `(motion body, node body)`: whether every node of `bodies[node body]` stays
    /// within ε at every frame under `bodies[motion body]`'s motion (Algorithm 1).
    fn bodies_hold(&self, ctx: &Context, bodies: &[&Body], tests: &[(u32, u32)]) -> Result<Vec<bool>, EncodeError>;

    /// For each pair of nodes: whether their distance stays within ε of its frame-0 value at
    /// every frame (`error_eval::pair_rigid`).
    fn pairs_rigid(&self, ctx: &Context, pairs: &[[u32; 2]]) -> Result<Vec<bool>, EncodeError>;

    /// For each list of node pairs: the index of its first rigid pair.
    fn first_rigid_pair(&self, ctx: &Context, lists: &[&[[u32; 2]]]) -> Result<Vec<Option<usize>>, EncodeError>;

    /// For each query: the first frame the node misses, or `None`.
    fn first_misses(&self, ctx: &Context, motions: &[Transforms], queries: &[Query]) -> Result<Vec<Option<u32>>, EncodeError>;

    /// For each CRB `(members, from)`: the first frame at or after `from` at which some node
    /// of an RB other than `members[0]` leaves ε under `members[0]`'s transform (the only
    /// frames where Algorithm 5 divides it), or `None`.
    fn division_frames(&self, ctx: &Context, rbs: &[Body], crbs: &[DivisionAsk]) -> Result<Vec<Option<u32>>, EncodeError>;
}

/// The questions answered on rayon, each test stopping at its first miss.
pub struct CpuBackend;

/// Smallest batch answered in parallel. UN compression 1 asks one body's questions at a time,
/// thousands of times (at most a pool of 33 nodes each: its seed partners, pairs and fits);
/// handing each to the thread pool would cost more than answering it here.
const PARALLEL_MIN: usize = 256;

/// `f` over `items`, on rayon when the batch is large enough to pay for it.
fn answer<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync + Send) -> Vec<R> {
    if items.len() < PARALLEL_MIN {
        items.iter().map(f).collect()
    } else {
        items.par_iter().map(f).collect()
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        "cpu".to_string()
    }

    fn fit(&self, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Motion>, EncodeError> {
        Ok(answer(bodies, |b| fit_motion(ctx, b)))
    }

    fn fit_holding(&self, ctx: &Context, bodies: &[&[u32]]) -> Result<Vec<Option<Motion>>, EncodeError> {
        Ok(answer(bodies, |nodes| {
            let at_rest = nodes.iter().all(|&n| node_fits_frame(ctx, n, &Affine::IDENTITY, 0));
            let motion = at_rest.then(|| fit_motion_while(ctx, nodes, |a, f| nodes.iter().all(|&n| node_fits_frame(ctx, n, a, f))));
            motion.flatten()
        }))
    }

    fn fits(&self, ctx: &Context, motions: &[Transforms], tests: &[(u32, u32)]) -> Result<Vec<bool>, EncodeError> {
        Ok(answer(tests, |&(n, m)| node_fits(ctx, n, motions[m as usize])))
    }

    fn first_fitting(&self, ctx: &Context, motions: &[Transforms], candidates: &[(u32, Vec<u32>)]) -> Result<Vec<Option<u32>>, EncodeError> {
        Ok(answer(candidates, |(n, list)| list.iter().copied().find(|&m| node_fits(ctx, *n, motions[m as usize]))))
    }

    fn bodies_hold(&self, ctx: &Context, bodies: &[&Body], tests: &[(u32, u32)]) -> Result<Vec<bool>, EncodeError> {
        Ok(answer(tests, |&(m, n)| motion_keeps(ctx, &bodies[m as usize].motion, bodies[n as usize].nodes.iter().copied())))
    }

    fn pairs_rigid(&self, ctx: &Context, pairs: &[[u32; 2]]) -> Result<Vec<bool>, EncodeError> {
        Ok(answer(pairs, |&[i, j]| pair_rigid(ctx, i, j)))
    }

    fn first_rigid_pair(&self, ctx: &Context, lists: &[&[[u32; 2]]]) -> Result<Vec<Option<usize>>, EncodeError> {
        Ok(answer(lists, |list| list.iter().position(|&[i, j]| pair_rigid(ctx, i, j))))
    }

    fn first_misses(&self, ctx: &Context, motions: &[Transforms], queries: &[Query]) -> Result<Vec<Option<u32>>, EncodeError> {
        Ok(answer(queries, |q| first_miss(ctx, q.node, motions[q.motion as usize], q.f0 as usize..q.f1 as usize).map(|f| f as u32)))
    }

    fn division_frames(&self, ctx: &Context, rbs: &[Body], crbs: &[DivisionAsk]) -> Result<Vec<Option<u32>>, EncodeError> {
        // A CRB's frames are scanned in order on one thread (its first division ends the
        // scan); CRBs run in parallel, and so do a large CRB's RBs at each frame.
        Ok(crbs
            .par_iter()
            .map(|&(members, from)| {
                let (&lead, others) = members.split_first()?;
                let motion = rbs[lead as usize].motion.transforms(&ctx.transform_grid);
                let splits = |f: usize, a: &Affine, rb: &u32| !rbs[*rb as usize].nodes.iter().all(|&n| node_fits_frame(ctx, n, a, f));
                (from as usize..ctx.frames)
                    .find(|&f| {
                        let a = motion.at(f);
                        if others.len() < PARALLEL_MIN { others.iter().any(|rb| splits(f, &a, rb)) } else { others.par_iter().any(|rb| splits(f, &a, rb)) }
                    })
                    .map(|f| f as u32)
            })
            .collect())
    }
}
