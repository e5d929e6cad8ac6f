//! RBD+ITS: Rosen & Popescu's rigid body decomposition with the global serial search, and ITS
//! for the nodes left over. The paper's main baseline.
//!
//! In: the scene and ε. Nodes are visited in index order. A node `i` not yet in a body
//! 1. joins the first existing rigid body whose transforms carry its frame-0 position within ε
//!    of its input at every frame (`Err(i, Q) ≤ ε`, paper Eq. 2–3); else
//! 2. the serial search looks, among ALL remaining unassigned nodes after `i` (no KD-tree, no
//!    grid), for `j` whose distance to `i` stays within ε of its frame-0 value at every frame,
//!    then for `k` whose distances to both `i` and `j` do likewise; the triple must not be
//!    degenerate (|ij| > ε and `k` more than ε off the line `ij` at frame 0, else the rotation
//!    about `ij` is undetermined). Per-frame transforms are fitted to the triple by least
//!    squares (the encoder's `rigid_fit`), stored as float32 and checked: the triple
//!    becomes a new body if all three nodes decode within ε, otherwise the search goes on;
//! 3. a node for which no triple is found is left over and coded with ITS.
//!
//! A body's transforms are fixed when it is created (later members must fit them), so the
//! bound holds for every member without refitting.
//!
//! One addition to the published method, in the baseline's favour: after the search, a body
//! whose storage (transforms of every frame, frame-0 positions, table entries) is larger than
//! ITS for its members is dissolved and its members go to ITS. Without it, the many three- and
//! four-node bodies that deforming scenes produce make RBD+ITS worse than plain ITS, which the
//! paper's figures for Rosen & Popescu's method never are.
//!
//! The search is O(nodes²·frames) at worst: that slowness is what the paper measures. The
//! encode checks its [`Budget`] and gives up with [`super::TimedOut`]; the bench records that
//! as "time-out" with the fraction of nodes visited.
//!
//! Out: `RBD1` header, body count, per node its body (varint, body + 1, 0 = ITS), per body the
//! frame-0 reference point and per frame 1.. the quaternion and translation (float32), the
//! frame-0 positions of body nodes (float32, node order), then one ITS track per left-over node.

use anyhow::{bail, Result};
use crb_encoder::scene::Scene;
use rayon::prelude::*;

use super::its::{read_track, simplify, track_len, write_track};
use super::{dist, probe_order, Budget, Encoded, Method, Shape};
use crate::bytes::{expect_header, varint_len, write_header, ReadExt, Reader, Writer};
use crate::rigid::Stored;
use crb_encoder::context::Context;
use crb_encoder::rigid_fit::fit_motion;
use glam::{DMat3, DQuat, DVec3};

const MAGIC: &[u8; 4] = b"RBD1";
const NONE: u32 = u32::MAX;
/// How many inner search steps between two looks at the clock.
const CLOCK_EVERY: u32 = 4096;

/// The RBD+ITS method. The time-out comes from the [`Budget`] the runner passes.
pub struct RbdIts;

/// One rigid body: stored transforms for frames 1.. and its members.
struct Body {
    c0: [f32; 3],
    q: Vec<[f32; 4]>,
    t: Vec<[f32; 3]>,
    /// `tf[f − 1]` = transform of frame `f`.
    tf: Vec<Stored>,
    members: Vec<u32>,
}

struct Search<'a> {
    ctx: &'a Context,
    traj: &'a [[f32; 3]],
    frames: usize,
    eps: f64,
    order: Vec<usize>,
    budget: &'a Budget,
    steps: u32,
    nodes: usize,
}

