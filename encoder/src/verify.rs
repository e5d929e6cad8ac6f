//! Verification: the written bytes are decoded with the decoder crate and every node at every
//! frame is compared with the input. The encoder writes nothing that fails here.

use crb_decoder::CrbFile;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::EncodeError;
use crate::scene::Scene;

/// Error statistics of a decoded scene against its input, scene units: the one error measure of
/// the project (the encoder's verification, `crb verify`, the bench).
///
/// The NaN rule, chosen so that NaN never passes as within ε: a node-frame whose distance is NaN
/// or infinite (a decoded or original coordinate is) is counted in `non_finite` and makes
/// `max_error`, `mean_error` and `rms_error` infinite, so any `max_error <= eps` test fails. (A
/// plain `d > max` fold would skip NaN, and a NaN sum would make a comparison false both ways.)
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ErrorStats {
    /// Largest distance over all node-frames; infinite when any distance is not finite.
    pub max_error: f64,
    /// Mean distance; infinite when any distance is not finite.
    pub mean_error: f64,
    /// Root mean square distance; infinite when any distance is not finite.
    pub rms_error: f64,
    /// Where the largest distance is (the first non-finite node when there are any):
    /// (frame, node).
    pub worst: (usize, usize),
    /// Node-frames whose distance is NaN or infinite: a decoded (or original) coordinate is.
    pub non_finite: u64,
}

/// One frame's share of [`ErrorStats`].
#[derive(Clone, Copy, Default)]
struct FrameStats {
    max: f64,
    worst: usize,
    sum: f64,
    sum2: f64,
    non_finite: u64,
}

impl FrameStats {
    /// Adds node `i` at squared distance `d2` (the NaN rule of [`ErrorStats`]).
    fn add(&mut self, i: usize, d2: f64) {
        if !d2.is_finite() {
            if self.non_finite == 0 {
                self.worst = i;
            }
            self.non_finite += 1;
            self.max = f64::INFINITY;
            return;
        }
        let d = d2.sqrt();
        if d > self.max && self.non_finite == 0 {
            (self.max, self.worst) = (d, i);
        }
        self.sum += d;
        self.sum2 += d2;
    }
}

/// The whole scene's figures from its frames' (in frame order) of `nodes` nodes each.
fn combine(per_frame: &[FrameStats], nodes: usize) -> ErrorStats {
    let mut stats = ErrorStats::default();
    let (mut sum, mut sum2) = (0.0, 0.0);
    for (f, s) in per_frame.iter().enumerate() {
        // `>` keeps the first frame with an infinite error as the worst.
        if s.max > stats.max_error {
            (stats.max_error, stats.worst) = (s.max, (f, s.worst));
        }
        sum += s.sum;
        sum2 += s.sum2;
        stats.non_finite += s.non_finite;
    }
    let count = (per_frame.len() * nodes) as f64;
    if stats.non_finite > 0 {
        (stats.mean_error, stats.rms_error) = (f64::INFINITY, f64::INFINITY);
    } else if count > 0.0 {
        (stats.mean_error, stats.rms_error) = (sum / count, (sum2 / count).sqrt());
    }
    stats
}

/// Decodes `file` frame by frame (in parallel) and measures it against `scene` as given: in
/// float64 against [`Scene::positions_f64`] when the input was float64, so no narrowing term
/// is needed.
pub fn measure(file: &CrbFile, scene: &Scene) -> Result<ErrorStats, EncodeError> {
    measure_reporting(file, scene, &|| {})
}

