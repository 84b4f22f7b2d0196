//! The HTTP service: the only layer that knows HTTP, SSE and OpenAPI paths. Records,
//! explanations and diagnostics are sent in the public format (`reasonable-format`), the
//! same as the command line's files; [`wire`] holds what only HTTP has (requests, runs as
//! resources, pages, the `end` event, health).
//!
//! - [`router`] builds the whole app as a value (tests may drive it with `oneshot`); the
//!   routes and the OpenAPI document come from the same `#[utoipa::path]` handlers, so they
//!   cannot drift ([`openapi`]).
//! - Handlers are short: read the request ([`extract`]), call the runtime or the store, map
//!   the result to a public-format or wire type. Every failure is an [`ApiError`], turned into
//!   `application/problem+json` in one place ([`error`]).
//! - Blocking work (the store, compiling, scoring) runs on the blocking pool, runs on their
//!   own threads (the runtime): async workers only move bytes.

mod access;
mod analysis;
mod contract;
mod dashboard;
mod docs;
mod error;
mod events;
mod extract;
mod figures;
mod heavy;
mod net;
mod runs;
mod wire;

use std::collections::HashMap;
use std::future::Future;
use std::sync::{Arc, Mutex, MutexGuard};

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::{Method, Uri};
use tokio::net::TcpListener;
use tokio::sync::watch;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub use access::{AccessSettings, LOOPBACK_HOSTS};
pub use error::{ApiError, PROBLEMS, Problem, ProblemType};
pub use net::ConnectionSettings;

use crate::limits::Limits;
use crate::runtime::Runtime;
use crate::store::{RunId, RunRow, Store, StoreError};
use reasonable_base::settings::{SettingError, Validator};
use reasonable_dsl::{Program, Vocabulary, compile};
use reasonable_episode::defaults;
use reasonable_episode::overrides::apply_to_program;

/// The service's settings (the runtime has its own: [`crate::runtime::RuntimeSettings`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ServerSettings {
    /// Largest accepted request body, bytes (413 beyond). Default 8 MiB.
    pub max_body_bytes: usize,
    /// How long a cancel (and a delete of a running run) waits for the run to stop, ms.
    /// Default 5000.
    pub cancel_wait_ms: u64,
    /// Interval of SSE keep-alive comments, s. Default 15.
    pub sse_keep_alive_s: u64,
    /// Largest page of `GET /v1/runs`. Default 100.
    pub max_page: u32,
    /// How far ahead `explain` projects a stakeholder's score by default, s. Default 30.
    pub explain_horizon_s: f64,
    /// The whole body must arrive within this, s (408 after). Default 30.
    pub body_timeout_s: u64,
    /// A request's head must arrive within this, s (the connection is closed after).
    /// Default 10.
    pub header_timeout_s: u64,
    /// A connection with no request for this long is closed, s. Default 60.
    pub idle_timeout_s: u64,
    /// Connections held at once; beyond it the one idle the longest is closed, or, when
    /// none is idle, the oldest of the client holding the most beyond its share, or else
    /// the newcomer gets 503. Default 1024.
    pub max_connections: usize,
    /// A client's share of `max_connections`: at the bound, a client holding fewer may take
    /// the place of one holding more. A client is its address, or its token. Default 128.
    pub max_connections_per_client: usize,
    /// What an SSE client may have buffered, bytes (store pages and events on their way).
    /// Default 256 KiB.
    pub sse_buffer_bytes: usize,
    /// A response (an event stream too) whose client takes nothing for this long is dropped
    /// with its connection, s; an event stream resumes with `Last-Event-ID`. Default 30.
    pub write_timeout_s: u64,
    /// Heavy requests (figures, evaluations) worked on at once. Default 2.
    pub max_heavy: usize,
    /// Heavy requests waiting for a turn; beyond it, 503 `busy` with `Retry-After`.
    /// Default 8.
    pub heavy_queue: usize,
    /// A stream of a run executing on another replica (or queued) reads the store when the
    /// store says the run has new events, and at least this often, ms. Default 1000.
    pub sse_poll_ms: u64,
    /// Tokens, `Host` names, the bounds of a request's head.
    pub access: AccessSettings,
}

impl Default for ServerSettings {
    fn default() -> Self {
        Self {
            max_body_bytes: 8 << 20,
            cancel_wait_ms: 5000,
            sse_keep_alive_s: 15,
            max_page: 100,
            explain_horizon_s: 30.0,
            body_timeout_s: 30,
            header_timeout_s: 10,
            idle_timeout_s: 60,
            max_connections: 1024,
            max_connections_per_client: 128,
            sse_buffer_bytes: 256 << 10,
            write_timeout_s: 30,
            max_heavy: 2,
            heavy_queue: 8,
            sse_poll_ms: 1000,
            access: AccessSettings::default(),
        }
    }
}

