use crb_encoder::*;
fn load(path: &str) -> Scene {
    let b = std::fs::read(path).unwrap();
    let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
    let hdr = std::str::from_utf8(&b[10..10 + hl]).unwrap();
    let shape: Vec<usize> = hdr.split("shape': (").nth(1).unwrap().split(')').next().unwrap().split(',').filter(|s| !s.trim().is_empty()).map(|s| s.trim().parse().unwrap()).collect();
    let data = &b[10 + hl..];
    let positions: Vec<f32> = data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Scene { frames: shape[0], nodes: shape[1], positions, frame_rate: 30.0, ..Default::default() }
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut scene = load(&args[1]);
    let eps: f64 = args[2].parse().unwrap();
    if args.len() > 3 { let fr: usize = args[3].parse().unwrap(); let nodes: Vec<usize> = (0..scene.nodes).step_by(args[4].parse().unwrap()).collect(); scene = scene.subset(0..fr.min(scene.frames), &nodes); }
    for profile in [Profile::Default, Profile::Paper] {
        let t = std::time::Instant::now();
        let out = encode(&scene, &EncodeOptions { eps, profile, ..Default::default() }).unwrap();
        let r = &out.report;
        println!("{:?}: {:.3}s cf {:.2} bytes {} rbs {} crbs {} uns {} srbs {} stored {} maxerr {:.5} mean {:.5}", profile, t.elapsed().as_secs_f64(), r.compression_factor, r.bytes, r.rbs, r.crbs, r.uns, r.srbs, r.un_stored_node_frames, r.errors.max_error, r.errors.mean_error);
        println!("  stages {:?}", r.stage_seconds.iter().map(|(n, s)| format!("{n}={s:.3}")).collect::<Vec<_>>());
        if profile == Profile::Default { let f = crb_decoder::CrbFile::parse(&out.bytes).unwrap(); println!("  sections {:?}", f.section_sizes()); }
    }
}
