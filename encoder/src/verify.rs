//! Verification: the written bytes are decoded with the decoder crate and every node at every
//! frame is compared with the input. The encoder writes nothing that fails here.

use crb_decoder::CrbFile;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::EncodeError;
use crate::scene::Scene;

/// Error statistics of a decoded file against its input, scene units.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ErrorStats {
    /// Largest distance over all node-frames; infinite when a decoded coordinate is NaN or
    /// infinite, so it is over any bound.
    pub max_error: f64,
    /// Mean distance.
    pub mean_error: f64,
    /// Root mean square distance.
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

/// Decodes `file` frame by frame (in parallel) and measures it against `scene` as given: in
/// float64 against [`Scene::positions_f64`] when the input was float64, so no narrowing term
/// is needed. A NaN or infinite distance counts as an infinite error (a plain `d > max` would
/// let NaN through).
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
                    let d2: f64 = (0..3).map(|a| (f64::from(p[a]) - x[a]).powi(2)).sum();
                    if !d2.is_finite() {
                        if s.non_finite == 0 {
                            s.worst = i;
                        }
                        s.non_finite += 1;
                        continue;
                    }
                    let d = d2.sqrt();
                    if d > s.max && s.non_finite == 0 {
                        (s.max, s.worst) = (d, i);
                    }
                    s.sum += d;
                    s.sum2 += d2;
                }
                if s.non_finite > 0 {
                    s.max = f64::INFINITY;
                }
                scene.positions.release(f * scene.nodes * 3..(f + 1) * scene.nodes * 3);
                on_frame();
                s
            },
        )
        .collect();
    let count = (scene.frames * scene.nodes) as f64;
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
    stats.mean_error = if stats.non_finite > 0 { f64::INFINITY } else { sum / count };
    stats.rms_error = if stats.non_finite > 0 { f64::INFINITY } else { (sum2 / count).sqrt() };
    Ok(stats)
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
}
