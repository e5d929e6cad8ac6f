//! Beyond the paper: how the stored positions of unassigned nodes are coded (default profile).
//! Positions are rounded to a grid of step 2ε/√3 (so rounding alone stays within ε), and each
//! grid position is stored as its difference from a prediction (SPEC §10.1). Per node, the
//! encoder picks the predictor that makes the residuals smallest: the node's own motion
//! (previous position, or linear extrapolation), or the motion of a nearby node coded before
//! it, which captures the coherent flow of a fluid or a deforming sheet.

use crb_decoder::format::Predictor;
use rayon::prelude::*;

use crate::context::Context;
use crate::error::EncodeError;
use crate::crb_generation::CrbTree;
use crate::srb_construction::Body;
use crate::un_compression2::UnPlan;

/// Earlier nodes (in coding order) tried as the reference of a neighbour predictor.
const REFERENCE_WINDOW: usize = 4;

/// A UN ready to write: its plan, predictor and grid track.
pub struct CodedUn {
    /// Where it follows the tree.
    pub plan: UnPlan,
    /// How its stored positions are predicted.
    pub predictor: Predictor,
    /// Index (in coding order) of the reference UN, for the neighbour predictors.
    pub reference: u32,
    /// Grid positions at frames −1 (the reference position), 0, 1, … (index `g + 1`).
    pub track: Vec<[i32; 3]>,
}

/// The grid positions of `plan`'s node at frames −1..frames, as the decoder derives them.
fn grid_track(ctx: &Context, rbs: &[Body], tree: &CrbTree, plan: &UnPlan) -> crate::error::Result<Vec<[i32; 3]>> {
    let n = plan.node;
    let p = ctx.reference[n as usize];
    let traj = ctx.trajectory(n);
    let near = |x: [f32; 3]| ctx.un_grid.nearest(x).ok_or_else(|| EncodeError::Verification(format!("node {n} leaves the position grid")));
    let mut track = Vec::with_capacity(ctx.frames + 1);
    track.push(near(p)?);
    for g in 0..ctx.frames as u32 {
        let x = if g < plan.rigid_end {
            let c = *plan.path.iter().rev().find(|&&c| tree.crbs[c as usize].ts <= g).expect("the path covers the rigid frames");
            rbs[tree.crbs[c as usize].seed as usize].motion.affine[g as usize].apply(p)
        } else {
            traj[g as usize]
        };
        track.push(near(x)?);
    }
    Ok(track)
}

/// Bits a residual roughly costs after adaptive range coding (SPEC §3.3.2), in half bits: a
/// nonzero one pays zero flag, sign, unary length and mantissa, about twice its bit length; a
/// zero is charged two bits, not the half bit a run of zeros costs: on the shared datasets
/// that choice of weights gave the smallest files.
fn residual_cost(v: i64) -> u32 {
    if v == 0 {
        4
    } else {
        4 * (64 - v.unsigned_abs().leading_zeros()) + 2
    }
}

/// Sum of [`residual_cost`] over the stored frames of `track` under `predictor`. A direct
/// transcription of `predict_position` on complete tracks (index `g + 1` is frame `g`): this
/// runs for every candidate of every node, so it avoids the decoder's general closures;
/// the file itself is written with `predict_position`.
fn track_cost(predictor: Predictor, rigid_end: u32, track: &[[i32; 3]], reference: &[[i32; 3]]) -> u64 {
    let mut cost = 0u64;
    for f in rigid_end as usize..track.len() - 1 {
        let i = f + 1; // index of frame f
        for a in 0..3 {
            let p = |k: usize| i64::from(track[k][a]);
            let r = |k: usize| i64::from(reference[k][a]);
            let pred = match predictor {
                Predictor::RawFloat | Predictor::Order1 => p(i - 1),
                Predictor::Order2 if f >= 1 => 2 * p(i - 1) - p(i - 2),
                Predictor::Order2 => p(i - 1),
                Predictor::NeighborVelocity => p(i - 1) + r(i) - r(i - 1),
            };
            cost += u64::from(residual_cost(p(i) - pred));
        }
    }
    cost
}

