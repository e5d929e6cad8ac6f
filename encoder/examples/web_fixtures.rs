//! Writes the files the web viewer's tests and benchmark use, into the folder given:
//!
//! - `demo.crb`: the demo scene (rigid boxes, a waving mesh sheet, free particles)
//! - `points.crb`: a point scene without faces or colours (rigid clusters + particles)
//! - `bench.crb`: a larger scene for the WASM decode benchmark (only with `--bench`)
//! - `<name>.native.f32`: every frame of each file as decoded by the native decoder,
//!   frames × nodes × 3 little-endian f32, for the bit-exact browser comparison
//! - `fixtures.json`: header figures of each file
//!
//! `cargo run --release -p crb-encoder --example web_fixtures -- OUT_DIR [--bench]`
use std::path::Path;

use crb_encoder::procedural::{box_points, demo_scene, rigid_scene, Rng, RigidPart};
use crb_encoder::{encode, EncodeOptions, Scene};
use glam::{Quat, Vec3};

fn points_scene(clusters: usize, per_edge: usize, frames: usize, particles: usize, seed: u64) -> Scene {
    let mut rng = Rng::new(seed);
    let side = (clusters as f32).sqrt().ceil() as usize;
    let parts: Vec<RigidPart> = (0..clusters)
        .map(|i| {
            let half = Vec3::new(0.2 + 0.1 * rng.next_f32(), 0.15 + 0.1 * rng.next_f32(), 0.2);
            let home = Vec3::new((i % side) as f32 - side as f32 / 2.0, 0.0, (i / side) as f32 - side as f32 / 2.0);
            let spin = 0.5 + rng.next_f32() * 2.0;
            let phase = rng.next_f32() * 6.0;
            RigidPart {
                points: box_points(half, per_edge),
                pose: Box::new(move |f| {
                    let t = f as f32 / 30.0;
                    (Quat::from_rotation_y(spin * t) * Quat::from_rotation_x(0.5 * t), home + Vec3::new(0.0, 0.3 * (2.0 * t + phase).sin(), 0.0))
                }),
            }
        })
        .collect();
    let rigid = rigid_scene(&parts, frames);
    let seeds: Vec<Vec3> = (0..particles).map(|_| Vec3::new(rng.next_f32() - 0.5, rng.next_f32(), rng.next_f32() - 0.5)).collect();
    let nodes = rigid.nodes + particles;
    let mut positions = Vec::with_capacity(frames * nodes * 3);
    for f in 0..frames {
        positions.extend_from_slice(rigid.frame(f));
        let t = f as f32 / 30.0;
        for (k, s) in seeds.iter().enumerate() {
            let a = t * (1.0 + k as f32 % 3.0) + s.x * 9.0;
            positions.extend_from_slice(&[s.x * 3.0 + 0.3 * a.cos(), 1.0 + s.y + 0.3 * a.sin(), s.z * 3.0]);
        }
    }
    Scene { frames, nodes, positions, frame_rate: 30.0, ..Scene::default() }
}

fn write(dir: &Path, name: &str, scene: &Scene, summary: &mut Vec<String>) {
    let encoded = encode(scene, &EncodeOptions { eps: 0.01, ..Default::default() }).expect("encode");
    std::fs::write(dir.join(format!("{name}.crb")), &encoded.bytes).unwrap();
    let file = crb_decoder::CrbFile::parse(&encoded.bytes).expect("decode");
    let h = file.header();
    let n = h.nodes as usize * 3;
    let mut all = Vec::with_capacity(h.frames as usize * n * 4);
    let mut frame = vec![0f32; n];
    for f in 0..h.frames {
        file.frame_into(f, &mut frame).unwrap();
        all.extend(frame.iter().flat_map(|v| v.to_le_bytes()));
    }
    std::fs::write(dir.join(format!("{name}.native.f32")), &all).unwrap();
    let r = &encoded.report;
    eprintln!(
        "web_fixtures: {name}.crb: {} nodes × {} frames, {} RBs, {} CRBs, {} UNs, {} bytes ({:.1}×)",
        r.nodes, r.frames, r.rbs, r.crbs, r.uns, r.bytes, r.compression_factor
    );
    summary.push(format!(
        "\"{name}\":{{\"nodes\":{},\"frames\":{},\"rbs\":{},\"crbs\":{},\"uns\":{},\"bytes\":{},\"blockFrames\":{}}}",
        r.nodes, r.frames, r.rbs, r.crbs, r.uns, r.bytes, h.block_frames
    ));
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = Path::new(args.first().expect("usage: web_fixtures OUT_DIR [--bench]"));
    std::fs::create_dir_all(dir).unwrap();
    let mut summary = Vec::new();
    write(dir, "demo", &demo_scene(), &mut summary);
    write(dir, "points", &points_scene(12, 8, 90, 300, 11), &mut summary);
    if args.iter().any(|a| a == "--bench") {
        write(dir, "bench", &points_scene(200, 10, 120, 2000, 5), &mut summary);
    }
    std::fs::write(dir.join("fixtures.json"), format!("{{{}}}\n", summary.join(","))).unwrap();
}
