//! The HTTP API under `/v1` (and `/metrics`), with its OpenAPI document generated from the
//! handlers' annotations.

use std::collections::BTreeMap;
use std::path::{Path as FsPath, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::body::Body;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::Json;
use futures_util::stream::{self, Stream, StreamExt};
use serde::{Deserialize, Serialize};
use tokio::io::AsyncWriteExt;
use tokio::sync::Notify;
use utoipa::{IntoParams, OpenApi, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use crb_encoder::request::ValueKind;
use crb_encoder::{EncodeRequest, RequestError};

use crate::job::{JobId, JobParams, JobState, JobView, SceneFormat};
use crate::metrics;
use crate::queue::{Queue, DATABASE_DOWN};
use crate::range::{self, Ranged};
use crate::store::{upload_key, Store};
use crate::upload_check;

/// What the handlers share.
pub struct App {
    /// The job queue.
    pub queue: Queue,
    /// Uploads and results.
    pub store: Store,
    /// Limits and options.
    pub limits: Limits,
    /// Wakes this process's workers when a job is added.
    pub wake: Arc<Notify>,
    /// Bytes received in uploads by this process.
    pub bytes_in: AtomicU64,
    /// Result bytes sent by this process.
    pub bytes_served: AtomicU64,
    /// The job figures `/metrics` last read from the database, shown while it is down.
    pub job_figures: Mutex<Option<metrics::JobFigures>>,
}

/// The limits `crb serve` enforces.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Largest upload, bytes.
    pub max_upload: u64,
    /// Largest frames × nodes of a scene.
    pub max_node_frames: Option<u64>,
    /// Queued jobs at most; more answers 503.
    pub max_queued: u64,
    /// Takes of a job before it fails.
    pub max_attempts: u32,
    /// The bearer token every route but health and metrics needs, when set.
    pub token: Option<String>,
    /// Local scratch space for uploads on their way to an object store.
    pub spool: PathBuf,
}

/// An error answer: `{"error": "..."}` with its status.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    message: String,
    retry_after: Option<u64>,
}

/// The body of every error answer.
#[derive(Serialize, ToSchema)]
pub struct ErrorBody {
    /// What went wrong, in one line.
    pub error: String,
}

impl ApiError {
    fn new(status: StatusCode, message: impl Into<String>) -> ApiError {
        ApiError { status, message: message.into(), retry_after: None }
    }

    fn not_found(id: &str) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, format!("no job {:?}", shorten(id, SHOWN_ID_CHARS)))
    }

    fn unavailable(e: anyhow::Error) -> ApiError {
        // The probe already said that the database is down, once.
        if e.to_string() != DATABASE_DOWN {
            eprintln!("crb serve: {e:#}");
        }
        ApiError { status: StatusCode::SERVICE_UNAVAILABLE, message: format!("the job store is unavailable: {e:#}"), retry_after: Some(5) }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut response = (self.status, Json(ErrorBody { error: self.message })).into_response();
        if let Some(secs) = self.retry_after {
            response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(secs));
        }
        if self.status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        response
    }
}

type ApiResult<T> = Result<T, ApiError>;

/// Characters of a job id from a request that a message repeats: a real id has 32.
const SHOWN_ID_CHARS: usize = 64;
/// Longest animation name a job may ask for (it is echoed in the job's error when missing).
const MAX_ANIMATION_CHARS: usize = 256;
/// Characters of an error text from outside the API's handlers (a rejection, the hosted page)
/// that [`json_errors`] keeps.
const SHOWN_ERROR_CHARS: usize = 300;
/// Bytes of such an error body read to make its message.
const ERROR_BODY_BYTES: usize = 4096;

/// `text`, cut to `max` characters and marked with "…" where it was cut.
fn shorten(text: &str, max: usize) -> std::borrow::Cow<'_, str> {
    match text.char_indices().nth(max) {
        Some((end, _)) => format!("{}…", &text[..end]).into(),
        None => text.into(),
    }
}

