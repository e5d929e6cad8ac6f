//! VTK files written by other tools (meshio's legacy 5.1 writer, VTK's own legacy and XML
//! writers), made at test time by `foreign_writers/write_fixtures.py`, read by crb, encoded
//! and decoded within ε of the positions the script computed itself (not crb's reading of
//! them), with the boundary triangle counts it expects.
//!
//! The script needs meshio and VTK: it runs with `$CRB_READERS_PYTHON`, else the interpreter of
//! `target/readers-venv` (made by `scripts/readers-venv.sh`, which `scripts/test.sh` runs).
//! Without either the test says so and passes, except with `CI=true`, where it fails.

use std::path::{Path, PathBuf};
use std::process::Command;

use crb_decoder::CrbFile;
use crb_encoder::input::{load, InputOptions};
use crb_encoder::{encode, EncodeOptions};

/// The Python with meshio and vtk, or `None` (after saying why) outside CI.
fn python() -> Option<PathBuf> {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/readers-venv/bin/python");
    let python = std::env::var_os("CRB_READERS_PYTHON").map(PathBuf::from).unwrap_or(venv);
    if python.is_file() {
        return Some(python);
    }
    let ci = std::env::var("CI").is_ok_and(|v| v == "true" || v == "1");
    assert!(!ci, "CI=true and no {}: run scripts/readers-venv.sh", python.display());
    eprintln!("skipped: no {} with meshio and vtk (run scripts/readers-venv.sh)", python.display());
    None
}

#[test]
fn files_written_by_meshio_and_vtk_load_and_round_trip_within_eps() {
    let Some(python) = python() else { return };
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
