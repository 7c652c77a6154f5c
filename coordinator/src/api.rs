//! The REST API (paths exactly as users and workers script against them) over any `Store`.
//! Users: `/v1/campaigns...` (reading: the read or the submit role; submitting, cancelling and
//! retrying: the submit role), `/v1/changes` and `/v1/role` (the dashboard's). Workers:
//! `/v1/jobs/...` (worker role). Open: `/healthz`, `/metrics`, `/v1/openapi.json` and the
//! dashboard's pages under `/ui/` (shells without data: `dashboard`). Bad input is answered
//! with its status and never stops the server.

use std::collections::{HashMap, VecDeque};
use std::pin::pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::de::DeserializeOwned;
use tokio::sync::{Notify, Semaphore};

use phevlab_campaign::PlanBudget;

use phevlab_protocol::campaign::SummarySoFar;
use phevlab_protocol::queue::{
    Changes, ClaimRequest, CompleteRequest, FailDisposition, FailRequest, HeartbeatRequest,
    JobState, LeaseAnswer, LeaseOutcome, RetryAnswer, RoleAnswer, BUNDLE_MEDIA_TYPE,
};

use crate::auth::{Role, Tokens};
use crate::error::AppError;
use crate::guard::{BodyLimits, InFlightLimit, OwnPort};
use crate::kind::{JobDomain, PlanLimits};
use crate::metrics::Metrics;
use crate::plan::{self, SpecFormat};
use crate::store::{
    truncated, JobInfo, MemoryReport, Store, StoreError, StoredSpec, MAX_ERROR_BYTES,
    MAX_WORKER_CHARS,
};

/// Longest long-poll a claim may ask for.
pub const MAX_CLAIM_WAIT_MS: u64 = 30_000;

/// Longest wait `GET /v1/changes` may ask for.
pub const MAX_CHANGES_WAIT_MS: u64 = 30_000;

/// Most jobs one page of `GET /v1/campaigns/{id}/jobs` lists, and how many without `limit`.
pub const MAX_JOBS_PAGE: u64 = 1_000;
pub const DEFAULT_JOBS_PAGE: u64 = 100;

/// Most campaigns one page of `GET /v1/campaigns` lists, and how many without `limit`.
pub const MAX_CAMPAIGNS_PAGE: u64 = 1_000;
pub const DEFAULT_CAMPAIGNS_PAGE: u64 = 100;

/// Submissions planned at once; more wait up to [`PLAN_QUEUE_WAIT`] for their turn, then 503.
pub const PLANS_AT_ONCE: usize = 2;
const PLAN_QUEUE_WAIT: Duration = Duration::from_secs(20);

/// Parsed campaigns kept for reads and result checks, and refused submissions remembered.
const DOMAINS_KEPT: usize = 32;
const REFUSALS_KEPT: usize = 256;

/// A read's assembly, kept per campaign with the number of done jobs it was built from: an
/// error too, so a fault is not recomputed by every read.
type AssemblyCache<T> = Mutex<HashMap<i64, (u64, Result<Arc<T>, AppError>)>>;

/// Most files a submission may carry, and the longest logical path or source name (characters,
/// as JSON Schema's `maxLength` counts them).
pub const MAX_BUNDLE_FILES: usize = 512;
pub const MAX_NAME_CHARS: usize = 1024;

/// Shared state of the handlers.
#[derive(Debug)]
pub struct App<S> {
    pub store: S,
    pub tokens: Tokens,
    pub limits: PlanLimits,
    pub metrics: Metrics,
    /// Woken when jobs may have become claimable (submit, retry, re-queue).
    pub wakeup: Notify,
    /// Assembled outputs by campaign, with the number of done jobs they were built from.
    pub assembled: AssemblyCache<plan::Assembled>,
    /// The summary so far by campaign, with the number of done jobs it was built from.
    so_far: AssemblyCache<SummarySoFar>,
    /// One assembly at a time per campaign: reads that arrive meanwhile wait for it and take
    /// its answer instead of assembling again.
    assembling: Mutex<HashMap<i64, Arc<tokio::sync::Mutex<()>>>>,
    /// Parsed submissions by campaign (the most recent [`DOMAINS_KEPT`]).
    domains: Mutex<VecDeque<(i64, Arc<dyn JobDomain>)>>,
    /// Parsing a stored spec whose domain was not kept: one at a time.
    parsing: tokio::sync::Mutex<()>,
    /// Plannings under way.
    planning: Semaphore,
    /// Submissions refused at planning, by digest: the same body is answered at once.
    refused: Mutex<VecDeque<(String, AppError)>>,
    /// Bumped by every change a watcher may want to see (submit, claim, complete, fail, cancel,
    /// retry, lease expiry): `GET /v1/changes` waits on it.
    changes: tokio::sync::watch::Sender<u64>,
    /// What completions are checked against, kept from the claim that leased each job (a
    /// completion's check then needs no database read); a job not here is read from the store.
    leased: Mutex<HashMap<i64, Arc<JobInfo>>>,
}

/// Most leased jobs whose check data is kept in memory.
const LEASED_KEPT: usize = 100_000;

type Shared<S> = State<Arc<App<S>>>;

/// How the router bounds requests (see `guard`).
#[derive(Debug, Clone)]
pub struct RouterLimits {
    pub body: BodyLimits,
    pub in_flight: InFlightLimit,
    /// `Some(port)` where a role is open: only requests from this machine's pages (`guard`).
    pub open_mode_port: Option<u16>,
}

