//! Bytes of the baseline codecs, in the format crate's primitives (SPEC §3.2): little-endian
//! scalars, LEB128 varints, zigzag for signed values. They read with its bounds-checked
//! [`Reader`], which fails with "truncated" instead of panicking, so the baseline decoders are
//! safe on any bytes; [`ReadExt`] adds the two reads they need beyond it.

use anyhow::{bail, Result};
use crb_decoder::bytes::{put_svarint, put_uvarint};
pub use crb_decoder::bytes::Reader;

/// Zigzag: 0, -1, 1, -2, 2 … → 0, 1, 2, 3, 4 ….
#[inline(always)]
pub fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

/// Number of bytes [`Writer::varint`] spends on `v`.
#[inline(always)]
pub fn varint_len(v: u64) -> usize {
    (64 - (v | 1).leading_zeros() as usize).div_ceil(7)
}

/// Growable output buffer.
#[derive(Default, Debug)]
pub struct Writer {
    /// Bytes written so far.
    pub buf: Vec<u8>,
}

impl Writer {
    /// An empty writer.
    pub fn new() -> Self {
        Self::default()
    }
    /// Raw bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        self.buf.extend_from_slice(b);
    }
    /// One byte.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// u32, little endian.
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// f32, little endian.
    pub fn f32(&mut self, v: f32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// f64, little endian.
    pub fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Three f32.
    pub fn f32x3(&mut self, v: [f32; 3]) {
        for c in v {
            self.f32(c);
        }
    }
    /// Unsigned LEB128 varint.
    #[inline]
    pub fn varint(&mut self, v: u64) {
        put_uvarint(&mut self.buf, v);
    }
    /// Signed varint (zigzag, then LEB128).
    #[inline]
    pub fn svarint(&mut self, v: i64) {
        put_svarint(&mut self.buf, v);
    }
}

/// The reads the baseline formats add to the format crate's [`Reader`].
pub trait ReadExt {
    /// Three f32.
    fn f32x3(&mut self) -> Result<[f32; 3]>;
    /// A varint that must be below `limit` (a count or an index), as usize.
    fn index(&mut self, limit: usize, what: &str) -> Result<usize>;
}

impl ReadExt for Reader<'_> {
    fn f32x3(&mut self) -> Result<[f32; 3]> {
        Ok([self.f32()?, self.f32()?, self.f32()?])
    }

    fn index(&mut self, limit: usize, what: &str) -> Result<usize> {
        let v = self.uvarint()?;
        if v >= limit as u64 {
            bail!("{what} {v} out of range (limit {limit})");
        }
        Ok(v as usize)
    }
}

/// Checks a format's 4-byte magic and its frame and node counts against the expected shape.
pub fn expect_header(r: &mut Reader<'_>, magic: &[u8; 4], frames: usize, nodes: usize) -> Result<()> {
    if r.bytes(4)? != magic {
        bail!("bad magic: not a {} stream", String::from_utf8_lossy(magic));
    }
    let (f, n) = (r.u32()? as usize, r.u32()? as usize);
    if f != frames || n != nodes {
        bail!("stream holds {f} frames × {n} nodes, expected {frames} × {nodes}");
    }
    Ok(())
}

/// Writes the header [`expect_header`] reads.
pub fn write_header(w: &mut Writer, magic: &[u8; 4], frames: usize, nodes: usize) {
    w.bytes(magic);
    w.u32(frames as u32);
    w.u32(nodes as u32);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_round_trip_and_truncation_is_an_error() {
        let vals = [0i64, 1, -1, 63, -64, 64, 1 << 40, i64::MIN, i64::MAX];
        let mut w = Writer::new();
        for v in vals {
            w.svarint(v);
        }
        let mut r = Reader::new(&w.buf, "test");
        for v in vals {
            assert_eq!(r.svarint().unwrap(), v);
        }
        r.finish().unwrap();
        for cut in 0..w.buf.len() {
            let mut r = Reader::new(&w.buf[..cut], "test");
            assert!(vals.iter().any(|_| r.svarint().is_err()));
        }
        for v in [0u64, 127, 128, 1 << 35, u64::MAX] {
            let mut w = Writer::new();
            w.varint(v);
            assert_eq!(w.buf.len(), varint_len(v));
        }
    }
}
