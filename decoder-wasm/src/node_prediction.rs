//! SPEC §5.1: the prediction of a node's reference grid coordinates from the nodes before it.
//! Across a mesh edge from the triangle on its other side (the parallelogram rule of mesh
//! codecs: in a smooth mesh of even triangles, `j + k - l` is near the fourth corner), else an
//! earlier neighbour, else the previous node. The encoder writes, and the decoder reads, each
//! node as its difference from this prediction.

/// Triangles of the shorter corner list searched for the triangle across an edge: a hostile
/// mesh of two hub nodes shared by every triangle would otherwise make the search quadratic.
pub const EDGE_SEARCH: usize = 16;

/// The triangles around each node, for predicting node after node.
pub struct NodePredictor<'a> {
    faces: &'a [[u32; 3]],
    /// `around[first[v]..first[v + 1]]`: the triangles with corner `v`, in FACE order, each
    /// once.
    first: Vec<u32>,
    around: Vec<u32>,
}

impl<'a> NodePredictor<'a> {
    /// Bytes [`NodePredictor::new`] allocates for `nodes` nodes and `faces` triangles.
    pub fn table_bytes(nodes: usize, faces: usize) -> u64 {
        4 * (nodes as u64 + 1 + 3 * faces as u64)
    }

    /// The tables for `faces`, whose indices must be below `nodes` (a decoder charges
    /// [`NodePredictor::table_bytes`] to its budget first).
    pub fn new(nodes: usize, faces: &'a [[u32; 3]]) -> Self {
        let corners = |t: &[u32; 3]| [Some(t[0]), (t[1] != t[0]).then_some(t[1]), (t[2] != t[0] && t[2] != t[1]).then_some(t[2])];
        let mut first = vec![0u32; nodes + 1];
        for t in faces {
            corners(t).into_iter().flatten().for_each(|v| first[v as usize + 1] += 1);
        }
        for v in 0..nodes {
            first[v + 1] += first[v];
        }
        let mut fill = first.clone();
        let mut around = vec![0u32; first[nodes] as usize];
        for (k, t) in faces.iter().enumerate() {
            for v in corners(t).into_iter().flatten() {
                around[fill[v as usize] as usize] = k as u32;
                fill[v as usize] += 1;
            }
        }
        NodePredictor { faces, first, around }
    }

    fn triangles_of(&self, v: u32) -> &[u32] {
        &self.around[self.first[v as usize] as usize..self.first[v as usize + 1] as usize]
    }

    /// The prediction of node `i` from `q`, the grid coordinates of nodes `0..i` (SPEC §5.1).
    pub fn predict(&self, i: usize, q: &[[i32; 3]]) -> [i64; 3] {
        let at = |v: u32| q[v as usize].map(i64::from);
        let node = i as u32;
        let mine = self.triangles_of(node);
        for &t in mine {
            let c = self.faces[t as usize];
            for corner in 0..3 {
                let (j, k) = (c[(corner + 1) % 3], c[(corner + 2) % 3]);
                if c[corner] == node && j < node && k < node && j != k {
                    if let Some(l) = self.across(j, k, node) {
                        let (j, k, l) = (at(j), at(k), at(l));
                        return std::array::from_fn(|a| j[a] + k[a] - l[a]);
                    }
                }
            }
        }
        if let Some(v) = mine.iter().find_map(|&t| self.faces[t as usize].into_iter().filter(|&v| v < node).max()) {
            return at(v);
        }
        if i == 0 {
            [0; 3]
        } else {
            at(node - 1)
        }
    }

    /// The third corner, below `node`, of the first triangle with the edge `j`–`k` among the
    /// first [`EDGE_SEARCH`] triangles of the corner with fewer (`j` on a tie).
    fn across(&self, j: u32, k: u32, node: u32) -> Option<u32> {
        let (tj, tk) = (self.triangles_of(j), self.triangles_of(k));
        let list = if tk.len() < tj.len() { tk } else { tj };
        list.iter().take(EDGE_SEARCH).find_map(|&t| {
            let c = self.faces[t as usize];
            (0..3).find_map(|d| {
                let (a, b, l) = (c[d], c[(d + 1) % 3], c[(d + 2) % 3]);
                ((a == j && b == k || a == k && b == j) && l < node).then_some(l)
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_rule_of_spec_5_1_in_turn() {
        // A quad of two triangles, and node 4 in no triangle.
        let faces = [[0, 1, 2], [1, 3, 2]];
        let p = NodePredictor::new(5, &faces);
        let q = [[0, 0, 0], [10, 0, 0], [0, 10, 0], [9, 11, 1]];
        assert_eq!(p.predict(0, &q[..0]), [0, 0, 0], "previous, first node");
        assert_eq!(p.predict(1, &q[..1]), [0, 0, 0], "neighbour 0");
        assert_eq!(p.predict(2, &q[..2]), [10, 0, 0], "neighbour 1: the edge 0-1 has no triangle across it yet");
        assert_eq!(p.predict(3, &q[..3]), [10, 10, 0], "parallelogram 1 + 2 - 0");
        assert_eq!(p.predict(4, &q[..4]), [9, 11, 1], "previous");
    }

    #[test]
    fn the_edge_search_stops_after_sixteen_triangles() {
        // Triangles (0, 1, x) for x = 19 down to 2: the edge 0-1 is across from x in the
        // (20 - x)th triangle of the hubs 0 and 1.
        let faces: Vec<[u32; 3]> = (2..20).rev().map(|x| [0, 1, x]).collect();
        let p = NodePredictor::new(20, &faces);
        let q: Vec<[i32; 3]> = (0..20).map(|v| [v, 2 * v, 0]).collect();
        assert_eq!(p.predict(4, &q[..4]), [1, 2, 0], "3 is across in the 17th triangle: not reached, so the neighbour 1");
        assert_eq!(p.predict(5, &q[..5]), [-3, -6, 0], "4 is across in the 16th: the parallelogram 0 + 1 - 4");
    }
}