/// Makes every error answer `{"error": "..."}`: those that did not come from [`ApiError`]
/// (axum's rejections of a path or method, the hosted page's 404) keep their status and
/// headers, and their text becomes the message.
pub async fn json_errors(request: Request, next: Next) -> Response {
    let response = next.run(request).await;
    let status = response.status();
    let is_json = response.headers().get(header::CONTENT_TYPE).is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return response;
    }
    let (mut parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, ERROR_BODY_BYTES).await.unwrap_or_default();
    let text = String::from_utf8_lossy(&text);
    let message = match text.trim() {
        "" => status.canonical_reason().unwrap_or("error").to_ascii_lowercase(),
        t => shorten(t, SHOWN_ERROR_CHARS).into_owned(),
    };
    parts.headers.remove(header::CONTENT_LENGTH);
    parts.headers.insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
    let body = serde_json::to_vec(&ErrorBody { error: message }).expect("strings serialise");
    Response::from_parts(parts, Body::from(body))
}

#[derive(OpenApi)]
#[openapi(
    info(title = "crb encoder service", description = "Encodes time-varying 3D scenes (node trajectories) into .crb files with a hard bound on the position error, as queued jobs."),
    components(schemas(ErrorBody, JobView, JobState)),
    modifiers(&BearerAuth),
    tags((name = "jobs", description = "Encode jobs"), (name = "service", description = "Health and metrics"))
)]
struct ApiDoc;

/// Declares the bearer token (`crb serve --token`).
struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityRequirement, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme("bearer", SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)));
        // Either: without --token nothing is needed.
        openapi.security = Some(vec![SecurityRequirement::default(), SecurityRequirement::new("bearer", Vec::<String>::new())]);
    }
}

/// The API's routes and their OpenAPI document.
pub fn router(app: Arc<App>) -> (axum::Router, utoipa::openapi::OpenApi) {
    let (router, mut openapi) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(create_job, list_jobs))
        .routes(routes!(get_job, delete_job))
        .routes(routes!(job_events))
        .routes(routes!(job_result))
        .routes(routes!(health))
        .routes(routes!(metrics_text))
        .split_for_parts();
    document_options(&mut openapi);
    let document = serde_json::to_string_pretty(&openapi).expect("the OpenAPI document serialises");
    let router = router
        .route("/v1/openapi.json", axum::routing::get(move || async move { ([(header::CONTENT_TYPE, "application/json")], document) }))
        .layer(axum::middleware::from_fn_with_state(Arc::clone(&app), require_token))
        .layer(axum::middleware::from_fn(close_after_refused_body))
        .with_state(app);
    (router, openapi)
}

/// An error answered to a request with a body may leave that body unread (a 413 must), and
/// then the connection cannot carry another request: say so, so the client opens a new one
/// instead of sending its next request into a connection the server is closing.
async fn close_after_refused_body(request: Request, next: Next) -> Response {
    let headers = request.headers();
    let has_body = headers.contains_key(header::TRANSFER_ENCODING)
        || headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).is_some_and(|v| v.trim() != "0");
    let mut response = next.run(request).await;
    if has_body && (response.status().is_client_error() || response.status().is_server_error()) {
        response.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
    }
    response
}

/// With `--token`, every route but health, metrics and the hosted page needs it.
async fn require_token(State(app): State<Arc<App>>, request: Request, next: Next) -> Response {
    let Some(token) = &app.limits.token else { return next.run(request).await };
    let path = request.uri().path();
    let open = path == "/v1/health" || path == "/metrics" || !(path.starts_with("/v1/") || path == "/v1");
    if open {
        return next.run(request).await;
    }
    let given = request.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()).and_then(bearer_token);
    match given {
        Some(g) if constant_time_eq(g.as_bytes(), token.as_bytes()) => next.run(request).await,
        Some(_) => ApiError::new(StatusCode::UNAUTHORIZED, "wrong bearer token").into_response(),
        None => ApiError::new(StatusCode::UNAUTHORIZED, "this server needs `Authorization: Bearer <token>`").into_response(),
    }
}

