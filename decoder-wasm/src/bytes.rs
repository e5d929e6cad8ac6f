//! Byte-level primitives of the format (SPEC §3.2): little-endian scalars, LEB128 varints and
//! zigzag signed varints. The reader checks the remaining length before every read; the
//! writer half is here too so the encoder and decoder share one definition.

use crate::error::{Error, Result};

/// Longest LEB128 encoding of a u64.
const MAX_VARINT_BYTES: usize = 10;

/// A cursor over a byte slice whose every read is bounds-checked.
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    /// What is being read, for error messages ("NODE section", ...).
    context: &'static str,
}

impl<'a> Reader<'a> {
    /// A reader over `data`; `context` names the structure in error messages.
    pub fn new(data: &'a [u8], context: &'static str) -> Reader<'a> {
        Reader { data, pos: 0, context }
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// Current offset from the start of the slice.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Next `n` bytes.
    pub fn bytes(&mut self, n: usize) -> Result<&'a [u8]> {
        if n > self.remaining() {
            return Err(Error::truncated(format!(
                "{} needs {n} more bytes at offset {}, only {} left",
                self.context,
                self.pos,
                self.remaining()
            )));
        }
        let out = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.bytes(N)?);
        Ok(out)
    }

    /// One byte.
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.array::<1>()?[0])
    }

    /// Little-endian u32.
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    /// Little-endian IEEE-754 binary32.
    pub fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.array()?))
    }

    /// Little-endian IEEE-754 binary64.
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.array()?))
    }

    /// Unsigned LEB128 varint (at most 10 bytes, no overflow past 64 bits).
    pub fn uvarint(&mut self) -> Result<u64> {
        let mut value = 0u64;
        for i in 0..MAX_VARINT_BYTES {
            let byte = self.u8()?;
            let bits = u64::from(byte & 0x7f);
            // The tenth byte may only carry the top bit of a u64.
            if i == MAX_VARINT_BYTES - 1 && bits > 1 {
                return Err(Error::malformed(format!("{}: varint overflows 64 bits", self.context)));
            }
            value |= bits << (7 * i);
            if byte & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err(Error::malformed(format!("{}: varint longer than 10 bytes", self.context)))
    }

    /// Zigzag-coded signed varint.
    pub fn svarint(&mut self) -> Result<i64> {
        let u = self.uvarint()?;
        Ok(((u >> 1) as i64) ^ -((u & 1) as i64))
    }

    /// `prev` plus the next zigzag varint: one step of a delta-coded sequence (node
    /// coordinates, face and UN node indices). A delta that would carry the sum past i64 is an
    /// error naming `what`, not a wrap.
    pub fn svarint_delta(&mut self, prev: i64, what: &str) -> Result<i64> {
        let delta = self.svarint()?;
        prev.checked_add(delta)
            .ok_or_else(|| Error::malformed(format!("{}: {what} delta {delta} overflows 64 bits", self.context)))
    }

    /// Unsigned varint that must fit a `u32` and be at most `max`; `what` names the field.
    pub fn count(&mut self, max: u64, what: &str) -> Result<u32> {
        let v = self.uvarint()?;
        if v > max || v > u64::from(u32::MAX) {
            return Err(Error::malformed(format!(
                "{}: {what} is {v}, over the limit of {max}",
                self.context
            )));
        }
        Ok(v as u32)
    }

    /// Error unless every byte was consumed.
    pub fn finish(&self) -> Result<()> {
        if self.remaining() != 0 {
            return Err(Error::malformed(format!(
                "{}: {} unused bytes at the end",
                self.context,
                self.remaining()
            )));
        }
        Ok(())
    }
}

/// Appends an unsigned LEB128 varint.
pub fn put_uvarint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Appends a zigzag-coded signed varint.
pub fn put_svarint(out: &mut Vec<u8>, v: i64) {
    put_uvarint(out, ((v << 1) ^ (v >> 63)) as u64);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_round_trip_at_the_edges() {
        let values = [0i64, 1, -1, 63, -64, 64, 1 << 31, -(1 << 31), i64::MAX, i64::MIN];
        let mut buf = Vec::new();
        for &v in &values {
            put_svarint(&mut buf, v);
        }
        let mut r = Reader::new(&buf, "test");
        for &v in &values {
            assert_eq!(r.svarint().unwrap(), v);
        }
        r.finish().unwrap();
    }

    #[test]
    fn varint_with_eleven_bytes_is_rejected() {
        let buf = [0xffu8; 11];
        assert!(Reader::new(&buf, "test").uvarint().is_err());
    }

    #[test]
    fn varint_overflowing_64_bits_is_rejected() {
        let mut buf = vec![0xffu8; 9];
        buf.push(0x02);
        assert!(Reader::new(&buf, "test").uvarint().is_err());
    }

    #[test]
    fn read_past_end_is_truncated_not_panic() {
        let mut r = Reader::new(&[1, 2, 3], "test");
        assert!(r.u32().is_err());
        assert!(Reader::new(&[0x80], "test").uvarint().is_err());
    }
}
