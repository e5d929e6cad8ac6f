//! Raw appended data in XML VTK files, moved inline before `vtkio` parses them.
//!
//! In: the bytes of a `.vtu` / `.vtp`. Out: when the file ends in `<AppendedData
//! encoding="raw">` (what VTK's writers and ParaView write by default), the same file with
//! every `format="appended"` DataArray holding its block inline as base64 (`format="binary"`,
//! laid out as VTK writes inline binary: header and data as one base64 run, or for compressed
//! arrays the header and the compressed data as two), and the AppendedData element gone;
//! otherwise the file unchanged. vtkio reads appended data only when it is base64.
//!
//! A block is `[n][data]` (n bytes), or compressed `[nb][nu][np][cs_1 .. cs_nb][data]` (the
//! compressed sizes summed), each number of the file's `header_type` (UInt32 unless UInt64)
//! in its byte order. Safe for untrusted input: every size is checked against the bytes there
//! are before anything is copied, so the output is at most 4/3 of the input and some tags.

use std::borrow::Cow;

use base64::Engine as _;
use quick_xml::events::{BytesStart, Event};

use super::InputErrorKind;

/// A `format="appended"` DataArray tag: where it lies in the file, and its block.
struct Appended {
    tag: std::ops::Range<usize>,
    empty: bool,
    name: String,
    offset: u64,
    /// The tag's attributes but `format` and `offset`, as written (` key="value"` each).
    attributes: Vec<u8>,
}

/// The file with its raw appended blocks inline (see the module docs).
pub(super) fn inline_raw(bytes: &[u8]) -> Result<Cow<'_, [u8]>, InputErrorKind> {
    let malformed = |m: String| InputErrorKind::Malformed(m);
    let mut reader = quick_xml::Reader::from_reader(bytes);
    let (mut header_bytes, mut big_endian, mut compressed) = (4usize, false, false);
    let mut arrays = Vec::new();
    // Where the AppendedData element starts, and its data (after the underscore).
    let (element, data) = loop {
        let start = reader.buffer_position() as usize;
        let (e, empty) = match reader.read_event() {
            // Malformed XML and files without appended data are left to vtkio.
            Ok(Event::Eof) | Err(_) => return Ok(Cow::Borrowed(bytes)),
            Ok(Event::Start(e)) => (e, false),
            Ok(Event::Empty(e)) => (e, true),
            Ok(_) => continue,
        };
        let end = reader.buffer_position() as usize;
        match e.local_name().as_ref() {
            b"VTKFile" => {
                header_bytes = if attribute(&e, "header_type").as_deref() == Some("UInt64") { 8 } else { 4 };
                big_endian = attribute(&e, "byte_order").as_deref() == Some("BigEndian");
                compressed = match attribute(&e, "compressor").as_deref() {
                    None | Some("") => false,
                    Some("vtkZLibDataCompressor" | "vtkLZ4DataCompressor" | "vtkLZMADataCompressor") => true,
                    // Only raw data is rewritten; vtkio names the compressor it lacks.
                    Some(_) => return Ok(Cow::Borrowed(bytes)),
                };
            }
            b"DataArray" if attribute(&e, "format").as_deref() == Some("appended") => {
                let name = attribute(&e, "Name").unwrap_or_default();
                let offset = attribute(&e, "offset").and_then(|o| o.trim().parse().ok()).ok_or_else(|| malformed(format!("appended array {name:?} has no offset")))?;
                let mut attributes = Vec::new();
                for a in e.attributes().flatten() {
                    if !matches!(a.key.as_ref(), b"format" | b"offset") {
                        attributes.extend_from_slice(b" ");
                        attributes.extend_from_slice(a.key.as_ref());
                        attributes.extend_from_slice(b"=\"");
                        attributes.extend_from_slice(&a.value);
                        attributes.extend_from_slice(b"\"");
                    }
                }
                arrays.push(Appended { tag: start..end, empty, name, offset, attributes });
            }
            b"AppendedData" => {
                if attribute(&e, "encoding").as_deref() != Some("raw") {
                    return Ok(Cow::Borrowed(bytes));
                }
                let underscore = bytes[end..].iter().position(|&c| c == b'_').ok_or_else(|| malformed("the appended data has no leading underscore".into()))?;
                break (start, end + underscore + 1);
            }
            _ => {}
        }
    };
    let number = |at: usize| -> Option<u64> {
        let b = bytes.get(at..at.checked_add(header_bytes)?)?;
        let mut v = [0u8; 8];
        Some(if big_endian {
            v[8 - header_bytes..].copy_from_slice(b);
            u64::from_be_bytes(v)
        } else {
            v[..header_bytes].copy_from_slice(b);
            u64::from_le_bytes(v)
        })
    };
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b).into_bytes();
    let mut out = Vec::with_capacity(bytes.len() / 3 * 4);
    let (mut copied, mut last_block_end) = (0, data);
    for array in &arrays {
        let short = || InputErrorKind::Truncated(format!("appended array {:?} (at offset {}) runs past the end of the file", array.name, array.offset));
        let start = usize::try_from(array.offset).ok().and_then(|o| o.checked_add(data)).ok_or_else(short)?;
        let (header_len, data_len) = if compressed {
            // nb blocks: 3 + nb numbers of header, then the compressed sizes' sum of data.
            let blocks = number(start).ok_or_else(short)?;
            let header_len = usize::try_from(blocks).ok().and_then(|b| b.checked_add(3)).and_then(|n| n.checked_mul(header_bytes)).filter(|&n| n <= bytes.len()).ok_or_else(short)?;
            let mut sum = 0u64;
            for k in 0..blocks as usize {
                sum = sum.checked_add(number(start + (3 + k) * header_bytes).ok_or_else(short)?).ok_or_else(short)?;
            }
            (header_len, sum)
        } else {
            (header_bytes, number(start).ok_or_else(short)?)
        };
        let end = usize::try_from(data_len).ok().and_then(|n| n.checked_add(start + header_len)).filter(|&e| e <= bytes.len()).ok_or_else(short)?;
        out.extend_from_slice(&bytes[copied..array.tag.start]);
        out.extend_from_slice(b"<DataArray");
        out.extend_from_slice(&array.attributes);
        out.extend_from_slice(b" format=\"binary\">");
        if compressed {
            out.extend(b64(&bytes[start..start + header_len]));
            out.extend(b64(&bytes[start + header_len..end]));
        } else {
            out.extend(b64(&bytes[start..end]));
        }
        if array.empty {
            out.extend_from_slice(b"</DataArray>");
        }
        copied = array.tag.end;
        last_block_end = last_block_end.max(end);
    }
    // The AppendedData element ends after its last block.
    const CLOSE: &[u8] = b"</AppendedData>";
    let close = bytes[last_block_end..].windows(CLOSE.len()).position(|w| w == CLOSE).ok_or_else(|| InputErrorKind::Truncated("the appended data has no </AppendedData>".into()))?;
    out.extend_from_slice(&bytes[copied..element]);
    out.extend_from_slice(&bytes[last_block_end + close + CLOSE.len()..]);
    Ok(Cow::Owned(out))
}

