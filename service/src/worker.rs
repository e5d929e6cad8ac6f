//! Workers: take a job from the queue, run its encode in a child process (see
//! [`crate::encode_process`]), keep the lease and the progress fresh while it runs, and store
//! the result. Used by `crb worker` and by `crb serve` (`--workers N`).

use std::path::PathBuf;
use std::process::{ExitStatus, Stdio};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use crb_encoder::EncodeReport;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, BufReader};
use tokio::process::Command;
use tokio::sync::{watch, Notify};

use crate::encode_process::{EncodeJob, Report, EXIT_REJECTED};
use crate::queue::{Queue, Taken};
use crate::store::{result_key, upload_key, Store};

/// How workers run.
#[derive(Clone)]
pub struct WorkerSettings {
    /// Encodes at a time in this process.
    pub workers: usize,
    /// A job running longer fails.
    pub job_timeout: Duration,
    /// A worker renews its lease every fifth of this; a job whose lease runs out is taken again.
    pub lease: Duration,
    /// Address-space limit of each encode process.
    pub job_memory: Option<u64>,
    /// Largest frames × nodes a job may have.
    pub max_node_frames: Option<u64>,
    /// Local scratch space (downloads, job directories).
    pub spool: PathBuf,
    /// The `crb` executable (this one), run as `crb job-encode`.
    pub exe: PathBuf,
    /// Names this process in the queue (`host:pid`).
    pub name: String,
}

/// Shared by a process's workers.
pub struct Workers {
    /// The queue.
    pub queue: Queue,
    /// The blob store.
    pub store: Store,
    /// Settings.
    pub settings: WorkerSettings,
    /// Woken when a job is added by this process (embedded mode), so a take need not wait for
    /// the next poll.
    pub wake: Arc<Notify>,
}

/// How often an idle worker looks at the queue.
const POLL: Duration = Duration::from_millis(500);
/// How often a running job's progress is written at most.
const PROGRESS_EVERY: Duration = Duration::from_millis(250);
/// How often the end of an attempt is tried again while the database does not answer.
const RECORD_RETRY: Duration = Duration::from_secs(1);

impl Workers {
    /// Runs `settings.workers` workers until `stop` turns true; a job running then has its
    /// encode killed and goes back on the queue without using up an attempt.
    pub async fn run(self: Arc<Workers>, stop: watch::Receiver<bool>) {
        let tasks: Vec<_> = (0..self.settings.workers)
            .map(|i| {
                let me = Arc::clone(&self);
                let stop = stop.clone();
                tokio::spawn(async move { me.work(i, stop).await })
            })
            .collect();
        for t in tasks {
            let _ = t.await;
        }
    }

    async fn work(&self, index: usize, mut stop: watch::Receiver<bool>) {
        let name = format!("{}#{index}", self.settings.name);
        while !*stop.borrow() {
            match self.queue.take(&name, self.settings.lease).await {
                Ok(Some(taken)) => self.run_job(taken, &mut stop).await,
                Ok(None) => {
                    tokio::select! {
                        _ = self.wake.notified() => {}
                        _ = tokio::time::sleep(POLL) => {}
                        _ = stop.changed() => {}
                    }
                }
                Err(e) => {
                    eprintln!("crb worker {name}: cannot reach the queue: {e:#}");
                    tokio::time::sleep(Duration::from_secs(2)).await;
                }
            }
        }
    }

    async fn run_job(&self, taken: Taken, stop: &mut watch::Receiver<bool>) {
        let id = taken.job.id.clone();
        let attempt = taken.attempt;
        let outcome = self.encode(&taken, stop).await;
        let result = match outcome {
            Ok(Outcome::Done { report, key }) => match self.record(stop, || self.queue.complete(&id, attempt, &report, &key)).await {
                Ok(true) => Ok(()),
                // Deleted, or taken again after the lease ran out: this result is not wanted.
                Ok(false) => self.store.delete(&key).await,
                Err(e) => Err(e),
            },
            Ok(Outcome::Failed { error, retry }) => self.record(stop, || self.queue.fail(&id, attempt, &error, retry)).await.map(drop),
            Ok(Outcome::Lost) => Ok(()),
            Ok(Outcome::Stopped) => self.queue.release(&id, attempt).await.map(drop),
            Err(e) => {
                let error = format!("{e:#}");
                self.record(stop, || self.queue.fail(&id, attempt, &error, true)).await.map(drop)
            }
        };
        if let Err(e) = result {
            eprintln!("crb worker: job {id}: {e:#}");
        }
    }

