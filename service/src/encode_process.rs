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
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crb_encoder::input;
use crb_encoder::{atomic_file, EncodeError, EncodeReport};

use crate::job::JobParams;

/// Exit code of an encode whose scene or options are at fault.
pub const EXIT_REJECTED: u8 = 2;
/// Exit code of an encode stopped because the worker went away.
pub const EXIT_ORPHANED: i32 = 3;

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
    let scene = input::load(&upload, &p.input_options()).map_err(|e| Failure::rejected(e.to_string()))?;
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
}
