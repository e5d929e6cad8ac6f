//! Hostile arithmetic: files whose deltas or steps would overflow the decoder's integers. Each
//! test rebuilds a test vector with one section body replaced (CRCs recomputed, so the damage
//! reaches the parser) and expects the specific error, not a panic (debug) or a silent wrap
//! (release).

use std::path::Path;

use crb_decoder::bytes::{put_svarint, put_uvarint};
use crb_decoder::container::{pack_body, write_section};
use crb_decoder::format::{flags, tag, PREAMBLE_BYTES};
use crb_decoder::range_coder::{Previous, RangeEncoder, ResidualContext, ResidualModel};
use crb_decoder::{CrbFile, ErrorKind};

/// A file's sections as `(type, payload)`, in order.
type Sections = Vec<([u8; 4], Vec<u8>)>;

/// The preamble and the sections of a vector.
fn sections(name: &str) -> (Vec<u8>, Sections) {
    let b = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../format-spec/vectors").join(name)).unwrap();
    let mut out = Vec::new();
    let mut at = PREAMBLE_BYTES;
    while at < b.len() {
        let len = u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize;
        out.push((b[at + 4..at + 8].try_into().unwrap(), b[at + 8..at + 8 + len].to_vec()));
        at += 12 + len;
    }
    (b[..PREAMBLE_BYTES].to_vec(), out)
}

/// `name` with the body of section `which` replaced by `raw` (stored), every CRC valid.
fn with_body(name: &str, which: [u8; 4], raw: &[u8]) -> Vec<u8> {
    let (mut out, secs) = sections(name);
    for (t, payload) in secs {
        let payload = if t == which { pack_body(raw, false) } else { payload };
        write_section(&mut out, t, &payload);
    }
    out
}

/// The error message of parsing `bytes`, which must be a malformed-file error.
fn malformed(bytes: &[u8]) -> String {
    match CrbFile::parse(bytes).unwrap_err().kind() {
        ErrorKind::Malformed(msg) => msg.clone(),
        other => panic!("expected a malformed-file error, got {other:?}"),
    }
}

#[test]
fn node_delta_accumulation_overflow_is_an_error() {
    // two_boxes: default profile, 432 nodes. x goes to 1, then 1 + i64::MAX; zeros pad the body
    // past the "3 bytes a node" minimum so the overflow is what is reached.
    let mut raw = Vec::new();
    put_svarint(&mut raw, 1);
    put_svarint(&mut raw, 0);
    put_svarint(&mut raw, 0);
    put_svarint(&mut raw, i64::MAX);
    raw.resize(3 * 432, 0);
    let msg = malformed(&with_body("two_boxes.crb", tag::NODE, &raw));
    assert!(msg.contains("NODE") && msg.contains("overflow"), "{msg}");
}

#[test]
fn face_index_delta_overflow_is_an_error() {
    // demo_small has a FACE section (flag bit 0): one triangle whose second index is 1 + i64::MAX.
    let (_, secs) = sections("demo_small.crb");
    let (_, head) = secs.iter().find(|(t, _)| *t == tag::HEAD).unwrap();
    assert_ne!(head[1] & flags::HAS_FACES, 0);
    let msg = malformed(&with_body("demo_small.crb", tag::FACE, &face_body(1, &[(&[1, i64::MAX, 0], 0, 0, 0)])));
    assert!(msg.contains("FACE") && msg.contains("overflow"), "{msg}");
}

/// A FACE body (SPEC §7) of `count` triangles from raw parts: the control bytes and the
/// explicit index deltas.
fn coded_face_body(count: u64, control: &[u8], deltas: &[i64]) -> Vec<u8> {
    let mut raw = Vec::new();
    put_uvarint(&mut raw, count);
    put_uvarint(&mut raw, control.len() as u64);
    raw.extend_from_slice(control);
    deltas.iter().for_each(|&d| put_svarint(&mut raw, d));
    raw
}

