//! `crb serve` and `crb worker`: their options, start-up and shutdown.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context as _;
use axum::extract::DefaultBodyLimit;
use axum::http::{header, Method};
use tokio::sync::{watch, Notify};
use tower_http::cors::{Any, CorsLayer};

use crate::api::{self, App, Limits};
use crate::http::{self, ConnectionLimits};
use crate::queue::{redact, Queue};
use crate::store::Store;
use crate::viewer::Viewer;
use crate::worker::{WorkerSettings, Workers};

/// How encodes run (`crb serve` and `crb worker` alike).
#[derive(clap::Args, Clone, Debug)]
pub struct EncodeArgs {
    /// Encodes at a time in this process (each already uses every core). `crb serve --workers 0`
    /// runs none: a front for `crb worker`s.
    #[arg(long, default_value_t = 1)]
    pub workers: usize,
    /// An encode running longer than this many seconds fails.
    #[arg(long, default_value_t = 3600)]
    pub job_timeout: u64,
    /// Address-space limit of each encode process, in bytes (a scene that needs more fails
    /// with "out of memory" instead of taking the machine down).
    #[arg(long)]
    pub job_memory: Option<u64>,
    /// Largest frames × nodes of a scene.
    #[arg(long)]
    pub max_node_frames: Option<u64>,
    /// A worker renews its hold on a running job every fifth of this many seconds; a job
    /// whose worker stopped renewing for this long is taken by another worker.
    #[arg(long, default_value_t = 30)]
    pub lease_secs: u64,
}

/// Options of `crb serve`.
#[derive(clap::Args, Clone, Debug)]
pub struct ServeArgs {
    /// Address to listen on (port 0: any free port; the one chosen is printed).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Job database (embedded mode), uploads and results, and scratch space.
    #[arg(long, default_value = "crb-data")]
    pub data_dir: PathBuf,
    /// Largest upload in bytes; more is refused with 413 before the body is read.
    #[arg(long, default_value_t = 1 << 30)]
    pub max_upload: u64,
    /// Jobs waiting at most; more are refused with 503 and Retry-After.
    #[arg(long, default_value_t = 100)]
    pub max_queued: u64,
    /// Times a job is tried when its encode crashes or its worker dies, before it fails.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub max_attempts: u32,
    /// Require `Authorization: Bearer TOKEN` on every route but /v1/health, /metrics and the
    /// hosted page (or set CRB_TOKEN).
    #[arg(long, env = "CRB_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Shared job queue (`postgres://user:password@host/db`) instead of the embedded SQLite
    /// one; needs --store.
    #[arg(long)]
    pub queue: Option<String>,
    /// Blob store every machine shares: a directory, or s3://bucket/prefix (credentials,
    /// region and endpoint from AWS_*). Default: DATA_DIR/blobs.
    #[arg(long)]
    pub store: Option<String>,
    /// Serve the hosted page from this web-viewer/ folder instead of the built-in copy.
    #[arg(long)]
    pub viewer_dir: Option<PathBuf>,
    /// Connections open at once; more wait until one closes. Lowered, with a warning, to what
    /// the open-file limit leaves.
    #[arg(long, default_value_t = 4096, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_connections: u32,
    /// A connection that has not sent a whole request head this many seconds after it
    /// opened, or after its last answer, is closed.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub header_timeout: u64,
    #[command(flatten)]
    pub encode: EncodeArgs,
}

/// Options of `crb worker`.
#[derive(clap::Args, Clone, Debug)]
pub struct WorkerArgs {
    /// The shared job queue: postgres://user:password@host/db.
    #[arg(long)]
    pub queue: String,
    /// The blob store the fronts use: a shared directory, or s3://bucket/prefix.
    #[arg(long)]
    pub store: String,
    #[command(flatten)]
    pub encode: EncodeArgs,
}

