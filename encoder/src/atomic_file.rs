//! Atomic replacement of output files: bytes go to a hidden temporary file in the destination's
//! directory, which is flushed, synced and renamed over the destination only when complete.
//!
//! Whatever kills the writer (an error, a panic, SIGKILL, a power cut after the sync), the
//! destination holds either its old contents (or nothing) or the complete new file, never a
//! truncated one. A killed writer may leave its temporary (`.NAME.XXXXXX.tmp`) behind: hidden,
//! and never under the destination's name.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;

/// A file being written that appears at its destination path only on [`AtomicFile::commit`].
/// Dropped uncommitted, it removes its temporary and leaves the destination untouched.
pub struct AtomicFile {
    path: PathBuf,
    out: BufWriter<NamedTempFile>,
}

impl AtomicFile {
    /// Creates the temporary for `path` beside it (same directory, so the final rename stays
    /// on one file system and is atomic).
    pub fn create(path: &Path) -> io::Result<AtomicFile> {
        let tmp = temp_builder(&temp_prefix(path), 0o666).tempfile_in(parent(path))?;
        Ok(AtomicFile { path: path.to_path_buf(), out: BufWriter::new(tmp) })
    }

    /// The destination path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes, syncs the data to disk, renames the temporary over the destination and syncs
    /// the directory, so the rename itself survives a crash.
    pub fn commit(self) -> io::Result<()> {
        let tmp = self.out.into_inner().map_err(io::IntoInnerError::into_error)?;
        tmp.as_file().sync_all()?;
        tmp.persist(&self.path).map_err(|e| e.error)?;
        sync_dir(parent(&self.path))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.out.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// Moves the complete file `written`, a temporary in `path`'s directory, to `path` as
/// [`AtomicFile::commit`] does: data synced, renamed, directory synced.
pub fn persist(written: tempfile::TempPath, path: &Path) -> io::Result<()> {
    File::open(&written)?.sync_all()?;
    written.persist(path).map_err(|e| e.error)?;
    sync_dir(parent(path))
}

/// Writes `bytes` to `path` atomically (see the [module docs](self)).
pub fn write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut file = AtomicFile::create(path)?;
    file.write_all(bytes)?;
    file.commit()
}

/// A directory being filled that appears at its destination path only on
/// [`AtomicDir::commit`]; dropped uncommitted, it is removed with its contents.
pub struct AtomicDir {
    path: PathBuf,
    tmp: tempfile::TempDir,
}

impl AtomicDir {
    /// Creates the temporary directory for `path` beside it.
    pub fn create(path: &Path) -> io::Result<AtomicDir> {
        let tmp = temp_builder(&temp_prefix(path), 0o777).tempdir_in(parent(path))?;
        Ok(AtomicDir { path: path.to_path_buf(), tmp })
    }

    /// The destination path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Where to put the files: inside the temporary directory.
    pub fn dir(&self) -> &Path {
        self.tmp.path()
    }

    /// Syncs the directory and moves it to the destination. An empty directory there is
    /// replaced atomically; a non-empty one (or a file) is moved aside first and removed after,
    /// so between the two renames the destination briefly does not exist — never half written.
    pub fn commit(self) -> io::Result<()> {
        sync_dir(self.tmp.path())?;
        let tmp = self.tmp.keep();
        let aside = match std::fs::rename(&tmp, &self.path) {
            Ok(()) => None,
            Err(_) if self.path.exists() => {
                let aside = temp_builder(&temp_prefix(&self.path), 0o700).tempdir_in(parent(&self.path))?.keep();
                std::fs::remove_dir(&aside)?;
                std::fs::rename(&self.path, &aside)?;
                std::fs::rename(&tmp, &self.path)?;
                Some(aside)
            }
            Err(e) => return Err(e),
        };
        sync_dir(parent(&self.path))?;
        match aside {
            Some(old) if old.is_dir() => std::fs::remove_dir_all(old),
            Some(old) => std::fs::remove_file(old),
            None => Ok(()),
        }
    }
}

/// Temporaries are named `.NAME.XXXXXX.tmp`: hidden, and recognisably the destination's.
fn temp_prefix(path: &Path) -> String {
    format!(".{}.", path.file_name().map_or_else(|| "crb".into(), |n| n.to_string_lossy()))
}

/// A builder for a temporary named after `prefix`, created with `mode` less the umask (as a
/// plain `File::create` would be), not tempfile's private 0600.
fn temp_builder(prefix: &str, mode: u32) -> tempfile::Builder<'_, 'static> {
    let mut builder = tempfile::Builder::new();
    builder.prefix(prefix).suffix(".tmp");
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(mode));
    #[cfg(not(unix))]
    let _ = mode;
    builder
}

/// The directory `path` is in (`.` for a bare file name).
fn parent(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Makes a rename in `dir` durable. Only Unix can open a directory to sync it; elsewhere the
/// file system's own ordering is all there is.
fn sync_dir(dir: &Path) -> io::Result<()> {
    #[cfg(unix)]
    File::open(dir)?.sync_all()?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::tests::temp_dir;

    fn listing(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        names
    }

    #[test]
    fn uncommitted_file_leaves_the_old_contents_and_no_temporary() {
        let dir = temp_dir("atomic-drop");
        let path = dir.join("out.crb");
        std::fs::write(&path, b"old").unwrap();
        let mut file = AtomicFile::create(&path).unwrap();
        file.write_all(b"new and longer").unwrap();
        file.flush().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        drop(file);
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert_eq!(listing(&dir), ["out.crb"]);
    }

    #[test]
    fn committed_file_replaces_the_old_one() {
        let dir = temp_dir("atomic-commit");
        let path = dir.join("out.crb");
        std::fs::write(&path, b"old").unwrap();
        write(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        assert_eq!(listing(&dir), ["out.crb"]);
    }

    #[test]
    fn committed_dir_replaces_a_non_empty_one_and_uncommitted_leaves_it() {
        let dir = temp_dir("atomic-dir");
        let path = dir.join("frames");
        std::fs::create_dir(&path).unwrap();
        std::fs::write(path.join("old.ply"), b"old").unwrap();
        let pending = AtomicDir::create(&path).unwrap();
        std::fs::write(pending.dir().join("new.ply"), b"new").unwrap();
        drop(pending);
        assert_eq!((listing(&dir), listing(&path)), (vec!["frames".to_string()], vec!["old.ply".to_string()]));
        let pending = AtomicDir::create(&path).unwrap();
        std::fs::write(pending.dir().join("new.ply"), b"new").unwrap();
        pending.commit().unwrap();
        assert_eq!((listing(&dir), listing(&path)), (vec!["frames".to_string()], vec!["new.ply".to_string()]));
    }
}
