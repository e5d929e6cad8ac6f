//! The scene: what every input format is read into and every pipeline stage reads from.

/// A time-varying set of nodes (mesh vertices or particles) with optional mesh data.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Number of time steps.
    pub frames: usize,
    /// Number of nodes; the same in every frame.
    pub nodes: usize,
    /// Positions, frame-major: node `i` at frame `f` is `positions[(f * nodes + i) * 3..][..3]`.
    pub positions: Vec<f32>,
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
        bounding_box(self.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]))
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
            positions,
            faces,
            colors: self.colors.as_ref().map(|c| nodes.iter().map(|&i| c[i]).collect()),
            frame_rate: self.frame_rate,
            narrowing_error: self.narrowing_error,
            positions_f64,
        }
    }
}

/// Axis-aligned bounding box of `points`: (min, max); (+∞, −∞) when there are none.
pub fn bounding_box(points: impl IntoIterator<Item = [f32; 3]>) -> ([f32; 3], [f32; 3]) {
    points.into_iter().fold(([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]), |(lo, hi), p| ([0, 1, 2].map(|a| lo[a].min(p[a])), [0, 1, 2].map(|a| hi[a].max(p[a]))))
}
