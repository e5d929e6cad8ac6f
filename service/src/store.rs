//! Where uploads and results live: a directory (the embedded default, or one every machine
//! mounts) or S3-compatible object storage through `object_store`. Keys are made by the server
//! (`uploads/ID`, `results/ID-ATTEMPT.crb`), never taken from a request.
//!
//! A blob appears under its key whole or not at all: a directory blob is written to a temp
//! file beside it, fsynced, renamed and its directory fsynced; an object store's put is atomic.

use std::io;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use bytes::Bytes;
use futures_util::stream::{BoxStream, StreamExt, TryStreamExt};
use object_store::{GetOptions, GetRange, ObjectStore, ObjectStoreExt};
use tempfile::TempPath;
use tokio::io::{AsyncReadExt, AsyncSeekExt, AsyncWriteExt};

use crate::job::JobId;

/// The blob store.
#[derive(Clone)]
pub enum Store {
    /// Files under a directory.
    Dir(PathBuf),
    /// An object store (`s3://bucket/prefix`), with its URL for messages.
    Object(Arc<dyn ObjectStore>, String),
}

/// The key of a job's upload.
pub fn upload_key(id: &JobId) -> String {
    format!("uploads/{id}")
}

/// The key of one attempt's result: attempts never share a file, so a worker that lost its
/// lease cannot overwrite the result of the attempt that finished.
pub fn result_key(id: &JobId, attempt: u32) -> String {
    format!("results/{id}-{attempt}.crb")
}

impl Store {
    /// The store `spec` names: `s3://bucket[/prefix]` (credentials, region and endpoint from
    /// the usual `AWS_*` variables), or a directory, created if missing.
    pub fn open(spec: &str) -> anyhow::Result<Store> {
        if spec.starts_with("s3://") {
            let store = object_store::aws::AmazonS3Builder::from_env()
                .with_url(spec)
                .build()
                .with_context(|| format!("--store {spec}: cannot configure S3 (bucket in the URL; credentials, region and endpoint from AWS_*)"))?;
            let prefixed = object_store::prefix::PrefixStore::new(store, url_prefix(spec));
            return Ok(Store::Object(Arc::new(prefixed), spec.to_string()));
        }
        let dir = PathBuf::from(spec);
        for sub in ["uploads", "results"] {
            std::fs::create_dir_all(dir.join(sub)).with_context(|| format!("--store {spec}: cannot create {}", dir.join(sub).display()))?;
        }
        Ok(Store::Dir(dir))
    }

    /// The store, for messages.
    pub fn describe(&self) -> String {
        match self {
            Store::Dir(d) => d.display().to_string(),
            Store::Object(_, url) => url.clone(),
        }
    }

    /// A fresh local file to write a blob for `key` into, later [`commit`](Store::commit)ted:
    /// beside the key for a directory (the rename stays on one file system), in `spool`
    /// otherwise; its name ends in `suffix` (readers pick the format by extension). Removed when
    /// dropped uncommitted.
    pub fn staging(&self, key: &str, spool: &Path, suffix: &str) -> io::Result<TempPath> {
        let dir = match self {
            Store::Dir(d) => d.join(key).parent().map(Path::to_path_buf).unwrap_or_else(|| d.clone()),
            Store::Object(..) => spool.to_path_buf(),
        };
        Ok(tempfile::Builder::new().prefix(".partial-").suffix(suffix).tempfile_in(dir)?.into_temp_path())
    }

    /// Makes the written `staged` file the blob `key`, durably.
    pub async fn commit(&self, staged: TempPath, key: &str) -> anyhow::Result<()> {
        match self {
            Store::Dir(d) => {
                let target = d.join(key);
                tokio::task::spawn_blocking(move || crb_encoder::atomic_file::persist(staged, &target))
                .await?
                .with_context(|| format!("cannot store {key}"))
            }
            Store::Object(store, _) => {
                let mut file = tokio::fs::File::open(&staged).await?;
                let mut writer = object_store::buffered::BufWriter::new(Arc::clone(store), key.into());
                tokio::io::copy(&mut file, &mut writer).await.with_context(|| format!("cannot upload {key}"))?;
                writer.shutdown().await.with_context(|| format!("cannot upload {key}"))?;
                Ok(())
            }
        }
    }

