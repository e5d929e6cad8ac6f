//! Writes the generic codec's zstd stream of a scene (`shared/datasets/README.md`: quantised to
//! 2ε/√3, per-node temporal delta, zigzag varints, zstd level 19) as a plain `.zst` file, so
//! that `zstd -d` can be timed beside `crb decode` on the same scene (BENCHMARKS.md):
//! `cargo run --release -p crb-bench --example generic_stream -- positions.npy EPS OUT.zst`.

use anyhow::{Context, Result};
use crb_bench::methods::generic::{varint_stream, ZSTD_LEVEL};
use crb_encoder::input::{load, InputOptions};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, eps, out] = &args[..] else { anyhow::bail!("usage: generic_stream INPUT EPS OUT.zst") };
    let scene = load(input.as_ref(), &InputOptions::default())?;
    let stream = varint_stream(&scene, eps.parse().context("EPS is a number")?)?;
    let zst = zstd::bulk::compress(&stream.payload, ZSTD_LEVEL)?;
    std::fs::write(out, &zst).with_context(|| format!("cannot write {out}"))?;
    println!("{out}: {} bytes of stream, {} compressed", stream.payload.len(), zst.len());
    Ok(())
}