/// Runs `crb serve` until SIGINT or SIGTERM.
pub async fn serve(args: ServeArgs) -> anyhow::Result<()> {
    let data = &args.data_dir;
    let spool = data.join("spool");
    std::fs::create_dir_all(&spool).with_context(|| format!("--data-dir {}: cannot create it", data.display()))?;
    let embedded = args.queue.is_none();
    let queue_url = match &args.queue {
        Some(url) => url.clone(),
        None => format!("sqlite://{}?mode=rwc", data.join("jobs.sqlite3").display()),
    };
    let store_spec = match (&args.store, embedded) {
        (Some(s), _) => s.clone(),
        (None, true) => data.join("blobs").display().to_string(),
        (None, false) => anyhow::bail!("with --queue, give --store: a directory or s3:// bucket that every machine shares"),
    };
    let store = Store::open(&store_spec)?;
    let queue = Queue::open(&queue_url).await?;
    if embedded {
        // This process is the only user of its store and spool: what a killed predecessor
        // left half-written goes, and what was running when it stopped has no worker.
        store.remove_partials(Duration::ZERO).with_context(|| format!("cannot clean {store_spec}"))?;
        for entry in std::fs::read_dir(&spool)?.flatten() {
            let _ = std::fs::remove_dir_all(entry.path()).or_else(|_| std::fs::remove_file(entry.path()));
        }
        let orphans = queue.orphan_running().await?;
        if orphans > 0 {
            eprintln!("crb serve: {orphans} job(s) were running when the server stopped; they run again");
        }
    }
    let connections = ConnectionLimits { max_connections: connection_limit(args.max_connections), header_timeout: Duration::from_secs(args.header_timeout) };
    let listener = tokio::net::TcpListener::bind(args.addr).await.with_context(|| format!("cannot listen on {}", args.addr))?;
    let wake = Arc::new(Notify::new());
    let app = Arc::new(App {
        queue: queue.clone(),
        store: store.clone(),
        limits: Limits {
            max_upload: args.max_upload,
            max_node_frames: args.encode.max_node_frames,
            max_queued: args.max_queued,
            max_attempts: args.max_attempts,
            token: args.token.clone().filter(|t| !t.is_empty()),
            spool: spool.clone(),
        },
        wake: Arc::clone(&wake),
        bytes_in: AtomicU64::new(0),
        bytes_served: AtomicU64::new(0),
        job_figures: Mutex::new(None),
    });
    let viewer = match &args.viewer_dir {
        Some(dir) => Viewer::Dir(dir.clone()),
        None => Viewer::Embedded,
    };
    let (api, _) = api::router(app);
    let router = api
        .fallback(move |uri: axum::http::Uri| {
            let viewer = viewer.clone();
            async move { viewer.serve(&uri).await }
        })
        .layer(axum::middleware::from_fn(api::json_errors))
        .layer(DefaultBodyLimit::disable())
        .layer(cors());
    let (stop_tx, stop) = watch::channel(false);
    let workers = Arc::new(Workers { queue, store, settings: worker_settings(&args.encode, spool)?, wake });
    let running = tokio::spawn(Arc::clone(&workers).run(stop.clone()));
    if !embedded {
        tokio::spawn(workers.store.clone().sweep_partials(sweep_every(&args.encode), sweep_idle(&args.encode)));
    }
    eprintln!("crb serve: listening on http://{}", listener.local_addr()?);
    tokio::spawn(stop_on_signal(stop_tx));
    let mut draining = stop.clone();
    let shutdown = async move {
        let _ = draining.wait_for(|s| *s).await;
    };
    let server = http::serve(listener, router, connections, shutdown);
    let mut stopped = stop.clone();
    tokio::select! {
        () = server => {}
        // Event streams stay open for as long as their jobs run: give them a moment, no more.
        _ = async { let _ = stopped.wait_for(|s| *s).await; tokio::time::sleep(Duration::from_secs(5)).await } => {}
    }
    let _ = running.await;
    Ok(())
}

