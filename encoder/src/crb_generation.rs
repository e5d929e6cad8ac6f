//! CRB generation (paper Section 4.2, Algorithms 4–6). All rigid bodies start as one
//! composite rigid body moving with the transforms of its first RB. At every frame, each CRB
//! of several RBs is divided greedily: an RB joins the first new group whose first RB's
//! transform keeps all its nodes within ε at that frame, or starts a new group. A division
//! ends the CRB at the previous frame; its groups become children that start at this frame.

use crb_decoder::transform::Affine;
use rayon::prelude::*;

use crate::backend::{Backend, DivisionAsk};
use crate::context::Context;
use crate::error::EncodeError;
use crate::error_eval::node_fits_frame;
use crate::model::{Body, CrbNode, CrbTree};

/// Algorithm 5: the groups of `members` at frame `f`, each led by its first RB: an RB joins
/// the first group whose leader's transform at `f` keeps all its nodes within ε.
pub fn divide(ctx: &Context, rbs: &[Body], members: &[u32], f: usize) -> Vec<Vec<u32>> {
    let lead = |rb: u32| rbs[rb as usize].motion.transforms(&ctx.transform_grid).at(f);
    let mut groups: Vec<(Affine, Vec<u32>)> = vec![(lead(members[0]), vec![members[0]])];
    for &rb in &members[1..] {
        let nodes = &rbs[rb as usize].nodes;
        match groups.iter_mut().find(|(a, _)| nodes.iter().all(|&n| node_fits_frame(ctx, n, a, f))) {
            Some((_, g)) => g.push(rb),
            None => groups.push((lead(rb), vec![rb])),
        }
    }
    groups.into_iter().map(|(_, g)| g).collect()
}

/// A CRB before it has an id: its RBs, first frame, division frame and children.
struct Proto {
    members: Vec<u32>,
    ts: u32,
    div: Option<u32>,
    children: Vec<usize>,
}