/// The token of an `Authorization: Bearer TOKEN` value; the scheme's name is
/// case-insensitive (RFC 9110 §11.1).
fn bearer_token(value: &str) -> Option<&str> {
    let (scheme, token) = value.split_once(' ')?;
    let token = token.trim_start_matches(' ');
    (scheme.eq_ignore_ascii_case("bearer") && !token.is_empty()).then_some(token)
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The query of `POST /v1/jobs`: the scene's format, and the encode options by name, as
/// [`EncodeRequest::OPTIONS`] lists them (and [`document_options`] in the OpenAPI document).
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct CreateQuery {
    /// How the body is stored.
    format: SceneFormat,
    /// For `format=glb`: the animation that plays, by name or index (from 0), or `all` (every
    /// clip at once); the file's first by default.
    animation: Option<String>,
    /// Frames a second: the rate a `.glb` is sampled at, and every result's playback rate
    /// (default 30).
    frame_rate: Option<String>,
    /// Every other key, sorted by name, so that of several bad ones the same is answered.
    #[serde(flatten)]
    #[param(ignore)]
    options: BTreeMap<String, String>,
}

impl CreateQuery {
    fn params(self) -> ApiResult<JobParams> {
        let bad = |e: RequestError| ApiError::new(StatusCode::BAD_REQUEST, e.to_string());
        let request = EncodeRequest::from_pairs(self.options).map_err(bad)?;
        // Refused now rather than after the upload; `eps_rel` is checked again with the scene.
        request.validate().map_err(bad)?;
        let refuse = |m: String| ApiError::new(StatusCode::BAD_REQUEST, m);
        if self.animation.is_some() && self.format != SceneFormat::Glb {
            return Err(refuse(format!("animation: a .{} upload has one motion; only format=glb has animations to choose from", self.format.extension())));
        }
        if let Some(a) = self.animation.as_deref().filter(|a| a.chars().count() > MAX_ANIMATION_CHARS) {
            return Err(refuse(format!("animation: a name of {} characters; at most {MAX_ANIMATION_CHARS}", a.chars().count())));
        }
        let frame_rate = match self.frame_rate {
            None => None,
            Some(v) => match v.trim().parse::<f32>() {
                Ok(r) => Some(crb_encoder::input::check_frame_rate(r).map_err(|why| refuse(format!("frame_rate {why}")))?),
                Err(_) => return Err(refuse(format!("frame_rate must be a number, not {:?}", shorten(&v, SHOWN_ID_CHARS)))),
            },
        };
        Ok(JobParams { format: self.format, animation: self.animation, frame_rate, request })
    }
}

/// Adds the encode options to the parameters of `POST /v1/jobs` in `openapi`, from
/// [`EncodeRequest::OPTIONS`] (their values are text in a query string, typed by their kind).
fn document_options(openapi: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::path::{ParameterBuilder, ParameterIn};
    use utoipa::openapi::schema::{ObjectBuilder, Type};
    use utoipa::openapi::Required;
    let Some(post) = openapi.paths.paths.get_mut("/v1/jobs").and_then(|p| p.post.as_mut()) else { return };
    let parameters = post.parameters.get_or_insert_with(Vec::new);
    for option in EncodeRequest::OPTIONS {
        let default = option.default_value();
        let schema = match option.kind {
            ValueKind::Number => ObjectBuilder::new().schema_type(Type::Number),
            ValueKind::Count => {
                let default = default.and_then(|d| d.parse::<u64>().ok()).map(serde_json::Value::from);
                ObjectBuilder::new().schema_type(Type::Integer).minimum(Some(1)).default(default)
            }
            ValueKind::Choice => ObjectBuilder::new().schema_type(Type::String).enum_values(Some(option.choices())).default(default.map(serde_json::Value::from)),
            _ => ObjectBuilder::new().schema_type(Type::String).default(default.map(serde_json::Value::from)),
        };
        parameters.push(
            ParameterBuilder::new()
                .name(option.name)
                .parameter_in(ParameterIn::Query)
                .required(Required::False)
                .description(Some(option.help))
                .schema(Some(schema.build()))
                .build()
                .into(),
        );
    }
}

/// Submit a scene to encode.
///
/// The body is the scene: a `.npy` `[frames, nodes, 3]` float32/float64, a `.pc2` point cache,
/// a zip of per-frame `.ply`/`.obj` files (taken in natural name order), or a self-contained
/// `.glb` (skins, morph targets and node animation sampled at `frame_rate`; `animation` picks
/// the clip; Draco, meshopt and quantized meshes read). It is streamed to storage,
/// never held in memory; the job is on disk before the answer.
#[utoipa::path(post, path = "/v1/jobs", tag = "jobs", params(CreateQuery),
    request_body(content = Vec<u8>, content_type = "application/octet-stream", description = "The scene file"),
    responses(
        (status = 202, description = "Queued", body = JobView, headers(("Location" = String, description = "The job's URL"))),
        (status = 400, description = "Bad query, or the body was cut off", body = ErrorBody),
        (status = 401, description = "Missing or wrong token", body = ErrorBody),
        (status = 408, description = "The body stalled for a minute", body = ErrorBody),
        (status = 413, description = "Larger than --max-upload", body = ErrorBody),
        (status = 422, description = "Not a scene of the format, or over --max-node-frames", body = ErrorBody),
        (status = 503, description = "Queue full (see Retry-After) or store unavailable", body = ErrorBody),
    ))]
