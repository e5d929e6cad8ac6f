//! What the tests that run other people's tools (`foreign_writers.rs`, `compressed_gltf.rs`)
//! share: where the tools are, and what to do when they are missing.

use std::path::{Path, PathBuf};

/// The repository's root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The Python with meshio, VTK and numpy: `$CRB_READERS_PYTHON`, else the interpreter of
/// `target/readers-venv` (made by `scripts/readers-venv.sh`, which `scripts/test.sh` runs).
pub fn readers_python() -> PathBuf {
    std::env::var_os("CRB_READERS_PYTHON").map(PathBuf::from).unwrap_or_else(|| root().join("target/readers-venv/bin/python"))
}

/// Whether every path of `needed` exists. If one does not, the test says which and how to
/// get it (`how`) and passes, except with `CI=true`, where it fails.
pub fn have(needed: &[&Path], how: &str) -> bool {
    let missing: Vec<String> = needed.iter().filter(|p| !p.exists()).map(|p| p.display().to_string()).collect();
    if missing.is_empty() {
        return true;
    }
    let ci = std::env::var("CI").is_ok_and(|v| v == "true" || v == "1");
    assert!(!ci, "CI=true and no {}: {how}", missing.join(", "));
    eprintln!("skipped: no {} ({how})", missing.join(", "));
    false
}
