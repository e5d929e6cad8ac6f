//! The chunked container (SPEC §2, §3): preamble, then sections of
//! `length u32 | type [u8; 4] | payload | CRC-32 u32`, and the codec header of each body.


use crate::bytes::Reader;
use crate::error::{Error, ErrorKind, Result};
use crate::format::{codec, DEFLATE_MAX_RATIO, PREAMBLE_BYTES, SECTION_OVERHEAD_BYTES, SIGNATURE, VERSION_MAJOR};
use crate::limits::Budget;

/// Largest payload a section may declare (SPEC §3): 1 GiB.
pub const MAX_SECTION_BYTES: u32 = 1 << 30;

/// One framed section, its CRC already checked.
#[derive(Clone, Copy, Debug)]
pub struct Section<'a> {
    /// Four-letter type.
    pub tag: [u8; 4],
    /// Payload bytes.
    pub payload: &'a [u8],
}

impl Section<'_> {
    /// The type as text, for messages.
    pub fn name(&self) -> String {
        tag_name(self.tag)
    }

    /// Ancillary sections (lower-case first letter) may be skipped by readers that do not
    /// know them (SPEC §3).
    pub fn is_ancillary(&self) -> bool {
        self.tag[0].is_ascii_lowercase()
    }
}

/// A section type as text, with non-printing bytes escaped.
pub fn tag_name(tag: [u8; 4]) -> String {
    tag.iter().map(|&b| if b.is_ascii_graphic() { char::from(b) } else { '?' }).collect()
}

/// Checks the preamble; returns the minor version. `Ok(None)`: fewer than 12 bytes so far.
pub fn parse_preamble(data: &[u8]) -> Result<Option<u16>> {
    let n = data.len().min(SIGNATURE.len());
    if data[..n] != SIGNATURE[..n] {
        return Err(ErrorKind::BadSignature.into());
    }
    if data.len() < PREAMBLE_BYTES {
        return Ok(None);
    }
    let major = u16::from_le_bytes([data[8], data[9]]);
    let minor = u16::from_le_bytes([data[10], data[11]]);
    if major != VERSION_MAJOR {
        return Err(ErrorKind::UnsupportedVersion { major, minor }.into());
    }
    Ok(Some(minor))
}

/// Splits the next section off the front of `data`. `Ok(None)`: the section is not complete
/// yet (a stream may bring the rest; a whole file is then truncated). On success also returns
/// the number of bytes the section took.
pub fn next_section(data: &[u8]) -> Result<Option<(Section<'_>, usize)>> {
    if data.len() < 8 {
        return Ok(None);
    }
    let len = u32::from_le_bytes([data[0], data[1], data[2], data[3]]);
    let tag = [data[4], data[5], data[6], data[7]];
    if !tag.iter().all(|b| b.is_ascii_alphabetic() || *b == b'_') {
        return Err(Error::malformed(format!("section type {:?} is not four letters (SPEC §3)", tag_name(tag))));
    }
    if len > MAX_SECTION_BYTES {
        return Err(Error::malformed(format!(
            "section {} declares {len} bytes, over the limit of {MAX_SECTION_BYTES} (SPEC §3)",
            tag_name(tag)
        )));
    }
    let total = SECTION_OVERHEAD_BYTES + len as usize;
    if data.len() < total {
        return Ok(None);
    }
    let payload = &data[8..8 + len as usize];
    let stored_crc = u32::from_le_bytes(data[total - 4..total].try_into().expect("4 bytes"));
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(&tag);
    hasher.update(payload);
    if hasher.finalize() != stored_crc {
        return Err(ErrorKind::Checksum { section: tag_name(tag) }.into());
    }
    Ok(Some((Section { tag, payload }, total)))
}

/// Appends a framed section (the encoder's half of [`next_section`]).
pub fn write_section(out: &mut Vec<u8>, tag: [u8; 4], payload: &[u8]) {
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&tag);
    out.extend_from_slice(payload);
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(&tag);
    hasher.update(payload);
    out.extend_from_slice(&hasher.finalize().to_le_bytes());
}

/// Decodes a section body (SPEC §3.1): `codec u8 | raw length varint | data`, inflating when
/// the codec says so. The raw length is charged to `budget` before anything is allocated and
/// must be reachable from the compressed size.
pub fn unpack_body(section: &Section<'_>, budget: &mut Budget) -> Result<Vec<u8>> {
    let name = section.name();
    let mut r = Reader::new(section.payload, "section body header");
    let codec_id = r.u8()?;
    let raw_len = r.uvarint()?;
    let data = &section.payload[r.position()..];
    match codec_id {
        codec::STORED => {
            if raw_len != data.len() as u64 {
                return Err(Error::malformed(format!(
                    "section {name} says {raw_len} stored bytes but holds {} (SPEC §3.1)",
                    data.len()
                )));
            }
            budget.reserve(raw_len)?;
            Ok(data.to_vec())
        }
        codec::DEFLATE => {
            // raw_len ≤ DEFLATE_MAX_RATIO × compressed + 64: more cannot come out of deflate.
            if raw_len > DEFLATE_MAX_RATIO * data.len() as u64 + 64 {
                return Err(Error::malformed(format!(
                    "section {name} claims {raw_len} bytes from {} deflated bytes (SPEC §3.1)",
                    data.len()
                )));
            }
            budget.reserve(raw_len)?;
            let capacity = usize::try_from(raw_len)
                .map_err(|_| Error::malformed(format!("section {name} declares {raw_len} bytes, more than this machine addresses")))?;
            // miniz_oxide's inflate, without flate2's reader around it: the .wasm is smaller.
            let out = miniz_oxide::inflate::decompress_to_vec_with_limit(data, capacity).map_err(|e| match e.status {
                miniz_oxide::inflate::TINFLStatus::HasMoreOutput => Error::malformed(format!("section {name} inflates to more than the {raw_len} bytes its header says (SPEC §3.1)")),
                _ => Error::malformed(format!("section {name}: bad deflate stream ({e}) (SPEC §3.1)")),
            })?;
            if out.len() as u64 != raw_len {
                return Err(Error::malformed(format!(
                    "section {name} inflates to {} bytes, header says {raw_len} (SPEC §3.1)",
                    out.len()
                )));
            }
            Ok(out)
        }
        other => Err(Error::malformed(format!("section {name}: unknown codec {other} (SPEC §3.1)"))),
    }
}

/// Encodes a section body: deflated when that is smaller, else stored (the encoder's half of
/// [`unpack_body`]).
pub fn pack_body(raw: &[u8], allow_deflate: bool) -> Vec<u8> {
    let stored = |out: &mut Vec<u8>| {
        out.push(codec::STORED);
        crate::bytes::put_uvarint(out, raw.len() as u64);
        out.extend_from_slice(raw);
    };
    let mut out = Vec::new();
    if allow_deflate && raw.len() > 16 {
        use std::io::Write;
        let mut enc = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::best());
        enc.write_all(raw).expect("writing to a Vec cannot fail");
        let deflated = enc.finish().expect("writing to a Vec cannot fail");
        if deflated.len() + 2 < raw.len() {
            out.push(codec::DEFLATE);
            crate::bytes::put_uvarint(&mut out, raw.len() as u64);
            out.extend_from_slice(&deflated);
            return out;
        }
    }
    stored(&mut out);
    out
}