    /// Runs `write`, the end of an attempt, again every [`RECORD_RETRY`] while the database
    /// does not answer: an attempt that finished in an outage is recorded when it is back
    /// (unless its lease was taken meanwhile, which the write's fence tells), not lost. Gives
    /// up when this process stops.
    async fn record<F, Fut>(&self, stop: &mut watch::Receiver<bool>, write: F) -> anyhow::Result<bool>
    where
        F: Fn() -> Fut,
        Fut: std::future::Future<Output = anyhow::Result<bool>>,
    {
        let mut said = false;
        loop {
            match write().await {
                Err(e) if !*stop.borrow() => {
                    if !said {
                        eprintln!("crb worker: cannot record the end of a job, trying again every {} s: {e:#}", RECORD_RETRY.as_secs());
                        said = true;
                    }
                    tokio::select! {
                        _ = tokio::time::sleep(RECORD_RETRY) => {}
                        _ = stop.changed() => {}
                    }
                }
                done => return done,
            }
        }
    }

    /// Runs one attempt's encode to its end.
    async fn encode(&self, taken: &Taken, stop: &mut watch::Receiver<bool>) -> anyhow::Result<Outcome> {
        let s = &self.settings;
        let job = &taken.job;
        let dir = tempfile::Builder::new().prefix("crb-job-").tempdir_in(&s.spool).context("cannot make the job's scratch directory")?;
        let upload = self.store.local(&upload_key(&job.id), &s.spool).await?;
        let link = dir.path().join(format!("upload.{}", job.params.format.extension()));
        std::os::unix::fs::symlink(std::fs::canonicalize(upload.path()).context("the upload is missing")?, &link)?;
        let key = result_key(&job.id, taken.attempt);
        let staged = self.store.staging(&key, &s.spool, ".crb")?;
        let spec = EncodeJob { params: job.params.clone(), output: staged.to_path_buf(), max_node_frames: s.max_node_frames, memory_limit: s.job_memory };
        let mut child = Command::new(&s.exe)
            .arg("job-encode")
            .arg(serde_json::to_string(&spec)?)
            .current_dir(dir.path())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            // Keep a single encode's threads to what the machine has, and glibc from reserving
            // an arena per thread (a large address space under --job-memory).
            .env("MALLOC_ARENA_MAX", "2")
            .kill_on_drop(true)
            .spawn()
            .with_context(|| format!("cannot start {} job-encode", s.exe.display()))?;
        // Held, never written: the encode ends itself when this closes (this process died).
        // `Child::wait` would close it, so it lives here.
        let _parent_alive = child.stdin.take();
        let stdout = child.stdout.take().expect("piped");
        let mut stderr = child.stderr.take().expect("piped");
        let (progress_tx, progress) = watch::channel(("starting".to_string(), 0.0f64));
        let lines = tokio::spawn(async move {
            let mut lines = BufReader::new(stdout).lines();
            let mut report = None;
            while let Ok(Some(line)) = lines.next_line().await {
                match serde_json::from_str::<Report>(&line) {
                    Ok(Report::Progress { stage, percent }) => {
                        let _ = progress_tx.send((stage, percent));
                    }
                    Ok(Report::Done { report: r }) => report = Some(r),
                    Err(_) => {}
                }
            }
            report
        });
        // The last 4 KiB of standard error: the failure's message.
        let errors = tokio::spawn(async move {
            let mut all = Vec::new();
            let mut buf = [0u8; 4096];
            while let Ok(n) = stderr.read(&mut buf).await {
                if n == 0 {
                    break;
                }
                all.extend_from_slice(&buf[..n]);
                if all.len() > 8192 {
                    all.drain(..all.len() - 4096);
                }
            }
            String::from_utf8_lossy(&all).trim().lines().last().unwrap_or("").to_string()
        });
        let deadline = tokio::time::sleep(s.job_timeout);
        tokio::pin!(deadline);
        // Progress is written when it changed (at most every PROGRESS_EVERY), the lease at
        // least every fifth of its length.
        let mut tick = tokio::time::interval(PROGRESS_EVERY.min(s.lease / 5));
        let mut renewed = tokio::time::Instant::now();
        let mut written = ("starting".to_string(), 0.0);
        // While renewals fail (the database is down), every tick tries again, so the lease is
        // back as soon as the database is; the failure is said once.
        let mut failing = false;
        let status = loop {
            tokio::select! {
                status = child.wait() => break status?,
                _ = tick.tick() => {
                    let now = progress.borrow().clone();
                    if now == written && renewed.elapsed() < s.lease / 5 && !failing {
                        continue;
                    }
                    match self.queue.renew(&job.id, taken.attempt, s.lease, &now.0, now.1).await {
                        Ok(true) => {
                            if failing {
                                eprintln!("crb worker: job {}: the lease is renewed again", job.id);
                            }
                            (written, renewed, failing) = (now, tokio::time::Instant::now(), false);
                        }
                        Ok(false) => {
                            let _ = child.kill().await;
                            return Ok(Outcome::Lost);
                        }
                        Err(e) if !failing => {
                            eprintln!("crb worker: job {}: cannot renew the lease: {e:#}", job.id);
                            failing = true;
                        }
                        Err(_) => {}
                    }
                }
                () = &mut deadline => {
                    let _ = child.kill().await;
                    let secs = s.job_timeout.as_secs_f64();
                    return Ok(Outcome::Failed { error: format!("the encode ran longer than this server's --job-timeout of {secs} s and was stopped"), retry: false });
                }
                _ = stop.changed() => {
                    let _ = child.kill().await;
                    return Ok(Outcome::Stopped);
                }
            }
        };
        let report = lines.await.unwrap_or(None);
        let message = errors.await.unwrap_or_default();
        match (status.success(), report) {
            (true, Some(report)) => {
                self.store.commit(staged, &key).await?;
                Ok(Outcome::Done { report, key })
            }
            (true, None) => Ok(Outcome::Failed { error: "the encoder finished without a report".into(), retry: true }),
            (false, _) if status.code() == Some(i32::from(EXIT_REJECTED)) => Ok(Outcome::Failed { error: message, retry: false }),
            (false, _) => Ok(Outcome::Failed { error: crash_reason(status, &message, s.job_memory), retry: true }),
        }
    }
}

