//! VTK files written by other tools (meshio's legacy 5.1 writer, VTK's own legacy and XML
//! writers), made at test time by `foreign_writers/write_fixtures.py`, read by crb, encoded
//! and decoded within ε of the positions the script computed itself (not crb's reading of
//! them), with the boundary triangle counts it expects.
//!
//! The script needs meshio and VTK: it runs with `$CRB_READERS_PYTHON`, else the interpreter of
//! `target/readers-venv` (made by `scripts/readers-venv.sh`, which `scripts/test.sh` runs).
//! Without either the test says so and passes, except with `CI=true`, where it fails.

mod common;

use std::path::Path;
use std::process::Command;

use crb_decoder::CrbFile;
use crb_encoder::input::{load, InputOptions};
use crb_encoder::{encode, EncodeOptions};

#[test]
fn files_written_by_meshio_and_vtk_load_and_round_trip_within_eps() {
    let python = common::readers_python();
    if !common::have(&[&python], "run scripts/readers-venv.sh") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foreign_writers/write_fixtures.py");
    let run = Command::new(&python).arg(&script).arg(dir.path()).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let expected: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join("expected.json")).unwrap()).unwrap();
    let expected = expected.as_object().unwrap();
    assert_eq!(expected.len(), 13);
    let eps = 1e-3;
    for (name, want) in expected {
        let frames: Vec<Vec<[f64; 3]>> = serde_json::from_value(want["frames"].clone()).unwrap();
        let scene = load(&dir.path().join(name), &InputOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((scene.frames, scene.nodes), (frames.len(), frames[0].len()), "{name}");
        assert_eq!(scene.faces.as_ref().map_or(0, Vec::len), want["triangles"].as_u64().unwrap() as usize, "{name}: boundary triangles");
        let file = CrbFile::parse(&encode(&scene, &EncodeOptions { eps, ..Default::default() }).unwrap().bytes).unwrap();
        let mut decoded = vec![0f32; scene.nodes * 3];
        for (f, points) in frames.iter().enumerate() {
            file.frame_into(f as u32, &mut decoded).unwrap();
            for (n, (p, q)) in points.iter().zip(decoded.chunks_exact(3)).enumerate() {
                let d = (0..3).map(|k| (p[k] - f64::from(q[k])).powi(2)).sum::<f64>().sqrt();
                assert!(d <= eps, "{name}: frame {f}, node {n} decodes {d} from where the writer put it");
            }
        }
    }
}
