//! A bounded load benchmark of `crb serve` on loopback: starts a server in a temporary data
//! directory, posts UPLOADS small scenes at once, waits for every job, then makes RANGES
//! concurrent Range GETs of one result; prints p50/p99 latencies and jobs per minute as a
//! Markdown table for BENCHMARKS.md. Stops by itself; nothing is asserted.
//!
//! `cargo run --release -p crb-service --example load -- target/release/crb [UPLOADS] [RANGES]`

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crb_encoder::{output, procedural};

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let crb = args.next().ok_or_else(|| anyhow::anyhow!("usage: load CRB_BINARY [UPLOADS] [RANGES]"))?;
    let uploads: usize = args.next().map_or(Ok(50), |a| a.parse())?;
    let ranges: usize = args.next().map_or(Ok(500), |a| a.parse())?;
    let dir = tempfile::tempdir()?;

    // The demo scene's first 30 frames: 4440 nodes, 1.6 MB of float32.
    let demo = procedural::demo_scene();
    let frames = 30;
    let scene_path = dir.path().join("scene.npy");
    let mut sink = output::create_sink(&scene_path, frames, demo.nodes, None, None)?;
    for f in 0..frames {
        sink.write_frame(demo.frame(f))?;
    }
    sink.finish()?;
    let scene = Arc::new(std::fs::read(&scene_path)?);

    let mut server = Command::new(&crb)
        .args(["serve", "--addr", "127.0.0.1:0", "--max-queued", "100000", "--data-dir"])
        .arg(dir.path().join("data"))
        .stderr(Stdio::piped())
        .spawn()?;
    let mut line = String::new();
    std::io::BufReader::new(server.stderr.take().expect("piped")).read_line(&mut line)?;
    let base = line.trim().rsplit(' ').next().unwrap_or_default().to_string();
    anyhow::ensure!(base.starts_with("http://"), "unexpected first line from crb serve: {line:?}");
    let client = reqwest::Client::builder().pool_max_idle_per_host(1000).build()?;

    let start = Instant::now();
    let posts: Vec<_> = (0..uploads)
        .map(|_| {
            let (client, scene, url) = (client.clone(), Arc::clone(&scene), format!("{base}/v1/jobs?format=npy&eps=0.01"));
            tokio::spawn(async move {
                let t = Instant::now();
                let response = client.post(url).body(scene.to_vec()).send().await?.error_for_status()?;
                let job: serde_json::Value = response.json().await?;
                anyhow::Ok((t.elapsed(), job["id"].as_str().unwrap_or_default().to_string()))
            })
        })
        .collect();
    let mut post_latency = Vec::new();
    let mut ids = Vec::new();
    for p in posts {
        let (latency, id) = p.await??;
        post_latency.push(latency);
        ids.push(id);
    }
    for id in &ids {
        loop {
            let job: serde_json::Value = client.get(format!("{base}/v1/jobs/{id}")).send().await?.json().await?;
            match job["state"].as_str() {
                Some("done") => break,
                Some("failed") => anyhow::bail!("job {id} failed: {}", job["error"]),
                _ => tokio::time::sleep(Duration::from_millis(50)).await,
            }
        }
    }
    let all_done = start.elapsed();

    let result_url = format!("{base}/v1/jobs/{}/result", ids[0]);
    let size = client.get(&result_url).send().await?.bytes().await?.len() as u64;
    let gets: Vec<_> = (0..ranges)
        .map(|i| {
            let (client, url) = (client.clone(), result_url.clone());
            // Spans of 16 KiB spread over the file, as a streaming player asks.
            let first = (i as u64 * 7919 * 1024) % size.saturating_sub(16 * 1024).max(1);
            tokio::spawn(async move {
                let t = Instant::now();
                let response = client.get(url).header("Range", format!("bytes={first}-{}", first + 16 * 1024 - 1)).send().await?;
                anyhow::ensure!(response.status() == 206, "range answered {}", response.status());
                response.bytes().await?;
                anyhow::Ok(t.elapsed())
            })
        })
        .collect();
    let range_start = Instant::now();
    let mut range_latency = Vec::new();
    for g in gets {
        range_latency.push(g.await??);
    }
    let range_seconds = range_start.elapsed().as_secs_f64();
    let _ = server.kill();
    let _ = server.wait();

    println!("| measure | value |\n|---|---|");
    println!("| uploads ({uploads} concurrent, {} KB each): p50 / p99 | {} / {} ms |", scene.len() / 1000, ms(&mut post_latency, 0.5), ms(&mut post_latency, 0.99));
    println!("| all {uploads} jobs queued, encoded (1 worker) and done | {:.1} s: {:.0} jobs per minute |", all_done.as_secs_f64(), uploads as f64 * 60.0 / all_done.as_secs_f64());
    println!("| Range GETs of 16 KiB ({ranges} concurrent): p50 / p99 | {} / {} ms ({:.0} requests/s) |", ms(&mut range_latency, 0.5), ms(&mut range_latency, 0.99), ranges as f64 / range_seconds);
    Ok(())
}

/// The `q` quantile of `values`, in milliseconds.
fn ms(values: &mut [Duration], q: f64) -> String {
    values.sort();
    let i = ((values.len() as f64 - 1.0) * q).round() as usize;
    format!("{:.1}", values[i].as_secs_f64() * 1000.0)
}
