//! Err(i, Q) of the paper (equations 2 and 3): how far a node's reconstruction under a body's
//! transforms strays from its input trajectory. Every keep-or-split decision of every stage
//! comes down to these tests, evaluated on the decoder's own arithmetic ([`Affine::apply`]
//! on the quantised reference position), so a passing test is a kept promise.

use crb_decoder::transform::Affine;

use crate::context::Context;
use crate::rigid_fit::{Motion, Transforms};

/// Squared distance in binary64 between two binary32 points.
#[inline(always)]
pub fn dist2(a: [f32; 3], b: [f32; 3]) -> f64 {
    let dx = f64::from(a[0]) - f64::from(b[0]);
    let dy = f64::from(a[1]) - f64::from(b[1]);
    let dz = f64::from(a[2]) - f64::from(b[2]);
    dx * dx + dy * dy + dz * dz
}

/// Whether node `i` stays within ε at every frame under `motion` (frame 0 the identity).
/// Frames are probed coarse to fine so misfits are found early.
pub fn node_fits(ctx: &Context, i: u32, motion: Transforms) -> bool {
    let traj = ctx.trajectory(i);
    let p = ctx.reference[i as usize];
    if dist2(p, traj[0]) > ctx.eps2 {
        return false;
    }
    ctx.probe_order.iter().all(|&f| dist2(motion.at(f as usize).apply(p), traj[f as usize]) <= ctx.eps2)
}

/// Whether every node of `nodes` stays within ε at every frame under `motion` (Algorithm 1).
/// A compact motion's transforms are made frame by frame for the first node, which is where
/// most such tests fail, and all at once for the others.
pub fn motion_keeps(ctx: &Context, motion: &Motion, mut nodes: impl Iterator<Item = u32>) -> bool {
    let transforms = motion.transforms(&ctx.transform_grid);
    let Some(first) = nodes.next() else { return true };
    if !node_fits(ctx, first, transforms) {
        return false;
    }
    let mut rest = nodes.peekable();
    if rest.peek().is_none() {
        return true;
    }
    let all = transforms.all();
    rest.all(|n| node_fits(ctx, n, Transforms::Held(&all)))
}

/// Whether node `i` is within ε at frame `f` under transform `a`.
#[inline]
pub fn node_fits_frame(ctx: &Context, i: u32, a: &Affine, f: usize) -> bool {
    dist2(a.apply(ctx.reference[i as usize]), ctx.trajectory(i)[f]) <= ctx.eps2
}

/// The first frame of `frames` at which node `i` leaves ε under `motion`, or `None` if it
/// never does.
pub fn first_miss(ctx: &Context, i: u32, motion: Transforms, frames: std::ops::Range<usize>) -> Option<usize> {
    let traj = ctx.trajectory(i);
    let p = ctx.reference[i as usize];
    frames.into_iter().find(|&f| dist2(motion.at(f).apply(p), traj[f]) > ctx.eps2)
}

/// Whether the distance between nodes `i` and `j` stays within ε of its frame-0 value at every
/// frame: the paper's test for growing a seed body (Section 3.2).
pub fn pair_rigid(ctx: &Context, i: u32, j: u32) -> bool {
    let (a, b) = (ctx.trajectory(i), ctx.trajectory(j));
    let d0 = dist2(a[0], b[0]).sqrt();
    ctx.probe_order.iter().all(|&f| (dist2(a[f as usize], b[f as usize]).sqrt() - d0).abs() <= ctx.eps)
}