impl RouterLimits {
    pub fn new(max_body_bytes: usize) -> RouterLimits {
        RouterLimits {
            body: BodyLimits::new(max_body_bytes),
            in_flight: InFlightLimit::new(crate::guard::DEFAULT_MAX_IN_FLIGHT),
            open_mode_port: None,
        }
    }
}

pub fn router<S: Store>(app: Arc<App<S>>, limits: RouterLimits) -> Router {
    let max_body_bytes = limits.body.max_bytes;
    // Authorisation runs as a route layer, before any extractor: a request without the role's
    // token is 401/403 whatever its path parameters or body.
    let submit = Router::new()
        .route("/v1/campaigns", post(submit::<S>))
        .route("/v1/campaigns/{id}", axum::routing::delete(cancel::<S>))
        .route("/v1/campaigns/{id}/retry", post(retry::<S>))
        .route_layer(middleware::from_fn_with_state(
            Arc::clone(&app),
            require::<S, SUBMIT>,
        ));
    let read = Router::new()
        .route("/v1/campaigns", get(list::<S>))
        .route("/v1/campaigns/{id}", get(status::<S>))
        .route("/v1/campaigns/{id}/jobs", get(jobs::<S>))
        .route("/v1/campaigns/{id}/summary", get(summary::<S>))
        .route(
            "/v1/campaigns/{id}/summary-so-far",
            get(summary_so_far::<S>),
        )
        .route("/v1/campaigns/{id}/variations/{n}", get(variation::<S>))
        .route("/v1/campaigns/{id}/results.csv", get(results_csv::<S>))
        .route("/v1/campaigns/{id}/figures/{name}", get(figure::<S>))
        .route("/v1/campaigns/{id}/files", get(file_list::<S>))
        .route("/v1/campaigns/{id}/files/{*path}", get(file::<S>))
        .route("/v1/changes", get(changes::<S>))
        .route("/v1/role", get(role::<S>))
        .route_layer(middleware::from_fn_with_state(
            Arc::clone(&app),
            require::<S, READ>,
        ));
    let worker = Router::new()
        .route("/v1/jobs/claim", post(claim::<S>))
        .route("/v1/jobs/{id}/heartbeat", post(heartbeat::<S>))
        .route("/v1/jobs/{id}/complete", post(complete::<S>))
        .route("/v1/jobs/{id}/fail", post(fail::<S>))
        .route_layer(middleware::from_fn_with_state(
            Arc::clone(&app),
            require::<S, WORKER>,
        ));
    let either = Router::new()
        .route("/v1/campaigns/{id}/spec", get(spec::<S>))
        .route_layer(middleware::from_fn_with_state(
            Arc::clone(&app),
            require::<S, EITHER>,
        ));
    // Everything but `/healthz` counts against the in-flight limit and reads its body within
    // the body's bounds; `/healthz` answers whatever else the coordinator is busy with.
    let bounded = Router::new()
        .route("/metrics", get(metrics::<S>))
        .route("/v1/openapi.json", get(openapi))
        .merge(submit)
        .merge(read)
        .merge(worker)
        .merge(either)
        .merge(crate::dashboard::router())
        .fallback(|| async {
            AppError::NotFound("no such path (the API is described at /v1/openapi.json)".into())
        })
        .layer(axum::extract::DefaultBodyLimit::max(max_body_bytes))
        .layer(middleware::from_fn_with_state(
            limits.body,
            crate::guard::read_body_within,
        ))
        .layer(middleware::from_fn_with_state(
            limits.in_flight.clone(),
            crate::guard::limit_in_flight,
        ));
    let mut all = Router::new().route("/healthz", get(healthz)).merge(bounded);
    if let Some(port) = limits.open_mode_port {
        all = all.layer(middleware::from_fn_with_state(
            OwnPort(port),
            crate::guard::open_mode_only_from_this_machine,
        ));
    }
    all.layer(middleware::from_fn(crate::error::problem_json_everywhere))
        .with_state(app)
}

#[utoipa::path(get, path = "/healthz", summary = "liveness (never refused for load)",
    responses((status = 200, description = "ok")))]
pub(crate) async fn healthz() -> &'static str {
    "ok\n"
}

#[utoipa::path(get, path = "/v1/openapi.json", summary = "this document",
    responses((status = 200, description = "OpenAPI 3.1")))]
pub(crate) async fn openapi() -> Response {
    Json(crate::openapi::document()).into_response()
}

const SUBMIT: u8 = 0;
const WORKER: u8 = 1;
const EITHER: u8 = 2;
const READ: u8 = 3;

/// The route layer of a role (`READ`: the read or the submit token; `EITHER`: the worker's
/// token or a reading one).
async fn require<S: Store, const ROLE: u8>(
    State(app): Shared<S>,
    request: axum::extract::Request,
    next: middleware::Next,
) -> Result<Response, AppError> {
    let headers = request.headers();
    match ROLE {
        SUBMIT => authorize(&app.tokens, Role::Submit, headers)?,
        WORKER => authorize(&app.tokens, Role::Worker, headers)?,
        READ => authorize(&app.tokens, Role::Read, headers)?,
        _ => authorize(&app.tokens, Role::Worker, headers)
            .or_else(|_| authorize(&app.tokens, Role::Read, headers))?,
    }
    Ok(next.run(request).await)
}

fn authorize(tokens: &Tokens, role: Role, headers: &HeaderMap) -> Result<(), AppError> {
    let value = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok());
    tokens.check(role, value)
}

