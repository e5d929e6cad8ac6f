//! A generic error-bounded codec: the reference in `shared/datasets/README.md`.
//!
//! In: the scene and ε. Every coordinate is quantised on a uniform grid of step 2ε/√3 (less a
//! float32 rounding margin), so each axis is off by at most ε/√3 and the Euclidean error by at
//! most ε. Each node's grid trajectory is coded as a temporal delta of first order
//! (`q[t] − q[t−1]`) or second order (`q[t] − 2q[t−1] + q[t−2]`), whichever costs fewer varint
//! bytes for that node, as zigzag varints, then the whole stream is entropy coded with zstd
//! (level 19) or deflate (level 9).
//!
//! Out: `GENC` header (frames, nodes, grid origin and step, backend) + compressed payload:
//! one order byte per node; every node's frame-0 grid point as a difference from the previous
//! node's (x, y, z; node order is usually spatially coherent); then per node, per axis, the
//! residuals of frames 1.. . Of the layouts tried on `../shared/datasets` (node- or
//! frame-major, axes interleaved or in planes, frame 0 inline or apart), this one came closest
//! to the README's reference figures on all three datasets together.

use std::io::{Read, Write};

use anyhow::{bail, Result};
use crb_encoder::scene::Scene;
use rayon::prelude::*;

use super::{node_major, Budget, Encoded, Method, Shape};
use crate::bytes::{expect_header, varint_len, write_header, zigzag, Reader, Writer};

const MAGIC: &[u8; 4] = b"GENC";
/// zstd level of the reference figures.
pub const ZSTD_LEVEL: i32 = 19;
/// deflate level (flate2's best).
pub const DEFLATE_LEVEL: u32 = 9;

/// Entropy coder behind the varint stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// zstd, level [`ZSTD_LEVEL`].
    Zstd,
    /// raw deflate, level [`DEFLATE_LEVEL`].
    Deflate,
}

/// The zigzag-varint stream before entropy coding, and the grid it quantises to.
pub struct Stream {
    /// Grid origin (the scene's bounding box minimum).
    pub origin: [f64; 3],
    /// Grid step.
    pub step: f64,
    /// Orders, frame-0 points and residuals, as the module's doc lays them out.
    pub payload: Vec<u8>,
}

/// The generic codec's stream of `scene` at `eps`, before zstd or deflate.
pub fn varint_stream(scene: &Scene, eps: f64) -> Result<Stream> {
    let (lo, hi) = scene.bounding_box();
    let origin = lo.map(f64::from);
    let max_abs = (0..3).map(|a| f64::from(lo[a].abs().max(hi[a].abs()))).fold(0.0, f64::max);
    let step = grid_step(eps, max_abs + eps);
    if step.is_nan() || step <= 0.0 {
        bail!("ε = {eps} is below float32 resolution at coordinates of {max_abs}");
    }
    let traj = node_major(scene);
    let frames = scene.frames;
    // Per node: (order, frame-0 grid point, varint bytes of the residuals).
    let per_node: Vec<(u8, [i64; 3], Vec<u8>)> = (0..scene.nodes)
        .into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new(), Vec::new()),
            |(q, r1, r2), i| {
                q.clear();
                q.extend(traj[i * frames..(i + 1) * frames].iter().map(|p| {
                    [0, 1, 2].map(|a| ((f64::from(p[a]) - origin[a]) / step).round() as i64)
                }));
                residuals(q, 1, r1);
                residuals(q, 2, r2);
                let cost = |r: &Vec<i64>| r.iter().map(|&v| varint_len(zigzag(v))).sum::<usize>();
                let (order, r) = if cost(r2) < cost(r1) { (2u8, &*r2) } else { (1u8, &*r1) };
                let mut w = Writer::new();
                for &v in r {
                    w.svarint(v);
                }
                (order, q.first().copied().unwrap_or_default(), w.buf)
            },
        )
        .collect();
    let mut head = Writer::new();
    head.buf.extend(per_node.iter().map(|p| p.0));
    let mut prev = [0i64; 3];
    for (_, q0, _) in &per_node {
        for a in 0..3 {
            head.svarint(q0[a] - prev[a]);
        }
        prev = *q0;
    }
    let mut payload = head.buf;
    for (_, _, b) in &per_node {
        payload.extend_from_slice(b);
    }
    Ok(Stream { origin, step, payload })
}

/// The generic method with one backend.
pub struct Generic {
    backend: Backend,
    name: &'static str,
}

impl Generic {
    /// With zstd.
    pub fn zstd() -> Self {
        Generic { backend: Backend::Zstd, name: "generic+zstd19" }
    }
    /// With deflate.
    pub fn deflate() -> Self {
        Generic { backend: Backend::Deflate, name: "generic+deflate9" }
    }
}

