//! Beyond the paper: where the reference (frame-0) positions of RB nodes sit on the node grid
//! (default profile).
//!
//! A node of an RB is decoded at every frame as its CRB's transform applied to its reference
//! position, and the rigid fit rarely uses all of ε: the rest is slack that the reference
//! position may spend. `NODE` stores each node's grid coordinates as a difference from their
//! prediction from the nodes before it (SPEC §5.1), so each RB node moves, within its slack, as
//! close to its prediction as it can: smaller differences, fewer bytes. UNs keep their positions
//! (their stored tracks and predictions were made from them).
//!
//! [`node_section`] codes the reference positions as `NODE` holds them: the size this stage
//! weighs, and the bytes `file_writer` writes.

use crb_decoder::bytes::put_svarint;
use crb_decoder::container::pack_body;
use crb_decoder::node_prediction::NodePredictor;
use crb_decoder::transform::PositionGrid;
use crb_decoder::Profile;
use rayon::prelude::*;

use crate::context::Context;
use crate::error_eval::dist2;
use crate::model::{Body, CrbTree};

/// The reference positions to write: `ctx.reference` with each RB node moved within its slack
/// towards its prediction through `faces`, or `None` where that does not make `NODE` smaller
/// (deflate finds the regular spacing of a grid-like node order better than shorter but
/// irregular steps). `eps` is the requested bound (the working bound less the float32 terms is
/// what a move may use).
pub fn place_references(ctx: &Context, rbs: &[Body], tree: &CrbTree, faces: &[[u32; 3]], eps: f64) -> Option<Vec<[f32; 3]>> {
    let grid = &ctx.node_grid;
    // Largest error of each RB node over all frames, as decoded (f32 transform arithmetic);
    // UNs have no slack.
    let mut worst = vec![f64::INFINITY; ctx.nodes];
    for rb in rbs {
        rb.nodes.iter().for_each(|&i| worst[i as usize] = 0.0);
    }
    let per_crb: Vec<Vec<(u32, f64)>> = tree
        .crbs
        .par_iter()
        .map(|crb| {
            let motion = rbs[crb.seed as usize].motion.transforms(&ctx.transform_grid).all();
            let mut out = Vec::new();
            for &b in &crb.rbs {
                for &i in &rbs[b as usize].nodes {
                    let p = ctx.reference[i as usize];
                    let traj = ctx.trajectory(i);
                    let e = (crb.ts..=crb.te).map(|f| dist2(motion[f as usize].apply(p), traj[f as usize])).fold(0f64, f64::max).sqrt();
                    out.push((i, e));
                }
            }
            out
        })
        .collect();
    for (i, e) in per_crb.into_iter().flatten() {
        worst[i as usize] = worst[i as usize].max(e);
    }
    // A move changes a decoded position by the move turned by the transform, plus a different
    // float32 rounding of the arithmetic: keep a relative and an absolute margin for those.
    let float32 = eps - ctx.eps;
    let predictor = NodePredictor::new(ctx.nodes, faces);
    let mut placed = ctx.reference.clone();
    let mut q: Vec<[i32; 3]> = Vec::with_capacity(ctx.nodes);
    for (i, p) in placed.iter_mut().enumerate() {
        let prediction = predictor.predict(i, &q);
        let q0 = grid.nearest(*p).expect("reference positions lie on the grid").map(i64::from);
        let slack = 0.999 * (ctx.eps - worst[i]) - 4.0 * float32;
        let reach = slack / grid.step;
        let q_i = if reach >= 1.0 {
            let mut d: [f64; 3] = std::array::from_fn(|a| ((prediction[a] - q0[a]) as f64).clamp(-reach, reach));
            let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm > reach {
                d = d.map(|v| v * reach / norm);
            }
            // Truncation towards zero only shortens the move.
            std::array::from_fn(|a| q0[a] + d[a].trunc() as i64)
        } else {
            q0
        };
        let q_i = q_i.map(|v| v as i32);
        *p = grid.position(q_i);
        q.push(q_i);
    }
    let size = |reference: &[[f32; 3]]| pack_body(&node_section(Profile::Default, grid, reference, faces), true).len();
    (size(&placed) < size(&ctx.reference)).then_some(placed)
}

/// NODE (SPEC §5): raw floats (paper) or grid coordinates as differences from their
/// prediction through `faces` (SPEC §5.1).
pub fn node_section(profile: Profile, grid: &PositionGrid, reference: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<u8> {
    let mut raw = Vec::new();
    match profile {
        Profile::Paper => reference.iter().flatten().for_each(|v| raw.extend_from_slice(&v.to_le_bytes())),
        Profile::Default => {
            let q: Vec<[i32; 3]> = reference.iter().map(|p| grid.nearest(*p).expect("reference positions lie on the grid")).collect();
            let predictor = NodePredictor::new(q.len(), faces);
            for (i, g) in q.iter().enumerate() {
                let prediction = predictor.predict(i, &q[..i]);
                (0..3).for_each(|a| put_svarint(&mut raw, i64::from(g[a]) - prediction[a]));
            }
        }
    }
    raw
}
