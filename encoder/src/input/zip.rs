//! A `.zip` of per-frame `.ply` / `.obj` files: what people upload to the service and what a
//! frame folder becomes when it is mailed or downloaded.
//!
//! The frames are the archive's `.ply` / `.obj` entries under their own names (folders inside
//! the zip are dropped, names starting with `.` skipped), in natural order as a directory's
//! frames are; every other entry is ignored. They are unpacked into a temporary directory and
//! read as a directory's frames, and errors name the entry (`scene.zip/frame_7.ply: ...`).
//!
//! Safe for untrusted input: a zip whose entry names are absolute, climb out (`..`) or hold a
//! backslash is refused naming the entry (tools disagree on where such a file goes, so no
//! frame of it is guessed at or skipped), as is one that unpacks to more than
//! [`MAX_UNZIP_RATIO`] times its size (read through a limit: the sizes a zip declares may lie)
//! or holds more than [`MAX_ENTRIES`] entries.

use std::fs::File;
use std::io::{self, BufReader, Read};
use std::path::{Path, PathBuf};

use ::zip::ZipArchive;

use super::{extension, natural_cmp, InputError, InputErrorKind, Result};
use crate::scene::Scene;

/// A zip may unpack to at most this many times its own size (a generous ratio for text PLY;
/// more is a zip bomb).
pub const MAX_UNZIP_RATIO: u64 = 32;

/// Entries a zip may hold.
pub const MAX_ENTRIES: usize = 100_000;

/// Bytes of the first frame read to find its vertex count: a PLY header, or an OBJ's `v` lines.
const FRAME_PEEK_BYTES: u64 = 256 << 20;

/// An opened zip, its frames' names and entry indices in the order they play, and its size.
type Frames = (ZipArchive<File>, Vec<(String, usize)>, u64);

/// The frames of the zip at `path`: their names and entry indices, in the order they play.
fn frames(path: &Path) -> Result<Frames> {
    let (file, size) = super::open(path)?;
    let malformed = |m: String| InputError::new(path, InputErrorKind::Malformed(m));
    let mut archive = ZipArchive::new(file).map_err(|e| malformed(format!("not a readable zip: {e}")))?;
    if archive.len() > MAX_ENTRIES {
        return Err(malformed(format!("{} entries, more than the {MAX_ENTRIES} a zip may have", archive.len())));
    }
    let mut frames = Vec::new();
    for i in 0..archive.len() {
        let entry = archive.by_index(i).map_err(|e| malformed(format!("not a readable zip: {e}")))?;
        let raw = entry.name().map_err(|e| malformed(format!("not a readable zip: {e}")))?;
        if let Some(why) = unsafe_entry_name(&raw) {
            return Err(malformed(format!("its entry {} {why}; refused", quoted(&raw))));
        }
        let Some(name) = entry.enclosed_name().and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())) else { continue };
        if !entry.is_dir() && is_frame_file(&name) {
            frames.push((name, i));
        }
    }
    if frames.is_empty() {
        return Err(InputError::new(path, InputErrorKind::NoFrames));
    }
    frames.sort_by(|a, b| natural_cmp(&a.0, &b.0));
    if let Some(pair) = frames.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(malformed(format!("two frames are named {}", pair[0].0)));
    }
    let first = extension(Path::new(&frames[0].0));
    if let Some((other, _)) = frames.iter().find(|(name, _)| extension(Path::new(name)) != first) {
        let kind = InputErrorKind::Unsupported(format!("frames must all be .ply or all be .obj, but {other} differs from {}", frames[0].0));
        return Err(InputError::new(path, kind));
    }
    Ok((archive, frames, size))
}

/// Reads the frames of the zip at `path` into `scene` (see the module docs) and returns the
/// name each frame has in messages: `path/entry`.
pub(super) fn read(path: &Path, scene: &mut Scene) -> Result<Vec<PathBuf>> {
    let (mut archive, frames, size) = frames(path)?;
    let io_error = |e: io::Error| InputError::new(path, InputErrorKind::Io(e));
    let dir = tempfile::tempdir().map_err(io_error)?;
    let budget = size.saturating_mul(MAX_UNZIP_RATIO);
    let mut written = 0u64;
    let names: Vec<PathBuf> = frames.iter().map(|(name, _)| path.join(name)).collect();
    let mut files = Vec::with_capacity(frames.len());
    for ((name, i), at) in frames.iter().zip(&names) {
        let fail = |kind| InputError::new(at, kind);
        let mut entry = archive.by_index(*i).map_err(|e| fail(InputErrorKind::Malformed(e.to_string())))?;
        let file = dir.path().join(name);
        let mut out = File::create(&file).map_err(io_error)?;
        let mut limited = (&mut entry).take(budget - written + 1);
        written += io::copy(&mut limited, &mut out).map_err(|e| fail(InputErrorKind::Io(e)))?;
        if written > budget {
            let m = format!("it unpacks to more than {MAX_UNZIP_RATIO} times its size; refused as a zip bomb");
            return Err(InputError::new(path, InputErrorKind::Malformed(m)));
        }
        files.push(file);
    }
    super::load_frames(&files, scene).map_err(|e| match files.iter().position(|f| *f == e.path) {
        Some(f) => InputError { path: names[f].clone(), kind: e.kind },
        None => e,
    })?;
    Ok(names)
}