/// Runs `crb worker` until SIGINT or SIGTERM.
pub async fn work(args: WorkerArgs) -> anyhow::Result<()> {
    if args.encode.workers == 0 {
        anyhow::bail!("--workers 0: a worker process needs at least one worker");
    }
    let store = Store::open(&args.store)?;
    let queue = Queue::open(&args.queue).await?;
    let spool = tempfile::Builder::new().prefix("crb-worker-").tempdir().context("cannot make a scratch directory")?;
    let settings = worker_settings(&args.encode, spool.path().to_path_buf())?;
    let workers = Arc::new(Workers { queue, store, settings, wake: Arc::new(Notify::new()) });
    let (stop_tx, stop) = watch::channel(false);
    eprintln!("crb worker: started ({} workers) on {}", args.encode.workers, redact(&args.queue));
    tokio::spawn(stop_on_signal(stop_tx));
    tokio::spawn(workers.store.clone().sweep_partials(sweep_every(&args.encode), sweep_idle(&args.encode)));
    workers.run(stop).await;
    Ok(())
}

/// How often a shared store is swept of the temporaries that stopped fronts and workers left:
/// once a lease, when a dead worker's job is taken again anyway.
fn sweep_every(args: &EncodeArgs) -> Duration {
    Duration::from_secs(args.lease_secs)
}

/// How long a temporary in a shared store must have gone unwritten to be swept: twice the
/// longest a live upload pauses or a lease lasts (another process's lease may be longer than
/// this one's; its encode's temporary is safe to remove anyway, see `Store::remove_partials`).
fn sweep_idle(args: &EncodeArgs) -> Duration {
    2 * api::UPLOAD_IDLE.max(Duration::from_secs(args.lease_secs))
}

/// File descriptors kept for other uses than connections: the database pool, blobs being
/// read or written, the pipes of encode processes.
const RESERVED_FILES: u64 = 256;

/// `wanted` connections, or fewer if the open-file limit (raised as far as it goes) leaves
/// fewer: running out of descriptors fails every accept and every file the server opens.
fn connection_limit(wanted: u32) -> usize {
    let needed = u64::from(wanted) + RESERVED_FILES;
    match rlimit::increase_nofile_limit(needed) {
        Ok(limit) if limit < needed => {
            let allowed = limit.saturating_sub(RESERVED_FILES).max(1);
            eprintln!("crb serve: --max-connections {wanted} lowered to {allowed}: the open-file limit is {limit}");
            allowed as usize
        }
        _ => wanted as usize,
    }
}

fn worker_settings(args: &EncodeArgs, spool: PathBuf) -> anyhow::Result<WorkerSettings> {
    if args.lease_secs == 0 || args.job_timeout == 0 {
        anyhow::bail!("--lease-secs and --job-timeout must be at least 1");
    }
    Ok(WorkerSettings {
        workers: args.workers,
        job_timeout: Duration::from_secs(args.job_timeout),
        lease: Duration::from_secs(args.lease_secs),
        job_memory: args.job_memory,
        max_node_frames: args.max_node_frames,
        spool,
        exe: std::env::current_exe().context("cannot find the crb executable")?,
        name: format!("{}:{}", hostname(), std::process::id()),
    })
}

/// Any page may play a result and call the API (a token, when set, still guards it).
fn cors() -> CorsLayer {
    CorsLayer::new()
        .allow_origin(Any)
        .allow_methods([Method::GET, Method::HEAD, Method::POST, Method::DELETE, Method::OPTIONS])
        .allow_headers([header::AUTHORIZATION, header::CONTENT_TYPE, header::RANGE, header::IF_NONE_MATCH, header::IF_RANGE])
        .expose_headers([header::CONTENT_LENGTH, header::CONTENT_RANGE, header::ACCEPT_RANGES, header::ETAG, header::LOCATION, header::RETRY_AFTER])
        .max_age(Duration::from_secs(86400))
}

async fn stop_on_signal(stop: watch::Sender<bool>) {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).expect("SIGTERM can be handled");
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
    let _ = stop.send(true);
}

fn hostname() -> String {
    std::fs::read_to_string(Path::new("/proc/sys/kernel/hostname")).map(|h| h.trim().to_string()).unwrap_or_else(|_| "localhost".into())
}
