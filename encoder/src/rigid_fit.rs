//! Per-frame rigid transforms of a body, fitted by least squares over all its nodes.
//!
//! The paper (after Rosen & Popescu) takes a body's transform from three of its nodes; one
//! noisy node then tilts the whole body. A least-squares fit over every node (Kabsch: the
//! rotation of the polar decomposition of the cross-covariance) spreads the misfit, so more
//! nodes stay within ε and bodies grow larger. The rotation is found by the iteration of
//! Müller et al. 2016 ("A robust method to extract the rotational part of deformations"),
//! warm-started from the previous frame, with its step made a Newton step: no SVD, a stable
//! answer for degenerate (flat or collinear) bodies, and about three steps a frame where
//! Müller's step alone took sixteen on flat bodies.

use crb_decoder::transform::{Affine, QuantTransform, TransformGrid};
use crb_decoder::Profile;
use glam::{DMat3, DQuat, DVec3};

use crate::context::Context;

/// A body's transform at every frame (frame 0 is the identity).
///
/// In the default profile a frame is held twice: quantised (28 bytes, what the file stores)
/// and as the binary32 affine the decoder makes of it (48 bytes, what the error tests apply).
/// A scene that breaks into many small bodies holds tens of thousands of motions through the
/// body stages, most of which CRB generation then dissolves, so in low-memory encodes a
/// finished body keeps only the quantised frames ([`Motion::compact`]) and its affines are
/// made again where they are read.
#[derive(Clone, Debug, Default)]
pub struct Motion {
    /// The transforms as the decoder applies them; empty while the motion is compact.
    affine: Vec<Affine>,
    /// The same on the integer grid (default profile; empty in the paper profile).
    quant: Vec<QuantTransform>,
}

impl Motion {
    /// The identity at frame 0, with room for `ctx.frames` frames.
    pub fn start(ctx: &Context) -> Motion {
        let mut motion = Motion { affine: Vec::with_capacity(ctx.frames), quant: Vec::new() };
        motion.affine.push(Affine::IDENTITY);
        if ctx.profile == Profile::Default {
            motion.quant.reserve(ctx.frames);
            motion.quant.push(ctx.transform_grid.identity());
        }
        motion
    }

    /// A motion of binary32 transforms only, as the paper profile fits them.
    #[cfg(test)]
    pub fn from_affines(affine: Vec<Affine>) -> Motion {
        Motion { affine, quant: Vec::new() }
    }

    /// The quantised transforms (default profile; empty in the paper profile).
    pub fn quant(&self) -> &[QuantTransform] {
        &self.quant
    }

    /// The transforms as the error tests read them.
    pub fn transforms<'a>(&'a self, grid: &'a TransformGrid) -> Transforms<'a> {
        if self.affine.is_empty() && !self.quant.is_empty() {
            Transforms::Quantised(&self.quant, grid)
        } else {
            Transforms::Held(&self.affine)
        }
    }

    /// Drops the binary32 transforms where the quantised ones can make them again.
    pub fn compact(&mut self) {
        if !self.quant.is_empty() {
            self.affine = Vec::new();
        }
    }

    /// Holds the binary32 transforms again, for a body whose motion is read often.
    pub fn expand(&mut self, grid: &TransformGrid) {
        if self.affine.is_empty() {
            self.affine = self.transforms(grid).all().into_owned();
        }
    }
}

/// The decoder's affine of a transform the encoder quantised itself (so never zero).
#[inline]
fn quantised_affine(grid: &TransformGrid, q: &QuantTransform) -> Affine {
    grid.affine(q).expect("a unit quaternion is not zero")
}

/// A motion's transforms as the error tests read them: held, or made frame by frame from
/// the quantised transforms of a compact motion (a test that fails, as most do, reads only
/// the few frames it probes).
#[derive(Clone, Copy, Debug)]
pub enum Transforms<'a> {
    /// Binary32 transforms, one per frame.
    Held(&'a [Affine]),
    /// Quantised transforms, one per frame, and the grid that makes them affine.
    Quantised(&'a [QuantTransform], &'a TransformGrid),
}

impl<'a> Transforms<'a> {
    /// The transform at frame `f`.
    #[inline(always)]
    pub fn at(&self, f: usize) -> Affine {
        match self {
            Transforms::Held(a) => a[f],
            Transforms::Quantised(q, grid) => quantised_affine(grid, &q[f]),
        }
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        match self {
            Transforms::Held(a) => a.len(),
            Transforms::Quantised(q, _) => q.len(),
        }
    }

    /// Every frame's transform, borrowed where held.
    pub fn all(self) -> std::borrow::Cow<'a, [Affine]> {
        match self {
            Transforms::Held(a) => std::borrow::Cow::Borrowed(a),
            Transforms::Quantised(q, grid) => std::borrow::Cow::Owned(q.iter().map(|q| quantised_affine(grid, q)).collect()),
        }
    }
}

