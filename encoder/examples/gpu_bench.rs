//! CPU (rayon) against the GPU backend on the shared datasets, per stage, as a markdown table.
//!
//! ```text
//! cargo run --release --example gpu_bench -- [--datasets DIR] [--eps 0.01] [--frames N] [--step K] [--backends cpu,gpu]
//! ```
//! `--frames`/`--step` cut each scene down (first N frames, every K-th node). The GPU column
//! names the adapter; "gpu setup" is adapter start-up plus the one-time scene upload, which
//! the per-stage figures exclude (it is in the total).

use std::time::Instant;

use crb_encoder::backend::{Backend, CpuBackend};
use crb_encoder::input::{load, InputOptions};
use crb_encoder::pipeline::STAGES;
use crb_encoder::{encode_with, EncodeOptions};

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    args.iter().position(|a| a == name).and_then(|k| args.get(k + 1)).and_then(|v| v.parse().ok())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let root: String = arg(&args, "--datasets").unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/datasets").to_string());
    let eps: f64 = arg(&args, "--eps").unwrap_or(0.01);
    let frames: Option<usize> = arg(&args, "--frames");
    let step: usize = arg(&args, "--step").unwrap_or(1);
    let backends: String = arg(&args, "--backends").unwrap_or_else(|| "cpu,gpu".to_string());
    let names = ["fem_bunny", "sph_dragon", "rigid_pile"];
    println!("ε = {eps}, {} threads{}", rayon::current_num_threads(), frames.map_or(String::new(), |f| format!(", first {f} frames, every {step}th node")));
    println!();
    print!("| dataset | backend | setup s |");
    for s in STAGES {
        print!(" {} s |", s.replace('_', " "));
    }
    println!(" total s | compression | max error |");
    println!("|{}", "---|".repeat(STAGES.len() + 6));
    for name in names {
        let path = std::path::Path::new(&root).join(name).join("positions.npy");
        let Ok(scene) = load(&path, &InputOptions::default()) else {
            eprintln!("{}: cannot load, skipped", path.display());
            continue;
        };
        let scene = match frames {
            Some(f) => scene.subset(0..f.min(scene.frames), &(0..scene.nodes).step_by(step.max(1)).collect::<Vec<_>>()),
            None if step > 1 => scene.subset(0..scene.frames, &(0..scene.nodes).step_by(step).collect::<Vec<_>>()),
            None => scene,
        };
        for b in backends.split(',') {
            let t = Instant::now();
            let mut backend: Box<dyn Backend> = match b {
                "cpu" => Box::new(CpuBackend),
                #[cfg(feature = "gpu")]
                "gpu" => match crb_encoder::gpu::GpuBackend::new() {
                    Ok(g) => Box::new(g),
                    Err(e) => {
                        eprintln!("gpu: {e}");
                        continue;
                    }
                },
                other => anyhow::bail!("unknown backend {other}"),
            };
            let setup_device = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let out = encode_with(&scene, &EncodeOptions { eps, ..Default::default() }, &mut *backend)?;
            let total = t.elapsed().as_secs_f64() + setup_device;
            let r = &out.report;
            let staged: f64 = r.stage_seconds.iter().map(|s| s.1).sum();
            print!("| {name} ({}×{}) | {} | {:.2} |", scene.frames, scene.nodes, r.backend, setup_device + (r.total_seconds - staged).max(0.0));
            for (_, s) in &r.stage_seconds {
                print!(" {s:.2} |");
            }
            println!(" {total:.2} | {:.1} | {:.5} |", r.compression_factor, r.errors.max_error);
        }
    }
    Ok(())
}