impl ServerSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_count("max_body_bytes", self.max_body_bytes, 1024, 1 << 30);
        v.check_count(
            "cancel_wait_ms",
            usize::try_from(self.cancel_wait_ms).unwrap_or(usize::MAX),
            0,
            600_000,
        );
        v.check_count(
            "sse_keep_alive_s",
            usize::try_from(self.sse_keep_alive_s).unwrap_or(usize::MAX),
            1,
            3600,
        );
        v.check_count("max_page", self.max_page as usize, 1, 10_000);
        v.check_range("explain_horizon_s", self.explain_horizon_s, 0.1, 3600.0);
        let secs = |v: u64| usize::try_from(v).unwrap_or(usize::MAX);
        v.check_count("body_timeout_s", secs(self.body_timeout_s), 1, 3600);
        v.check_count("header_timeout_s", secs(self.header_timeout_s), 1, 3600);
        v.check_count("idle_timeout_s", secs(self.idle_timeout_s), 1, 86_400);
        v.check_count("max_connections", self.max_connections, 4, 1_000_000);
        v.check_count(
            "max_connections_per_client",
            self.max_connections_per_client,
            1,
            1_000_000,
        );
        v.check_count("sse_buffer_bytes", self.sse_buffer_bytes, 64 << 10, 1 << 30);
        v.check_count("write_timeout_s", secs(self.write_timeout_s), 1, 3600);
        v.check_count("max_heavy", self.max_heavy, 1, 1024);
        v.check_count("heavy_queue", self.heavy_queue, 0, 100_000);
        v.check_count("sse_poll_ms", secs(self.sse_poll_ms), 10, 60_000);
        let a = &self.access;
        v.check_count("max_uri_bytes", a.max_uri_bytes, 256, 1 << 20);
        v.check_count("max_header_bytes", a.max_header_bytes, 1024, 1 << 20);
        v.check_count("max_headers", a.max_headers, 8, 1000);
        if a.tokens.iter().any(|t| t.len() < 16) {
            v.push(
                SettingError::new("token_file", "a token is shorter than 16 characters")
                    .with_allowed("tokens of 16 or more characters, one per line"),
            );
        }
        v.finish()
    }

    /// What the accept loop needs.
    fn connections(&self) -> ConnectionSettings {
        ConnectionSettings {
            header_timeout_s: self.header_timeout_s,
            idle_timeout_s: self.idle_timeout_s,
            write_timeout_s: self.write_timeout_s,
            max_connections: self.max_connections,
            // A share beyond the bound is the bound.
            max_connections_per_client: self.max_connections_per_client.min(self.max_connections),
            head_buffer_bytes: (self.access.max_header_bytes + self.access.max_uri_bytes) * 2,
            head_max_headers: (self.access.max_headers * 2).max(1000),
        }
    }
}

#[derive(Debug)]
struct Inner {
    runtime: Runtime,
    settings: ServerSettings,
    shutdown: watch::Sender<bool>,
    /// Compiled stakeholders of recently explained runs.
    programs: Mutex<HashMap<RunId, Arc<Program>>>,
    /// The dashboard's sessions (its cookie for event streams).
    sessions: access::Sessions,
    /// Turns of heavy work (figures, evaluations).
    heavy: heavy::Heavy,
    /// Figures of ended runs, once drawn.
    figures: figures::FigureCache,
    /// Turns of the pages of streamed responses ([`AppState::bulk_db`]).
    bulk: tokio::sync::Semaphore,
}

/// Pages of streamed responses read from the store at once (the store has three readers:
/// one is always left for other requests).
const BULK_READS: usize = 2;

/// Programs kept for `explain`; the cache is emptied when full (compiling takes a few ms).
const PROGRAM_CACHE: usize = 64;

/// What every handler shares. Cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState {
    inner: Arc<Inner>,
}

impl AppState {
    pub fn new(runtime: Runtime, settings: ServerSettings) -> Result<AppState, Vec<SettingError>> {
        settings.validate()?;
        let (shutdown, _) = watch::channel(false);
        Ok(AppState {
            inner: Arc::new(Inner {
                runtime,
                heavy: heavy::Heavy::new(settings.max_heavy, settings.heavy_queue),
                settings,
                shutdown,
                programs: Mutex::new(HashMap::new()),
                sessions: access::Sessions::default(),
                figures: figures::FigureCache::default(),
                bulk: tokio::sync::Semaphore::new(BULK_READS),
            }),
        })
    }

