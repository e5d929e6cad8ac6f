//! The adaptive binary range decoder alone (SPEC §3.3), with no frame loop around it: how fast
//! `RangeDecoder::residual_unchecked` decodes residuals whose contexts cost nothing to find.
//! Three synthetic streams of 11.2 M residuals (sph_dragon's count) in three models, as a UN's
//! axes are: all zeros, the easiest input there is (one decision a residual, every branch
//! predicted), which bounds this format's decode speed on any file from above; and random
//! streams with about the decisions per residual of sph_dragon at 100 mm (1.3) and 10 mm (2.1),
//! which mispredict more than real files, whose zeros come in runs. Each stream is decoded
//! twice: as single residuals (format 7's three zero flags a node-frame), and as a UN's triples
//! with `RangeDecoder::un_residuals_unchecked` (format 8, SPEC §3.3.3: one decision when all
//! three are zero), and as two and four independent streams of triples decoded in lockstep in
//! one thread (as a decoder could interleave UN groups): their serial chains overlap.
//! `cargo run --release -p crb-decoder --example coder_floor`
use std::time::Instant;

use crb_decoder::range_coder::{Previous, RangeDecoder, RangeEncoder, ResidualContext, ResidualModel, UnModels};
use crb_decoder::rng::SplitMix64;

/// Residuals: zero with probability `zero`, else ± a magnitude of 1 + a geometric number of
/// further bits (each with probability `grow`), from a fixed seed.
fn residuals(n: usize, zero: f64, grow: f64) -> Vec<i64> {
    let mut rng = SplitMix64::new(1);
    let mut next = move || rng.next_f64();
    (0..n)
        .map(|_| {
            if next() < zero {
                return 0;
            }
            let mut len = 1;
            while len < 20 && next() < grow {
                len += 1;
            }
            let magnitude = (1i64 << (len - 1)) | ((next() * (1u64 << (len - 1)) as f64) as i64);
            if next() < 0.5 {
                -magnitude
            } else {
                magnitude
            }
        })
        .collect()
}

/// Binary decisions of one UN triple in format 8 (SPEC §3.3.3) where the joint flag is coded:
/// the joint flag, then the flags not implied, then each nonzero residual's sign, unary length
/// and mantissa. (A busy UN's three flags are three decisions instead: this counts an upper
/// bound where all-zero triples are rare.)
fn triple_decisions(v: &[i64]) -> usize {
    if v.iter().all(|&r| r == 0) {
        return 1;
    }
    let flags = if v[0] == 0 && v[1] == 0 { 2 } else { 3 };
    1 + flags + v.iter().filter(|&&r| r != 0).map(|&r| decisions(r) - 1).sum::<usize>()
}

/// Median of five timed runs of `decode`, seconds.
fn median_of_five(mut decode: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            decode();
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[2]
}

/// Binary decisions of one residual: the zero flag, then sign, unary length and mantissa.
fn decisions(v: i64) -> usize {
    let len = (64 - v.unsigned_abs().leading_zeros()) as usize;
    if len == 0 {
        1
    } else {
        2 * len + 1
    }
}

