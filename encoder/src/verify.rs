//! Verification: the written bytes are decoded with the decoder crate and every node at every
//! frame is compared with the input. The encoder writes nothing that fails here.

use crb_decoder::CrbFile;
use rayon::prelude::*;
use serde::Serialize;

use crate::error_eval::dist2;
use crate::error::EncodeError;
use crate::scene::Scene;

/// Error statistics of a decoded file against its input, scene units.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct ErrorStats {
    /// Largest distance over all node-frames.
    pub max_error: f64,
    /// Mean distance.
    pub mean_error: f64,
    /// Root mean square distance.
    pub rms_error: f64,
    /// Where the largest distance is: (frame, node).
    pub worst: (usize, usize),
}

/// Decodes `file` frame by frame (in parallel) and measures it against `scene`.
pub fn measure(file: &CrbFile, scene: &Scene) -> crate::error::Result<ErrorStats> {
    let h = file.header();
    if h.frames as usize != scene.frames || h.nodes as usize != scene.nodes {
        return Err(EncodeError::InvalidScene(format!(
            "the file has {} frames of {} nodes, the original {} frames of {} nodes",
            h.frames, h.nodes, scene.frames, scene.nodes
        )));
    }
    let per_frame: Vec<(f64, usize, f64, f64)> = (0..scene.frames)
        .into_par_iter()
        .map_init(
            || vec![0f32; scene.nodes * 3],
            |buf, f| {
                file.frame_into(f as u32, buf).expect("frames of a parsed file decode");
                let input = scene.frame(f);
                let (mut max, mut worst, mut sum, mut sum2) = (0f64, 0usize, 0f64, 0f64);
                for i in 0..scene.nodes {
                    let d2 = dist2([buf[i * 3], buf[i * 3 + 1], buf[i * 3 + 2]], [input[i * 3], input[i * 3 + 1], input[i * 3 + 2]]);
                    let d = d2.sqrt();
                    if d > max {
                        (max, worst) = (d, i);
                    }
                    sum += d;
                    sum2 += d2;
                }
                (max, worst, sum, sum2)
            },
        )
        .collect();
    let count = (scene.frames * scene.nodes) as f64;
    let mut stats = ErrorStats::default();
    let (mut sum, mut sum2) = (0.0, 0.0);
    for (f, &(max, node, s, s2)) in per_frame.iter().enumerate() {
        if max > stats.max_error {
            (stats.max_error, stats.worst) = (max, (f, node));
        }
        sum += s;
        sum2 += s2;
    }
    stats.mean_error = sum / count;
    stats.rms_error = (sum2 / count).sqrt();
    // The bound is against the input: add back what narrowing float64 input cost.
    stats.max_error += scene.narrowing_error;
    Ok(stats)
}
