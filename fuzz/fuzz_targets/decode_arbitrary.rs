//! Arbitrary bytes: parsing must return an error or a file whose every frame reconstructs.
#![no_main]

use crb_decoder::{CrbFile, Limits};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(file) = CrbFile::parse_with_limits(data, &Limits { max_memory_bytes: 64 << 20 }) {
        let h = file.header();
        let mut out = vec![0f32; h.nodes as usize * 3];
        for f in 0..h.frames.min(64) {
            file.frame_into(f, &mut out).expect("frames of a parsed file decode");
        }
    }
});