    pub fn runtime(&self) -> &Runtime {
        &self.inner.runtime
    }

    pub fn settings(&self) -> &ServerSettings {
        &self.inner.settings
    }

    fn sessions(&self) -> &access::Sessions {
        &self.inner.sessions
    }

    fn heavy(&self) -> &heavy::Heavy {
        &self.inner.heavy
    }

    fn figures(&self) -> &figures::FigureCache {
        &self.inner.figures
    }

    /// The request limits (the runtime's: one set for the server and the runs).
    fn limits(&self) -> &Limits {
        &self.inner.runtime.settings().limits
    }

    fn store(&self) -> Arc<Store> {
        self.inner.runtime.store().clone()
    }

    /// Runs a store call on the blocking pool.
    async fn db<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Store) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, ApiError> {
        let store = self.store();
        tokio::task::spawn_blocking(move || f(&store))
            .await
            .map_err(|e| ApiError::internal(format!("store task failed: {e}")))?
            .map_err(ApiError::from)
    }

    /// [`AppState::db`] for the pages of a streamed response (`/steps`, an event stream's
    /// stored events): [`BULK_READS`] at once, the others waiting their turn without a
    /// thread, so that hundreds of streams never take every reader of the store and every
    /// thread of the blocking pool from the requests of other clients.
    async fn bulk_db<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Store) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, ApiError> {
        let _turn = self
            .inner
            .bulk
            .acquire()
            .await
            .map_err(|e| ApiError::internal(format!("bulk reads closed: {e}")))?;
        self.db(f).await
    }

    /// Runs CPU-bound work (compiling, scoring) on the blocking pool.
    async fn compute<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, ApiError> {
        tokio::task::spawn_blocking(f)
            .await
            .map_err(|e| ApiError::internal(format!("task failed: {e}")))
    }

    /// The run, or 404.
    async fn run_row(&self, id: RunId) -> Result<RunRow, ApiError> {
        self.db(move |s| s.run(id))
            .await?
            .ok_or_else(|| ApiError::run_not_found(id))
    }

    /// The run's compiled stakeholders (from the files stored with it). A run of the
    /// embedded paper stakeholders stored by a build whose files no longer compile (written
    /// for the one-VRU vocabulary) is explained with today's embedded files, the same
    /// equations; other files that no longer compile are a 422 with their diagnostics.
    async fn program(&self, id: RunId) -> Result<Arc<Program>, ApiError> {
        if let Some(p) = self.programs().get(&id) {
            return Ok(p.clone());
        }
        let defaults = self.run_row(id).await?.default_stakeholders;
        let sources = self
            .db(move |s| s.sources(id))
            .await?
            .ok_or_else(|| ApiError::run_not_found(id))?;
        let compiled = self
            .compute(move || {
                let vocabulary = Vocabulary::standard();
                let stored = compile(&sources.stakeholders, &vocabulary);
                let overrides = runs::stored_overrides(&sources.overrides);
                let with_overrides = |p: Program| {
                    apply_to_program(&p, &overrides).map_err(|d| {
                        ApiError::internal(format!(
                            "the overrides stored with run {id} no longer apply: {}",
                            d.first().map_or("no detail", |d| d.message.as_str())
                        ))
                    })
                };
                match stored.program {
                    Some(p) => with_overrides(p),
                    None if defaults => compile(&defaults::stakeholder_sources(), &vocabulary)
                        .program
                        .ok_or_else(|| {
                            ApiError::internal("the embedded stakeholder files do not compile")
                        })
                        .and_then(with_overrides),
                    None => Err(ApiError::invalid_stakeholders(
                        &stored.diagnostics,
                        &sources.stakeholders,
                    )
                    .with_detail(format!(
                        "the stakeholder files stored with run {id} no longer compile with this \
                         build"
                    ))),
                }
            })
            .await??;
        let program = Arc::new(compiled);
        let mut cache = self.programs();
        if cache.len() >= PROGRAM_CACHE {
            cache.clear();
        }
        cache.insert(id, program.clone());
        Ok(program)
    }

    fn programs(&self) -> MutexGuard<'_, HashMap<RunId, Arc<Program>>> {
        self.inner
            .programs
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Resolves (to `true`) once the server is shutting down: long-lived streams end.
    fn shutdown_signal(&self) -> watch::Receiver<bool> {
        self.inner.shutdown.subscribe()
    }

    /// Stops the runs (as `interrupted`) and ends every event stream.
    pub async fn shut_down(&self, grace: std::time::Duration) {
        self.inner.runtime.shutdown(grace).await;
        let _ = self.inner.shutdown.send(true);
    }
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "reasonable",
        description = "Human reasons-based supervision of an automated vehicle, as a service: \
            start closed-loop runs from a scenario plus stakeholder files, stream every \
            stakeholder's score over SSE, ask why the vehicle replanned (or why not), check \
            stakeholder files, and score trajectories from your own planner.\n\n\
            Errors are `application/problem+json` (RFC 9457); their `type` links to the \
            problem's entry on `/docs`. Numbers are SI, with the unit in the field name.",
        license(name = "MIT OR Apache-2.0"),
    ),
    tags(
        (name = "runs", description = "Closed-loop runs: create, follow, cancel, read back."),
        (name = "explanations", description = "Why a run replanned, and why it did not."),
        (name = "stakeholders", description = "The stakeholder DSL."),
        (name = "evaluation", description = "Scoring trajectories from any planner."),
        (name = "service", description = "Health and documentation."),
    )
)]
struct ApiDoc;