fn json_body<T: DeserializeOwned>(body: &Bytes) -> Result<T, AppError> {
    serde_json::from_slice(body).map_err(|e| {
        if e.is_syntax() || e.is_eof() {
            AppError::Malformed {
                message: format!("malformed JSON: {e}"),
                line: Some(e.line() as u64),
                column: Some(e.column() as u64),
            }
        } else {
            AppError::Invalid {
                field: None,
                message: e.to_string(),
            }
        }
    })
}

#[utoipa::path(get, path = "/metrics", summary = "Prometheus metrics: queue depth, leases, refusals, connections, job durations",
    responses((status = 200, description = "text exposition 0.0.4"),
        (status = 401, description = "a metrics token is configured and none was sent"),
        (status = 403, description = "the token sent is not the metrics token")))]
pub(crate) async fn metrics<S: Store>(
    State(app): Shared<S>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    if app.tokens.metrics.is_some() {
        authorize(&app.tokens, Role::Metrics, &headers)?;
    }
    let gauges = app.store.gauges().await?;
    Ok((
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        app.metrics.render(&gauges),
    )
        .into_response())
}

/// `?source=<file name>`: the name the spec is known by in messages (a bundle carries its own).
#[derive(Debug, serde::Deserialize)]
pub(crate) struct SubmitQuery {
    source: Option<String>,
}

/// The source assumed when none is given.
pub const DEFAULT_SOURCE: &str = "campaign.yaml";

/// The submission a request carries: a bundle (the spec and its files), or a bare YAML/JSON
/// spec that names no files.
fn submission(
    headers: &HeaderMap,
    query: SubmitQuery,
    body: &Bytes,
) -> Result<StoredSpec, AppError> {
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("application/yaml");
    let mime = content_type
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    let text = |body: &Bytes| {
        std::str::from_utf8(body)
            .map(str::to_owned)
            .map_err(|e| AppError::Malformed {
                message: format!("the body is not UTF-8: {e}"),
                line: None,
                column: None,
            })
    };
    let bundle = match mime.as_str() {
        BUNDLE_MEDIA_TYPE => json_body::<StoredSpec>(body)?,
        "application/json" | "application/yaml" | "application/x-yaml" | "text/yaml"
        | "text/plain" => StoredSpec {
            spec: text(body)?,
            format: if mime == "application/json" {
                SpecFormat::Json
            } else {
                SpecFormat::Yaml
            },
            source: query.source.unwrap_or_else(|| DEFAULT_SOURCE.to_owned()),
            files: Default::default(),
        },
        other => return Err(AppError::UnsupportedMediaType(other.to_owned())),
    };
    let chars = |name: &str| name.chars().count();
    if bundle.source.is_empty() || chars(&bundle.source) > MAX_NAME_CHARS {
        return Err(AppError::invalid(
            "source",
            format!(
                "the spec's name is {} characters; allowed 1..={MAX_NAME_CHARS}",
                chars(&bundle.source)
            ),
        ));
    }
    if bundle.files.len() > MAX_BUNDLE_FILES {
        return Err(AppError::invalid(
            "files",
            format!(
                "{} files; a submission carries at most {MAX_BUNDLE_FILES}",
                bundle.files.len()
            ),
        ));
    }
    if let Some(name) = bundle
        .files
        .keys()
        .find(|n| n.is_empty() || chars(n) > MAX_NAME_CHARS)
    {
        return Err(AppError::invalid(
            "files",
            format!(
                "a file name of {} characters; allowed 1..={MAX_NAME_CHARS}",
                chars(name)
            ),
        ));
    }
    Ok(bundle)
}

/// Sets its flag when dropped: the submit handler's future is dropped when the client goes
/// away, and planning, which polls the flag, stops.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

#[utoipa::path(post, path = "/v1/campaigns", tag = "submit",
    summary = "submit a campaign: a bundle (the spec and every file it names, as `phevlab submit` sends it), or a bare YAML/JSON spec that names only built-in inputs",
    params(("source" = Option<String>, Query, description = "the name a bare spec is known by in messages (a bundle carries its own)")),
    request_body(content(
        (phevlab_protocol::queue::CampaignBundle = "application/vnd.phevlab.campaign+json"),
        (String = "application/yaml"),
        (Object = "application/json"))),
    responses((status = 201, description = "created: CampaignCreated {id, name, resumed, jobs}"),
        (status = 200, description = "the identical submission exists: resumed, its finished jobs kept"),
        (status = 400, description = "malformed YAML/JSON, or a bad query string: {detail, line, column}"),
        (status = 409, description = "the identical submission is being stored right now"),
        (status = 413, description = "body over the size limit"),
        (status = 415, description = "unsupported content type"),
        (status = 422, description = "unknown field, a value out of range, a file not sent, over a limit or a budget: {detail, field}"),
        (status = 503, description = "every planning slot is busy and none freed in time: retry later")))]
