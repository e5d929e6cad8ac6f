//! The durable job queue: one `jobs` table in SQLite (embedded) or PostgreSQL (scale-out),
//! the same SQL for both but for the row lock of a take.
//!
//! A worker *takes* a job by setting it running under a lease that it renews while it works;
//! each take counts as an attempt. A job whose lease runs out (its worker died) is taken again
//! by another worker, or fails once it has used its attempts. Every write a worker makes is
//! fenced by the attempt number it took, so a worker that lost its lease can neither finish
//! nor fail a job that someone else now runs.

use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use sqlx::any::{AnyPoolOptions, AnyRow};
// Dynamic SQL here is built from this file's constants only, never from input.
use sqlx::{AnyPool, AssertSqlSafe, Executor, Row};

use crb_encoder::EncodeReport;

use crate::job::{now_ms, JobId, JobParams, JobRecord, JobState};

/// Which database holds the queue.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dialect {
    /// One file under the data directory; one process uses it.
    Sqlite,
    /// Shared by any number of fronts and workers.
    Postgres,
}

impl Dialect {
    /// The name `/v1/health` shows.
    pub fn name(self) -> &'static str {
        match self {
            Dialect::Sqlite => "sqlite",
            Dialect::Postgres => "postgres",
        }
    }
}

/// The queue, with its connection pool.
#[derive(Clone)]
pub struct Queue {
    pool: AnyPool,
    dialect: Dialect,
    /// What the probes found (see [`probe`]).
    state: Arc<DbState>,
}

/// What this process knows of the database without asking it.
#[derive(Default)]
struct DbState {
    /// Whether it failed the last probe.
    down: AtomicBool,
    /// When it last answered again after an outage.
    back_at: Mutex<Option<Instant>>,
}

/// What a query answers while the last probe found the database down: refused at once
/// instead of waiting for a connection that will not come.
pub const DATABASE_DOWN: &str = "the job database does not answer";

/// Longest wait for a pooled connection. Short, so that a request in the first moment of an
/// outage (before a probe notices) is refused in seconds, not left hanging.
const ACQUIRE_TIMEOUT: Duration = Duration::from_secs(2);
/// How often the database is probed, and how long a probe may take before it counts as down.
const PROBE_EVERY: Duration = Duration::from_millis(500);
const PROBE_TIMEOUT: Duration = Duration::from_secs(1);

/// The PostgreSQL advisory lock held while the table is created: fronts and workers started
/// together on a fresh database would otherwise race in `CREATE TABLE IF NOT EXISTS`, which is
/// not atomic there (one fails on `pg_type_typname_nsp_index`). Any constant works if it is
/// the same in every process; these are the bytes of "crb_jobs".
const SCHEMA_LOCK: i64 = 0x6372_625f_6a6f_6273;

const SCHEMA: &str = "CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    state TEXT NOT NULL,
    params TEXT NOT NULL,
    upload_bytes BIGINT NOT NULL,
    created_at BIGINT NOT NULL,
    started_at BIGINT,
    finished_at BIGINT,
    attempts BIGINT NOT NULL,
    max_attempts BIGINT NOT NULL,
    worker TEXT,
    lease_until BIGINT,
    stage TEXT,
    percent DOUBLE PRECISION,
    report TEXT,
    error TEXT,
    last_failure TEXT,
    result_key TEXT,
    result_bytes BIGINT,
    encode_seconds DOUBLE PRECISION
)";

const INDEX: &str = "CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs (state, created_at)";

const COLUMNS: &str = "id, state, params, upload_bytes, created_at, started_at, finished_at, attempts, max_attempts, stage, percent, report, error, result_key, result_bytes";

/// A job a worker has taken: the record and the attempt that fences its writes.
#[derive(Clone, Debug)]
pub struct Taken {
    /// The job as it was taken.
    pub job: JobRecord,
    /// The attempt number this worker holds.
    pub attempt: u32,
}