async fn create_job(State(app): State<Arc<App>>, query: Result<Query<CreateQuery>, QueryRejection>, headers: HeaderMap, body: Body) -> ApiResult<Response> {
    let Query(query) = query.map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e.body_text()))?;
    let params = query.params()?;
    let limits = &app.limits;
    let declared = headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok());
    if let Some(n) = declared.filter(|&n| n > limits.max_upload) {
        return Err(too_large(n, limits.max_upload));
    }
    let queued = app.queue.queued().await.map_err(ApiError::unavailable)?;
    if queued >= limits.max_queued {
        return Err(ApiError { status: StatusCode::SERVICE_UNAVAILABLE, message: format!("the queue is full ({queued} jobs waiting); try again later"), retry_after: Some(30) });
    }
    let id = JobId::new();
    let key = upload_key(&id);
    let suffix = format!(".{}", params.format.extension());
    let staged = app.store.staging(&key, &limits.spool, &suffix).map_err(|e| ApiError::unavailable(e.into()))?;
    let size = receive(body, &staged, limits.max_upload).await?;
    app.bytes_in.fetch_add(size, Ordering::Relaxed);
    let path = staged.to_path_buf();
    let (checked_params, max) = (params.clone(), limits.max_node_frames);
    let checked = tokio::task::spawn_blocking(move || upload_check::check(&path, &checked_params, size, max)).await.map_err(|e| ApiError::unavailable(e.into()))?;
    checked.map_err(|e| match e {
        upload_check::Rejection::Scene(m) => ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, m),
        upload_check::Rejection::Io(e) => ApiError::unavailable(e.into()),
    })?;
    app.store.commit(staged, &key).await.map_err(ApiError::unavailable)?;
    let job = match app.queue.insert(&id, &params, size, limits.max_attempts).await {
        Ok(job) => job,
        Err(e) => {
            let _ = app.store.delete(&key).await;
            return Err(ApiError::unavailable(e));
        }
    };
    app.wake.notify_one();
    let location = HeaderValue::from_str(&format!("/v1/jobs/{id}")).expect("ids are ASCII");
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, location)], Json(JobView::from(&job))).into_response())
}

fn too_large(size: u64, max: u64) -> ApiError {
    ApiError::new(StatusCode::PAYLOAD_TOO_LARGE, format!("the upload is {size} bytes or more; this server takes at most {max} (--max-upload)"))
}

/// Longest pause in an upload's body.
pub const UPLOAD_IDLE: Duration = Duration::from_secs(60);

/// Streams the request body into `path`, synced; at most `max` bytes.
async fn receive(body: Body, path: &FsPath, max: u64) -> ApiResult<u64> {
    let io = |e: std::io::Error| ApiError::unavailable(anyhow::Error::from(e).context("cannot store the upload"));
    let mut file = tokio::fs::File::create(path).await.map_err(io)?;
    let mut stream = body.into_data_stream();
    let mut size = 0u64;
    loop {
        // A client that stops sending holds a connection and a temporary file: not for ever.
        let next = tokio::time::timeout(UPLOAD_IDLE, stream.next()).await;
        let chunk = match next {
            Err(_) => return Err(ApiError::new(StatusCode::REQUEST_TIMEOUT, format!("the upload stalled: nothing arrived for {} s", UPLOAD_IDLE.as_secs()))),
            Ok(None) => break,
            Ok(Some(chunk)) => chunk,
        };
        let chunk = chunk.map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, format!("the upload was cut off: {e}")))?;
        size += chunk.len() as u64;
        if size > max {
            return Err(too_large(size, max));
        }
        file.write_all(&chunk).await.map_err(io)?;
    }
    file.sync_all().await.map_err(io)?;
    Ok(size)
}