impl Search<'_> {
    fn tr(&self, i: usize) -> &[[f32; 3]] {
        &self.traj[i * self.frames..(i + 1) * self.frames]
    }

    fn tick(&mut self, i: usize) -> Result<()> {
        self.steps += 1;
        if self.steps >= CLOCK_EVERY {
            self.steps = 0;
            self.budget.check(i as f64 / self.nodes.max(1) as f64)?;
        }
        Ok(())
    }

    /// Distance of `a` and `b` constant within ε over all frames.
    fn rigid_pair(&self, a: usize, b: usize) -> bool {
        let (ta, tb) = (self.tr(a), self.tr(b));
        let d0 = dist(ta[0], tb[0]);
        self.order.iter().all(|&f| (dist(ta[f], tb[f]) - d0).abs() <= self.eps)
    }

    /// `Err(i, Q) ≤ ε`.
    fn fits(&self, i: usize, body: &Body) -> bool {
        let t = self.tr(i);
        self.order.iter().all(|&f| f == 0 || dist(body.tf[f - 1].apply(t[0]), t[f]) <= self.eps)
    }

    /// Transforms fitted to `seeds` by the encoder's least-squares fit
    /// ([`crb_encoder::rigid_fit::fit_motion`]), stored as float32 quaternion + translation
    /// about the seeds' frame-0 centroid.
    fn body(&self, seeds: &[usize]) -> Body {
        let ids: Vec<u32> = seeds.iter().map(|&s| s as u32).collect();
        let motion = fit_motion(self.ctx, &ids);
        let src: Vec<[f64; 3]> = seeds.iter().map(|&s| self.tr(s)[0].map(f64::from)).collect();
        let c0 = crate::rigid::centroid(&src).map(|v| v as f32);
        let c = DVec3::from_array(c0.map(f64::from));
        let mut b = Body { c0, q: Vec::new(), t: Vec::new(), tf: Vec::new(), members: ids };
        for a in &motion.transforms(&self.ctx.transform_grid).all()[1..] {
            // Affine: x = M p + t, M row-major. As a rotation about c0: x = M (p − c0) + (M c0 + t).
            let m = DMat3::from_cols_array(&a.m.map(f64::from)).transpose();
            let q = DQuat::from_mat3(&m).normalize();
            let t = m * c + DVec3::from_array(a.t.map(f64::from));
            let q = [q.w, q.x, q.y, q.z].map(|v| v as f32);
            let t = t.to_array().map(|v| v as f32);
            b.q.push(q);
            b.t.push(t);
            b.tf.push(Stored::new(q, c0, t));
        }
        b
    }

    /// Distance of `k` from the line through `i` and `j`, at frame 0.
    fn off_line(&self, i: usize, j: usize, k: usize) -> f64 {
        let (a, b, c) = (self.tr(i)[0].map(f64::from), self.tr(j)[0].map(f64::from), self.tr(k)[0].map(f64::from));
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let x = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
        let lu = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt() / lu.max(1e-300)
    }

    /// The serial search for a seed triple `(i, j, k)` among unassigned nodes after `i`.
    fn seed(&mut self, i: usize, of: &[u32]) -> Result<Option<Body>> {
        for j in i + 1..self.nodes {
            self.tick(i)?;
            if of[j] != NONE || dist(self.tr(i)[0], self.tr(j)[0]) <= self.eps || !self.rigid_pair(i, j) {
                continue;
            }
            for (k, &owner) in of.iter().enumerate().take(self.nodes).skip(i + 1) {
                self.tick(i)?;
                if k == j || owner != NONE || !self.rigid_pair(i, k) || !self.rigid_pair(j, k) {
                    continue;
                }
                if self.off_line(i, j, k) <= self.eps {
                    continue;
                }
                let body = self.body(&[i, j, k]);
                if [i, j, k].iter().all(|&s| self.fits(s, &body)) {
                    return Ok(Some(body));
                }
            }
        }
        Ok(None)
    }
}

impl Method for RbdIts {
    fn name(&self) -> &str {
        "RBD+ITS"
    }

