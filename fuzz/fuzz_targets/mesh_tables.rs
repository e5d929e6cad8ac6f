//! The mesh tables past their checksums: the input is the `FACE` and `NODE` bodies of
//! a file, put into meshed_boxes (a default-profile vector with faces) with valid CRCs, so the
//! fuzzer reaches the triangle runs (SPEC §7) and the node prediction through them (§5.1),
//! which arbitrary bytes rarely do. Input: a little-endian u16 split, then the bytes; `FACE` is
//! the bytes before the split, `NODE` the rest, padded with zeros to 3 bytes a node.
#![no_main]

use crb_decoder::container::{pack_body, write_section};
use crb_decoder::format::{tag, PREAMBLE_BYTES};
use crb_decoder::{CrbFile, Limits};
use libfuzzer_sys::fuzz_target;

const BASE: &[u8] = include_bytes!("../../format-spec/vectors/meshed_boxes.crb");

fuzz_target!(|data: &[u8]| {
    let Some((split, rest)) = data.split_first_chunk::<2>() else { return };
    let at = usize::from(u16::from_le_bytes(*split)).min(rest.len());
    let (face, node) = rest.split_at(at);
    let mut file = BASE[..PREAMBLE_BYTES].to_vec();
    let mut pos = PREAMBLE_BYTES;
    let mut nodes = 0;
    while pos < BASE.len() {
        let len = u32::from_le_bytes(BASE[pos..pos + 4].try_into().unwrap()) as usize;
        let section: [u8; 4] = BASE[pos + 4..pos + 8].try_into().unwrap();
        let payload = &BASE[pos + 8..pos + 8 + len];
        pos += 12 + len;
        match section {
            tag::HEAD => {
                nodes = u32::from_le_bytes(payload[6..10].try_into().unwrap()) as usize;
                write_section(&mut file, section, payload);
            }
            tag::FACE => write_section(&mut file, section, &pack_body(face, false)),
            tag::NODE => {
                let mut raw = node.to_vec();
                raw.resize(raw.len().max(3 * nodes), 0);
                write_section(&mut file, section, &pack_body(&raw, false));
            }
            _ => write_section(&mut file, section, payload),
        }
    }
    if let Ok(file) = CrbFile::parse_with_limits(&file, &Limits { max_memory_bytes: 64 << 20 }) {
        let mut out = vec![0f32; file.header().nodes as usize * 3];
        for f in 0..file.header().frames {
            file.frame_into(f, &mut out).expect("frames of a parsed file decode");
        }
    }
});