/// Algorithm 4 over RBs `rbs`, which should be sorted largest first: the first RB of a group
/// lends it its transforms, and a large body's fit is the most trustworthy.
///
/// Algorithm 4 tests every live CRB at every frame; a CRB only divides at a frame where some
/// node of a non-leading RB leaves ε under the leading RB's transform, so each CRB asks the
/// backend for that frame ([`Backend::division_frames`]) and jumps there. The subtrees of
/// different CRBs never interact, so the tree grows one depth level per round, then is
/// numbered as the frame loop creates CRBs: those dividing at one frame in the order of the
/// live list, children in group order.
pub fn generate(ctx: &Context, backend: &dyn Backend, rbs: &[Body]) -> Result<CrbTree, EncodeError> {
    let mut tree = CrbTree::default();
    if rbs.is_empty() {
        return Ok(tree);
    }
    let mut protos = vec![Proto { members: (0..rbs.len() as u32).collect(), ts: 0, div: None, children: Vec::new() }];
    let mut round = vec![0usize];
    while !round.is_empty() {
        let asks: Vec<DivisionAsk> = round.iter().map(|&p| (&protos[p].members[..], protos[p].ts + 1)).collect();
        let found = backend.division_frames(ctx, rbs, &asks)?;
        let groups: Vec<Option<Vec<Vec<u32>>>> = round.par_iter().zip(&found).map(|(&p, d)| d.map(|f| divide(ctx, rbs, &protos[p].members, f as usize))).collect();
        let mut next = Vec::new();
        for ((&p, d), g) in round.iter().zip(found).zip(groups) {
            protos[p].div = d;
            let (Some(f), Some(g)) = (d, g) else { continue };
            debug_assert!(g.len() > 1, "a division frame divides");
            for members in g {
                protos.push(Proto { members, ts: f, div: None, children: Vec::new() });
                let id = protos.len() - 1;
                protos[p].children.push(id);
                next.push(id);
            }
        }
        round = next;
    }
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

/// Beyond the paper: estimated bits of one stored CRB transform (seven residuals after
/// deflate, measured on the shared datasets) and of one stored UN position.
const TRANSFORM_BITS: f64 = 64.0;
const UN_POSITION_BITS: f64 = 6.0;

/// RBs whose transforms cost more than storing their nodes: an RB that spends frames in a
/// CRB with too few nodes to pay for that CRB's transforms is cheaper dissolved into
/// unassigned nodes (UN compression 2 then lets them follow the tree as long as they can).
/// Returns the RBs to dissolve, judged on `tree`.
pub fn costly_rbs(rbs: &[Body], tree: &CrbTree, frames: usize) -> Vec<u32> {
    let crb_nodes: Vec<usize> = tree.crbs.iter().map(|c| c.rbs.iter().map(|&rb| rbs[rb as usize].nodes.len()).sum()).collect();
    // Per RB: the transform bits its share of small CRBs costs, and the first frame of them.
    let mut keep_cost = vec![0f64; rbs.len()];
    let mut first_small = vec![u32::MAX; rbs.len()];
    for (c, crb) in tree.crbs.iter().enumerate() {
        let life = f64::from(crb.te - crb.ts + 1);
        if (crb_nodes[c] as f64) * UN_POSITION_BITS >= TRANSFORM_BITS {
            continue;
        }
        for &rb in &crb.rbs {
            keep_cost[rb as usize] += life * TRANSFORM_BITS / crb.rbs.len() as f64;
            first_small[rb as usize] = first_small[rb as usize].min(crb.ts);
        }
    }
    (0..rbs.len() as u32)
        .filter(|&rb| {
            let r = rb as usize;
            first_small[r] != u32::MAX && (rbs[r].nodes.len() as f64) * UN_POSITION_BITS * (frames as f64 - f64::from(first_small[r])) < keep_cost[r]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use glam::{Quat, Vec3};

    use super::*;
    use crate::backend::CpuBackend;
    use crate::procedural::{box_points, rigid_scene, RigidPart};
    use crate::rigid_fit::fit_motion;

    /// Algorithm 4 as the paper writes it: every live CRB divided (Algorithm 5) at every frame.
    fn frame_by_frame(ctx: &Context, rbs: &[Body]) -> CrbTree {
        let mut tree = CrbTree::default();
        let last = ctx.frames as u32 - 1;
        tree.crbs.push(CrbNode { parent: None, ts: 0, te: last, rbs: (0..rbs.len() as u32).collect(), seed: 0 });
        tree.children.push(Vec::new());
        let mut live = vec![0u32];
        for f in 1..ctx.frames {
            let mut next = Vec::new();
            for &c in &live {
                let groups = divide(ctx, rbs, &tree.crbs[c as usize].rbs.clone(), f);
                if groups.len() == 1 {
                    next.push(c);
                    continue;
                }
                tree.crbs[c as usize].te = f as u32 - 1;
                for group in groups {
                    let id = tree.crbs.len() as u32;
                    tree.crbs.push(CrbNode { parent: Some(c), ts: f as u32, te: last, seed: group[0], rbs: group });
                    tree.children.push(Vec::new());
                    tree.children[c as usize].push(id);
                    next.push(id);
                }
            }
            live = next;
        }
        tree
    }

    /// Eight boxes that travel together and leave the group one after another (two at a
    /// time at some frames), some rejoining paths with each other: a tree several levels deep.
    #[test]
    fn division_frames_give_the_frame_by_frame_tree() {
        let frames = 60;
        let parts: Vec<RigidPart> = (0..8)
            .map(|k| {
                let leave = 5 + 6 * (k / 2) + k % 2 * 3;
                let offset = Vec3::new(k as f32 * 0.9, 0.0, 0.0);
                RigidPart {
                    points: box_points(Vec3::splat(0.2), 4),
                    pose: Box::new(move |f| {
                        let away = f.saturating_sub(leave) as f32 * 0.02 * (1.0 + (k % 3) as f32);
                        (Quat::from_rotation_y(0.01 * f as f32), offset + Vec3::new(0.0, away, 0.01 * f as f32))
                    }),
                }
            })
            .collect();
        let scene = rigid_scene(&parts, frames);
        let ctx = Context::new(&scene, 0.003, crb_decoder::Profile::Default).unwrap();
        let per_box = scene.nodes / 8;
        let rbs: Vec<Body> = (0..8u32)
            .map(|k| {
                let nodes: Vec<u32> = (k * per_box as u32..(k + 1) * per_box as u32).collect();
                Body { motion: fit_motion(&ctx, &nodes), nodes }
            })
            .collect();
        let expected = frame_by_frame(&ctx, &rbs);
        let tree = generate(&ctx, &CpuBackend, &rbs).unwrap();
        assert!(expected.crbs.len() >= 8, "the scene divides: {:?}", expected.crbs);
        assert_eq!(tree.crbs, expected.crbs);
        assert_eq!(tree.children, expected.children);
    }
}
