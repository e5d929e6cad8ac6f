//! The scene: what every input format is read into and every pipeline stage reads from.

use std::ops::{Deref, DerefMut, Range};

use crate::mapped::MappedFloats;

/// A time-varying set of nodes (mesh vertices or particles) with optional mesh data.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Number of time steps.
    pub frames: usize,
    /// Number of nodes; the same in every frame.
    pub nodes: usize,
    /// Positions, frame-major: node `i` at frame `f` is `positions[(f * nodes + i) * 3..][..3]`.
    pub positions: Positions,
    /// Triangles as node indices, if the input had faces.
    pub faces: Option<Vec<[u32; 3]>>,
    /// Per-node RGB colours, if the input had them.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Playback rate, frames per second.
    pub frame_rate: f32,
    /// Largest coordinate change made when the input was narrowed from float64 to float32
    /// (0 for float32 input); a node moves by at most √3 times this. The encoder takes that
    /// off ε so the bound holds against the input.
    pub narrowing_error: f64,
    /// The positions as given, when they were float64 and narrowed (laid out as `positions`):
    /// verification measures against these, not the narrowed copy.
    pub positions_f64: Option<Vec<f64>>,
}

impl Scene {
    /// Node `i` at frame `f`.
    #[inline(always)]
    pub fn position(&self, f: usize, i: usize) -> [f32; 3] {
        let o = (f * self.nodes + i) * 3;
        [self.positions[o], self.positions[o + 1], self.positions[o + 2]]
    }

    /// All nodes of frame `f`, as a flat `[x, y, z, x, y, z, ...]` slice.
    pub fn frame(&self, f: usize) -> &[f32] {
        &self.positions[f * self.nodes * 3..(f + 1) * self.nodes * 3]
    }

    /// Node `i` at frame `f` as given: from [`Scene::positions_f64`] when the input was
    /// float64, else widened from `positions`.
    #[inline(always)]
    pub fn original_position(&self, f: usize, i: usize) -> [f64; 3] {
        let o = (f * self.nodes + i) * 3;
        match &self.positions_f64 {
            Some(p) => [p[o], p[o + 1], p[o + 2]],
            None => self.position(f, i).map(f64::from),
        }
    }

    /// Axis-aligned bounding box over all frames: (min, max).
    pub fn bounding_box(&self) -> ([f32; 3], [f32; 3]) {
        let mut bbox = bounding_box([]);
        self.positions.scan(|_, chunk| {
            let (lo, hi) = bounding_box(chunk.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
            bbox = ([0, 1, 2].map(|a| bbox.0[a].min(lo[a])), [0, 1, 2].map(|a| bbox.1[a].max(hi[a])));
            None::<()>
        });
        bbox
    }

    /// Length of the bounding-box diagonal over all frames.
    pub fn diagonal(&self) -> f64 {
        let (lo, hi) = self.bounding_box();
        (0..3).map(|a| f64::from(hi[a] - lo[a]).powi(2)).sum::<f64>().sqrt()
    }

    /// Size of the scene as raw float32 triples: frames × nodes × 12 bytes.
    pub fn raw_bytes(&self) -> u64 {
        (self.frames * self.nodes * 12) as u64
    }

    /// A copy holding only frames `frames` and nodes `nodes` (in that order), for tests and
    /// quick benchmarks. Faces are kept when every corner survives, renumbered.
    pub fn subset(&self, frames: std::ops::Range<usize>, nodes: &[usize]) -> Scene {
        let mut positions = Vec::with_capacity(frames.len() * nodes.len() * 3);
        let mut positions_f64 = self.positions_f64.as_ref().map(|_| Vec::with_capacity(positions.capacity()));
        for f in frames.clone() {
            for &i in nodes {
                positions.extend_from_slice(&self.position(f, i));
                if let Some(p) = &mut positions_f64 {
                    p.extend_from_slice(&self.original_position(f, i));
                }
            }
        }
        let mut new_index = vec![u32::MAX; self.nodes];
        for (k, &i) in nodes.iter().enumerate() {
            new_index[i] = k as u32;
        }
        let faces = self.faces.as_ref().map(|faces| {
            faces
                .iter()
                .filter_map(|t| {
                    let m = t.map(|v| new_index[v as usize]);
                    m.iter().all(|&v| v != u32::MAX).then_some(m)
                })
                .collect()
        });
        Scene {
            frames: frames.len(),
            nodes: nodes.len(),
            positions: positions.into(),
            faces,
            colors: self.colors.as_ref().map(|c| nodes.iter().map(|&i| c[i]).collect()),
            frame_rate: self.frame_rate,
            narrowing_error: self.narrowing_error,
            positions_f64,
        }
    }
}

/// A scene's positions, frame-major: in memory, or read in place from a float32 `.npy` file
/// mapped into memory, so a scene as large as memory is not copied into it (the system pages
/// it in as it is read; see [`Positions::release`]). Either way they read as one `[f32]`;
/// writing to mapped positions first copies them into memory.
pub enum Positions {
    /// Positions in memory.
    Owned(Vec<f32>),
    /// Positions read in place from a file.
    Mapped(MappedFloats),
}

impl Positions {
    /// The positions as a vector, copied into memory first if they are mapped.
    pub fn to_mut(&mut self) -> &mut Vec<f32> {
        if let Positions::Mapped(m) = self {
            *self = Positions::Owned(m.as_slice().to_vec());
        }
        match self {
            Positions::Owned(v) => v,
            Positions::Mapped(_) => unreachable!("copied above"),
        }
    }

