//! Decode speed of `.crb` files: parse (every block) and reconstruction of every frame,
//! single-threaded, median of five runs; and, streamed in 16 KiB pieces, the time until the
//! tables before the first block are in and until the first block's frames are ready.
//! `cargo run --release -p crb-decoder --example decode_speed -- FILE.crb ...`
use std::time::Instant;

/// Milliseconds until the tables are in, and until the first block is decoded.
fn first_block_ms(bytes: &[u8]) -> (f64, f64) {
    let mut stream = crb_decoder::StreamDecoder::new(crb_decoder::Limits::default());
    let t = Instant::now();
    let mut tables = None;
    for piece in bytes.chunks(16 << 10) {
        stream.push(piece).expect("a valid file");
        let ms = t.elapsed().as_secs_f64() * 1e3;
        match stream.file() {
            Some(f) if f.frames_ready() > 0 => return (tables.unwrap_or(ms), ms),
            Some(_) => tables = tables.or(Some(ms)),
            None => {}
        }
    }
    panic!("no frame block in the file")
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
        let (mut tables, mut first): (Vec<f64>, Vec<f64>) = (0..5).map(|_| first_block_ms(&bytes)).unzip();
        let (p, r) = (median(&mut parse), median(&mut frames));
        let nf = f64::from(h.frames) * f64::from(h.nodes);
        println!("{path}: {} bytes, parse {:.1} ms, frames {:.1} ms, {:.0} M node-frames/s end to end", bytes.len(), p * 1e3, r * 1e3, nf / (p + r) / 1e6);
        println!("  streamed: tables {:.1} ms, first block {:.1} ms", median(&mut tables), median(&mut first));
    }
}
