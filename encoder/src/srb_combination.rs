//! SRB combination (paper Section 4.1.2, Algorithms 1–3): SRBs are mapped to the cells of a
//! uniform grid by the frame-0 position of their representative node; SRBs that share a cell
//! are merged into the first one there or dropped to the unassigned nodes; then a disjoint
//! union over each cell's +x, +y and +z neighbours merges the smaller-ranked root into the
//! larger wherever every node of the smaller stays within ε under the larger's transforms.

use std::collections::HashMap;

use crate::backend::Backend;
use crate::context::Context;
use crate::error::EncodeError;
use crate::scene::bounding_box;
use crate::error_eval::motion_keeps;
use crate::model::Body;

/// Default grid resolution per axis (the paper's 64³).
pub const DEFAULT_GRID: usize = 64;

/// Algorithm 1: whether every node of `other` fits `body`'s transforms.
pub fn can_merge(ctx: &Context, body: &Body, other: &Body) -> bool {
    motion_keeps(ctx, &body.motion, other.nodes.iter().copied())
}

/// Algorithm 1 answers fetched ahead in one batch, for a backend that prefers batches (the
/// GPU): `(motion body, node body) → holds`, both indices into the bodies as they were when
/// the batch was made. A root's nodes are the union of its original bodies' nodes, so
/// `can_merge(big, small)` is the AND of `(big, s)` over the originals `s` of `small`; pairs
/// not fetched are tested on the CPU. The answers are the CPU's, so the merges are too.
struct Prefetched {
    holds: HashMap<(usize, usize), bool>,
    /// Node lists of the original bodies.
    nodes: Vec<Vec<u32>>,
    /// Original bodies merged into each root.
    members: Vec<Vec<usize>>,
}

impl Prefetched {
    /// The answers for both directions of every pair, for a backend that prefers batches.
    fn new(ctx: &Context, backend: &dyn Backend, bodies: &[Body], pairs: &[(u32, u32)]) -> Result<Option<Prefetched>, EncodeError> {
        if !backend.prefers_batches() {
            return Ok(None);
        }
        let tests = pairs.iter().flat_map(|&(a, b)| [(a as usize, b as usize), (b as usize, a as usize)]);
        let live: Vec<&Body> = bodies.iter().collect();
        // Only the direction the union will most likely ask: the larger body's motion against
        // the smaller's nodes (ranks only grow, so a smaller original rarely leads). Testing
        // a small body's motion against every node of a large one would mostly be wasted.
        // Bodies of more than PREFETCH_MAX_NODES are left to the CPU, when asked: many such
        // pairs are never asked (their roots meet through other pairs first), and a failing
        // test stops at its first nodes there.
        const PREFETCH_MAX_NODES: usize = 64;
        let size = |k: usize| live[k].nodes.len();
        let mut tests: Vec<(usize, usize)> = tests.filter(|&(m, n)| size(m) >= size(n) && size(n) <= PREFETCH_MAX_NODES).collect();
        tests.sort_unstable();
        tests.dedup();
        let asks: Vec<(u32, u32)> = tests.iter().map(|&(m, n)| (m as u32, n as u32)).collect();
        let answers = backend.bodies_hold(ctx, &live, &asks)?;
        Ok(Some(Prefetched {
            holds: tests.into_iter().zip(answers).collect(),
            nodes: live.iter().map(|b| b.nodes.clone()).collect(),
            members: (0..bodies.len()).map(|k| vec![k]).collect(),
        }))
    }

    fn can_merge(&self, ctx: &Context, big: &Body, big_index: usize, small_index: usize) -> bool {
        self.members[small_index].iter().all(|&s| match self.holds.get(&(big_index, s)) {
            Some(&h) => h,
            None => motion_keeps(ctx, &big.motion, self.nodes[s].iter().copied()),
        })
    }

    fn merged(&mut self, big: usize, small: usize) {
        let moved = std::mem::take(&mut self.members[small]);
        self.members[big].extend(moved);
    }
}