/// Most rotation-refinement steps per frame (a warm start needs two to four); the GPU fit
/// (`gpu::srb_kernel`), which keeps Müller's step in binary32, uses the same count.
pub const MAX_ITERATIONS: usize = 16;
/// Rotation steps below this many radians end the refinement: far below any quantisation
/// step the file can use.
const CONVERGED: f64 = 1e-9;

/// Rotation nearest to `a` in the least-squares sense, refined from `q`.
pub(crate) fn extract_rotation(a: &DMat3, mut q: DQuat) -> DQuat {
    for _ in 0..MAX_ITERATIONS {
        let r = DMat3::from_quat(q);
        let gradient = r.x_axis.cross(a.x_axis) + r.y_axis.cross(a.y_axis) + r.z_axis.cross(a.z_axis);
        let omega = newton_step(&(r * a.transpose()), gradient);
        let w = omega.length();
        if w.is_nan() || w <= CONVERGED {
            break;
        }
        // Small steps (the rule after a warm start) need no sin/cos: the first-order
        // quaternion, normalised, is exact to O(w³).
        let step = if w < 1e-2 { DQuat::from_xyzw(omega.x * 0.5, omega.y * 0.5, omega.z * 0.5, 1.0).normalize() } else { DQuat::from_axis_angle(omega / w, w) };
        q = (step * q).normalize();
    }
    q
}

/// Relative damping of the Newton step: it bounds the step about the axis of a collinear body
/// (along which the fit is undetermined and the curvature zero) without slowing the others.
const DAMPING: f64 = 1e-6;

/// The turn (rotation vector) that maximises `tr(Rᵀ A)` to second order, given `b = R Aᵀ` and
/// the gradient `Σ rᵢ × aᵢ`. The curvature is `tr(b) I − sym(b)`; Müller et al. replace it by
/// `tr(b) I`, which converges only linearly (sixteen steps and more on flat or elongated
/// bodies), so the full curvature is solved for wherever it is positive definite, and
/// Müller's step taken elsewhere (far from the optimum).
fn newton_step(b: &DMat3, gradient: DVec3) -> DVec3 {
    let trace = b.x_axis.x + b.y_axis.y + b.z_axis.z;
    let c = DMat3::from_diagonal(DVec3::splat(trace * (1.0 + DAMPING))) - (*b + b.transpose()) * 0.5;
    // Sylvester's criterion: the leading minors are all positive.
    let minor2 = c.x_axis.x * c.y_axis.y - c.x_axis.y * c.y_axis.x;
    let det = c.determinant();
    if trace > 0.0 && c.x_axis.x > 0.0 && minor2 > 0.0 && det > 0.0 {
        c.inverse() * gradient
    } else {
        gradient / (trace.abs() + 1e-12)
    }
}