    /// Visits the values in order, a few MB at a time, as `visit(offset, chunk)` (every chunk
    /// but the last a whole number of points), and returns the first `Some` it gives. A pass
    /// over mapped positions so holds one chunk resident at a time.
    pub fn scan<T>(&self, mut visit: impl FnMut(usize, &[f32]) -> Option<T>) -> Option<T> {
        const CHUNK: usize = 3 << 18;
        for (k, chunk) in self.chunks(CHUNK).enumerate() {
            let found = visit(k * CHUNK, chunk);
            self.release(k * CHUNK..(k + 1) * CHUNK);
            if found.is_some() {
                return found;
            }
        }
        None
    }

    /// Whether the positions are read in place from a file.
    pub fn is_mapped(&self) -> bool {
        matches!(self, Positions::Mapped(_))
    }

    /// Says that values `range` are not needed again soon: mapped pages then leave the
    /// process's resident memory (and are read from the file again if touched). Nothing
    /// changes for positions in memory.
    pub fn release(&self, range: Range<usize>) {
        if let Positions::Mapped(m) = self {
            m.release(range);
        }
    }
}

impl Default for Positions {
    fn default() -> Positions {
        Positions::Owned(Vec::new())
    }
}

impl From<Vec<f32>> for Positions {
    fn from(v: Vec<f32>) -> Positions {
        Positions::Owned(v)
    }
}

impl Deref for Positions {
    type Target = [f32];

    fn deref(&self) -> &[f32] {
        match self {
            Positions::Owned(v) => v,
            Positions::Mapped(m) => m.as_slice(),
        }
    }
}

impl DerefMut for Positions {
    fn deref_mut(&mut self) -> &mut [f32] {
        self.to_mut()
    }
}

impl<'a> IntoIterator for &'a Positions {
    type Item = &'a f32;
    type IntoIter = std::slice::Iter<'a, f32>;

    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

/// A clone is always in memory.
impl Clone for Positions {
    fn clone(&self) -> Positions {
        Positions::Owned(self.to_vec())
    }
}

impl std::fmt::Debug for Positions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = if self.is_mapped() { "mapped" } else { "in memory" };
        write!(f, "Positions({} floats, {kind})", self.len())
    }
}

impl PartialEq for Positions {
    fn eq(&self, other: &Positions) -> bool {
        **self == **other
    }
}

impl FromIterator<f32> for Positions {
    fn from_iter<I: IntoIterator<Item = f32>>(iter: I) -> Positions {
        Positions::Owned(iter.into_iter().collect())
    }
}

impl PartialEq<Vec<f32>> for Positions {
    fn eq(&self, other: &Vec<f32>) -> bool {
        **self == other[..]
    }
}

/// Axis-aligned bounding box of `points`: (min, max); (+∞, −∞) when there are none.
pub fn bounding_box(points: impl IntoIterator<Item = [f32; 3]>) -> ([f32; 3], [f32; 3]) {
    points.into_iter().fold(([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]), |(lo, hi), p| ([0, 1, 2].map(|a| lo[a].min(p[a])), [0, 1, 2].map(|a| hi[a].max(p[a]))))
}