    fn encode(&self, scene: &Scene, eps: f64, budget: &Budget) -> Result<Encoded> {
        if scene.frames == 0 {
            bail!("no frames");
        }
        let ctx = Context::new(scene, eps, crb_encoder::Profile::Paper)?;
        let traj = &ctx.trajectories;
        let (frames, nodes) = (scene.frames, scene.nodes);
        let mut s = Search { ctx: &ctx, traj, frames, eps, order: probe_order(frames), budget, steps: 0, nodes };
        let mut of = vec![NONE; nodes];
        let mut bodies: Vec<Body> = Vec::new();
        for i in 0..nodes {
            budget.check(i as f64 / nodes as f64)?;
            if of[i] != NONE {
                continue;
            }
            if let Some(r) = bodies.iter().position(|b| s.fits(i, b)) {
                of[i] = r as u32;
                bodies[r].members.push(i as u32);
                continue;
            }
            if let Some(b) = s.seed(i, &of)? {
                for &m in &b.members {
                    of[m as usize] = bodies.len() as u32;
                }
                bodies.push(b);
            }
        }
        let tr = |i: usize| &traj[i * frames..(i + 1) * frames];
        // ITS for every node: the left-over nodes need it, and a body is kept only where it
        // is smaller than ITS for its members (see the module doc).
        let mut keys_of: Vec<Option<Vec<u32>>> = (0..nodes)
            .into_par_iter()
            .map(|i| Some(simplify(tr(i), &[tr(i)], eps)))
            .collect();
        let mut kept: Vec<Body> = Vec::with_capacity(bodies.len());
        for b in bodies {
            let table = b.members.len() * varint_len(kept.len() as u64 + 1);
            let body_cost = 12 + (frames - 1) * 28 + 12 * b.members.len() + table;
            let its_cost: usize = b.members.iter().map(|&m| track_len(keys_of[m as usize].as_deref().unwrap_or(&[]))).sum();
            if body_cost < its_cost {
                for &m in &b.members {
                    of[m as usize] = kept.len() as u32;
                }
                kept.push(b);
            } else {
                for &m in &b.members {
                    of[m as usize] = NONE;
                }
            }
        }
        let bodies = kept;
        let left: Vec<usize> = (0..nodes).filter(|&i| of[i] == NONE).collect();
        let keys: Vec<Vec<u32>> = left.iter().map(|&i| keys_of[i].take().unwrap_or_default()).collect();

        let mut w = Writer::new();
        write_header(&mut w, MAGIC, frames, nodes);
        w.varint(bodies.len() as u64);
        for &b in &of {
            w.varint(if b == NONE { 0 } else { u64::from(b) + 1 });
        }
        for b in &bodies {
            w.f32x3(b.c0);
            for (q, t) in b.q.iter().zip(&b.t) {
                for c in q {
                    w.f32(*c);
                }
                w.f32x3(*t);
            }
        }
        for (i, &b) in of.iter().enumerate() {
            if b != NONE {
                w.f32x3(tr(i)[0]);
            }
        }
        for (&i, k) in left.iter().zip(&keys) {
            write_track(&mut w, tr(i), k);
        }
        let mut enc = Encoded { bytes: w.buf, ..Default::default() };
        enc.info.rbs = Some(bodies.len());
        enc.info.uns = Some(left.len());
        enc.info.its_keys = Some(keys.iter().map(Vec::len).sum());
        Ok(enc)
    }

    fn decode(&self, bytes: &[u8], shape: Shape) -> Result<Vec<f32>> {
        let (frames, nodes) = (shape.frames, shape.nodes);
        if frames == 0 {
            bail!("no frames");
        }
        let mut r = Reader::new(bytes, "RBD+ITS stream");
        expect_header(&mut r, MAGIC, frames, nodes)?;
        let n_bodies = r.index(nodes / 3 + 1, "body count")?;
        let mut of = Vec::with_capacity(nodes);
        for _ in 0..nodes {
            of.push(r.index(n_bodies + 1, "body index")?);
        }
        let mut tf: Vec<Vec<Stored>> = Vec::with_capacity(n_bodies);
        // Each body needs 12 + (frames − 1) × 28 bytes; check before allocating.
        if r.remaining() < n_bodies.saturating_mul(12 + (frames - 1) * 28) {
            bail!("truncated: {n_bodies} bodies do not fit in {} bytes", r.remaining());
        }
        for _ in 0..n_bodies {
            let c0 = r.f32x3()?;
            let mut v = Vec::with_capacity(frames - 1);
            for _ in 1..frames {
                let q = [r.f32()?, r.f32()?, r.f32()?, r.f32()?];
                v.push(Stored::new(q, c0, r.f32x3()?));
            }
            tf.push(v);
        }
        let mut out = vec![0f32; shape.len()];
        for i in 0..nodes {
            if of[i] != 0 {
                let p = r.f32x3()?;
                out[i * 3..][..3].copy_from_slice(&p);
                for (f, t) in tf[of[i] - 1].iter().enumerate() {
                    out[((f + 1) * nodes + i) * 3..][..3].copy_from_slice(&t.apply(p));
                }
            }
        }
        for i in 0..nodes {
            if of[i] == 0 {
                read_track(&mut r, frames, |t, p| out[(t * nodes + i) * 3..][..3].copy_from_slice(&p))?;
            }
        }
        r.finish()?;
        Ok(out)
    }
}