pub(crate) async fn submit<S: Store>(
    State(app): Shared<S>,
    headers: HeaderMap,
    query: Result<Query<SubmitQuery>, axum::extract::rejection::QueryRejection>,
    body: Bytes,
) -> Result<Response, AppError> {
    let query = query.map_err(|e| AppError::BadRequest(format!("query string: {e}")))?;
    let stored = submission(&headers, query.0, &body)?;
    drop(body);
    // The same body refused before gets the same answer at once, without planning it again.
    let digest = crate::store::digest(&stored);
    if let Some(refusal) = app.refusal(&digest) {
        Metrics::inc(&app.metrics.plans_refused, 1);
        return Err(refusal);
    }
    let permit = tokio::time::timeout(PLAN_QUEUE_WAIT, app.planning.acquire())
        .await
        .map_err(|_| {
            AppError::Unavailable(format!(
                "{PLANS_AT_ONCE} submissions are being planned and none finished within {} s; \
                 retry later",
                PLAN_QUEUE_WAIT.as_secs()
            ))
        })?
        .map_err(|_| AppError::Internal("the planning queue is closed".into()))?;
    // Planning a large campaign is CPU work: off the async threads, within its budget, and
    // stopped when the client goes away (this future is then dropped, and the guard with it).
    let cancelled = Arc::new(AtomicBool::new(false));
    let _cancel = CancelOnDrop(Arc::clone(&cancelled));
    let budget = PlanBudget::new(app.limits.plan_time, Arc::clone(&cancelled));
    let for_planning = stored.clone();
    let limits = app.limits;
    let planned = tokio::task::spawn_blocking(move || plan::plan(&for_planning, &limits, &budget))
        .await
        .map_err(|e| AppError::Internal(format!("planning task: {e}")))?;
    drop(permit);
    let planned = match planned {
        Ok(p) => p,
        Err(e) => {
            if cancelled.load(Ordering::Relaxed) {
                Metrics::inc(&app.metrics.plans_cancelled, 1);
            } else {
                Metrics::inc(&app.metrics.plans_refused, 1);
                if matches!(e, AppError::Invalid { .. } | AppError::Malformed { .. }) {
                    app.remember_refusal(digest, e.clone());
                }
            }
            return Err(e);
        }
    };
    let created = app
        .store
        .submit(&planned.name, &stored, planned.kind, planned.jobs)
        .await?;
    app.keep_domain(created.id, planned.domain);
    app.wakeup.notify_waiters();
    app.changed();
    let status = if created.resumed {
        StatusCode::OK
    } else {
        StatusCode::CREATED
    };
    Ok((status, Json(created)).into_response())
}

/// `?offset=&limit=` of the campaign list.
#[derive(Debug, serde::Deserialize)]
pub(crate) struct ListQuery {
    #[serde(default)]
    offset: u64,
    limit: Option<u64>,
}

/// One page of the campaigns, oldest first; `X-Total-Count` says how many there are.
#[utoipa::path(get, path = "/v1/campaigns", tag = "read",
    summary = "one page of the campaigns with their states, oldest first (each with a few failures, errors clipped); X-Total-Count says how many there are",
    params(("offset" = Option<u64>, Query, description = "campaigns to skip"),
        ("limit" = Option<u64>, Query, description = "campaigns to list")),
    responses((status = 200, description = "[CampaignStatus]"),
        (status = 400, description = "a query parameter that is not a whole number"),
        (status = 422, description = "an offset or limit out of range: {detail, field}")))]
pub(crate) async fn list<S: Store>(
    State(app): Shared<S>,
    query: Result<Query<ListQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, AppError> {
    let Query(query) = query.map_err(|e| AppError::BadRequest(format!("query string: {e}")))?;
    let limit = query.limit.unwrap_or(DEFAULT_CAMPAIGNS_PAGE);
    if !(1..=MAX_CAMPAIGNS_PAGE).contains(&limit) {
        return Err(AppError::invalid(
            "limit",
            format!("limit = {limit} is outside the allowed range 1..={MAX_CAMPAIGNS_PAGE}"),
        ));
    }
    if query.offset > i64::MAX as u64 {
        return Err(AppError::invalid(
            "offset",
            format!("offset is outside the allowed range 0..={}", i64::MAX),
        ));
    }
    let (page, total) = app.store.list(query.offset, limit).await?;
    let mut response = Json(page).into_response();
    response
        .headers_mut()
        .insert("x-total-count", axum::http::HeaderValue::from(total));
    Ok(response)
}

#[utoipa::path(get, path = "/v1/campaigns/{id}", tag = "read",
    summary = "state, job counts, work done, ETA, submitted and finished times, failures",
    params(("id" = i64, Path)),
    responses((status = 200, description = "CampaignStatus"), (status = 404, description = "unknown campaign")))]
pub(crate) async fn status<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
) -> Result<Response, AppError> {
    Ok(Json(app.store.status(id).await?).into_response())
}

#[utoipa::path(delete, path = "/v1/campaigns/{id}", tag = "submit",
    summary = "cancel: unfinished jobs are cancelled, their leases stop being current",
    params(("id" = i64, Path)),
    responses((status = 200, description = "CampaignStatus"), (status = 404, description = "unknown campaign")))]
pub(crate) async fn cancel<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
) -> Result<Response, AppError> {
    app.store.cancel(id).await?;
    app.changed();
    Ok(Json(app.store.status(id).await?).into_response())
}

#[utoipa::path(post, path = "/v1/campaigns/{id}/retry", tag = "submit",
    summary = "re-queue only the failed jobs",
    params(("id" = i64, Path)),
    responses((status = 200, description = "{requeued}"), (status = 404, description = "unknown campaign"),
        (status = 409, description = "the campaign is cancelled")))]
pub(crate) async fn retry<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
) -> Result<Response, AppError> {
    let requeued = app.store.retry_failed(id).await?;
    app.wakeup.notify_waiters();
    app.changed();
    Ok(Json(RetryAnswer { requeued }).into_response())
}

/// The submission as posted (spec, format, source and files): users and workers (which need it
/// to run a campaign's jobs) may read it. JSON only: nothing a client wrote goes into a header.
#[utoipa::path(get, path = "/v1/campaigns/{id}/spec", tag = "worker",
    summary = "the submission as posted, JSON CampaignBundle {spec, format, source, files} (worker role, or a reading token)",
    params(("id" = i64, Path)),
    responses((status = 200, description = "CampaignBundle"), (status = 404, description = "unknown campaign")))]
