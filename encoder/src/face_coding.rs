//! FACE (SPEC §7): triangles as runs of literal triangles (each index a delta from the index
//! before) and copies of earlier triangles shifted by an index offset. Scenes of many copies of
//! one mesh (a pile of identical bodies) and regular grids (cloth, the demo's sheet: each quad's
//! triangles are the previous quad's plus one) both come down to a few copies, which deflate,
//! with its 32 KB window, could not see.
//!
//! Copies are found LZ77-style: triangles are hashed `WINDOW` at a time by their shape (every
//! index relative to the window's first), earlier windows of the same shape are chained, and
//! the longest verified match of the last `CHAIN_DEPTH` wins, greedily.

use std::collections::HashMap;

use crb_decoder::bytes::{put_svarint, put_uvarint};

/// Triangles hashed together to find a copy's source.
const WINDOW: usize = 4;
/// Earlier windows of the same shape tried per triangle.
const CHAIN_DEPTH: usize = 256;
/// Shortest copy taken: a copy costs three varints, a literal triangle under a byte deflated.
const MIN_COPY: usize = 8;

/// The FACE body: the count, then the runs (SPEC §7).
pub fn face_section(faces: &[[u32; 3]]) -> Vec<u8> {
    let mut out = FaceWriter { raw: Vec::new(), prev: 0 };
    put_uvarint(&mut out.raw, faces.len() as u64);
    let mut finder = MatchFinder::new(faces);
    let (mut i, mut literal_start) = (0, 0);
    while i < faces.len() {
        finder.insert_before(i);
        match finder.longest_match(i) {
            Some(m) if m.len >= MIN_COPY => {
                let offset = i64::from(faces[i][0]) - i64::from(faces[m.source][0]);
                let copy = Copy { len: m.len, distance: i - m.source, offset, last: faces[i + m.len - 1][2] };
                out.run(&faces[literal_start..i], Some(copy));
                i += m.len;
                literal_start = i;
            }
            _ => i += 1,
        }
    }
    if literal_start < faces.len() {
        out.run(&faces[literal_start..], None);
    }
    out.raw
}

/// Appends runs, carrying the previous index across them as the decoder does.
struct FaceWriter {
    raw: Vec<u8>,
    prev: i64,
}

/// A copy as a run ends with it: `len` triangles from `distance` back, each index plus
/// `offset`; `last` is the last index it produces.
struct Copy {
    len: usize,
    distance: usize,
    offset: i64,
    last: u32,
}

impl FaceWriter {
    /// One run: `literals`, then `copy`, if any.
    fn run(&mut self, literals: &[[u32; 3]], copy: Option<Copy>) {
        put_uvarint(&mut self.raw, literals.len() as u64);
        for &v in literals.as_flattened() {
            put_svarint(&mut self.raw, i64::from(v) - self.prev);
            self.prev = i64::from(v);
        }
        match copy {
            None => put_uvarint(&mut self.raw, 0),
            Some(c) => {
                put_uvarint(&mut self.raw, c.len as u64);
                put_uvarint(&mut self.raw, c.distance as u64);
                put_svarint(&mut self.raw, c.offset);
                self.prev = i64::from(c.last);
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

    #[test]
    fn instances_of_one_mesh_cost_little_more_than_the_mesh() {
        let mut state = 7u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) % 100
        };
        let mesh: Vec<[u32; 3]> = (0..200).map(|_| [next(), next(), next()]).collect();
        let instances: Vec<[u32; 3]> = (0..50u32).flat_map(|k| mesh.iter().map(move |t| t.map(|v| v + 100 * k))).collect();
        let (one, all) = (face_section(&mesh).len(), face_section(&instances).len());
        assert!(all < one + 50 * 8, "one mesh {one} bytes, 50 instances {all}");
    }

    #[test]
    fn a_regular_grid_is_a_few_copies() {
        let n = 100u32;
        let grid: Vec<[u32; 3]> = (0..n * (n - 1)).filter(|v| v % n != n - 1).flat_map(|v| [[v, v + 1, v + n], [v + 1, v + n + 1, v + n]]).collect();
        let raw = face_section(&grid);
        assert!(raw.len() < n as usize, "{} triangles in {} bytes", grid.len(), raw.len());
    }
}