fn main() {
    let n = 11_200_000;
    for (name, zero, grow) in [("all zero", 1.0, 0.0), ("like 100 mm", 0.91, 0.3), ("like 10 mm", 0.70, 0.45)] {
        let values = residuals(n, zero, grow);
        let per = values.iter().map(|&v| decisions(v)).sum::<usize>() as f64 / n as f64;
        let mut enc = RangeEncoder::new();
        let mut models: [ResidualModel; 3] = Default::default();
        let mut prev = [Previous::NONE; 3];
        for (i, &v) in values.iter().enumerate() {
            enc.residual(&mut models[i % 3], ResidualContext::new(prev[i % 3], 0), v);
            prev[i % 3] = Previous::of(v);
        }
        let bytes = enc.finish();
        let t = median_of_five(|| {
            let mut dec = RangeDecoder::new(&bytes).expect("a stream");
            let mut models: [ResidualModel; 3] = Default::default();
            let mut prev = [Previous::NONE; 3];
            let mut sum = 0i64;
            for i in 0..n {
                let v = dec.residual_unchecked(&mut models[i % 3], ResidualContext::new(prev[i % 3], 0));
                prev[i % 3] = Previous::of(v);
                sum = sum.wrapping_add(v);
            }
            dec.check().expect("the stream decodes");
            assert_eq!(sum, values.iter().sum::<i64>());
        });
        println!(
            "{name}, single residuals: {per:.2} decisions a residual, {} bytes; decoded in {:.1} ms (median of 5), {:.2} ns a residual: at most {:.0} M node-frames/s",
            bytes.len(),
            t * 1e3,
            t * 1e9 / n as f64,
            n as f64 / 3.0 / t / 1e6
        );
        // The same values as triples of one UN track in a group of 1024.
        let triples = n / 3;
        let per = values.chunks_exact(3).map(triple_decisions).sum::<usize>() as f64 / triples as f64;
        let mut enc = RangeEncoder::new();
        let mut models = UnModels::new(1024);
        for (i, v) in values.chunks_exact(3).enumerate() {
            enc.un_residuals(&mut models, 0, i % 1024, [0; 3], [v[0], v[1], v[2]]);
        }
        let bytes = enc.finish();
        let t = median_of_five(|| {
            let mut dec = RangeDecoder::new(&bytes).expect("a stream");
            let mut models = UnModels::new(1024);
            let mut sum = 0i64;
            for i in 0..triples {
                let v = dec.un_residuals_unchecked(&mut models, 0, i % 1024, [0; 3]);
                sum = sum.wrapping_add(v[0] + v[1] + v[2]);
            }
            dec.check().expect("the stream decodes");
            assert_eq!(sum, values[..triples * 3].iter().sum::<i64>());
        });
        println!(
            "{name}, UN triples: {per:.2} decisions a node-frame, {} bytes; decoded in {:.1} ms (median of 5), {:.2} ns a node-frame: at most {:.0} M node-frames/s",
            bytes.len(),
            t * 1e3,
            t * 1e9 / triples as f64,
            triples as f64 / t / 1e6
        );
        for ways in [2, 4] {
            interleaved(&values[..triples * 3], ways, name);
        }
    }
}

/// Decodes `values` as `ways` streams of UN triples (each a contiguous share), one triple of
/// each stream in turn, in one thread; prints ns a node-frame.
fn interleaved(values: &[i64], ways: usize, name: &str) {
    let share = values.len() / 3 / ways;
    let streams: Vec<Vec<u8>> = (0..ways)
        .map(|w| {
            let mut enc = RangeEncoder::new();
            let mut models = UnModels::new(1024);
            for (i, v) in values[w * share * 3..(w + 1) * share * 3].chunks_exact(3).enumerate() {
                enc.un_residuals(&mut models, 0, i % 1024, [0; 3], [v[0], v[1], v[2]]);
            }
            enc.finish()
        })
        .collect();
    let expected: i64 = values[..ways * share * 3].iter().sum();
    let t = median_of_five(|| {
        let mut decoders: Vec<(RangeDecoder<'_>, UnModels)> = streams.iter().map(|s| (RangeDecoder::new(s).expect("a stream"), UnModels::new(1024))).collect();
        let mut sum = 0i64;
        for i in 0..share {
            for (dec, models) in decoders.iter_mut() {
                let v = dec.un_residuals_unchecked(models, 0, i % 1024, [0; 3]);
                sum = sum.wrapping_add(v[0] + v[1] + v[2]);
            }
        }
        decoders.iter().for_each(|(dec, _)| dec.check().expect("the stream decodes"));
        assert_eq!(sum, expected);
    });
    let node_frames = (share * ways) as f64;
    println!("{name}, UN triples, {ways} streams interleaved in one thread: {:.2} ns a node-frame: at most {:.0} M node-frames/s", t * 1e9 / node_frames, node_frames / t / 1e6);
}
