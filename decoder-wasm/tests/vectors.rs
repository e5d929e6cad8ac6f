//! The format test vectors decode to their expected positions, and every way of damaging them
//! (truncation, bit flips, trailing bytes, hostile counts) gives an error, never a panic.

use std::path::{Path, PathBuf};

use crb_decoder::format::VERSION_MAJOR;
use crb_decoder::rng::SplitMix64;
use crb_decoder::{CrbFile, ErrorKind, Limits, StreamDecoder};

fn vectors() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../format-spec/vectors")
}

/// The `name: crc` lines of `checksums.txt`.
fn checksums() -> Vec<(String, u32)> {
    std::fs::read_to_string(vectors().join("checksums.txt"))
        .unwrap()
        .lines()
        .map(|l| {
            let (name, crc) = l.split_once(": ").unwrap();
            (name.to_string(), u32::from_str_radix(crc, 16).unwrap())
        })
        .collect()
}

/// Float32 payload of a C-order `.npy` (the expected outputs are written by crb itself).
fn npy_f32(path: &Path) -> Vec<f32> {
    let b = std::fs::read(path).unwrap();
    let header_len = u16::from_le_bytes([b[8], b[9]]) as usize;
    b[10 + header_len..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn decode_all(file: &CrbFile) -> Vec<f32> {
    let h = file.header();
    let mut out = vec![0f32; h.frames as usize * h.nodes as usize * 3];
    for (f, frame) in out.chunks_mut(h.nodes as usize * 3).enumerate() {
        file.frame_into(f as u32, frame).unwrap();
    }
    out
}

#[test]
fn vectors_decode_to_their_expected_positions_and_checksums() {
    let sums = checksums();
    assert_eq!(sums.len(), 4);
    for (name, crc) in sums {
        let bytes = std::fs::read(vectors().join(&name)).unwrap();
        let file = CrbFile::parse(&bytes).unwrap();
        let decoded = decode_all(&file);
        let expected = npy_f32(&vectors().join(name.replace(".crb", ".positions.npy")));
        assert_eq!(decoded.len(), expected.len(), "{name}");
        assert!(decoded.iter().zip(&expected).all(|(a, b)| a.to_bits() == b.to_bits()), "{name}: positions differ");
        let mut h = crc32fast::Hasher::new();
        decoded.iter().for_each(|v| h.update(&v.to_le_bytes()));
        assert_eq!(h.finalize(), crc, "{name}");
        // Random access gives the same frame as sequential decoding.
        let n = file.header().nodes as usize * 3;
        let mut frame = vec![0f32; n];
        let last = file.header().frames - 1;
        file.frame_into(last, &mut frame).unwrap();
        assert_eq!(&frame[..], &decoded[last as usize * n..]);
    }
}

#[test]
fn every_prefix_of_a_valid_file_is_an_error() {
    for (name, _) in checksums() {
        let bytes = std::fs::read(vectors().join(&name)).unwrap();
        let step = (bytes.len() / 2000).max(1);
        for len in (0..bytes.len()).step_by(step) {
            assert!(CrbFile::parse(&bytes[..len]).is_err(), "{name}: prefix of {len} bytes parsed");
        }
    }
}

#[test]
fn one_trailing_byte_is_an_error() {
    let mut bytes = std::fs::read(vectors().join("two_boxes.crb")).unwrap();
    bytes.push(0);
    assert!(matches!(CrbFile::parse(&bytes).unwrap_err().kind(), ErrorKind::TrailingBytes(1)));
}

#[test]
fn streaming_in_any_chunk_size_gives_the_same_frames() {
    let bytes = std::fs::read(vectors().join("demo_small.crb")).unwrap();
    let whole = decode_all(&CrbFile::parse(&bytes).unwrap());
    for chunk in [1, 7, 64, 1000, bytes.len()] {
        let mut s = StreamDecoder::new(Limits::default());
        let mut frames_seen = 0;
        for part in bytes.chunks(chunk) {
            s.push(part).unwrap();
            if let Some(f) = s.file() {
                assert!(f.frames_ready() >= frames_seen, "frames never go back");
                frames_seen = f.frames_ready();
            }
        }
        assert!(s.is_complete());
        assert_eq!(decode_all(&s.into_file().unwrap()), whole, "chunk {chunk}");
    }
}

/// Every vector, parsed whole and streamed with a split at every section boundary, on rayon
/// pools of 1, 2 and 4 threads (demo_small's three UN groups then decode in parallel, SPEC §11),
/// gives its expected positions bit for bit.
#[test]
fn parallel_and_serial_decoding_are_bit_identical() {
    for (name, _) in checksums() {
        let bytes = std::fs::read(vectors().join(&name)).unwrap();
        let expected = npy_f32(&vectors().join(name.replace(".crb", ".positions.npy")));
        let boundaries: Vec<usize> = sections(&bytes).iter().map(|&(at, _)| at).collect();
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                assert_eq!(decode_all(&CrbFile::parse(&bytes).unwrap()), expected, "{name}, {threads} threads");
                for &at in &boundaries {
                    let mut s = StreamDecoder::new(Limits::default());
                    s.push(&bytes[..at]).unwrap();
                    s.push(&bytes[at..]).unwrap();
                    assert_eq!(decode_all(&s.into_file().unwrap()), expected, "{name} split at {at}, {threads} threads");
                }
            });
        }
    }
}

