//! The reader fuzz targets' files, read as the targets read them (`fuzz/src/lib.rs`): every
//! seed in `fuzz/corpus/read_*` is a valid scene that loads, and every input a fuzzer found in
//! `fuzz/corpus/regressions/read_*` is read (to an error, mostly) without a panic and within
//! the target's memory (a failed allocation aborts the test). The findings also have tests of
//! their own, named after them, beside the reader they broke.

use std::path::{Path, PathBuf};

use crb_encoder::input::{load, shape, InputOptions};

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus")
}

/// The file name a target writes its input to (`fuzz/fuzz_targets/read_*.rs`).
fn upload_name(target: &str) -> &'static str {
    match target {
        "read_npy" => "scene.npy",
        "read_pc2" => "scene.pc2",
        "read_mdd" => "scene.mdd",
        "read_ply" => "frame.ply",
        "read_obj" => "frame.obj",
        "read_zip" => "frames.zip",
        "read_glb" => "scene.glb",
        "read_gltf" => "scene.gltf",
        "read_vtk" => "frame.vtk",
        "read_vtu" => "frame.vtu",
        "read_pvd" => "scene.pvd",
        other => panic!("no reader target {other}"),
    }
}

/// Every (target, input) pair under `dir`, whose subfolders are named after targets.
fn inputs(dir: &Path) -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    let Ok(targets) = std::fs::read_dir(dir) else { return out };
    for target in targets.map(|e| e.unwrap().path()) {
        let name = target.file_name().unwrap().to_string_lossy().into_owned();
        if !name.starts_with("read_") {
            continue;
        }
        for file in std::fs::read_dir(&target).unwrap().map(|e| e.unwrap().path()) {
            out.push((name.clone(), file));
        }
    }
    out.sort();
    out
}

/// Copies `file` to where its target would write it (with the pvd target's frame beside it)
/// and loads it.
fn read(target: &str, file: &Path, dir: &Path) -> Result<crb_encoder::Scene, String> {
    let path = dir.join(upload_name(target));
    std::fs::copy(file, &path).unwrap();
    if target == "read_pvd" {
        std::fs::copy(corpus().join("read_vtu/triangle.vtu"), dir.join("frame.vtu")).unwrap();
    }
    let _ = shape(&path, &InputOptions::default());
    load(&path, &InputOptions::default()).map_err(|e| e.to_string())
}

#[test]
fn every_reader_seed_is_a_scene_that_loads() {
    let seeds = inputs(&corpus());
    let targets: std::collections::BTreeSet<&str> = seeds.iter().map(|(t, _)| t.as_str()).collect();
    assert_eq!(targets.len(), 11, "a seed folder for each reader target: {targets:?}");
    for (target, file) in &seeds {
        let dir = tempfile::tempdir().unwrap();
        let scene = read(target, file, dir.path()).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(scene.frames > 0 && scene.nodes > 0, "{}", file.display());
    }
}

#[test]
fn every_reader_regression_reads_without_panicking() {
    for (target, file) in inputs(&corpus().join("regressions")) {
        let dir = tempfile::tempdir().unwrap();
        let _ = read(&target, &file, dir.path());
    }
}
