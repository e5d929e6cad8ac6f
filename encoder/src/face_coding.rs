//! FACE (SPEC §7): triangles as runs of literal triangles and copies of earlier triangles
//! shifted by an index offset.
//!
//! - Copies: scenes of many copies of one mesh (a pile of identical bodies) and regular grids
//!   (cloth, the demo's sheet: each quad's triangles are the previous quad's plus one) both come
//!   down to a few copies, which deflate, with its 32 KB window, could not see. They are found
//!   LZ77-style: triangles are hashed `WINDOW` at a time by their shape (every index relative
//!   to the window's first), earlier windows of the same shape are chained, and the longest
//!   verified match of the last `CHAIN_DEPTH` wins, greedily.
//! - Literals: a code byte against the connectivity state of
//!   [`crb_decoder::face_connectivity`]: the recent edge the triangle crosses and where its
//!   third corner comes from. That works when consecutive triangles are neighbours, so unless
//!   the input's own order codes smaller, triangles go in a traversal order: fan by fan around
//!   the vertices in the order they are met, as meshoptimizer's vertex cache optimiser lays out
//!   index buffers. fem_bunny's 12,200 surface triangles, whose vertex indices are scattered,
//!   went from 55.8 KB to about 17 KB.
//!
//! The decoder produces each triangle turned to start at its smallest index (winding kept), so
//! the encoder codes them in that form, and what NODE's predictions read is [`CodedFaces`].

use std::collections::HashMap;

use crb_decoder::bytes::{put_svarint, put_uvarint};
use crb_decoder::container::pack_body;
use crb_decoder::face_connectivity::{canonical, FaceState, EDGE_HISTORY, EXPLICIT_CORNER, EXPLICIT_TRIANGLE, NEIGHBOUR_REFS, NEXT_CORNER};

/// Triangles hashed together to find a copy's source.
const WINDOW: usize = 4;
/// Earlier windows of the same shape tried per triangle.
const CHAIN_DEPTH: usize = 256;
/// Shortest copy taken: a copy costs three varints, a literal triangle about a byte deflated.
const MIN_COPY: usize = 8;

/// The triangles as the decoder will produce them, and the FACE body that holds them.
pub struct CodedFaces {
    /// In FACE order, each starting at its smallest index.
    pub triangles: Vec<[u32; 3]>,
    /// The FACE body (SPEC §7), before packing.
    pub body: Vec<u8>,
}

/// Codes `faces` (indices below `nodes`) in their own order or in traversal order, whichever
/// packs smaller together with the NODE section, whose predictions read the triangles in
/// order: `node_bytes` gives that section's packed size for an order.
pub fn code_faces(faces: &[[u32; 3]], nodes: usize, node_bytes: &dyn Fn(&[[u32; 3]]) -> usize) -> CodedFaces {
    let own: Vec<[u32; 3]> = faces.iter().map(|&t| canonical(t)).collect();
    let traversed = traversal_order(&own, nodes);
    [own, traversed]
        .into_iter()
        .map(|triangles| {
            let body = face_section(&triangles, nodes);
            (pack_body(&body, true).len() + node_bytes(&triangles), CodedFaces { triangles, body })
        })
        .min_by_key(|c| c.0)
        .expect("two candidates")
        .1
}

/// The FACE body of `faces`, which must be in canonical form (SPEC §7).
pub fn face_section(faces: &[[u32; 3]], nodes: usize) -> Vec<u8> {
    let mut out = FaceWriter { control: Vec::new(), indices: Vec::new(), state: FaceState::new(if faces.is_empty() { 0 } else { nodes }) };
    let mut finder = MatchFinder::new(faces);
    let (mut i, mut literal_start) = (0, 0);
    while i < faces.len() {
        finder.insert_before(i);
        match finder.longest_match(i) {
            Some(m) if m.len >= MIN_COPY => {
                let offset = i64::from(faces[i][0]) - i64::from(faces[m.source][0]);
                out.run(&faces[literal_start..i], Some(Copy { len: m.len, distance: i - m.source, offset }), &faces[i..i + m.len]);
                i += m.len;
                literal_start = i;
            }
            _ => i += 1,
        }
    }
    if literal_start < faces.len() {
        out.run(&faces[literal_start..], None, &[]);
    }
    let mut body = Vec::with_capacity(out.control.len() + out.indices.len() + 10);
    put_uvarint(&mut body, faces.len() as u64);
    put_uvarint(&mut body, out.control.len() as u64);
    body.extend_from_slice(&out.control);
    body.extend_from_slice(&out.indices);
    body
}

