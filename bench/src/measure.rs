//! Error of a decoded scene against its input: every node at every frame.
//!
//! In: the input positions and the decoded positions, both frame-major float32
//! `[frames × nodes × 3]`. Out: [`ErrorStats`] with the maximum, mean and RMS Euclidean
//! error (computed in f64) and a histogram over `[0, ε]` (the paper's Figure 12, here over all
//! node-frames rather than one time step).

use rayon::prelude::*;
use serde::Serialize;

/// Number of histogram bins over `[0, ε]`.
pub const HISTOGRAM_BINS: usize = 20;

/// Error figures of one decode.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ErrorStats {
    /// Largest Euclidean error of any node at any frame.
    pub max: f64,
    /// Mean Euclidean error over all node-frames.
    pub mean: f64,
    /// Root mean square error over all node-frames.
    pub rms: f64,
    /// Node-frames whose error exceeds ε (should be 0).
    pub over_eps: u64,
    /// Node-frames that are not bit-identical to the input.
    pub inexact: u64,
    /// Counts of node-frame errors in [`HISTOGRAM_BINS`] equal bins over `[0, ε]`; errors
    /// above ε go to the last bin (and are counted in `over_eps`).
    pub histogram: Vec<u64>,
}

/// Measures `decoded` against `original` with bound `eps` (histogram range).
///
/// Panics if the lengths differ or are not a multiple of 3 (the caller checks shapes).
pub fn measure(original: &[f32], decoded: &[f32], eps: f64) -> ErrorStats {
    assert_eq!(original.len(), decoded.len());
    assert_eq!(original.len() % 3, 0);
    let n = original.len() / 3;
    const CHUNK: usize = 1 << 16;
    let parts: Vec<(f64, f64, f64, u64, u64, Vec<u64>)> = original
        .par_chunks(CHUNK * 3)
        .zip(decoded.par_chunks(CHUNK * 3))
        .map(|(a, b)| {
            let mut hist = vec![0u64; HISTOGRAM_BINS];
            let (mut max, mut sum, mut sq, mut over, mut inexact) = (0f64, 0f64, 0f64, 0u64, 0u64);
            for (p, q) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
                if p != q || p.iter().zip(q).any(|(x, y)| x.to_bits() != y.to_bits()) {
                    inexact += 1;
                }
                let d2: f64 = (0..3).map(|k| (f64::from(p[k]) - f64::from(q[k])).powi(2)).sum();
                let d = if d2.is_nan() { f64::INFINITY } else { d2.sqrt() };
                max = max.max(d);
                sum += d;
                sq += d2;
                if d > eps {
                    over += 1;
                }
                let bin = if eps > 0.0 { ((d / eps) * HISTOGRAM_BINS as f64) as usize } else { 0 };
                hist[bin.min(HISTOGRAM_BINS - 1)] += 1;
            }
            (max, sum, sq, over, inexact, hist)
        })
        .collect();
    let mut s = ErrorStats { histogram: vec![0; HISTOGRAM_BINS], ..Default::default() };
    let (mut sum, mut sq) = (0f64, 0f64);
    for (max, su, q, over, inexact, hist) in parts {
        s.max = s.max.max(max);
        sum += su;
        sq += q;
        s.over_eps += over;
        s.inexact += inexact;
        for (h, c) in s.histogram.iter_mut().zip(hist) {
            *h += c;
        }
    }
    if n > 0 {
        s.mean = sum / n as f64;
        s.rms = (sq / n as f64).sqrt();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measure_counts_errors() {
        let a = [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.0];
        let b = [0.0f32, 0.0, 0.0, 1.0, 1.0, 1.3];
        let s = measure(&a, &b, 0.2);
        assert!((s.max - 0.3).abs() < 1e-6);
        assert_eq!(s.over_eps, 1);
        assert_eq!(s.inexact, 1);
        assert_eq!(s.histogram.iter().sum::<u64>(), 2);
        let s = measure(&a, &a, 0.2);
        assert_eq!((s.max, s.inexact), (0.0, 0));
    }
}