/// Read once in order in bounded memory: every frame as the whole parse gives it, a released
/// frame refused by name, and a memory limit the whole file's positions would pass is enough.
#[test]
fn windowed_streaming_releases_frames_and_keeps_memory_to_a_block() {
    let bytes = std::fs::read(vectors().join("demo_small.crb")).unwrap();
    let file = CrbFile::parse(&bytes).unwrap();
    let h = file.header().clone();
    let whole = decode_all(&file);
    let frame = h.nodes as usize * 3;
    let stored: usize = file.tables().uns.iter().map(|u| (h.frames - u.rigid_end) as usize).sum();
    let whole_needs = CrbFile::parse_with_limits(&bytes, &Limits { max_memory_bytes: 0 }).unwrap_err();
    assert!(matches!(whole_needs.kind(), ErrorKind::LimitExceeded { .. }));
    // The smallest limit the whole parse passes, less the positions of all but a block of frames.
    let limit = (0u64..).map(|k| k * 256).find(|&l| CrbFile::parse_with_limits(&bytes, &Limits { max_memory_bytes: l }).is_ok()).unwrap();
    let tight = Limits { max_memory_bytes: limit - (stored * 12 / 2) as u64 };
    assert!(CrbFile::parse_with_limits(&bytes, &tight).is_err(), "the whole parse needs more than the tight limit");
    let mut s = StreamDecoder::windowed(tight);
    let (mut got, mut next) = (Vec::new(), 0u32);
    let mut buf = vec![0f32; frame];
    for part in bytes.chunks(300) {
        s.push(part).unwrap();
        let Some(f) = s.file() else { continue };
        while next < f.frames_ready() {
            f.frame_into(next, &mut buf).unwrap();
            got.extend_from_slice(&buf);
            next += 1;
        }
        s.release_frames_before(next);
        let f = s.file().unwrap();
        assert_eq!(f.frames_released(), next);
        if next > 0 {
            let err = f.frame_into(next - 1, &mut buf).unwrap_err().to_string();
            assert!(err.contains(&format!("frame {} was released", next - 1)), "{err}");
        }
    }
    assert!(s.is_complete());
    assert_eq!(got, whole);
}

/// Decoded on demand into a window ([`StreamDecoder::with_frame_memory`]): every frame, asked
/// for forwards, backwards and in jumps, while the stream arrives and after, is the frame the
/// whole parse gives, bit for bit, and no more than the window's frames are ever held.
#[test]
fn frame_window_gives_every_frame_in_any_order_and_holds_at_most_the_window() {
    for (name, _) in checksums() {
        let bytes = std::fs::read(vectors().join(&name)).unwrap();
        let file = CrbFile::parse(&bytes).unwrap();
        let h = file.header().clone();
        let whole = decode_all(&file);
        let n = h.nodes as usize * 3;
        let stored: u32 = file.tables().uns.iter().map(|u| h.frames - u.rigid_end).sum();
        let mut s = StreamDecoder::with_frame_memory(Limits::default(), 1);
        let check = |s: &mut StreamDecoder, f: u32| {
            s.load_frame(f).unwrap();
            let mut buf = vec![0f32; n];
            s.file().unwrap().frame_into(f, &mut buf).unwrap();
            assert!(buf.iter().zip(&whole[f as usize * n..]).all(|(a, b)| a.to_bits() == b.to_bits()), "{name}: frame {f} differs");
            // A scene with no stored positions needs no window.
            let Some(window) = s.window_frames() else {
                assert_eq!(stored, 0, "{name}: no window");
                return;
            };
            assert_eq!(window, h.block_frames, "{name}: the smallest window is the longest block");
            let held = s.resident_frames();
            assert!(held.contains(&f) && held.len() as u32 <= window, "{name}: frame {f}, holding {held:?} of a {window}-frame window");
        };
        // While it streams in: the newest frame, then the first again.
        for part in bytes.chunks(211) {
            s.push(part).unwrap();
            let ready = s.frames_ready();
            if ready > 0 {
                check(&mut s, ready - 1);
                check(&mut s, 0);
            }
        }
        assert!(s.is_complete(), "{name}");
        assert_eq!(s.frames_ready(), h.frames);
        let last = h.frames - 1;
        let jumps = [last, 0, last / 2, 1.min(last), last, last / 3];
        for f in (0..h.frames).chain((0..h.frames).rev()).chain(jumps) {
            check(&mut s, f);
        }
        // Decoding ahead fills the window from the play head and never drops it.
        check(&mut s, 0);
        while s.decode_ahead().unwrap() {
            assert!(s.resident_frames().contains(&0), "{name}");
        }
        assert!(s.resident_frames().len() > 1 || stored == 0, "{name}: decoded nothing ahead");
    }
}

