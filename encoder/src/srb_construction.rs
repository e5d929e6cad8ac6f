//! Step 2 of SRB construction (paper Section 4.1.1): in every KD-tree leaf, independently and
//! in parallel, a seed body of three nodes whose pairwise distances stay within ε, its
//! transforms, then every other node of the leaf that stays within ε under them (eq. 2, 3).
//!
//! Beyond the paper: the transforms are refitted over all nodes once the body has grown (see
//! `rigid_fit`), and a leaf whose leftovers can seed another body gets a second one, so a
//! leaf that straddles two objects does not lose one of them to the unassigned nodes.

use rayon::prelude::*;

use crate::context::Context;
use crb_decoder::transform::Affine;

use crate::error_eval::{node_fits, node_fits_frame, pair_rigid};
use crate::rigid_fit::{fit_motion, fit_motion_while, Motion};

/// A rigid body being built: its nodes and its motion.
#[derive(Clone, Debug)]
pub struct Body {
    /// Node indices; the first is the representative node.
    pub nodes: Vec<u32>,
    /// Transforms per frame.
    pub motion: Motion,
}

/// Seed nodes tried per body before a leaf's remaining nodes are given up.
pub const SEED_ATTEMPTS: usize = 4;

/// Output of SRB construction.
pub struct SrbOutput {
    /// The small rigid bodies, leaf by leaf.
    pub srbs: Vec<Body>,
    /// Nodes of no SRB.
    pub unassigned: Vec<u32>,
}

/// Builds the SRBs of all leaves in parallel.
pub fn build_srbs(ctx: &Context, leaves: &[Vec<u32>]) -> SrbOutput {
    let per_leaf: Vec<(Vec<Body>, Vec<u32>)> = leaves.par_iter().map(|leaf| build_leaf(ctx, leaf)).collect();
    let mut out = SrbOutput { srbs: Vec::new(), unassigned: Vec::new() };
    for (bodies, uns) in per_leaf {
        out.srbs.extend(bodies);
        out.unassigned.extend(uns);
    }
    out
}

/// All SRBs of one leaf, and the nodes left over.
pub fn build_leaf(ctx: &Context, leaf: &[u32]) -> (Vec<Body>, Vec<u32>) {
    // Most leaves of a scene with rigid parts lie inside one part: one fit over the whole
    // leaf settles those at a third of the cost of seeding, growing and refitting.
    if leaf.len() >= 3 {
        if let Some(motion) = fit_motion_while(ctx, leaf, |a, f| all_fit_frame(ctx, leaf, a, f)) {
            if leaf.iter().all(|&n| node_fits_frame(ctx, n, &Affine::IDENTITY, 0)) {
                return (vec![Body { nodes: leaf.to_vec(), motion }], Vec::new());
            }
        }
    }
    let mut remaining = leaf.to_vec();
    let mut bodies = Vec::new();
    while remaining.len() >= 3 {
        match grow_body(ctx, &remaining, SEED_ATTEMPTS) {
            Some(body) => {
                remaining.retain(|n| !body.nodes.contains(n));
                bodies.push(body);
            }
            None => break,
        }
    }
    (bodies, remaining)
}

/// Finds three nodes that move rigidly together, in the paper's order: `i`, then `j` rigid
/// with `i`, then `k` rigid with both.
fn seed_triple(ctx: &Context, nodes: &[u32], a: usize) -> Option<[u32; 3]> {
    seed_triple_with(ctx, nodes, a, |i, j| pair_rigid(ctx, i, j))
}

/// [`seed_triple`] with the pair test answered by `rigid` (the GPU backend looks it up).
pub fn seed_triple_with(ctx: &Context, nodes: &[u32], a: usize, rigid: impl Fn(u32, u32) -> bool) -> Option<[u32; 3]> {
    let i = nodes[a];
    let partners: Vec<u32> = nodes.iter().copied().filter(|&j| j != i && rigid(i, j)).collect();
    for (x, &j) in partners.iter().enumerate() {
        for &k in &partners[x + 1..] {
            if rigid(j, k) && !collinear(ctx, i, j, k) {
                return Some([i, j, k]);
            }
        }
    }
    None
}

/// Whether every node of `nodes` is within ε at frame `f` under `a`.
fn all_fit_frame(ctx: &Context, nodes: &[u32], a: &Affine, f: usize) -> bool {
    nodes.iter().all(|&n| node_fits_frame(ctx, n, a, f))
}

/// Three reference points whose triangle is too thin to pin a rotation.
fn collinear(ctx: &Context, i: u32, j: u32, k: u32) -> bool {
    let p = |n: u32| glam::Vec3::from_array(ctx.reference[n as usize]);
    let (a, b) = (p(j) - p(i), p(k) - p(i));
    a.cross(b).length() <= 1e-6 * a.length() * b.length()
}

/// Grows one body from the nodes of `nodes` (at least three), trying the first
/// `seed_attempts` of them as the seed, if any seed works.
pub fn grow_body(ctx: &Context, nodes: &[u32], seed_attempts: usize) -> Option<Body> {
    for a in 0..nodes.len().min(seed_attempts) {
        let Some(seed) = seed_triple(ctx, nodes, a) else { continue };
        let Some(motion) = fit_motion_while(ctx, &seed, |a, f| all_fit_frame(ctx, &seed, a, f)) else { continue };
        if !seed.iter().all(|&n| node_fits_frame(ctx, n, &Affine::IDENTITY, 0)) {
            continue;
        }
        let members: Vec<u32> = std::iter::once(seed[0])
            .chain(nodes.iter().copied().filter(|&n| n == seed[1] || n == seed[2] || (!seed.contains(&n) && node_fits(ctx, n, &motion.affine))))
            .collect();
        return Some(refit(ctx, Body { nodes: members, motion }, nodes));
    }
    None
}

/// Refits a grown body over all its nodes; keeps the refit when it holds at least as many of
/// `pool` as before (the members that still fit, plus any newcomers that now do).
pub fn refit(ctx: &Context, body: Body, pool: &[u32]) -> Body {
    if body.nodes.len() <= 3 {
        return body;
    }
    let motion = fit_motion(ctx, &body.nodes);
    let members: Vec<u32> = std::iter::once(body.nodes[0])
        .chain(pool.iter().copied().filter(|&n| n != body.nodes[0]))
        .filter(|&n| node_fits(ctx, n, &motion.affine))
        .collect();
    if members.len() >= body.nodes.len() && members.first() == body.nodes.first() {
        Body { nodes: members, motion }
    } else {
        body
    }
}