fn parse_id(id: &str) -> ApiResult<JobId> {
    JobId::parse(id).ok_or_else(|| ApiError::not_found(id))
}

async fn find(app: &App, id: &str) -> ApiResult<crate::job::JobRecord> {
    let job_id = parse_id(id)?;
    app.queue.get(&job_id).await.map_err(ApiError::unavailable)?.ok_or_else(|| ApiError::not_found(id))
}

/// A job: its state, progress while running, report when done, error when failed.
#[utoipa::path(get, path = "/v1/jobs/{id}", tag = "jobs",
    params(("id" = String, Path, description = "The job's id (32 hex digits)")),
    responses(
        (status = 200, description = "The job", body = JobView),
        (status = 401, description = "Missing or wrong token", body = ErrorBody),
        (status = 404, description = "No such job", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    ))]
async fn get_job(State(app): State<Arc<App>>, Path(id): Path<String>) -> ApiResult<Json<JobView>> {
    Ok(Json(JobView::from(&find(&app, &id).await?)))
}

/// Cancels a queued or running job and removes its files.
#[utoipa::path(delete, path = "/v1/jobs/{id}", tag = "jobs",
    params(("id" = String, Path, description = "The job's id (32 hex digits)")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 401, description = "Missing or wrong token", body = ErrorBody),
        (status = 404, description = "No such job", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    ))]
async fn delete_job(State(app): State<Arc<App>>, Path(id): Path<String>) -> ApiResult<StatusCode> {
    let job_id = parse_id(&id)?;
    let job = app.queue.delete(&job_id).await.map_err(ApiError::unavailable)?.ok_or_else(|| ApiError::not_found(&id))?;
    // The row is gone first: a running worker finds its lease gone at its next renewal, kills
    // its encode, and removes any result it stores after this.
    let keys = std::iter::once(upload_key(&job.id)).chain(job.result_key);
    for key in keys {
        app.store.delete(&key).await.map_err(ApiError::unavailable)?;
    }
    Ok(StatusCode::NO_CONTENT)
}

/// The query of `GET /v1/jobs`.
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// Jobs per page, 1 to 1000 (default 50).
    #[param(minimum = 1, maximum = 1000)]
    limit: Option<u32>,
    /// Jobs to skip (default 0).
    offset: Option<u64>,
}

/// One page of jobs.
#[derive(Serialize, ToSchema)]
pub struct JobPage {
    /// Newest first.
    pub jobs: Vec<JobView>,
    /// Jobs in all.
    pub total: u64,
    /// The page size.
    pub limit: u32,
    /// Jobs skipped.
    pub offset: u64,
}

/// The jobs, newest first, a page at a time.
#[utoipa::path(get, path = "/v1/jobs", tag = "jobs", params(ListQuery),
    responses(
        (status = 200, description = "A page of jobs", body = JobPage),
        (status = 400, description = "Bad query", body = ErrorBody),
        (status = 401, description = "Missing or wrong token", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    ))]
async fn list_jobs(State(app): State<Arc<App>>, query: Result<Query<ListQuery>, QueryRejection>) -> ApiResult<Json<JobPage>> {
    let Query(q) = query.map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e.body_text()))?;
    let limit = q.limit.unwrap_or(50);
    if !(1..=1000).contains(&limit) {
        return Err(ApiError::new(StatusCode::BAD_REQUEST, "limit must be 1 to 1000"));
    }
    let offset = q.offset.unwrap_or(0);
    let (jobs, total) = app.queue.list(limit, offset).await.map_err(ApiError::unavailable)?;
    Ok(Json(JobPage { jobs: jobs.iter().map(JobView::from).collect(), total, limit, offset }))
}

/// How often the event stream looks at the job.
const EVENT_POLL: Duration = Duration::from_millis(200);

