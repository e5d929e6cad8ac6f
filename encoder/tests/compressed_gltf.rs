//! Compressed glTF written by the tools people compress with: Draco by CesiumGS's
//! gltf-pipeline (Google's encoder, npm draco3d), meshopt and quantized attributes by
//! meshoptimizer's gltfpack. `foreign_writers/write_gltf_fixtures.py` writes an animated
//! hierarchy (two meshes, one skinned), has the tools compress it, and computes every vertex's
//! position at every frame itself; crb reads each file, encodes and decodes it, and every node
//! must land within ε plus the tool's own quantization of where the script put it.
//!
//! Both tools reorder vertices, so each node is matched to the script's vertex nearest to it at
//! frame 0 (the vertices are far apart next to the quantization), one to one.
//!
//! Needs the readers' Python (see `foreign_writers.rs`) and the npm tools (`npm ci` at the
//! root, which `scripts/test.sh` runs first); without them the test says so and passes, except
//! with `CI=true`, where it fails.

mod common;

use std::path::Path;
use std::process::Command;

use crb_decoder::CrbFile;
use crb_encoder::input::{load, InputOptions};
use crb_encoder::{encode, EncodeOptions};

#[test]
fn draco_meshopt_and_quantized_files_from_their_tools_load_within_eps() {
    let (python, bin) = (common::readers_python(), common::root().join("node_modules/.bin"));
    if !common::have(&[&python, &bin.join("gltf-pipeline"), &bin.join("gltfpack")], "run scripts/readers-venv.sh and npm ci") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foreign_writers/write_gltf_fixtures.py");
    let run = Command::new(&python).arg(&script).arg(dir.path()).arg(&bin).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let expected: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join("expected.json")).unwrap()).unwrap();
    let frames: Vec<Vec<[f64; 3]>> = serde_json::from_value(expected["frames"].clone()).unwrap();
    let files = expected["files"].as_object().unwrap();
    assert_eq!(files.len(), 6);
    let eps = 1e-3;
    for (name, want) in files {
        let tolerance = eps + want["tolerance"].as_f64().unwrap();
        let scene = load(&dir.path().join(name), &InputOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((scene.frames, scene.nodes), (frames.len(), frames[0].len()), "{name}");
        assert!(scene.faces.as_ref().is_some_and(|f| f.len() == 96 + 30 + 28), "{name}: triangles");
        let file = CrbFile::parse(&encode(&scene, &EncodeOptions { eps, ..Default::default() }).unwrap().bytes).unwrap();
        let mut decoded = vec![0f32; scene.nodes * 3];
        let mut matched: Vec<usize> = Vec::new();
        for (f, points) in frames.iter().enumerate() {
            file.frame_into(f as u32, &mut decoded).unwrap();
            let at = |n: usize| [0, 1, 2].map(|k| f64::from(decoded[n * 3 + k]));
            if f == 0 {
                matched = (0..scene.nodes).map(|n| nearest(points, at(n))).collect();
                let mut distinct = matched.clone();
                distinct.sort_unstable();
                distinct.dedup();
                assert_eq!(distinct.len(), scene.nodes, "{name}: nodes do not match the script's vertices one to one");
            }
            for (n, &v) in matched.iter().enumerate() {
                let d = distance(points[v], at(n));
                assert!(d <= tolerance, "{name}: frame {f}, node {n} (vertex {v}) decodes {d} from where the script put it (tolerance {tolerance})");
            }
        }
    }
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// The index of the point of `points` nearest to `p`.
fn nearest(points: &[[f64; 3]], p: [f64; 3]) -> usize {
    (0..points.len()).min_by(|&a, &b| distance(points[a], p).total_cmp(&distance(points[b], p))).unwrap()
}