/// Output of SRB combination.
pub struct Combination {
    /// The rigid bodies.
    pub rbs: Vec<Body>,
    /// Nodes of SRBs that lost their cell to another SRB they could not join.
    pub unassigned: Vec<u32>,
}

/// The `grid`³ cells over the frame-0 bounding box.
struct Grid {
    lo: [f32; 3],
    hi: [f32; 3],
    n: usize,
}

impl Grid {
    fn new(ctx: &Context, n: usize) -> Grid {
        let (lo, hi) = bounding_box(ctx.reference.iter().copied());
        Grid { lo, hi, n: n.max(1) }
    }

    /// The cell holding `p`, as one index.
    fn cell_of(&self, p: [f32; 3]) -> usize {
        let c = [0, 1, 2].map(|a| {
            let span = (self.hi[a] - self.lo[a]).max(f32::MIN_POSITIVE);
            (((p[a] - self.lo[a]) / span * self.n as f32) as usize).min(self.n - 1)
        });
        (c[0] * self.n + c[1]) * self.n + c[2]
    }

    /// The +x, +y and +z neighbours of `cell` inside the grid.
    fn forward_neighbours(&self, cell: usize) -> impl Iterator<Item = usize> {
        let n = self.n;
        let (x, y, z) = (cell / (n * n), cell / n % n, cell % n);
        [(x + 1 < n).then(|| cell + n * n), (y + 1 < n).then(|| cell + n), (z + 1 < n).then(|| cell + 1)].into_iter().flatten()
    }
}

/// Runs Algorithms 1–3 on `srbs` with a `grid`³ grid over the frame-0 bounding box; a
/// backend that prefers batches answers the Algorithm 1 tests ahead, in two batches.
pub fn combine(ctx: &Context, backend: &dyn Backend, srbs: Vec<Body>, grid: usize) -> Result<Combination, EncodeError> {
    let grid = Grid::new(ctx, grid);
    let Claimed { cell_body, bodies, unassigned } = claim_cells(ctx, backend, &grid, srbs)?;
    // Algorithms 2 and 3: cells in index order, each with its forward neighbours.
    let mut cells: Vec<(usize, usize)> = cell_body.iter().map(|(&c, &b)| (c, b)).collect();
    cells.sort_unstable();
    let pairs: Vec<(u32, u32)> = cells.iter().flat_map(|&(cell, b)| grid.forward_neighbours(cell).filter_map(|n| cell_body.get(&n)).map(move |&nb| (b as u32, nb as u32))).collect();
    let rbs = union(ctx, backend, bodies, &pairs)?;
    Ok(Combination { rbs, unassigned })
}

/// The cells after step 1.
struct Claimed {
    /// The body holding each occupied cell.
    cell_body: HashMap<usize, usize>,
    bodies: Vec<Body>,
    /// Nodes of SRBs that could not join their cell's body.
    unassigned: Vec<u32>,
}

/// Step 1: one SRB per cell (by its representative node); the others of the cell are merged
/// into it (Algorithm 1) or dropped to the unassigned nodes. Which SRB holds a cell does not
/// depend on the tests, so a backend that prefers batches gets them all at once.
fn claim_cells(ctx: &Context, backend: &dyn Backend, grid: &Grid, srbs: Vec<Body>) -> Result<Claimed, EncodeError> {
    let cells_of: Vec<usize> = srbs.iter().map(|srb| grid.cell_of(ctx.reference[srb.nodes[0] as usize])).collect();
    let mut ahead = if backend.prefers_batches() {
        let mut holder: HashMap<usize, usize> = HashMap::new();
        let tests: Vec<(u32, u32)> = cells_of
            .iter()
            .enumerate()
            .filter_map(|(k, &c)| {
                let first = *holder.entry(c).or_insert(k);
                (first != k).then_some((first as u32, k as u32))
            })
            .collect();
        Some(backend.bodies_hold(ctx, &srbs.iter().collect::<Vec<_>>(), &tests)?.into_iter())
    } else {
        None
    };
    let mut cell_body: HashMap<usize, usize> = HashMap::new();
    let mut bodies: Vec<Body> = Vec::with_capacity(srbs.len());
    let mut unassigned = Vec::new();
    for (srb, cell) in srbs.into_iter().zip(cells_of) {
        let Some(&b) = cell_body.get(&cell) else {
            cell_body.insert(cell, bodies.len());
            bodies.push(srb);
            continue;
        };
        let holds = match &mut ahead {
            Some(answers) => answers.next().expect("one answer per test"),
            None => can_merge(ctx, &bodies[b], &srb),
        };
        if holds {
            bodies[b].nodes.extend_from_slice(&srb.nodes);
        } else {
            unassigned.extend_from_slice(&srb.nodes);
        }
    }
    Ok(Claimed { cell_body, bodies, unassigned })
}

