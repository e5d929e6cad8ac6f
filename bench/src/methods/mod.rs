//! The codecs under test, one file each, behind one small trait.
//!
//! Every method encodes a [`Scene`] within a Euclidean error bound ε (scene units) and decodes
//! the bytes back to frame-major float32 positions. The runner, not the method, checks the
//! bound on the decoded output, so a method cannot pass by checking itself wrongly.

use std::time::Instant;

use anyhow::Result;
use crb_encoder::scene::Scene;
use serde::Serialize;

pub mod crb;
pub mod generic;
pub mod its;
pub mod rbd_its;
pub mod tc_its;
pub mod zlib;

/// Frame and node count of a scene: what a decoder is told to expect.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shape {
    /// Number of frames.
    pub frames: usize,
    /// Number of nodes.
    pub nodes: usize,
}

impl Shape {
    /// The shape of `scene`.
    pub fn of(scene: &Scene) -> Shape {
        Shape { frames: scene.frames, nodes: scene.nodes }
    }
    /// Number of f32 values in a decoded scene.
    pub fn len(&self) -> usize {
        self.frames * self.nodes * 3
    }
    /// True for a scene without frames or nodes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What a method reports besides its bytes: structure counts and, for crb, per-stage times.
#[derive(Clone, Debug, Default, Serialize)]
pub struct MethodInfo {
    /// Rigid bodies found (RBD+ITS, crb).
    pub rbs: Option<usize>,
    /// Composite rigid bodies (crb).
    pub crbs: Option<usize>,
    /// Nodes left to trajectory coding (RBD+ITS: ITS nodes; crb: unassigned nodes).
    pub uns: Option<usize>,
    /// Trajectory clusters (TC+ITS).
    pub clusters: Option<usize>,
    /// Key positions stored by ITS (ITS, TC+ITS, RBD+ITS).
    pub its_keys: Option<usize>,
    /// Seconds per encoder stage, in pipeline order (crb).
    pub stage_seconds: Vec<(String, f64)>,
    /// Number of live CRBs at each frame (crb), the paper's Figure 14.
    pub live_crbs_per_frame: Vec<u32>,
}

/// An encoded scene.
#[derive(Clone, Debug, Default)]
pub struct Encoded {
    /// The compressed stream, everything a decoder needs besides the [`Shape`].
    pub bytes: Vec<u8>,
    /// Counts and timings the method reports.
    pub info: MethodInfo,
}

/// Wall-clock budget of one encode. Methods that can run long check it and give up with
/// [`TimedOut`].
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    start: Instant,
    limit_s: Option<f64>,
}

impl Budget {
    /// No limit.
    pub fn unlimited() -> Budget {
        Budget { start: Instant::now(), limit_s: None }
    }
    /// At most `limit_s` seconds from now.
    pub fn seconds(limit_s: f64) -> Budget {
        Budget { start: Instant::now(), limit_s: Some(limit_s) }
    }
    /// The limit, if any.
    pub fn limit_s(&self) -> Option<f64> {
        self.limit_s
    }
    /// `Err(TimedOut)` once the limit has passed; `progress` is the fraction of the work done.
    pub fn check(&self, progress: f64) -> Result<(), TimedOut> {
        match self.limit_s {
            Some(l) if self.start.elapsed().as_secs_f64() > l => Err(TimedOut { limit_s: l, progress }),
            _ => Ok(()),
        }
    }
}

/// An encode that ran past its [`Budget`]. Reported as "time-out" in the tables.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimedOut {
    /// The limit that was exceeded, seconds.
    pub limit_s: f64,
    /// Fraction of the work done when it gave up (for RBD+ITS: nodes visited / nodes).
    pub progress: f64,
}

impl std::fmt::Display for TimedOut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "time-out after {:.0} s ({:.0}% done)", self.limit_s, self.progress * 100.0)
    }
}

impl std::error::Error for TimedOut {}

/// One codec under test.
pub trait Method: Send + Sync {
    /// Name as it appears in the tables.
    fn name(&self) -> &str;
    /// True if decode must reproduce the input bit for bit (then ε plays no part).
    fn lossless(&self) -> bool {
        false
    }
    /// Encodes `scene` so that every node at every frame decodes within `eps` (Euclidean,
    /// scene units) of its input position. May fail with [`TimedOut`] (downcast the error).
    fn encode(&self, scene: &Scene, eps: f64, budget: &Budget) -> Result<Encoded>;
    /// Decodes every frame: frame-major `[frames × nodes × 3]` float32.
    ///
    /// Safe for untrusted input (bounds-checked, errors instead of panics), may produce
    /// garbage positions for garbage bytes.
    fn decode(&self, bytes: &[u8], shape: Shape) -> Result<Vec<f32>>;
}

/// Every method, in table order. `rbd_timeout_s` bounds RBD+ITS's encode.
pub fn all() -> Vec<Box<dyn Method>> {
    vec![
        Box::new(zlib::Zlib),
        Box::new(generic::Generic::zstd()),
        Box::new(generic::Generic::deflate()),
        Box::new(its::Its),
        Box::new(tc_its::TcIts),
        Box::new(rbd_its::RbdIts),
        Box::new(crb::Crb::paper()),
        Box::new(crb::Crb::default_profile()),
        Box::new(crb::Crb::no_rigid_bodies()),
    ]
}

/// Node-major copy of a scene's positions: node `i` at frame `f` is `out[i * frames + f]`.
/// Trajectory methods walk one node's frames at a time; this keeps them contiguous.
pub fn node_major(scene: &Scene) -> Vec<[f32; 3]> {
    let mut out = vec![[0f32; 3]; scene.frames * scene.nodes];
    for f in 0..scene.frames {
        for (i, p) in scene.frame(f).chunks_exact(3).enumerate() {
            out[i * scene.frames + f] = [p[0], p[1], p[2]];
        }
    }
    out
}

/// Euclidean distance of two float32 points, in f64.
#[inline(always)]
pub fn dist(a: [f32; 3], b: [f32; 3]) -> f64 {
    let d = [0, 1, 2].map(|k| f64::from(a[k]) - f64::from(b[k]));
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Frames in an order that finds a violation early: last, middle, quarters, … then the rest.
/// Trajectory checks are "for all frames", so any order gives the same answer; deviations
/// grow with time, so far frames fail first.
pub fn probe_order(frames: usize) -> Vec<usize> {
    let mut seen = vec![false; frames];
    let mut out = Vec::with_capacity(frames);
    if frames == 0 {
        return out;
    }
    let mut push = |f: usize, out: &mut Vec<usize>| {
        if !seen[f] {
            seen[f] = true;
            out.push(f);
        }
    };
    push(frames - 1, &mut out);
    let mut parts = 2;
    while parts < 2 * frames {
        for k in (1..parts).step_by(2) {
            push(k * (frames - 1) / parts, &mut out);
        }
        parts *= 2;
    }
    for f in 0..frames {
        push(f, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn probe_order_is_a_permutation() {
        for n in [0, 1, 2, 3, 7, 40, 381] {
            let mut p = super::probe_order(n);
            assert_eq!(p.len(), n);
            p.sort();
            assert!(p.iter().copied().eq(0..n));
        }
    }
}

#[cfg(test)]
mod method_tests;
