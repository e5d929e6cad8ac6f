//! Decoding on demand agrees with a whole parse: frames asked for in any order (a seeded walk
//! forwards, backwards and in jumps) through the window and its checkpoints are the frames the
//! whole parse gives, and a file the whole parse refuses never panics the window.
#![no_main]

use crb_decoder::{CrbFile, Limits, StreamDecoder};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: (u64, &[u8])| {
    let (seed, data) = input;
    let whole = CrbFile::parse_with_limits(data, &Limits { max_memory_bytes: 64 << 20 });
    // No frame memory: every file with stored positions gets the smallest window. Its budget
    // is larger: it also holds the blocks and a checkpoint (two frames' grid positions) at
    // block 0, where a one-frame file's whole parse holds one frame.
    let mut stream = StreamDecoder::with_frame_memory(Limits { max_memory_bytes: 192 << 20 }, 0);
    let pushed = stream.push(data);
    let Ok(whole) = whole else {
        // Refused whole: the window may refuse later (a block is checked when decoded).
        if pushed.is_ok() {
            for f in 0..stream.frames_ready().min(8) {
                let _ = stream.load_frame(f);
                let _ = stream.decode_ahead();
            }
        }
        return;
    };
    pushed.unwrap();
    assert!(stream.is_complete());
    let frames = whole.header().frames;
    let mut x = vec![0f32; whole.header().nodes as usize * 3];
    let mut y = x.clone();
    let mut state = seed | 1;
    for _ in 0..24 {
        // xorshift64: frames in an order the fuzzer controls.
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let f = (state % u64::from(frames)) as u32;
        stream.load_frame(f).unwrap();
        whole.frame_into(f, &mut x).unwrap();
        stream.file().unwrap().frame_into(f, &mut y).unwrap();
        assert_eq!(x, y, "frame {f}");
        if state & 4 == 0 {
            stream.decode_ahead().unwrap();
        }
    }
});
