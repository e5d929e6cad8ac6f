//! The encoder core's targets, measured: `cargo run --release -p crb-encoder --example core_targets`
//! (optionally a datasets folder and ε in scene units; defaults `../shared/datasets`, 0.01).
//! For every dataset: compression of the default and paper profiles, encode seconds (median of
//! three, input already in memory, CPU backend), and native decode speed of all frames, split into parsing
//! (entropy decoding, once per file) and frame reconstruction. Prints a markdown table.

use std::path::PathBuf;
use std::time::Instant;

use crb_decoder::CrbFile;
use crb_encoder::input::{load, InputOptions};
use crb_encoder::{encode, BackendChoice, EncodeOptions, Profile};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = PathBuf::from(args.first().map_or("../shared/datasets", String::as_str));
    let eps: f64 = args.get(1).map_or(Ok(0.01), |e| e.parse())?;
    let mut names: Vec<_> = std::fs::read_dir(&root)?.filter_map(|e| e.ok()).filter(|e| e.path().join("positions.npy").exists()).map(|e| e.file_name()).collect();
    names.sort();
    println!("| dataset | frames × nodes | CF default | CF paper | default / paper | encode s (default) | encode M node-frames/s | max error | parse s | reconstruct all frames s | decode M node-frames/s (parse + frames) | reconstruct only M node-frames/s |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for name in names {
        let scene = load(&root.join(&name).join("positions.npy"), &InputOptions::default())?;
        let node_frames = (scene.frames * scene.nodes) as f64;
        let mut times = Vec::new();
        let mut out = None;
        for _ in 0..3 {
            let t = Instant::now();
            let o = encode(&scene, &EncodeOptions { eps, backend: BackendChoice::Cpu, ..Default::default() })?;
            times.push(t.elapsed().as_secs_f64());
            out = Some(o);
        }
        let out = out.expect("three runs");
        let paper = encode(&scene, &EncodeOptions { eps, profile: Profile::Paper, backend: BackendChoice::Cpu, ..Default::default() })?;
        let (mut parse, mut frames) = (Vec::new(), Vec::new());
        let mut buf = vec![0f32; scene.nodes * 3];
        for _ in 0..3 {
            let t = Instant::now();
            let file = CrbFile::parse(&out.bytes)?;
            parse.push(t.elapsed().as_secs_f64());
            let t = Instant::now();
            for f in 0..scene.frames as u32 {
                file.frame_into(f, &mut buf)?;
            }
            frames.push(t.elapsed().as_secs_f64());
        }
        let (enc, p, fr) = (median(times), median(parse), median(frames));
        let cf = out.report.compression_factor;
        let cf_paper = paper.report.compression_factor;
        println!(
            "| {} | {} × {} | {cf:.1} | {cf_paper:.2} | {:.1}× | {enc:.2} | {:.1} | {:.2} mm | {p:.3} | {fr:.3} | {:.0} | {:.0} |",
            name.to_string_lossy(),
            scene.frames,
            scene.nodes,
            cf / cf_paper,
            node_frames / enc / 1e6,
            out.report.errors.max_error * 1000.0,
            node_frames / (p + fr) / 1e6,
            node_frames / fr / 1e6
        );
    }
    Ok(())
}