/// Live progress as Server-Sent Events.
///
/// Each `job` event carries the job (as `GET /v1/jobs/{id}`), sent at once and whenever its
/// state, stage or percent changes; the stream ends after a done or failed job, or after a
/// `deleted` event.
#[utoipa::path(get, path = "/v1/jobs/{id}/events", tag = "jobs",
    params(("id" = String, Path, description = "The job's id (32 hex digits)")),
    responses(
        (status = 200, description = "The event stream", content_type = "text/event-stream", body = String),
        (status = 401, description = "Missing or wrong token", body = ErrorBody),
        (status = 404, description = "No such job", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    ))]
async fn job_events(State(app): State<Arc<App>>, Path(id): Path<String>) -> ApiResult<Sse<impl Stream<Item = Result<Event, std::convert::Infallible>>>> {
    let first = find(&app, &id).await?;
    let job_id = first.id.clone();
    // State: the last view sent, and whether the stream is over.
    let events = stream::unfold((app, job_id, None::<JobView>, false), |(app, id, last, over)| async move {
        if over {
            return None;
        }
        loop {
            let event = match app.queue.get(&id).await {
                Ok(Some(job)) => {
                    let view = JobView::from(&job);
                    if last.as_ref() == Some(&view) {
                        tokio::time::sleep(EVENT_POLL).await;
                        continue;
                    }
                    let done = view.state.is_terminal();
                    let event = Event::default().event("job").json_data(&view).expect("jobs serialise");
                    return Some((Ok(event), (app, id, Some(view), done)));
                }
                Ok(None) => Event::default().event("deleted").data(format!("{{\"id\":\"{id}\"}}")),
                Err(e) => Event::default().event("error").data(serde_json::json!({ "error": format!("{e:#}") }).to_string()),
            };
            return Some((Ok(event), (app, id, last, true)));
        }
    });
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

/// The `.crb` file of a done job; Range requests are answered 206.
#[utoipa::path(get, path = "/v1/jobs/{id}/result", tag = "jobs",
    params(("id" = String, Path, description = "The job's id (32 hex digits)"),
        ("Range" = Option<String>, Header, description = "One byte range, e.g. bytes=0-1023"),
        ("If-None-Match" = Option<String>, Header, description = "An ETag from an earlier answer")),
    responses(
        (status = 200, description = "The file", content_type = "application/octet-stream", body = Vec<u8>),
        (status = 206, description = "The requested range", content_type = "application/octet-stream", body = Vec<u8>),
        (status = 304, description = "Unchanged (If-None-Match)"),
        (status = 401, description = "Missing or wrong token", body = ErrorBody),
        (status = 404, description = "No such job, or not done", body = ErrorBody),
        (status = 416, description = "Range outside the file", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    ))]
async fn job_result(State(app): State<Arc<App>>, Path(id): Path<String>, headers: HeaderMap) -> ApiResult<Response> {
    let job = find(&app, &id).await?;
    let (Some(key), Some(size), JobState::Done) = (job.result_key.clone(), job.result_bytes, job.state) else {
        return Err(ApiError::new(StatusCode::NOT_FOUND, format!("job {id} is {}: it has no result yet", job.state.name())));
    };
    let etag = format!("\"{}\"", key.trim_start_matches("results/").trim_end_matches(".crb"));
    let header_text = |name| headers.get(name).and_then(|v: &HeaderValue| v.to_str().ok());
    let mut response = Response::builder()
        .header(header::ETAG, &etag)
        .header(header::ACCEPT_RANGES, "bytes")
        .header(header::CACHE_CONTROL, if app.limits.token.is_some() { "private, max-age=86400" } else { "public, max-age=86400" });
    if header_text(header::IF_NONE_MATCH).is_some_and(|v| range::etag_matches(v, &etag)) {
        return Ok(response.status(StatusCode::NOT_MODIFIED).body(Body::empty()).expect("valid response"));
    }
    // A Range for another version of the file (If-Range) gets the whole file.
    let wanted = header_text(header::RANGE).filter(|_| header_text(header::IF_RANGE).is_none_or(|v| v == etag));
    let (status, span) = match wanted.map(|r| range::parse(r, size)) {
        None | Some(Ranged::Whole) => (StatusCode::OK, 0..size),
        Some(Ranged::Part(span)) => {
            response = response.header(header::CONTENT_RANGE, format!("bytes {}-{}/{size}", span.start, span.end - 1));
            (StatusCode::PARTIAL_CONTENT, span)
        }
        Some(Ranged::Unsatisfiable) => {
            let mut e = ApiError::new(StatusCode::RANGE_NOT_SATISFIABLE, format!("the range {:?} is outside the file's {size} bytes", wanted.unwrap_or("")))
                .into_response();
            e.headers_mut().insert(header::CONTENT_RANGE, HeaderValue::from_str(&format!("bytes */{size}")).expect("ASCII"));
            return Ok(e);
        }
    };
    let length = span.end - span.start;
    let body = app.store.read(&key, span).await.map_err(ApiError::unavailable)?;
    app.bytes_served.fetch_add(length, Ordering::Relaxed);
    Ok(response
        .status(status)
        .header(header::CONTENT_TYPE, "application/octet-stream")
        .header(header::CONTENT_LENGTH, length)
        .header(header::CONTENT_DISPOSITION, format!("inline; filename=\"{id}.crb\""))
        .body(Body::from_stream(body))
        .expect("valid response"))
}

