//! One encode, in a process of its own (`crb job-encode`, started by a worker): a scene that
//! crashes the parser or the encoder, or runs it out of memory, takes down only this process,
//! and the worker can kill it at the job's timeout or when the job is cancelled.
//!
//! The worker runs it in a private directory holding `upload.EXT` (the scene). It reports on
//! standard output, one JSON object a line: `{"stage": ..., "percent": ...}` as it goes, then
//! `{"report": {...}}`; a failure is one line on standard error. It exits when its standard
//! input closes, so a worker that dies takes its encode with it.
//!
//! Exit codes: 0 done; [`EXIT_REJECTED`] the scene or the options are bad (the job fails, no
//! retry); anything else, or a signal, is a crash (the job is tried again).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crb_encoder::input::{self, InputOptions};
use crb_encoder::{atomic_file, EncodeError, EncodeReport};

use crate::job::{JobParams, SceneFormat};

/// Exit code of an encode whose scene or options are at fault.
pub const EXIT_REJECTED: u8 = 2;
/// Exit code of an encode stopped because the worker went away.
pub const EXIT_ORPHANED: i32 = 3;

/// A zip may unpack to at most this many times its own size (a generous ratio for text PLY;
/// more is a zip bomb).
const MAX_UNZIP_RATIO: u64 = 32;
/// Frames a zip may hold.
const MAX_ZIP_ENTRIES: usize = 100_000;

/// What the encode process needs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EncodeJob {
    /// What the job asks.
    pub params: JobParams,
    /// Where to write the `.crb` (atomically).
    pub output: PathBuf,
    /// Largest frames × nodes the server accepts.
    pub max_node_frames: Option<u64>,
    /// Address-space limit of the process, bytes.
    pub memory_limit: Option<u64>,
}

/// One line of the encode process's standard output.
#[derive(Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Report {
    /// Progress.
    Progress {
        /// `reading`, an encoder stage, or `writing`.
        stage: String,
        /// Of the whole job.
        percent: f64,
    },
    /// The end.
    Done {
        /// What the encoder reported.
        report: EncodeReport,
    },
}

/// Why an encode did not finish.
struct Failure {
    message: String,
    rejected: bool,
}

impl Failure {
    fn rejected(message: impl Into<String>) -> Failure {
        Failure { message: message.into(), rejected: true }
    }

    fn crashed(message: impl Into<String>) -> Failure {
        Failure { message: message.into(), rejected: false }
    }
}

/// Share of the whole job of each stage, in percent: reading, the encoder's stages, writing.
const SHARES: [(&str, f64); 9] = [
    ("reading", 5.0),
    ("srb_construction", 25.0),
    ("srb_combination", 5.0),
    ("un_compression_1", 10.0),
    ("crb_construction", 10.0),
    ("un_compression_2", 10.0),
    ("entropy_coding", 15.0),
    ("verification", 15.0),
    ("writing", 5.0),
];

/// Percent of the whole job done when `stage` is `done` (0..1) through.
fn overall_percent(stage: &str, done: f64) -> f64 {
    let Some(i) = SHARES.iter().position(|(s, _)| *s == stage) else { return 0.0 };
    SHARES[..i].iter().map(|(_, w)| w).sum::<f64>() + SHARES[i].1 * done.clamp(0.0, 1.0)
}

/// Runs `job` on `upload.EXT` in the current directory; returns the exit code.
pub fn run(job: &EncodeJob) -> u8 {
    watch_parent();
    if let Some(limit) = job.memory_limit {
        if let Err(e) = rlimit::setrlimit(rlimit::Resource::AS, limit, limit) {
            eprintln!("cannot limit the encode's memory to {limit} bytes: {e}");
            return 1;
        }
    }
    match encode(job) {
        Ok(report) => {
            emit(&Report::Done { report });
            0
        }
        Err(f) => {
            eprintln!("{}", f.message);
            if f.rejected {
                EXIT_REJECTED
            } else {
                1
            }
        }
    }
}

