//! UN compression 1 (paper Section 4.1.2, step 3): unassigned nodes are first merged into
//! existing rigid bodies nearby; the rest go through RBD, with the search for seed partners
//! limited to a radius so it stays local instead of scanning the whole scene.

use rayon::prelude::*;

use crate::backend::{Backend, CpuBackend};
use crate::context::Context;
use crate::error::EncodeError;
use crate::model::Body;
use crate::rigid_fit::Transforms;
use crate::spatial_hash::SpatialHash;
use crate::srb_construction::grow_body;

/// Rigid bodies tried per unassigned node, nearest first.
const MAX_CANDIDATE_BODIES: usize = 8;
/// Most neighbours considered when seeding a body around an unassigned node.
const MAX_SEED_NEIGHBOURS: usize = 32;

/// Output of UN compression 1.
pub struct Un1Output {
    /// Rigid bodies, old ones grown and new ones appended.
    pub rbs: Vec<Body>,
    /// Nodes still unassigned.
    pub unassigned: Vec<u32>,
}

/// Runs UN compression 1 with search radius `radius` (scene units, frame 0); the joins' error
/// tests go through `backend`.
pub fn compress(ctx: &Context, backend: &dyn Backend, mut rbs: Vec<Body>, unassigned: Vec<u32>, radius: f32) -> Result<Un1Output, EncodeError> {
    let points = &ctx.reference;
    // Merging first, in a function of its own so that its lookups are dropped before RBD.
    let rest = merge_into_bodies(ctx, backend, &mut rbs, unassigned, radius)?;

    // RBD on what is left, each search limited to the neighbours within the radius. A node
    // whose own search fails may still join a body seeded from a later neighbour. Each search
    // depends on the ones before it (taken nodes), so the questions come one body at a
    // time: the CPU answers them, as batches of one would not pay for a device round trip.
    let hash = SpatialHash::new(points, rest.iter().copied(), radius / 2.0);
    let mut taken = vec![false; ctx.nodes];
    for &n in &rest {
        if taken[n as usize] {
            continue;
        }
        let mut pool: Vec<u32> = vec![n];
        pool.extend(hash.near(points, points[n as usize], 2 * MAX_SEED_NEIGHBOURS).into_iter().filter(|&m| m != n && !taken[m as usize]).take(MAX_SEED_NEIGHBOURS));
        if pool.len() < 3 {
            continue;
        }
        // RBD seeds from the node at hand only: its neighbours get their own turn.
        if let Some(body) = grow_body(ctx, &CpuBackend, &pool, 1)? {
            for &m in &body.nodes {
                taken[m as usize] = true;
            }
            rbs.push(body);
        }
    }
    let still = rest.into_iter().filter(|&n| !taken[n as usize]).collect();
    Ok(Un1Output { rbs, unassigned: still })
}

/// Merges each unassigned node into the first of the nearest bodies whose transforms keep it
/// within ε; returns the nodes that join none. Each test reads only a body's fixed
/// transforms, so all nodes are tested at once (by the backend) and merged afterwards.
/// Candidates: the first MAX_CANDIDATE_BODIES distinct bodies among the nearest body nodes.
fn merge_into_bodies(ctx: &Context, backend: &dyn Backend, rbs: &mut [Body], unassigned: Vec<u32>, radius: f32) -> Result<Vec<u32>, EncodeError> {
    let points = &ctx.reference;
    let mut node_rb = vec![u32::MAX; ctx.nodes];
    for (b, body) in rbs.iter().enumerate() {
        for &n in &body.nodes {
            node_rb[n as usize] = b as u32;
        }
    }
    let hash = SpatialHash::new(points, (0..ctx.nodes as u32).filter(|&n| node_rb[n as usize] != u32::MAX), radius / 2.0);
    let candidates: Vec<(u32, Vec<u32>)> = unassigned
        .par_iter()
        .map(|&n| {
            let mut tried: Vec<u32> = Vec::with_capacity(MAX_CANDIDATE_BODIES);
            for m in hash.near(points, points[n as usize], 64) {
                let b = node_rb[m as usize];
                if !tried.contains(&b) {
                    tried.push(b);
                    if tried.len() == MAX_CANDIDATE_BODIES {
                        break;
                    }
                }
            }
            (n, tried)
        })
        .collect();
    let motions: Vec<Transforms> = rbs.iter().map(|b| b.motion.transforms(&ctx.transform_grid)).collect();
    let joins = backend.first_fitting(ctx, &motions, &candidates)?;
    let mut rest = Vec::new();
    for (&n, join) in unassigned.iter().zip(joins) {
        match join {
            Some(b) => rbs[b as usize].nodes.push(n),
            None => rest.push(n),
        }
    }
    Ok(rest)
}
