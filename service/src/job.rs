//! The service's shared types: what a job asks for, where it stands, and how the API shows it.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crb_encoder::input::{AnimationChoice, InputOptions};
use crb_encoder::{BackendChoice, EncodeReport, EncodeRequest};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A job's id: 32 lowercase hex digits made by the server (a v4 UUID), so no request ever
/// names a path.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct JobId(String);

impl JobId {
    /// A fresh random id.
    pub fn new() -> JobId {
        JobId(uuid::Uuid::new_v4().simple().to_string())
    }

    /// The id in `text`, if it has the server's form.
    pub fn parse(text: &str) -> Option<JobId> {
        let ok = text.len() == 32 && text.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
        ok.then(|| JobId(text.to_string()))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl Default for JobId {
    fn default() -> JobId {
        JobId::new()
    }
}

impl std::fmt::Display for JobId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Where a job is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// A worker is encoding it.
    Running,
    /// Encoded; the result can be downloaded.
    Done,
    /// Gave up; `error` says why.
    Failed,
}

impl JobState {
    /// Every state, in the order the metrics list them.
    pub const ALL: [JobState; 4] = [JobState::Queued, JobState::Running, JobState::Done, JobState::Failed];

    /// The name stored in the database and shown by the API.
    pub fn name(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Done => "done",
            JobState::Failed => "failed",
        }
    }

    /// The state named `name`.
    pub fn from_name(name: &str) -> Option<JobState> {
        JobState::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Done or failed: nothing more will happen to the job.
    pub fn is_terminal(self) -> bool {
        matches!(self, JobState::Done | JobState::Failed)
    }
}

/// How the uploaded scene is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SceneFormat {
    /// NumPy `.npy`, `[frames, nodes, 3]` float32 or float64.
    Npy,
    /// Point Cache 2 (`.pc2`).
    Pc2,
    /// A zip of per-frame `.ply` or `.obj` files, in name order.
    Zip,
    /// Binary glTF 2.0 (`.glb`), self-contained: its meshes, skins, morph targets and node
    /// animation, sampled at `frame_rate`; Draco, meshopt and quantized meshes included.
    Glb,
}

impl SceneFormat {
    /// The file extension the encoder's reader expects.
    pub fn extension(self) -> &'static str {
        match self {
            SceneFormat::Npy => "npy",
            SceneFormat::Pc2 => "pc2",
            SceneFormat::Zip => "zip",
            SceneFormat::Glb => "glb",
        }
    }
}

/// What a job asks of the encoder: the query of `POST /v1/jobs`, parsed. Stored as the query's
/// names and values, so records of older versions (without the newer options) still read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobParams {
    /// How the scene is stored.
    pub format: SceneFormat,
    /// For a `.glb`: the animation that plays (name, index from 0, or `all`); the first when
    /// `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub animation: Option<String>,
    /// Frames a second: a `.glb`'s sampling rate, and the rate every result plays at; 30
    /// when `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_rate: Option<f32>,
    /// The encode options, checked as the encoder checks them (`eps_rel` resolves only once the
    /// scene is read).
    #[serde(flatten)]
    pub request: EncodeRequest,
}

impl JobParams {
    /// How the upload is read: as the job asks, and self-contained (an upload sits beside
    /// other people's; a glTF buffer naming a file beside it is refused).
    pub fn input_options(&self) -> InputOptions {
        InputOptions {
            frame_rate: self.frame_rate,
            animation: self.animation.as_deref().map_or(AnimationChoice::First, |a| {
                let Ok(choice) = a.parse();
                choice
            }),
            self_contained: true,
            ..InputOptions::default()
        }
    }
}

/// A job as the database holds it.
#[derive(Clone, Debug)]
pub struct JobRecord {
    /// Its id.
    pub id: JobId,
    /// Where it is.
    pub state: JobState,
    /// What it asks.
    pub params: JobParams,
    /// Size of the upload.
    pub upload_bytes: u64,
    /// Milliseconds since the Unix epoch.
    pub created_at: i64,
    /// When the current or last attempt started.
    pub started_at: Option<i64>,
    /// When it became done or failed.
    pub finished_at: Option<i64>,
    /// Times a worker has taken it.
    pub attempts: u32,
    /// Takes allowed before it fails.
    pub max_attempts: u32,
    /// The running stage.
    pub stage: Option<String>,
    /// Percent of the whole encode done.
    pub percent: Option<f64>,
    /// The encoder's report, once done.
    pub report: Option<EncodeReport>,
    /// Why it failed.
    pub error: Option<String>,
    /// Store key of the result, once done.
    pub result_key: Option<String>,
    /// Size of the result, once done.
    pub result_bytes: Option<u64>,
}