fn encode(job: &EncodeJob) -> Result<EncodeReport, Failure> {
    let p = &job.params;
    emit(&Report::Progress { stage: "reading".into(), percent: 0.0 });
    let upload = PathBuf::from(format!("upload.{}", p.format.extension()));
    let source = match p.format {
        SceneFormat::Zip => unzip_frames(&upload, Path::new("frames"))?,
        SceneFormat::Npy | SceneFormat::Pc2 => upload,
    };
    let scene = input::load(&source, &InputOptions::default()).map_err(|e| Failure::rejected(e.to_string()))?;
    let node_frames = scene.frames as u64 * scene.nodes as u64;
    if let Some(max) = job.max_node_frames.filter(|&m| node_frames > m) {
        return Err(Failure::rejected(format!(
            "the scene has {} frames of {} nodes ({node_frames} node-frames), more than this server's --max-node-frames {max}",
            scene.frames, scene.nodes
        )));
    }
    let mut opts = p.request.options(&scene).map_err(|e| Failure::rejected(e.to_string()))?;
    // Reports come from the encoder's threads: keep the percent from going back.
    let shown = Arc::new(Mutex::new(0.0f64));
    let on_stage = Arc::new(move |stage: &str, done: f64| {
        let percent = overall_percent(stage, done);
        let mut last = shown.lock().unwrap_or_else(|e| e.into_inner());
        if percent > *last || done == 0.0 {
            *last = percent;
            emit(&Report::Progress { stage: stage.to_string(), percent });
        }
    });
    opts.on_stage = Some(on_stage);
    let encoded = crb_encoder::encode(&scene, &opts).map_err(|e| match e {
        EncodeError::Gpu(_) => Failure::crashed(e.to_string()),
        _ => Failure::rejected(e.to_string()),
    })?;
    emit(&Report::Progress { stage: "writing".into(), percent: overall_percent("writing", 0.0) });
    atomic_file::write(&job.output, &encoded.bytes).map_err(|e| Failure::crashed(format!("cannot write the result: {e}")))?;
    Ok(encoded.report)
}

/// Unpacks the `.ply`/`.obj` files of the zip at `path` into `dir`, flat, under their own
/// names (folders inside the zip are dropped; see [`frame_entries`] for the names refused).
fn unzip_frames(path: &Path, dir: &Path) -> Result<PathBuf, Failure> {
    let bad = |m: String| Failure::rejected(format!("the uploaded zip: {m}"));
    let file = std::fs::File::open(path).map_err(|e| Failure::crashed(format!("cannot open the upload: {e}")))?;
    let size = file.metadata().map_or(0, |m| m.len());
    let mut archive = zip::ZipArchive::new(file).map_err(|e| bad(e.to_string()))?;
    if archive.len() > MAX_ZIP_ENTRIES {
        return Err(bad(format!("{} entries, more than the {MAX_ZIP_ENTRIES} frames a job may have", archive.len())));
    }
    std::fs::create_dir_all(dir).map_err(|e| Failure::crashed(format!("cannot unpack the upload: {e}")))?;
    let budget = size.saturating_mul(MAX_UNZIP_RATIO);
    let mut written = 0u64;
    let frames = frame_entries(&mut archive).map_err(bad)?;
    if let Some(pair) = frames.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(bad(format!("two frames are named {}", pair[0].0)));
    }
    for (name, i) in &frames {
        let mut entry = archive.by_index(*i).map_err(|e| bad(e.to_string()))?;
        let mut out = std::fs::File::create(dir.join(name)).map_err(|e| Failure::crashed(format!("cannot unpack {name}: {e}")))?;
        // Read through a limit: the sizes a zip declares may lie.
        let mut limited = (&mut entry).take(budget - written + 1);
        let n = std::io::copy(&mut limited, &mut out).map_err(|e| bad(format!("{name}: {e}")))?;
        written += n;
        if written > budget {
            return Err(bad(format!("it unpacks to more than {MAX_UNZIP_RATIO} times its size; refused as a zip bomb")));
        }
    }
    if frames.is_empty() {
        return Err(bad("no .ply or .obj files in it".into()));
    }
    Ok(dir.to_path_buf())
}

/// The frames of a zip, as the encode takes them: the `.ply`/`.obj` files under their own
/// names (folders dropped), with their entry indices, in name order. A zip with an entry whose
/// name is absolute, climbs out (`..`) or holds a backslash is refused, naming the entry:
/// tools disagree on where such a file goes, so no frame of it is guessed at or skipped.
/// Errors are whole sentences after "the uploaded zip: ".
pub fn frame_entries<R: Read + std::io::Seek>(archive: &mut zip::ZipArchive<R>) -> Result<Vec<(String, usize)>, String> {
    let mut frames = Vec::new();
    for i in 0..archive.len() {
        let entry = archive.by_index(i).map_err(|e| format!("it is not a readable zip: {e}"))?;
        let raw = entry.name().map_err(|e| format!("it is not a readable zip: {e}"))?;
        if let Some(why) = unsafe_entry_name(&raw) {
            return Err(format!("its entry {raw:?} {why}; refused"));
        }
        let Some(name) = entry.enclosed_name().and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())) else { continue };
        if !entry.is_dir() && is_frame_file(&name) {
            frames.push((name, i));
        }
    }
    frames.sort();
    Ok(frames)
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

