//! What every stage reads: the scene's trajectories laid out per node, the reference
//! positions as the decoder will see them, the working error bound and the transform grid.

use crb_decoder::transform::{PositionGrid, TransformGrid};
use crb_decoder::Profile;
use rayon::prelude::*;

use crate::error::EncodeError;
use crate::scene::Scene;

/// Share of ε spent on quantising reference positions (default profile). The rest is left
/// for the rigid fit: a position is stored once, but its error shows at every frame.
pub const NODE_ERROR_SHARE: f64 = 1.0 / 8.0;
/// Share of ε one quantisation unit of a transform may move a node (default profile).
pub const TRANSFORM_ERROR_SHARE: f64 = 1.0 / 32.0;

/// The largest error bound a scene may ask for: its coordinates are float32, so no bound above
/// the largest float32 says anything more, and grid steps of a few times a bound near the top
/// of float64 overflow (the encode then fails inside, at its own check).
pub const MAX_EPS: f64 = f32::MAX as f64;

/// Frames per pass of the transposition into [`Context::trajectories`]: each node's share of a
/// pass is a few cache lines.
const TRANSPOSE_FRAMES: usize = 16;

/// Read-only state shared by all stages.
pub struct Context {
    /// Number of frames.
    pub frames: usize,
    /// Number of nodes.
    pub nodes: usize,
    /// Trajectories, node-major: node `i` at frame `f` is `trajectories[i * frames + f]`.
    /// Error tests walk one node over all frames, so this keeps them on contiguous memory.
    pub trajectories: Vec<[f32; 3]>,
    /// Axis-aligned bounding box of the scene over all frames: (min, max). Kept so that no
    /// later stage makes another pass over the input for it.
    pub bounding_box: ([f32; 3], [f32; 3]),
    /// Frame-0 positions as the decoder reconstructs them (quantised in the default profile).
    pub reference: Vec<[f32; 3]>,
    /// The bound every decision is tested against: ε less the float64→32 narrowing of the
    /// input and the rounding of grid positions to float32.
    pub eps: f64,
    /// `eps²`.
    pub eps2: f64,
    /// Default or paper.
    pub profile: Profile,
    /// Grid of the reference positions.
    pub node_grid: PositionGrid,
    /// Grid of stored UN positions.
    pub un_grid: PositionGrid,
    /// Grid of transforms.
    pub transform_grid: TransformGrid,
    /// Frames `1..` in coarse-to-fine order, so a failing error test fails early.
    pub probe_order: Vec<u32>,
    /// Whether finished bodies hold their motions compact ([`crate::rigid_fit::Motion::compact`])
    /// and stages hand freed heap pages back ([`crate::EncodeOptions::low_memory`]); off
    /// unless the pipeline turns it on.
    pub low_memory: bool,
}

