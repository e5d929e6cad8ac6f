//! ITS: Rosen & Popescu's individual trajectory simplification.
//!
//! In: the scene and ε. Each node's trajectory becomes a polyline through its own positions at
//! key time steps, chosen greedily: from a key at `a`, the next key is the furthest `b` such
//! that linear interpolation between the positions at `a` and `b` stays within ε (Euclidean)
//! of the input at every frame in between. The first and last frames are always keys.
//!
//! Out: `ITS1` header, then per node a track: key count, key gaps (varints, gap − 1), key
//! positions (float32). No entropy coding, as in the paper's baseline.
//!
//! The track functions here are shared by TC+ITS (one track per cluster) and RBD+ITS (one per
//! node left over).

use anyhow::{bail, Result};
use crb_encoder::scene::Scene;
use rayon::prelude::*;

use super::{dist, node_major, Budget, Encoded, Method, Shape};
use crate::bytes::{expect_header, varint_len, write_header, ReadExt, Reader, Writer};

const MAGIC: &[u8; 4] = b"ITS1";

/// The position between keys `(ta, a)` and `(tb, b)` at frame `t`, as the decoder computes it:
/// in f64, rounded once to float32.
#[inline(always)]
pub fn lerp(ta: usize, a: [f32; 3], tb: usize, b: [f32; 3], t: usize) -> [f32; 3] {
    let s = (t - ta) as f64 / (tb - ta) as f64;
    [0, 1, 2].map(|k| (f64::from(a[k]) + (f64::from(b[k]) - f64::from(a[k])) * s) as f32)
}

/// Greedy key frames for a polyline through `rep`'s positions that keeps every trajectory in
/// `members` within `eps` at every frame. `rep` itself should be among `members`. Members must
/// be within `eps` of `rep` at every frame (so a segment of length one is always feasible).
pub fn simplify(rep: &[[f32; 3]], members: &[&[[f32; 3]]], eps: f64) -> Vec<u32> {
    let frames = rep.len();
    let mut keys = vec![0u32];
    if frames <= 1 {
        return keys;
    }
    let ok = |a: usize, b: usize| {
        (a + 1..b).all(|t| {
            let p = lerp(a, rep[a], b, rep[b], t);
            members.iter().all(|m| dist(p, m[t]) <= eps)
        })
    };
    let mut a = 0;
    while a < frames - 1 {
        let mut b = a + 1;
        while b + 1 < frames && ok(a, b + 1) {
            b += 1;
        }
        keys.push(b as u32);
        a = b;
    }
    keys
}

/// Writes a track: the key count, the gaps between keys and `rep`'s positions at the keys.
pub fn write_track(w: &mut Writer, rep: &[[f32; 3]], keys: &[u32]) {
    w.varint(keys.len() as u64);
    for k in keys.windows(2) {
        w.varint(u64::from(k[1] - k[0] - 1));
    }
    for &k in keys {
        w.f32x3(rep[k as usize]);
    }
}

/// Reads a track written by [`write_track`] and calls `put(frame, position)` for every frame.
/// Fails if the keys do not start at 0 and end at `frames − 1`.
pub fn read_track(r: &mut Reader, frames: usize, mut put: impl FnMut(usize, [f32; 3])) -> Result<()> {
    let n = r.index(frames + 1, "key count")?;
    if n == 0 || (frames > 1 && n < 2) || (frames == 1 && n != 1) {
        bail!("track of {n} keys for {frames} frames");
    }
    let mut keys = Vec::with_capacity(n);
    keys.push(0usize);
    for _ in 1..n {
        let gap = r.index(frames, "key gap")?;
        let k = keys[keys.len() - 1] + gap + 1;
        if k >= frames {
            bail!("key {k} past the last frame");
        }
        keys.push(k);
    }
    if keys[n - 1] != frames - 1 {
        bail!("track ends at frame {}, not at the last frame", keys[n - 1]);
    }
    let mut pos = Vec::with_capacity(n);
    for _ in 0..n {
        pos.push(r.f32x3()?);
    }
    put(0, pos[0]);
    for s in 1..n {
        let (ta, tb) = (keys[s - 1], keys[s]);
        for t in ta + 1..tb {
            put(t, lerp(ta, pos[s - 1], tb, pos[s], t));
        }
        put(tb, pos[s]);
    }
    Ok(())
}

/// Bytes [`write_track`] spends on a track with these keys.
pub fn track_len(keys: &[u32]) -> usize {
    varint_len(keys.len() as u64) + keys.windows(2).map(|k| varint_len(u64::from(k[1] - k[0] - 1))).sum::<usize>() + 12 * keys.len()
}

/// The ITS method.
pub struct Its;

impl Method for Its {
    fn name(&self) -> &str {
        "ITS"
    }

    fn encode(&self, scene: &Scene, eps: f64, _budget: &Budget) -> Result<Encoded> {
        let traj = node_major(scene);
        let f = scene.frames;
        let keys: Vec<Vec<u32>> = (0..scene.nodes)
            .into_par_iter()
            .map(|i| {
                let t = &traj[i * f..(i + 1) * f];
                simplify(t, &[t], eps)
            })
            .collect();
        let mut w = Writer::new();
        write_header(&mut w, MAGIC, scene.frames, scene.nodes);
        for (i, k) in keys.iter().enumerate() {
            write_track(&mut w, &traj[i * f..(i + 1) * f], k);
        }
        let mut enc = Encoded { bytes: w.buf, ..Default::default() };
        enc.info.its_keys = Some(keys.iter().map(Vec::len).sum());
        Ok(enc)
    }

    fn decode(&self, bytes: &[u8], shape: Shape) -> Result<Vec<f32>> {
        let mut r = Reader::new(bytes, "ITS stream");
        expect_header(&mut r, MAGIC, shape.frames, shape.nodes)?;
        let mut out = vec![0f32; shape.len()];
        for i in 0..shape.nodes {
            read_track(&mut r, shape.frames, |t, p| {
                out[(t * shape.nodes + i) * 3..][..3].copy_from_slice(&p);
            })?;
        }
        r.finish()?;
        Ok(out)
    }
}