/// Frames and nodes of the zip at `path` (its frame count, and the first frame's vertices read
/// as [`super::frame_nodes`] does), without unpacking it: what a server checks of an upload
/// before queueing it.
pub(super) fn shape(path: &Path) -> Result<(usize, usize)> {
    let (mut archive, frames, _) = frames(path)?;
    let (first, index) = &frames[0];
    let at = path.join(first);
    let entry = archive.by_index(*index).map_err(|e| InputError::new(&at, InputErrorKind::Malformed(e.to_string())))?;
    let nodes = super::frame_nodes(first, BufReader::new(entry.take(FRAME_PEEK_BYTES))).map_err(|kind| InputError::new(&at, kind))?;
    Ok((frames.len(), nodes))
}

/// An entry's name as messages quote it, cut after 200 characters (a name may be 64 KiB).
fn quoted(name: &str) -> String {
    match name.char_indices().nth(200) {
        Some((cut, _)) => format!("{:?}...", &name[..cut]),
        None => format!("{name:?}"),
    }
}

/// Why a zip entry's name is not a plain relative path, if it is not.
fn unsafe_entry_name(name: &str) -> Option<&'static str> {
    let drive = name.as_bytes().get(1) == Some(&b':') && name.as_bytes()[0].is_ascii_alphabetic();
    if name.contains('\\') {
        Some("has a backslash in its name (a Windows path)")
    } else if name.starts_with('/') || drive {
        Some("has an absolute name")
    } else if name.split('/').any(|part| part == "..") {
        Some("climbs out of the zip's folder (`..`)")
    } else {
        None
    }
}

/// Whether a zip entry named `name` is a frame.
fn is_frame_file(name: &str) -> bool {
    matches!(extension(Path::new(name)).as_deref(), Some("ply" | "obj")) && !name.starts_with('.')
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;
    use crate::input::{load, InputOptions};

    fn zip_of(dir: &Path, entries: &[(&str, &[u8])]) -> PathBuf {
        let path = dir.join("scene.zip");
        let mut z = ::zip::ZipWriter::new(File::create(&path).unwrap());
        for (name, data) in entries {
            z.start_file(*name, ::zip::write::SimpleFileOptions::default()).unwrap();
            z.write_all(data).unwrap();
        }
        z.finish().unwrap();
        path
    }

    fn error(path: &Path) -> String {
        load(path, &InputOptions::default()).expect_err("refused").to_string()
    }

    #[test]
    fn zip_frames_load_flat_in_natural_order_and_other_entries_are_ignored() {
        let dir = tempfile::tempdir().unwrap();
        let z = zip_of(dir.path(), &[
            ("scene/frame_10.obj", b"v 10 0 0\n"),
            ("readme.txt", b"hi"),
            ("__MACOSX/.frame_1.obj", b"junk"),
            ("frame_2.obj", b"v 2 0 0\n"),
        ]);
        let scene = load(&z, &InputOptions::default()).unwrap();
        assert_eq!((scene.frames, scene.nodes), (2, 1));
        assert_eq!((scene.position(0, 0), scene.position(1, 0)), ([2.0, 0.0, 0.0], [10.0, 0.0, 0.0]));
        assert_eq!(shape(&z).unwrap(), (2, 1));
    }

    #[test]
    fn zip_entries_that_climb_out_are_absolute_or_have_backslashes_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        for (evil, why) in [("../../evil.ply", "climbs out"), ("a/../../b.ply", "climbs out"), ("/etc/f.ply", "absolute"), ("C:/f.ply", "absolute"), ("frames\\f2.ply", "backslash")] {
            let z = zip_of(dir.path(), &[("f1.ply", b"x"), (evil, b"x"), ("notes.txt", b"x")]);
            let message = error(&z);
            assert!(message.contains("scene.zip") && message.contains(&format!("{evil:?}")) && message.contains(why), "{evil}: {message}");
        }
    }

    #[test]
    fn zip_bombs_zips_without_frames_and_bad_frames_are_refused_naming_the_entry() {
        let dir = tempfile::tempdir().unwrap();
        let z = zip_of(dir.path(), &[("a.ply", &vec![b' '; 4 << 20])]);
        assert!(error(&z).contains("zip bomb"), "{}", error(&z));
        let z = zip_of(dir.path(), &[("notes.txt", b"none")]);
        assert!(error(&z).ends_with("scene.zip: no frames"), "{}", error(&z));
        let z = zip_of(dir.path(), &[("f1.obj", b"v 0 0 0\n"), ("f2.obj", b"v 0 0 0\nv 1 1 1\n")]);
        assert!(error(&z).contains("scene.zip/f2.obj: frame 1 has 2 nodes"), "{}", error(&z));
        let z = zip_of(dir.path(), &[("f1.obj", b"v 0 0 0\n"), ("f2.ply", b"ply\n")]);
        assert!(error(&z).contains("f2.ply differs from f1.obj"), "{}", error(&z));
        std::fs::write(&z, b"PK but not really a zip archive").unwrap();
        assert!(error(&z).contains("not a readable zip"), "{}", error(&z));
    }
}
