//! Error of a decoded scene against its input: every node at every frame.
//!
//! In: the input scene and the decoded positions, frame-major float32 `[frames × nodes × 3]`.
//! Out: [`Errors`]: the encoder's [`ErrorStats`] (maximum, mean and RMS Euclidean error in
//! f64, with its rule that a NaN is never within ε), and what the bench adds against ε: the
//! node-frames over it, those not bit-identical, and a histogram over `[0, ε]` (the paper's
//! Figure 12, here over all node-frames rather than one time step).

use crb_encoder::scene::Scene;
use crb_encoder::verify::{measure_positions, ErrorStats};
use rayon::prelude::*;
use serde::Serialize;

/// Number of histogram bins over `[0, ε]`.
pub const HISTOGRAM_BINS: usize = 20;

/// Error figures of one decode.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Errors {
    /// Maximum, mean and RMS error, where, and how many were not finite.
    #[serde(flatten)]
    pub stats: ErrorStats,
    /// Node-frames whose error exceeds ε or is not finite (should be 0).
    pub over_eps: u64,
    /// Node-frames that are not bit-identical to the input.
    pub inexact: u64,
    /// Counts of node-frame errors in [`HISTOGRAM_BINS`] equal bins over `[0, ε]`; errors
    /// above ε or not finite go to the last bin (and are counted in `over_eps`).
    pub histogram: Vec<u64>,
}

impl Errors {
    /// The same figures with distances multiplied by `scale` (scene units to millimetres).
    pub fn scaled(&self, scale: f64) -> Errors {
        let s = self.stats;
        let stats = ErrorStats { max_error: s.max_error * scale, mean_error: s.mean_error * scale, rms_error: s.rms_error * scale, ..s };
        Errors { stats, ..self.clone() }
    }
}

/// Measures `decoded` against `scene` with bound `eps` (histogram range).
///
/// Panics if the lengths differ (the caller checks shapes).
pub fn measure(scene: &Scene, decoded: &[f32], eps: f64) -> Errors {
    let original = &scene.positions[..];
    let stats = measure_positions(original, decoded, scene.nodes);
    const CHUNK: usize = 1 << 16;
    let parts: Vec<(u64, u64, Vec<u64>)> = original
        .par_chunks(CHUNK * 3)
        .zip(decoded.par_chunks(CHUNK * 3))
        .map(|(a, b)| {
            let mut hist = vec![0u64; HISTOGRAM_BINS];
            let (mut over, mut inexact) = (0u64, 0u64);
            for (p, q) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
                if p.iter().zip(q).any(|(x, y)| x.to_bits() != y.to_bits()) {
                    inexact += 1;
                }
                let d = (0..3).map(|k| (f64::from(p[k]) - f64::from(q[k])).powi(2)).sum::<f64>().sqrt();
                // Written so that NaN is over ε, as in `ErrorStats`.
                let within = d <= eps;
                if !within {
                    over += 1;
                }
                let bin = if !within { HISTOGRAM_BINS - 1 } else if eps > 0.0 { ((d / eps) * HISTOGRAM_BINS as f64) as usize } else { 0 };
                hist[bin.min(HISTOGRAM_BINS - 1)] += 1;
            }
            (over, inexact, hist)
        })
        .collect();
    let mut e = Errors { stats, histogram: vec![0; HISTOGRAM_BINS], ..Default::default() };
    for (over, inexact, hist) in parts {
        e.over_eps += over;
        e.inexact += inexact;
        for (h, c) in e.histogram.iter_mut().zip(hist) {
            *h += c;
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measure_counts_errors() {
        let scene = |positions: Vec<f32>| Scene { frames: 1, nodes: 2, positions: positions.into(), ..Scene::default() };
        let a = scene(vec![0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0]);
        let b = [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.3];
        let s = measure(&a, &b, 0.2);
        assert!((s.stats.max_error - 0.3).abs() < 1e-6);
        assert_eq!(s.over_eps, 1);
        assert_eq!(s.inexact, 1);
        assert_eq!(s.histogram.iter().sum::<u64>(), 2);
        let s = measure(&a, &a.positions, 0.2);
        assert_eq!((s.stats.max_error, s.inexact), (0.0, 0));
    }

    #[test]
    fn a_nan_is_over_eps() {
        let a = Scene { frames: 1, nodes: 1, positions: vec![0.0f32, 0.0, 0.0].into(), ..Scene::default() };
        let s = measure(&a, &[0.0, f32::NAN, 0.0], 0.2);
        assert_eq!((s.stats.max_error, s.stats.non_finite, s.over_eps, s.histogram[HISTOGRAM_BINS - 1]), (f64::INFINITY, 1, 1, 1));
    }
}
