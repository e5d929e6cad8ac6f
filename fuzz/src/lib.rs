//! What the reader fuzz targets share: the upload written where a reader finds it, and a byte
//! budget on what reading it may allocate.
//!
//! The readers take paths (the service writes each upload to its store before it reads it), so
//! every input is written to a file of the format's extension in a directory of its own, and
//! read as `crb encode` and the service read it: `input::shape` (the upload check) where the
//! format has it, then `input::load`. An error is the expected answer to most inputs; what is
//! hunted is a panic, a hang, or memory out of proportion to the input.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crb_encoder::input::{self, InputOptions};

/// Bytes any read may hold at once, whatever its input: thread pools, parser tables, and a
/// scene of some thousands of frames sampled from a small animation.
const BASE_BUDGET: usize = 256 << 20;

/// Bytes more a read may hold per byte of input: zlib's largest expansion (1032) with room for
/// the copy a reader makes while it converts.
const BUDGET_PER_BYTE: usize = 2048;

/// Bytes allocated and not yet freed, by every thread.
static LIVE: AtomicUsize = AtomicUsize::new(0);
/// What [`LIVE`] may reach: unlimited outside a read.
static LIMIT: AtomicUsize = AtomicUsize::new(usize::MAX);

/// The system allocator, counting: an allocation that takes the live bytes past the budget of
/// the input being read aborts the run (libFuzzer then keeps the input as a crash) after one
/// line on stderr. A budget, not an RSS limit, because a reader that asks for gigabytes it never
/// touches (a `Vec` sized from a header) leaves RSS low while one real file can still ask for
/// the same and fail; and aborting at the request, not returning null, makes `try_reserve` of
/// an unchecked size a finding too.
pub struct Budgeted;

// SAFETY: every call is passed to `System` unchanged; only counters are added.
unsafe impl GlobalAlloc for Budgeted {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        charge(layout.size());
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        charge(layout.size());
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            charge(new_size - layout.size());
        } else {
            LIVE.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Counts `bytes` more as live, aborting when that passes the limit.
fn charge(bytes: usize) {
    let live = LIVE.fetch_add(bytes, Ordering::Relaxed).saturating_add(bytes);
    let limit = LIMIT.load(Ordering::Relaxed);
    if live > limit {
        // Written without allocating: a stack buffer and unbuffered stderr.
        let mut line = [0u8; 160];
        let mut cursor = &mut line[..];
        let _ = writeln!(cursor, "reader over its byte budget: {bytes} bytes asked for, {live} live, budget {limit}");
        let left = cursor.len();
        let _ = std::io::stderr().write_all(&line[..line.len() - left]);
        std::process::abort();
    }
}

/// A directory for this process's inputs, made once.
fn scratch() -> &'static Path {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        // tmpfs where there is one: an input is written per run.
        let base = Path::new("/dev/shm");
        let base = if base.is_dir() { base.to_path_buf() } else { std::env::temp_dir() };
        let dir = base.join(format!("crb-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a scratch directory");
        dir
    })
}

/// Writes `data` as `scratch/name` and reads it as an upload of that format (see the crate
/// docs), under the byte budget. `companions` are other files written beside it first (the
/// frames a `.pvd` lists). A scene that loads is checked against what `load` promises.
pub fn read_as(name: &str, data: &[u8], companions: &[(&str, &[u8])]) {
    let dir = scratch();
    for (file, bytes) in companions {
        std::fs::write(dir.join(file), bytes).expect("a companion file");
    }
    let path = dir.join(name);
    std::fs::write(&path, data).expect("the input file");
    LIVE.store(0, Ordering::Relaxed);
    LIMIT.store(BASE_BUDGET.saturating_add(data.len().saturating_mul(BUDGET_PER_BYTE)), Ordering::Relaxed);
    let _ = input::shape(&path, &InputOptions::default());
    let loaded = input::load(&path, &InputOptions::default());
    LIMIT.store(usize::MAX, Ordering::Relaxed);
    if let Ok(scene) = loaded {
        assert!(scene.frames > 0 && scene.nodes > 0);
        for f in 0..scene.frames {
            assert!(scene.frame(f).iter().all(|v| v.is_finite()));
        }
        if let Some(faces) = &scene.faces {
            assert!(!faces.is_empty() && input::bad_face_index(faces, scene.nodes).is_none());
        }
        assert!(scene.colors.as_ref().is_none_or(|c| c.len() == scene.nodes));
    }
}