pub(crate) async fn spec<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
) -> Result<Response, AppError> {
    Ok(Json(app.store.spec(id).await?).into_response())
}

/// What a campaign is, parsed once: kept from its submission, or parsed again from the store
/// (one at a time, within the planning budget) when the cache lost it.
async fn domain<S: Store>(app: &App<S>, id: i64) -> Result<Arc<dyn JobDomain>, AppError> {
    if let Some(d) = app.kept_domain(id) {
        return Ok(d);
    }
    let _one = app.parsing.lock().await;
    if let Some(d) = app.kept_domain(id) {
        return Ok(d);
    }
    let kind = app.store.kind(id).await?;
    let spec = app.store.spec(id).await?;
    let budget = PlanBudget::new(app.limits.plan_time, Arc::new(AtomicBool::new(false)));
    let d = tokio::task::spawn_blocking(move || plan::domain_of(kind, &spec, &budget))
        .await
        .map_err(|e| AppError::Internal(format!("parsing task: {e}")))??;
    app.keep_domain(id, Arc::clone(&d));
    Ok(d)
}

/// `cache`'s entry for campaign `id` at its current number of done jobs, computed by `make`
/// when there is none: one computation at a time per campaign, and its error kept too.
async fn cached<S: Store, T: Send + Sync + 'static>(
    app: &App<S>,
    id: i64,
    cache: &AssemblyCache<T>,
    make: fn(&dyn JobDomain, &[crate::store::DoneJob]) -> Result<T, AppError>,
) -> Result<Arc<T>, AppError> {
    let look = |done: u64| {
        lock(cache)
            .get(&id)
            .filter(|(n, _)| *n == done)
            .map(|(_, r)| r.clone())
    };
    let done_count = app.store.status(id).await?.jobs.done;
    if let Some(r) = look(done_count) {
        return r;
    }
    let turn = Arc::clone(lock(&app.assembling).entry(id).or_default());
    let _turn = turn.lock().await;
    if let Some(r) = look(done_count) {
        return r;
    }
    let domain = domain(app, id).await?;
    let done = app.store.done_jobs(id).await?;
    let n = done.len() as u64;
    let made = tokio::task::spawn_blocking(move || make(&*domain, &done).map(Arc::new))
        .await
        .map_err(|e| AppError::Internal(format!("assembly task: {e}")))?;
    lock(cache).insert(id, (n, made.clone()));
    made
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The campaign's outputs, assembled again only when more jobs are done than last time.
async fn assembled<S: Store>(app: &App<S>, id: i64) -> Result<Arc<plan::Assembled>, AppError> {
    cached(app, id, &app.assembled, |d, done| d.assemble(done)).await
}

impl<S> App<S> {
    pub fn new(store: S, tokens: Tokens, limits: PlanLimits) -> Self {
        Self {
            store,
            tokens,
            limits,
            metrics: Metrics::default(),
            wakeup: Notify::new(),
            assembled: Mutex::new(HashMap::new()),
            so_far: Mutex::new(HashMap::new()),
            assembling: Mutex::new(HashMap::new()),
            domains: Mutex::new(VecDeque::new()),
            parsing: tokio::sync::Mutex::new(()),
            planning: Semaphore::new(PLANS_AT_ONCE),
            refused: Mutex::new(VecDeque::new()),
            changes: tokio::sync::watch::Sender::new(0),
            leased: Mutex::new(HashMap::new()),
        }
    }

    /// Tells the watchers (`GET /v1/changes`) that something changed.
    pub fn changed(&self) {
        self.changes.send_modify(|version| *version += 1);
    }

    fn leased_jobs(&self) -> std::sync::MutexGuard<'_, HashMap<i64, Arc<JobInfo>>> {
        lock(&self.leased)
    }

    fn kept_domain(&self, id: i64) -> Option<Arc<dyn JobDomain>> {
        lock(&self.domains)
            .iter()
            .find(|(i, _)| *i == id)
            .map(|(_, d)| Arc::clone(d))
    }

    fn keep_domain(&self, id: i64, domain: Arc<dyn JobDomain>) {
        let mut kept = lock(&self.domains);
        kept.retain(|(i, _)| *i != id);
        if kept.len() >= DOMAINS_KEPT {
            kept.pop_front();
        }
        kept.push_back((id, domain));
    }

    fn refusal(&self, digest: &str) -> Option<AppError> {
        lock(&self.refused)
            .iter()
            .find(|(d, _)| d == digest)
            .map(|(_, e)| e.clone())
    }

    fn remember_refusal(&self, digest: String, error: AppError) {
        let mut refused = lock(&self.refused);
        if refused.len() >= REFUSALS_KEPT {
            refused.pop_front();
        }
        refused.push_back((digest, error));
    }
}

#[utoipa::path(get, path = "/v1/campaigns/{id}/summary", tag = "read",
    summary = "summary.json: per frequency and mode min, quartiles, median, max, mean",
    params(("id" = i64, Path)),
    responses((status = 200, description = "summary.json"), (status = 404, description = "unknown campaign"),
        (status = 409, description = "jobs still unfinished")))]
pub(crate) async fn summary<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
) -> Result<Response, AppError> {
    Ok(Json(assembled(&app, id).await?.summary.clone()).into_response())
}