/// The documented routes, with their OpenAPI operations.
fn api_routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(runs::create_run, runs::list_runs))
        .routes(routes!(runs::get_run, runs::delete_run))
        .routes(routes!(runs::cancel_run))
        .routes(routes!(runs::run_steps))
        .routes(routes!(events::run_events))
        .routes(routes!(runs::run_replans))
        .routes(routes!(runs::run_replan))
        .routes(routes!(figures::run_figure))
        .routes(routes!(analysis::explain_run))
        .routes(routes!(analysis::check_stakeholders))
        .routes(routes!(analysis::evaluate))
        .routes(routes!(docs::healthz))
        .routes(routes!(docs::openapi_json))
        .routes(routes!(docs::docs_page))
        .routes(routes!(access::open_session, access::close_session))
}

/// The OpenAPI document of the API (what `GET /openapi.json` serves).
pub fn openapi() -> utoipa::openapi::OpenApi {
    let mut spec = api_routes().into_openapi();
    // A header parameter declared `Option<u64>` would be typed `integer | null`, and a
    // client may then send `Last-Event-ID: null`; it is an integer that may be left out.
    for item in spec.paths.paths.values_mut() {
        for op in [&mut item.get, &mut item.post, &mut item.delete]
            .into_iter()
            .flatten()
        {
            for p in op.parameters.iter_mut().flatten() {
                if let utoipa::openapi::RefOr::T(p) = p
                    && p.name == "Last-Event-ID"
                {
                    p.required = utoipa::openapi::Required::False;
                    p.description = p
                        .description
                        .take()
                        .map(|d| d.replace(" (optional: `openapi()` marks it so)", ""));
                }
            }
        }
    }
    spec
}

/// The OpenAPI document as committed in `api/openapi.json` (a server without tokens):
/// pretty JSON and a newline.
pub fn openapi_json() -> String {
    openapi_json_for(&AccessSettings::default())
}

/// The OpenAPI document of a server with `access`: where it needs a token, the operations
/// require the bearer scheme.
fn openapi_json_for(access: &AccessSettings) -> String {
    let mut doc = serde_json::to_value(openapi()).unwrap_or_default();
    let tokens = !access.tokens.is_empty();
    let auth = contract::Auth {
        writes: tokens,
        reads: tokens && access.auth_reads,
    };
    contract::complete(&mut doc, auth);
    let requests = request_schemas(&doc);
    if let Some(schemas) = doc
        .pointer_mut("/components/schemas")
        .and_then(|s| s.as_object_mut())
    {
        for (name, schema) in schemas.iter_mut() {
            if !requests.contains(name) {
                numbers_may_be_null(schema);
            }
        }
    }
    let mut text =
        serde_json::to_string_pretty(&doc).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    text.push('\n');
    text
}

/// The schemas a request body refers to, directly or through other schemas: computed from
/// the document, so that a new request schema is never made to accept `null`.
fn request_schemas(doc: &serde_json::Value) -> std::collections::BTreeSet<String> {
    fn refs(value: &serde_json::Value, out: &mut Vec<String>) {
        match value {
            serde_json::Value::Object(map) => {
                if let Some(r) = map.get("$ref").and_then(|r| r.as_str())
                    && let Some(name) = r.strip_prefix("#/components/schemas/")
                {
                    out.push(name.to_owned());
                }
                map.values().for_each(|v| refs(v, out));
            }
            serde_json::Value::Array(items) => items.iter().for_each(|v| refs(v, out)),
            _ => {}
        }
    }
    let mut pending = Vec::new();
    for item in doc["paths"]
        .as_object()
        .into_iter()
        .flat_map(|p| p.values())
    {
        for op in item.as_object().into_iter().flat_map(|o| o.values()) {
            refs(&op["requestBody"], &mut pending);
        }
    }
    let mut found = std::collections::BTreeSet::new();
    while let Some(name) = pending.pop() {
        if found.insert(name.clone()) {
            refs(&doc["components"]["schemas"][&name], &mut pending);
        }
    }
    found
}