/// Grid step for bound `eps` on coordinates of magnitude up to `max_abs`: 2(ε/√3 − u), where
/// `u` covers the float32 rounding of the decoded value (half an ulp is at most
/// `|x|·2⁻²⁴`; twice that is kept for slack).
pub fn grid_step(eps: f64, max_abs: f64) -> f64 {
    2.0 * (eps / 3f64.sqrt() - max_abs * 2f64.powi(-23))
}

/// Residuals of frames 1.. of one node's grid trajectory `q` of order 1 or 2, axis by axis.
fn residuals(q: &[[i64; 3]], order: u8, out: &mut Vec<i64>) {
    out.clear();
    for a in 0..3 {
        for t in 1..q.len() {
            let r = match (order, t) {
                (1, _) | (2, 1) => q[t][a] - q[t - 1][a],
                _ => q[t][a] - 2 * q[t - 1][a] + q[t - 2][a],
            };
            out.push(r);
        }
    }
}

impl Method for Generic {
    fn name(&self) -> &str {
        self.name
    }

    fn encode(&self, scene: &Scene, eps: f64, _budget: &Budget) -> Result<Encoded> {
        let Stream { origin, step, payload } = varint_stream(scene, eps)?;
        let mut w = Writer::new();
        write_header(&mut w, MAGIC, scene.frames, scene.nodes);
        for o in origin {
            w.f64(o);
        }
        w.f64(step);
        match self.backend {
            Backend::Zstd => {
                w.u8(0);
                w.bytes(&zstd::bulk::compress(&payload, ZSTD_LEVEL)?);
            }
            Backend::Deflate => {
                w.u8(1);
                let mut e = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::new(DEFLATE_LEVEL));
                e.write_all(&payload)?;
                w.bytes(&e.finish()?);
            }
        }
        Ok(Encoded { bytes: w.buf, ..Default::default() })
    }

    fn decode(&self, bytes: &[u8], shape: Shape) -> Result<Vec<f32>> {
        let mut r = Reader::new(bytes, "generic stream");
        expect_header(&mut r, MAGIC, shape.frames, shape.nodes)?;
        let origin = [r.f64()?, r.f64()?, r.f64()?];
        let step = r.f64()?;
        let backend = r.u8()?;
        let body = r.bytes(r.remaining())?;
        // Largest valid payload: an order byte per node and 10-byte varints everywhere.
        let limit = (shape.nodes + shape.len() * 10) as u64;
        let mut payload = Vec::new();
        match backend {
            0 => {
                // One frame, exactly filling the body: trailing bytes are an error.
                match zstd::zstd_safe::find_frame_compressed_size(body) {
                    Ok(n) if n == body.len() => {}
                    _ => bail!("zstd body is not exactly one frame"),
                }
                zstd::stream::read::Decoder::new(body)?.take(limit + 1).read_to_end(&mut payload)?;
            }
            1 => {
                let mut d = flate2::bufread::DeflateDecoder::new(body);
                (&mut d).take(limit + 1).read_to_end(&mut payload)?;
                if !d.into_inner().is_empty() {
                    bail!("trailing bytes after the deflate stream");
                }
            }
            b => bail!("unknown backend {b}"),
        }
        if payload.len() as u64 > limit {
            bail!("payload larger than any valid stream");
        }
        let mut p = Reader::new(&payload, "generic payload");
        let orders = p.bytes(shape.nodes)?.to_vec();
        let (frames, nodes) = (shape.frames, shape.nodes);
        let mut out = vec![0f32; shape.len()];
        let mut first = vec![[0i64; 3]; nodes];
        let mut prev = [0i64; 3];
        for q0 in first.iter_mut() {
            for a in 0..3 {
                q0[a] = prev[a].wrapping_add(p.svarint()?);
            }
            prev = *q0;
        }
        let mut q = vec![0i64; frames];
        for (i, &order) in orders.iter().enumerate() {
            if order != 1 && order != 2 {
                bail!("node {i}: delta order {order} is neither 1 nor 2");
            }
            for a in 0..3 {
                if frames == 0 {
                    break;
                }
                q[0] = first[i][a];
                for t in 1..frames {
                    let v = p.svarint()?;
                    q[t] = match (order, t) {
                        (1, _) | (2, 1) => q[t - 1].wrapping_add(v),
                        _ => v.wrapping_add(q[t - 1].wrapping_mul(2)).wrapping_sub(q[t - 2]),
                    };
                }
                for t in 0..frames {
                    out[(t * nodes + i) * 3 + a] = (origin[a] + q[t] as f64 * step) as f32;
                }
            }
        }
        p.finish()?;
        Ok(out)
    }
}
