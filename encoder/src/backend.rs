//! The boundary between the pipeline and the hardware that runs its heavy stages.
//!
//! A [`Backend`] answers the batched questions the stages ask: SRB construction for all
//! KD-tree leaves, Err(i, Q) for batches of (node, body) pairs (UN compression 1's joins),
//! the CRB division test (CRB generation) and the CRB-tree descents of UN compression 2. The
//! [`CpuBackend`] is the stages' own code on rayon; [`crate::gpu::GpuBackend`] (feature
//! `gpu`) runs the same decisions through wgpu compute kernels. Both give decisions that the
//! decoder-exact error test accepts: the GPU only filters in binary32 and the CPU confirms.

use crate::context::Context;
use crate::crb_generation::{self, CrbTree};
use crate::error_eval::node_fits;
use crate::srb_construction::{self, Body, SrbOutput};
use crate::un_compression2::{self, UnPlan};
use rayon::prelude::*;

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

/// The batched operations of the heavy stages.
pub trait Backend: Sync {
    /// "cpu" or "gpu: adapter name".
    fn name(&self) -> String;

    /// Called once per encode, before any stage: the GPU uploads the scene here.
    fn prepare(&mut self, _ctx: &Context) -> crate::error::Result<()> {
        Ok(())
    }

    /// SRB construction for every leaf (`srb_construction::build_srbs`).
    fn build_srbs(&self, ctx: &Context, leaves: &[Vec<u32>]) -> crate::error::Result<SrbOutput>;

    /// For each `(node, candidate bodies)`, the first candidate whose motion keeps the node
    /// within ε at every frame (UN compression 1's joins).
    fn first_fitting(&self, ctx: &Context, bodies: &[Body], candidates: &[(u32, Vec<u32>)]) -> crate::error::Result<Vec<Option<u32>>>;

    /// Whether stages should ask their tests ahead in batches (a GPU: one round trip per
    /// batch) rather than one at a time with early exits (the CPU).
    fn prefers_batches(&self) -> bool {
        false
    }

    /// For each `(motion body, node body)`: whether every node of `bodies[node body]` stays
    /// within ε at every frame under `bodies[motion body]`'s motion (Algorithm 1, batched).
    fn bodies_hold(&self, ctx: &Context, bodies: &[&Body], tests: &[(u32, u32)]) -> crate::error::Result<Vec<bool>> {
        Ok(tests.par_iter().map(|&(m, n)| bodies[n as usize].nodes.iter().all(|&i| node_fits(ctx, i, &bodies[m as usize].motion.affine))).collect())
    }

    /// CRB generation over `rbs`, sorted largest first (`crb_generation::generate`).
    fn generate_crbs(&self, ctx: &Context, rbs: &[Body]) -> crate::error::Result<CrbTree>;

    /// UN compression 2 (`un_compression2::compress`).
    fn plan_uns(&self, ctx: &Context, rbs: &[Body], tree: &CrbTree, unassigned: &[u32]) -> crate::error::Result<Vec<UnPlan>>;
}

/// Today's stage code on rayon.
pub struct CpuBackend;

impl Backend for CpuBackend {
    fn name(&self) -> String {
        "cpu".to_string()
    }

    fn build_srbs(&self, ctx: &Context, leaves: &[Vec<u32>]) -> crate::error::Result<SrbOutput> {
        Ok(srb_construction::build_srbs(ctx, leaves))
    }

    fn first_fitting(&self, ctx: &Context, bodies: &[Body], candidates: &[(u32, Vec<u32>)]) -> crate::error::Result<Vec<Option<u32>>> {
        Ok(candidates.par_iter().map(|(n, list)| list.iter().copied().find(|&b| node_fits(ctx, *n, &bodies[b as usize].motion.affine))).collect())
    }

    fn generate_crbs(&self, ctx: &Context, rbs: &[Body]) -> crate::error::Result<CrbTree> {
        Ok(crb_generation::generate(ctx, rbs))
    }

    fn plan_uns(&self, ctx: &Context, rbs: &[Body], tree: &CrbTree, unassigned: &[u32]) -> crate::error::Result<Vec<UnPlan>> {
        Ok(un_compression2::compress(ctx, rbs, tree, unassigned))
    }
}

/// The backend for `choice` on a scene of `nodes` × `frames`, and, for `auto`, why.
pub fn select(choice: BackendChoice, nodes: usize, frames: usize) -> crate::error::Result<Box<dyn Backend>> {
    match choice {
        BackendChoice::Cpu => Ok(Box::new(CpuBackend)),
        #[cfg(feature = "gpu")]
        BackendChoice::Gpu => Ok(Box::new(crate::gpu::GpuBackend::new()?)),
        #[cfg(not(feature = "gpu"))]
        BackendChoice::Gpu => Err(crate::error::EncodeError::NoGpuAdapter("this crb was built without the `gpu` feature".into())),
        BackendChoice::Auto => {
            if nodes.saturating_mul(frames) < AUTO_MIN_NODE_FRAMES {
                return Ok(Box::new(CpuBackend));
            }
            #[cfg(feature = "gpu")]
            if let Ok(gpu) = crate::gpu::GpuBackend::new() {
                if !gpu.is_software() {
                    return Ok(Box::new(gpu));
                }
            }
            Ok(Box::new(CpuBackend))
        }
    }
}