/// A FACE body: the triangle count, then runs of (literal triangles as explicit
/// index deltas, copied triangles, and for a copy its distance and offset).
fn face_body(count: u64, runs: &[(&[i64], u64, u64, i64)]) -> Vec<u8> {
    let (mut control, mut deltas) = (Vec::new(), Vec::new());
    for &(literal, copied, distance, offset) in runs {
        put_uvarint(&mut control, literal.len() as u64 / 3);
        control.extend(std::iter::repeat_n(0xFF, literal.len() / 3));
        deltas.extend_from_slice(literal);
        put_uvarint(&mut control, copied);
        if copied > 0 {
            put_uvarint(&mut control, distance);
            put_svarint(&mut control, offset);
        }
    }
    coded_face_body(count, &control, &deltas)
}

#[test]
fn face_triangles_cross_recent_edges_to_a_new_neighbour_or_named_corner() {
    // (0 1 2) explicit; across its edge (2, 0) to the next index, 3: (0 2 3); across (3, 0),
    // the latest edge, to candidate 2 of nb(3) = [0, 2] without 0 and nb(0) = [1, 2, 3]
    // without 3: (0 3 1); then across (1, 2), the eighth latest, to the explicit 4 (the index
    // part's 2 + the last explicit, 2): (2 1 4) turns to (1 4 2).
    let control = [4, 0xFF, 0x00, 0x02, 0x7F, 0];
    // meshed_boxes has no UNs, so its FRAM decodes whatever NODE the new faces predict.
    let bytes = with_body("meshed_boxes.crb", tag::FACE, &coded_face_body(4, &control, &[0, 1, 1, 2]));
    let file = CrbFile::parse(&bytes).unwrap();
    assert_eq!(file.faces(), Some(&[[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 4, 2]][..]));
}

#[test]
fn face_copies_overlap_and_shift_their_source() {
    // [0 1 2], then two copies of the triangle before, each plus one: a strip.
    let bytes = with_body("meshed_boxes.crb", tag::FACE, &face_body(3, &[(&[0, 1, 1], 2, 1, 1)]));
    let file = CrbFile::parse(&bytes).unwrap();
    assert_eq!(file.faces(), Some(&[[0, 1, 2], [1, 2, 3], [2, 3, 4]][..]));
}

