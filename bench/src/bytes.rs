//! Byte writer and bounds-checked byte reader shared by the baseline codecs.
//!
//! All integers are little endian; varints are LEB128 (7 bits a byte, low bits first);
//! signed values go through zigzag first. Every read checks the remaining length and fails
//! with "truncated" instead of panicking, so the baseline decoders are safe on any bytes.

use anyhow::{bail, Result};

/// Zigzag: 0, -1, 1, -2, 2 … → 0, 1, 2, 3, 4 ….
#[inline(always)]
pub fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

/// Inverse of [`zigzag`].
#[inline(always)]
pub fn unzigzag(v: u64) -> i64 {
    ((v >> 1) as i64) ^ -((v & 1) as i64)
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
    pub fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.buf.push((v as u8) | 0x80);
            v >>= 7;
        }
        self.buf.push(v as u8);
    }
    /// Signed varint (zigzag, then LEB128).
    #[inline]
    pub fn svarint(&mut self, v: i64) {
        self.varint(zigzag(v));
    }
}

/// Bounds-checked reader over a byte slice.
#[derive(Debug)]
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Reader { data, pos: 0 }
    }
    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }
    /// Fails unless every byte has been read.
    pub fn finish(&self) -> Result<()> {
        if self.remaining() != 0 {
            bail!("{} trailing bytes", self.remaining());
        }
        Ok(())
    }
    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        // remaining >= n, checked before slicing.
        if self.remaining() < n {
            bail!("truncated: need {n} bytes, {} left", self.remaining());
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    /// One byte.
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }
    /// u32, little endian.
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    /// f32, little endian.
    pub fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    /// f64, little endian.
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    /// Three f32.
    pub fn f32x3(&mut self) -> Result<[f32; 3]> {
        Ok([self.f32()?, self.f32()?, self.f32()?])
    }
    /// Unsigned LEB128 varint of at most 10 bytes.
    #[inline]
    pub fn varint(&mut self) -> Result<u64> {
        let mut v = 0u64;
        for shift in (0..70).step_by(7) {
            let b = self.u8()?;
            if shift == 63 && b > 1 {
                bail!("varint overflows 64 bits");
            }
            v |= u64::from(b & 0x7f) << shift;
            if b < 0x80 {
                return Ok(v);
            }
        }
        bail!("varint longer than 10 bytes")
    }
    /// Signed varint.
    #[inline]
    pub fn svarint(&mut self) -> Result<i64> {
        Ok(unzigzag(self.varint()?))
    }
    /// A varint that must be below `limit` (a count or an index), as usize.
    pub fn index(&mut self, limit: usize, what: &str) -> Result<usize> {
        let v = self.varint()?;
        if v >= limit as u64 {
            bail!("{what} {v} out of range (limit {limit})");
        }
        Ok(v as usize)
    }
}

/// Checks a format's 4-byte magic and its frame and node counts against the expected shape.
pub fn expect_header(r: &mut Reader, magic: &[u8; 4], frames: usize, nodes: usize) -> Result<()> {
    if r.take(4)? != magic {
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
        let mut r = Reader::new(&w.buf);
        for v in vals {
            assert_eq!(r.svarint().unwrap(), v);
        }
        r.finish().unwrap();
        for cut in 0..w.buf.len() {
            let mut r = Reader::new(&w.buf[..cut]);
            assert!(vals.iter().any(|_| r.svarint().is_err()));
        }
        for v in [0u64, 127, 128, 1 << 35, u64::MAX] {
            let mut w = Writer::new();
            w.varint(v);
            assert_eq!(w.buf.len(), varint_len(v));
        }
    }
}