/// Whether a zip entry named `name` is a frame `crb` reads.
fn is_frame_file(name: &str) -> bool {
    let lower = name.to_ascii_lowercase();
    (lower.ends_with(".ply") || lower.ends_with(".obj")) && !name.starts_with('.')
}

fn emit(report: &Report) {
    let mut line = serde_json::to_string(report).expect("reports serialise");
    line.push('\n');
    let mut out = std::io::stdout().lock();
    // A worker that stopped reading is gone; `watch_parent` ends the process.
    let _ = out.write_all(line.as_bytes()).and_then(|()| out.flush());
}

/// Ends the process when standard input closes: the worker holds the other end and never
/// writes, so end of file means it died.
fn watch_parent() {
    std::thread::spawn(|| {
        let mut sink = [0u8; 64];
        let mut stdin = std::io::stdin().lock();
        while matches!(stdin.read(&mut sink), Ok(n) if n > 0) {}
        std::process::exit(EXIT_ORPHANED);
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crb_encoder::pipeline::STAGES;

    #[test]
    fn percent_grows_through_the_stages() {
        let mut last = -1.0;
        for (stage, _) in SHARES {
            for done in [0.0, 0.5, 1.0] {
                let p = overall_percent(stage, done);
                assert!(p >= last, "{stage} {done}");
                last = p;
            }
        }
        assert_eq!(last, 100.0);
        for stage in STAGES {
            assert!(SHARES.iter().any(|(s, _)| *s == stage), "{stage} has a share");
        }
    }

    fn zip_of(entries: &[(&str, &[u8])]) -> tempfile::NamedTempFile {
        let file = tempfile::NamedTempFile::new().unwrap();
        let mut z = zip::ZipWriter::new(file.reopen().unwrap());
        for (name, data) in entries {
            z.start_file(*name, zip::write::SimpleFileOptions::default()).unwrap();
            z.write_all(data).unwrap();
        }
        z.finish().unwrap();
        file
    }

    #[test]
    fn zip_entries_unpack_flat_inside_and_only_frames() {
        let z = zip_of(&[("scene/frame_1.obj", b"v 0 0 0\n"), ("readme.txt", b"hi"), ("__MACOSX/.frame_1.obj", b"junk")]);
        let dir = tempfile::tempdir().unwrap();
        unzip_frames(z.path(), dir.path()).ok().unwrap();
        let mut names: Vec<String> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        // A nested frame lands flat; what is no frame stays packed.
        assert_eq!(names, ["frame_1.obj"]);
    }

    #[test]
    fn zip_entries_that_climb_out_are_absolute_or_have_backslashes_are_refused_by_name() {
        for (evil, why) in [("../../evil.ply", "climbs out"), ("a/../../b.ply", "climbs out"), ("/etc/f.ply", "absolute"), ("C:/f.ply", "absolute"), ("frames\\f2.ply", "backslash")] {
            let z = zip_of(&[("f1.ply", b"x"), (evil, b"x"), ("notes.txt", b"x")]);
            let dir = tempfile::tempdir().unwrap();
            let err = unzip_frames(z.path(), dir.path()).err().unwrap();
            assert!(err.rejected && err.message.contains(&format!("{evil:?}")) && err.message.contains(why), "{evil}: {}", err.message);
        }
    }

    #[test]
    fn zip_bombs_and_empty_zips_are_refused() {
        let zeros = vec![b' '; 4 << 20];
        let z = zip_of(&[("a.ply", &zeros)]);
        let dir = tempfile::tempdir().unwrap();
        let err = unzip_frames(z.path(), dir.path()).err().unwrap();
        assert!(err.rejected && err.message.contains("zip bomb"), "{}", err.message);
        let z = zip_of(&[("notes.txt", b"none")]);
        let err = unzip_frames(z.path(), dir.path()).err().unwrap();
        assert!(err.message.contains("no .ply or .obj"), "{}", err.message);
    }
}