/// The two parts of the body, and the connectivity state the decoder will have.
struct FaceWriter {
    control: Vec<u8>,
    indices: Vec<u8>,
    state: FaceState,
}

/// A copy as a run ends with it: `len` triangles from `distance` back, each index plus
/// `offset`.
struct Copy {
    len: usize,
    distance: usize,
    offset: i64,
}

impl FaceWriter {
    /// One run: `literals`, then `copy`, if any, which produces `copied`.
    fn run(&mut self, literals: &[[u32; 3]], copy: Option<Copy>, copied: &[[u32; 3]]) {
        put_uvarint(&mut self.control, literals.len() as u64);
        for &t in literals {
            self.literal(t);
            self.state.push(t);
        }
        match copy {
            None => put_uvarint(&mut self.control, 0),
            Some(c) => {
                put_uvarint(&mut self.control, c.len as u64);
                put_uvarint(&mut self.control, c.distance as u64);
                put_svarint(&mut self.control, c.offset);
                for &t in copied {
                    self.state.push(t);
                }
            }
        }
    }

    /// Codes literal triangle `t` (canonical) against the state (SPEC §7.1): across the most
    /// recent edge that leaves its third corner cheapest, else as three explicit indices.
    fn literal(&mut self, t: [u32; 3]) {
        let mut best: Option<(u8, u32)> = None;
        for e in 0..EDGE_HISTORY {
            let Some((x, y)) = self.state.edge(e) else { break };
            // The triangle crosses (x, y) the other way: it is (y, x, w), turned.
            let Some(r) = (0..3).find(|&r| (t[r], t[(r + 1) % 3]) == (y, x)) else { continue };
            let w = t[(r + 2) % 3];
            let corner = if w == self.state.next {
                NEXT_CORNER
            } else {
                (0..NEIGHBOUR_REFS).find(|&k| self.state.candidate(x, y, k) == Some(w)).map_or(EXPLICIT_CORNER, |k| k as u8 + 1)
            };
            if best.is_none_or(|(code, _)| code & 15 == EXPLICIT_CORNER && corner != EXPLICIT_CORNER) {
                best = Some(((e as u8) << 4 | corner, w));
            }
            if corner != EXPLICIT_CORNER {
                break;
            }
        }
        match best {
            Some((code, w)) => {
                self.control.push(code);
                if code & 15 == EXPLICIT_CORNER {
                    self.explicit(w);
                }
            }
            None => {
                self.control.push(EXPLICIT_TRIANGLE);
                t.iter().for_each(|&v| self.explicit(v));
            }
        }
    }

    fn explicit(&mut self, v: u32) {
        put_svarint(&mut self.indices, i64::from(v) - self.state.last);
        self.state.last = i64::from(v);
    }
}

/// `faces` fan by fan: around each vertex in the order vertices are first met, its remaining
/// triangles, each across the most recent edge it can be (connected components one after
/// another, each from its first triangle in `faces`). Deterministic in the mesh's shape, so
/// instances of one mesh come out alike and still code as copies.
fn traversal_order(faces: &[[u32; 3]], nodes: usize) -> Vec<[u32; 3]> {
    // Triangles around each vertex (CSR).
    let mut start = vec![0u32; nodes + 1];
    for &v in faces.as_flattened() {
        start[v as usize + 1] += 1;
    }
    for v in 0..nodes {
        start[v + 1] += start[v];
    }
    let mut around = vec![0u32; start[nodes] as usize];
    let mut fill = start.clone();
    for (i, t) in faces.iter().enumerate() {
        for &v in t {
            around[fill[v as usize] as usize] = i as u32;
            fill[v as usize] += 1;
        }
    }
    let mut walk = Traversal {
        faces,
        left: (0..nodes).map(|v| start[v + 1] - start[v]).collect(),
        done: vec![false; faces.len()],
        met: vec![false; nodes],
        queue: std::collections::VecDeque::new(),
        recent: Vec::new(),
        out: Vec::with_capacity(faces.len()),
    };
    let mut first_open = 0;
    while walk.out.len() < faces.len() {
        while walk.queue.front().is_some_and(|&v| walk.left[v as usize] == 0) {
            walk.queue.pop_front();
        }
        let Some(&v) = walk.queue.front() else {
            while walk.done[first_open] {
                first_open += 1;
            }
            walk.emit(first_open);
            continue;
        };
        let done = &walk.done;
        let open = || around[start[v as usize] as usize..start[v as usize + 1] as usize].iter().map(|&i| i as usize).filter(|&i| !done[i]);
        let crossing = walk.recent.iter().rev().take(EDGE_HISTORY).find_map(|&(x, y)| open().find(|&i| (0..3).any(|r| (faces[i][r], faces[i][(r + 1) % 3]) == (y, x))));
        let next = crossing.or_else(|| open().next()).expect("a queued vertex has triangles left");
        walk.emit(next);
    }
    walk.out
}