impl Context {
    /// Prepares the shared state for `scene` at bound `eps` (scene units).
    pub fn new(scene: &Scene, eps: f64, profile: Profile) -> crate::error::Result<Context> {
        let (frames, nodes) = (scene.frames, scene.nodes);
        let (lo, hi) = scene.bounding_box();
        let max_abs = lo.iter().chain(&hi).fold(0f64, |m, &v| m.max(f64::from(v).abs()));
        // Lever arm of a rotation about the pivot: the farthest frame-0 point.
        let frame0 = scene.frame(0);
        let (l, h) = crate::scene::bounding_box(frame0.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        let pivot = [0, 1, 2].map(|a| ((f64::from(l[a]) + f64::from(h[a])) / 2.0 * 1024.0).round() / 1024.0);
        let lever = frame0
            .chunks_exact(3)
            .map(|p| (0..3).map(|a| (f64::from(p[a]) - pivot[a]).powi(2)).sum::<f64>().sqrt())
            .fold(1e-6f64, f64::max);
        if eps > MAX_EPS {
            return Err(EncodeError::EpsilonTooLarge { eps, max_eps: MAX_EPS });
        }
        let budget = Budget::new(scene, max_abs, lever, eps);
        let eps_work = eps - budget.float32;
        if eps_work.is_nan() || eps_work < budget.min_work {
            let reason = if eps_work > 0.0 {
                "its quantisation grids would need indices of more than 30 bits".to_string()
            } else {
                format!(
                    "float32 coordinates of magnitude up to {max_abs:.3e} are only exact to {:.3e} (half a float32 step per axis)",
                    budget.float32
                )
            };
            return Err(EncodeError::EpsilonTooSmall { eps, min_eps: budget.float32 + budget.min_work, reason });
        }
        // Transposed a few frames at a time, each pass releasing the frames it read, so that
        // mapped input is not resident beside its copy.
        let mut trajectories = vec![[0f32; 3]; frames * nodes];
        for pass in (0..frames).step_by(TRANSPOSE_FRAMES) {
            let pass = pass..(pass + TRANSPOSE_FRAMES).min(frames);
            trajectories.par_chunks_mut(frames).enumerate().for_each(|(i, traj)| {
                for f in pass.clone() {
                    traj[f] = scene.position(f, i);
                }
            });
            scene.positions.release(pass.start * nodes * 3..pass.end * nodes * 3);
        }
        let center = [0, 1, 2].map(|a| ((f64::from(lo[a]) + f64::from(hi[a])) / 2.0).round());
        // Grid steps so that rounding to the grid moves a point by at most the share of ε:
        // half a step per axis is √3/2 of a step in all.
        let node_step = 2.0 * eps_work * NODE_ERROR_SHARE / 3f64.sqrt();
        let un_step = 2.0 * eps_work / 3f64.sqrt();
        let node_grid = PositionGrid { origin: center, step: node_step };
        let un_grid = PositionGrid { origin: center, step: un_step };
        // A unit of quaternion component turns a point at distance L by about 2L.
        let transform_grid = TransformGrid {
            rotation_step: (eps_work * TRANSFORM_ERROR_SHARE / (2.0 * lever)).min(1.0 / 64.0),
            translation_step: eps_work * TRANSFORM_ERROR_SHARE,
            pivot,
        };
        let reference = (0..nodes)
            .map(|i| {
                let x = trajectories[i * frames];
                match profile {
                    Profile::Paper => x,
                    Profile::Default => node_grid.position(node_grid.nearest(x).expect("range checked above")),
                }
            })
            .collect();
        let mut probe_order: Vec<u32> = (1..frames as u32).collect();
        probe_order.sort_by_key(|&f| std::cmp::Reverse(f.trailing_zeros()));
        Ok(Context {
            frames,
            nodes,
            trajectories,
            bounding_box: (lo, hi),
            reference,
            eps: eps_work,
            eps2: eps_work * eps_work,
            profile,
            node_grid,
            un_grid,
            transform_grid,
            probe_order,
            low_memory: false,
        })
    }

    /// Trajectory of node `i`, one position per frame.
    #[inline(always)]
    pub fn trajectory(&self, i: u32) -> &[[f32; 3]] {
        let f = self.frames;
        &self.trajectories[i as usize * f..(i as usize + 1) * f]
    }
}

/// Largest grid index the quantisation grids may use: 30 bits, so that sums and differences of
/// two indices in the decoder's arithmetic stay inside i32.
const MAX_GRID_INDEX: f64 = (i32::MAX / 4) as f64;

/// How ε is spent before any stage runs, for a scene whose coordinates reach `max_abs`.
struct Budget {
    /// What float32 storage itself costs, Euclidean: the float64→32 narrowing of the input plus
    /// the rounding of decoded positions to float32.
    float32: f64,
    /// The smallest working bound (ε less `float32`) the grids can represent in 30 bits.
    min_work: f64,
}

impl Budget {
    fn new(scene: &Scene, max_abs: f64, lever: f64, eps: f64) -> Budget {
        // Decoded positions are float32 and lie within ε of the input, so their magnitude is
        // at most M = max_abs + ε. Below M every float32 is a multiple of ulp(M), the spacing
        // in M's binade, so rounding to float32 moves a coordinate by at most ulp(M)/2 and a
        // point (three axes) by √3/2 · ulp(M). This is exact, not a relative 2^-23 guess: at
        // M ≈ 1000, ulp = 2^-14 and the cost is 5.3e-5.
        let rounding = 3f64.sqrt() / 2.0 * f32_ulp(max_abs + eps);
        // Narrowing moved each coordinate by at most `narrowing_error`: a point by √3 of that.
        let narrowing = 3f64.sqrt() * scene.narrowing_error;
        // Positions: the finest grid's step, 2·w·NODE_ERROR_SHARE/√3, must cover the extent
        // max_abs + lever in MAX_GRID_INDEX steps. Rotations: the step w·TRANSFORM_ERROR_SHARE
        // /(2·lever) must cover a unit quaternion component likewise.
        let positions = (max_abs + lever) * 3f64.sqrt() / (2.0 * NODE_ERROR_SHARE.min(1.0) * MAX_GRID_INDEX);
        let rotations = 2.0 * lever / (TRANSFORM_ERROR_SHARE * MAX_GRID_INDEX);
        Budget { float32: rounding + narrowing, min_work: positions.max(rotations) }
    }
}

/// The spacing of float32 values in the binade of `m` (at least the smallest normal's): every
/// float32 of magnitude at most `m` is a multiple of it.
fn f32_ulp(m: f64) -> f64 {
    let m = m.max(f64::from(f32::MIN_POSITIVE));
    // The f64 exponent field is floor(log2 m), exactly.
    let exponent = ((m.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    2f64.powi(exponent - 23)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::EncodeError;

    /// Three nodes a metre apart near (999, 999, 999) m, moving a little: float32's step there
    /// is 2^-14, and the short lever keeps the rotation grid from being the limit.
    fn scene_at_1000_m() -> Scene {
        let positions = (0..4).flat_map(|f| [999.0, 999.5, 998.0, 999.0, 999.9 - f as f32 * 0.01, 998.5, 999.25, 998.75, 999.5]).collect();
        Scene { frames: 4, nodes: 3, positions, frame_rate: 30.0, ..Scene::default() }
    }

    fn min_eps(scene: &Scene) -> f64 {
        match Context::new(scene, 1e-9, Profile::Default) {
            Err(EncodeError::EpsilonTooSmall { min_eps, .. }) => min_eps,
            _ => panic!("1e-9 is refused at 1000 m"),
        }
    }

    #[test]
    fn eps_beyond_float32_is_refused_with_the_largest_allowed() {
        let scene = scene_at_1000_m();
        for eps in [1e308, 5e307, MAX_EPS * 1.000_001] {
            match Context::new(&scene, eps, Profile::Default) {
                Err(EncodeError::EpsilonTooLarge { max_eps, .. }) => assert_eq!(max_eps, MAX_EPS),
                other => panic!("{eps:e} gave {:?}", other.err()),
            }
        }
        assert!(Context::new(&scene, MAX_EPS, Profile::Default).is_ok());
    }

    #[test]
    fn eps_1e_4_at_1000_m_is_accepted() {
        // Half a float32 step per axis is 2^-15 ≈ 3.05e-5: √3 of it is 5.3e-5 < 1e-4.
        assert!(Context::new(&scene_at_1000_m(), 1e-4, Profile::Default).is_ok());
    }

    #[test]
    fn float32_limit_is_exact_at_the_boundary() {
        let scene = scene_at_1000_m();
        let limit = min_eps(&scene);
        // √3/2 · 2^-14 for float32, plus what 30-bit grids need at this extent and lever.
        let float32 = 3f64.sqrt() / 2.0 * 2f64.powi(-14);
        assert!(limit > float32 && limit < float32 * 1.5, "{limit}");
        assert!(Context::new(&scene, limit * (1.0 + 1e-9), Profile::Default).is_ok());
        assert!(matches!(Context::new(&scene, limit * (1.0 - 1e-9), Profile::Default), Err(EncodeError::EpsilonTooSmall { .. })));
    }

    #[test]
    fn float64_narrowing_costs_sqrt_3_per_axis_term() {
        let mut scene = scene_at_1000_m();
        let plain = min_eps(&scene);
        scene.narrowing_error = 1e-5;
        assert!((min_eps(&scene) - plain - 3f64.sqrt() * 1e-5).abs() < 1e-12);
    }
}