/// How an attempt ended.
enum Outcome {
    Done { report: EncodeReport, key: String },
    Failed { error: String, retry: bool },
    /// The job was deleted or is another attempt's now.
    Lost,
    /// This process is shutting down.
    Stopped,
}

/// Why an encode process died, in words.
fn crash_reason(status: ExitStatus, stderr: &str, memory: Option<u64>) -> String {
    use std::os::unix::process::ExitStatusExt;
    let how = match (status.signal(), status.code()) {
        (Some(sig), _) => format!("the encode process was killed by signal {sig} ({})", signal_name(sig)),
        (None, Some(code)) => format!("the encode process exited with code {code}"),
        (None, None) => "the encode process ended".to_string(),
    };
    let oom = stderr.contains("memory allocation") || stderr.contains("out of memory");
    match (oom, memory) {
        (true, Some(limit)) => format!("{how}: out of memory (the limit is --job-memory {limit} bytes): {stderr}"),
        (true, None) => format!("{how}: out of memory: {stderr}"),
        _ if stderr.is_empty() => how,
        _ => format!("{how}: {stderr}"),
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        6 => "SIGABRT",
        7 => "SIGBUS",
        9 => "SIGKILL: out of memory, or killed",
        11 => "SIGSEGV",
        15 => "SIGTERM",
        _ => "a signal",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt;

    #[test]
    fn crash_reasons_name_the_signal_and_the_memory_limit() {
        let abort = ExitStatus::from_raw(6);
        let r = crash_reason(abort, "memory allocation of 4096 bytes failed", Some(1 << 28));
        assert_eq!(r, "the encode process was killed by signal 6 (SIGABRT): out of memory (the limit is --job-memory 268435456 bytes): memory allocation of 4096 bytes failed");
        assert_eq!(crash_reason(ExitStatus::from_raw(1 << 8), "", None), "the encode process exited with code 1");
    }
}
