//! Writes the big-scene benchmark of BENCHMARKS.md (not committed as data): a scene tiled
//! `2 × 2` side by side (x and z, a tenth of its extent apart) and played forwards, backwards,
//! forwards … until it has the frames asked for. From `sph_dragon` (81 × 46,076) with the
//! defaults: 405 frames × 184,304 particles.
//! `cargo run --release -p crb-bench --example tiled_scene -- positions.npy OUT.npy [FRAMES]`

use anyhow::{Context, Result};
use crb_encoder::input::{load, InputOptions};
use crb_encoder::output::create_sink;

/// Tiles along x and along z.
const TILES: usize = 2;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (input, out) = match &args[..] {
        [input, out] | [input, out, _] => (input, out),
        _ => anyhow::bail!("usage: tiled_scene INPUT.npy OUT.npy [FRAMES]"),
    };
    let frames: usize = args.get(2).map_or(Ok(405), |f| f.parse()).context("FRAMES is a count")?;
    let scene = load(input.as_ref(), &InputOptions { faces: None, colors: None, ..InputOptions::default() })?;
    let (lo, hi) = scene.bounding_box();
    let gap = |a: usize| (hi[a] - lo[a]) * 1.1;
    let nodes = scene.nodes * TILES * TILES;
    let mut sink = create_sink(out.as_ref(), frames, nodes, None, None)?;
    let mut frame = vec![0f32; nodes * 3];
    // Forwards 0 ..= last, then backwards to 0, and so on: no jump at the turns.
    let period = 2 * (scene.frames - 1).max(1);
    for i in 0..frames {
        let t = i % period;
        let f = if t < scene.frames { t } else { period - t };
        for tile in 0..TILES * TILES {
            let offset = [gap(0) * (tile % TILES) as f32, 0.0, gap(2) * (tile / TILES) as f32];
            for n in 0..scene.nodes {
                let p = scene.position(f, n);
                let k = (tile * scene.nodes + n) * 3;
                frame[k..k + 3].copy_from_slice(&[p[0] + offset[0], p[1], p[2] + offset[2]]);
            }
        }
        sink.write_frame(&frame)?;
    }
    sink.finish()?;
    println!("{out}: {frames} frames × {nodes} nodes");
    Ok(())
}