#[utoipa::path(get, path = "/v1/campaigns/{id}/variations/{n}", tag = "read",
    summary = "one variation with its per-region table",
    params(("id" = i64, Path), ("n" = u64, Path)),
    responses((status = 200, description = "variation"), (status = 404, description = "unknown campaign or variation"),
        (status = 409, description = "jobs still unfinished")))]
pub(crate) async fn variation<S: Store>(
    State(app): Shared<S>,
    Path((id, n)): Path<(i64, u64)>,
) -> Result<Response, AppError> {
    let all = assembled(&app, id).await?;
    let count = all.variations.len();
    let found = usize::try_from(n).ok().and_then(|i| all.variations.get(i));
    let Some(found) = found else {
        return Err(AppError::NotFound(format!(
            "campaign {id} has {count} variations (0..{count}); {n} is not one"
        )));
    };
    Ok(Json(found.clone()).into_response())
}

#[utoipa::path(get, path = "/v1/campaigns/{id}/results.csv", tag = "read",
    summary = "every result row as CSV",
    params(("id" = i64, Path)),
    responses((status = 200, description = "text/csv"), (status = 404, description = "unknown campaign"),
        (status = 409, description = "jobs still unfinished")))]
pub(crate) async fn results_csv<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
) -> Result<Response, AppError> {
    let csv = assembled(&app, id).await?.results_csv.clone();
    Ok(([(header::CONTENT_TYPE, "text/csv")], csv).into_response())
}

#[utoipa::path(get, path = "/v1/campaigns/{id}/figures/{name}", tag = "read",
    summary = "a figure as SVG",
    params(("id" = i64, Path), ("name" = String, Path)),
    responses((status = 200, description = "image/svg+xml"), (status = 404, description = "unknown campaign or figure"),
        (status = 409, description = "jobs still unfinished")))]
pub(crate) async fn figure<S: Store>(
    State(app): Shared<S>,
    Path((id, name)): Path<(i64, String)>,
) -> Result<Response, AppError> {
    let all = assembled(&app, id).await?;
    let names: Vec<&str> = all.figures.iter().map(|(n, _)| n.as_str()).collect();
    let Some((_, svg)) = all.figures.iter().find(|(n, _)| *n == name) else {
        return Err(AppError::NotFound(format!(
            "campaign {id} has no figure `{name}` (it has: {})",
            names.join(", ")
        )));
    };
    Ok(([(header::CONTENT_TYPE, "image/svg+xml")], svg.clone()).into_response())
}

#[utoipa::path(get, path = "/v1/campaigns/{id}/files", tag = "read",
    summary = "names of every output file (as `phevlab run --out` writes them)",
    params(("id" = i64, Path)),
    responses((status = 200, description = "[name]"), (status = 404, description = "unknown campaign"),
        (status = 409, description = "jobs still unfinished")))]
pub(crate) async fn file_list<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
) -> Result<Response, AppError> {
    let all = assembled(&app, id).await?;
    let names: Vec<&str> = all.files.iter().map(|(n, _)| n.as_str()).collect();
    Ok(Json(names).into_response())
}

#[utoipa::path(get, path = "/v1/campaigns/{id}/files/{path}", tag = "read",
    summary = "one output file",
    params(("id" = i64, Path), ("path" = String, Path)),
    responses((status = 200, description = "the file"), (status = 404, description = "unknown campaign or file"),
        (status = 409, description = "jobs still unfinished")))]
pub(crate) async fn file<S: Store>(
    State(app): Shared<S>,
    Path((id, path)): Path<(i64, String)>,
) -> Result<Response, AppError> {
    let all = assembled(&app, id).await?;
    let Some((name, bytes)) = all.files.iter().find(|(n, _)| *n == path).cloned() else {
        return Err(AppError::NotFound(format!(
            "campaign {id} has no output file `{path}`"
        )));
    };
    let content_type = match name.rsplit('.').next() {
        Some("json") => "application/json",
        Some("csv") => "text/csv",
        Some("svg") => "image/svg+xml",
        _ => "application/octet-stream",
    };
    Ok(([(header::CONTENT_TYPE, content_type)], bytes).into_response())
}

/// `?state=&offset=&limit=` of the jobs listing.
#[derive(Debug, serde::Deserialize)]
pub(crate) struct JobsQuery {
    state: Option<String>,
    #[serde(default)]
    offset: u64,
    limit: Option<u64>,
}

/// One page of a campaign's jobs (plan order), optionally of one state: which worker holds
/// each lease and its last heartbeat, each job's error.
#[utoipa::path(get, path = "/v1/campaigns/{id}/jobs", tag = "read",
    summary = "one page of the campaign's jobs in plan order, of one state or all: worker holding the lease, claim and last heartbeat times, attempts, error",
    params(("id" = i64, Path),
        ("state" = Option<phevlab_protocol::queue::JobState>, Query, description = "only jobs in this state"),
        ("offset" = Option<u64>, Query, description = "jobs to skip"),
        ("limit" = Option<u64>, Query, description = "jobs to list")),
    responses((status = 200, description = "JobsPage {total, offset, jobs}"), (status = 404, description = "unknown campaign"),
        (status = 400, description = "a path or query parameter that is not a whole number"),
        (status = 422, description = "a state, offset or limit out of range: {detail, field}")))]
