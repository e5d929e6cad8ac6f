//! Writes the format test vectors: `cargo run --release -p crb-encoder --example make_vectors`.
//! Each vector is a `.crb` file and the float32 positions it must decode to (`.npy`), plus one
//! `name: crc32` line per vector in `checksums.txt` (CRC-32 of the decoded little-endian floats).

use std::path::Path;

use crb_encoder::output::create_sink;
use crb_encoder::procedural::{box_faces, box_points, demo_scene, rigid_scene, RigidPart};
use crb_encoder::{encode, EncodeOptions, Profile, Scene};
use glam::{Quat, Vec3};

fn two_boxes() -> Scene {
    let pose = |side: f32| {
        Box::new(move |f: usize| {
            let r = Quat::from_rotation_y(0.05 * f as f32);
            let apart = f.saturating_sub(9) as f32 * 0.05;
            (r, r * Vec3::new(side * (0.6 + apart), 0.0, 0.0))
        }) as Box<dyn Fn(usize) -> (Quat, Vec3)>
    };
    rigid_scene(&[RigidPart { points: box_points(Vec3::splat(0.25), 6), pose: pose(-1.0) }, RigidPart { points: box_points(Vec3::splat(0.25), 6), pose: pose(1.0) }], 20)
}

/// `two_boxes` meshed: FACE copies (along the grid rows, and the second box as the first plus
/// 216) and NODE predictions across edges.
fn meshed_boxes() -> Scene {
    Scene { faces: Some([box_faces(6, 0), box_faces(6, 216)].concat()), ..two_boxes() }
}

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../format-spec/vectors");
    std::fs::create_dir_all(&dir).unwrap();
    let demo = demo_scene();
    let small = demo.subset(0..24, &(0..demo.nodes).step_by(10).collect::<Vec<_>>());
    // demo_small's UNs in three groups (SPEC §10), which the encoder would not choose for so
    // few, so that the vector holds several group streams per block.
    let vectors = [
        ("two_boxes", two_boxes(), Profile::Default, 0.002, 4, None),
        ("meshed_boxes", meshed_boxes(), Profile::Default, 0.002, 4, None),
        ("demo_small", small.clone(), Profile::Default, 0.01, 8, Some(3)),
        ("demo_small_paper", small, Profile::Paper, 0.01, 8, None),
    ];
    let mut checksums = String::new();
    for (name, scene, profile, eps, block_frames, un_groups) in vectors {
        let out = encode(&scene, &EncodeOptions { eps, profile, block_frames, un_groups, ..Default::default() }).unwrap();
        std::fs::write(dir.join(format!("{name}.crb")), &out.bytes).unwrap();
        let file = crb_decoder::CrbFile::parse(&out.bytes).unwrap();
        let npy = dir.join(format!("{name}.positions.npy"));
        let mut sink = create_sink(&npy, scene.frames, scene.nodes, None, None).unwrap();
        let mut buf = vec![0f32; scene.nodes * 3];
        let mut crc = crc32fast::Hasher::new();
        for f in 0..scene.frames {
            file.frame_into(f as u32, &mut buf).unwrap();
            sink.write_frame(&buf).unwrap();
            buf.iter().for_each(|v| crc.update(&v.to_le_bytes()));
        }
        sink.finish().unwrap();
        checksums.push_str(&format!("{name}.crb: {:08x}\n", crc.finalize()));
        println!("{name}: {} bytes, {} RBs, {} CRBs, {} UNs", out.bytes.len(), out.report.rbs, out.report.crbs, out.report.uns);
    }
    std::fs::write(dir.join("checksums.txt"), checksums).unwrap();
}