/// Health.
#[derive(Serialize, ToSchema)]
pub struct Health {
    /// `ok`, or `unavailable` when the job database does not answer.
    pub status: String,
    /// `sqlite` or `postgres`.
    pub queue: String,
    /// `up`, or `down` when the job database did not answer its last probe.
    pub database: String,
    /// crb's version.
    pub version: String,
}

/// Whether the service and its job database answer; from the last probe of the database
/// (every half second), so it answers at once during an outage.
#[utoipa::path(get, path = "/v1/health", tag = "service",
    responses((status = 200, description = "Healthy", body = Health), (status = 503, description = "The job database does not answer", body = Health)))]
async fn health(State(app): State<Arc<App>>) -> (StatusCode, Json<Health>) {
    let up = app.queue.is_up();
    let health = Health {
        status: if up { "ok" } else { "unavailable" }.into(),
        queue: app.queue.dialect().name().into(),
        database: if up { "up" } else { "down" }.into(),
        version: env!("CARGO_PKG_VERSION").into(),
    };
    (if up { StatusCode::OK } else { StatusCode::SERVICE_UNAVAILABLE }, Json(health))
}

/// Longest a scrape waits on the database before it shows the figures it read last.
const METRICS_QUERY_TIMEOUT: Duration = Duration::from_secs(1);

/// Prometheus metrics: the database's state, jobs by state, queue depth, encode seconds,
/// bytes in and out. While the database is down, the job figures are the last ones read.
#[utoipa::path(get, path = "/metrics", tag = "service",
    responses((status = 200, description = "Prometheus text format", content_type = "text/plain", body = String)))]
async fn metrics_text(State(app): State<Arc<App>>) -> Response {
    let read = async {
        let counts = app.queue.counts().await?;
        let (seconds, result_bytes) = app.queue.finished_encodes().await?;
        anyhow::Ok(metrics::JobFigures::new(counts, &seconds, result_bytes))
    };
    let fresh = if app.queue.is_up() { tokio::time::timeout(METRICS_QUERY_TIMEOUT, read).await.ok().and_then(Result::ok) } else { None };
    let jobs = {
        let mut kept = app.job_figures.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(f) = fresh {
            *kept = Some(f);
        }
        kept.clone()
    };
    let text = metrics::render(&metrics::Snapshot {
        database_up: app.queue.is_up(),
        jobs,
        upload_bytes: app.bytes_in.load(Ordering::Relaxed),
        served_bytes: app.bytes_served.load(Ordering::Relaxed),
    });
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")], text).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bearer_scheme_is_case_insensitive_and_needs_a_token() {
        assert_eq!(bearer_token("Bearer abc"), Some("abc"));
        assert_eq!(bearer_token("bearer abc"), Some("abc"));
        assert_eq!(bearer_token("BEARER   abc"), Some("abc"));
        for bad in ["Bearer", "Bearer ", "Bearerabc", "Basic abc", "abc"] {
            assert_eq!(bearer_token(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn a_60000_character_id_is_cut_in_its_message() {
        let id = "a".repeat(60_000);
        let e = ApiError::not_found(&id);
        assert_eq!(e.message, format!("no job \"{}…\"", "a".repeat(SHOWN_ID_CHARS)));
        assert_eq!(shorten("short", 64), "short");
        assert_eq!(shorten("ééé", 2), "éé…");
    }
}