pub(crate) async fn jobs<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
    query: Result<Query<JobsQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, AppError> {
    let Query(query) = query.map_err(|e| AppError::BadRequest(format!("query string: {e}")))?;
    let state = query
        .state
        .as_deref()
        .map(|name| {
            JobState::parse(name).ok_or_else(|| {
                AppError::invalid(
                    "state",
                    format!(
                        "state `{name}` is not one of {}",
                        JobState::ALL.map(JobState::as_str).join(", ")
                    ),
                )
            })
        })
        .transpose()?;
    let limit = query.limit.unwrap_or(DEFAULT_JOBS_PAGE);
    if !(1..=MAX_JOBS_PAGE).contains(&limit) {
        return Err(AppError::invalid(
            "limit",
            format!("limit = {limit} is outside the allowed range 1..={MAX_JOBS_PAGE}"),
        ));
    }
    if query.offset > i64::MAX as u64 {
        return Err(AppError::invalid(
            "offset",
            format!(
                "offset = {} is outside the allowed range 0..={}",
                query.offset,
                i64::MAX
            ),
        ));
    }
    Ok(Json(app.store.jobs(id, state, query.offset, limit).await?).into_response())
}

/// The summary's cells known so far (`Campaign::summary_so_far`), built again only when more
/// jobs are done than last time.
#[utoipa::path(get, path = "/v1/campaigns/{id}/summary-so-far", tag = "read",
    summary = "the summary's cells whose weeks are all solved, and the cells still waiting: {complete, cells, pending}",
    params(("id" = i64, Path)),
    responses((status = 200, description = "SummarySoFar"), (status = 404, description = "unknown campaign")))]
pub(crate) async fn summary_so_far<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
) -> Result<Response, AppError> {
    let so_far = cached(&app, id, &app.so_far, |d, done| d.summary_so_far(done)).await?;
    Ok(Json(&*so_far).into_response())
}

/// `?after=&wait_ms=` of `GET /v1/changes`.
#[derive(Debug, serde::Deserialize)]
pub(crate) struct ChangesQuery {
    after: Option<u64>,
    #[serde(default)]
    wait_ms: u64,
}

/// The change counter, once it passes `after` (at once without `after`), or when `wait_ms`
/// runs out: a watcher long-polls this and refreshes what it shows when the number moves.
#[utoipa::path(get, path = "/v1/changes", tag = "read",
    summary = "the change counter: at once without `after`, else once it passes `after` or `wait_ms` runs out (a long poll)",
    params(("after" = Option<u64>, Query, description = "wait until the counter is above this"),
        ("wait_ms" = Option<u64>, Query, description = "longest wait, ms (default 0)")),
    responses((status = 200, description = "Changes {version}"),
        (status = 400, description = "a query parameter that is not a whole number"),
        (status = 422, description = "after or wait_ms out of range: {detail, field}")))]
pub(crate) async fn changes<S: Store>(
    State(app): Shared<S>,
    query: Result<Query<ChangesQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, AppError> {
    let Query(query) = query.map_err(|e| AppError::BadRequest(format!("query string: {e}")))?;
    if query.wait_ms > MAX_CHANGES_WAIT_MS {
        return Err(AppError::invalid(
            "wait_ms",
            format!(
                "wait_ms = {} is outside the allowed range 0..={MAX_CHANGES_WAIT_MS}",
                query.wait_ms
            ),
        ));
    }
    if query.after.is_some_and(|after| after > i64::MAX as u64) {
        return Err(AppError::invalid(
            "after",
            format!("after is outside the allowed range 0..={}", i64::MAX),
        ));
    }
    let mut seen = app.changes.subscribe();
    if let Some(after) = query.after {
        let wait = Duration::from_millis(query.wait_ms);
        // Timing out is an answer too: the same number, and the watcher asks again.
        let _ = tokio::time::timeout(wait, seen.wait_for(|version| *version > after)).await;
    }
    let version = *seen.borrow();
    Ok(Json(Changes { version }).into_response())
}

/// The role of the token sent (the route layer has let a reading token through).
#[utoipa::path(get, path = "/v1/role", tag = "read",
    summary = "what the token sent may do: {role: submit|read}",
    responses((status = 200, description = "RoleAnswer")))]
pub(crate) async fn role<S: Store>(
    State(app): Shared<S>,
    headers: HeaderMap,
) -> Result<Response, AppError> {
    let value = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok());
    let role = app.tokens.access(value)?;
    Ok(Json(RoleAnswer { role }).into_response())
}

#[utoipa::path(post, path = "/v1/jobs/claim", tag = "worker",
    summary = "long-poll for a job",
    request_body = phevlab_protocol::queue::ClaimRequest,
    responses((status = 200, description = "LeasedJob with a fresh lease_token"),
        (status = 204, description = "no job before wait_ms ran out")))]
pub(crate) async fn claim<S: Store>(
    State(app): Shared<S>,
    body: Bytes,
) -> Result<Response, AppError> {
    let mut request: ClaimRequest = json_body(&body)?;
    if request.worker.chars().count() > MAX_WORKER_CHARS {
        request.worker = request
            .worker
            .chars()
            .take(MAX_WORKER_CHARS)
            .collect::<String>()
            + "…";
    }
    if request.wait_ms > MAX_CLAIM_WAIT_MS {
        return Err(AppError::invalid(
            "wait_ms",
            format!(
                "wait_ms = {} is outside the allowed range 0..={MAX_CLAIM_WAIT_MS}",
                request.wait_ms
            ),
        ));
    }
    let deadline = Instant::now() + Duration::from_millis(request.wait_ms);
    loop {
        // Registered before the claim so a submit between the two is not missed.
        let mut woken = pin!(app.wakeup.notified());
        woken.as_mut().enable();
        if let Some(job) = app.store.claim(&request.worker).await? {
            Metrics::inc(&app.metrics.claims, 1);
            let info = JobInfo {
                campaign_id: job.campaign_id,
                kind: job.kind,
                key: job.key.clone(),
                payload: job.payload.to_string(),
            };
            let mut leased = app.leased_jobs();
            if leased.len() >= LEASED_KEPT {
                leased.clear();
            }
            leased.insert(job.job_id, Arc::new(info));
            drop(leased);
            app.changed();
            return Ok(Json(job).into_response());
        }
        let now = Instant::now();
        if now >= deadline {
            Metrics::inc(&app.metrics.empty_claims, 1);
            return Ok(StatusCode::NO_CONTENT.into_response());
        }
        // Jobs in back-off become claimable without a wake-up: look again at least twice a second.
        let nap = (deadline - now).min(Duration::from_millis(500));
        tokio::select! {
            () = woken => {}
            () = tokio::time::sleep(nap) => {}
        }
    }
}

