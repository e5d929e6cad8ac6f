//! Decode speed of `.crb` files: parse (every block) and reconstruction of every frame,
//! single-threaded, median of five runs; and, streamed in 16 KiB pieces, the tables before the
//! first block and then the first block once its bytes are in, each timed.
//! `cargo run --release -p crb-decoder --example decode_speed -- FILE.crb ...`
use std::ops::Range;
use std::time::Instant;

use crb_decoder::container::next_section;
use crb_decoder::format::{tag, PREAMBLE_BYTES};

/// The bytes of the first `FRAM` section.
fn first_block(bytes: &[u8]) -> Range<usize> {
    let mut at = PREAMBLE_BYTES;
    loop {
        let (section, len) = next_section(&bytes[at..]).expect("a valid file").expect("a FRAM section");
        if section.tag == tag::FRAM {
            return at..at + len;
        }
        at += len;
    }
}

/// Milliseconds to push the tables (everything before `block`), then `block`, in 16 KiB pieces.
fn first_block_ms(bytes: &[u8], block: &Range<usize>) -> (f64, f64) {
    let mut stream = crb_decoder::StreamDecoder::new(crb_decoder::Limits::default());
    let mut push = |part: &[u8]| {
        let t = Instant::now();
        part.chunks(16 << 10).for_each(|piece| stream.push(piece).expect("a valid file"));
        t.elapsed().as_secs_f64() * 1e3
    };
    let tables = push(&bytes[..block.start]);
    (tables, push(&bytes[block.clone()]))
}

fn main() {
    for path in std::env::args().skip(1) {
        let bytes = std::fs::read(&path).expect("readable file");
        let (mut parse, mut frames) = (Vec::new(), Vec::new());
        let mut file = None;
        for _ in 0..5 {
            let t = Instant::now();
            let f = crb_decoder::CrbFile::parse(&bytes).expect("a valid file");
            parse.push(t.elapsed().as_secs_f64());
            let h = f.header();
            let mut buf = vec![0f32; h.nodes as usize * 3];
            let t = Instant::now();
            for i in 0..h.frames {
                f.frame_into(i, &mut buf).expect("frame in range");
            }
            frames.push(t.elapsed().as_secs_f64());
            file = Some(f);
        }
        let h = file.expect("five runs").header().clone();
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let block = first_block(&bytes);
        let (mut tables, mut first): (Vec<f64>, Vec<f64>) = (0..5).map(|_| first_block_ms(&bytes, &block)).unzip();
        let (p, r) = (median(&mut parse), median(&mut frames));
        let nf = f64::from(h.frames) * f64::from(h.nodes);
        println!("{path}: {} bytes, parse {:.1} ms, frames {:.1} ms, {:.0} M node-frames/s end to end", bytes.len(), p * 1e3, r * 1e3, nf / (p + r) / 1e6);
        println!("  streamed: tables {:.1} ms, then the first block ({} bytes) {:.1} ms", median(&mut tables), block.len(), median(&mut first));
    }
}