    /// A local file holding blob `key`: the blob itself for a directory, a downloaded copy in
    /// `spool` (removed when dropped) otherwise.
    pub async fn local(&self, key: &str, spool: &Path) -> anyhow::Result<LocalBlob> {
        match self {
            Store::Dir(d) => Ok(LocalBlob::InStore(d.join(key))),
            Store::Object(store, _) => {
                let copy = tempfile::Builder::new().prefix(".download-").tempfile_in(spool)?.into_temp_path();
                let mut file = tokio::fs::File::create(&copy).await?;
                let mut stream = store.get(&key.into()).await.with_context(|| format!("cannot download {key}"))?.into_stream();
                while let Some(chunk) = stream.next().await {
                    file.write_all(&chunk.with_context(|| format!("cannot download {key}"))?).await?;
                }
                file.flush().await?;
                Ok(LocalBlob::Copy(copy))
            }
        }
    }

    /// Bytes `range` of blob `key`, as a stream.
    pub async fn read(&self, key: &str, range: Range<u64>) -> anyhow::Result<BoxStream<'static, io::Result<Bytes>>> {
        match self {
            Store::Dir(d) => {
                let mut file = tokio::fs::File::open(d.join(key)).await.with_context(|| format!("cannot open {key}"))?;
                file.seek(io::SeekFrom::Start(range.start)).await?;
                let reader = file.take(range.end - range.start);
                Ok(tokio_util::io::ReaderStream::with_capacity(reader, 64 * 1024).boxed())
            }
            Store::Object(store, _) => {
                let options = GetOptions { range: Some(GetRange::Bounded(range)), ..GetOptions::default() };
                let got = store.get_opts(&key.into(), options).await.with_context(|| format!("cannot read {key}"))?;
                Ok(got.into_stream().map_err(io::Error::other).boxed())
            }
        }
    }

    /// Removes the temporaries of blobs that were never committed (a front killed mid-upload
    /// and a worker killed mid-encode leave them) that nothing wrote to for `idle`: all of them
    /// with `idle` zero, for a store no other process writes to (an embedded server's at its
    /// start). A live upload writes to its temporary at least every [`crate::api::UPLOAD_IDLE`];
    /// a live encode's is replaced whole when the encode ends, so removing it early is harmless.
    /// Several processes may sweep one store at once.
    pub fn remove_partials(&self, idle: Duration) -> io::Result<usize> {
        let Store::Dir(dir) = self else { return Ok(0) };
        let mut removed = 0;
        for sub in ["uploads", "results"] {
            for entry in std::fs::read_dir(dir.join(sub))? {
                let entry = entry?;
                // `..partial-…tmp`: the encode's own temporary, beside the one it replaces.
                if !entry.file_name().to_string_lossy().trim_start_matches('.').starts_with("partial-") {
                    continue;
                }
                let stale = idle.is_zero() || entry.metadata().and_then(|m| m.modified()).is_ok_and(|t| t.elapsed().is_ok_and(|age| age > idle));
                if !stale {
                    continue;
                }
                match std::fs::remove_file(entry.path()) {
                    Ok(()) => removed += 1,
                    // Another process's sweep was first.
                    Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                    Err(e) => return Err(e),
                }
            }
        }
        Ok(removed)
    }

    /// Runs [`Store::remove_partials`] every `every` for the life of the process, for
    /// temporaries idle for `idle`; says what it removed, and when it cannot.
    pub async fn sweep_partials(self, every: Duration, idle: Duration) {
        loop {
            let store = self.clone();
            match tokio::task::spawn_blocking(move || store.remove_partials(idle)).await {
                Ok(Ok(0)) => {}
                Ok(Ok(n)) => eprintln!("crb: removed {n} temporary file(s) left in {} by stopped uploads or encodes", self.describe()),
                Ok(Err(e)) => eprintln!("crb: cannot clean {}: {e}", self.describe()),
                Err(e) => eprintln!("crb: cannot clean {}: {e}", self.describe()),
            }
            tokio::time::sleep(every).await;
        }
    }

    /// Removes blob `key`; a missing blob is not an error.
    pub async fn delete(&self, key: &str) -> anyhow::Result<()> {
        let done = match self {
            Store::Dir(d) => match tokio::fs::remove_file(d.join(key)).await {
                Err(e) if e.kind() != io::ErrorKind::NotFound => Err(anyhow::Error::from(e)),
                _ => Ok(()),
            },
            Store::Object(store, _) => match store.delete(&key.into()).await {
                Err(e) if !matches!(e, object_store::Error::NotFound { .. }) => Err(e.into()),
                _ => Ok(()),
            },
        };
        done.with_context(|| format!("cannot remove {key}"))
    }
}

