//! UN compression 2 (paper Section 4.2): each unassigned node descends the CRB tree from the
//! root as far as it stays within ε under the CRBs' transforms; from the first frame where it
//! does not, its positions are stored.

use crate::backend::{Backend, Query};
use crate::context::Context;
use crate::error::EncodeError;
use crate::rigid_fit::Transforms;
use crate::model::{Body, CrbTree, UnPlan};

/// Most first-miss questions asked in one batch. A node asks one per child of its CRB, and a
/// CRB that divides early in a large scene can have thousands of children: one batch for
/// every node would hold nodes × children questions and answers at once (gigabytes).
const MAX_BATCH_QUESTIONS: usize = 1 << 20;

/// `items` in consecutive runs of at most [`MAX_BATCH_QUESTIONS`] questions (one item alone
/// may ask more), `questions(item)` being how many an item asks.
fn question_batches<T>(items: &[T], questions: impl Fn(&T) -> usize) -> Vec<&[T]> {
    let mut batches = Vec::new();
    let (mut start, mut asked) = (0, 0);
    for (i, item) in items.iter().enumerate() {
        let q = questions(item);
        if i > start && asked + q > MAX_BATCH_QUESTIONS {
            batches.push(&items[start..i]);
            (start, asked) = (i, 0);
        }
        asked += q;
    }
    if start < items.len() {
        batches.push(&items[start..]);
    }
    batches
}

/// Plans every unassigned node: all nodes descend together, one tree level per round, each
/// round asks the first-miss questions (one per node and child CRB) in bounded batches.
pub fn compress(ctx: &Context, backend: &dyn Backend, rbs: &[Body], tree: &CrbTree, unassigned: &[u32]) -> Result<Vec<UnPlan>, EncodeError> {
    let mut plans: Vec<UnPlan> = unassigned.iter().map(|&n| UnPlan { node: n, path: Vec::new(), rigid_end: 0 }).collect();
    if tree.crbs.is_empty() {
        return Ok(plans);
    }
    let motions: Vec<Transforms> = rbs.iter().map(|b| b.motion.transforms(&ctx.transform_grid)).collect();
    // How far node `n` follows CRB `c`: the first frame it misses, or one past `te`.
    let query = |c: u32, n: u32| {
        let crb = &tree.crbs[c as usize];
        Query { node: n, motion: crb.seed, f0: crb.ts, f1: crb.te + 1 }
    };
    let reach = |c: u32, miss: Option<u32>| miss.unwrap_or(tree.crbs[c as usize].te + 1);
    // (plan, CRB the node follows, how far)
    let roots = backend.first_misses(ctx, &motions, &unassigned.iter().map(|&n| query(0, n)).collect::<Vec<_>>())?;
    let mut active: Vec<(usize, u32, u32)> = roots.into_iter().enumerate().map(|(k, m)| (k, 0, reach(0, m))).collect();
    while !active.is_empty() {
        let mut descending = Vec::new();
        for &(k, c, end) in &active {
            let crb = &tree.crbs[c as usize];
            if end == crb.ts {
                continue;
            }
            plans[k].path.push(c);
            plans[k].rigid_end = end;
            if end > crb.te && !tree.children[c as usize].is_empty() {
                descending.push((k, c));
            }
        }
        active.clear();
        for batch in question_batches(&descending, |&(_, c)| tree.children[c as usize].len()) {
            let queries: Vec<Query> = batch.iter().flat_map(|&(k, c)| tree.children[c as usize].iter().map(move |&child| (child, k))).map(|(child, k)| query(child, plans[k].node)).collect();
            let mut misses = backend.first_misses(ctx, &motions, &queries)?.into_iter();
            for &(k, c) in batch {
                // Follow the child the node stays with longest.
                let best = tree.children[c as usize].iter().map(|&child| (reach(child, misses.next().expect("one answer per child")), child)).max_by_key(|&(r, child)| (r, std::cmp::Reverse(child)));
                if let Some((r, child)) = best {
                    if r > tree.crbs[child as usize].ts {
                        active.push((k, child, r));
                    }
                }
            }
        }
    }
    Ok(plans)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn question_batches_stay_under_the_bound_and_keep_every_item_in_order() {
        let big = MAX_BATCH_QUESTIONS;
        let items = [big / 2, big / 2, 1, big + 5, 3, big - 3, 3];
        let batches = question_batches(&items, |&q| q);
        let lens: Vec<usize> = batches.iter().map(|b| b.len()).collect();
        // The first two fill a batch exactly; an item over the bound goes alone.
        assert_eq!(lens, [2, 1, 1, 2, 1]);
        assert_eq!(batches.concat(), items);
        assert!(question_batches(&[] as &[usize], |&q| q).is_empty());
    }
}
