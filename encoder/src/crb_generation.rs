//! CRB generation (paper Section 4.2, Algorithms 4–6). All rigid bodies start as one
//! composite rigid body moving with the transforms of its first RB. At every frame, each CRB
//! of several RBs is divided greedily: an RB joins the first new group whose first RB's
//! transform keeps all its nodes within ε at that frame, or starts a new group. A division
//! ends the CRB at the previous frame; its groups become children that start at this frame.

use rayon::prelude::*;

use crate::context::Context;
use crate::error_eval::node_fits_frame;
use crate::srb_construction::Body;

/// One composite rigid body.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CrbNode {
    /// The CRB it was divided from.
    pub parent: Option<u32>,
    /// First live frame.
    pub ts: u32,
    /// Last live frame.
    pub te: u32,
    /// Its RBs, the seed first.
    pub rbs: Vec<u32>,
    /// The RB whose transforms the CRB uses.
    pub seed: u32,
}

/// The CRB tree, in creation order (so ordered by start frame, parents before children).
#[derive(Clone, Debug, Default)]
pub struct CrbTree {
    /// All CRBs.
    pub crbs: Vec<CrbNode>,
    /// Children of each CRB.
    pub children: Vec<Vec<u32>>,
}

impl CrbTree {
    /// Number of CRBs live at each frame (the paper's Figure 14).
    pub fn live_per_frame(&self, frames: usize) -> Vec<u32> {
        let mut live = vec![0u32; frames];
        for c in &self.crbs {
            for f in c.ts..=c.te {
                live[f as usize] += 1;
            }
        }
        live
    }
}

/// Whether every node of `rb` is within ε at frame `f` under `seed`'s transform.
fn follows(ctx: &Context, rbs: &[Body], seed: u32, rb: u32, f: usize) -> bool {
    let a = &rbs[seed as usize].motion.affine[f];
    rbs[rb as usize].nodes.iter().all(|&n| node_fits_frame(ctx, n, a, f))
}

/// Algorithm 5: the groups of `members` at frame `f`, each led by its first RB.
pub fn divide(ctx: &Context, rbs: &[Body], members: &[u32], f: usize) -> Vec<Vec<u32>> {
    let mut groups: Vec<Vec<u32>> = vec![vec![members[0]]];
    for &rb in &members[1..] {
        match groups.iter_mut().find(|g| follows(ctx, rbs, g[0], rb, f)) {
            Some(g) => g.push(rb),
            None => groups.push(vec![rb]),
        }
    }
    groups
}

/// Algorithm 4 over RBs `rbs`, which should be sorted largest first: the first RB of a group
/// lends it its transforms, and a large body's fit is the most trustworthy.
pub fn generate(ctx: &Context, rbs: &[Body]) -> CrbTree {
    let mut tree = CrbTree::default();
    if rbs.is_empty() {
        return tree;
    }
    let last = ctx.frames as u32 - 1;
    tree.crbs.push(CrbNode { parent: None, ts: 0, te: last, rbs: (0..rbs.len() as u32).collect(), seed: 0 });
    tree.children.push(Vec::new());
    let mut live: Vec<u32> = vec![0];
    for f in 1..ctx.frames {
        // Divisions of different CRBs are independent.
        let divisions: Vec<Option<Vec<Vec<u32>>>> = live
            .par_iter()
            .map(|&c| {
                let members = &tree.crbs[c as usize].rbs;
                if members.len() == 1 {
                    return None;
                }
                let groups = divide(ctx, rbs, members, f);
                (groups.len() > 1).then_some(groups)
            })
            .collect();
        let mut next = Vec::with_capacity(live.len());
        for (&c, division) in live.iter().zip(divisions) {
            let Some(groups) = division else {
                next.push(c);
                continue;
            };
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
