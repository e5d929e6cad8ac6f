//! Random scenes, encoded by `crb_encoder::encode` in both profiles, decode with the reference
//! decoder (`decoder-wasm/tests/reference/`, written from SPEC.md alone) to exactly the frames
//! `crb_decoder` gives, and within ε of the input. It lives here because the decoder crate
//! cannot depend on the encoder (which depends on it).

#[path = "../../decoder-wasm/tests/reference/mod.rs"]
mod reference;

use crb_decoder::face_connectivity::same_triangles;
use crb_decoder::rng::SplitMix64;
use crb_decoder::CrbFile;
use crb_encoder::{encode, EncodeOptions, Profile, Scene};

/// Uniform in [-1, 1), from a seeded generator, so a failing scene can be rebuilt from its seed.
fn uniform(rng: &mut SplitMix64) -> f32 {
    rng.next_f32() * 2.0 - 1.0
}

/// Two rigid boxes (one turning about z while it drifts, one sliding) and a cloud of
/// particles on noisy random walks; the boxes' layers are meshed as grids (runs that FACE
/// codes as copies), the particles joined by random triangles (literals).
fn random_scene(seed: u64, frames: usize) -> Scene {
    let mut rng = SplitMix64::new(seed);
    let cube = |n: usize, spacing: f32, at: [f32; 3]| -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        for i in 0..n * n * n {
            v.push([at[0] + (i % n) as f32 * spacing, at[1] + (i / n % n) as f32 * spacing, at[2] + (i / (n * n)) as f32 * spacing]);
        }
        v
    };
    let a = cube(5, 0.1, [0.0, 0.0, 0.0]);
    let b = cube(4, 0.12, [1.0, 0.2, 0.0]);
    let mut particles: Vec<[f32; 3]> = (0..40).map(|_| [uniform(&mut rng), uniform(&mut rng), uniform(&mut rng) + 1.0]).collect();
    let (spin, drift) = (0.05 * uniform(&mut rng), [0.03 * uniform(&mut rng), 0.03 * uniform(&mut rng), 0.01]);
    let nodes = a.len() + b.len() + particles.len();
    let mut positions = Vec::with_capacity(frames * nodes * 3);
    for f in 0..frames {
        let (s, c) = (spin * f as f32).sin_cos();
        for p in &a {
            let (x, y) = (p[0] - 0.2, p[1] - 0.2);
            positions.extend([c * x - s * y + 0.2 + drift[0] * f as f32, s * x + c * y + 0.2 + drift[1] * f as f32, p[2] + drift[2] * f as f32]);
        }
        for p in &b {
            positions.extend([p[0] - 0.02 * f as f32, p[1], p[2] + 0.015 * f as f32]);
        }
        for p in &mut particles {
            for x in p.iter_mut() {
                *x += 0.04 * uniform(&mut rng);
            }
            positions.extend(*p);
        }
    }
    let mut faces = Vec::new();
    for (n, base) in [(5u32, 0u32), (4, a.len() as u32)] {
        for q in 0..n * n * n {
            let (i, j) = (q % n, q / n % n);
            if i + 1 < n && j + 1 < n {
                let v = base + q;
                faces.extend([[v, v + 1, v + n], [v + 1, v + n + 1, v + n]]);
            }
        }
    }
    let first_particle = (a.len() + b.len()) as f32;
    let particle = |rng: &mut SplitMix64| (first_particle + (uniform(rng) + 1.0) * 0.5 * particles.len() as f32) as u32;
    for _ in 0..30 {
        faces.push([particle(&mut rng), particle(&mut rng), particle(&mut rng)]);
    }
    Scene { frames, nodes, positions: positions.into(), faces: Some(faces), frame_rate: 30.0, ..Scene::default() }
}

#[test]
fn reference_decoder_agrees_with_crb_decoder_on_random_scenes() {
    for seed in 1..=3 {
        for profile in [Profile::Default, Profile::Paper] {
            let scene = random_scene(seed, 13 + seed as usize);
            let eps = 0.01;
            let opts = EncodeOptions { eps, profile, block_frames: 4, ..EncodeOptions::default() };
            let bytes = encode(&scene, &opts).unwrap().bytes;
            let what = format!("seed {seed}, {} profile", profile.name());
            let ours = reference::decode(&bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!((ours.frames, ours.nodes), (scene.frames, scene.nodes), "{what}");
            let file = CrbFile::parse(&bytes).unwrap();
            // FACE gives the triangles back reordered and turned (SPEC §7), the same in both.
            assert!(same_triangles(&ours.faces, scene.faces.as_deref().unwrap()), "{what}: faces, reference decoder");
            assert_eq!(file.faces(), Some(&ours.faces[..]), "{what}: faces, crb_decoder");
            let h = file.header();
            assert!(h.rb_count > 0 && h.un_count > 0, "{what}: the scene should give both rigid bodies and unassigned nodes");
            let n = scene.nodes * 3;
            let mut frame = vec![0f32; n];
            for f in 0..scene.frames {
                file.frame_into(f as u32, &mut frame).unwrap();
                let reference = &ours.positions[f * n..(f + 1) * n];
                assert!(reference.iter().zip(&frame).all(|(r, d)| r.to_bits() == d.to_bits()), "{what}: frame {f} differs from crb_decoder");
                for (i, (r, x)) in reference.chunks_exact(3).zip(scene.frame(f).chunks_exact(3)).enumerate() {
                    let d2: f64 = (0..3).map(|a| (f64::from(r[a]) - f64::from(x[a])).powi(2)).sum();
                    assert!(d2.sqrt() <= eps, "{what}: frame {f} node {i} is {} from the input", d2.sqrt());
                }
            }
        }
    }
}