/// Disjoint union over `pairs` of body indices, in order (Algorithm 3): wherever two
/// different roots meet, the smaller (fewer nodes; rank) joins the larger if Algorithm 1
/// allows. Returns the roots.
fn union(ctx: &Context, backend: &dyn Backend, bodies: Vec<Body>, pairs: &[(u32, u32)]) -> Result<Vec<Body>, EncodeError> {
    let mut pre = Prefetched::new(ctx, backend, &bodies, pairs)?;
    let mut bodies: Vec<Option<Body>> = bodies.into_iter().map(Some).collect();
    let mut parent: Vec<usize> = (0..bodies.len()).collect();
    fn find(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for &(a, b) in pairs {
        let (ra, rb) = (find(&mut parent, a as usize), find(&mut parent, b as usize));
        if ra == rb {
            continue;
        }
        let size = |r: usize| bodies[r].as_ref().map_or(0, |b| b.nodes.len());
        let (big, small) = if size(ra) >= size(rb) { (ra, rb) } else { (rb, ra) };
        let big_body = bodies[big].as_ref().expect("roots are live");
        let ok = match &pre {
            Some(p) => p.can_merge(ctx, big_body, big, small),
            None => can_merge(ctx, big_body, bodies[small].as_ref().expect("roots are live")),
        };
        if ok {
            if let Some(p) = &mut pre {
                p.merged(big, small);
            }
            let moved = bodies[small].take().expect("roots are live").nodes;
            bodies[big].as_mut().expect("roots are live").nodes.extend(moved);
            parent[small] = big;
        }
    }
    Ok(bodies.into_iter().flatten().collect())
}

/// Beyond the paper: a second disjoint union whose neighbourhoods come from the bodies' nodes
/// rather than from one representative node each. Bodies are bucketed by all their frame-0
/// positions into cells of side `cell`; bodies meeting in a cell or in a forward neighbour are
/// merged, smaller into larger, when Algorithm 1 allows. On surface meshes the 64³ grid leaves
/// most representative nodes without an occupied neighbour cell, so one rigid object would
/// otherwise stay split into many RBs.
pub fn union_neighbours(ctx: &Context, backend: &dyn Backend, bodies: Vec<Body>, cell: f32) -> Result<Vec<Body>, EncodeError> {
    use std::collections::BTreeSet;
    let cell = cell.max(f32::MIN_POSITIVE);
    // The bodies of each cell, ascending (bodies are visited in order).
    let mut cells: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
    for (b, body) in bodies.iter().enumerate() {
        for &n in &body.nodes {
            let key = ctx.reference[n as usize].map(|v| (v / cell).floor() as i32);
            let here = cells.entry(key).or_default();
            if here.last() != Some(&(b as u32)) {
                here.push(b as u32);
            }
        }
    }
    let mut pairs: BTreeSet<(u32, u32)> = BTreeSet::new();
    for (key, here) in &cells {
        for dx in 0..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if (dx, dy, dz) < (0, 0, 0) {
                        continue;
                    }
                    let Some(there) = cells.get(&[key[0] + dx, key[1] + dy, key[2] + dz]) else { continue };
                    for &a in here {
                        for &b in there {
                            if a != b {
                                pairs.insert((a.min(b), a.max(b)));
                            }
                        }
                    }
                }
            }
        }
    }
    drop(cells);
    let pairs: Vec<(u32, u32)> = pairs.into_iter().collect();
    union(ctx, backend, bodies, &pairs)
}