/// A file whose positions fit the frame memory is decoded as it arrives, with no window.
#[test]
fn frame_memory_the_positions_fit_decodes_as_it_arrives() {
    let bytes = std::fs::read(vectors().join("demo_small.crb")).unwrap();
    let mut s = StreamDecoder::with_frame_memory(Limits::default(), 1 << 30);
    s.push(&bytes).unwrap();
    assert_eq!(s.window_frames(), None);
    assert_eq!(s.resident_frames(), 0..s.file().unwrap().header().frames);
    assert!(s.into_file().is_ok());
}

#[test]
fn bad_signature_and_future_major_version_are_refused() {
    let bytes = std::fs::read(vectors().join("two_boxes.crb")).unwrap();
    let mut b = bytes.clone();
    b[1] = b'X';
    assert!(matches!(CrbFile::parse(&b).unwrap_err().kind(), ErrorKind::BadSignature));
    // The major after this one, and the one before: files of older majors are refused too.
    for major in [VERSION_MAJOR + 1, VERSION_MAJOR - 1] {
        let mut b = bytes.clone();
        b[8..10].copy_from_slice(&major.to_le_bytes());
        assert!(matches!(CrbFile::parse(&b).unwrap_err().kind(), ErrorKind::UnsupportedVersion { major: m, .. } if *m == major));
    }
}

/// Rewrites the CRC of the section starting at `at` so a targeted change passes the checksum.
fn fix_crc(bytes: &mut [u8], at: usize) {
    let len = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
    let crc = crc32fast::hash(&bytes[at + 4..at + 8 + len]);
    bytes[at + 8 + len..at + 12 + len].copy_from_slice(&crc.to_le_bytes());
}

/// Offsets of the sections of `b` with their types, in order.
fn sections(b: &[u8]) -> Vec<(usize, [u8; 4])> {
    let mut out = Vec::new();
    let mut at = 12;
    while at + 12 <= b.len() {
        let len = u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize;
        out.push((at, b[at + 4..at + 8].try_into().unwrap()));
        at += 12 + len;
    }
    out
}

#[test]
fn blocks_may_be_shorter_than_block_frames_but_not_longer_or_empty() {
    let bytes = std::fs::read(vectors().join("demo_small.crb")).unwrap();
    let fram: Vec<usize> = sections(&bytes).into_iter().filter(|(_, t)| t == b"FRAM").map(|(at, _)| at).collect();
    // Stored bodies (SPEC §3.1): codec 0, raw length, then the block's first frame and count.
    let count_at = |at: usize| {
        assert_eq!(bytes[at + 8], 0, "FRAM bodies are stored");
        let mut p = at + 9;
        for _ in 0..2 {
            while bytes[p] & 0x80 != 0 {
                p += 1;
            }
            p += 1;
        }
        p
    };
    // The vector ramps up to its 8-frame blocks (SPEC §15).
    assert_eq!(fram.iter().map(|&at| bytes[count_at(at)]).collect::<Vec<_>>(), [1, 2, 4, 8, 8, 1]);
    // block_frames, HEAD's last field, made 4: the first 8-frame block is too long.
    let mut b = bytes.clone();
    let head_len = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
    b[12 + 8 + head_len - 4..12 + 8 + head_len].copy_from_slice(&4u32.to_le_bytes());
    fix_crc(&mut b, 12);
    let err = CrbFile::parse(&b).unwrap_err().to_string();
    assert!(err.contains("FRAM: block of 8 frames, expected 1 to 4"), "{err}");
    // A first block of no frames.
    let mut b = bytes.clone();
    b[count_at(fram[0])] = 0;
    fix_crc(&mut b, fram[0]);
    let err = CrbFile::parse(&b).unwrap_err().to_string();
    assert!(err.contains("FRAM: block of 0 frames, expected 1 to 8"), "{err}");
}

