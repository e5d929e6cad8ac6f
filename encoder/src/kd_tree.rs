//! Step 1 of SRB construction (paper Section 4.1.1): a KD-tree over the frame-0 positions,
//! split at the median of the longest axis until every leaf holds at most `k` nodes.

/// Default leaf size. Leaves must hold at least three nodes to seed a body; larger leaves
/// make larger SRBs (fewer to combine) but fail more often where the scene deforms. 24 sits
/// between the two on the shared datasets, and is what the benchmarks use.
pub const DEFAULT_LEAF_SIZE: usize = 24;

/// The leaves, each a list of node indices, in depth-first order (spatially coherent).
pub fn build_leaves(points: &[[f32; 3]], leaf_size: usize) -> Vec<Vec<u32>> {
    let mut ids: Vec<u32> = (0..points.len() as u32).collect();
    let mut leaves = Vec::with_capacity(points.len() / leaf_size.max(1) * 2 + 1);
    split(points, &mut ids, leaf_size.max(1), &mut leaves);
    leaves
}

fn split(points: &[[f32; 3]], ids: &mut [u32], leaf_size: usize, leaves: &mut Vec<Vec<u32>>) {
    if ids.len() <= leaf_size {
        if !ids.is_empty() {
            let mut leaf = ids.to_vec();
            leaf.sort_unstable();
            leaves.push(leaf);
        }
        return;
    }
    let (lo, hi) = crate::scene::bounding_box(ids.iter().map(|&i| points[i as usize]));
    let axis = (0..3).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap_or(0);
    let mid = ids.len() / 2;
    ids.select_nth_unstable_by(mid, |&a, &b| points[a as usize][axis].total_cmp(&points[b as usize][axis]));
    let (left, right) = ids.split_at_mut(mid);
    split(points, left, leaf_size, leaves);
    split(points, right, leaf_size, leaves);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaves_partition_the_nodes_and_respect_the_size_limit() {
        let points: Vec<[f32; 3]> = (0..1000).map(|i| [(i % 10) as f32, (i / 10 % 10) as f32, (i / 100) as f32]).collect();
        let leaves = build_leaves(&points, 16);
        let mut seen = vec![false; points.len()];
        for leaf in &leaves {
            assert!(!leaf.is_empty() && leaf.len() <= 16);
            for &i in leaf {
                assert!(!seen[i as usize]);
                seen[i as usize] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
    }
}