/// In a response, a number that is not finite (NaN, an infinity: e.g. the reference at a
/// run's last step, a score before the first step, a signal of an extreme trajectory) is
/// `null`, as JSON has no such numbers: every number of a response schema says so.
fn numbers_may_be_null(schema: &mut serde_json::Value) {
    use serde_json::Value;
    match schema {
        Value::Object(map) => {
            if map.get("type").and_then(Value::as_str) == Some("number") {
                map.insert("type".into(), serde_json::json!(["number", "null"]));
            } else if let Some(Value::Array(types)) = map.get_mut("type")
                && types.iter().any(|t| t == "number")
                && !types.iter().any(|t| t == "null")
            {
                types.push(Value::from("null"));
            }
            for (key, value) in map.iter_mut() {
                if key != "type" && key != "example" && key != "examples" {
                    numbers_may_be_null(value);
                }
            }
        }
        Value::Array(items) => items.iter_mut().for_each(numbers_may_be_null),
        _ => {}
    }
}

/// The whole app: the JSON API and the dashboard page (`GET /`).
pub fn router(state: AppState) -> Router {
    let limit = state.settings().max_body_bytes;
    let (router, _) = api_routes().split_for_parts();
    // The trace layer logs no failures: the problem document logs its one line.
    let trace = TraceLayer::new_for_http().on_failure(());
    router
        .merge(dashboard::routes())
        .merge(docs::routes())
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            access::guard,
        ))
        .layer(trace)
        .with_state(state)
}

async fn not_found(uri: Uri) -> ApiError {
    ApiError::new(
        error::NOT_FOUND,
        format!("`{}` is not part of the API", uri.path()),
    )
}

async fn method_not_allowed(method: Method, uri: Uri) -> ApiError {
    let allow = allowed_methods(uri.path());
    let mut err = ApiError::new(
        error::METHOD_NOT_ALLOWED,
        format!(
            "`{}` does not accept {method}; it accepts {allow}",
            uri.path()
        ),
    );
    err.allow = Some(allow);
    err
}

/// The methods the documented path matching `path` accepts (from the OpenAPI document).
fn allowed_methods(path: &str) -> String {
    let spec = openapi();
    let segments: Vec<&str> = path.trim_matches('/').split('/').collect();
    for (template, item) in &spec.paths.paths {
        let t: Vec<&str> = template.trim_matches('/').split('/').collect();
        let matches = t.len() == segments.len()
            && t.iter()
                .zip(&segments)
                .all(|(a, b)| a.starts_with('{') || a == b);
        if matches {
            let mut methods = Vec::new();
            for (name, op) in [
                ("GET", &item.get),
                ("POST", &item.post),
                ("PUT", &item.put),
                ("DELETE", &item.delete),
                ("PATCH", &item.patch),
            ] {
                if op.is_some() {
                    methods.push(name);
                }
            }
            return methods.join(", ");
        }
    }
    String::new()
}

/// Serves `state` on `listener` until `shutdown` resolves; then stops the runs (recorded as
/// `interrupted`, waiting up to `grace`), ends the event streams and drains the connections.
pub async fn serve(
    listener: TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
    grace: std::time::Duration,
) -> std::io::Result<()> {
    let app = router(state.clone());
    let connections = state.settings().connections();
    let maintenance = tokio::spawn(maintain(state.clone()));
    let stopping = state.clone();
    let identifying = state.clone();
    let identify: net::Identify = Arc::new(move |headers| identifying.client_token(headers));
    net::serve_until(
        listener,
        app,
        connections,
        identify,
        shutdown,
        async move { stopping.shut_down(grace).await },
        grace + std::time::Duration::from_secs(5),
    )
    .await;
    maintenance.abort();
    Ok(())
}

/// Every minute (and at the start): the retention, and the disk reserve.
async fn maintain(state: AppState) {
    let mut tick = tokio::time::interval(std::time::Duration::from_secs(60));
    loop {
        tick.tick().await;
        let runtime = state.runtime().clone();
        let _ = tokio::task::spawn_blocking(move || runtime.maintain()).await;
    }
}

#[cfg(test)]
mod tests;