fn lease_answer(
    app: &App<impl Store>,
    outcome: Result<LeaseOutcome, StoreError>,
) -> Result<Response, AppError> {
    if matches!(outcome, Err(StoreError::StaleLease { .. })) {
        Metrics::inc(&app.metrics.stale_lease_refusals, 1);
    }
    let outcome = outcome?;
    Ok(Json(LeaseAnswer { outcome }).into_response())
}

#[utoipa::path(post, path = "/v1/jobs/{id}/heartbeat", tag = "worker",
    summary = "extend the lease, with the worker's memory",
    params(("id" = i64, Path)),
    request_body = phevlab_protocol::queue::HeartbeatRequest,
    responses((status = 200, description = "{outcome: accepted}"), (status = 409, description = "the token is not current"),
        (status = 404, description = "unknown job")))]
pub(crate) async fn heartbeat<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
    body: Bytes,
) -> Result<Response, AppError> {
    let request: HeartbeatRequest = json_body(&body)?;
    let memory = MemoryReport {
        rss_bytes: request.rss_bytes,
        limit_bytes: request.memory_limit_bytes,
    };
    let outcome = app.store.heartbeat(id, &request.lease_token, memory).await;
    lease_answer(&app, outcome)
}

#[utoipa::path(post, path = "/v1/jobs/{id}/complete", tag = "worker",
    summary = "store the result",
    params(("id" = i64, Path)),
    request_body = phevlab_protocol::queue::CompleteRequest,
    responses((status = 200, description = "{outcome: accepted|duplicate}"),
        (status = 400, description = "the result does not answer this job (or the body does not parse)"),
        (status = 409, description = "the token is not current (late completion of an expired lease)"),
        (status = 404, description = "unknown job")))]
pub(crate) async fn complete<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
    body: Bytes,
) -> Result<Response, AppError> {
    let request: CompleteRequest = json_body(&body)?;
    if !(request.duration_s.is_finite() && request.duration_s >= 0.0) {
        return Err(AppError::invalid(
            "duration_s",
            format!("{} is not a duration (finite, ≥ 0 s)", request.duration_s),
        ));
    }
    // The result must be what this job's kind returns, for this job: nothing else is stored.
    let kept = app.leased_jobs().get(&id).cloned();
    let job = match kept {
        Some(job) => job,
        None => Arc::new(app.store.job(id).await?),
    };
    let domain = domain(&app, job.campaign_id).await?;
    let checked = if domain.kind() == job.kind {
        domain.check_result(&job.key, &job.payload, &request.result)
    } else {
        Err(AppError::Internal(format!(
            "job {} is a `{}` job of a `{}` campaign",
            job.key,
            job.kind.as_str(),
            domain.kind().as_str()
        )))
    };
    drop(request.result);
    let result = match checked {
        Ok(r) => r,
        Err(e) => {
            Metrics::inc(&app.metrics.results_refused, 1);
            tracing::warn!(job_id = id, error = %e, "completion refused");
            return Err(e);
        }
    };
    let outcome = app
        .store
        .complete(id, &request.lease_token, result, request.duration_s)
        .await;
    match outcome {
        Ok(LeaseOutcome::Accepted) => {
            app.leased_jobs().remove(&id);
            Metrics::inc(&app.metrics.completions, 1);
            app.metrics.observe_job_duration(request.duration_s);
            app.changed();
        }
        Ok(LeaseOutcome::Duplicate) => Metrics::inc(&app.metrics.duplicate_completions, 1),
        Err(_) => {}
    }
    lease_answer(&app, outcome)
}

#[utoipa::path(post, path = "/v1/jobs/{id}/fail", tag = "worker",
    summary = "report a failure (the error is stored truncated)",
    params(("id" = i64, Path)),
    request_body = phevlab_protocol::queue::FailRequest,
    responses((status = 200, description = "{outcome}"), (status = 409, description = "the token is not current"),
        (status = 404, description = "unknown job")))]
pub(crate) async fn fail<S: Store>(
    State(app): Shared<S>,
    Path(id): Path<i64>,
    body: Bytes,
) -> Result<Response, AppError> {
    let request: FailRequest = json_body(&body)?;
    let error = truncated(&request.error, MAX_ERROR_BYTES);
    let outcome = app
        .store
        .fail(id, &request.lease_token, &error, request.disposition)
        .await;
    if outcome.is_ok() {
        app.leased_jobs().remove(&id);
        Metrics::inc(&app.metrics.failures_reported, 1);
        if request.disposition != FailDisposition::Permanent {
            app.wakeup.notify_waiters();
        }
        app.changed();
    }
    lease_answer(&app, outcome)
}