/// [`measure`], calling `on_frame` as each frame is measured (from several threads).
pub fn measure_reporting(file: &CrbFile, scene: &Scene, on_frame: &(dyn Fn() + Sync)) -> Result<ErrorStats, EncodeError> {
    let h = file.header();
    if h.frames as usize != scene.frames || h.nodes as usize != scene.nodes {
        return Err(EncodeError::InvalidScene(format!(
            "the file has {} frames of {} nodes, the original {} frames of {} nodes",
            h.frames, h.nodes, scene.frames, scene.nodes
        )));
    }
    let per_frame: Vec<FrameStats> = (0..scene.frames)
        .into_par_iter()
        .map_init(
            || vec![0f32; scene.nodes * 3],
            |buf, f| {
                file.frame_into(f as u32, buf).expect("frames of a parsed file decode");
                let mut s = FrameStats::default();
                for (i, p) in buf.chunks_exact(3).enumerate() {
                    let x = scene.original_position(f, i);
                    s.add(i, (0..3).map(|a| (f64::from(p[a]) - x[a]).powi(2)).sum());
                }
                scene.positions.release(f * scene.nodes * 3..(f + 1) * scene.nodes * 3);
                on_frame();
                s
            },
        )
        .collect();
    Ok(combine(&per_frame, scene.nodes))
}

/// Measures `decoded` against `original`, both frame-major float32 `[frames × nodes × 3]`, as
/// [`measure`] does a file: for positions decoded by other means (the bench's baseline codecs).
///
/// Panics if the lengths differ or are not a multiple of `nodes × 3` (the caller checks shapes).
pub fn measure_positions(original: &[f32], decoded: &[f32], nodes: usize) -> ErrorStats {
    assert_eq!(original.len(), decoded.len());
    let frame = (nodes * 3).max(1);
    assert_eq!(original.len() % frame, 0);
    let per_frame: Vec<FrameStats> = original
        .par_chunks(frame)
        .zip(decoded.par_chunks(frame))
        .map(|(a, b)| {
            let mut s = FrameStats::default();
            for (i, (p, q)) in a.chunks_exact(3).zip(b.chunks_exact(3)).enumerate() {
                s.add(i, (0..3).map(|k| (f64::from(p[k]) - f64::from(q[k])).powi(2)).sum());
            }
            s
        })
        .collect();
    combine(&per_frame, nodes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural::demo_scene;

    #[test]
    fn a_nan_distance_is_an_infinite_error_not_skipped() {
        let scene = demo_scene().subset(0..8, &(0..200).collect::<Vec<_>>());
        let out = crate::encode(&scene, &crate::EncodeOptions { eps: 0.01, ..Default::default() }).unwrap();
        let file = CrbFile::parse(&out.bytes).unwrap();
        let mut poisoned = scene.clone();
        poisoned.positions[(5 * scene.nodes + 17) * 3 + 1] = f32::NAN;
        let stats = measure(&file, &poisoned).unwrap();
        assert_eq!((stats.max_error, stats.worst, stats.non_finite), (f64::INFINITY, (5, 17), 1));
    }

    #[test]
    fn a_float64_original_is_measured_in_float64() {
        let scene = demo_scene().subset(0..4, &(0..100).collect::<Vec<_>>());
        let out = crate::encode(&scene, &crate::EncodeOptions { eps: 0.01, ..Default::default() }).unwrap();
        let file = CrbFile::parse(&out.bytes).unwrap();
        let exact = measure(&file, &scene).unwrap().max_error;
        // The same float32 positions, but "given" 0.004 higher on every axis in float64.
        let mut shifted = scene.clone();
        shifted.positions_f64 = Some(scene.positions.iter().map(|&v| f64::from(v) + 0.004).collect());
        let shifted_error = measure(&file, &shifted).unwrap().max_error;
        assert!(shifted_error > exact + 0.004, "{shifted_error} vs {exact}");
    }

    #[test]
    fn nan_positions_are_never_within_eps() {
        let original = [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0];
        let mut decoded = original;
        decoded[3 * 3 + 2] = 3.001;
        let stats = measure_positions(&original, &decoded, 2);
        assert!((stats.max_error - 0.001).abs() < 1e-6 && stats.worst == (1, 1), "{stats:?}");
        decoded[1] = f32::NAN;
        let stats = measure_positions(&original, &decoded, 2);
        assert_eq!((stats.max_error, stats.mean_error, stats.rms_error, stats.worst, stats.non_finite), (f64::INFINITY, f64::INFINITY, f64::INFINITY, (0, 0), 1));
    }
}
