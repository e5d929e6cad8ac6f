//! [`EncodeError`]: every way [`crate::encode`] and its helpers fail, grouped by who is at
//! fault, so a caller (the command line, a service, a binding) can map each to its own answer
//! without parsing messages.

use crate::input::InputError;

/// Why an encode failed. Messages are lower case, complete on their own, and name the frame and
/// node where that applies; the caller adds the file name it knows.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The caller's fault: an input file could not be read or is malformed (from
    /// [`crate::input::load`]).
    #[error(transparent)]
    Input(#[from] InputError),
    /// The caller's fault: the scene handed to the encoder is unusable — empty, non-finite
    /// positions, more nodes or frames than the format holds, a bad frame rate.
    #[error("{0}")]
    InvalidScene(String),
    /// The caller's fault: an option is out of range — ε, block frames, units, thread count,
    /// leaf size, grid.
    #[error("{0}")]
    InvalidOptions(String),
    /// The caller's choice of ε cannot be kept: the scene's coordinates are stored as float32,
    /// and near `max_abs` float32 cannot resolve `eps` (or the quantisation grids would need
    /// more bits than the format has). Retry with at least `min_eps`.
    #[error("error bound {eps:e} is too small for this scene: {reason}; the smallest bound it allows is about {min_eps:.3e}")]
    EpsilonTooSmall {
        /// The bound asked for, scene units.
        eps: f64,
        /// The smallest bound this scene allows (rounded up), scene units.
        min_eps: f64,
        /// Why, in words, with the magnitudes involved.
        reason: String,
    },
    /// The caller's fault: `eps` is above [`crate::context::MAX_EPS`], the largest float32:
    /// no float32 scene needs more, and the encoder's grids cannot be built for it.
    #[error("error bound {eps:e} is too large: coordinates are float32, so the largest bound allowed is {max_eps:.6e}")]
    EpsilonTooLarge {
        /// The bound asked for, scene units.
        eps: f64,
        /// The largest bound allowed, scene units.
        max_eps: f64,
    },
    /// The environment: `--backend gpu` was asked for but no adapter is available (no driver, or
    /// a build without the `gpu` feature). `auto` never returns this; it falls back to the CPU.
    #[error("{0}")]
    NoGpuAdapter(String),
    /// The environment: the GPU failed while encoding (device lost, read-back failed, the scene
    /// exceeds its limits). Retrying on the CPU backend is expected to work.
    #[error("{0}")]
    Gpu(String),
    /// A bug in crb: the encoder's own check of its output failed (the file it wrote does not
    /// parse, or decodes to a position over ε). Nothing was returned; please report it.
    #[error("internal error: {0}")]
    Verification(String),
}

/// Short for results of the encoder library.
pub type Result<T, E = EncodeError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{encode, EncodeOptions, Scene};

    fn scene() -> Scene {
        let positions = (0..3).flat_map(|f| [0.0, 0.0, f as f32, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]).collect();
        Scene { frames: 3, nodes: 3, positions, frame_rate: 30.0, ..Scene::default() }
    }

    fn message(scene: &Scene, opts: &EncodeOptions) -> (String, EncodeError) {
        let e = encode(scene, opts).err().expect("refused");
        (e.to_string(), e)
    }

    #[test]
    fn units_longer_than_the_format_allows_are_invalid_options() {
        for len in [33, 300] {
            let opts = EncodeOptions { units: "m".repeat(len), ..Default::default() };
            let (m, e) = message(&scene(), &opts);
            assert!(matches!(e, EncodeError::InvalidOptions(_)), "{m}");
            assert_eq!(m, format!("the unit name is {len} bytes long; the format stores at most 32"));
        }
        assert!(encode(&scene(), &EncodeOptions { units: "m".repeat(32), ..Default::default() }).is_ok());
    }

    #[test]
    fn a_first_block_longer_than_the_longest_is_an_invalid_option() {
        let opts = EncodeOptions { block_frames: 4, first_block_frames: 8, ..Default::default() };
        let (m, e) = message(&scene(), &opts);
        assert!(matches!(e, EncodeError::InvalidOptions(_)), "{m}");
        assert_eq!(m, "the first block (8 frames) cannot be longer than the longest block (4 frames)");
        assert_eq!(message(&scene(), &EncodeOptions { first_block_frames: 0, ..Default::default() }).0, "blocks must hold at least one frame");
        assert!(encode(&scene(), &EncodeOptions { block_frames: 4, first_block_frames: 4, ..Default::default() }).is_ok());
    }

    #[test]
    fn un_groups_outside_1_to_64_are_an_invalid_option() {
        for groups in [0, 65] {
            let (m, e) = message(&scene(), &EncodeOptions { un_groups: Some(groups), ..Default::default() });
            assert!(matches!(e, EncodeError::InvalidOptions(_)), "{m}");
            assert_eq!(m, "UN groups must be 1 to 64");
        }
        // More groups than UNs: one group per UN at most, and the file decodes.
        assert!(encode(&scene(), &EncodeOptions { un_groups: Some(64), ..Default::default() }).is_ok());
    }

    #[test]
    fn nan_and_infinite_positions_are_an_invalid_scene_naming_frame_and_node() {
        for v in [f32::NAN, f32::INFINITY] {
            let mut s = scene();
            s.positions[(2 * 3 + 1) * 3 + 2] = v;
            let (m, e) = message(&s, &EncodeOptions::default());
            assert!(matches!(e, EncodeError::InvalidScene(_)), "{m}");
            assert_eq!(m, format!("frame 2, node 1: non-finite coordinate {v}"));
        }
    }

    #[test]
    fn faces_the_format_cannot_hold_are_an_invalid_scene() {
        let mut s = scene();
        s.faces = Some(vec![[0, 1, 2], [0, 3, 1]]);
        assert_eq!(message(&s, &EncodeOptions::default()).0, "face 1 refers to node 3, but there are only 3 nodes");
        s.faces = Some(vec![[0, 1, 2]; 25]);
        assert_eq!(message(&s, &EncodeOptions::default()).0, "25 triangles for 3 nodes, more than the format's 8 a node");
        s.faces = Some(vec![[0, 1, 2]; 24]);
        assert!(encode(&s, &EncodeOptions::default()).is_ok());
    }

    #[test]
    fn an_eps_too_small_for_float32_says_so_with_short_numbers() {
        let mut s = scene();
        s.positions.iter_mut().for_each(|v| *v = *v * 1e30 + 1e38);
        let (m, e) = message(&s, &EncodeOptions { eps: 0.01, ..Default::default() });
        let EncodeError::EpsilonTooSmall { min_eps, .. } = e else { panic!("{m}") };
        assert!(min_eps > 1e30, "{m}");
        assert!(m.starts_with("error bound 1e-2 is too small for this scene: float32 coordinates"), "{m}");
        assert!(m.split(|c: char| !c.is_ascii_digit()).all(|d| d.len() < 8), "{m}");
    }

    #[test]
    fn default_options_use_the_default_backend() {
        assert_eq!(EncodeOptions::default().backend, crate::BackendChoice::default());
    }
}