/// A job as the API shows it (`GET /v1/jobs/{id}`, the events, the list).
#[derive(Clone, Debug, PartialEq, Serialize, ToSchema)]
pub struct JobView {
    /// 32 hex digits.
    pub id: String,
    /// queued, running, done or failed.
    pub state: JobState,
    /// How the scene was uploaded.
    pub format: SceneFormat,
    /// Absolute error bound, when given.
    pub eps: Option<f64>,
    /// Relative error bound, when given.
    pub eps_rel: Option<f64>,
    /// Encoder profile: default or paper.
    pub profile: String,
    /// Frames per block, when given.
    pub block_frames: Option<u32>,
    /// Frames of the first block, when given.
    pub first_block_frames: Option<u32>,
    /// Requested hardware: cpu, gpu or auto.
    #[schema(value_type = String)]
    pub backend: BackendChoice,
    /// The `.glb` animation asked for, when given.
    pub animation: Option<String>,
    /// Frames a second asked for, when given (30 otherwise).
    pub frame_rate: Option<f32>,
    /// While running: starting, reading, the encoder's stages (srb_construction … verification), writing.
    pub stage: Option<String>,
    /// While running: percent of the whole encode done.
    pub percent: Option<f64>,
    /// Times a worker has taken the job.
    pub attempts: u32,
    /// Takes allowed before the job fails.
    pub max_attempts: u32,
    /// RFC 3339.
    pub created_at: String,
    /// RFC 3339, when a worker took it last.
    pub started_at: Option<String>,
    /// RFC 3339, when it became done or failed.
    pub finished_at: Option<String>,
    /// Bytes uploaded.
    pub upload_bytes: u64,
    /// The encoder's report, when done: what `crb encode --json` prints (nodes, frames, rbs,
    /// crbs, uns, bytes, compression_factor, eps, max_error, mean_error, rms_error, seconds, …).
    #[schema(value_type = Option<Object>)]
    pub report: Option<EncodeReport>,
    /// Why it failed: the encoder's or the worker's one-line message.
    pub error: Option<String>,
    /// Where to download the `.crb`, when done.
    pub result_url: Option<String>,
}

impl From<&JobRecord> for JobView {
    fn from(r: &JobRecord) -> JobView {
        let running = r.state == JobState::Running;
        let asked = &r.params.request;
        JobView {
            id: r.id.to_string(),
            state: r.state,
            format: r.params.format,
            eps: asked.eps,
            eps_rel: asked.eps_rel,
            profile: asked.profile.name().to_string(),
            block_frames: asked.block_frames,
            first_block_frames: asked.first_block_frames,
            backend: asked.backend,
            animation: r.params.animation.clone(),
            frame_rate: r.params.frame_rate,
            stage: if running { r.stage.clone() } else { None },
            percent: if running { Some(r.percent.unwrap_or(0.0)) } else { None },
            attempts: r.attempts,
            max_attempts: r.max_attempts,
            created_at: rfc3339(r.created_at),
            started_at: r.started_at.map(rfc3339),
            finished_at: r.finished_at.map(rfc3339),
            upload_bytes: r.upload_bytes,
            report: r.report.clone(),
            error: r.error.clone(),
            result_url: (r.state == JobState::Done).then(|| format!("/v1/jobs/{}/result", r.id)),
        }
    }
}

/// Milliseconds since the Unix epoch, now.
pub fn now_ms() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as i64)
}

fn rfc3339(ms: i64) -> String {
    let t = UNIX_EPOCH + Duration::from_millis(ms.max(0) as u64);
    humantime::format_rfc3339_millis(t).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_only_what_the_server_makes() {
        let id = JobId::new();
        assert_eq!(JobId::parse(id.as_str()), Some(id));
        for bad in ["", "../../etc/passwd", "0123456789abcdef0123456789ABCDEF", "0123456789abcdef0123456789abcde", "0123456789abcdef0123456789abcdef0"] {
            assert_eq!(JobId::parse(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn states_round_trip_through_their_names() {
        for s in JobState::ALL {
            assert_eq!(JobState::from_name(s.name()), Some(s));
        }
        assert_eq!(JobState::from_name("cancelled"), None);
    }
}