#[test]
fn face_runs_that_reach_outside_are_errors() {
    let nodes = CrbFile::parse(&std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../format-spec/vectors/demo_small.crb")).unwrap()).unwrap().header().nodes;
    let tri: &[i64] = &[0, 1, 1];
    let cases: [(Vec<u8>, &str); 12] = [
        (face_body(2, &[(tri, 1, 2, 0)]), "copy distance is 2, over the limit of 1"),
        (face_body(2, &[(tri, 1, 0, 0)]), "copy distance 0"),
        (face_body(2, &[(tri, 1, 1, i64::from(nodes) - 2)]), "outside"),
        (face_body(2, &[(&[1, 1, 1], 1, 1, i64::MAX)]), "past i64"),
        (face_body(2, &[(tri, 0, 0, 0), (&[], 0, 0, 0)]), "a run with no triangles"),
        (face_body(2, &[(tri, 2, 1, 0)]), "copied triangles of a run is 2, over the limit of 1"),
        (face_body(8 * u64::from(nodes) + 1, &[]), "triangle count"),
        (coded_face_body(1, &[1, 0x00, 0], &[]), "a recent edge, while fewer edges are recent"),
        (coded_face_body(2, &[2, 0xFF, 0x30, 0], &[0, 1, 1]), "while fewer edges are recent"),
        (coded_face_body(2, &[2, 0xFF, 0x05, 0], &[0, 1, 1]), "a neighbour of an edge with fewer"),
        (coded_face_body(1, &[1, 0xFF, 0], &[0, 1, 1, 7]), "FACE indices"),
        // The control length counts bytes past the body (found by fuzzing mesh_tables).
        ([&[1u8, 14][..], &[0; 13]].concat(), "a control part of 14 bytes, 13 follow"),
    ];
    for (raw, expected) in cases {
        let msg = malformed(&with_body("demo_small.crb", tag::FACE, &raw));
        assert!(msg.contains("FACE") && msg.contains(expected), "{expected}: {msg}");
    }
}

/// demo_small's UNOD rewritten: `groups`, every record without a path, then the symbols:
/// order 1 except `symbol` at `at`.
fn un_body(uns: usize, groups: u64, at: usize, symbol: i64) -> Vec<u8> {
    let mut raw = Vec::new();
    put_uvarint(&mut raw, groups);
    for _ in 0..uns {
        put_uvarint(&mut raw, 0); // path length
        put_uvarint(&mut raw, 0); // rigid end
    }
    let (mut enc, mut model, mut prev) = (RangeEncoder::new(), ResidualModel::new(), 0);
    for u in 0..uns {
        let s = if u == at { symbol } else { 0 };
        enc.residual(&mut model, ResidualContext::new(Previous::of(prev), 0), s);
        prev = s;
    }
    raw.extend_from_slice(&enc.finish());
    raw
}

#[test]
fn un_predictor_symbols_out_of_range_are_errors() {
    // A symbol that is negative, or whose reference is before the first UN of its group
    // (three groups: the second starts at ⌊U / 3⌋).
    let file = CrbFile::parse(&std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../format-spec/vectors/demo_small.crb")).unwrap()).unwrap();
    let uns = file.un_nodes().len();
    assert!(uns >= 9);
    let second = uns / 3;
    for (at, symbol, expected) in [
        (0, 2, "UN 0, the first of its group, cannot have a reference"),
        (second, 2, &format!("UN {second}, the first of its group, cannot have a reference")),
        (second + 2, 4, "reference UN distance 2 reaches before the first UN of its group"),
        (1, -1, "negative predictor symbol"),
    ] {
        let msg = malformed(&with_body("demo_small.crb", tag::UNOD, &un_body(uns, 3, at, symbol)));
        assert!(msg.contains("UNOD") && msg.contains(expected), "{expected}: {msg}");
    }
    // The same reference, legal in one group.
    let one = with_body("demo_small.crb", tag::UNOD, &un_body(uns, 1, second + 2, 4));
    assert!(CrbFile::parse(&one).is_err_and(|e| !e.to_string().contains("UNOD")), "one group: the reference is in it");
}

#[test]
fn un_group_counts_out_of_range_are_errors() {
    let uns = CrbFile::parse(&std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../format-spec/vectors/demo_small.crb")).unwrap()).unwrap().un_nodes().len();
    for groups in [0, 65, uns as u64 + 1] {
        let msg = malformed(&with_body("demo_small.crb", tag::UNOD, &un_body(uns, groups, 0, 0)));
        assert!(msg.contains("UNOD") && msg.contains("group"), "{groups} groups: {msg}");
    }
}

#[test]
fn rotation_step_too_small_for_an_i32_identity_is_an_error() {
    // HEAD: profile, flags, frames, nodes, eps, frame rate, units (u8 length + bytes), bounding
    // box, two grids, then the rotation step. 1e-12 puts round(1 / step) far past i32::MAX.
    let (_, secs) = sections("two_boxes.crb");
    let (_, mut head) = secs.into_iter().find(|(t, _)| *t == tag::HEAD).unwrap();
    let at = 23 + usize::from(head[22]) + 24 + 2 * 32;
    head[at..at + 8].copy_from_slice(&1e-12f64.to_le_bytes());
    let (mut out, secs) = sections("two_boxes.crb");
    for (t, payload) in secs {
        write_section(&mut out, t, if t == tag::HEAD { &head } else { &payload });
    }
    let msg = malformed(&out);
    assert!(msg.contains("rotation step"), "{msg}");
}