/// A blob as a local file (see [`Store::local`]).
pub enum LocalBlob {
    /// The store's own file.
    InStore(PathBuf),
    /// A downloaded copy, removed when dropped.
    Copy(TempPath),
}

impl LocalBlob {
    /// The file.
    pub fn path(&self) -> &Path {
        match self {
            LocalBlob::InStore(p) => p,
            LocalBlob::Copy(p) => p,
        }
    }
}

/// The key prefix of `s3://bucket/a/b`: `a/b`.
fn url_prefix(spec: &str) -> object_store::path::Path {
    let rest = spec.trim_start_matches("s3://");
    rest.split_once('/').map_or_else(object_store::path::Path::default, |(_, p)| p.trim_matches('/').into())
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn read_all(store: &Store, key: &str, range: Range<u64>) -> Vec<u8> {
        let chunks: Vec<Bytes> = store.read(key, range).await.unwrap().try_collect().await.unwrap();
        chunks.concat()
    }

    #[tokio::test]
    async fn directory_blobs_appear_whole_and_read_by_range() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path().to_str().unwrap()).unwrap();
        let id = JobId::new();
        let key = result_key(&id, 1);
        let staged = store.staging(&key, dir.path(), ".crb").unwrap();
        std::fs::write(&staged, b"0123456789").unwrap();
        assert!(!dir.path().join(&key).exists(), "nothing under the key before the commit");
        store.commit(staged, &key).await.unwrap();
        assert_eq!(read_all(&store, &key, 2..5).await, b"234");
        assert_eq!(store.local(&key, dir.path()).await.unwrap().path(), dir.path().join(&key));
        store.delete(&key).await.unwrap();
        store.delete(&key).await.unwrap();
        assert!(!dir.path().join(&key).exists());
        let left = store.staging(&upload_key(&id), dir.path(), ".npy").unwrap().keep().unwrap();
        assert_eq!(store.remove_partials(Duration::from_secs(3600)).unwrap(), 0, "a fresh temporary stays");
        assert_eq!(store.remove_partials(Duration::ZERO).unwrap(), 1);
        assert!(!left.exists());
    }

    #[tokio::test]
    async fn object_store_blobs_round_trip() {
        let spool = tempfile::tempdir().unwrap();
        let store = Store::Object(Arc::new(object_store::memory::InMemory::new()), "memory://".into());
        let key = upload_key(&JobId::new());
        let staged = store.staging(&key, spool.path(), "").unwrap();
        std::fs::write(&staged, b"abcdef").unwrap();
        store.commit(staged, &key).await.unwrap();
        assert_eq!(read_all(&store, &key, 1..4).await, b"bcd");
        let local = store.local(&key, spool.path()).await.unwrap();
        assert_eq!(std::fs::read(local.path()).unwrap(), b"abcdef");
        store.delete(&key).await.unwrap();
        assert!(store.read(&key, 0..1).await.is_err());
    }

    #[test]
    fn s3_prefixes_come_from_the_url_path() {
        assert_eq!(url_prefix("s3://bucket").as_ref(), "");
        assert_eq!(url_prefix("s3://bucket/crb/jobs/").as_ref(), "crb/jobs");
    }
}
