//! UN compression 2 (paper Section 4.2): each unassigned node descends the CRB tree from the
//! root as far as it stays within ε under the CRBs' transforms; from the first frame where it
//! does not, its positions are stored.

use rayon::prelude::*;

use crate::context::Context;
use crate::crb_generation::CrbTree;
use crate::error_eval::first_miss;
use crate::srb_construction::Body;

/// Where an unassigned node follows the tree and where its stored positions begin.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnPlan {
    /// Node index.
    pub node: u32,
    /// CRBs followed, root first.
    pub path: Vec<u32>,
    /// Frames `0..rigid_end` follow the path; positions are stored from `rigid_end` on.
    pub rigid_end: u32,
}

/// Plans every unassigned node, in parallel (each descent only reads the tree).
pub fn compress(ctx: &Context, rbs: &[Body], tree: &CrbTree, unassigned: &[u32]) -> Vec<UnPlan> {
    unassigned.par_iter().map(|&n| descend(ctx, rbs, tree, n)).collect()
}

/// How far node `n` follows CRB `c`: the first frame it misses, or one past `te`.
fn reach(ctx: &Context, rbs: &[Body], tree: &CrbTree, c: u32, n: u32) -> u32 {
    let crb = &tree.crbs[c as usize];
    let motion = &rbs[crb.seed as usize].motion.affine[crb.ts as usize..=crb.te as usize];
    first_miss(ctx, n, motion, crb.ts as usize).map_or(crb.te + 1, |f| f as u32)
}

fn descend(ctx: &Context, rbs: &[Body], tree: &CrbTree, n: u32) -> UnPlan {
    let mut plan = UnPlan { node: n, path: Vec::new(), rigid_end: 0 };
    if tree.crbs.is_empty() {
        return plan;
    }
    let mut c = 0u32;
    let mut end = reach(ctx, rbs, tree, c, n);
    loop {
        let crb = &tree.crbs[c as usize];
        if end == crb.ts {
            return plan;
        }
        plan.path.push(c);
        plan.rigid_end = end;
        if end <= crb.te {
            return plan;
        }
        // Follow the child the node stays with longest.
        let best = tree.children[c as usize].iter().map(|&k| (reach(ctx, rbs, tree, k, n), k)).max_by_key(|&(r, k)| (r, std::cmp::Reverse(k)));
        match best {
            Some((r, k)) if r > tree.crbs[k as usize].ts => (c, end) = (k, r),
            _ => return plan,
        }
    }
}
