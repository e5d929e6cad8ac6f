//! What `FACE`'s literal triangles are coded against (SPEC §7.1): the edges of the triangles
//! produced last, the first few neighbours of each vertex, the next index never used and the
//! last explicit one. Most triangles of a mesh in traversal order cross a recent edge, and
//! their third corner is a new vertex or one already next to that edge's ends, so a triangle
//! usually costs one byte, and each vertex its index once. The encoder keeps the same state.

/// Recent edges a triangle can name (`e` in a code byte; 15 marks an explicit triangle).
pub const EDGE_HISTORY: usize = 15;
/// Neighbours kept per vertex; later ones are not recorded.
pub const NEIGHBOURS_KEPT: usize = 8;
/// Candidates a code byte can name (`k` 1 ..= 14).
pub const NEIGHBOUR_REFS: usize = 14;
/// The code byte of a triangle of three explicit indices.
pub const EXPLICIT_TRIANGLE: u8 = 0xFF;
/// The third-corner code of an explicit index.
pub const EXPLICIT_CORNER: u8 = 15;
/// The third-corner code of the next new index.
pub const NEXT_CORNER: u8 = 0;

/// The connectivity state of SPEC §7.1.
#[derive(Clone, Debug)]
pub struct FaceState {
    /// Recent directed edges, a ring: entry `e` (most recent first) is `edges[(head - 1 - e) % 15]`.
    edges: [(u32, u32); EDGE_HISTORY],
    edge_count: usize,
    head: usize,
    /// The first [`NEIGHBOURS_KEPT`] neighbours of each vertex, in the order they were met.
    neighbours: Vec<[u32; NEIGHBOURS_KEPT]>,
    neighbour_count: Vec<u8>,
    /// One more than the largest index produced (0 before any).
    pub next: u32,
    /// The last explicit index (0 before any).
    pub last: i64,
}

impl FaceState {
    /// The state before the first triangle, for vertices `0..nodes`.
    pub fn new(nodes: usize) -> FaceState {
        FaceState {
            edges: [(0, 0); EDGE_HISTORY],
            edge_count: 0,
            head: 0,
            neighbours: vec![[0; NEIGHBOURS_KEPT]; nodes],
            neighbour_count: vec![0; nodes],
            next: 0,
            last: 0,
        }
    }

    /// Bytes [`FaceState::new`] allocates for `nodes` vertices, to charge to a budget first.
    pub fn table_bytes(nodes: u64) -> u64 {
        nodes * (4 * NEIGHBOURS_KEPT as u64 + 1)
    }

    /// Recent edge `e` (0 = the last pushed), if there are that many.
    #[inline]
    pub fn edge(&self, e: usize) -> Option<(u32, u32)> {
        (e < self.edge_count).then(|| self.edges[(self.head + EDGE_HISTORY - 1 - e) % EDGE_HISTORY])
    }

    /// Third-corner candidate `k` (0-based) of a triangle across edge `(u, v)`: the kept
    /// neighbours of `u` other than `v`, then those of `v` other than `u`.
    pub fn candidate(&self, u: u32, v: u32, k: usize) -> Option<u32> {
        let mut k = k;
        for (x, other) in [(u, v), (v, u)] {
            for &w in &self.neighbours[x as usize][..usize::from(self.neighbour_count[x as usize])] {
                if w != other {
                    if k == 0 {
                        return Some(w);
                    }
                    k -= 1;
                }
            }
        }
        None
    }

    /// Records a produced triangle (every index below the node count): its edges `(a, b)`,
    /// `(b, c)`, `(c, a)` pushed in that order, its corners as each other's neighbours.
    pub fn push(&mut self, [a, b, c]: [u32; 3]) {
        for (x, y) in [(a, b), (b, c), (c, a)] {
            self.edges[self.head] = (x, y);
            self.head = (self.head + 1) % EDGE_HISTORY;
            self.edge_count = (self.edge_count + 1).min(EDGE_HISTORY);
            self.meet(x, y);
            self.meet(y, x);
        }
        self.next = self.next.max(a.max(b).max(c) + 1);
    }

    /// Records `y` as a neighbour of `x`, unless it is one or `x` has all it keeps.
    fn meet(&mut self, x: u32, y: u32) {
        let n = usize::from(self.neighbour_count[x as usize]);
        let list = &mut self.neighbours[x as usize];
        if n < NEIGHBOURS_KEPT && x != y && !list[..n].contains(&y) {
            list[n] = y;
            self.neighbour_count[x as usize] += 1;
        }
    }
}

/// `t` turned so that its smallest index comes first, its cyclic order (winding) kept: the
/// form in which `FACE` produces every triangle.
#[inline]
pub fn canonical([a, b, c]: [u32; 3]) -> [u32; 3] {
    if a <= b && a <= c {
        [a, b, c]
    } else if b <= c {
        [b, c, a]
    } else {
        [c, a, b]
    }
}

/// Whether `a` and `b` hold the same triangles with the same winding, in any order and each from
/// any corner: how the triangles a file gives back compare with those it was written from.
pub fn same_triangles(a: &[[u32; 3]], b: &[[u32; 3]]) -> bool {
    let sorted = |t: &[[u32; 3]]| {
        let mut t: Vec<[u32; 3]> = t.iter().map(|&t| canonical(t)).collect();
        t.sort_unstable();
        t
    };
    a.len() == b.len() && sorted(a) == sorted(b)
}
