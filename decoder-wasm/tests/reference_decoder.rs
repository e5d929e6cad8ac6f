//! The reference decoder (`tests/reference/`, written from SPEC.md alone) decodes every test
//! vector to its expected positions, bit for bit, and to exactly what `crb_decoder` gives.
//! (`encoder/tests/reference_decoder.rs` does the same on freshly encoded random scenes.)

mod reference;

use std::path::{Path, PathBuf};

use crb_decoder::CrbFile;

fn vectors() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../format-spec/vectors")
}

/// Float32 payload of a C-order `.npy` of shape `[F, N, 3]`, with that shape.
fn npy_f32(path: &Path) -> (Vec<f32>, String) {
    let b = std::fs::read(path).unwrap();
    let header_len = u16::from_le_bytes([b[8], b[9]]) as usize;
    let header = String::from_utf8(b[10..10 + header_len].to_vec()).unwrap();
    (b[10 + header_len..].chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect(), header)
}

#[test]
fn reference_decoder_reproduces_every_vector_and_crb_decoder() {
    let mut names: Vec<String> = std::fs::read_dir(vectors())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".crb"))
        .collect();
    names.sort();
    assert_eq!(names.len(), 4, "{names:?}");
    for name in names {
        let bytes = std::fs::read(vectors().join(&name)).unwrap();
        let ours = reference::decode(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (expected, header) = npy_f32(&vectors().join(name.replace(".crb", ".positions.npy")));
        assert!(header.contains(&format!("({}, {}, 3)", ours.frames, ours.nodes)), "{name}: {header}");
        assert_eq!(ours.positions.len(), expected.len(), "{name}");
        let file = CrbFile::parse(&bytes).unwrap();
        assert_eq!(file.faces().unwrap_or_default(), &ours.faces[..], "{name}: faces");
        let n = ours.nodes * 3;
        let mut frame = vec![0f32; n];
        for f in 0..ours.frames {
            file.frame_into(f as u32, &mut frame).unwrap();
            let reference = &ours.positions[f * n..(f + 1) * n];
            for (k, ((r, e), d)) in reference.iter().zip(&expected[f * n..]).zip(&frame).enumerate() {
                assert_eq!(r.to_bits(), e.to_bits(), "{name}: frame {f} node {} axis {}: reference vs expected", k / 3, k % 3);
                assert_eq!(r.to_bits(), d.to_bits(), "{name}: frame {f} node {} axis {}: reference vs crb_decoder", k / 3, k % 3);
            }
        }
    }
}

/// A damaged file is refused by both decoders (a CRC flip, a cut).
#[test]
fn reference_decoder_refuses_damaged_vectors() {
    let bytes = std::fs::read(vectors().join("demo_small.crb")).unwrap();
    let mut flipped = bytes.clone();
    flipped[100] ^= 1;
    for b in [&flipped[..], &bytes[..bytes.len() - 1], &[&bytes[..], &[0u8][..]].concat()[..]] {
        assert!(reference::decode(b).is_err());
        assert!(CrbFile::parse(b).is_err());
    }
}
