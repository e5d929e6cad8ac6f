//! zlib (flate2, default level 6) on the raw float32 bytes: the lossless reference.
//!
//! In: the frame-major float32 positions, little endian. Out: one zlib stream. ε plays no part.

use std::io::{Read, Write};

use anyhow::{bail, Result};
use crb_encoder::scene::Scene;
use flate2::{bufread::ZlibDecoder, write::ZlibEncoder, Compression};

use super::{Budget, Encoded, Method, Shape};

/// Compression level: zlib's default, the setting a user of "zlib" gets.
pub const LEVEL: u32 = 6;

/// The zlib method.
pub struct Zlib;

impl Method for Zlib {
    fn name(&self) -> &str {
        "zlib"
    }
    fn lossless(&self) -> bool {
        true
    }
    fn encode(&self, scene: &Scene, _eps: f64, _budget: &Budget) -> Result<Encoded> {
        let mut raw = Vec::with_capacity(scene.positions.len() * 4);
        for v in &scene.positions {
            raw.extend_from_slice(&v.to_le_bytes());
        }
        let mut enc = ZlibEncoder::new(Vec::new(), Compression::new(LEVEL));
        enc.write_all(&raw)?;
        Ok(Encoded { bytes: enc.finish()?, ..Default::default() })
    }
    fn decode(&self, bytes: &[u8], shape: Shape) -> Result<Vec<f32>> {
        let want = shape.len() * 4;
        let mut raw = Vec::with_capacity(want);
        // Read one byte past the expected size so that trailing data is noticed, and never
        // inflate more than that (a zlib bomb stops here).
        let mut dec = ZlibDecoder::new(bytes);
        (&mut dec).take(want as u64 + 1).read_to_end(&mut raw)?;
        if raw.len() != want {
            bail!("zlib stream holds {} bytes, expected {want}", raw.len());
        }
        if !dec.into_inner().is_empty() {
            bail!("trailing bytes after the zlib stream");
        }
        Ok(raw.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect())
    }
}