/// The state of [`traversal_order`].
struct Traversal<'a> {
    faces: &'a [[u32; 3]],
    /// Triangles of each vertex not yet emitted.
    left: Vec<u32>,
    done: Vec<bool>,
    met: Vec<bool>,
    /// Vertices met, in that order, until their triangles are all emitted.
    queue: std::collections::VecDeque<u32>,
    /// Edges of the triangles emitted last, latest at the end.
    recent: Vec<(u32, u32)>,
    out: Vec<[u32; 3]>,
}

impl Traversal<'_> {
    fn emit(&mut self, i: usize) {
        self.done[i] = true;
        let [a, b, c] = self.faces[i];
        self.out.push(self.faces[i]);
        self.recent.extend([(a, b), (b, c), (c, a)]);
        if self.recent.len() > 4 * EDGE_HISTORY {
            self.recent.drain(..self.recent.len() - EDGE_HISTORY);
        }
        for v in [a, b, c] {
            self.left[v as usize] -= 1;
            if !self.met[v as usize] {
                self.met[v as usize] = true;
                self.queue.push_back(v);
            }
        }
    }
}

/// A copy's source: where it starts and how many triangles match.
struct Match {
    source: usize,
    len: usize,
}

/// Hash chains over the windows of the triangles seen so far.
struct MatchFinder<'a> {
    faces: &'a [[u32; 3]],
    /// The latest window start of each shape hash.
    head: HashMap<u64, usize>,
    /// For each window start, the one before it with the same shape hash.
    chain: Vec<Option<usize>>,
    /// Windows inserted so far: those starting before this.
    inserted: usize,
}

impl<'a> MatchFinder<'a> {
    fn new(faces: &'a [[u32; 3]]) -> Self {
        MatchFinder { faces, head: HashMap::new(), chain: vec![None; faces.len()], inserted: 0 }
    }

