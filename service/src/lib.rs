//! The crb encoder service: `crb serve` (HTTP API, hosted viewer, and by default the workers
//! too, on an embedded SQLite queue) and `crb worker` (workers on a shared PostgreSQL queue).
//!
//! Data flows one way: a request's body is streamed to the [`store`], the job is added to the
//! [`queue`], a [`worker`] takes it and runs [`encode_process`] in a child process, whose
//! result goes to the store and whose report goes to the queue, where the [`api`] reads it.
//! The encoder library knows nothing of HTTP; this crate calls it.

pub mod api;
pub mod encode_process;
pub mod http;
pub mod job;
pub mod metrics;
pub mod queue;
pub mod range;
pub mod server;
pub mod store;
pub mod upload_check;
pub mod viewer;
pub mod worker;

pub use server::{serve, work, ServeArgs, WorkerArgs};