impl Queue {
    /// Opens the queue at `url` (`sqlite://PATH` or `postgres://…`), creating the table.
    pub async fn open(url: &str) -> anyhow::Result<Queue> {
        sqlx::any::install_default_drivers();
        let dialect = if url.starts_with("sqlite:") {
            Dialect::Sqlite
        } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            Dialect::Postgres
        } else {
            anyhow::bail!("--queue {url}: give a postgres:// URL (or leave it out for the embedded SQLite queue)");
        };
        let options = AnyPoolOptions::new().max_connections(8).acquire_timeout(ACQUIRE_TIMEOUT);
        let options = match dialect {
            // One writer at a time, a wait instead of "database is locked", and every commit on
            // disk before it returns (a job is durable before 202 is sent).
            Dialect::Sqlite => options.after_connect(|conn, _| {
                Box::pin(async move {
                    conn.execute("PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; PRAGMA busy_timeout = 10000;").await?;
                    Ok(())
                })
            }),
            Dialect::Postgres => options,
        };
        let pool = options.connect(url).await.with_context(|| format!("cannot open the job queue at {}", redact(url)))?;
        create_schema(&pool, dialect).await?;
        let state = Arc::new(DbState::default());
        tokio::spawn(probe(pool.clone(), Arc::clone(&state)));
        Ok(Queue { pool, dialect, state })
    }

    /// SQLite or PostgreSQL.
    pub fn dialect(&self) -> Dialect {
        self.dialect
    }

    /// Whether the database answered its last probe (at most [`PROBE_EVERY`] ago, plus
    /// [`PROBE_TIMEOUT`]): known without waiting on it.
    pub fn is_up(&self) -> bool {
        !self.state.down.load(Ordering::Relaxed)
    }

    /// Whether the database came back from an outage less than `grace` ago.
    fn just_back(&self, grace: Duration) -> bool {
        let back_at = *self.state.back_at.lock().unwrap_or_else(|e| e.into_inner());
        back_at.is_some_and(|t| t.elapsed() < grace)
    }

    /// The pool, or at once [`DATABASE_DOWN`] while the database is known to be down.
    fn pool(&self) -> anyhow::Result<&AnyPool> {
        if !self.is_up() {
            anyhow::bail!(DATABASE_DOWN);
        }
        Ok(&self.pool)
    }

    /// Adds a queued job (committed, hence durable, when this returns) and returns it.
    pub async fn insert(&self, id: &JobId, params: &JobParams, upload_bytes: u64, max_attempts: u32) -> anyhow::Result<JobRecord> {
        let job = JobRecord {
            id: id.clone(),
            state: JobState::Queued,
            params: params.clone(),
            upload_bytes,
            created_at: now_ms(),
            started_at: None,
            finished_at: None,
            attempts: 0,
            max_attempts,
            stage: None,
            percent: None,
            report: None,
            error: None,
            result_key: None,
            result_bytes: None,
        };
        sqlx::query("INSERT INTO jobs (id, state, params, upload_bytes, created_at, attempts, max_attempts) VALUES ($1, 'queued', $2, $3, $4, 0, $5)")
            .bind(id.as_str())
            .bind(serde_json::to_string(params)?)
            .bind(upload_bytes as i64)
            .bind(job.created_at)
            .bind(i64::from(max_attempts))
            .execute(self.pool()?)
            .await?;
        Ok(job)
    }

    /// The job `id`, if it exists.
    pub async fn get(&self, id: &JobId) -> anyhow::Result<Option<JobRecord>> {
        let row = sqlx::query(AssertSqlSafe(format!("SELECT {COLUMNS} FROM jobs WHERE id = $1"))).bind(id.as_str()).fetch_optional(self.pool()?).await?;
        row.map(|r| record(&r)).transpose()
    }

    /// Up to `limit` jobs, newest first, after skipping `offset`; and how many there are.
    pub async fn list(&self, limit: u32, offset: u64) -> anyhow::Result<(Vec<JobRecord>, u64)> {
        let rows = sqlx::query(AssertSqlSafe(format!("SELECT {COLUMNS} FROM jobs ORDER BY created_at DESC, id DESC LIMIT $1 OFFSET $2")))
            .bind(i64::from(limit))
            .bind(offset.min(i64::MAX as u64) as i64)
            .fetch_all(self.pool()?)
            .await?;
        let total: i64 = sqlx::query("SELECT COUNT(*) FROM jobs").fetch_one(self.pool()?).await?.try_get(0)?;
        Ok((rows.iter().map(record).collect::<anyhow::Result<_>>()?, total as u64))
    }

    /// Jobs waiting for a worker (from the state index, however many jobs have finished).
    pub async fn queued(&self) -> anyhow::Result<u64> {
        let n: i64 = sqlx::query("SELECT COUNT(*) FROM jobs WHERE state = 'queued'").fetch_one(self.pool()?).await?.try_get(0)?;
        Ok(n as u64)
    }

    /// Jobs per state, in [`JobState::ALL`] order.
    pub async fn counts(&self) -> anyhow::Result<[u64; 4]> {
        let rows = sqlx::query("SELECT state, COUNT(*) FROM jobs GROUP BY state").fetch_all(self.pool()?).await?;
        let mut counts = [0; 4];
        for row in rows {
            let state: String = row.try_get(0)?;
            let n: i64 = row.try_get(1)?;
            if let Some(i) = JobState::ALL.iter().position(|s| s.name() == state) {
                counts[i] = n as u64;
            }
        }
        Ok(counts)
    }

    /// Encode seconds of the finished jobs, and the total size of their results (`/metrics`).
    pub async fn finished_encodes(&self) -> anyhow::Result<(Vec<f64>, u64)> {
        let rows = sqlx::query("SELECT encode_seconds, result_bytes FROM jobs WHERE state = 'done'").fetch_all(self.pool()?).await?;
        let mut seconds = Vec::with_capacity(rows.len());
        let mut bytes = 0u64;
        for row in rows {
            seconds.push(row.try_get::<Option<f64>, _>(0)?.unwrap_or(0.0));
            bytes += row.try_get::<Option<i64>, _>(1)?.unwrap_or(0) as u64;
        }
        Ok((seconds, bytes))
    }

    /// Takes the oldest queued job for `worker`, under a lease of `lease`. First settles the
    /// jobs whose worker died: each goes back to the queue, or fails once its attempts are
    /// used up. Not for one lease after the database came back from an outage: every lease
    /// ran out in it, and workers that still run their encodes renew theirs in that time.
    pub async fn take(&self, worker: &str, lease: Duration) -> anyhow::Result<Option<Taken>> {
        if !self.just_back(lease) {
            self.settle_expired().await?;
        }
        let lock = match self.dialect {
            Dialect::Sqlite => "",
            Dialect::Postgres => "FOR UPDATE SKIP LOCKED",
        };
        // A job added while this take ran may be younger than `now`: never start before it.
        let now = now_ms();
        let row = sqlx::query(AssertSqlSafe(format!(
            "UPDATE jobs SET state = 'running', attempts = attempts + 1, worker = $1, lease_until = $2,
                started_at = CASE WHEN created_at > $3 THEN created_at ELSE $3 END, stage = 'starting', percent = 0
             WHERE state = 'queued' AND id = (SELECT id FROM jobs WHERE state = 'queued' ORDER BY created_at, id LIMIT 1 {lock})
             RETURNING {COLUMNS}"
        )))
        .bind(worker)
        .bind(now + lease.as_millis() as i64)
        .bind(now)
        .fetch_optional(self.pool()?)
        .await?;
        let Some(row) = row else { return Ok(None) };
        let job = record(&row)?;
        Ok(Some(Taken { attempt: job.attempts, job }))
    }

    /// Fails or queues again the running jobs whose lease ran out (see [`Queue::take`]).
    async fn settle_expired(&self) -> anyhow::Result<()> {
        let now = now_ms();
        sqlx::query(
            "UPDATE jobs SET state = 'failed', finished_at = $1, lease_until = NULL, worker = NULL, stage = NULL, percent = NULL,
                error = 'gave up after ' || CAST(attempts AS TEXT) || ' attempts: ' || COALESCE(last_failure || '; then ', '') || 'the worker running the last attempt stopped without finishing (crashed, was killed or lost the database)'
             WHERE state = 'running' AND lease_until < $2 AND attempts >= max_attempts",
        )
        .bind(now)
        .bind(now)
        .execute(self.pool()?)
        .await?;
        sqlx::query(
            "UPDATE jobs SET state = 'queued', lease_until = NULL, worker = NULL, stage = NULL, percent = NULL,
                last_failure = 'the worker running attempt ' || CAST(attempts AS TEXT) || ' stopped without finishing (crashed, was killed or lost the database)'
             WHERE state = 'running' AND lease_until < $1",
        )
        .bind(now)
        .execute(self.pool()?)
        .await?;
        Ok(())
    }

    /// Renews the lease and records progress. False when the job is no longer this attempt's
    /// (deleted, or taken again after the lease ran out): the worker must stop.
    pub async fn renew(&self, id: &JobId, attempt: u32, lease: Duration, stage: &str, percent: f64) -> anyhow::Result<bool> {
        let done = sqlx::query("UPDATE jobs SET lease_until = $1, stage = $2, percent = $3 WHERE id = $4 AND attempts = $5 AND state = 'running'")
            .bind(now_ms() + lease.as_millis() as i64)
            .bind(stage)
            .bind(percent)
            .bind(id.as_str())
            .bind(i64::from(attempt))
            .execute(self.pool()?)
            .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Marks the attempt done with its result. False when the attempt was no longer current.
    pub async fn complete(&self, id: &JobId, attempt: u32, report: &EncodeReport, result_key: &str) -> anyhow::Result<bool> {
        let done = sqlx::query(
            "UPDATE jobs SET state = 'done', finished_at = $1, lease_until = NULL, stage = NULL, percent = NULL, report = $2, result_key = $3, result_bytes = $4, encode_seconds = $5, error = NULL
             WHERE id = $6 AND attempts = $7 AND state = 'running'",
        )
        .bind(now_ms())
        .bind(serde_json::to_string(report)?)
        .bind(result_key)
        .bind(report.bytes as i64)
        .bind(report.total_seconds)
        .bind(id.as_str())
        .bind(i64::from(attempt))
        .execute(self.pool()?)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Ends the attempt with `error`: fails the job, or (when `retry` and attempts remain)
    /// queues it again with `error` remembered. False when the attempt was no longer current.
    pub async fn fail(&self, id: &JobId, attempt: u32, error: &str, retry: bool) -> anyhow::Result<bool> {
        let again = if retry {
            sqlx::query(
                "UPDATE jobs SET state = 'queued', lease_until = NULL, worker = NULL, stage = NULL, percent = NULL, last_failure = $1
                 WHERE id = $2 AND attempts = $3 AND state = 'running' AND attempts < max_attempts",
            )
            .bind(format!("attempt {attempt}: {error}"))
            .bind(id.as_str())
            .bind(i64::from(attempt))
            .execute(self.pool()?)
            .await?
            .rows_affected()
        } else {
            0
        };
        if again == 1 {
            return Ok(true);
        }
        let message = if retry { format!("gave up after {attempt} attempts: {error}") } else { error.to_string() };
        let done = sqlx::query(
            "UPDATE jobs SET state = 'failed', finished_at = $1, lease_until = NULL, stage = NULL, percent = NULL, error = $2
             WHERE id = $3 AND attempts = $4 AND state = 'running'",
        )
        .bind(now_ms())
        .bind(message)
        .bind(id.as_str())
        .bind(i64::from(attempt))
        .execute(self.pool()?)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Puts a running attempt back on the queue uncounted: its worker is shutting down, which
    /// is no fault of the job's. False when the attempt was no longer current.
    pub async fn release(&self, id: &JobId, attempt: u32) -> anyhow::Result<bool> {
        let done = sqlx::query(
            "UPDATE jobs SET state = 'queued', attempts = attempts - 1, lease_until = NULL, worker = NULL, stage = NULL, percent = NULL
             WHERE id = $1 AND attempts = $2 AND state = 'running'",
        )
        .bind(id.as_str())
        .bind(i64::from(attempt))
        .execute(self.pool()?)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Removes the job (a running one's worker notices at its next renewal and stops).
    /// Returns what it was, so its files can be removed.
    pub async fn delete(&self, id: &JobId) -> anyhow::Result<Option<JobRecord>> {
        let row = sqlx::query(AssertSqlSafe(format!("DELETE FROM jobs WHERE id = $1 RETURNING {COLUMNS}"))).bind(id.as_str()).fetch_optional(self.pool()?).await?;
        row.map(|r| record(&r)).transpose()
    }

    /// Ends the leases of every running job at once: an embedded server that restarts is the
    /// only worker, so the jobs it was running when it stopped have no worker.
    pub async fn orphan_running(&self) -> anyhow::Result<u64> {
        let done = sqlx::query("UPDATE jobs SET lease_until = 0 WHERE state = 'running'").execute(self.pool()?).await?;
        Ok(done.rows_affected())
    }
}

/// Creates the table and its index if missing, on PostgreSQL under [`SCHEMA_LOCK`] so that
/// processes started together take turns.
async fn create_schema(pool: &AnyPool, dialect: Dialect) -> anyhow::Result<()> {
    let mut conn = pool.acquire().await.context("cannot connect to the job queue")?;
    if dialect == Dialect::Postgres {
        // `pg_advisory_lock` returns void, which the Any driver cannot decode: select a constant.
        sqlx::query("SELECT 1 FROM pg_advisory_lock($1)").bind(SCHEMA_LOCK).execute(&mut *conn).await.context("cannot lock the jobs table's creation")?;
    }
    let created = async {
        (&mut *conn).execute(SCHEMA).await.context("cannot create the jobs table")?;
        (&mut *conn).execute(INDEX).await.context("cannot create the jobs index")?;
        anyhow::Ok(())
    }
    .await;
    if dialect == Dialect::Postgres {
        // Also released when the session ends, should this fail.
        sqlx::query("SELECT 1 FROM pg_advisory_unlock($1)").bind(SCHEMA_LOCK).execute(&mut *conn).await.context("cannot unlock the jobs table's creation")?;
    }
    created
}

/// Probes the database every [`PROBE_EVERY`] for the life of the process, so that health,
/// metrics and requests know it is down without each waiting on the pool; says when it goes
/// and comes back.
async fn probe(pool: AnyPool, state: Arc<DbState>) {
    loop {
        let answered = tokio::time::timeout(PROBE_TIMEOUT, sqlx::query("SELECT 1").execute(&pool)).await;
        let up = matches!(answered, Ok(Ok(_)));
        let was_down = state.down.swap(!up, Ordering::Relaxed);
        if up && was_down {
            *state.back_at.lock().unwrap_or_else(|e| e.into_inner()) = Some(Instant::now());
            eprintln!("crb: the job database answers again");
        } else if !up && !was_down {
            eprintln!("crb: {DATABASE_DOWN}");
        }
        tokio::time::sleep(PROBE_EVERY).await;
    }
}

fn record(row: &AnyRow) -> anyhow::Result<JobRecord> {
    let id: String = row.try_get("id")?;
    let state: String = row.try_get("state")?;
    let params: String = row.try_get("params")?;
    let report: Option<String> = row.try_get("report")?;
    Ok(JobRecord {
        id: JobId::parse(&id).with_context(|| format!("the jobs table holds a malformed id {id:?}"))?,
        state: JobState::from_str(&state)?,
        params: serde_json::from_str(&params).with_context(|| format!("job {id}: unreadable parameters"))?,
        upload_bytes: row.try_get::<i64, _>("upload_bytes")? as u64,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
        attempts: row.try_get::<i64, _>("attempts")? as u32,
        max_attempts: row.try_get::<i64, _>("max_attempts")? as u32,
        stage: row.try_get("stage")?,
        percent: row.try_get("percent")?,
        report: report.map(|r| serde_json::from_str(&r)).transpose().with_context(|| format!("job {id}: unreadable report"))?,
        error: row.try_get("error")?,
        result_key: row.try_get("result_key")?,
        result_bytes: row.try_get::<Option<i64>, _>("result_bytes")?.map(|b| b as u64),
    })
}

impl FromStr for JobState {
    type Err = anyhow::Error;

    fn from_str(name: &str) -> anyhow::Result<JobState> {
        JobState::from_name(name).with_context(|| format!("the jobs table holds an unknown state {name:?}"))
    }
}

/// `url` without its password, for messages.
pub fn redact(url: &str) -> String {
    match url::Url::parse(url) {
        Ok(mut u) if u.password().is_some() => {
            let _ = u.set_password(Some("***"));
            u.to_string()
        }
        _ => url.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::SceneFormat;
    use crb_encoder::{BackendChoice, EncodeRequest};

    fn params() -> JobParams {
        JobParams { format: SceneFormat::Npy, animation: None, frame_rate: None, request: EncodeRequest { eps: Some(0.01), backend: BackendChoice::Cpu, ..EncodeRequest::default() } }
    }

    async fn queue(dir: &tempfile::TempDir) -> Queue {
        Queue::open(&format!("sqlite://{}?mode=rwc", dir.path().join("jobs.sqlite3").display())).await.unwrap()
    }

    #[tokio::test]
    async fn a_take_is_fenced_by_its_attempt() {
        let dir = tempfile::tempdir().unwrap();
        let q = queue(&dir).await;
        let id = JobId::new();
        q.insert(&id, &params(), 10, 3).await.unwrap();
        let first = q.take("a", Duration::from_millis(0)).await.unwrap().unwrap();
        assert_eq!(first.attempt, 1);
        tokio::time::sleep(Duration::from_millis(5)).await;
        // The lease ran out: the next take settles the job and takes it again.
        let second = q.take("b", Duration::from_secs(60)).await.unwrap().unwrap();
        assert_eq!((second.job.id.clone(), second.attempt), (id.clone(), 2));
        let report = EncodeReport { nodes: 1, frames: 1, uns: 1, bytes: 5, compression_factor: 1.0, total_seconds: 0.1, ..EncodeReport::default() };
        assert!(!q.renew(&id, 1, Duration::from_secs(60), "x", 1.0).await.unwrap());
        assert!(!q.complete(&id, 1, &report, "stale").await.unwrap(), "the stale attempt cannot finish the job");
        assert!(q.complete(&id, 2, &report, "results/x").await.unwrap());
        assert!(!q.complete(&id, 2, &report, "again").await.unwrap(), "a job finishes once");
        let job = q.get(&id).await.unwrap().unwrap();
        assert_eq!((job.state, job.result_key.as_deref(), job.attempts), (JobState::Done, Some("results/x"), 2));
    }

    #[tokio::test]
    async fn a_job_whose_worker_keeps_dying_fails_after_its_attempts() {
        let dir = tempfile::tempdir().unwrap();
        let q = queue(&dir).await;
        let id = JobId::new();
        q.insert(&id, &params(), 10, 2).await.unwrap();
        for attempt in 1..=2 {
            assert_eq!(q.take("w", Duration::ZERO).await.unwrap().unwrap().attempt, attempt);
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        assert!(q.take("w", Duration::ZERO).await.unwrap().is_none());
        let job = q.get(&id).await.unwrap().unwrap();
        assert_eq!(job.state, JobState::Failed);
        let error = job.error.unwrap();
        assert!(error.starts_with("gave up after 2 attempts: the worker running attempt 1 stopped"), "{error}");
    }

    #[tokio::test]
    async fn a_crash_is_retried_then_fails_with_its_reason() {
        let dir = tempfile::tempdir().unwrap();
        let q = queue(&dir).await;
        let id = JobId::new();
        q.insert(&id, &params(), 10, 2).await.unwrap();
        let t = q.take("w", Duration::from_secs(60)).await.unwrap().unwrap();
        assert!(q.fail(&id, t.attempt, "killed by signal 6", true).await.unwrap());
        assert_eq!(q.get(&id).await.unwrap().unwrap().state, JobState::Queued);
        let t = q.take("w", Duration::from_secs(60)).await.unwrap().unwrap();
        assert!(q.fail(&id, t.attempt, "killed by signal 6", true).await.unwrap());
        let job = q.get(&id).await.unwrap().unwrap();
        assert_eq!((job.state, job.error.as_deref()), (JobState::Failed, Some("gave up after 2 attempts: killed by signal 6")));
    }

    #[tokio::test]
    async fn list_pages_newest_first_and_delete_removes() {
        let dir = tempfile::tempdir().unwrap();
        let q = queue(&dir).await;
        let mut ids = Vec::new();
        for _ in 0..3 {
            let id = JobId::new();
            q.insert(&id, &params(), 1, 3).await.unwrap();
            ids.push(id);
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        let (page, total) = q.list(2, 1).await.unwrap();
        assert_eq!(total, 3);
        assert_eq!(page.iter().map(|j| j.id.clone()).collect::<Vec<_>>(), vec![ids[1].clone(), ids[0].clone()]);
        assert!(q.delete(&ids[0]).await.unwrap().is_some());
        assert!(q.delete(&ids[0]).await.unwrap().is_none());
        assert_eq!(q.counts().await.unwrap(), [2, 0, 0, 0]);
    }
}