    /// The shape hash of the window at `p`, which must fit.
    fn shape(&self, p: usize) -> u64 {
        let base = i64::from(self.faces[p][0]);
        self.faces[p..p + WINDOW].as_flattened().iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &v| {
            (h ^ (i64::from(v) - base) as u64).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }

    /// Chains every window starting before `i`.
    fn insert_before(&mut self, i: usize) {
        while self.inserted < i && self.inserted + WINDOW <= self.faces.len() {
            let p = self.inserted;
            self.chain[p] = self.head.insert(self.shape(p), p);
            self.inserted += 1;
        }
        self.inserted = self.inserted.max(i);
    }

    /// The longest run of triangles from `i` that equals an earlier run plus one offset.
    fn longest_match(&self, i: usize) -> Option<Match> {
        if i + WINDOW > self.faces.len() {
            return None;
        }
        let mut candidate = self.head.get(&self.shape(i)).copied();
        let mut best: Option<Match> = None;
        for _ in 0..CHAIN_DEPTH {
            let Some(source) = candidate else { break };
            let len = self.match_len(source, i);
            if len > best.as_ref().map_or(0, |b| b.len) {
                best = Some(Match { source, len });
            }
            candidate = self.chain[source];
        }
        best
    }

    /// How many triangles from `i` are those from `source` plus the offset of their first
    /// index. The runs may overlap: the decoder copies one triangle at a time.
    fn match_len(&self, source: usize, i: usize) -> usize {
        let offset = i64::from(self.faces[i][0]) - i64::from(self.faces[source][0]);
        let shifted = |t: [u32; 3]| t.map(|v| i64::from(v) + offset);
        self.faces[i..].iter().zip(&self.faces[source..]).take_while(|(&t, &s)| t.map(i64::from) == shifted(s)).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crb_decoder::face_connectivity::same_triangles;
    use crb_decoder::limits::Budget;

    /// The triangles the decoder reads back from `faces`' coding, and the body's size.
    fn round_trip(faces: &[[u32; 3]], nodes: usize) -> (Vec<[u32; 3]>, usize) {
        let coded = code_faces(faces, nodes, &|_| 0);
        let mut tables = crb_decoder::Tables::default();
        crb_decoder::tables::parse_faces(&coded.body, nodes as u32, &mut Budget::new(&crb_decoder::Limits::default()), &mut tables).unwrap();
        let decoded = tables.faces.unwrap();
        assert_eq!(decoded, coded.triangles);
        (decoded, pack_body(&coded.body, true).len())
    }

    fn lcg(seed: u32) -> impl FnMut() -> u32 {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            state >> 8
        }
    }

    /// A closed triangulated surface: a UV sphere of `rings × segments` quads and two poles.
    fn sphere(rings: u32, segments: u32) -> (Vec<[u32; 3]>, usize) {
        let at = |r: u32, s: u32| 2 + r * segments + s % segments;
        let mut t = Vec::new();
        for s in 0..segments {
            t.push([0, at(0, s + 1), at(0, s)]);
            t.push([1, at(rings - 1, s), at(rings - 1, s + 1)]);
            for r in 0..rings - 1 {
                t.push([at(r, s), at(r, s + 1), at(r + 1, s)]);
                t.push([at(r, s + 1), at(r + 1, s + 1), at(r + 1, s)]);
            }
        }
        (t, (2 + rings * segments) as usize)
    }

    #[test]
    fn instances_of_one_mesh_cost_little_more_than_the_mesh() {
        let mut next = lcg(7);
        let mesh: Vec<[u32; 3]> = (0..200).map(|_| [next() % 100, next() % 100, next() % 100]).collect();
        let instances: Vec<[u32; 3]> = (0..50u32).flat_map(|k| mesh.iter().map(move |t| t.map(|v| v + 100 * k))).collect();
        let ((one_back, one), (all_back, all)) = (round_trip(&mesh, 100), round_trip(&instances, 5000));
        assert!(same_triangles(&one_back, &mesh) && same_triangles(&all_back, &instances));
        assert!(all < one + 50 * 8, "one mesh {one} bytes, 50 instances {all}");
    }

    #[test]
    fn a_regular_grid_is_a_few_copies() {
        let n = 100u32;
        let grid: Vec<[u32; 3]> = (0..n * (n - 1)).filter(|v| v % n != n - 1).flat_map(|v| [[v, v + 1, v + n], [v + 1, v + n + 1, v + n]]).collect();
        let (back, bytes) = round_trip(&grid, (n * n) as usize);
        assert!(same_triangles(&back, &grid));
        assert!(bytes < n as usize, "{} triangles in {bytes} bytes", grid.len());
    }

    /// A closed mesh whose vertex indices are scattered (as a tetrahedral mesher leaves a
    /// surface) and whose triangles are shuffled: each vertex is named about once, each
    /// triangle is about a byte.
    #[test]
    fn a_scattered_closed_mesh_costs_about_its_vertex_indices() {
        let (sphere, nodes) = sphere(60, 80);
        let mut next = lcg(3);
        let mut relabel: Vec<u32> = (0..nodes as u32).collect();
        for i in (1..nodes).rev() {
            relabel.swap(i, next() as usize % (i + 1));
        }
        let mut faces: Vec<[u32; 3]> = sphere.iter().map(|t| t.map(|v| relabel[v as usize])).collect();
        for i in (1..faces.len()).rev() {
            faces.swap(i, next() as usize % (i + 1));
        }
        let (back, bytes) = round_trip(&faces, nodes);
        assert!(same_triangles(&back, &faces));
        // An index below 4,802 takes 12.2 bits; three of them per triangle, as FACE 2.0 to 4.0
        // stored them, would be 4.6 bytes a triangle.
        let per_triangle = bytes as f64 / faces.len() as f64;
        assert!(per_triangle < 1.6, "{} triangles in {bytes} bytes: {per_triangle:.2} a triangle", faces.len());
    }
}