/// Interleaves the bits of three 21-bit coordinates (Morton order keeps neighbours close).
fn morton(q: [u32; 3]) -> u64 {
    let spread = |v: u32| {
        let mut x = u64::from(v) & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    spread(q[0]) | spread(q[1]) << 1 | spread(q[2]) << 2
}

/// Orders the UNs for coding and picks each one's predictor (default profile).
pub fn plan_coding(ctx: &Context, rbs: &[Body], tree: &CrbTree, plans: Vec<UnPlan>) -> crate::error::Result<Vec<CodedUn>> {
    let tracks: Vec<Vec<[i32; 3]>> = plans.par_iter().map(|p| grid_track(ctx, rbs, tree, p)).collect::<crate::error::Result<_>>()?;
    // Morton order of the frame-0 grid positions, relative to their minimum.
    let lo = tracks.iter().fold([i32::MAX; 3], |m, t| [0, 1, 2].map(|a| m[a].min(t[0][a])));
    let mut order: Vec<usize> = (0..plans.len()).collect();
    let key = |u: usize| morton([0, 1, 2].map(|a| ((i64::from(tracks[u][0][a]) - i64::from(lo[a])) >> 2).min(0x1f_ffff) as u32));
    order.sort_by_key(|&u| (key(u), plans[u].node));
    let choices: Vec<(Predictor, u32)> = (0..order.len())
        .into_par_iter()
        .map(|pos| {
            let u = order[pos];
            let own = |p| track_cost(p, plans[u].rigid_end, &tracks[u], &tracks[u]);
            let mut best = (own(Predictor::Order1), Predictor::Order1, 0u32);
            let c2 = own(Predictor::Order2);
            if c2 < best.0 {
                best = (c2, Predictor::Order2, 0);
            }
            for r in pos.saturating_sub(REFERENCE_WINDOW)..pos {
                let c = track_cost(Predictor::NeighborVelocity, plans[u].rigid_end, &tracks[u], &tracks[order[r]]);
                if c < best.0 {
                    best = (c, Predictor::NeighborVelocity, r as u32);
                }
            }
            (best.1, best.2)
        })
        .collect();
    let mut plans: Vec<Option<UnPlan>> = plans.into_iter().map(Some).collect();
    let mut tracks: Vec<Option<Vec<[i32; 3]>>> = tracks.into_iter().map(Some).collect();
    Ok(order
        .iter()
        .zip(choices)
        .map(|(&u, (predictor, reference))| CodedUn {
            plan: plans[u].take().expect("each UN once"),
            predictor,
            reference,
            track: tracks[u].take().expect("each UN once"),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves_axes() {
        assert_eq!(morton([1, 0, 0]), 1);
        assert_eq!(morton([0, 1, 0]), 2);
        assert_eq!(morton([0, 0, 1]), 4);
        assert_eq!(morton([3, 0, 0]), 0b1001);
    }
}

#[cfg(test)]
mod cost_tests {
    use super::*;
    use crb_decoder::frames::predict_position;

    /// The fast cost loop predicts exactly what the file's predictor does.
    #[test]
    fn track_cost_matches_the_decoder_predictions() {
        let track: Vec<[i32; 3]> = (0..20).map(|g| [g * g, 3 * g - 7, (g * 37) % 11]).collect();
        let reference: Vec<[i32; 3]> = (0..20).map(|g| [g * g + 1, 2 * g, (g * 13) % 5]).collect();
        for p in [Predictor::Order1, Predictor::Order2, Predictor::NeighborVelocity] {
            let at = |t: &[[i32; 3]], g: i64| Ok(t[(g + 1) as usize].map(i64::from));
            let mut expected = 0u64;
            for f in 2..19u32 {
                let pred = predict_position(p, f, |g| at(&track, g), |g| at(&reference, g)).unwrap();
                for a in 0..3 {
                    expected += u64::from(residual_cost(i64::from(track[f as usize + 1][a]) - pred[a]));
                }
            }
            assert_eq!(track_cost(p, 2, &track, &reference), expected, "{p:?}");
        }
    }
}