#[test]
fn header_claiming_huge_counts_is_rejected_without_allocating() {
    let bytes = std::fs::read(vectors().join("demo_small.crb")).unwrap();
    // HEAD starts right after the 12-byte preamble; its body: profile, flags, frames, nodes.
    for (offset, value) in [(2usize, 1u32 << 24), (6, 1 << 28), (6, u32::MAX), (2, 0)] {
        let mut b = bytes.clone();
        b[12 + 8 + offset..12 + 8 + offset + 4].copy_from_slice(&value.to_le_bytes());
        fix_crc(&mut b, 12);
        let limits = Limits { max_memory_bytes: 64 << 20 };
        assert!(CrbFile::parse_with_limits(&b, &limits).is_err(), "count {value} at {offset} accepted");
    }
}

#[test]
fn memory_limit_is_enforced() {
    let bytes = std::fs::read(vectors().join("demo_small.crb")).unwrap();
    let err = CrbFile::parse_with_limits(&bytes, &Limits { max_memory_bytes: 1000 }).unwrap_err();
    assert!(matches!(err.kind(), ErrorKind::LimitExceeded { .. }), "{err}");
}

/// Repairs every section's CRC, so that damage reaches the parsers behind the checksum.
fn fix_all_crcs(b: &mut [u8]) {
    let mut at = 12;
    while at + 12 <= b.len() {
        let len = u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize;
        if at + 12 + len > b.len() {
            break;
        }
        fix_crc(b, at);
        at += 12 + len;
    }
}

#[test]
fn random_bit_flips_never_panic() {
    let mut rng = SplitMix64::new(0x1234_5678);
    let mut next = || rng.next_u64();
    for (name, _) in checksums() {
        let bytes = std::fs::read(vectors().join(&name)).unwrap();
        for _ in 0..300 {
            let mut b = bytes.clone();
            for _ in 0..1 + next() % 4 {
                let i = (next() % b.len() as u64) as usize;
                b[i] ^= 1 << (next() % 8);
            }
            // Either an error or a file whose every frame decodes: no panic, no hang.
            if let Ok(file) = CrbFile::parse(&b) {
                decode_all(&file);
            }
            fix_all_crcs(&mut b);
            if let Ok(file) = CrbFile::parse_with_limits(&b, &Limits { max_memory_bytes: 256 << 20 }) {
                decode_all(&file);
            }
        }
    }
}

#[test]
fn random_bytes_are_an_error() {
    let mut rng = SplitMix64::new(99);
    for len in [0usize, 1, 12, 100, 5000] {
        let bytes: Vec<u8> = (0..len).map(|_| (rng.next_u64() >> 56) as u8).collect();
        assert!(CrbFile::parse(&bytes).is_err());
        let mut with_signature = crb_decoder::format::SIGNATURE.to_vec();
        with_signature.extend_from_slice(&[1, 0, 0, 0]);
        with_signature.extend_from_slice(&bytes);
        assert!(CrbFile::parse(&with_signature).is_err());
    }
}

/// The GPU-path data (RB transforms, UN positions, live CRBs) rebuilds the same frame as
/// `frame_into`.
#[test]
fn gpu_path_data_rebuilds_the_same_frames() {
    for (name, _) in checksums() {
        let file = CrbFile::parse(&std::fs::read(vectors().join(&name)).unwrap()).unwrap();
        let h = file.header().clone();
        let (n, r) = (h.nodes as usize, h.rb_count as usize);
        let mut frame = vec![0f32; n * 3];
        let mut transforms = vec![0f32; r * 12];
        let mut uns = vec![0f32; file.un_nodes().len() * 3];
        let mut crb_of = vec![0u32; r];
        for f in 0..h.frames {
            file.frame_into(f, &mut frame).unwrap();
            file.rb_transforms_into(f, &mut transforms).unwrap();
            file.un_positions_into(f, &mut uns).unwrap();
            file.rb_crb_into(f, &mut crb_of).unwrap();
            let p = file.reference_positions();
            for (i, &rb) in file.node_rb().iter().enumerate() {
                if rb == crb_decoder::NO_RB {
                    continue;
                }
                let a = crb_decoder::transform::Affine::from_rows(transforms[rb as usize * 12..][..12].try_into().unwrap());
                assert_eq!(a.apply([p[i * 3], p[i * 3 + 1], p[i * 3 + 2]]), frame[i * 3..i * 3 + 3], "{name} frame {f} node {i}");
            }
            for (u, &node) in file.un_nodes().iter().enumerate() {
                assert_eq!(&uns[u * 3..u * 3 + 3], &frame[node as usize * 3..node as usize * 3 + 3]);
            }
            let mut live: Vec<u32> = crb_of.clone();
            live.sort_unstable();
            live.dedup();
            assert_eq!(live.len() as u32, file.live_crb_count(f), "{name} frame {f}");
        }
        // Frames past the end and short buffers are refused, not panics.
        assert!(file.frame_into(h.frames, &mut frame).is_err());
        assert!(file.frame_into(0, &mut frame[..3]).is_err());
    }
}
