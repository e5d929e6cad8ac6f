//! The same result however the input is split: a streamed parse agrees with a whole parse.
#![no_main]

use crb_decoder::{CrbFile, Limits, StreamDecoder};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: (u16, &[u8])| {
    let (split, data) = input;
    let limits = Limits { max_memory_bytes: 64 << 20 };
    let whole = CrbFile::parse_with_limits(data, &limits);
    let at = usize::from(split) % (data.len() + 1);
    let mut stream = StreamDecoder::new(limits);
    let streamed = stream.push(&data[..at]).and_then(|_| stream.push(&data[at..])).and_then(|_| stream.into_file());
    assert_eq!(whole.is_ok(), streamed.is_ok());
    if let (Ok(a), Ok(b)) = (whole, streamed) {
        assert_eq!(a.header(), b.header());
        let mut x = vec![0f32; a.header().nodes as usize * 3];
        let mut y = x.clone();
        for f in 0..a.header().frames.min(16) {
            a.frame_into(f, &mut x).unwrap();
            b.frame_into(f, &mut y).unwrap();
            assert_eq!(x, y);
        }
    }
});