/// Attribute `name` of `e`, as text.
fn attribute(e: &BytesStart<'_>, name: &str) -> Option<String> {
    e.try_get_attribute(name).ok().flatten().map(|a| String::from_utf8_lossy(&a.value).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vtp(header: &str, compressor: &str, appended: &[u8]) -> Vec<u8> {
        let head = format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"{header}\"{compressor}>\n\
             <PolyData><Piece NumberOfPoints=\"1\"><Points><DataArray type=\"Float32\" Name=\"p\" NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/>\
             </Points></Piece></PolyData>\n<AppendedData encoding=\"raw\">\n_"
        );
        [head.as_bytes(), appended, b"\n</AppendedData>\n</VTKFile>\n"].concat()
    }

    #[test]
    fn raw_blocks_become_inline_base64() {
        let points: Vec<u8> = [1f32, 2.0, 3.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let block = [&12u64.to_le_bytes()[..], &points].concat();
        let file = vtp("UInt64", "", &block);
        let inline = String::from_utf8(inline_raw(&file).unwrap().into_owned()).unwrap();
        let b64 = base64::engine::general_purpose::STANDARD.encode(&block);
        assert!(inline.contains(&format!(" Name=\"p\" NumberOfComponents=\"3\" format=\"binary\">{b64}</DataArray>")), "{inline}");
        assert!(!inline.contains("AppendedData") && inline.ends_with("</VTKFile>\n"), "{inline}");
    }

    #[test]
    fn test_block_sizes_past_the_end_are_truncation() {
        for (header, block) in [("UInt32", &[0xff, 0xff, 0xff, 0x7f, 0, 0][..]), ("UInt64", &[1, 0, 0][..])] {
            assert!(matches!(inline_raw(&vtp(header, "", block)), Err(InputErrorKind::Truncated(_))), "{header}");
        }
        // Compressed: a block count whose header alone would not fit, and sizes that overflow.
        let huge: Vec<u8> = [u32::MAX, 0, 0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let zlib = " compressor=\"vtkZLibDataCompressor\"";
        assert!(matches!(inline_raw(&vtp("UInt32", zlib, &huge)), Err(InputErrorKind::Truncated(_))));
        let overflow: Vec<u8> = [2u64, 0, 0, u64::MAX, 2].iter().flat_map(|v| v.to_le_bytes()).collect();
        assert!(matches!(inline_raw(&vtp("UInt64", zlib, &overflow)), Err(InputErrorKind::Truncated(_))));
    }
}