pub(crate) fn v64(p: [f32; 3]) -> DVec3 {
    DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// Fits the motion of the body made of `nodes` over all frames.
pub fn fit_motion(ctx: &Context, nodes: &[u32]) -> Motion {
    fit_motion_while(ctx, nodes, |_, _| true).expect("an always-true test never stops the fit")
}

/// Fits the motion of the body made of `nodes` frame by frame, stopping with `None` at the
/// first frame whose transform fails `keep(transform, frame)`. A body that would be rejected
/// after the fit costs only the frames up to its first misfit.
pub fn fit_motion_while(ctx: &Context, nodes: &[u32], mut keep: impl FnMut(&Affine, usize) -> bool) -> Option<Motion> {
    let n = nodes.len() as f64;
    let p_mean = nodes.iter().map(|&i| v64(ctx.reference[i as usize])).sum::<DVec3>() / n;
    let centred: Vec<DVec3> = nodes.iter().map(|&i| v64(ctx.reference[i as usize]) - p_mean).collect();
    let mut motion = Motion::start(ctx);
    let mut q = DQuat::IDENTITY;
    for f in 1..ctx.frames {
        // The centred reference points sum to zero, so the cross-covariance Σ (x - x̄) pᵀ is
        // Σ x pᵀ and one pass gives it together with x̄.
        let mut x_sum = DVec3::ZERO;
        let mut a = DMat3::ZERO;
        for (k, &i) in nodes.iter().enumerate() {
            let x = v64(ctx.trajectory(i)[f]);
            let p = centred[k];
            x_sum += x;
            a.x_axis += x * p.x;
            a.y_axis += x * p.y;
            a.z_axis += x * p.z;
        }
        let x_mean = x_sum / n;
        q = extract_rotation(&a, q);
        push_frame(ctx, &mut motion, q, x_mean, p_mean);
        if !keep(&motion.affine[f], f) {
            return None;
        }
    }
    Some(motion)
}

/// Appends the transform of the next frame to `motion`, from the fitted rotation `q` (frame-0
/// body → this frame) and the means of the body's nodes at this frame (`x_mean`) and at
/// frame 0 (`p_mean`): quantised on the transform grid in the default profile. Shared with the
/// GPU fit (`gpu::srb_kernel`), which finds `q` and `x_mean` on the device.
pub fn push_frame(ctx: &Context, motion: &mut Motion, q: DQuat, x_mean: DVec3, p_mean: DVec3) {
    let grid = &ctx.transform_grid;
    let pivot = DVec3::from_array(grid.pivot);
    let r = DMat3::from_quat(q);
    match ctx.profile {
        Profile::Paper => {
            let t = x_mean - r * p_mean;
            let m = r.transpose().to_cols_array().map(|v| v as f32);
            motion.affine.push(Affine { m, t: [t.x as f32, t.y as f32, t.z as f32] });
        }
        Profile::Default => {
            // x = R (p - pivot) + pivot + d, so d = x̄ - pivot + R (pivot - p̄).
            let d = x_mean - pivot + r * (pivot - p_mean);
            let s = 1.0 / grid.rotation_step;
            let prev = motion.quant[motion.quant.len() - 1].rot;
            let mut rot = [q.w, q.x, q.y, q.z].map(|c| (c * s).round() as i32);
            // q and -q are the same rotation: keep the sign that continues the previous
            // frame, so the delta coding sees small steps.
            let dot: i64 = (0..4).map(|k| i64::from(rot[k]) * i64::from(prev[k])).sum();
            if dot < 0 {
                rot = rot.map(|c| -c);
            }
            let t = 1.0 / grid.translation_step;
            let quant = QuantTransform { rot, trans: [d.x, d.y, d.z].map(|c| (c * t).round() as i32) };
            motion.affine.push(quantised_affine(grid, &quant));
            motion.quant.push(quant);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_extraction_recovers_a_pure_rotation_from_a_cold_start() {
        let truth = DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 2.5);
        let a = DMat3::from_quat(truth) * DMat3::from_diagonal(DVec3::new(3.0, 2.0, 1.0));
        let q = extract_rotation(&a, DQuat::IDENTITY);
        assert!(q.dot(truth).abs() > 1.0 - 1e-9, "{q:?} vs {truth:?}");
    }

    /// A compact motion reads back the transforms it held, bit for bit, and expands to them.
    #[test]
    fn compact_motions_make_the_transforms_they_held() {
        let parts = [crate::procedural::RigidPart {
            points: crate::procedural::box_points(glam::Vec3::splat(0.4), 4),
            pose: Box::new(|f| (glam::Quat::from_axis_angle(glam::Vec3::new(1.0, 2.0, 0.5).normalize(), 0.11 * f as f32), glam::Vec3::new(0.02 * f as f32, 0.0, -0.01 * f as f32))),
        }];
        let scene = crate::procedural::rigid_scene(&parts, 20);
        let ctx = Context::new(&scene, 0.01, Profile::Default).unwrap();
        let nodes: Vec<u32> = (0..ctx.nodes as u32).collect();
        let held = fit_motion(&ctx, &nodes);
        let mut compact = held.clone();
        compact.compact();
        let grid = &ctx.transform_grid;
        assert!(matches!(compact.transforms(grid), Transforms::Quantised(..)));
        let (a, b) = (held.transforms(grid), compact.transforms(grid));
        assert_eq!(a.frames(), 20);
        assert!((0..20).all(|f| a.at(f) == b.at(f)));
        assert!(b.all()[..] == a.all()[..]);
        compact.expand(grid);
        assert!(matches!(compact.transforms(grid), Transforms::Held(t) if t == &a.all()[..]));
    }

    /// A flat, elongated body (singular values 1, 0.05, 0): Müller's step shrinks the error
    /// about its long axis by only 5 % a step, so sixteen steps leave most of it; the Newton
    /// step recovers the rotation to the convergence threshold.
    #[test]
    fn rotation_extraction_converges_on_a_flat_elongated_body() {
        let truth = DQuat::from_axis_angle(DVec3::new(0.3, -1.0, 0.5).normalize(), 0.7);
        let a = DMat3::from_quat(truth) * DMat3::from_diagonal(DVec3::new(1.0, 0.05, 0.0));
        let warm = DQuat::from_axis_angle(DVec3::X, 0.05) * truth;
        let q = extract_rotation(&a, warm);
        let angle = 2.0 * q.dot(truth).abs().min(1.0).acos();
        assert!(angle < 1e-8, "{angle} rad off");
    }
}
